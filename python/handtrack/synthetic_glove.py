"""Synthetic natural finger configurations: a feasible space Psi when no glove
recording is available (the package must work without ../shared/data).

Model: 20 angles = mean pose + S z + noise, with z a 7-D latent (Wu, Lin &
Huang found about 7 dimensions with PCA on glove data) and S a hand-written
synergy matrix (below: grasp closure, radial/ulnar closure, pointing, spread,
thumb opposition, thumb flexion, hook vs flat). The DIP joints then follow the
anatomical coupling DIP ~ 2/3 PIP, small independent noise is added, and the
angles are clipped into the model's limits. No recorded data went into the
numbers here: they are anatomical guesses, so measure the coverage
(:func:`coverage`) before relying on them; bench/feasible_nm.py reports it
against the real recordings.
"""

from __future__ import annotations

import numpy as np

from . import _core

__all__ = ["LATENT_DIM", "coverage", "generate", "synergies"]

FINGER_OFFSET = 6
NAMES: tuple[str, ...] = tuple(_core.DOF_NAMES[FINGER_OFFSET:])
LOWER = np.asarray(_core.DOF_LOWER[FINGER_OFFSET:], dtype=float)
UPPER = np.asarray(_core.DOF_UPPER[FINGER_OFFSET:], dtype=float)
LATENT_DIM = 7
DIP_PIP_RATIO = 2.0 / 3.0
FINGERS = ("index", "middle", "ring", "pinky")


def _i(name: str) -> int:
    return NAMES.index(name)


def synergies() -> tuple[np.ndarray, np.ndarray]:
    """(mean (20,), S (20, 7)) in radians per unit latent. DIP rows are zero: DIP
    is set from PIP by the coupling."""
    mean = np.zeros(len(NAMES))
    s = np.zeros((len(NAMES), LATENT_DIM))
    for f in FINGERS:
        mean[_i(f"{f}_mcp_flex")] = 0.6
        mean[_i(f"{f}_pip_flex")] = 0.7
    mean[_i("ring_mcp_abd")] = 0.1
    mean[_i("pinky_mcp_abd")] = 0.2
    mean[_i("thumb_cmc_flex")] = 0.2
    mean[_i("thumb_cmc_abd")] = 0.0
    mean[_i("thumb_mcp_flex")] = 0.3
    mean[_i("thumb_ip_flex")] = 0.2
    for k, f in enumerate(FINGERS):
        # 0: whole-hand closure (power grasp).
        s[_i(f"{f}_mcp_flex"), 0] = 0.45
        s[_i(f"{f}_pip_flex"), 0] = 0.5
        # 1: radial fingers against ulnar ones (precision vs hook).
        w = (1.5 - k) / 1.5  # +1 index ... -1 pinky
        s[_i(f"{f}_mcp_flex"), 1] = 0.25 * w
        s[_i(f"{f}_pip_flex"), 1] = 0.3 * w
        # 2: pointing: index opens, the others close.
        p = -1.0 if f == "index" else 0.4
        s[_i(f"{f}_mcp_flex"), 2] = 0.25 * p
        s[_i(f"{f}_pip_flex"), 2] = 0.3 * p
        # 6: MCP against PIP (flat "duck" hand vs hook).
        s[_i(f"{f}_mcp_flex"), 6] = 0.3
        s[_i(f"{f}_pip_flex"), 6] = -0.35
    # 3: spread, opening as the hand opens.
    s[_i("index_mcp_abd"), 3] = 0.12
    s[_i("ring_mcp_abd"), 3] = 0.12
    s[_i("pinky_mcp_abd"), 3] = 0.22
    s[_i("index_mcp_abd"), 0] = -0.04
    s[_i("pinky_mcp_abd"), 0] = -0.08
    # 4: thumb opposition (CMC flexion with abduction), joining the grasp.
    s[_i("thumb_cmc_flex"), 4] = 0.35
    s[_i("thumb_cmc_abd"), 4] = 0.25
    s[_i("thumb_cmc_flex"), 0] = 0.1
    # 5: thumb flexion (MCP and IP).
    s[_i("thumb_mcp_flex"), 5] = 0.3
    s[_i("thumb_ip_flex"), 5] = 0.35
    s[_i("thumb_cmc_abd"), 5] = -0.1
    return mean, s


def generate(n: int, *, rng: np.random.Generator, noise_rad: float = 0.03) -> np.ndarray:
    """(n, 20) natural-looking finger configurations (radians, model DOF order)."""
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng: expected a numpy.random.Generator, got {type(rng).__name__}")
    if n < 0:
        raise ValueError(f"n: expected n >= 0, got {n}")
    mean, s = synergies()
    z = rng.standard_normal((n, LATENT_DIM))
    # Summed elementwise in a fixed order, not by a BLAS product, whose last bits
    # depend on the kernel OpenBLAS picks for the CPU (and so would the track).
    theta = mean + np.sum(z[:, None, :] * s[None, :, :], axis=2)
    for f in FINGERS:
        theta[:, _i(f"{f}_dip_flex")] = DIP_PIP_RATIO * theta[:, _i(f"{f}_pip_flex")]
    theta += noise_rad * rng.standard_normal(theta.shape)
    return np.clip(theta, LOWER, UPPER)


def coverage(real: np.ndarray, synthetic: np.ndarray) -> dict[str, float]:
    """Distance (rad, Euclidean over the 20 angles) from each real sample to its
    nearest synthetic one: median, 90th percentile and max."""
    from scipy.spatial import cKDTree

    real = np.asarray(real, dtype=float)
    synthetic = np.asarray(synthetic, dtype=float)
    for name, a in (("real", real), ("synthetic", synthetic)):
        if a.ndim != 2 or a.shape[1] != len(NAMES) or a.shape[0] == 0:
            raise ValueError(f"{name}: expected a non-empty (N, {len(NAMES)}) array, got {a.shape}")
    d, _ = cKDTree(synthetic).query(real, k=1)
    return {
        "median_rad": float(np.median(d)),
        "p90_rad": float(np.percentile(d, 90)),
        "max_rad": float(d.max()),
    }
