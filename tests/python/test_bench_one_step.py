"""bench/one_step.py end to end on a tiny budget: every tested frame starts from the
ground truth and lands near it, for two configurations and two lags."""

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

LIGHT = {
    "finger_simplices": 4,
    "global_simplices": 2,
    "max_alternations": 1,
    "max_iter_discrete": 10,
    "max_iter_continuous": 10,
    "max_iter_global": 20,
    "threads": 1,
}


def config_args(folder: Path, variants: dict) -> list[str]:
    """``--config`` arguments for LIGHT plus each variant's fields, one NAME.json each."""
    args = []
    for name, extra in variants.items():
        path = folder / f"{name}.json"
        path.write_text(json.dumps({**LIGHT, **extra}))
        args += ["--config", str(path)]
    return args


def test_one_step_from_ground_truth(tmp_path):
    configs = config_args(tmp_path, {"light": {}, "light_m8": {"circle_points": 8}})
    run = subprocess.run(
        [sys.executable, str(REPO / "bench" / "one_step.py"), "--frames", "7", "--every", "2"]
        + ["--lag", "1", "3", "--sequences", "paper", "--out", str(tmp_path / "t")]
        + configs,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    figures = json.loads(run.stdout.strip().splitlines()[-1])
    for name in ("light", "light_m8"):
        assert figures[f"{name}_lag1_frames"] == 3  # frames 1, 3, 5 of 7
        assert figures[f"{name}_lag3_frames"] == 2  # frames 3, 5
        for lag in (1, 3):
            key = f"{name}_lag{lag}"
            # One step from the truth stays near it (~1.7 px here; the keypoints move
            # ~2.7 px per frame, so frame 5 lies 13 px from frame 0's pose).
            assert 0 < figures[f"{key}_mean_px"] < 4.0, figures
            assert figures[f"{key}_median_px"] <= figures[f"{key}_max_px"]
            assert figures[f"{key}_evals_per_frame"] > 0
    # One rendering, from the recordings next to the checkout if there are any, else
    # from the generator (in a folder of its own: paper_table.rendered_sequence).
    (seq,) = (tmp_path / "t" / "sequences").iterdir()
    source = json.loads((seq / "gt.json").read_text())["finger_source"]
    assert seq.name == ("paper_7_synthetic" if source == "synthetic" else "paper_7"), source
