"""handtrack: articulated hand motion capture from monocular video.

A Monte Carlo Nelder-Mead simplex tracker (Lin, Wu & Huang) with a C++ core.
"""

from . import _core
from ._core import (
    BackgroundSubtractor,
    CueConfig,
    LikelihoodConfig,
    LikelihoodParts,
    Observation,
    SkinModel,
)
from .calibration import FitResult, fit_to_keypoints
from .cues import load_skin_model, save_skin_model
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
]
