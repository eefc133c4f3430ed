"""BVH export of tracked hand motion.

Hierarchy (from the hand model's shape, offsets in mm)::

    ROOT Hand                 the wrist; 6 channels (X/Y/Z position, then Z/X/Y rotation)
      JOINT THUMB_CMC         OFFSET = shape.base_mm[0]
        JOINT THUMB_MCP       OFFSET = (0, length_mm[0, 0], 0)
          JOINT THUMB_IP      OFFSET = (0, length_mm[0, 1], 0)
            End Site          OFFSET = (0, length_mm[0, 2], 0)   (THUMB_TIP)
      JOINT INDEX_FINGER_MCP  ... PIP, DIP, End Site (TIP); likewise MIDDLE, RING, PINKY

Every joint has ``CHANNELS 3 Zrotation Xrotation Yrotation`` in degrees, so a
joint's local rotation is ``Rz(z) @ Rx(x) @ Ry(y)`` and its global transform
is ``parent_global @ T(OFFSET) @ R``, the usual BVH reading. Values per frame:

- Hand: position = wrist translation (mm, camera frame: x right, y down,
  z forward); rotation = the state's axis-angle rotation as Z-X-Y Euler angles.
- Finger base (MCP): ``Rz(sign * abd) @ Rx(flex)``, i.e. Z = sign * abd, X = flex.
- Thumb base (CMC): ``THUMB_REST_ROTATION @ Rz(sign * abd) @ Rx(flex)`` as Z-X-Y Euler.
- Other joints: ``Rx(flex)``.

Abduction signs per digit are (-1, -1, -1, +1, +1) for thumb..pinky (see
``hand_model.cpp``). With these, forward kinematics of the BVH reproduces
``HandModel.keypoints``: joints are the 21 keypoints, End Sites the tips.
A left hand's file (``handedness="left"``) is the right hand's mirrored through
x = 0, so its forward kinematics gives the left hand's keypoints.

:class:`BvhWriter` streams: the header carries a fixed-width frame count that
is rewritten after every frame, so an interrupted export stays readable.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from . import _core, mirror
from .model import KEYPOINT_NAMES, STATE_DIM

ABDUCTION_SIGN = (-1.0, -1.0, -1.0, 1.0, 1.0)  # thumb, index, middle, ring, pinky
THUMB_REST_ROTATION = np.asarray(_core.THUMB_REST_ROTATION, dtype=float)  # (3, 3) hand <- thumb
ROOT_NAME = "Hand"
ROOT_CHANNELS = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
JOINT_CHANNELS = ("Zrotation", "Xrotation", "Yrotation")
JOINT_NAMES: list[str] = [KEYPOINT_NAMES[1 + 4 * d + b] for d in range(5) for b in range(3)]
"""The 15 BVH joints below the root, digit by digit (base joint first): keypoint names."""
_COUNT_WIDTH = 10  # digits of the patched "Frames:" field


def rot_x(a: np.ndarray) -> np.ndarray:
    """Rotations (..., 3, 3) about x by angles a (...) rad."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([o, z, z, z, c, -s, z, s, c], axis=-1).reshape(a.shape + (3, 3))


def rot_y(a: np.ndarray) -> np.ndarray:
    """Rotations (..., 3, 3) about y by angles a (...) rad."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([c, z, s, z, o, z, -s, z, c], axis=-1).reshape(a.shape + (3, 3))


def rot_z(a: np.ndarray) -> np.ndarray:
    """Rotations (..., 3, 3) about z by angles a (...) rad."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([c, -s, z, s, c, z, z, z, o], axis=-1).reshape(a.shape + (3, 3))


def euler_zxy(R: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) -> angles (..., 3) rad (z, x, y) with R = Rz(z) Rx(x) Ry(y).

    At gimbal lock (|x| = 90 deg) y is set to 0 and z absorbs the rest.
    """
    R = np.asarray(R, dtype=float)
    x = np.arctan2(R[..., 2, 1], np.hypot(R[..., 2, 0], R[..., 2, 2]))
    locked = np.hypot(R[..., 2, 0], R[..., 2, 2]) < 1e-9
    z = np.where(
        locked, np.arctan2(R[..., 1, 0], R[..., 0, 0]), np.arctan2(-R[..., 0, 1], R[..., 1, 1])
    )
    y = np.where(locked, 0.0, np.arctan2(-R[..., 2, 0], R[..., 2, 2]))
    return np.stack([z, x, y], axis=-1)


def from_euler_zxy(angles: np.ndarray) -> np.ndarray:
    """Angles (..., 3) rad (z, x, y) -> Rz(z) @ Rx(x) @ Ry(y), shape (..., 3, 3)."""
    a = np.asarray(angles, dtype=float)
    return rot_z(a[..., 0]) @ rot_x(a[..., 1]) @ rot_y(a[..., 2])


def bvh_hierarchy(shape, handedness: str = "right") -> str:
    """The HIERARCHY section for a HandShape (offsets in mm, six decimals); a left
    hand's is the right hand's mirrored through x = 0 (every OFFSET's x negated)."""
    sx = -1.0 if mirror.check_handedness(handedness) == "left" else 1.0

    def off(v):
        return "OFFSET " + " ".join(f"{float(c):.6f}" for c in (0.0 + sx * v[0], v[1], v[2]))

    lines = ["HIERARCHY", f"ROOT {ROOT_NAME}", "{", "\t" + off((0, 0, 0))]
    lines.append(f"\tCHANNELS {len(ROOT_CHANNELS)} " + " ".join(ROOT_CHANNELS))
    base = np.asarray(shape.base_mm)
    length = np.asarray(shape.length_mm)
    for d in range(5):
        offsets = [base[d], (0, length[d, 0], 0), (0, length[d, 1], 0)]
        for b in range(3):
            ind = "\t" * (b + 1)
            lines += [
                f"{ind}JOINT {JOINT_NAMES[3 * d + b]}",
                f"{ind}{{",
                f"{ind}\t" + off(offsets[b]),
            ]
            lines.append(f"{ind}\tCHANNELS {len(JOINT_CHANNELS)} " + " ".join(JOINT_CHANNELS))
        ind = "\t" * 4
        lines += [f"{ind}End Site", f"{ind}{{", f"{ind}\t" + off((0, length[d, 2], 0)), f"{ind}}}"]
        for b in reversed(range(3)):
            lines.append("\t" * (b + 1) + "}")
    lines.append("}")
    return "\n".join(lines) + "\n"


def bvh_channels(states, handedness: str = "right") -> np.ndarray:
    """States (N, 26) rad/mm -> BVH channel values (N, 51): 6 root, then 3 per joint.

    Root: wrist position mm, then Z, X, Y rotation deg; joints in
    :data:`JOINT_NAMES` order, each Z, X, Y rotation deg. A left hand's states
    (:mod:`handtrack.mirror`) give the right hand's channels mirrored through
    x = 0: M Rz(z) M = Rz(-z), M Rx(x) M = Rx(x), M Ry(y) M = Ry(-y) with
    M = diag(-1, 1, 1), so Xposition, every Z and every Y rotation change sign.
    """
    x = np.atleast_2d(np.asarray(states, dtype=float))
    if x.ndim != 2 or x.shape[1] != STATE_DIM:
        raise ValueError(f"states: expected shape (N, {STATE_DIM}), got {np.shape(states)}")
    if not np.all(np.isfinite(x)):
        raise ValueError("states: expected finite values")
    if mirror.check_handedness(handedness) == "left":
        out = bvh_channels(mirror.mirror_state(x))
        out[:, 0] = 0.0 - out[:, 0]  # 0.0 - v: no "-0.000000" in the file
        out[:, 3::3] = 0.0 - out[:, 3::3]  # Z rotations: root, then every joint
        out[:, 5::3] = 0.0 - out[:, 5::3]  # Y rotations
        return out
    n = x.shape[0]
    out = np.zeros((n, 6 + 45))
    out[:, 0:3] = x[:, 3:6]
    out[:, 3:6] = np.degrees(euler_zxy(Rotation.from_rotvec(x[:, 0:3]).as_matrix()))
    for d in range(5):
        a = x[:, 6 + 4 * d : 10 + 4 * d]  # base flex, base abd, mid flex, distal flex
        col = 6 + 9 * d
        if d == 0:
            R = THUMB_REST_ROTATION @ rot_z(ABDUCTION_SIGN[0] * a[:, 1]) @ rot_x(a[:, 0])
            out[:, col : col + 3] = np.degrees(euler_zxy(R))
        else:
            out[:, col] = np.degrees(ABDUCTION_SIGN[d] * a[:, 1])
            out[:, col + 1] = np.degrees(a[:, 0])
        out[:, col + 4] = np.degrees(a[:, 2])
        out[:, col + 7] = np.degrees(a[:, 3])
    return out


class BvhWriter:
    """Streams a BVH file: header at open, one MOTION line per :meth:`write_frame`.

    path: output file; model: the (calibrated) HandModel whose shape gives the
    offsets; frame_time_s: seconds per frame (1 / fps). The "Frames:" count is a
    fixed-width field rewritten after every frame, so the file is consistent
    whenever it stops. Raises ValueError if the path cannot be written.
    """

    def __init__(self, path, model, frame_time_s: float, handedness: str = "right"):
        self.path = Path(path)
        self.handedness = mirror.check_handedness(handedness)
        if not (isinstance(frame_time_s, (int, float)) and math.isfinite(frame_time_s)):
            raise ValueError(f"frame_time_s: expected a positive number, got {frame_time_s!r}")
        if frame_time_s <= 0:
            raise ValueError(f"frame_time_s: expected a positive number, got {frame_time_s!r}")
        self.n_frames = 0
        head = bvh_hierarchy(model.shape, handedness) + "MOTION\nFrames: "
        self._count_at = len(head.encode("ascii"))
        head += f"{0:0{_COUNT_WIDTH}d}\nFrame Time: {frame_time_s:.8f}\n"
        try:
            self._f = open(self.path, "wb")
            self._f.write(head.encode("ascii"))
            self._f.flush()
        except OSError as e:
            raise ValueError(f"cannot write BVH file {self.path}: {e}") from None

    def write_frame(self, state) -> None:
        """Append one frame; state (26,) rad/mm."""
        self.write_frames(np.asarray(state, dtype=float).reshape(1, -1))

    def write_frames(self, states) -> None:
        """Append frames; states (N, 26) rad/mm."""
        if self._f is None:
            raise ValueError(f"{self.path}: the BVH writer is closed")
        ch = bvh_channels(states, self.handedness)
        text = "".join(" ".join(f"{v:.6f}" for v in row) + "\n" for row in ch)
        try:
            self._f.seek(0, os.SEEK_END)
            self._f.write(text.encode("ascii"))
            self.n_frames += len(ch)
            self._f.seek(self._count_at)
            self._f.write(f"{self.n_frames:0{_COUNT_WIDTH}d}".encode("ascii"))
            self._f.flush()
        except OSError as e:
            raise ValueError(f"cannot write BVH file {self.path}: {e}") from None

    def close(self) -> None:
        """Flush, fsync and close. Safe to call twice."""
        if self._f is not None:
            try:
                os.fsync(self._f.fileno())
            finally:
                self._f.close()
                self._f = None

    def __enter__(self) -> BvhWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def write_bvh(path, model, states, frame_time_s: float, handedness: str = "right") -> None:
    """Write a whole BVH file for states (N, 26) at ``frame_time_s`` seconds per frame."""
    with BvhWriter(path, model, frame_time_s, handedness) as w:
        w.write_frames(np.atleast_2d(np.asarray(states, dtype=float)))
