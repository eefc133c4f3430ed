"""Where a tracker's error comes from: the likelihood's own optimum, or the search.

For every tested frame t of the rendered sequences (each with the model that
rendered it, so no calibration error enters):

- **floor**: a long joint Nelder-Mead over all 26 DOF started *at the ground
  truth of frame t* (3 rounds of 8 randomly rotated simplices, at most 400
  iterations each, steps of 2 deg, 3 mm, 8 mm in depth and 4 deg, every round
  restarted from the best so far). Its end point is the likelihood's optimum
  in the truth's basin; its 2-D keypoint error is what no search could beat
  on that frame.
- **step**: one tracker step of the configuration from the ground truth of
  frame t - 1, as `bench/one_step.py --lag 1` makes it.
- **gap**: log p(z | floor) - log p(z | step). Positive where the search
  returned a state that scores *worse* than one in the truth's basin: the
  search, not the likelihood, is to blame for that frame's error.
- **polished**: the step's search estimate polished where it is, under the
  same likelihood: coordinate-wise Nelder-Mead over the global pose, then
  each digit's 4 angles (the tracker's `polish_output` search, 2 simplices
  per block, without its band or stronger silhouette term). If the polished
  estimate closes the gap but keeps its error, the likelihood has optima that
  far from the truth which score as high as the truth's: then the likelihood,
  not the search, limits that frame.

    python bench/likelihood_floor.py [--config configs/fast.json ...] [--every 10]
        [--sequences paper palm_rotation fist] [--seed 0]

No --config: the paper's configuration (TrackerConfig defaults). The last line
is one JSON object: `floor_mean_px` (once: it does not depend on the
configuration) and, per configuration (named by its file's stem),
`{name}_step_mean_px`, `_gap_mean`, `_search_worse_pct` (frames where the gap
is positive), `_evals_per_frame`, `_polished_px`, `_polished_gap_mean` and
`_polished_beats_floor_pct`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import handtrack as ht
import numpy as np
from handtrack.config import dof_scales
from handtrack.io import read_json
from handtrack.tracker import ALL, Tracker
from one_step import load_configs, psi_key, tracker_at  # this script's folder is on sys.path
from paper_table import rendered_sequence

# Simplex steps of the polish (rad, mm): small, so that it stays in the truth's basin
# (the tracker's own refinement steps are wide on purpose, to leave a basin).
POLISH_STEPS = dof_scales(2.0, 3.0, 8.0, 4.0)


def polish(tracker: Tracker, obs, start: np.ndarray, rounds=3, simplices=8, max_iter=400):
    """The best state a long joint search from ``start`` finds (all 26 DOF)."""
    best = start
    for _ in range(rounds):
        starts = np.repeat(best[None], simplices, axis=0)
        simplex = np.clip(
            tracker._random_simplices(starts, POLISH_STEPS), ht.DOF_LOWER, ht.DOF_UPPER
        )
        r = tracker._run(obs, starts, simplex, ALL, False, 1e-6, max_iter)
        best = r["state"][int(np.argmax(r["log_likelihood"]))]
    return best


def keypoint_px(model, camera, state: np.ndarray, truth_px: np.ndarray) -> float:
    """Mean 2-D keypoint error of a state against the true keypoints (px)."""
    return float(np.linalg.norm(camera.project(model.keypoints(state)) - truth_px, axis=1).mean())


def log_likelihood(tracker: Tracker, obs, state: np.ndarray) -> float:
    """The tracker's weight of a state, as its searches score it (no prior)."""
    hidden_log = tracker.hidden_sample_log(tracker.evaluator, obs, 0)
    return float(tracker.score(obs, state, hidden_log=hidden_log)[0])


def frame_rows(seq: Path, configs: dict, feasible: dict, every: int, seed: int):
    """Per tested frame: floor px, then per configuration (step px, gap, evaluations)."""
    gt = read_json(seq / "gt.json", "gt.json")
    camera = ht.Camera.from_json(seq / "camera.json")
    model = ht.HandModel(ht.HandShape(float(gt["hand_length_mm"])))
    frames = sorted((seq / "frames").iterdir())
    first = cv2.imread(str(frames[0]))
    truth = [np.clip(np.asarray(f["state"]), ht.DOF_LOWER, ht.DOF_UPPER) for f in gt["frames"]]
    rows = []
    for t in range(every, len(frames), every):
        image = cv2.imread(str(frames[t]))
        truth_px = np.asarray(gt["frames"][t]["keypoints_2d_px"])
        row, floor_ll = {}, None
        for name, config in configs.items():
            tracker = tracker_at(
                model,
                camera,
                config,
                feasible[psi_key(config)],
                seed + t,
                first,
                gt["frames"][0],
                truth[t - 1],
            )
            step = tracker.step(image)
            search = tracker.history[-1].copy()  # the estimate before any output polish
            tracker.history = [truth[t - 1].copy()]  # the same foreground ROI as the step's
            obs = tracker.observe(image)
            polished, _ = tracker._polish(obs, search, evaluator=tracker.evaluator, band_px=0)
            if floor_ll is None:  # one floor: every configuration shares the observation model
                floor = polish(tracker, obs, truth[t])
                floor_ll = log_likelihood(tracker, obs, floor)
                row["floor_px"] = keypoint_px(model, camera, floor, truth_px)
            gap = floor_ll - log_likelihood(tracker, obs, step.state)
            polished_gap = floor_ll - log_likelihood(tracker, obs, polished)
            row[name] = (
                keypoint_px(model, camera, step.state, truth_px),
                gap,
                step.nfev,
                keypoint_px(model, camera, polished, truth_px),
                polished_gap,
            )
        rows.append(row)
        steps = "  ".join(
            f"{n}: {r[0]:5.2f} px gap {r[1]:7.1f}, polished {r[3]:5.2f} px gap {r[4]:7.1f}"
            for n, r in row.items()
            if n != "floor_px"
        )
        print(f"{seq.name:22s} t={t:3d} floor {row['floor_px']:5.2f} px  {steps}", flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--config", type=Path, action="append", help="TrackerConfig JSON (repeatable)")
    ap.add_argument("--every", type=int, default=10, help="test every n-th frame")
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--sequences", nargs="+", default=["paper", "palm_rotation", "fist"])
    ap.add_argument("--seed", type=int, default=0, help="render seed (tracker seeds follow)")
    ap.add_argument("--out", type=Path, default=Path("bench/out/paper_table"))
    args = ap.parse_args()
    if args.every < 1:
        ap.error("--every must be >= 1")
    configs, feasible = load_configs(ap, args.config)

    def observation_model(c):
        fields = (c.likelihood, c.cues, c.num_samples, c.circle_points, c.circle_tolerance_px)
        hidden = (c.hidden_samples, c.hidden_blend, c.clutter_hidden_samples)
        return json.dumps([fields, hidden, c.foreground], sort_keys=True)

    if len({observation_model(c) for c in configs.values()}) > 1:
        ap.error("--config files must share the observation model (one floor for all)")
    rows = []
    for name in args.sequences:
        seq = rendered_sequence(args.out, name, args.frames, args.seed)
        rows += frame_rows(seq, configs, feasible, args.every, args.seed)
    floor = float(np.mean([r["floor_px"] for r in rows]))
    figures = {"sequences": args.sequences, "every": args.every, "frames_tested": len(rows)}
    figures["floor_mean_px"] = floor
    print(f"\nfloor (the likelihood's optimum in the truth's basin): {floor:.2f} px")
    head = f"{'configuration':16s} {'step px':>8s} {'gap':>7s} {'search worse':>12s}"
    print(f"{head} {'evals/frame':>11s} {'polished px':>11s} {'gap':>7s} {'beats floor':>11s}")
    for name in configs:
        step = np.array([r[name][0] for r in rows])
        gap = np.array([r[name][1] for r in rows])
        evals = float(np.mean([r[name][2] for r in rows]))
        worse = float(100 * np.mean(gap > 0))
        polished = np.array([r[name][3] for r in rows])
        polished_gap = np.array([r[name][4] for r in rows])
        beats = float(100 * np.mean(polished_gap < 0))
        print(
            f"{name:16s} {step.mean():8.2f} {gap.mean():7.1f} {worse:11.0f}% {evals:11.0f} "
            f"{polished.mean():11.2f} {polished_gap.mean():7.1f} {beats:10.0f}%"
        )
        figures.update(
            {
                f"{name}_step_mean_px": float(step.mean()),
                f"{name}_gap_mean": float(gap.mean()),
                f"{name}_search_worse_pct": worse,
                f"{name}_evals_per_frame": evals,
                f"{name}_polished_px": float(polished.mean()),
                f"{name}_polished_gap_mean": float(polished_gap.mean()),
                f"{name}_polished_beats_floor_pct": beats,
            }
        )
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
