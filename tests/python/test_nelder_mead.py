"""NM^c against scipy's Nelder-Mead step for step; known minima; NM^d on Psi;
two-stage; batched = serial; bad input."""

import handtrack
import numpy as np
import pytest
from scipy.optimize import minimize, rosen


def scipy_simplex(fun, s0, k, adaptive=False):
    """scipy's simplex after k iterations (its nit starts at 1: maxiter = k + 1)."""
    r = minimize(
        fun,
        s0[0],
        method="Nelder-Mead",
        options={
            "initial_simplex": s0,
            "maxiter": k + 1,
            "maxfev": 10**9,
            "xatol": 0.0,
            "fatol": 0.0,
            "adaptive": adaptive,
        },
    )
    # With xatol = fatol = 0 scipy still stops once the simplex has collapsed to
    # one point (max |sim[1:] - sim[0]| <= 0); its nfev is then lower than ours,
    # which keeps iterating on the same point. None marks that case.
    return r.final_simplex[0], r.final_simplex[1], (r.nfev if r.nit == k + 1 else None)


@pytest.mark.parametrize("n", [2, 5, 10])
@pytest.mark.parametrize("adaptive", [False, True])
def test_continuous_matches_scipy_on_rosenbrock(n, adaptive):
    rng = np.random.default_rng(n)
    x0 = rng.uniform(-1.5, 1.5, n)
    s0 = handtrack.make_initial_simplex(x0, rng.uniform(0.1, 0.5, n))
    for k in (1, 5, 40, 200, 600):
        ref_s, ref_f, ref_nfev = scipy_simplex(rosen, s0, k, adaptive)
        r = handtrack.nelder_mead(
            rosen, s0, coef="adaptive" if adaptive else "standard", eps=0.0, max_iter=k
        )
        assert r.nit == k
        np.testing.assert_allclose(r.simplex, ref_s, rtol=0, atol=1e-10, err_msg=f"k={k}")
        np.testing.assert_allclose(r.fvals, ref_f, rtol=0, atol=1e-10)
        assert ref_nfev is None or r.nfev == ref_nfev


def test_cpp_rosenbrock_equals_scipy_rosen_and_batched_matches_python():
    rng = np.random.default_rng(5)
    for _ in range(10):
        x = rng.normal(size=7)
        assert handtrack._core.test_objective("rosenbrock", x) == pytest.approx(rosen(x), rel=1e-14)
    s0 = np.stack(
        [handtrack.make_initial_simplex(rng.normal(size=5), np.full(5, 0.3)) for _ in range(6)]
    )
    batch = handtrack.nelder_mead_batch("rosenbrock", s0, eps=0.0, max_iter=300, num_threads=2)
    for s, b in zip(s0, batch):
        one = handtrack.nelder_mead(rosen, s, eps=0.0, max_iter=300)
        np.testing.assert_allclose(b.simplex, one.simplex, rtol=0, atol=1e-12)
        ref_s, _, _ = scipy_simplex(rosen, s, 300)
        np.testing.assert_allclose(b.simplex, ref_s, rtol=0, atol=1e-10)


def test_known_minima():
    # Six-hump camel: two global minima -1.0316 at +-(0.0898, -0.7126).
    r = handtrack.nelder_mead(
        lambda x: handtrack._core.test_objective("six_hump_camel", x),
        handtrack.make_initial_simplex(np.array([0.5, -0.5]), np.array([0.2, 0.2])),
        eps=1e-24,
        max_iter=2000,
    )
    assert r.converged and r.fun == pytest.approx(-1.0316284534898774, abs=1e-9)
    # Griewank 10-D from several starts, restarting from the result (batched).
    rng = np.random.default_rng(11)
    x = rng.uniform(-2, 2, (4, 10))
    for _ in range(4):
        s0 = np.stack([handtrack.make_initial_simplex(xi, np.full(10, 1.0)) for xi in x])
        res = handtrack.nelder_mead_batch(
            "griewank", s0, coef="adaptive", eps=1e-24, max_iter=20000
        )
        x = np.stack([r.x for r in res])
    assert max(r.fun for r in res) < 1e-8
    # Shekel (m = 10): -10.5364 at about (4, 4, 4, 4).
    s0 = handtrack.make_initial_simplex(np.full(4, 3.0), np.full(4, 1.0))[None]
    (sh,) = handtrack.nelder_mead_batch("shekel", s0, eps=1e-24, max_iter=5000)
    assert sh.fun == pytest.approx(-10.5364, abs=1e-4)
    np.testing.assert_allclose(sh.x, 4.0, atol=0.01)


def test_discrete_vertices_are_members_of_psi_and_two_stage_not_worse():
    rng = np.random.default_rng(3)
    psi = rng.uniform(-3, 3, (4000, 6))
    fs = handtrack.FeasibleSpace(psi)
    seen = []

    def f(x):
        seen.append(x.copy())
        return handtrack._core.test_objective("quadratic", x)

    s0 = rng.uniform(-2, 2, (7, 6))
    r = handtrack.nelder_mead(f, s0, feasible=fs, eps=1e-8, max_iter=300)
    assert len(seen) == r.nfev
    members = {tuple(row) for row in psi}
    assert all(tuple(x) in members for x in seen)
    assert all(tuple(v) in members for v in r.simplex)
    assert len({tuple(v) for v in r.simplex}) == 7  # no coinciding vertices
    s0s = rng.uniform(-2, 2, (8, 7, 6))
    for t in handtrack.two_stage_nelder_mead_batch("quadratic", s0s, fs):
        assert t.continuous.fun <= t.discrete.fun
        assert t.continuous.fun < 1e-8
        assert t.nfev == t.discrete.nfev + t.continuous.nfev


def test_discrete_search_calls_fun_once_per_sample():
    rng = np.random.default_rng(5)
    fs = handtrack.FeasibleSpace(rng.uniform(-2, 2, (3000, 5)))
    s0 = rng.uniform(-1.5, 1.5, (6, 5))
    calls = {True: [], False: []}
    runs = {}
    for memoize in (True, False):

        def f(x, log=calls[memoize]):
            log.append(tuple(x))
            return float(rosen(x))

        runs[memoize] = handtrack.nelder_mead(
            f, s0, feasible=fs, eps=1e-12, max_iter=300, memoize=memoize
        )
    memo, plain = runs[True], runs[False]
    np.testing.assert_array_equal(memo.simplex, plain.simplex)
    np.testing.assert_array_equal(memo.fvals, plain.fvals)
    assert memo.nit == plain.nit and plain.cached == 0
    assert len(calls[True]) == memo.nfev == len(set(calls[True]))  # each sample once
    assert len(calls[False]) == plain.nfev == memo.nfev + memo.cached > memo.nfev
    assert set(calls[False]) == set(calls[True])


def test_batched_two_stage_equals_one_at_a_time():
    rng = np.random.default_rng(4)
    fs = handtrack.FeasibleSpace(rng.uniform(-2, 2, (3000, 8)))
    s0 = rng.uniform(-1.5, 1.5, (7, 9, 8))
    runs = [
        handtrack.two_stage_nelder_mead_batch("rosenbrock", s0, fs, num_threads=t) for t in (1, 2)
    ]
    singles = [handtrack.two_stage_nelder_mead_batch("rosenbrock", s[None], fs)[0] for s in s0]
    for a, b, c in zip(runs[0], runs[1], singles):
        for x in (b, c):
            np.testing.assert_array_equal(a.continuous.simplex, x.continuous.simplex)
            np.testing.assert_array_equal(a.discrete.simplex, x.discrete.simplex)
            assert a.nfev == x.nfev and a.continuous.converged == x.continuous.converged


def test_result_fields():
    s0 = handtrack.make_initial_simplex(np.zeros(3), np.full(3, 0.5))
    r = handtrack.nelder_mead(lambda x: float(np.sum((x - 1) ** 2)), s0, eps=1e-20, max_iter=3000)
    assert r.converged and r.nit < 3000
    np.testing.assert_allclose(r.x, 1.0, atol=1e-5)
    assert r.simplex.shape == (4, 3) and r.fvals.shape == (4,)
    np.testing.assert_allclose(r.centroid, r.simplex.mean(axis=0))  # Eq. 4
    assert r.fun == r.fvals[0] == min(r.fvals)


def test_bad_input():
    s0 = handtrack.make_initial_simplex(np.zeros(2), np.ones(2))
    with pytest.raises(ValueError, match=r"initial_simplex: expected shape \(n\+1, n\)"):
        handtrack.nelder_mead(np.sum, np.zeros((2, 2)))
    bad = s0.copy()
    bad[1, 1] = np.nan
    with pytest.raises(ValueError, match="initial_simplex: expected finite"):
        handtrack.nelder_mead(np.sum, bad)
    with pytest.raises(ValueError, match="fun: expected a scalar"):
        handtrack.nelder_mead(lambda x: x, s0)
    with pytest.raises(TypeError, match="fun: expected a callable"):
        handtrack.nelder_mead(3, s0)
    with pytest.raises(ZeroDivisionError):  # the callable's own error propagates
        handtrack.nelder_mead(lambda x: 1 / 0, s0)
    with pytest.raises(ValueError, match="coefficients"):
        handtrack.nelder_mead(np.sum, s0, coef="fast")
    with pytest.raises(ValueError, match="psi"):
        handtrack.nelder_mead(np.sum, s0, coef=(1, 2, 1.5, 0.5))
    fs = handtrack.FeasibleSpace(np.zeros((4, 3)))
    with pytest.raises(ValueError, match="finger_offset"):
        handtrack.nelder_mead(np.sum, s0, feasible=fs)
    with pytest.raises(ValueError, match="name: expected one of"):
        handtrack.nelder_mead_batch("nope", s0[None])
    with pytest.raises(ValueError, match=r"initial_simplices: expected shape \(M, n\+1, n\)"):
        handtrack.nelder_mead_batch("sphere", s0)
    with pytest.raises(ValueError, match="steps"):
        handtrack.make_initial_simplex(np.zeros(2), np.zeros(2))


def _nelder_mead_shrinks(fun, s0, k, adaptive, stop_at_shrink=False):
    """scipy's Nelder-Mead loop written out in numpy, counting its shrink steps (scipy
    does not report them); the final simplex is checked against scipy's below. With
    ``stop_at_shrink`` it returns (simplex, iterations done) where it would first shrink."""
    n = s0.shape[1]
    rho, chi, psi, sigma = (
        (1, 1 + 2 / n, 0.75 - 1 / (2 * n), 1 - 1 / n) if adaptive else (1, 2, 0.5, 0.5)
    )
    sim = s0.copy()
    fsim = np.array([fun(x) for x in sim])
    order = np.argsort(fsim, kind="stable")
    sim, fsim = sim[order], fsim[order]
    shrinks = 0
    for it in range(k):
        xbar = np.add.reduce(sim[:-1], 0) / n
        xr = (1 + rho) * xbar - rho * sim[-1]
        fxr = fun(xr)
        shrink = False
        if fxr < fsim[0]:
            xe = (1 + rho * chi) * xbar - rho * chi * sim[-1]
            fxe = fun(xe)
            sim[-1], fsim[-1] = (xe, fxe) if fxe < fxr else (xr, fxr)
        elif fxr < fsim[-2]:
            sim[-1], fsim[-1] = xr, fxr
        elif fxr < fsim[-1]:
            xc = (1 + psi * rho) * xbar - psi * rho * sim[-1]
            fxc = fun(xc)
            if fxc <= fxr:
                sim[-1], fsim[-1] = xc, fxc
            else:
                shrink = True
        else:
            xcc = (1 - psi) * xbar + psi * sim[-1]
            fxcc = fun(xcc)
            if fxcc < fsim[-1]:
                sim[-1], fsim[-1] = xcc, fxcc
            else:
                shrink = True
        if shrink and stop_at_shrink:
            return sim, it
        if shrink:
            shrinks += 1
            for j in range(1, n + 1):
                sim[j] = sim[0] + sigma * (sim[j] - sim[0])
                fsim[j] = fun(sim[j])
        order = np.argsort(fsim, kind="stable")
        sim, fsim = sim[order], fsim[order]
    return (sim, k) if stop_at_shrink else (sim, shrinks)


@pytest.mark.parametrize("adaptive", [False, True])
def test_shrink_steps_are_counted(adaptive):
    """NelderMeadResult.shrinks equals the shrinks of scipy's loop written out (whose
    simplex equals scipy's own); NM^d reports its own, and run_stage both stages'."""
    rng = np.random.default_rng(7)
    total = 0
    for n in (2, 5, 10):
        s0 = handtrack.make_initial_simplex(rng.uniform(-1.5, 1.5, n), rng.uniform(0.1, 0.5, n))
        k = 300
        ref_sim, ref_shrinks = _nelder_mead_shrinks(rosen, s0, k, adaptive)
        np.testing.assert_allclose(ref_sim, scipy_simplex(rosen, s0, k, adaptive)[0], atol=1e-10)
        coef = "adaptive" if adaptive else "standard"
        r = handtrack.nelder_mead(rosen, s0, coef=coef, eps=0.0, max_iter=k)
        np.testing.assert_allclose(r.simplex, ref_sim, rtol=0, atol=1e-10)
        assert r.shrinks == ref_shrinks, (n, r.shrinks, ref_shrinks)
        total += ref_shrinks
    assert total > 0  # the comparison saw shrinks


@pytest.mark.parametrize("adaptive", [False, True])
def test_stop_at_shrink_ends_where_the_first_shrink_would_be(adaptive):
    """stop_at_shrink: the search ends, unconverged and without a shrink, at the
    iteration and simplex where scipy's loop (written out) first shrinks."""
    rng = np.random.default_rng(8)
    coef = "adaptive" if adaptive else "standard"
    stopped = 0
    for n in (2, 5, 10):
        s0 = handtrack.make_initial_simplex(rng.uniform(-1.5, 1.5, n), rng.uniform(0.1, 0.5, n))
        ref_sim, ref_nit = _nelder_mead_shrinks(rosen, s0, 3000, adaptive, stop_at_shrink=True)
        r = handtrack.nelder_mead(rosen, s0, coef=coef, eps=0.0, max_iter=3000, stop_at_shrink=True)
        full = handtrack.nelder_mead(rosen, s0, coef=coef, eps=0.0, max_iter=3000)
        assert r.nit == ref_nit and r.shrinks == 0 and not r.converged, (n, r.nit, ref_nit)
        np.testing.assert_allclose(r.simplex, ref_sim, rtol=0, atol=1e-10)
        if ref_nit < 3000:  # it stopped: the full search went on to shrink
            stopped += 1
            assert full.shrinks > 0 and r.nfev < full.nfev
        else:  # it never shrinks: the same search
            assert full.shrinks == 0 and r.nfev == full.nfev
    assert stopped >= 2
