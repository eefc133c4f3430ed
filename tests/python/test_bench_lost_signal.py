"""bench/lost_signal.py on a tiny track with frames knocked off the hand: it counts them
lost as paper_table does and scores the stored state, so they score worst."""

import json
import subprocess
import sys
from pathlib import Path

import handtrack as ht
import numpy as np
from handtrack.io import read_init
from handtrack.pipeline import initial_fit

REPO = Path(__file__).resolve().parents[2]


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, *args], capture_output=True, text=True, timeout=600, cwd=REPO
    )


def test_frames_moved_off_the_hand_are_lost_and_score_worst(tmp_path):
    cfg = tmp_path / "light.json"
    cfg.write_text(json.dumps({"condensation_particles": 100, "threads": 1}))
    out = tmp_path / "table"
    done = run(
        str(REPO / "bench" / "paper_table.py"),
        *("--frames", "8", "--sequences", "paper", "--methods", "condensation"),
        *("--out", str(out), "--config", str(cfg), "--fingers", "synthetic"),
    )
    assert done.returncode == 0, done.stderr[-2000:]
    path = out / "paper_synthetic_condensation.json"
    result = json.loads(path.read_text())
    seq = out / "sequences" / "paper_8_synthetic"
    camera = ht.Camera.from_json(seq / "camera.json")
    model = initial_fit(read_init(seq / "init.json"), camera).model
    # Frames 5-7 reported 60 mm to the side of what was tracked: far off the hand.
    for frame in result["frames"][5:]:
        state = np.array(frame["state"])
        state[3] += 60.0
        frame["state"] = state.tolist()
        frame["keypoints_2d_px"] = camera.project(model.keypoints(state)).tolist()
    path.write_text(json.dumps(result))

    done = run(
        str(REPO / "bench" / "lost_signal.py"), "--out", str(out), "--method", "condensation"
    )
    assert done.returncode == 0, done.stderr[-2000:]
    f = json.loads(done.stdout.strip().splitlines()[-1])
    assert f["frames"] == 8 and f["tracks"] == 1
    assert f["lost_frames"] >= 3  # the three moved frames (CONDENSATION may lose more)
    # Scored where the result says the hand is: the moved frames cover little of the
    # foreground and find few of its edges.
    for signal in ("silhouette_recall", "edge_hits"):
        assert f[f"auc_{signal}"] > 0.9, (signal, f)
