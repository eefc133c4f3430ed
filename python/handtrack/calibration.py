"""Fit the hand model (shape, global pose, 20 angles) to 21 3-D keypoints.

The hand frame is defined from the keypoints themselves (origin at the wrist,
+y towards the middle MCP, +x towards the index MCP, +z = x × y), which is the
model's own convention, so the global pose and every base joint are read off
exactly; bone lengths are the keypoint distances. The angles then follow
analytically digit by digit, and a bounded least-squares refinement
(scipy.optimize.least_squares) absorbs what a real, non-planar finger does
that the model's planar chains cannot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from . import _core
from .model import DOF_LOWER, DOF_UPPER, HandModel, HandShape

# Keypoint index of joint j (0 = base) of digit d.
_BASE = [1, 5, 9, 13, 17]
_ABD_SIGN = np.array([-1.0, -1.0, -1.0, 1.0, 1.0])  # matches kAbductionSign in hand_model.cpp


@dataclass
class FitResult:
    state: np.ndarray  # (26,)
    shape: HandShape
    model: HandModel
    residual_mm: np.ndarray  # (21,) distance of each fitted keypoint to its target

    @property
    def mean_error_mm(self) -> float:
        return float(self.residual_mm.mean())


# A fit ends on a binary grid of 2^-24 (6e-8 mm or rad). Its last bits come from
# LAPACK and BLAS (inside least_squares, and numpy's small products), which depend
# on the kernels OpenBLAS picks for the CPU (OPENBLAS_CORETYPE moved the fitted
# state by up to 7e-13), and a track, a chaotic process, would amplify them. The
# grid absorbs them, unless a value happens to lie within ~1e-12 of a grid line.
_GRID = 2.0**24


def _snap(a) -> np.ndarray:
    return np.round(np.asarray(a, dtype=float) * _GRID) / _GRID


def _check_keypoints(keypoints_3d_mm) -> np.ndarray:
    kp = np.asarray(keypoints_3d_mm, dtype=float)
    if kp.shape != (21, 3):
        raise ValueError(f"keypoints_3d_mm: expected shape (21, 3), got {kp.shape}")
    if not np.all(np.isfinite(kp)):
        raise ValueError("keypoints_3d_mm: expected finite values, got NaN or inf")
    return kp


def hand_frame(kp: np.ndarray) -> np.ndarray:
    """Rotation hand frame -> camera frame from keypoints (21, 3)."""
    y = kp[9] - kp[0]
    if np.linalg.norm(y) < 1e-6:
        raise ValueError("keypoints_3d_mm: wrist and middle MCP coincide")
    y /= np.linalg.norm(y)
    x = kp[5] - kp[0]
    x -= x.dot(y) * y
    if np.linalg.norm(x) < 1e-6:
        raise ValueError("keypoints_3d_mm: wrist, index MCP and middle MCP are collinear")
    x /= np.linalg.norm(x)
    return np.column_stack([x, y, np.cross(x, y)])


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _analytic_angles(kp: np.ndarray, R: np.ndarray) -> np.ndarray:
    """The 20 angles of a planar-chain model that explain the keypoints, per digit."""
    theta = np.zeros(20)
    lo, hi = DOF_LOWER[6:], DOF_UPPER[6:]
    for d in range(5):
        b = _BASE[d]
        base = R @ np.asarray(_core.THUMB_REST_ROTATION) if d == 0 else R
        v1 = base.T @ (kp[b + 1] - kp[b])
        v1 /= max(np.linalg.norm(v1), 1e-12)
        # v1 = Rz(s*abd) Rx(flex) y = (-sin(s abd) cos f, cos(s abd) cos f, sin f)
        f = np.arcsin(np.clip(v1[2], -1, 1))
        sa = np.arctan2(-v1[0], v1[1])
        candidates = [(f, sa), (np.pi - f, sa + np.pi), (np.pi - f, sa - np.pi)]
        i0 = 4 * d

        def penalty(c, i0=i0, sign=_ABD_SIGN[d]):
            flex, abd = c[0], c[1] * sign
            return max(lo[i0] - flex, 0, flex - hi[i0]) + max(lo[i0 + 1] - abd, 0, abd - hi[i0 + 1])

        f, sa = min(candidates, key=penalty)
        theta[i0], theta[i0 + 1] = f, sa * _ABD_SIGN[d]
        Rb = base @ _rz(sa) @ _rx(f)
        for j in (1, 2):
            v = Rb.T @ (kp[b + j + 1] - kp[b + j])
            a = np.arctan2(v[2], v[1])
            theta[i0 + j + 1] = a
            Rb = Rb @ _rx(a)
    return np.clip(theta, lo, hi)


def shape_from_keypoints(kp: np.ndarray, R: np.ndarray | None = None) -> HandShape:
    """Bone lengths and base joints read from keypoints; radii scaled to the hand's length."""
    kp = _check_keypoints(kp)
    if R is None:
        R = hand_frame(kp)
    base = _snap([R.T @ (kp[b] - kp[0]) for b in _BASE])
    length = _snap([[np.linalg.norm(kp[b + j + 1] - kp[b + j]) for j in range(3)] for b in _BASE])
    hand_length = np.sqrt(np.sum(base[2] ** 2)) + length[2].sum()
    shape = HandShape(float(np.clip(hand_length, 80, 400)))  # radii and palm scaled
    shape.base_mm = base
    shape.length_mm = length
    shape.validate()
    return shape


def fit_to_keypoints(
    keypoints_3d_mm, shape: HandShape | None = None, fit_shape: bool = True, refine: bool = True
) -> FitResult:
    """Fit state and (optionally) shape to 21 keypoints in MediaPipe order (camera frame, mm).

    fit_shape=True reads bone lengths and base joints from the keypoints;
    otherwise ``shape`` (default: the average hand) is kept and only the pose
    and angles are fitted. Angles stay within the anatomical limits.
    """
    kp = _check_keypoints(keypoints_3d_mm)
    if np.any(kp[:, 2] <= 0):
        raise ValueError("keypoints_3d_mm: every keypoint must lie in front of the camera (z > 0)")
    R = hand_frame(kp)
    if fit_shape:
        shape = shape_from_keypoints(kp, R)
    elif shape is None:
        shape = HandShape()
    model = HandModel(shape)
    x = np.zeros(26)
    x[0:3] = Rotation.from_matrix(R).as_rotvec()
    x[3:6] = kp[0]
    x[6:] = _analytic_angles(kp, R)

    def residual(v):
        return (model.keypoints(v) - kp).ravel()

    if refine:
        lo, hi = DOF_LOWER.copy(), DOF_UPPER.copy()
        x = np.clip(x, lo + 1e-9, hi - 1e-9)
        # The global pose is exact when the shape comes from the keypoints.
        free = np.arange(6, 26) if fit_shape else np.arange(26)
        if np.abs(residual(x)).max() > 1e-6:

            def r_free(v):
                y = x.copy()
                y[free] = v
                return residual(y)

            sol = least_squares(r_free, x[free], bounds=(lo[free], hi[free]), x_scale="jac")
            x[free] = sol.x
    x = np.clip(_snap(x), DOF_LOWER, DOF_UPPER)
    err = np.linalg.norm(model.keypoints(x) - kp, axis=1)
    return FitResult(state=x, shape=shape, model=model, residual_mm=err)


def fit_to_keypoints_2d(
    keypoints_2d_px, camera, hand_length_mm: float = 185.0, shape: HandShape | None = None
) -> FitResult:
    """Fit pose and angles to 21 2-D keypoints (MediaPipe order, pixels) with an assumed
    hand size: what an off-the-shelf detector gives on frame 0 of any video.

    Depth comes from the apparent palm size; the palm-facing / back-facing ambiguity
    and the in-plane rotation are resolved by trying several starts and keeping the
    one with the smallest reprojection error (bounded least squares over all 26
    DOFs). ``residual_mm`` of the result holds the reprojection error in *pixels*.

    Unlike the 3-D fit, the result is not the same to the bit on every CPU: these
    searches stop after a budget, and LAPACK's last bits (which depend on OpenBLAS's
    kernels) steer them, by ~1e-6 with ``OPENBLAS_CORETYPE=Prescott``.
    """
    kp = np.asarray(keypoints_2d_px, dtype=float)
    if kp.shape != (21, 2):
        raise ValueError(f"keypoints_2d_px: expected shape (21, 2), got {kp.shape}")
    if not np.all(np.isfinite(kp)):
        raise ValueError("keypoints_2d_px: expected finite values, got NaN or inf")
    shape = shape or HandShape(float(hand_length_mm))
    model = HandModel(shape)
    palm_px = np.linalg.norm(kp[9] - kp[0])
    if palm_px < 2:
        raise ValueError("keypoints_2d_px: wrist and middle MCP coincide")
    palm_mm = np.linalg.norm(shape.base_mm[2])
    z = float(np.clip(camera.fx * palm_mm / palm_px, 50, 5000))
    ray = np.array([(kp[0, 0] - camera.cx) / camera.fx, (kp[0, 1] - camera.cy) / camera.fy, 1.0])
    wrist = ray * z
    # In-plane direction of the fingers (image) gives the rotation about the optical axis.
    d = kp[9] - kp[0]
    lo, hi = DOF_LOWER.copy(), DOF_UPPER.copy()
    lo[0:3], hi[0:3] = -4 * np.pi, 4 * np.pi

    def residual(v):
        return (camera.project(model.keypoints(v)) - kp).ravel()

    best = None
    for flip in (0.0, np.pi):  # back of the hand / palm towards the camera
        # Hand +y onto the image direction d; +z away from (flip=0) or towards the camera.
        y = np.array([d[0], d[1], 0.0]) / np.linalg.norm(d)
        zc = np.array([0.0, 0.0, 1.0 if flip == 0 else -1.0])
        x = np.cross(y, zc)
        R = np.column_stack([x, y, zc])
        for tilt in (-0.5, 0.0, 0.5):
            Rt = Rotation.from_matrix(R) * Rotation.from_euler("x", tilt)
            v = np.zeros(26)
            v[0:3] = Rt.as_rotvec()
            v[3:6] = wrist
            v[6:] = np.clip(0.2, lo[6:], hi[6:])
            sol = least_squares(residual, v, bounds=(lo, hi), x_scale="jac", max_nfev=400)
            if best is None or sol.cost < best.cost:
                best = sol
    x = best.x
    x[0:3] = Rotation.from_rotvec(x[0:3]).as_rotvec()
    err = np.linalg.norm(residual(x).reshape(21, 2), axis=1)
    return FitResult(state=x, shape=shape, model=model, residual_mm=err)
