"""Two builds of handtrack side by side: are their likelihoods bit-identical, and
how much faster is one?

The other build is a separate install, e.g. of an older commit:

    git worktree add /tmp/old <commit>
    (cd /tmp/old && pip install --no-build-isolation --no-deps --target /tmp/htold \\
        -Cbuild-dir=/tmp/build_old .)
    python bench/compare_builds.py --other /tmp/htold [--rounds 10]

Each build runs in its own process (one module name, two builds), on the scene of
bench/likelihood.py (320x240, K = 200, orientation gating on): first both write the
log-likelihoods of the same states at W = 6, 10 and 20, with and without gating,
which must be equal to the last bit; then, in alternating rounds, each times the
same states (2,000 by default) on one core, once with everything perturbed
("mixed", as the global search evaluates) and once with the global pose held
("held", as the finger search does).
The machine is shared and its speed drifts, so the figure is the median of the
per-round ratios, not a ratio of medians. The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent

WORKER = r"""
import json, math, sys, time
sys.path.insert(0, sys.argv[1])
import numpy as np, handtrack as ht
from handtrack import _core
import likelihood as bench

proj, obs, x = bench.make_scene((320, 240), 200)
rng = np.random.default_rng(0)
n = int(sys.argv[3])
mixed = bench.perturbed(x, n, rng)
held = np.tile(x, (n, 1))
held[:, 6:] += rng.normal(0, math.radians(9), (n, 20))
held = np.clip(held, ht.DOF_LOWER, ht.DOF_UPPER)
if sys.argv[2] == "values":
    out = {}
    for w in (6, 10, 20):
        for gate in (False, True):
            cfg = ht.LikelihoodConfig(search_px=w, orientation_gating=gate)
            ev = _core.HandEvaluator(proj, cfg)
            for name, st in (("mixed", mixed), ("held", held)):
                out[f"{name}_W{w}_gate{int(gate)}"] = ev.log_likelihood(obs, st, num_threads=1)
    np.savez(sys.argv[4], **out)
else:
    ev = _core.HandEvaluator(proj, ht.LikelihoodConfig(orientation_gating=True))
    us = {}
    for name, st in (("mixed", mixed), ("held", held)):
        t = []
        for _ in range(5):
            t0 = time.process_time()
            ev.log_likelihood(obs, st, num_threads=1)
            t.append(time.process_time() - t0)
        us[name] = float(np.median(t)) / len(st) * 1e6
    print(json.dumps(us))
"""


def run(pythonpath: str | None, *args: str) -> str:
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    env.pop("PYTHONPATH", None)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    done = subprocess.run(
        [sys.executable, "-c", WORKER, str(HERE), *args],
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    if done.returncode != 0:
        sys.exit(f"the worker failed (PYTHONPATH={pythonpath}):\n{done.stderr[-2000:]}")
    return done.stdout


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--other", required=True, type=Path, help="the other build's install dir")
    ap.add_argument("--rounds", type=int, default=10)
    ap.add_argument("--states", type=int, default=2000, help="states per set")
    a = ap.parse_args()
    if not (a.other / "handtrack").is_dir():
        sys.exit(f"--other: no handtrack package in {a.other}")
    builds = {"this": None, "other": str(a.other)}

    with tempfile.TemporaryDirectory() as tmp:
        values = {}
        for name, path in builds.items():
            run(path, "values", str(a.states), f"{tmp}/{name}.npz")
            values[name] = np.load(f"{tmp}/{name}.npz")
        keys = values["this"].files
        differ = [k for k in keys if not np.array_equal(values["this"][k], values["other"][k])]
    print(f"log-likelihoods of {len(keys)} x {a.states} states: {len(differ)} sets differ {differ}")

    times = {name: [] for name in builds}
    for r in range(a.rounds):
        order = list(builds) if r % 2 == 0 else list(reversed(builds))
        for name in order:
            times[name].append(
                json.loads(run(builds[name], "time", str(a.states)).strip().splitlines()[-1])
            )
    figures = {"identical": not differ, "rounds": a.rounds}
    for kind in ("mixed", "held"):
        this = [t[kind] for t in times["this"]]
        other = [t[kind] for t in times["other"]]
        ratio = statistics.median(o / t for o, t in zip(other, this))
        faster = sum(o > t for o, t in zip(other, this))
        print(
            f"{kind}: this {statistics.median(this):.2f} us/eval, other "
            f"{statistics.median(other):.2f}; other / this {ratio:.3f} "
            f"(this faster in {faster} of {a.rounds} rounds)"
        )
        figures.update(
            {
                f"{kind}_us_this": statistics.median(this),
                f"{kind}_us_other": statistics.median(other),
                f"{kind}_speedup": ratio,
                f"{kind}_rounds_faster": faster,
            }
        )
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
