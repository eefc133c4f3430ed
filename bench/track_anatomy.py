"""Why a track goes wrong, frame by frame: the search, or the likelihood.

Replays one rendered sequence exactly as `bench/paper_table.py` tracks it (same
fit of init.json, same seed, so the same track) and logs per frame:

- `px`: the mean 2-D keypoint error of `Tracker.step`'s estimate (polished
  where the configuration polishes; `smooth_output`, applied by the pipeline,
  is left out);
- `wide`: whether the finger stage's best particle came from one of the
  `finger_wide_simplices` (beyond the paper);
- the tracking log-likelihood of the search's estimate (before the output
  polish and smoothing), and of four states against it: the truth (`truth`),
  the truth's global pose with the tracked fingers (`true_g`), the tracked
  pose with the true fingers (`true_theta`). `truth` > 0 means the search
  missed a better state; < 0 that the likelihood prefers the estimate. Two
  large negative hybrids beside a positive `truth` mean a joint mode: wrong
  rotation and wrong fingers that neither alternating stage can leave alone;
- the truth's edge term and silhouette term minus the estimate's (`edge`, `sil`,
  each times its weight): which term prefers the estimate where `truth` < 0
  (the rest of `truth` is the credit of the samples hidden in one but not the other);
- the rotation error about the camera's x, y and z axes (deg).

    python bench/track_anatomy.py [--config configs/paper_one_pass.json]
        [--sequence palm_rotation] [--seed 4] [--frames 150]

The last line is one JSON object: `frames`, `mean_px`, `wide_wins`,
`truth_better_pct` (frames where the truth scores higher than the estimate),
`joint_mode_pct` (the truth higher while both hybrids score lower than the
estimate), the medians `truth_minus_estimate`, `true_g_minus_estimate`,
`true_theta_minus_estimate`, `truth_edge_minus_estimate`,
`truth_silhouette_minus_estimate`, and `rot_err_rms_deg` / `rot_err_mean_deg`
(x, y, z in the camera frame).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import handtrack as ht
import numpy as np
from handtrack.config import TrackerConfig
from handtrack.frames import FrameSource
from handtrack.io import read_init, read_json
from handtrack.pipeline import initial_fit, load_feasible_space
from handtrack.tracker import Tracker
from paper_table import finger_motion, rendered_sequence  # this script's folder is on sys.path
from scipy.spatial.transform import Rotation


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", type=Path, default="paper_one_pass")
    ap.add_argument("--sequence", default="palm_rotation")
    ap.add_argument("--seed", type=int, default=4)
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--out", type=Path, default=Path("bench/out/paper_table"))
    a = ap.parse_args()
    config = TrackerConfig.load(a.config)
    # Rendered from the configuration's glove recordings, as paper_table.py renders
    # them: a copy of bench/ outside the checkout would otherwise find none.
    seq = rendered_sequence(
        a.out, a.sequence, a.frames, a.seed, finger_motion(data_dir=config.glove_data)
    )
    camera = ht.Camera.from_json(seq / "camera.json")
    fit = initial_fit(read_init(seq / "init.json"), camera)
    gt = read_json(seq / "gt.json")["frames"]
    # Psi as paper_table.py --seeds builds it (seed 0: it matters only for the synthetic
    # fallback set, used where no glove recordings are found).
    tracker = Tracker(fit.model, camera, config, load_feasible_space(config, seed=0), a.seed)

    seen = {}  # what the wrapped finger stage saw on this frame
    run = tracker._run

    def spying_run(obs, starts, simplices, free, *args, **kw):
        r = run(obs, starts, simplices, free, *args, **kw)
        if len(free) == 20 and kw.get("evaluator") is None:
            seen["obs"], seen["finger_ll"] = obs, np.asarray(r["log_likelihood"])
        return r

    tracker._run = spying_run
    local = config.finger_simplices - min(config.finger_wide_simplices, config.finger_simplices)
    rows = []
    print(
        f"{'frame':>5} {'px':>6} {'wide':>4} {'estimate':>9} {'truth':>7} {'true_g':>7} "
        f"{'true_theta':>10} {'edge':>7} {'sil':>7}   rotation error x / y / z deg"
    )
    with FrameSource(seq / "frames") as frames:
        for i, frame in frames:
            if i == 0:
                tracker.initialise(frame, fit.state)
                weights = (  # the search's likelihood, fixed on frame 0 for the track
                    config.clutter_likelihood_config()
                    if tracker.clutter_active
                    else config.likelihood_config()
                )
            est = tracker.step(frame)
            search = tracker.history[-1]  # the search's estimate, before polish / smoothing
            truth = np.clip(np.asarray(gt[i]["state"]), ht.DOF_LOWER, ht.DOF_UPPER)
            states = np.stack(
                [
                    search,
                    truth,
                    np.concatenate([truth[:6], search[6:]]),
                    np.concatenate([search[:6], truth[6:]]),
                ]
            )
            ll = tracker.score(seen["obs"], states)
            kp = camera.project(fit.model.keypoints(est.state))
            px = float(np.linalg.norm(kp - np.asarray(gt[i]["keypoints_2d_px"]), axis=1).mean())
            err = Rotation.from_rotvec(est.state[:3]) * Rotation.from_rotvec(truth[:3]).inv()
            rot = np.degrees(err.as_rotvec())
            wide = bool(int(np.argmax(seen["finger_ll"])) >= local)
            mine, true = (tracker.evaluator.parts(seen["obs"], x) for x in (search, truth))
            edge_d = weights.edge_weight * (true.edge_log - mine.edge_log)
            sil_d = weights.silhouette_weight * (true.silhouette_log - mine.silhouette_log)
            rows.append((px, wide, *(ll[1:] - ll[0]), *rot, edge_d, sil_d))
            print(
                f"{i:5d} {px:6.2f} {'W' if wide else '':>4} {ll[0]:9.1f} {ll[1] - ll[0]:+7.1f} "
                f"{ll[2] - ll[0]:+7.1f} {ll[3] - ll[0]:+10.1f} {edge_d:+7.1f} {sil_d:+7.1f}   "
                f"{rot[0]:+6.1f} {rot[1]:+6.1f} {rot[2]:+6.1f}",
                flush=True,
            )
    r = np.array(rows, dtype=float)
    truth_d, g_d, theta_d = r[:, 2], r[:, 3], r[:, 4]
    figures = {
        "frames": len(r),
        "mean_px": float(r[:, 0].mean()),
        "wide_wins": int(r[:, 1].sum()),
        "truth_better_pct": float(100 * np.mean(truth_d > 0)),
        "joint_mode_pct": float(100 * np.mean((truth_d > 0) & (g_d < 0) & (theta_d < 0))),
        "truth_minus_estimate": float(np.median(truth_d)),
        "true_g_minus_estimate": float(np.median(g_d)),
        "true_theta_minus_estimate": float(np.median(theta_d)),
        "truth_edge_minus_estimate": float(np.median(r[:, 8])),
        "truth_silhouette_minus_estimate": float(np.median(r[:, 9])),
        "rot_err_rms_deg": [float(v) for v in np.sqrt((r[:, 5:8] ** 2).mean(axis=0))],
        "rot_err_mean_deg": [float(v) for v in r[:, 5:8].mean(axis=0)],
    }
    print(
        f"{a.sequence} seed {a.seed}: {figures['mean_px']:.2f} px; the truth scores higher on "
        f"{figures['truth_better_pct']:.0f} % of the frames, a joint mode on "
        f"{figures['joint_mode_pct']:.0f} %; wide simplices win {figures['wide_wins']} frames"
    )
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
