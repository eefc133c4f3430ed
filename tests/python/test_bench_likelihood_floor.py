"""bench/likelihood_floor.py end to end on a tiny budget: the likelihood's optimum in
the truth's basin lies near the truth, and a light search ends below it."""

import json
import subprocess
import sys
from pathlib import Path

from test_bench_one_step import config_args

REPO = Path(__file__).resolve().parents[2]
SCRIPT = str(REPO / "bench" / "likelihood_floor.py")


def test_floor_lies_near_the_truth_and_the_search_above_it(tmp_path):
    run = subprocess.run(
        [sys.executable, SCRIPT, "--frames", "7", "--every", "3", "--sequences", "paper"]
        + ["--out", str(tmp_path / "t")]
        + config_args(tmp_path, {"light": {}}),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    figures = json.loads(run.stdout.strip().splitlines()[-1])
    assert figures["frames_tested"] == 2  # frames 3 and 6 of 7
    # The long joint search from the truth stays within ~1 px of it (0.72 px over 120
    # frames of five sequences, BENCHMARKS.md); a 4 + 2 simplex step from the truth of
    # the previous frame lands farther off and scores lower.
    assert 0 < figures["floor_mean_px"] < 1.5, figures
    assert figures["light_step_mean_px"] > figures["floor_mean_px"], figures
    assert figures["light_gap_mean"] > 0, figures
    assert figures["light_evals_per_frame"] > 0
    # Polishing the step's estimate where it is, under the same likelihood, only ever
    # raises its score (a block's result is kept only where it scores better).
    assert figures["light_polished_gap_mean"] <= figures["light_gap_mean"], figures
    assert figures["light_polished_px"] > 0


def test_configs_with_different_observation_models_are_refused(tmp_path):
    paths = config_args(tmp_path, {"a": {}, "b": {"num_samples": 100}})
    run = subprocess.run(
        [sys.executable, SCRIPT, "--frames", "4", "--out", str(tmp_path / "t")] + paths,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 2 and "observation model" in run.stderr, run.stderr
