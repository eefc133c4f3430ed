"""handtrack: articulated hand motion capture from monocular video.

A Monte Carlo Nelder-Mead simplex tracker (Lin, Wu & Huang) with a C++ core.
"""

from . import _core, glove, mirror, synthetic_glove
from ._core import (
    BackgroundSubtractor,
    CueConfig,
    LikelihoodConfig,
    LikelihoodParts,
    Observation,
    SkinModel,
)
from .bvh import BvhWriter, write_bvh
from .calibration import FitResult, fit_to_keypoints
from .cues import load_skin_model, save_skin_model
from .feasible import FeasibleSpace, build_feasible_space
from .frames import FrameSource
from .metrics import evaluate_track, plot_angles
from .model import (
    DOF_LOWER,
    DOF_NAMES,
    DOF_UPPER,
    KEYPOINT_NAMES,
    STATE_DIM,
    Camera,
    HandModel,
    HandShape,
    ProjectionConfig,
    Projector,
    rest_state,
)
from .optimize import (
    NelderMeadResult,
    TwoStageResult,
    make_initial_simplex,
    nelder_mead,
    nelder_mead_batch,
    two_stage_nelder_mead_batch,
)
from .results import AnglesCsvWriter, ResultWriter, frame_record, read_result
from .video import OverlayVideoWriter

__version__ = "0.1.0"

__all__ = [
    "_core",
    "__version__",
    # image cues and likelihood
    "BackgroundSubtractor",
    "CueConfig",
    "LikelihoodConfig",
    "LikelihoodParts",
    "Observation",
    "SkinModel",
    "load_skin_model",
    "save_skin_model",
    # feasible space and Nelder-Mead
    "FeasibleSpace",
    "NelderMeadResult",
    "TwoStageResult",
    "build_feasible_space",
    "glove",
    "make_initial_simplex",
    "nelder_mead",
    "nelder_mead_batch",
    "synthetic_glove",
    "two_stage_nelder_mead_batch",
    # hand model, camera, projection, calibration
    "Camera",
    "DOF_LOWER",
    "DOF_NAMES",
    "DOF_UPPER",
    "FitResult",
    "HandModel",
    "HandShape",
    "KEYPOINT_NAMES",
    "ProjectionConfig",
    "Projector",
    "STATE_DIM",
    "fit_to_keypoints",
    "rest_state",
    # tracker input and outputs
    "AnglesCsvWriter",
    "BvhWriter",
    "FrameSource",
    "OverlayVideoWriter",
    "ResultWriter",
    "evaluate_track",
    "frame_record",
    "mirror",
    "plot_angles",
    "read_result",
    "write_bvh",
]
