"""Where the time of a projection goes, step by step, and how much of an evaluation
it is.

Callgrind counts instructions, and this VM has no hardware counters, so neither
says where the *time* goes: the steps of a projection run at very different
instructions per cycle. `Projector.stage_times` times each step of `project()` in
C++ (forward kinematics, outlines, edge samples with their occlusion tests,
silhouette rows), the best of --rounds passes, on one thread; the full evaluation
(the same states through `HandEvaluator.log_likelihood`) is timed beside it, so
the likelihood's own terms are the difference.

On the scene of bench/likelihood.py (320x240, the true state of frame 40 of the
paper-like motion), for the likelihood's defaults and each shipped configuration's
search, with the global pose perturbed ("mixed", as the global search evaluates)
and held (a finger search's, where the palm is reused):

    python bench/projection_stages.py [--states 1000] [--rounds 20]

The last line is one JSON object: per configuration and state set,
`{config}_{set}_{step}_us` and `{config}_{set}_eval_us`.
"""

from __future__ import annotations

import argparse
import json
import time

import handtrack as ht
import numpy as np
from handtrack import _core
from handtrack.config import CONFIG_DIR, TrackerConfig
from likelihood import held_global, make_scene, perturbed  # this script's folder is on sys.path

STEPS = ("forward", "outlines", "edge_samples", "silhouette")


def eval_us(evaluator, obs, states, rounds: int) -> float:
    """Best per-state wall time of log_likelihood over `rounds` passes, one thread."""
    best = float("inf")
    for _ in range(rounds):
        t0 = time.perf_counter()
        evaluator.log_likelihood(obs, states, num_threads=1)
        best = min(best, time.perf_counter() - t0)
    return best / len(states) * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--states", type=int, default=1000)
    ap.add_argument("--rounds", type=int, default=20)
    args = ap.parse_args()
    proj, obs, x = make_scene((320, 240), 200)
    rng = np.random.default_rng(1)
    sets = {"mixed": perturbed(x, args.states, rng), "held": held_global(x, args.states, rng)}
    configs = [("defaults", ht.ProjectionConfig(), ht.LikelihoodConfig())]
    for path in sorted(CONFIG_DIR.glob("*.json")):
        cfg = TrackerConfig.from_file(path)
        configs.append((path.stem, cfg.projection_config(), cfg.likelihood_config()))
    figures: dict[str, float] = {}
    print(f"320x240, {args.states} states, best of {args.rounds} passes, one thread (us/state)")
    print(
        f"{'config':>15} {'states':>6} {'K':>4} {'FK':>6} {'outlines':>9} {'samples':>8} "
        f"{'silh.':>6} {'project':>8} {'eval':>6}  samples' share of the eval"
    )
    for name, pc, lc in configs:
        projector = ht.Projector(proj.model, proj.camera, pc)
        evaluator = _core.HandEvaluator(projector, lc)
        evaluator.log_likelihood(obs, sets["mixed"][:1], num_threads=1)  # builds any edge table
        for set_name, states in sets.items():
            t = projector.stage_times(states, rounds=args.rounds)
            ev = eval_us(evaluator, obs, states, args.rounds)
            total = sum(t[f"{s}_us"] for s in STEPS)
            for s in STEPS:
                figures[f"{name}_{set_name}_{s}_us"] = round(t[f"{s}_us"], 2)
            figures[f"{name}_{set_name}_eval_us"] = round(ev, 2)
            print(
                f"{name:>15} {set_name:>6} {pc.num_samples:>4} {t['forward_us']:>6.2f} "
                f"{t['outlines_us']:>9.2f} {t['edge_samples_us']:>8.2f} "
                f"{t['silhouette_us']:>6.2f} {total:>8.2f} {ev:>6.2f}  "
                f"{t['edge_samples_us'] / ev:.0%}"
            )
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
