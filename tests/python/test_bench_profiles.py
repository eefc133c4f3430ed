"""bench/frame_profile.py, likelihood.py, likelihood_bias.py and track_anatomy.py end to end on a
tiny budget."""

import json
import os
import subprocess
import sys
from pathlib import Path

from handtrack.glove import default_data_dir
from test_bench_one_step import config_args

REPO = Path(__file__).resolve().parents[2]


def run(script: str, *args: str) -> dict:
    done = subprocess.run(
        [sys.executable, str(REPO / "bench" / script), *args],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=REPO,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_frame_profile_accounts_for_the_frame(tmp_path):
    (config,) = config_args(tmp_path, {"light": {"refine_particles": 1}})[1:]
    f = run("frame_profile.py", "--config", config, "--frames", "6", "--out", str(tmp_path / "t"))
    stages = ["observe", "global", "fingers", "refine"]
    for stage in stages[1:]:
        assert f[f"{stage}_evals"] > 0 and f[f"{stage}_us_per_eval"] > 0, (stage, f)
    # The stages and the rest add up to the frame: nothing is counted twice.
    assert f["other_ms"] >= 0
    total = sum(f[f"{s}_ms"] for s in stages) + f["other_ms"]
    assert abs(total - f["ms_per_frame"]) < 1e-6 * f["ms_per_frame"], f
    assert 0 < f["mean_px"] < 10, f  # tracked from the truth of frame 0, five frames
    # The run says which Psi it searched: the recordings beside this checkout, if any.
    found = default_data_dir()
    assert f["feasible_space"] == (str(found) if found else "synthetic"), f
    # CPU over wall time: at most every core, and some work in every stage.
    for key in ["cores_busy"] + [f"{s}_cores_busy" for s in stages]:
        assert 0 < f[key] <= (os.cpu_count() or 1) + 0.25, (key, f)
    # An ensemble's members are all timed: two members, about twice the evaluations
    # (member 0 is the single tracker; member 1's draws differ).
    (pair,) = config_args(tmp_path, {"pair": {"refine_particles": 1, "ensemble": 2}})[1:]
    g = run("frame_profile.py", "--config", pair, "--frames", "6", "--out", str(tmp_path / "t"))
    for stage in stages[1:]:
        assert 1.5 < g[f"{stage}_evals"] / f[f"{stage}_evals"] < 2.5, (stage, f, g)
    total = sum(g[f"{s}_ms"] for s in stages) + g["other_ms"]
    assert g["other_ms"] >= 0 and abs(total - g["ms_per_frame"]) < 1e-6 * g["ms_per_frame"]
    # ... and then tracked side by side (the script refuses to go on if the estimates
    # differ); the single tracker has no such pass.
    assert g["fps_side_by_side"] > 0 and 0 < g["cores_busy_side_by_side"] <= os.cpu_count() + 0.25
    assert "fps_side_by_side" not in f


def test_likelihood_bias_sees_the_inset_move_the_depth_optimum(tmp_path):
    f = run(
        "likelihood_bias.py",
        *("--frames", "7", "--every", "3", "--sequences", "paper", "--insets", "0", "2"),
        *("--out", str(tmp_path / "t")),
    )
    assert f["frames"] == 2  # frames 1 and 4 of 7
    assert -3 <= f["edge_offset_mean_px"] <= 3
    # Expecting the edge 2 px inside the outline makes a nearer (larger) hand fit the
    # same edges: the edge term's depth optimum moves towards the camera.
    assert f["inset2_edge_depth_argmax_mm"] < f["inset0_edge_depth_argmax_mm"], f
    assert abs(f["silhouette_depth_argmax_mm"]) <= 6, f


def test_track_anatomy_compares_the_estimate_with_the_truth(tmp_path):
    (config,) = config_args(tmp_path, {"light": {"finger_wide_simplices": 2}})[1:]
    f = run(
        "track_anatomy.py",
        *("--config", config, "--sequence", "paper", "--seed", "0", "--frames", "6"),
        *("--out", str(tmp_path / "t")),
    )
    assert f["frames"] == 6 and 0 < f["mean_px"] < 10, f
    assert 0 <= f["wide_wins"] <= 6 and 0 <= f["joint_mode_pct"] <= f["truth_better_pct"] <= 100
    # Near the truth, replacing half of the estimate by the truth's changes its score by
    # a bounded amount, and the rotation error is a few degrees.
    assert all(
        abs(f[k]) < 300
        for k in (
            "true_g_minus_estimate",
            "true_theta_minus_estimate",
            "truth_edge_minus_estimate",
            "truth_silhouette_minus_estimate",
        )
    )
    assert len(f["rot_err_rms_deg"]) == 3 and max(f["rot_err_rms_deg"]) < 15, f


def test_likelihood_bench_names_its_figures_and_checks_the_palm_reuse():
    # The script itself asserts that the reference computes the same terms and that
    # the evaluators with and without the palm reuse give identical values.
    f = run("likelihood.py", "--states", "40", "--reference-states", "4", "--repeats", "1")
    for tag in ("320x240", "320x240_K100", "320x240_K400", "640x480"):
        assert f[f"us_per_eval_1core_{tag}"] > 0 and f[f"speedup_vs_reference_{tag}"] > 0, tag
    for name in ("fingers", "mixed"):
        assert f[f"palm_reuse_speedup_320x240_{name}"] > 0, f
    for tag in ("", "_gated"):  # the script asserts the table ranks states as the search
        assert f[f"edge_table_speedup_320x240{tag}"] > 0, f
        assert f[f"edge_table_build_ms_320x240{tag}"] > 0, f
    assert f["speedup_vs_reference_320x240_edge_table"] > 0, f
    for config in ("fast", "fast_pair", "paper_one_pass", "realtime"):  # every configs/*.json
        for states in ("mixed", "held"):
            assert f[f"us_per_eval_1core_320x240_{config}_{states}"] > 0, f


def test_compare_builds_finds_a_build_identical_to_itself():
    import handtrack

    installed = Path(handtrack.__file__).resolve().parent.parent
    f = run("compare_builds.py", "--other", str(installed), "--rounds", "2", "--states", "200")
    assert f["identical"] is True, f
    for kind in ("mixed", "held"):
        assert f[f"{kind}_us_this"] > 0 and f[f"{kind}_us_other"] > 0, f
        assert 0.2 < f[f"{kind}_speedup"] < 5, f  # the same build: near 1 on a quiet machine


def test_compare_builds_evaluates_as_a_configurations_search():
    import handtrack

    installed = Path(handtrack.__file__).resolve().parent.parent
    config = REPO / "configs" / "paper_one_pass.json"
    f = run(
        "compare_builds.py",
        *("--other", str(installed), "--search", str(config), "--rounds", "2", "--states", "100"),
    )
    # The 12 sets of the bench scene's likelihoods, and the search's mixed and held.
    assert f["identical"] is True and f["sets"] == 14, f
    assert f["search"] == str(config), f
    assert f["mixed_us_this"] > 0 and f["held_us_other"] > 0, f


def test_compare_builds_tracks_the_same_frames_with_the_same_build(tmp_path):
    import handtrack

    installed = Path(handtrack.__file__).resolve().parent.parent
    (config,) = config_args(tmp_path, {"light": {}})[1:]
    f = run(
        "compare_builds.py",
        *("--other", str(installed), "--tracker", config, "--frames", "5"),
        *("--out", str(tmp_path / "t")),
    )
    assert f["frames"] == 4 and f["identical_frames"] == 4, f  # same build, same seed
    assert f["fps_this"] > 0 and f["fps_other"] > 0, f


def test_compare_builds_refuses_a_folder_without_handtrack(tmp_path):
    done = subprocess.run(
        [sys.executable, str(REPO / "bench" / "compare_builds.py"), "--other", str(tmp_path)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode != 0 and "no handtrack package" in done.stderr, done.stderr


def test_projection_stages_times_every_step_of_every_configuration():
    f = run("projection_stages.py", "--states", "20", "--rounds", "2")
    shipped = sorted(p.stem for p in (REPO / "configs").glob("*.json"))
    assert shipped
    for name in ["defaults", *shipped]:
        for states in ("mixed", "held"):
            for step in ("forward", "outlines", "edge_samples", "silhouette", "eval"):
                value = f[f"{name}_{states}_{step}_us"]
                assert 0 < value < 1e5, (name, states, step, f)
