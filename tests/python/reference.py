"""Independent numpy re-derivations used as references by the tests.

Nothing here calls the C++ core: forward kinematics is re-derived from the
conventions documented in state.hpp, and the silhouette / label map come from
dense ray casting against the exact solids (frustums and the palm prism).
"""

from __future__ import annotations

import handtrack as ht
import numpy as np
from scipy.spatial.transform import Rotation

ABD_SIGN = [-1, -1, -1, 1, 1]


def fk_keypoints(shape: ht.HandShape, x: np.ndarray, thumb_rest: np.ndarray) -> np.ndarray:
    """(26,) -> (21, 3): rotations composed with scipy's Rotation."""
    Rg = Rotation.from_rotvec(x[0:3])
    t = x[3:6]
    kp = np.zeros((21, 3))
    kp[0] = t
    for d in range(5):
        a = x[6 + 4 * d : 10 + 4 * d]
        base = Rg * Rotation.from_matrix(thumb_rest) if d == 0 else Rg
        p = Rg.apply(np.array(shape.base_mm[d])) + t
        kp[1 + 4 * d] = p
        R = base * Rotation.from_euler("z", ABD_SIGN[d] * a[1]) * Rotation.from_euler("x", a[0])
        for b in range(3):
            if b > 0:
                R = R * Rotation.from_euler("x", a[b + 1])
            p = p + R.apply([0.0, shape.length_mm[d, b], 0.0])
            kp[2 + 4 * d + b] = p
    return kp


def _frustum_entry(dirs, a, b, ra, rb):
    """Entry depth along rays t*dirs (dirs[..., 2] == 1) into a cone frustum; inf if missed."""
    axis = b - a
    L = np.linalg.norm(axis)
    u = axis / L
    k = (rb - ra) / L
    best = np.full(dirs.shape[0], np.inf)
    # Lateral surface: |t d - a - h u|^2 = (ra + k h)^2 with h = (t d - a).u
    du = dirs @ u
    wd = dirs - du[:, None] * u
    w0 = -a + (a @ u) * u
    au = -(a @ u)
    r0 = ra + k * au
    r1 = k * du
    A = np.einsum("ij,ij->i", wd, wd) - r1**2
    B = 2 * (wd @ w0 - r0 * r1)
    C = w0 @ w0 - r0**2
    disc = B**2 - 4 * A * C
    ok = (disc >= 0) & (np.abs(A) > 1e-12)
    sq = np.sqrt(np.where(ok, disc, 0))
    for sgn in (-1, 1):
        t = np.where(ok, (-B + sgn * sq) / np.where(ok, 2 * A, 1), np.inf)
        h = du * t + au
        good = ok & (t > 0) & (h >= 0) & (h <= L) & (r0 + r1 * t >= 0)
        best = np.where(good, np.minimum(best, t), best)
    for h_cap, r in ((0.0, ra), (L, rb)):
        c = a + h_cap * u
        denom = du
        t = np.where(np.abs(denom) > 1e-12, (h_cap - au) / np.where(denom == 0, 1, denom), np.inf)
        pts = t[:, None] * dirs - c
        good = (t > 0) & (np.einsum("ij,ij->i", pts, pts) <= r * r)
        best = np.where(good, np.minimum(best, t), best)
    return best


def _prism_entry(dirs, corners):
    centre = corners.mean(axis=0)
    t_in = np.zeros(dirs.shape[0])
    t_out = np.full(dirs.shape[0], np.inf)
    faces = [(0, 1, 2), (4, 5, 6)] + [(i, (i + 1) % 4, 4 + i) for i in range(4)]
    for i, j, k in faces:
        p0 = corners[i]
        n = np.cross(corners[j] - p0, corners[k] - p0)
        if n @ (centre - p0) > 0:
            n = -n
        nd = dirs @ n
        np0 = n @ p0
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np0 / nd
        t_out = np.where(nd > 0, np.minimum(t_out, t), t_out)
        t_in = np.where(nd < 0, np.maximum(t_in, t), t_in)
        t_out = np.where((nd == 0) & (np0 < 0), -np.inf, t_out)
    return np.where((t_in <= t_out) & (t_in > 0), t_in, np.inf)


def ray_cast(model: ht.HandModel, camera: ht.Camera, x: np.ndarray):
    """Per-pixel (H, W) label of the nearest solid (-1: background) and its depth (mm)."""
    s = model.solids(x)
    v, u = np.mgrid[0 : camera.height, 0 : camera.width].astype(float)
    dirs = np.stack(
        [(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones_like(u)], axis=-1
    ).reshape(-1, 3)
    depths = [_prism_entry(dirs, s["palm_corners_mm"])]
    for i in range(15):
        e = s["frustum_ends_mm"][i]
        r = s["frustum_radii_mm"][i]
        depths.append(_frustum_entry(dirs, e[:3], e[3:], r[0], r[1]))
    depth = np.stack(depths, axis=1)
    label = np.where(np.isfinite(depth).any(axis=1), depth.argmin(axis=1), -1)
    shape = (camera.height, camera.width)
    return label.reshape(shape), depth.min(axis=1).reshape(shape)


def random_states(rng: np.random.Generator, n: int, z_range=(380.0, 520.0)) -> np.ndarray:
    """Random in-limit states with the hand roughly in view of a 320x240, f=300 camera."""
    lo, hi = ht.DOF_LOWER, ht.DOF_UPPER
    x = np.zeros((n, 26))
    x[:, 6:] = rng.uniform(lo[6:], hi[6:], size=(n, 20))
    x[:, 0:3] = Rotation.random(n, random_state=rng.integers(2**31)).as_rotvec()
    x[:, 5] = rng.uniform(*z_range, size=n)
    # Put the middle MCP (about the hand's centre) near the optical axis.
    kp = ht.HandModel().keypoints(x)
    x[:, 3:5] += rng.uniform(-20, 20, size=(n, 2)) - kp[:, 9, :2]
    return x
