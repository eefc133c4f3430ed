"""Is the likelihood's optimum at the truth, or biased? Measured on the rendered sequences.

For frames of each sequence (every --every-th, with the model that rendered it, and the
skin model learned on frame 0 from the true pose, as the tracker learns it):

- **edge offsets**: for every visible edge sample on the hand's outer outline (model
  silhouette on one side, not on the other), the signed distance along the outward
  normal from the sample to the nearest Canny edge pixel within +-W px (negative:
  the edge lies inside the outline).
- **scans**: the tracking log-likelihood of the true state with its depth moved by
  dz mm, and with all four fingers' flexion angles changed by d deg, for each
  ``edge_inset_px`` given; the edge term alone and the silhouette term alone for the
  depth scan. An unbiased term peaks at 0.

    python bench/likelihood_bias.py [--insets 0 0.5 1] [--every 20]
        [--sequences paper palm_rotation fist approach_retreat fast_fingers] [--seed 0]
        [--likelihood '{"edge_table_directions": 16}']

The last line is one JSON object: `edge_offset_mean_px` (outer samples, edges within
+-3 px), and per inset `inset{d}_depth_argmax_mm` (mean over frames of the scan's
argmax), `inset{d}_edge_depth_argmax_mm`, `inset{d}_flex_argmax_deg`, plus
`silhouette_depth_argmax_mm`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import handtrack as ht
import numpy as np
from handtrack import _core
from handtrack.config import TrackerConfig
from handtrack.io import read_json
from handtrack.pipeline import load_feasible_space
from one_step import tracker_at  # this script's folder is on sys.path
from paper_table import rendered_sequence

DEPTH_MM = np.arange(-30.0, 31.0, 3.0)
FLEX_DEG = np.arange(-15.0, 16.0, 3.0)
# All four fingers' MCP, PIP and DIP flexion (the thumb's joints bend about other axes).
FLEX = [i for i, n in enumerate(ht.DOF_NAMES) if n.endswith("_flex") and not n.startswith("thumb")]


def outer_edge_offsets(tracker, obs, state: np.ndarray, reach: int) -> list[int]:
    """Signed offsets (px, + outward) of the nearest edge pixel along the normal of each
    visible sample on the outer outline."""
    edges = np.asarray(obs.edges)
    h, w = edges.shape
    sil = np.asarray(tracker.projector.silhouette(state)).astype(bool)
    es = tracker.projector.edge_samples(state[None])
    steps = np.arange(-reach, reach + 1)
    out = []
    for p, n, v in zip(es["points_px"][0], es["normals"][0], es["visible"][0]):
        if not v:
            continue
        line = np.floor(p + steps[:, None] * n + 0.5).astype(int)  # the kernel's rounding
        ok = (line[:, 0] >= 0) & (line[:, 0] < w) & (line[:, 1] >= 0) & (line[:, 1] < h)
        if not (ok[0] and ok[-1]):
            continue
        inner, outer = (
            sil[line[reach - 3, 1], line[reach - 3, 0]],
            sil[line[reach + 3, 1], line[reach + 3, 0]],
        )
        if inner == outer:  # an inner outline (finger over palm) or a thin part
            continue
        hits = steps[edges[line[:, 1], line[:, 0]] != 0]
        if len(hits):
            sign = 1 if inner else -1  # the normal points out of the silhouette
            out.append(int(sign * hits[np.argmin(np.abs(hits))]))
    return out


def variant(projector, base: TrackerConfig, **fields):
    """An evaluator of the tracker's likelihood with ``fields`` laid over it."""
    config = TrackerConfig(likelihood={**base.likelihood, **fields})
    return _core.HandEvaluator(projector, config.likelihood_config())


def scan(tracker, evaluator, obs, states: np.ndarray) -> np.ndarray:
    """Tracking log-likelihoods of states under ``evaluator``, hidden samples scored by the
    tracker's policy (with this frame's constant where the policy needs one)."""
    hidden_log = tracker.hidden_sample_log(evaluator, obs, 0)
    return tracker.score(obs, states, evaluator=evaluator, hidden_log=hidden_log)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--insets", type=float, nargs="+", default=[0.0, 0.5, 1.0])
    ap.add_argument("--every", type=int, default=20)
    ap.add_argument(
        "--sequences",
        nargs="+",
        default=["paper", "palm_rotation", "fist", "approach_retreat", "fast_fingers"],
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--out", type=Path, default=Path("bench/out/paper_table"))
    ap.add_argument(
        "--likelihood",
        type=json.loads,
        default={},
        help="LikelihoodConfig fields over the tracker's, e.g. '{\"edge_table_directions\": 16}'",
    )
    a = ap.parse_args()
    base = TrackerConfig()
    base = TrackerConfig(likelihood={**base.likelihood, **a.likelihood})
    feasible = load_feasible_space(base, seed=0)
    offsets: list[int] = []
    depth = {d: [] for d in a.insets}
    flex = {d: [] for d in a.insets}
    edge_depth = {d: [] for d in a.insets}
    sil_depth = []
    for name in a.sequences:
        seq = rendered_sequence(a.out, name, a.frames, a.seed)
        gt = read_json(seq / "gt.json")
        camera = ht.Camera.from_json(seq / "camera.json")
        model = ht.HandModel(ht.HandShape(float(gt["hand_length_mm"])))
        paths = sorted((seq / "frames").iterdir())
        first = cv2.imread(str(paths[0]))
        # One observation per frame serves every likelihood variant: the cues do not
        # depend on the likelihood's parameters.
        projector = _core.Projector(model, camera, base.projection_config())
        full = {d: variant(projector, base, edge_inset_px=d) for d in a.insets}
        edge = {
            d: variant(projector, base, edge_inset_px=d, silhouette_weight=0.0) for d in a.insets
        }
        silhouette = variant(projector, base, edge_weight=0.0)
        for t in range(a.every // 2, len(paths), a.every):
            frame = cv2.imread(str(paths[t]))
            truth = np.clip(np.asarray(gt["frames"][t]["state"]), ht.DOF_LOWER, ht.DOF_UPPER)
            tr = tracker_at(model, camera, base, feasible, t, first, gt["frames"][0], truth)
            obs = tr.observe(frame)
            moved = np.repeat(truth[None], len(DEPTH_MM), axis=0)
            moved[:, 5] += DEPTH_MM
            bent = np.repeat(truth[None], len(FLEX_DEG), axis=0)
            bent[:, FLEX] += np.radians(FLEX_DEG)[:, None]
            bent = np.clip(bent, ht.DOF_LOWER, ht.DOF_UPPER)
            offsets += outer_edge_offsets(tr, obs, truth, base.likelihood_config().search_px)
            for d in a.insets:
                depth[d].append(DEPTH_MM[np.argmax(scan(tr, full[d], obs, moved))])
                flex[d].append(FLEX_DEG[np.argmax(scan(tr, full[d], obs, bent))])
                edge_depth[d].append(DEPTH_MM[np.argmax(scan(tr, edge[d], obs, moved))])
            sil_depth.append(DEPTH_MM[np.argmax(scan(tr, silhouette, obs, moved))])
    o = np.asarray(offsets)
    near = o[np.abs(o) <= 3]
    hist = {int(k): int((o == k).sum()) for k in range(-3, 4)}
    print(f"{len(sil_depth)} frames; {len(o)} outer edge samples with an edge within the window")
    print(f"nearest-edge offset along the outward normal (px: count): {hist}")
    print(f"  mean within +-3 px: {near.mean():+.3f} px (negative: edges lie inside the outline)")
    print(f"silhouette term alone: depth argmax {np.mean(sil_depth):+.2f} mm (mean over frames)")
    figures = {
        "frames": len(sil_depth),
        "edge_offset_mean_px": float(near.mean()),
        "silhouette_depth_argmax_mm": float(np.mean(sil_depth)),
    }
    for inset in a.insets:
        print(
            f"edge_inset_px {inset:g}: argmax over depth {np.mean(depth[inset]):+.2f} mm "
            f"(edge term alone {np.mean(edge_depth[inset]):+.2f} mm), "
            f"over finger flexion {np.mean(flex[inset]):+.2f} deg"
        )
        key = f"inset{inset:g}"
        figures[f"{key}_depth_argmax_mm"] = float(np.mean(depth[inset]))
        figures[f"{key}_edge_depth_argmax_mm"] = float(np.mean(edge_depth[inset]))
        figures[f"{key}_flex_argmax_deg"] = float(np.mean(flex[inset]))
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
