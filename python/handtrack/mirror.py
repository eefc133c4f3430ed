"""Left hands, tracked as the mirror image of a right hand.

The hand model is a right hand. A left hand seen by a camera is, pixel for
pixel, a right hand seen in the horizontally flipped image by the mirrored
camera (cx -> width - 1 - cx; pixel centres at integers, so pixel u shows
what the flipped image shows at width - 1 - u). So handtrack flips each frame,
tracks the right hand there, and mirrors the results back: camera-frame points
x -> -x, pixels u -> width - 1 - u. Nothing in the tracker changes, and a left
hand's track is exactly the right-hand track of the flipped video.

A left hand's state uses the mirror of the right hand's frame (M = diag(-1, 1, 1)):
rotation R_left = M R_right M (rotation vector (vx, -vy, -vz)), wrist position
M t. Its hand frame is right-handed: +x towards the little finger, +y wrist to
middle MCP, +z out of the palm. The finger angles keep their anatomical
meaning (flexion towards the palm, abduction away from the middle finger), so
they are the same numbers.
"""

from __future__ import annotations

import cv2
import numpy as np

from .model import STATE_DIM, Camera

HANDEDNESS = ("right", "left")

# Sign flips of the rotation vector and the wrist position (state[0:6]) under M.
_POSE_SIGNS = np.array([1.0, -1.0, -1.0, -1.0, 1.0, 1.0])


def check_handedness(value, source: str = "handedness") -> str:
    """``value`` if it is "right" or "left", else a ValueError naming ``source``."""
    if value not in HANDEDNESS:
        raise ValueError(f"{source}: handedness must be 'right' or 'left', got {value!r}")
    return value


def mirror_camera(camera: Camera) -> Camera:
    """The camera that sees the horizontally flipped image (cx -> width - 1 - cx)."""
    d = camera.to_dict()
    d["cx"] = (d["width"] - 1) - d["cx"]
    return Camera.from_dict(d)


def mirror_frame(frame: np.ndarray) -> np.ndarray:
    """The frame flipped left to right (a copy)."""
    return cv2.flip(np.asarray(frame), 1)


def view_frame(frame: np.ndarray, handedness: str) -> np.ndarray:
    """A frame of a hand of ``handedness`` as the model sees it (flipped for a left
    hand), or a drawing of that view back as the camera sees it: its own inverse."""
    return mirror_frame(frame) if check_handedness(handedness) == "left" else frame


def mirror_points_3d(points_mm) -> np.ndarray:
    """Camera-frame points (..., 3) mm mirrored through the plane x = 0."""
    p = np.array(points_mm, dtype=float)
    if p.shape[-1:] != (3,):
        raise ValueError(f"points: expected shape (..., 3), got {p.shape}")
    p[..., 0] = -p[..., 0]
    return p


def mirror_points_2d(points_px, width: int) -> np.ndarray:
    """Pixels (..., 2) of an image `width` px wide, in the flipped image."""
    p = np.array(points_px, dtype=float)
    if p.shape[-1:] != (2,):
        raise ValueError(f"points: expected shape (..., 2), got {p.shape}")
    p[..., 0] = (width - 1) - p[..., 0]
    return p


def mirror_state(state) -> np.ndarray:
    """A right hand's state (..., 26) in the flipped view <-> the left hand's state.

    Its own inverse: rotation vector (vx, -vy, -vz), wrist (-tx, ty, tz), fingers kept.
    """
    x = np.array(state, dtype=float)
    if x.shape[-1:] != (STATE_DIM,):
        raise ValueError(f"state: expected shape (..., {STATE_DIM}), got {x.shape}")
    x[..., 0:6] *= _POSE_SIGNS
    return x


def mirror_init(init: dict, camera: Camera) -> dict:
    """An init dict (from ``io.read_init``) of a left hand -> the flipped view's right hand."""
    out = dict(init)
    if "keypoints_3d_mm" in init:
        out["keypoints_3d_mm"] = mirror_points_3d(init["keypoints_3d_mm"])
    if "keypoints_2d_px" in init:
        out["keypoints_2d_px"] = mirror_points_2d(init["keypoints_2d_px"], camera.width)
    out["handedness"] = "right"
    return out


def view(state, handedness: str) -> np.ndarray:
    """The right-hand state that shows ``state`` of a hand of ``handedness`` in the
    view the model is drawn in (the flipped view for a left hand)."""
    return mirror_state(state) if check_handedness(handedness) == "left" else np.asarray(state)


def view_camera(camera: Camera, handedness: str) -> Camera:
    """The camera of that view."""
    return mirror_camera(camera) if check_handedness(handedness) == "left" else camera


def keypoints(model, state, handedness: str = "right") -> np.ndarray:
    """The 21 keypoints (..., 21, 3) mm, camera frame, of a hand of ``handedness`` in
    ``state`` (..., 26); a left hand's state as :func:`mirror_state` gives it."""
    kp = model.keypoints(view(state, handedness))
    return mirror_points_3d(kp) if handedness == "left" else kp
