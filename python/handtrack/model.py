"""The hand model and the camera, with numpy-shaped conveniences over the C++ core."""

from __future__ import annotations

import numpy as np

from . import _core

STATE_DIM = _core.STATE_DIM
DOF_NAMES: list[str] = list(_core.DOF_NAMES)
KEYPOINT_NAMES: list[str] = list(_core.KEYPOINT_NAMES)
DOF_LOWER = np.asarray(_core.DOF_LOWER)
DOF_UPPER = np.asarray(_core.DOF_UPPER)
FINGER_SLICE = slice(_core.NUM_GLOBAL_DOFS, _core.STATE_DIM)
HandShape = _core.HandShape
ProjectionConfig = _core.ProjectionConfig
Projector = _core.Projector


def rest_state(translation_mm=(0.0, 0.0, 400.0), rotation=(0.0, 0.0, 0.0)) -> np.ndarray:
    """A (26,) state: open flat hand at the given pose (axis-angle rad, mm)."""
    x = np.zeros(STATE_DIM)
    x[0:3] = rotation
    x[3:6] = translation_mm
    return x


def clip_to_limits(states: np.ndarray) -> np.ndarray:
    """Clip states (..., 26) into the anatomical limits."""
    return np.clip(states, DOF_LOWER, DOF_UPPER)


class HandModel(_core.HandModel):
    """Immutable kinematic model of a right hand (see ``state.hpp`` for the layout).

    ``HandModel()`` is an average hand of 185 mm; ``HandModel(HandShape(170))`` a
    smaller one; ``HandModel(shape)`` any calibrated shape.
    """

    def keypoints(self, states) -> np.ndarray:
        """states (N, 26) -> keypoints (N, 21, 3), or (26,) -> (21, 3); camera frame, mm."""
        states = np.asarray(states)
        out = self.keypoints_flat(states).reshape(-1, 21, 3)
        return out[0] if states.ndim == 1 else out


class Camera(_core.Camera):
    """Pinhole camera, OpenCV convention (x right, y down, z forward), no distortion."""

    @classmethod
    def from_dict(cls, d: dict, source: str = "camera") -> Camera:
        if not isinstance(d, dict):
            raise ValueError(f"{source}: expected a JSON object, got {type(d).__name__}")
        missing = [k for k in ("width", "height", "fx", "fy", "cx", "cy") if k not in d]
        if missing:
            raise ValueError(f"{source}: missing field(s) {', '.join(missing)}")
        values = {}
        for k in ("width", "height"):
            v = d[k]
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, float))
                or not 1 <= v <= 16384  # also NaN, inf and huge ints
                or v != int(v)
            ):
                raise ValueError(
                    f"{source}: {k} must be a whole number of pixels in 1..16384, got {v!r}"
                )
            values[k] = int(v)
        for k in ("fx", "fy", "cx", "cy"):
            v = d[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or abs(v) > 1e300:
                raise ValueError(f"{source}: {k} must be a number, got {v!r}")
            values[k] = float(v)
        dist = d.get("dist")
        if dist is not None:
            try:
                dist = np.asarray(dist, dtype=float).ravel()
            except (TypeError, ValueError, OverflowError):
                dist = np.zeros(0)
            if dist.size not in (4, 5, 8) or not np.all(np.isfinite(dist)):
                raise ValueError(f"{source}: dist must be 4, 5 or 8 finite coefficients")
            if np.any(dist != 0):
                raise ValueError(
                    f"{source}: lens distortion {dist.tolist()} is not supported; undistort the "
                    "frames first (cv2.undistort) and pass the new camera matrix"
                )
        try:
            return cls(**values)
        except ValueError as e:
            raise ValueError(f"{source}: {e}") from None

    @classmethod
    def from_json(cls, path) -> Camera:
        from .io import read_json

        return cls.from_dict(read_json(path, "camera.json"), source=str(path))

    def to_dict(self) -> dict:
        return {
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
        }

    @property
    def matrix(self) -> np.ndarray:
        """The 3x3 intrinsic matrix K."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    def project(self, points_mm) -> np.ndarray:
        """points (..., 3) camera frame mm -> pixels (..., 2). Points behind the camera give inf."""
        p = np.asarray(points_mm, dtype=float)
        if p.ndim == 0 or p.shape[-1] != 3:
            raise ValueError(f"points: expected shape (..., 3), got {p.shape}")
        return self.project_flat(p.reshape(-1, 3)).reshape(p.shape[:-1] + (2,))
