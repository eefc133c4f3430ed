"""``handtrack demo``: the bundled default job.

Synthesises the paper-like sequence (fingers bend and extend while the hand
moves across a cluttered background), tracks it with the MCNM tracker, and
writes the overlay video, result.json, angles.csv, a BVH file and a plot of
tracked against ground-truth joint angles, then prints the accuracy.
"""

from __future__ import annotations

import json
from pathlib import Path

from .config import TrackerConfig
from .metrics import evaluate_track, plot_angles
from .model import Camera
from .pipeline import track
from .synth import make_sequence


def run_demo(
    out: Path,
    seed: int = 0,
    frames: int = 60,
    sequence: str = "paper",
    handedness: str = "right",
    config: str | None = None,
) -> int:
    """Render ``sequence`` (a hand of ``handedness``) and track it with ``config`` (a
    shipped configuration's name or a JSON path; default the paper's tracker)."""
    out = Path(out)
    tracker_config = TrackerConfig.load(config) if config else TrackerConfig()
    out.mkdir(parents=True, exist_ok=True)
    seq = out / "sequence"
    print(
        f"demo: rendering {frames} frames of the '{sequence}' sequence ({handedness} hand) "
        f"into {seq}"
    )
    make_sequence(sequence, seq, n_frames=frames, seed=seed, handedness=handedness)
    result = out / "result.json"
    summary = track(
        seq / "frames",
        seq / "camera.json",
        seq / "init.json",
        result,
        config=tracker_config,
        seed=seed,
        overlay_path=out / "overlay.mp4",
        csv_path=out / "angles.csv",
        bvh_path=out / "motion.bvh",
    )
    camera = Camera.from_json(seq / "camera.json")
    _, stats = evaluate_track(result, seq / "gt.json", camera)
    plot_angles(result, seq / "gt.json", out / "angles.png", title=f"handtrack demo: {sequence}")
    (out / "accuracy.json").write_text(json.dumps(stats, indent=2, default=float) + "\n")
    print(
        f"demo: {summary.frames} frames at {summary.fps:.1f} frames/s; mean 2-D error "
        f"{stats['mean_px']:.2f} px, 3-D {stats['mean_mm']:.1f} mm, angles "
        f"{stats['mean_angle_deg']:.1f} deg, {stats['lost_frames']} lost frames"
    )
    print(f"demo: wrote {out}/overlay.mp4, angles.png, result.json, angles.csv, motion.bvh")
    return 0
