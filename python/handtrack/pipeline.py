"""Track a video end to end: inputs -> tracker -> result.json (+ CSV, BVH, overlay video).

This is what ``handtrack track`` runs; scripts can call :func:`track` directly.
"""

from __future__ import annotations

import time
from contextlib import ExitStack, suppress
from dataclasses import dataclass
from itertools import islice
from pathlib import Path

import numpy as np

from . import mirror
from .calibration import FitResult, fit_to_keypoints, fit_to_keypoints_2d
from .config import TrackerConfig
from .ensemble import make_tracker
from .feasible import build_feasible_space
from .frames import FrameSource, read_ahead
from .glove import default_data_dir
from .io import read_init
from .model import KEYPOINT_NAMES, Camera
from .results import AnglesCsvWriter, ResultWriter, frame_record
from .smoothing import OutputSmoother


@dataclass
class TrackSummary:
    frames: int
    seconds: float
    lost_frames: int
    mean_quality: float
    evaluations: int
    interrupted: bool = False

    @property
    def fps(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0

    def to_dict(self) -> dict:
        return {
            "frames_tracked": self.frames,
            "seconds": round(self.seconds, 3),
            "tracking_fps": round(self.fps, 3),
            "lost_frames": self.lost_frames,
            "mean_quality": round(self.mean_quality, 4),
            "likelihood_evaluations": self.evaluations,
        }


def initial_fit(init: dict, camera: Camera, hand_length_mm: float = 185.0) -> FitResult:
    """The frame-0 model and state from an init.json dict (3-D or 2-D keypoints).

    The model is a right hand: a left hand's init is refused, since its fit lives in
    the flipped view (fit ``mirror.mirror_init(init, camera)`` with
    ``mirror.mirror_camera(camera)`` and track the flipped frames, as :func:`track` does).
    """
    if init.get("handedness", "right") != "right":
        raise ValueError(
            "initial_fit: init.json is a left hand's; fit mirror.mirror_init(init, camera) "
            "in mirror.mirror_camera(camera) and track mirror.mirror_frame(frame) "
            "(handtrack.mirror)"
        )
    if "keypoints_3d_mm" in init:
        return fit_to_keypoints(init["keypoints_3d_mm"])
    length = init.get("hand_length_mm", hand_length_mm)
    return fit_to_keypoints_2d(init["keypoints_2d_px"], camera, hand_length_mm=length)


def feasible_data_dir(config: TrackerConfig) -> Path | None:
    """The glove recordings Psi is built from: ``config.glove_data``, else those found
    next to a development checkout; None: none, so the built-in synthetic set."""
    if config.glove_data is None:
        return default_data_dir()
    data_dir = Path(config.glove_data)
    if not data_dir.is_dir():
        raise ValueError(f"config: glove_data {data_dir} is not a folder")
    return data_dir


def feasible_source(config: TrackerConfig) -> str:
    """What ``load_feasible_space(config)`` builds Psi from, as result.json records it:
    the recordings' folder, or "synthetic"."""
    data_dir = feasible_data_dir(config)
    return str(data_dir) if data_dir is not None else "synthetic"


def load_feasible_space(config: TrackerConfig, seed: int = 0):
    """Psi from ``feasible_data_dir(config)``, else the built-in synthetic set (the
    package works without data)."""
    space, _ = build_feasible_space(
        feasible_data_dir(config), seed=seed, dip_coupling=config.feasible_dip_coupling
    )
    return space


def track(
    input_path,
    camera_path,
    init_path,
    out_path,
    *,
    config: TrackerConfig | None = None,
    seed: int = 0,
    overlay_path=None,
    csv_path=None,
    bvh_path=None,
    max_frames: int | None = None,
    progress: bool = True,
    feasible=None,
) -> TrackSummary:
    """Track INPUT (video or frame folder) and write the outputs as frames finish."""
    from .bvh import BvhWriter
    from .video import OverlayVideoWriter

    config = config or TrackerConfig()
    camera = Camera.from_json(camera_path)
    init = read_init(init_path)
    # A left hand is tracked as the right hand of the flipped frames (handtrack.mirror);
    # the outputs are mirrored back, so only the tracker sees the flipped view.
    hand = init["handedness"]
    view_camera = mirror.view_camera(camera, hand)
    fit = initial_fit(mirror.mirror_init(init, camera) if hand == "left" else init, view_camera)
    kp2d = view_camera.project(fit.model.keypoints(fit.state))
    if np.any(~np.isfinite(kp2d)) or np.all(
        (kp2d[:, 0] < 0)
        | (kp2d[:, 0] >= camera.width)
        | (kp2d[:, 1] < 0)
        | (kp2d[:, 1] >= camera.height)
    ):
        raise ValueError(
            f"{init_path}: the initial hand projects outside the {camera.width}x"
            f"{camera.height} image; check init.json against camera.json"
        )
    # Which Psi the track searched: the recordings' folder, the synthetic set, or the
    # caller's own (written to result.json: an install away from the data falls back
    # to the synthetic set, and tracks differently).
    psi_source = None
    if config.method == "mcnm":
        if feasible is None:
            psi_source = feasible_source(config)
            feasible = load_feasible_space(config, seed=seed)
        else:
            psi_source = "given"
    tracker = make_tracker(fit.model, view_camera, config, feasible, seed=seed)
    interrupted = False
    t0 = time.perf_counter()
    with ExitStack() as stack:
        source = stack.enter_context(FrameSource(input_path))
        source.check_camera(camera)
        meta = {
            "method": config.method,
            "seed": seed,
            "input": str(input_path),
            "camera": camera.to_dict(),
            "handedness": hand,
            "fps": source.fps,
            "hand_length_mm": fit.shape.hand_length_mm,
            "init_fit_error_mm": round(fit.mean_error_mm, 4) if "keypoints_3d_mm" in init else None,
            "config": config.to_dict(),
            "feasible_space": psi_source,
        }
        # In the stack: a side output that fails to open still closes result.json.
        writer = stack.enter_context(ResultWriter(out_path, KEYPOINT_NAMES, meta))
        csv = (
            stack.enter_context(_closing(AnglesCsvWriter(csv_path, source.fps)))
            if csv_path
            else None
        )
        bvh = (
            stack.enter_context(_closing(BvhWriter(bvh_path, fit.model, 1.0 / source.fps, hand)))
            if bvh_path
            else None
        )
        video = (
            stack.enter_context(
                _closing(
                    OverlayVideoWriter(
                        overlay_path, source.fps, source.size, fit.model, camera, hand
                    )
                )
            )
            if overlay_path
            else None
        )
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(
                total=len(source) if max_frames is None else max_frames,
                unit="frame",
                desc=f"track ({config.method})",
                dynamic_ncols=True,
            )
        # smooth_output: each frame goes out one frame late, averaged with its neighbours.
        smoother = OutputSmoother() if config.smooth_output else None
        counts = {"frames": 0, "lost": 0, "quality": 0.0, "nfev": 0}

        def emit(index, frame, est, state):
            state = mirror.mirror_state(state) if hand == "left" else state
            extra = {
                "log_likelihood": round(est.log_likelihood, 4),
                "evaluations": est.nfev,
                "polished": est.polished,
                "smoothed": smoother is not None,
            }
            if est.ensemble_member is not None:  # config.ensemble > 1
                extra["ensemble_member"] = est.ensemble_member
                extra["ensemble_spread_px"] = round(est.ensemble_spread_px, 4)
            writer.write_frame(
                frame_record(
                    index,
                    state,
                    fit.model,
                    camera,
                    est.quality,
                    est.lost,
                    extra=extra,
                    handedness=hand,
                )
            )
            if csv:
                csv.write_row(index, state, est.quality, est.lost)
            if bvh:
                bvh.write_frame(state)
            if video:
                video.write(frame, state, text=f"{index}  q={est.quality:.2f}", lost=est.lost)
            counts["frames"] += 1
            counts["lost"] += int(est.lost)
            counts["quality"] += est.quality
            counts["nfev"] += est.nfev
            if bar:
                bar.update(1)

        def release_held_back():
            for item, state in smoother.flush() if smoother is not None else []:
                emit(*item, state)

        source_iter = iter(source)
        frames_in = read_ahead(islice(source_iter, max_frames))  # max_frames None: all
        try:
            for index, frame in frames_in:
                seen = mirror.view_frame(frame, hand)
                if index == 0:
                    tracker.initialise(seen, fit.state)
                est = tracker.step(seen)
                if smoother is None:
                    emit(index, frame, est, est.state)
                else:
                    for item, state in smoother.push((index, frame, est), est.state):
                        emit(*item, state)
        except KeyboardInterrupt:
            interrupted = True
        except BaseException:
            # A frame failed: the finished frame the smoother holds back is still written.
            with suppress(Exception):
                release_held_back()
            if bar:
                bar.close()
            raise
        finally:
            # The read in flight finishes before the source's state (truncated) is read.
            frames_in.close()
            source_iter.close()
        release_held_back()  # the last frame, also of an interrupted run
        if bar:
            bar.close()
        frames, lost, nfev = counts["frames"], counts["lost"], counts["nfev"]
        quality_sum = counts["quality"]
        if frames == 0 and not interrupted:
            writer.close()
            raise ValueError(f"input: no frames could be read from {input_path}")
        summary = TrackSummary(
            frames, time.perf_counter() - t0, lost, quality_sum / max(frames, 1), nfev, interrupted
        )
        writer.close(
            {
                **summary.to_dict(),
                "interrupted": interrupted,
                "input_truncated": bool(getattr(source, "truncated", False)),
            }
        )
    return summary


class _closing:
    """Context manager calling .close() (the writers are not context managers)."""

    def __init__(self, obj):
        self.obj = obj

    def __enter__(self):
        return self.obj

    def __exit__(self, *exc):
        self.obj.close()
        return False
