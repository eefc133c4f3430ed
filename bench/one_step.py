"""One-step accuracy: tracker configurations compared without a track's chaos.

A whole track is chaotic: once a frame is lost the rest of the sequence
follows, so two configurations of one seed differ by several px for reasons
that have little to do with them (bench/paper_table.py). Here every tested
frame t starts afresh from the ground truth of frame t - lag (all particles
there, appearance learned on frame 0 from the true pose) and makes one
tracker step on frame t; the 2-D keypoint error of that step is recorded.
lag = 1 measures the search and the likelihood on the motion of one frame; a
larger lag measures the basin (how far off a start may be and still be pulled
in). A fresh tracker has no history, so the one step makes no velocity
prediction and a "mog2" foreground starts from an empty background model:
the figures say how well a configuration searches, not how a whole track of
it goes (that is bench/paper_table.py's job).

The model is the one that rendered the sequence (its true hand size), so the
figures leave out the calibration of frame 0, which every configuration
shares. Sequences are rendered as bench/paper_table.py renders them, into the
same folder, so the two share renderings.

    python bench/one_step.py --config configs/fast.json --config configs/realtime.json \\
        [--lag 1 4] [--every 3] [--sequences paper fist ...] [--seeds 0 1]

No --config: the paper's configuration (TrackerConfig defaults). The last
line is one JSON object: per configuration (named by its file's stem) and
lag, `{name}_lag{lag}_frames`, `_mean_px`, `_median_px`, `_p90_px`, `_max_px`,
`_evals_per_frame`, `_s_per_frame`.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import cv2
import handtrack as ht
import numpy as np
from handtrack.config import TrackerConfig
from handtrack.io import read_json
from handtrack.pipeline import load_feasible_space
from handtrack.tracker import Tracker
from paper_table import rendered_sequence  # this script's folder is on sys.path

SEQUENCES = ["paper", "palm_rotation", "fast_fingers", "fist", "approach_retreat"]


def tracker_at(model, camera, config, feasible, seed, first_frame, first_gt, start):
    """A fresh tracker whose appearance is learned on frame 0 from the true pose and
    whose particles and history all sit at ``start`` (26,)."""
    tracker = Tracker(model, camera, config, feasible, seed=seed)
    tracker.initialise(first_frame, np.asarray(first_gt["state"], dtype=float))
    tracker.particles[:] = start
    tracker.history = [start.copy()]
    return tracker


def load_configs(ap: argparse.ArgumentParser, paths: list[Path] | None):
    """--config files by their file's stem (no files: the defaults, named "paper"), and
    Psi per (``glove_data``, ``feasible_dip_coupling``) setting among them, built once."""
    paths = paths or []
    if len({p.stem for p in paths}) < len(paths):
        ap.error("--config files need distinct names: results are keyed by the file's stem")
    configs = {p.stem: TrackerConfig.load(p) for p in paths} or {"paper": TrackerConfig()}
    feasible = {}
    for config in configs.values():
        if psi_key(config) not in feasible:
            feasible[psi_key(config)] = load_feasible_space(config, seed=0)
    return configs, feasible


def psi_key(config: TrackerConfig) -> tuple:
    """What Psi depends on in a configuration."""
    return config.glove_data, config.feasible_dip_coupling


def step_errors(seq: Path, config: TrackerConfig, feasible, lag: int, every: int, seed: int):
    """Per tested frame: (2-D keypoint error px, evaluations, seconds) of one step."""
    gt = read_json(seq / "gt.json", "gt.json")
    camera = ht.Camera.from_json(seq / "camera.json")
    model = ht.HandModel(ht.HandShape(float(gt["hand_length_mm"])))
    frames = sorted((seq / "frames").iterdir())
    first = cv2.imread(str(frames[0]))
    out = []
    for t in range(lag, len(frames), every):
        start = np.clip(np.asarray(gt["frames"][t - lag]["state"]), ht.DOF_LOWER, ht.DOF_UPPER)
        tracker = tracker_at(
            model, camera, config, feasible, seed * 100_003 + t, first, gt["frames"][0], start
        )
        frame = cv2.imread(str(frames[t]))
        t0 = time.perf_counter()
        est = tracker.step(frame)
        seconds = time.perf_counter() - t0
        kp = camera.project(model.keypoints(est.state))
        truth = np.asarray(gt["frames"][t]["keypoints_2d_px"])
        out.append((float(np.linalg.norm(kp - truth, axis=1).mean()), est.nfev, seconds))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--config", type=Path, action="append", help="TrackerConfig JSON (repeatable)")
    ap.add_argument("--lag", type=int, nargs="+", default=[1])
    ap.add_argument("--every", type=int, default=3, help="test every n-th frame")
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--sequences", nargs="+", default=SEQUENCES)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--out", type=Path, default=Path("bench/out/paper_table"))
    args = ap.parse_args()
    if min(args.lag) < 1 or args.every < 1:
        ap.error("--lag and --every must be >= 1")
    if max(args.lag) >= args.frames:
        ap.error(f"--lag must be below --frames ({args.frames})")
    configs, feasible = load_configs(ap, args.config)
    sequences = []
    for seed in args.seeds:
        for name in args.sequences:
            sequences.append((rendered_sequence(args.out, name, args.frames, seed), seed))
    figures = {"sequences": args.sequences, "seeds": args.seeds, "every": args.every}
    print(
        f"{'configuration':24s} {'lag':>3s} {'frames':>6s} {'mean px':>8s} {'median':>7s}"
        f" {'p90':>6s} {'max':>6s} {'evals/frame':>11s} {'s/frame':>8s}"
    )
    for name, config in configs.items():
        for lag in args.lag:
            rows = [
                r
                for seq, seed in sequences
                for r in step_errors(seq, config, feasible[psi_key(config)], lag, args.every, seed)
            ]
            e = np.array([r[0] for r in rows])
            evals = float(np.mean([r[1] for r in rows]))
            spf = float(np.mean([r[2] for r in rows]))
            print(
                f"{name:24s} {lag:3d} {len(e):6d} {e.mean():8.3f} {np.median(e):7.3f}"
                f" {np.percentile(e, 90):6.2f} {e.max():6.2f} {evals:11.0f} {spf:8.3f}",
                flush=True,
            )
            key = f"{name}_lag{lag}"
            figures.update(
                {
                    f"{key}_frames": len(e),
                    f"{key}_mean_px": float(e.mean()),
                    f"{key}_median_px": float(np.median(e)),
                    f"{key}_p90_px": float(np.percentile(e, 90)),
                    f"{key}_max_px": float(e.max()),
                    f"{key}_evals_per_frame": evals,
                    f"{key}_s_per_frame": spf,
                }
            )
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
