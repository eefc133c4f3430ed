"""The feasible configuration space Psi (paper Sec. 2) from Python.

``FeasibleSpace`` is the C++ class (FLANN kd-tree over the samples); this module
adds the one-call construction from recordings or the synthetic generator.
"""

from __future__ import annotations

from . import _core
from .glove import CleanReport, load_feasible_samples

__all__ = ["FeasibleSpace", "build_feasible_space"]

FeasibleSpace = _core.FeasibleSpace


def build_feasible_space(
    data_dir=None,
    *,
    index: str = "kdtree",
    trees: int = 4,
    checks: int = 128,
    synthetic_size: int = 50_000,
    seed: int = 0,
    dip_coupling: float = 0.0,
) -> tuple[FeasibleSpace, list[CleanReport]]:
    """Psi over the deduplicated, in-limit glove recordings under ``data_dir`` or,
    with ``data_dir=None``, over ``synthetic_size`` synthetic samples from ``seed``.
    ``dip_coupling`` > 0 adds DIP-coupled copies of the recordings (``glove.couple_dip``).
    Returns the space and the per-source reports of dropped rows."""
    samples, reports = load_feasible_samples(
        data_dir, synthetic_size=synthetic_size, seed=seed, dip_coupling=dip_coupling
    )
    return FeasibleSpace(samples, index=index, trees=trees, checks=checks), reports
