"""Resampling for particle filters, as pure functions ``(weights, rng) -> indexes``.

After filterpy's ``monte_carlo.resampling``, with the ``cumsum[-1] = 1`` guard
that protects against round-off leaving the last bin short.
"""

from __future__ import annotations

import numpy as np


def normalised_weights(log_weights: np.ndarray, temperature: float = 1.0) -> np.ndarray:
    """(N,) log weights -> (N,) weights summing to 1 (log-sum-exp; -inf allowed).

    If every log weight is -inf, the weights are uniform.
    """
    lw = np.asarray(log_weights, dtype=float) / temperature
    if lw.ndim != 1 or lw.size == 0:
        raise ValueError(f"log_weights: expected a non-empty (N,) array, got shape {lw.shape}")
    if np.any(np.isnan(lw)):
        raise ValueError("log_weights: NaN")
    m = lw.max()
    if not np.isfinite(m):
        return np.full(lw.size, 1.0 / lw.size)
    w = np.exp(lw - m)
    return w / w.sum()


def _cumsum(weights: np.ndarray) -> np.ndarray:
    w = np.asarray(weights, dtype=float)
    if w.ndim != 1 or w.size == 0 or np.any(w < 0) or not np.isfinite(w).all() or w.sum() <= 0:
        raise ValueError("weights: expected a non-empty (N,) array of non-negative finite weights")
    c = np.cumsum(w / w.sum())
    c[-1] = 1.0
    return c


def systematic_resample(weights: np.ndarray, rng: np.random.Generator, n: int | None = None):
    """(N,) weights -> (n,) indexes; one uniform offset, evenly spaced positions."""
    c = _cumsum(weights)
    n = len(c) if n is None else n
    positions = (rng.random() + np.arange(n)) / n
    return np.searchsorted(c, positions, side="right")


def multinomial_resample(weights: np.ndarray, rng: np.random.Generator, n: int | None = None):
    """(N,) weights -> (n,) indexes drawn independently."""
    c = _cumsum(weights)
    n = len(c) if n is None else n
    return np.searchsorted(c, rng.random(n), side="right")


def effective_sample_size(weights: np.ndarray) -> float:
    w = np.asarray(weights, dtype=float)
    return float(1.0 / np.sum((w / w.sum()) ** 2))
