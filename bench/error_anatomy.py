"""Where a set of tracks' error comes from: keypoints, finger angles, global pose or fingers.

Reads the result files that `bench/paper_table.py --seeds ... --out OUT` wrote
(OUT/NAME_sSEED_METHOD.json, with the renderings under OUT/sequences) and prints:

- the error distribution over frames (percentiles; the mean with large errors capped);
- the mean 2-D error per keypoint;
- per finger angle: mean absolute error and bias (estimate - truth), and the fingers'
  MCP flexion bias by ground-truth flexion: a tracker that regresses towards a middle
  pose shows a bias that changes sign across the range;
- the mean 2-D error with the tracked global pose and the true fingers, and the other
  way round: if either is worse than the track itself, the two halves' errors
  compensate each other (a joint mode), and neither stage alone can mend them;
- the ground truth's distance from Psi (how far the poses lie from every glove sample);
- the principal directions of (estimate - truth) over all frames (rotation in the
  hand frame in deg, translation in mm, finger angles in deg): the first is the
  tracker's ERROR_DIRECTIONS[0] (`line_particles`) when OUT holds the tracks of the
  seeds it was learned on (paper_one_pass, seeds 0-4).

    python bench/error_anatomy.py --out bench/out/paper_table [--method mcnm]
        [--config configs/paper_one_pass.json]

The last line is one JSON object: `mean_px`, `median_px`, `mean_px_capped5`,
`mean_px_true_fingers`, `mean_px_true_global`, `mcp_bias_deg_by_gt` ({range: bias}),
`gt_psi_distance_median_rad`, `error_pc0` (26 values, unit length, depth positive) and
`error_pc_variance` (the first five shares).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import handtrack as ht
import numpy as np
from handtrack.config import TrackerConfig
from handtrack.io import read_json
from handtrack.metrics import FINGER_DOF_NAMES
from handtrack.pipeline import load_feasible_space
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

MCP_FLEX = [FINGER_DOF_NAMES.index(f"{f}_mcp_flex") for f in ("index", "middle", "ring", "pinky")]
GT_BINS = [(-40, 0), (0, 20), (20, 40), (40, 60), (60, 80), (80, 120)]


def track_files(out: Path, method: str):
    """(result path, result document, rendering folder) per track of OUT: each result
    names the frames it tracked (``input``), whose folder holds gt.json and camera.json."""
    for path in sorted(out.glob(f"*_{method}.json")):
        res = read_json(path)
        seq = Path(res["input"]).parent
        if not (seq / "gt.json").exists():
            seq = out / "sequences" / seq.name  # the renderings moved with OUT
        if (seq / "gt.json").exists():
            yield path, res, seq


def tracks(out: Path, method: str):
    """(result document, ground-truth document, camera) per track of OUT."""
    for _, res, seq in track_files(out, method):
        yield res, read_json(seq / "gt.json"), ht.Camera.from_json(seq / "camera.json")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("bench/out/paper_table"))
    ap.add_argument("--method", default="mcnm")
    ap.add_argument("--config", type=Path, help="for Psi (its glove_data); default: the shipped")
    a = ap.parse_args()

    errs, kp_errs, ang_err, ang_gt, gts, diffs = [], [], [], [], [], []
    swap = {"fingers": [], "global": []}
    for res, gt, cam in tracks(a.out, a.method):
        model = ht.HandModel(ht.HandShape(float(gt["hand_length_mm"])))
        est = np.array([f["state"] for f in res["frames"]], dtype=float)
        true = np.array([f["state"] for f in gt["frames"]], dtype=float)[: len(est)]
        truth_px = cam.project(model.keypoints(true))

        def err(states, truth_px=truth_px, model=model, cam=cam):
            return np.linalg.norm(cam.project(model.keypoints(states)) - truth_px, axis=2)

        e = err(est)
        errs.append(e.mean(axis=1))
        kp_errs.append(e)
        swap["fingers"].append(err(np.hstack([est[:, :6], true[:, 6:]])).mean(axis=1))
        swap["global"].append(err(np.hstack([true[:, :6], est[:, 6:]])).mean(axis=1))
        ang_err.append(np.degrees(est[:, 6:] - true[:, 6:]))
        turn = Rotation.from_rotvec(true[:, :3]).inv() * Rotation.from_rotvec(est[:, :3])
        diffs.append(
            np.hstack([np.degrees(turn.as_rotvec()), est[:, 3:6] - true[:, 3:6], ang_err[-1]])
        )
        ang_gt.append(np.degrees(true[:, 6:]))
        gts.append(true[:, 6:])
    if not errs:
        raise SystemExit(f"no {a.method} results with renderings under {a.out}")
    e = np.concatenate(errs)
    kp = np.concatenate(kp_errs)
    d_ang, g_ang = np.concatenate(ang_err), np.concatenate(ang_gt)
    fig = {
        "tracks": len(errs),
        "frames": int(e.size),
        "mean_px": float(e.mean()),
        "median_px": float(np.median(e)),
        "mean_px_capped5": float(np.minimum(e, 5).mean()),
        "mean_px_true_fingers": float(np.concatenate(swap["fingers"]).mean()),
        "mean_px_true_global": float(np.concatenate(swap["global"]).mean()),
    }
    print(f"{len(errs)} tracks, {e.size} frames: mean {e.mean():.2f} px, median {np.median(e):.2f}")
    print("  percentiles 75 / 90 / 95 / 99:", np.round(np.percentile(e, [75, 90, 95, 99]), 2))
    for cap in (5, 10):
        share = e[e > cap].sum() / e.sum()
        print(
            f"  capped at {cap} px: {np.minimum(e, cap).mean():.2f} px"
            f" ({share:.0%} of the sum above)"
        )
    print("per keypoint (px):")
    for name, v in zip(ht.KEYPOINT_NAMES, kp.mean(axis=0)):
        print(f"  {name:18s} {v:5.2f}")
    print("per finger angle (deg): mean |error|, bias")
    for i, name in enumerate(FINGER_DOF_NAMES):
        print(f"  {name:18s} {np.abs(d_ang[:, i]).mean():6.2f} {d_ang[:, i].mean():+7.2f}")
    e_mcp, g_mcp = d_ang[:, MCP_FLEX].ravel(), g_ang[:, MCP_FLEX].ravel()
    bias = {}
    print("fingers' MCP flexion bias by true flexion:")
    for lo, hi in GT_BINS:
        k = (g_mcp >= lo) & (g_mcp < hi)
        if k.any():
            bias[f"{lo}..{hi}"] = float(e_mcp[k].mean())
            print(f"  [{lo:4d}, {hi:4d}) deg: {k.sum():6d} values, bias {e_mcp[k].mean():+7.2f}")
    fig["mcp_bias_deg_by_gt"] = bias
    print(
        f"tracked global pose + true fingers: {fig['mean_px_true_fingers']:.2f} px; "
        f"true global pose + tracked fingers: {fig['mean_px_true_global']:.2f} px "
        f"(the track: {fig['mean_px']:.2f})"
    )
    config = TrackerConfig.load(a.config) if a.config else TrackerConfig()
    psi = np.asarray(load_feasible_space(config, seed=0).samples)
    d = cKDTree(psi).query(np.concatenate(gts))[0]
    fig["gt_psi_distance_median_rad"] = float(np.median(d))
    print(
        f"true finger poses to the nearest of Psi's {len(psi)} samples: median {np.median(d):.3f}"
        f" rad, p90 {np.percentile(d, 90):.3f}"
    )
    diff = np.concatenate(diffs)
    _, sv, vt = np.linalg.svd(diff - diff.mean(axis=0), full_matrices=False)
    share = sv**2 / np.sum(sv**2)
    pc0 = vt[0] * np.sign(vt[0][5])  # the depth component positive
    names = ["rot_x_deg", "rot_y_deg", "rot_z_deg", "x_mm", "y_mm", "z_mm", *FINGER_DOF_NAMES]
    print("error's principal directions: variance shares", np.round(share[:5], 3))
    print("  first:", ", ".join(f"{n} {v:+.3f}" for n, v in zip(names, pc0)))
    fig["error_pc0"] = [round(float(v), 3) for v in pc0]
    fig["error_pc_variance"] = [round(float(v), 4) for v in share[:5]]
    print(json.dumps({k: round(v, 4) if isinstance(v, float) else v for k, v in fig.items()}))


if __name__ == "__main__":
    main()
