"""Nelder-Mead simplex search from Python (paper Sec. 3; DESIGN.md item 6).

All three functions run the same C++ engine the tracker uses
(``cpp/src/nelder_mead.cpp``):

- :func:`nelder_mead` over a Python callable (one search, the GIL is held while
  ``fun`` runs: for tests and experiments, slow is fine);
- :func:`nelder_mead_batch` and :func:`two_stage_nelder_mead_batch` over a
  built-in C++ test objective, ``M`` simplices on several threads with the GIL
  released (the tracker's own batched calls use its C++ likelihood instead).

The continuous search reproduces ``scipy.optimize.minimize(method="Nelder-Mead")``
step for step given the same initial simplex and coefficients; it stops on the
paper's Eq. 3 (``sum_j ||x_j^k - x_j^{k+1}||^2 < eps``) rather than scipy's
xatol/fatol, and ``nit`` counts iterations done (scipy's starts at 1).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from . import _core

__all__ = [
    "NelderMeadResult",
    "TwoStageResult",
    "coefficients",
    "make_initial_simplex",
    "nelder_mead",
    "nelder_mead_batch",
    "two_stage_nelder_mead_batch",
]

NelderMeadResult = _core.NelderMeadResult
TwoStageResult = _core.TwoStageResult
make_initial_simplex = _core.make_initial_simplex


def coefficients(
    kind: str | Sequence[float] = "standard", n: int | None = None
) -> tuple[float, float, float, float]:
    """(rho, chi, psi, sigma): "standard" (1, 2, 0.5, 0.5), "adaptive" (Gao & Han,
    needs ``n``), or an explicit 4-sequence."""
    if isinstance(kind, str):
        if kind == "standard":
            return (1.0, 2.0, 0.5, 0.5)
        if kind == "adaptive":
            if n is None or n < 1:
                raise ValueError(f"coefficients: 'adaptive' needs the dimension n >= 1, got {n}")
            return (1.0, 1.0 + 2.0 / n, 0.75 - 1.0 / (2.0 * n), 1.0 - 1.0 / n)
        raise ValueError(
            f"coefficients: expected 'standard', 'adaptive' or (rho, chi, psi, sigma), got {kind!r}"
        )
    values = tuple(float(c) for c in kind)
    if len(values) != 4:
        raise ValueError(
            f"coefficients: expected 4 values (rho, chi, psi, sigma), got {len(values)}"
        )
    return values  # type: ignore[return-value]


def _simplex_dim(initial_simplex) -> int:
    s = np.asarray(initial_simplex)
    if s.ndim < 2:
        raise ValueError(f"initial_simplex: expected shape (n+1, n), got {s.shape}")
    return int(s.shape[-1])


def nelder_mead(
    fun: Callable[[np.ndarray], float],
    initial_simplex,
    *,
    coef: str | Sequence[float] = "standard",
    eps: float = 1e-10,
    max_iter: int = 1000,
    feasible: _core.FeasibleSpace | None = None,
    finger_offset: int = 0,
    reseed_degenerate: bool = True,
    memoize: bool = True,
    stop_at_shrink: bool = False,
) -> NelderMeadResult:
    """Minimise ``fun`` from ``initial_simplex`` (n+1, n).

    ``feasible`` turns on the discrete search NM^d: every new vertex's entries
    ``[finger_offset : finger_offset + feasible.dim]`` are replaced by their
    nearest sample in the feasible space. Returns an object with ``x``, ``fun``,
    ``nit``, ``nfev``, ``simplex`` (best first), ``fvals``, ``centroid`` (Eq. 4),
    ``converged`` (Eq. 3 met before ``max_iter``), ``reseeds`` and ``cached``.

    With ``feasible`` over the whole vector (``finger_offset`` 0, n = ``feasible.dim``)
    ``fun`` is called once per sample and its value remembered for the rest of the
    search (``cached`` counts the reuses); pass ``memoize=False`` if ``fun`` is not a
    function of x alone.

    ``stop_at_shrink`` ends the search where it would shrink (both contractions
    failed) instead: ``converged`` stays False, ``shrinks`` is 0.
    """
    if not callable(fun):
        raise TypeError(f"fun: expected a callable, got {type(fun).__name__}")
    rho, chi, psi, sigma = coefficients(coef, _simplex_dim(initial_simplex))
    return _core._nelder_mead(
        fun,
        initial_simplex,
        feasible,
        int(finger_offset),
        float(eps),
        int(max_iter),
        rho,
        chi,
        psi,
        sigma,
        bool(reseed_degenerate),
        bool(memoize),
        bool(stop_at_shrink),
    )


def nelder_mead_batch(
    objective: str,
    initial_simplices,
    *,
    coef: str | Sequence[float] = "standard",
    eps: float = 1e-10,
    max_iter: int = 1000,
    feasible: _core.FeasibleSpace | None = None,
    finger_offset: int = 0,
    reseed_degenerate: bool = True,
    num_threads: int = 0,
) -> list[NelderMeadResult]:
    """M independent searches of the built-in objective ``objective`` ("sphere",
    "quadratic", "rosenbrock", "griewank", "shekel", "six_hump_camel") from
    ``initial_simplices`` (M, n+1, n), in parallel; equal to M single runs."""
    rho, chi, psi, sigma = coefficients(coef, _simplex_dim(initial_simplices))
    return _core._nelder_mead_batch(
        objective,
        initial_simplices,
        feasible,
        int(finger_offset),
        float(eps),
        int(max_iter),
        rho,
        chi,
        psi,
        sigma,
        bool(reseed_degenerate),
        int(num_threads),
    )


def two_stage_nelder_mead_batch(
    objective: str,
    initial_simplices,
    feasible: _core.FeasibleSpace,
    *,
    finger_offset: int = 0,
    coef: str | Sequence[float] = "standard",
    eps_discrete: float = 1e-6,
    eps_continuous: float = 1e-10,
    max_iter_discrete: int = 200,
    max_iter_continuous: int = 1000,
    reseed_degenerate: bool = True,
    num_threads: int = 0,
) -> list[TwoStageResult]:
    """Eq. 2 for M simplices: NM^d on ``feasible`` then NM^c (stricter ``eps``)
    from the simplex NM^d converged to. Each result has ``.discrete`` and
    ``.continuous`` (a :class:`NelderMeadResult`), ``.nit`` and ``.nfev``."""
    rho, chi, psi, sigma = coefficients(coef, _simplex_dim(initial_simplices))
    return _core._two_stage_nelder_mead_batch(
        objective,
        initial_simplices,
        feasible,
        int(finger_offset),
        float(eps_discrete),
        float(eps_continuous),
        int(max_iter_discrete),
        int(max_iter_continuous),
        rho,
        chi,
        psi,
        sigma,
        bool(reseed_degenerate),
        int(num_threads),
    )
