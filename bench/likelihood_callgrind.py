"""Small driver for profiling full likelihood evaluations under callgrind.

The scene and states of bench/likelihood.py (320x240 by default, K = 200),
evaluated on one thread. Rendering the scene is slow under valgrind, so it is
rendered once natively and cached (--cache); the run under valgrind loads it.

    python bench/likelihood_callgrind.py --cache /tmp/scene.npz          # render, cache
    valgrind --tool=callgrind --toggle-collect='*HandEvaluator::evaluate*' \\
        --callgrind-out-file=/tmp/cg.out \\
        .venv/bin/python bench/likelihood_callgrind.py --cache /tmp/scene.npz
    callgrind_annotate /tmp/cg.out | head -40     # total Ir / --states = instr/eval

--circle-points M caps the points per cap circle (default 16);
--circle-tolerance T: each frustum takes the fewest points that keep its cap
polygons within T px of the circles (default 0.25, the config's; 0: always
M points).
--config NAME|PATH evaluates as that tracker configuration's search does (its
samples, cap polygons, XOR row step, gating, inset and edge table; the table is
built on the first evaluation, outside --toggle-collect's function).
--general-hull evaluates with ProjectionConfig.general_hull (the sort +
monotone-chain outline for frustums) for a before/after in the same tree.
--hold-global perturbs the fingers only (a finger search's states);
--no-reuse-solids turns ProjectionConfig.reuse_solids off (what reusing saves).
--flann-between evaluates the states one at a time with an exact nearest-sample query
of the glove set (../shared/data) between them, at the kind of point NM^d asks about
(a sample moved 0.3 of the way past another): what the finger stage does. With the
cache simulation it shows what the queries do to the evaluations' caches:

    valgrind --tool=callgrind --cache-sim=yes --D1=32768,8,64 --LL=524288,8,64 \\
        --toggle-collect='*HandEvaluator::evaluate*' .venv/bin/python \\
        bench/likelihood_callgrind.py --cache /tmp/scene.npz --states 300 --hold-global \\
        --one-at-a-time | --flann-between    # LL misses / 300: L2 (512 KiB, Zen 3) misses
                                             # per evaluation, without / with the queries
"""

from __future__ import annotations

import argparse
import os
import sys

import handtrack as ht
import numpy as np
from handtrack import _core

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import likelihood as bench  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--cache", required=True, help="npz with the rendered scene (made if absent)"
    )
    parser.add_argument("--states", type=int, default=2000)
    parser.add_argument("--size", default="320x240")
    parser.add_argument("--K", type=int, default=200)
    parser.add_argument("--general-hull", action="store_true")
    parser.add_argument("--hold-global", action="store_true", help="perturb the fingers only")
    parser.add_argument("--no-reuse-solids", action="store_true")
    parser.add_argument("--flann-between", action="store_true", help="a kd-tree query between")
    parser.add_argument("--one-at-a-time", action="store_true", help="as --flann-between, no query")
    parser.add_argument(
        "--config",
        help="a TrackerConfig (name or path): its search's projection and likelihood "
        "(samples, cap polygons, XOR rows, gating, inset, edge table) instead of the defaults",
    )
    parser.add_argument("--circle-points", type=int, default=16, help="points per cap circle")
    parser.add_argument(
        "--circle-tolerance",
        type=float,
        default=None,
        help="ProjectionConfig.circle_tolerance_px (default: the config's, 0.25; 0: always M)",
    )
    args = parser.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    if not os.path.exists(args.cache):
        np.savez(args.cache, **render_scene(size, args.K))
        print(f"cached the scene in {args.cache}")
        return
    data = np.load(args.cache)
    img, mask, x = data["image"], data["mask"], data["x"]
    model = ht.HandModel(ht.HandShape(bench.synth.HAND_LENGTH_MM))
    pc = ht.ProjectionConfig()
    pc.num_samples = args.K
    pc.general_hull = args.general_hull
    pc.reuse_solids = not args.no_reuse_solids
    pc.circle_points = args.circle_points
    if args.circle_tolerance is not None:
        pc.circle_tolerance_px = args.circle_tolerance
    lc = ht.LikelihoodConfig()
    if args.config:
        from handtrack.config import TrackerConfig

        cfg = TrackerConfig.load(args.config)
        pc, lc = cfg.projection_config(), cfg.likelihood_config()
    proj = ht.Projector(model, bench.synth.make_camera(size), pc)
    skin = ht.SkinModel()
    skin.learn(img, mask)
    obs = ht.Observation.from_frame(img, skin=skin)
    states = bench.perturbed(x, args.states, np.random.default_rng(1))
    if args.hold_global:
        states[:, :6] = x[:6]
    ev = _core.HandEvaluator(proj, lc)
    if args.flann_between or args.one_at_a_time:
        from handtrack.config import TrackerConfig
        from handtrack.pipeline import load_feasible_space

        # Loaded for --one-at-a-time too, so that both runs hold the same memory.
        psi = load_feasible_space(TrackerConfig(), seed=0)
        samples = np.asarray(psi.samples)
        rng = np.random.default_rng(2)
        i, j = rng.integers(0, len(samples), (2, len(states)))
        queries = samples[i] + 0.3 * (samples[i] - samples[j])
        ll = np.empty(len(states))
        for k in range(len(states)):
            ll[k] = ev.log_likelihood(obs, states[k : k + 1], num_threads=1)[0]
            if args.flann_between:
                psi.knn(queries[k : k + 1], 1)
    else:
        ll = ev.log_likelihood(obs, states, num_threads=1)
    print(f"{len(states)} evaluations, mean log-likelihood {ll.mean():.6f}")


def render_scene(size, K, seed=0, frame=40):
    """bench/likelihood.py's make_scene, keeping the image and the true mask."""
    model = ht.HandModel(ht.HandShape(bench.synth.HAND_LENGTH_MM))
    rng = np.random.default_rng(seed)
    states = bench.synth.sequence_states("paper", 150, rng, bench.synth.FingerSource(), model)
    x = states[frame]
    pc = ht.ProjectionConfig()
    pc.num_samples = K
    proj = ht.Projector(model, bench.synth.make_camera(size), pc)
    img, r = bench.render.render_frame(proj, x, bench.render.make_background(*size, rng), rng)
    return {"image": img, "mask": r.mask.astype(np.uint8), "x": x}


if __name__ == "__main__":
    main()
