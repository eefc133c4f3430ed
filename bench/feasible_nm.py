"""Benchmark: [theta]+ queries per second and recall@1 for each FeasibleSpace index
choice, on the real glove set (deduplicated, in limits) and on a 200,000-sample
synthetic set, near the samples and (glove set) where NM^d asks: reflections,
expansions and contractions of simplices of glove samples; Nelder-Mead overhead
per iteration in 20-D; synthetic coverage; the finger simplices' neighbourhoods
(FeasibleSpace.nearest_set).

    python bench/feasible_nm.py [--data ../shared/data] [--queries 20000] [--nearest-set-only]

The last line printed is one JSON object of named figures.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import handtrack
import numpy as np
from handtrack import glove, synthetic_glove
from scipy.spatial import cKDTree

REPO = Path(__file__).resolve().parents[1]


def queries_near(samples, n, rng):
    """Tracker-like queries: samples perturbed by ~3 degrees per joint."""
    return samples[rng.choice(samples.shape[0], n)] + rng.normal(0, 0.05, (n, samples.shape[1]))


def nm_queries(samples, n, rng, neighbours=3000):
    """Where NM^d projects: x_c + a (x_c - x_h) for a in (1, 2, 0.5, -0.5), on simplices
    of a glove sample and 20 samples drawn from its `neighbours` nearest (the
    tracker's finger simplices), x_h a random vertex, x_c the others' centroid.
    Off the data these cost ~7x a query near it (BENCHMARKS.md, session 19)."""
    tree = cKDTree(samples)
    out = []
    for i in rng.choice(samples.shape[0], n // 4):
        near = tree.query(samples[i], k=neighbours)[1]
        v = samples[np.r_[i, rng.choice(near, 20, replace=False)]]
        h = rng.integers(21)
        c = (v.sum(0) - v[h]) / 20
        out += [c + a * (c - v[h]) for a in (1.0, 2.0, 0.5, -0.5)]
    return np.array(out)


def best_time(fn, repeat=3):
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def bench_index(name, samples, q, figures):
    t_ref = best_time(lambda: cKDTree(samples).query(q, k=1), repeat=1)
    tree = cKDTree(samples)
    truth = tree.query(q, k=1)[1]
    t_ck = best_time(lambda: tree.query(q, k=1, workers=1))
    figures[f"ckdtree_queries_per_s_1core_{name}"] = len(q) / t_ck
    print(
        f"[{name}] N={len(samples)}  cKDTree: {len(q) / t_ck:,.0f} q/s (build+query {t_ref:.2f}s)"
    )
    # "kdtree": the default, the main tree plus the principal-axes tree for k = 1
    # (the same answers); "kdtree_main_only": the main tree alone.
    configs = [
        ("kdtree", {}),
        ("kdtree", {"principal_leaf_max_size": 0}),
        *(("randomized", {"trees": 4, "checks": c}) for c in (32, 128, 512)),
    ]
    for index, kw in configs:
        t0 = time.perf_counter()
        fs = handtrack.FeasibleSpace(samples, index=index, **kw)
        build = time.perf_counter() - t0
        t1 = best_time(lambda fs=fs: fs.nearest(q, num_threads=1))
        t2 = best_time(lambda fs=fs: fs.nearest(q, num_threads=2))
        recall = float(np.mean(fs.nearest(q) == truth))
        if index == "kdtree":
            label = "kdtree_main_only" if kw else "kdtree"
        else:
            label = f"randomized_t{kw['trees']}_c{kw['checks']}"
        figures[f"queries_per_s_1core_{name}_{label}"] = len(q) / t1
        figures[f"recall_at_1_{name}_{label}"] = recall
        print(
            f"  {label:24s} build {build:6.2f}s  1 core {len(q) / t1:>10,.0f} q/s  "
            f"2 threads {len(q) / t2:>10,.0f} q/s  recall@1 {recall:.4f}"
        )


def bench_nearest_set(samples, rng, figures, rounds=40):
    """The finger simplices' neighbourhoods: the k nearest samples of 25 particles'
    theta (tracker-like queries), by FeasibleSpace.nearest_set against what the
    tracker did before session 21: one float32 BLAS product + numpy argpartition
    (its order depends on the CPU's kernels). Median of interleaved rounds."""
    fs = handtrack.FeasibleSpace(samples)
    q = queries_near(samples, 25, rng)
    s32 = samples.astype(np.float32)
    sq = np.einsum("ij,ij->i", s32, s32)
    for k in (3000, 20000):

        def reference(k=k):
            d = sq[None, :] - 2.0 * (q.astype(np.float32) @ s32.T)
            return np.argpartition(d, k - 1, axis=1)[:, :k]

        runs = {
            "numpy": reference,
            "1core": lambda k=k: fs.nearest_set(q, k, num_threads=1),
            "2threads": lambda k=k: fs.nearest_set(q, k, num_threads=2),
        }
        times = {name: [] for name in runs}
        for _ in range(rounds):
            for name, fn in runs.items():
                times[name].append(best_time(fn, repeat=1))
        ms = {name: float(np.median(t)) * 1e3 for name, t in times.items()}
        same = np.array_equal(np.sort(reference(), axis=1), fs.nearest_set(q, k))
        for name, v in ms.items():
            figures[f"nearest_set_ms_25x{k}_{name}"] = v
        print(
            f"nearest_set, 25 queries, k={k}: numpy product+argpartition {ms['numpy']:.2f} ms, "
            f"ours 1 core {ms['1core']:.2f} ms, 2 threads {ms['2threads']:.2f} ms "
            f"({ms['numpy'] / ms['2threads']:.2f}x); same sets: {same}"
        )


def bench_nm(figures):
    """Per-iteration cost in 20-D on the sphere: 2000 searches of 300 iterations
    from random starts (the tracker's regime: mostly reflections, ~1.4 evaluations
    per iteration). The sphere (20 multiply-adds) is included: an upper bound."""
    n, m, iters = 20, 2000, 300
    rng = np.random.default_rng(5)
    s0 = np.stack(
        [handtrack.make_initial_simplex(rng.uniform(-1, 1, n), np.full(n, 0.3)) for _ in range(m)]
    )
    handtrack.nelder_mead_batch("sphere", s0[:10], eps=0.0, max_iter=iters, num_threads=1)
    t = best_time(
        lambda: handtrack.nelder_mead_batch("sphere", s0, eps=0.0, max_iter=iters, num_threads=1)
    )
    res = handtrack.nelder_mead_batch("sphere", s0, eps=0.0, max_iter=iters, num_threads=1)
    nit = sum(r.nit for r in res)
    nfev = sum(r.nfev for r in res)
    figures["nm_ns_per_iter_20d_incl_trivial_objective"] = t / nit * 1e9
    figures["nm_evals_per_iter_20d"] = nfev / nit
    print(f"NM 20-D sphere: {t / nit * 1e9:.0f} ns/iteration ({nfev / nit:.2f} evals/iter)")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=REPO / ".." / "shared" / "data")
    ap.add_argument("--queries", type=int, default=20_000)
    ap.add_argument(
        "--nearest-set-only", action="store_true", help="only the neighbourhood benchmark"
    )
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    figures: dict[str, float] = {}

    real, reports = glove.load_feasible_samples(args.data)
    if args.nearest_set_only:
        bench_nearest_set(real, rng, figures)
        print(json.dumps({k: round(v, 4) for k, v in figures.items()}))
        return
    for rep in reports:
        print(rep)
    figures["glove_rows_read"] = sum(r.rows_read for r in reports if r.source != "all")
    figures["glove_rows_kept"] = int(real.shape[0])
    figures["glove_duplicates_dropped"] = sum(r.duplicates_dropped for r in reports)
    figures["glove_out_of_limit_dropped"] = sum(r.out_of_limit_dropped for r in reports)

    bench_index("glove", real, queries_near(real, args.queries, rng), figures)
    bench_index("glove_nm", real, nm_queries(real, args.queries // 4, rng), figures)
    big = synthetic_glove.generate(200_000, rng=np.random.default_rng(1))
    bench_index("synthetic200k", big, queries_near(big, args.queries, rng), figures)
    figures["recall_at_1_default"] = figures["recall_at_1_glove_kdtree"]
    figures["queries_per_s_1core_glove"] = figures["queries_per_s_1core_glove_kdtree"]

    syn = synthetic_glove.generate(50_000, rng=np.random.default_rng(2))
    cov = synthetic_glove.coverage(real, syn)
    uni = np.random.default_rng(3).uniform(glove.FINGER_LOWER, glove.FINGER_UPPER, (50_000, 20))
    cov_uni = synthetic_glove.coverage(real, uni)
    nn_real = cKDTree(real).query(real, k=2)[0][:, 1]
    print(f"synthetic coverage of the real set (50k synthetic): {cov}")
    print(f"  uniform-in-limits baseline: {cov_uni}")
    print(f"  real set's own nearest-neighbour median: {np.median(nn_real):.3f} rad")
    figures["synthetic_coverage_median_rad"] = cov["median_rad"]
    figures["synthetic_coverage_p90_rad"] = cov["p90_rad"]
    figures["uniform_coverage_median_rad"] = cov_uni["median_rad"]
    figures["real_nn_median_rad"] = float(np.median(nn_real))

    bench_nearest_set(real, rng, figures)
    bench_nm(figures)
    print(json.dumps({k: round(v, 4) if isinstance(v, float) else v for k, v in figures.items()}))


if __name__ == "__main__":
    main()
