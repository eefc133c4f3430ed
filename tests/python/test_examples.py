"""The scripts in examples/ stay working: each runs on real (rendered) data."""

import subprocess
import sys
from pathlib import Path

import bvh
import handtrack as ht
import numpy as np
import pytest
from handtrack.glove import save_angles
from handtrack.synth import make_sequence
from handtrack.synthetic_glove import generate

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def run(script, *args):
    r = subprocess.run(
        [sys.executable, str(EXAMPLES / script), *map(str, args)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    return r.stdout


@pytest.fixture(scope="module")
def seq(tmp_path_factory):
    out = tmp_path_factory.mktemp("ex") / "paper"
    make_sequence("paper", out, n_frames=3, seed=2)
    return out


def test_track_frame_by_frame(seq):
    out = run(
        "track_frame_by_frame.py",
        seq / "frames",
        seq / "camera.json",
        seq / "init.json",
        "--frames",
        3,
    )
    assert out.count("frame ") == 3 and "wrist" in out
    smoothed = run(
        "track_frame_by_frame.py",
        seq / "frames",
        seq / "camera.json",
        seq / "init.json",
        "--frames",
        3,
        "--smooth",
    )
    lines = [line for line in smoothed.splitlines() if line.startswith("frame ")]
    assert [line.split()[1] for line in lines] == ["0", "1", "2"]
    assert all(line.endswith("(smoothed)") for line in lines)
    # Frame 1 is the average of frames 0-2: its wrist differs from the raw one.
    raw = [line for line in out.splitlines() if line.startswith("frame ")]
    assert lines[1].split("mm")[0] != raw[1].split("mm")[0]


def test_track_frame_by_frame_left_hand(seq, tmp_path):
    """The same sequence mirrored into a left hand's: the wrist's x changes sign, the
    angles and quality stay (the tracker sees the same right hand)."""
    left = tmp_path / "left"
    make_sequence("paper", left, n_frames=3, seed=2, handedness="left")
    lines = {
        name: [ln for ln in run(*args).splitlines() if ln.startswith("frame ")]
        for name, args in (
            ("right", ("track_frame_by_frame.py", *(seq / f for f in FILES), "--frames", 2)),
            ("left", ("track_frame_by_frame.py", *(left / f for f in FILES), "--frames", 2)),
        )
    }
    assert len(lines["left"]) == len(lines["right"]) == 2
    for lr, ll in zip(lines["right"], lines["left"]):
        wr, wl = (np.array(ln.split("[")[1].split("]")[0].split(), float) for ln in (lr, ll))
        np.testing.assert_allclose(wl, wr * [-1, 1, 1], atol=0.051)  # printed to 0.1 mm
        assert lr.split("index")[1] == ll.split("index")[1]  # angles and quality


FILES = ("frames", "camera.json", "init.json")


def test_build_feasible_space(tmp_path):
    theta = generate(500, rng=np.random.default_rng(0))
    rec = tmp_path / "rec.csv"
    save_angles(rec, theta)
    out = run("build_feasible_space.py", rec, tmp_path / "psi.flann")
    assert "saved" in out
    space = ht.FeasibleSpace.load(str(tmp_path / "psi.flann"))
    assert space.size <= 500 and space.dim == 20


def test_export_bvh(seq, tmp_path):
    gt = seq / "gt.json"  # gt.json is in the result.json format
    out = tmp_path / "m.bvh"
    run("export_bvh.py", gt, out)
    mocap = bvh.Bvh(out.read_text())
    assert mocap.nframes == 3


def test_demo_command_writes_every_output(tmp_path):
    """README's first command, on a short sequence: every output exists and agrees."""
    import json

    import cv2

    out = tmp_path / "demo"
    r = subprocess.run(
        [sys.executable, "-m", "handtrack", "demo", "--out", str(out), "--frames", "5"],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0, r.stderr
    assert "mean 2-D error" in r.stdout
    result = json.loads((out / "result.json").read_text())
    assert len(result["frames"]) == 5 and result["complete"]
    accuracy = json.loads((out / "accuracy.json").read_text())
    assert accuracy["n_frames"] == 5 and accuracy["mean_px"] < 10
    video = cv2.VideoCapture(str(out / "overlay.mp4"))
    n = 0
    while video.read()[0]:
        n += 1
    assert n == 5
    assert cv2.imread(str(out / "angles.png")) is not None
    assert len((out / "angles.csv").read_text().splitlines()) == 6  # header + 5 frames
    assert bvh.Bvh((out / "motion.bvh").read_text()).nframes == 5


def test_demo_tracks_a_left_hand_with_a_shipped_configuration(tmp_path):
    """`handtrack demo --handedness left --config fast --sequence fist`: the rendering is
    a left hand's, the track says so and stays on it."""
    import json

    out = tmp_path / "demo"
    r = subprocess.run(
        [sys.executable, "-m", "handtrack", "demo", "--out", str(out), "--frames", "4"]
        + ["--handedness", "left", "--config", "fast", "--sequence", "fist"],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0, r.stderr
    assert "'fist' sequence (left hand)" in r.stdout
    assert json.loads((out / "sequence" / "init.json").read_text())["handedness"] == "left"
    result = json.loads((out / "result.json").read_text())
    assert result["handedness"] == "left" and len(result["frames"]) == 4
    assert json.loads((out / "accuracy.json").read_text())["mean_px"] < 10
    bad = subprocess.run(
        [sys.executable, "-m", "handtrack", "demo", "--out", str(tmp_path / "x")]
        + ["--config", str(tmp_path / "missing.json")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
