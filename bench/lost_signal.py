"""Which per-frame signal marks a lost frame: image evidence at the reported state.

Reads the result files that `bench/paper_table.py --seeds ... --out OUT` wrote (as
`bench/error_anatomy.py` does), replays each track's image cues (the same skin model,
learned on frame 0, and the same foreground near the previous estimate) and scores
the reported state of every frame. A frame is lost as paper_table counts it: mean
2-D keypoint error above 0.2 x the true wrist-to-middle-MCP length. Per signal it
prints the ROC area (the chance that a lost frame scores worse than a kept one) and
the precision and recall of flagging the worst 1 / 2 / 5 % of frames.

Signals, low = lost: `quality` (the tracker's silhouette F2, what `lost` thresholds),
`log_likelihood` (the tracker's), `silhouette_precision` (model pixels that are
foreground) and `silhouette_recall`, `edge_hits` (visible samples with an edge in
the window), `worst_digit_edge_hits`, `edge_log_per_sample`, and `edge_hits_vs_start`
(edge_hits over the track's median of its first 10 frames).

    python bench/lost_signal.py --out OUT [--out OUT2 ...] [--method mcnm]

The last line is one JSON object: `frames`, `lost_frames`, `tracks` and, per signal,
`auc_<signal>` and `precision_at_2pct_<signal>`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from error_anatomy import track_files  # this script's folder is on sys.path
from handtrack import _core
from handtrack.config import TrackerConfig
from handtrack.frames import FrameSource
from handtrack.io import read_init
from handtrack.metrics import evaluate_track
from handtrack.model import Camera
from handtrack.pipeline import initial_fit, load_feasible_space
from handtrack.tracker import Tracker
from scipy.stats import mannwhitneyu

EDGE_HIT_LOG = 0.5  # log p_k above this: an edge near the sample (p_k = 1 without one)


def frame_signals(result: dict, seq: Path, feasible) -> dict[str, np.ndarray]:
    """Per frame of one track: whether it is lost, and every signal."""
    config = TrackerConfig.from_dict(result["config"])
    camera = Camera.from_json(seq / "camera.json")
    fit = initial_fit(read_init(seq / "init.json"), camera)
    tracker = Tracker(fit.model, camera, config, feasible, seed=int(result["seed"]))
    frames = result["frames"]
    per_frame, _ = evaluate_track(result, seq / "gt.json")  # paper_table's lost frames
    lost = dict(zip(per_frame["index"].tolist(), per_frame["lost"].tolist()))
    per_solid = tracker.projector.samples_per_solid
    solid = np.repeat(np.arange(len(per_solid)), per_solid)  # each edge sample's solid
    on_digit = [(solid - 1) // 3 == d for d in range(5)]  # solid 0 is the palm
    rows = []
    with FrameSource(seq / "frames") as source:
        for i, (frame, (_, image)) in enumerate(zip(frames, source)):
            state = np.asarray(frame["state"], dtype=float)
            if i == 0:
                tracker.initialise(image, fit.state)
            else:
                tracker.history = [np.asarray(frames[i - 1]["state"], dtype=float)]
            obs = tracker.observe(image)
            parts = tracker.evaluator.parts(obs, state)
            s = tracker.projector.edge_samples(state)
            visible = s["visible"][0].astype(bool)
            # The edge term the track searched under (a clutter-heavy track's own).
            likelihood = (
                config.clutter_likelihood_config()
                if tracker.clutter_active
                else config.likelihood_config()
            )
            terms = _core.edge_log_terms(
                obs, s["points_px"][0], s["normals"][0], visible, likelihood
            )
            hit = (terms > EDGE_HIT_LOG) & visible
            digit_hits = [hit[m & visible].mean() for m in on_digit if (m & visible).sum() >= 3]
            both = 0.5 * (obs.foreground_count + parts.model_area_px - parts.xor_px)
            rows.append(
                (
                    frame["quality"],
                    frame["log_likelihood"],
                    both / max(parts.model_area_px, 1.0),
                    both / max(obs.foreground_count, 1.0),
                    hit.sum() / max(visible.sum(), 1),
                    min(digit_hits, default=1.0),
                    parts.edge_log / max(visible.sum(), 1),
                )
            )
    names = (
        "quality",
        "log_likelihood",
        "silhouette_precision",
        "silhouette_recall",
        "edge_hits",
        "worst_digit_edge_hits",
        "edge_log_per_sample",
    )
    out = dict(zip(names, np.array(rows, dtype=float).T))
    out["edge_hits_vs_start"] = out["edge_hits"] / max(np.median(out["edge_hits"][:10]), 1e-9)
    out["lost"] = np.array([lost[f["index"]] for f in frames], dtype=bool)
    return out


def roc_area(score: np.ndarray, lost: np.ndarray) -> float:
    """P(a lost frame scores below a kept one), ties counted half (Mann-Whitney U)."""
    a, b = score[lost], score[~lost]
    if len(a) == 0 or len(b) == 0:
        return float("nan")
    return float(1.0 - mannwhitneyu(a, b).statistic / (len(a) * len(b)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, action="append", required=True)
    ap.add_argument("--method", default="mcnm")
    a = ap.parse_args()

    feasible, per_track = None, []
    for out in a.out:
        for path, result, seq in track_files(out, a.method):
            if feasible is None:  # every track of these runs searches the same Psi
                feasible = load_feasible_space(TrackerConfig.from_dict(result["config"]))
            per_track.append(frame_signals(result, seq, feasible))
            print(f"{path.name}: {int(per_track[-1]['lost'].sum())} lost frames", flush=True)
    if not per_track:
        raise SystemExit(f"no *_{a.method}.json results with their renderings under {a.out}")
    data = {k: np.concatenate([t[k] for t in per_track]) for k in per_track[0]}
    lost = data.pop("lost")
    summary = {"frames": int(len(lost)), "lost_frames": int(lost.sum()), "tracks": len(per_track)}
    print(f"{len(lost)} frames of {len(per_track)} tracks, {int(lost.sum())} lost")
    print(f"{'signal (low = lost)':24s} {'ROC area':>8s}   precision / recall, worst 1 / 2 / 5 %")
    for name, score in data.items():
        auc = roc_area(score, lost)
        cells = []
        for pct in (1, 2, 5):
            flagged = score <= np.percentile(score, pct)
            precision = (flagged & lost).sum() / max(flagged.sum(), 1)
            recall = (flagged & lost).sum() / max(lost.sum(), 1)
            cells.append(f"{precision:.2f} / {recall:.2f}")
            if pct == 2:
                summary[f"precision_at_2pct_{name}"] = round(float(precision), 3)
        summary[f"auc_{name}"] = round(auc, 3)
        print(f"{name:24s} {auc:8.3f}   " + "   ".join(cells))
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
