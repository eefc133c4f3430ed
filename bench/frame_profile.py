"""Where a tracked frame's time goes, stage by stage, on one rendered sequence.

Wraps the tracker's stages (each one batched C++ call: the global search, the finger
search, the joint refinement, the output polish's blocks) and its observation step
with timers, tracks the sequence, and prints per frame: milliseconds, likelihood
evaluations and microseconds of wall time per evaluation for each stage, and what is
left (Python bookkeeping: drawing particles, building simplices, the estimate).

    python bench/frame_profile.py [--config configs/paper_one_pass.json]
        [--sequence paper] [--frames 150] [--seed 0]

"cores busy" is the process's CPU time over the stage's wall time: how much of the
machine the stage keeps working. libgomp's threads spin while they wait, which
counts as busy; run with OMP_WAIT_POLICY=passive to see the idle share (it hardly
changes the speed here).

An ensemble configuration (``"ensemble": N``) has every member timed, one member after
another, so that each stage's timer sees one member at a time; the same frames are then
tracked again with the members side by side, as `handtrack track` steps them, for
`fps_side_by_side` (the estimates must be the same).

The last line is one JSON object: `fps`, `ms_per_frame`, `mean_px` (2-D keypoint
error against the ground truth), `cores_busy`, and per stage `{stage}_ms`,
`{stage}_evals`, `{stage}_us_per_eval` and `{stage}_cores_busy`, plus `other_ms`.
"""

from __future__ import annotations

import argparse
import collections
import json
import time
from pathlib import Path

import cv2
import handtrack as ht
import numpy as np
from handtrack.config import TrackerConfig
from handtrack.ensemble import make_tracker
from handtrack.io import read_json
from handtrack.pipeline import feasible_source, load_feasible_space
from handtrack.tracker import Tracker
from paper_table import finger_motion, rendered_sequence  # this script's folder is on sys.path

STAGE = {6: "global", 20: "fingers", 26: "refine", 4: "polish_digit"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", type=Path, default="paper_one_pass")
    ap.add_argument("--sequence", default="paper")
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("bench/out/paper_table"))
    a = ap.parse_args()
    config = TrackerConfig.load(a.config)
    # Rendered from the configuration's glove recordings, as paper_table.py renders
    # them: a copy of bench/ outside the checkout would otherwise find none.
    seq = rendered_sequence(
        a.out, a.sequence, a.frames, a.seed, finger_motion(data_dir=config.glove_data)
    )
    gt = read_json(seq / "gt.json")
    camera = ht.Camera.from_json(seq / "camera.json")
    model = ht.HandModel(ht.HandShape(float(gt["hand_length_mm"])))
    frames = [cv2.imread(str(p)) for p in sorted((seq / "frames").iterdir())]
    feasible = load_feasible_space(config, seed=0)
    # An ensemble's members one after another, so that each stage's timer sees one
    # member at a time; `handtrack track` steps them side by side (ensemble.py).
    tracker = make_tracker(model, camera, config, feasible, seed=a.seed, concurrent=False)

    seconds = collections.defaultdict(float)
    cpu = collections.defaultdict(float)  # process CPU time, all threads
    evals = collections.defaultdict(int)

    def add_timers(member: Tracker) -> None:
        run, observe = member._run, member.observe

        def timed_run(obs, starts, simplices, free, *args, evaluator=None, **kw):
            stage = STAGE.get(len(free), f"{len(free)}_dof")
            if evaluator is not None and stage == "global":
                stage = "polish_global"
            t, c = time.perf_counter(), time.process_time()
            r = run(obs, starts, simplices, free, *args, evaluator=evaluator, **kw)
            seconds[stage] += time.perf_counter() - t
            cpu[stage] += time.process_time() - c
            evals[stage] += int(r["nfev"].sum())
            return r

        def timed_observe(frame):
            t, c = time.perf_counter(), time.process_time()
            obs = observe(frame)
            seconds["observe"] += time.perf_counter() - t
            cpu["observe"] += time.process_time() - c
            return obs

        member._run, member.observe = timed_run, timed_observe

    for member in getattr(tracker, "members", [tracker]):  # an ensemble's, or the one
        add_timers(member)
    state0 = np.asarray(gt["frames"][0]["state"], dtype=float)

    def track_all(tracker):
        """(estimated states, wall s, CPU s) of frames 1.. after initialising on frame 0."""
        tracker.initialise(frames[0], state0)
        seconds.clear()  # frame 0's observation belongs to the initialisation
        cpu.clear()
        t0, c0 = time.perf_counter(), time.process_time()
        states = np.array([tracker.step(frame).state for frame in frames[1:]])
        return states, time.perf_counter() - t0, time.process_time() - c0

    states, total, total_cpu = track_all(tracker)
    truth = np.array([f["keypoints_2d_px"] for f in gt["frames"][1 : len(frames)]])
    errors = [
        np.linalg.norm(camera.project(model.keypoints(x)) - t, axis=1)
        for x, t in zip(states, truth)
    ]
    n = len(frames) - 1
    # Which Psi: a run from an install away from the checkout finds no recordings and
    # searches the synthetic set, another workload (BENCHMARKS.md, Tracker, session 30).
    psi = feasible_source(config)
    print(
        f"{a.config} on {seq.name}: {n / total:.2f} frames/s, {1000 * total / n:.1f} ms a frame, "
        f"mean 2-D error {np.mean(errors):.2f} px; Psi from {psi}"
    )
    figures = {
        "feasible_space": psi,
        "fps": n / total,
        "ms_per_frame": 1000 * total / n,
        "mean_px": float(np.mean(errors)),
        "cores_busy": total_cpu / total,
    }
    # cores busy = CPU time / wall time of the stage: how much of the machine it uses.
    print(
        f"{'stage':<14} {'ms/frame':>9} {'share':>6} {'evals/frame':>12} {'us/eval':>8} "
        f"{'cores busy':>10}"
    )
    for stage, s in seconds.items():
        per_eval = 1e6 * s / evals[stage] if evals[stage] else float("nan")
        print(
            f"{stage:<14} {1000 * s / n:9.1f} {100 * s / total:5.1f}% {evals[stage] / n:12.0f} "
            f"{per_eval:8.1f} {cpu[stage] / s:10.2f}"
        )
        figures.update(
            {
                f"{stage}_ms": 1000 * s / n,
                f"{stage}_evals": evals[stage] / n,
                f"{stage}_us_per_eval": per_eval if evals[stage] else None,
                f"{stage}_cores_busy": cpu[stage] / s,
            }
        )
    other = total - sum(seconds.values())
    other_cpu = total_cpu - sum(cpu.values())
    print(
        f"{'other':<14} {1000 * other / n:9.1f} {100 * other / total:5.1f}% {'':>12} {'':>8} "
        f"{other_cpu / other:10.2f}"
    )
    print(
        f"{'frame':<14} {1000 * total / n:9.1f} {'':>6} {'':>12} {'':>8} {total_cpu / total:10.2f}"
    )
    figures["other_ms"] = 1000 * other / n
    if config.ensemble > 1:
        # The same frames again with the members side by side, as `handtrack track`
        # steps them: the same estimates, another frame rate.
        side, side_total, side_cpu = track_all(
            make_tracker(model, camera, config, feasible, seed=a.seed)
        )
        if not np.array_equal(side, states):
            raise SystemExit("members side by side tracked differently from members in turn")
        print(
            f"members side by side: {n / side_total:.2f} frames/s ({total / side_total:.2f}x "
            f"in turn), cores busy {side_cpu / side_total:.2f}; the same estimates"
        )
        figures.update(
            fps_side_by_side=n / side_total, cores_busy_side_by_side=side_cpu / side_total
        )
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
