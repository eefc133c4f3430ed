"""Two builds of handtrack side by side: are their likelihoods bit-identical, and
how much faster is one?

The other build is a separate install, e.g. of an older commit:

    git worktree add /tmp/old <commit>
    (cd /tmp/old && pip install --no-build-isolation --no-deps --upgrade --target /tmp/htold \\
        -Cbuild-dir=/tmp/build_old .)    # --upgrade: else an earlier install's files stay
    python bench/compare_builds.py --other /tmp/htold [--rounds 200] [--states 500]

Each build runs in its own process (one module name, two builds), on the scene of
bench/likelihood.py (320x240, K = 200, orientation gating on): first both write the
log-likelihoods of the same states at W = 6, 10 and 20, with and without gating,
which must be equal to the last bit; then two long-lived processes, one per build,
are asked in turn (shuffled each round) to time a batch of the same states on one
core (500 by default, 200 rounds), once with everything perturbed ("mixed", as the
global search evaluates) and once with the global pose held ("held", as the finger
search does). The machine is shared and its speed drifts by 10-40 % within
minutes, so the figure is the median of the per-round ratios, not a ratio of
medians. The last line is one JSON object.

With --search CONFIG the evaluations are those of that configuration's search (its
projection and likelihood: the edge table, the XOR row step, gating, the inset; as
the last rows of bench/likelihood.py), compared and timed on the same scene:

    python bench/compare_builds.py --other /tmp/htold --search configs/paper_one_pass.json

With --tracker CONFIG both builds instead track the same rendered sequence as
bench/frame_profile.py does (from the truth of frame 0, --seed), one frame each in
shuffled turn: the estimates must be equal on every frame, and the figure is the
median per-frame time ratio:

    python bench/compare_builds.py --other /tmp/htold --tracker configs/paper_one_pass.json \
        [--sequence paper] [--frames 60] [--seed 0]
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
import json, math, os, sys, time
sys.path.insert(0, sys.argv[1])
import numpy as np, handtrack as ht
from handtrack import _core
import likelihood as bench

proj, obs, x = bench.make_scene((320, 240), 200)
rng = np.random.default_rng(0)
n = int(sys.argv[3])
mixed = bench.perturbed(x, n, rng)
held = bench.held_global(x, n, rng)
search = os.environ.get("HANDTRACK_COMPARE_SEARCH")
if search:  # --search CONFIG: that configuration's projection and likelihood
    from handtrack.config import TrackerConfig
    cfg = TrackerConfig.from_file(search)
    searched = _core.HandEvaluator(
        ht.Projector(proj.model, proj.camera, cfg.projection_config()), cfg.likelihood_config()
    )
if sys.argv[2] == "values":
    out = {}
    if search:
        for name, st in (("mixed", mixed), ("held", held)):
            out[f"{name}_search"] = searched.log_likelihood(obs, st, num_threads=1)
    for w in (6, 10, 20):
        for gate in (False, True):
            cfg = ht.LikelihoodConfig(search_px=w, orientation_gating=gate)
            ev = _core.HandEvaluator(proj, cfg)
            for name, st in (("mixed", mixed), ("held", held)):
                out[f"{name}_W{w}_gate{int(gate)}"] = ev.log_likelihood(obs, st, num_threads=1)
    np.savez(sys.argv[4], **out)
else:
    # Serve timed batches: one line in ("mixed" or "held"), microseconds per
    # evaluation out, until stdin closes.
    ev = searched if search else _core.HandEvaluator(
        proj, ht.LikelihoodConfig(orientation_gating=True)
    )
    sets = {"mixed": mixed, "held": held}
    print("ready", flush=True)
    for line in sys.stdin:
        st = sets[line.strip()]
        t0 = time.process_time()
        ev.log_likelihood(obs, st, num_threads=1)
        print((time.process_time() - t0) / len(st) * 1e6, flush=True)
"""


TRACK_WORKER = r"""
import hashlib, json, sys, time
from pathlib import Path
sys.path.insert(0, sys.argv[1])
import cv2, numpy as np, handtrack as ht
from handtrack.config import TrackerConfig
from handtrack.io import read_json
from handtrack.pipeline import load_feasible_space
from handtrack.tracker import Tracker

# The set-up of bench/frame_profile.py: the truth of frame 0, the tracker's seed.
seq, config, seed = Path(sys.argv[2]), TrackerConfig.from_file(sys.argv[3]), int(sys.argv[4])
gt = read_json(seq / "gt.json")
camera = ht.Camera.from_json(seq / "camera.json")
model = ht.HandModel(ht.HandShape(float(gt["hand_length_mm"])))
frames = [cv2.imread(str(p)) for p in sorted((seq / "frames").iterdir())]
tracker = Tracker(model, camera, config, load_feasible_space(config, seed=0), seed=seed)
tracker.initialise(frames[0], np.asarray(gt["frames"][0]["state"], dtype=float))
print("ready", flush=True)
# Serve frames: one line in, the next frame tracked; its seconds and a digest of
# the estimate out.
for i, _ in enumerate(sys.stdin, start=1):
    t0 = time.perf_counter()
    est = tracker.step(frames[i])
    seconds = time.perf_counter() - t0
    digest = hashlib.sha1(np.ascontiguousarray(est.state, dtype=float).tobytes()).hexdigest()
    print(json.dumps({"seconds": seconds, "state": digest}), flush=True)
"""


def worker_env(pythonpath: str | None) -> dict:
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    env.pop("PYTHONPATH", None)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    return env


def run(pythonpath: str | None, *args: str) -> str:
    done = subprocess.run(
        [sys.executable, "-c", WORKER, str(HERE), *args],
        env=worker_env(pythonpath),
        capture_output=True,
        text=True,
        check=False,
    )
    if done.returncode != 0:
        sys.exit(f"the worker failed (PYTHONPATH={pythonpath}):\n{done.stderr[-2000:]}")
    return done.stdout


def start_timer(pythonpath: str | None, *args: str, worker: str = WORKER) -> subprocess.Popen:
    p = subprocess.Popen(
        [sys.executable, "-c", worker, str(HERE), *args],
        env=worker_env(pythonpath),
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    if p.stdout.readline().strip() != "ready":
        sys.exit(f"the timing worker failed to start (PYTHONPATH={pythonpath})")
    return p


def ask(p: subprocess.Popen, line: str) -> str:
    p.stdin.write(line + "\n")
    p.stdin.flush()
    return p.stdout.readline()


def compare_tracks(builds: dict, a: argparse.Namespace, tmp: str) -> None:
    """Both builds track the same rendered sequence, one frame each in shuffled
    turn: identical estimates, and the frame-time ratio."""
    from handtrack.config import TrackerConfig, config_path, read_config_dict
    from handtrack.pipeline import feasible_data_dir
    from paper_table import rendered_sequence  # this script's folder is on sys.path

    seq = rendered_sequence(a.out, a.sequence, a.frames, a.seed)
    # A file path, so that an older build's worker (no shipped names) can read it.
    # Without "glove_data" each build would look for the recordings next to its own
    # checkout, and an install elsewhere (--target) finds none and builds another
    # Psi: give both this checkout's.
    spec = read_config_dict(config_path(a.tracker))  # its "base" resolved
    data_dir = feasible_data_dir(TrackerConfig.load(a.tracker))
    if data_dir is not None:
        spec["glove_data"] = str(data_dir)
    config_file = Path(tmp) / "tracker.json"
    config_file.write_text(json.dumps(spec))
    print(f"glove data: {data_dir or 'none (synthetic Psi)'}")
    args = (str(seq), str(config_file), str(a.seed))
    workers = {n: start_timer(p, *args, worker=TRACK_WORKER) for n, p in builds.items()}
    rng = np.random.default_rng(0)
    seconds = {n: [] for n in builds}
    digests = {n: [] for n in builds}
    for _ in range(1, a.frames):
        for name in rng.permutation(list(builds)):
            r = json.loads(ask(workers[name], "step"))
            seconds[name].append(r["seconds"])
            digests[name].append(r["state"])
    for p in workers.values():
        p.stdin.close()
        p.wait()
    same = sum(x == y for x, y in zip(digests["this"], digests["other"]))
    n = a.frames - 1
    this, other = sum(seconds["this"]), sum(seconds["other"])
    ratio = statistics.median(o / t for o, t in zip(seconds["other"], seconds["this"]))
    faster = sum(o > t for o, t in zip(seconds["other"], seconds["this"]))
    print(
        f"{a.tracker} on {seq.name}: estimates equal on {same} of {n} frames; this "
        f"{n / this:.2f} frames/s, other {n / other:.2f}; per frame, other / this "
        f"{ratio:.3f} (median; this faster on {faster} of {n})"
    )
    figures = {
        "identical_frames": same,
        "frames": n,
        "fps_this": n / this,
        "fps_other": n / other,
        "frame_speedup": ratio,
        "frames_faster": faster,
    }
    print(json.dumps(figures))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--other", required=True, type=Path, help="the other build's install dir")
    ap.add_argument("--rounds", type=int, default=200)
    ap.add_argument("--states", type=int, default=500, help="states per set (a timed batch)")
    ap.add_argument(
        "--tracker",
        type=Path,
        help="a TrackerConfig JSON: compare whole tracked frames instead of evaluations",
    )
    ap.add_argument(
        "--search",
        type=Path,
        help="a TrackerConfig JSON: evaluations as its search runs them (its projection and "
        "likelihood: edge table, XOR row step, gating, inset) instead of the bench scene's",
    )
    ap.add_argument("--sequence", default="paper", help="with --tracker: the rendered sequence")
    ap.add_argument("--frames", type=int, default=60, help="with --tracker")
    ap.add_argument("--seed", type=int, default=0, help="with --tracker: sequence and tracker")
    ap.add_argument("--out", type=Path, default=Path("bench/out/paper_table"))
    a = ap.parse_args()
    if not (a.other / "handtrack").is_dir():
        sys.exit(f"--other: no handtrack package in {a.other}")
    builds = {"this": None, "other": str(a.other)}
    # The workers inherit the configuration --search names (and nothing else's).
    os.environ.pop("HANDTRACK_COMPARE_SEARCH", None)
    if a.search:
        os.environ["HANDTRACK_COMPARE_SEARCH"] = str(a.search.resolve())
    if a.tracker:
        with tempfile.TemporaryDirectory() as tmp:
            compare_tracks(builds, a, tmp)
        return

    with tempfile.TemporaryDirectory() as tmp:
        values = {}
        for name, path in builds.items():
            run(path, "values", str(a.states), f"{tmp}/{name}.npz")
            values[name] = np.load(f"{tmp}/{name}.npz")
        keys = values["this"].files
        differ = [k for k in keys if not np.array_equal(values["this"][k], values["other"][k])]
    print(f"log-likelihoods of {len(keys)} x {a.states} states: {len(differ)} sets differ {differ}")

    # One long-lived process per build, asked in turn for a timed batch (the order
    # shuffled each round, one busy at a time), so that a slow spell of the shared
    # machine falls on both builds alike.
    timers = {name: start_timer(path, "time", str(a.states)) for name, path in builds.items()}
    rng = np.random.default_rng(0)
    times = {name: {"mixed": [], "held": []} for name in builds}
    for _ in range(a.rounds):
        for kind in ("mixed", "held"):
            for name in rng.permutation(list(builds)):
                times[name][kind].append(float(ask(timers[name], kind)))
    for p in timers.values():
        p.stdin.close()
        p.wait()
    figures = {
        "identical": not differ,
        "sets": len(keys),
        "search": str(a.search) if a.search else None,
        "rounds": a.rounds,
    }
    for kind in ("mixed", "held"):
        this, other = times["this"][kind], times["other"][kind]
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
