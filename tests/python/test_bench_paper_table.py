"""bench/paper_table.py end to end on a tiny budget: two seeds give two renderings,
two tracks, and a summary with the spread over seeds."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]


def test_paper_table_over_two_seeds(tmp_path):
    cfg = tmp_path / "light.json"
    cfg.write_text(json.dumps({"condensation_particles": 100, "threads": 1}))
    out = tmp_path / "table"
    run = subprocess.run(
        [sys.executable, str(REPO / "bench" / "paper_table.py"), "--frames", "3"]
        + ["--sequences", "paper", "--methods", "condensation", "--seeds", "0", "1"]
        + ["--out", str(out), "--config", str(cfg)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    figures = json.loads(run.stdout.strip().splitlines()[-1])
    assert figures["seeds"] == [0, 1]
    assert len(figures["condensation_paper_lost_frames_per_seed"]) == 2
    assert (
        figures["condensation_paper_lost_frames_per_seed"][0]
        == (figures["condensation_paper_lost_frames"])
    )
    per_seed = []
    for name in ("paper_condensation.json", "paper_s1_condensation.json"):
        frames = json.loads((out / name).read_text())["frames"]
        assert len(frames) == 3
    for seq in ("paper_3", "paper_3_s1"):
        gt = json.loads((out / "sequences" / seq / "gt.json").read_text())
        per_seed.append(np.array(gt["frames"][1]["keypoints_2d_px"]))
    assert not np.allclose(per_seed[0], per_seed[1])  # each seed renders its own sequence
    lines = [ln for ln in run.stdout.splitlines() if ln.startswith("paper ")]
    px = [float(ln.split(" px ")[1].split()[0]) for ln in lines]
    assert len(px) == 2
    assert abs(figures["condensation_mean_px"] - np.mean(px)) < 0.01  # printed to 2 decimals
    assert abs(figures["condensation_mean_px_sd_over_seeds"] - np.std(px)) < 0.01


def test_paper_table_builds_psi_from_its_config(tmp_path):
    """Psi follows --config (its glove_data here): a folder with no recordings in it
    is refused by name, before any sequence is rendered."""
    empty = tmp_path / "no_gloves"
    empty.mkdir()
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps({"glove_data": str(empty)}))
    run = subprocess.run(
        [sys.executable, str(REPO / "bench" / "paper_table.py"), "--frames", "3"]
        + ["--sequences", "paper", "--methods", "mcnm", "--out", str(tmp_path / "t")]
        + ["--config", str(cfg)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode != 0 and "no_gloves" in run.stderr, run.stderr[-2000:]
    assert not (tmp_path / "t" / "sequences").exists()


def test_clutter_set_names_the_clutter_heavy_renderings(tmp_path):
    """--clutter-set tracks the paper-like sequence of the eight seeds whose frame-0
    foreground fails the precision gate, whatever --sequences and --seeds say."""
    cfg = tmp_path / "light.json"
    cfg.write_text(json.dumps({"condensation_particles": 50, "threads": 1}))
    run = subprocess.run(
        [sys.executable, str(REPO / "bench" / "paper_table.py"), "--frames", "2"]
        + ["--sequences", "fist", "--seeds", "0", "--methods", "condensation"]
        + ["--clutter-set", "--out", str(tmp_path / "t"), "--config", str(cfg)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    figures = json.loads(run.stdout.strip().splitlines()[-1])
    assert figures["sequences"] == ["paper"]
    assert figures["seeds"] == [3, 6, 9, 35, 53, 68, 89, 97]
    rendered = sorted(p.name for p in (tmp_path / "t" / "sequences").iterdir())
    assert rendered == sorted(f"paper_2_s{s}" for s in figures["seeds"])
