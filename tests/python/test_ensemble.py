"""TrackerConfig.ensemble: independent trackers, the likeliest reported."""

import json
import os
import subprocess
import sys
import threading

import cv2
import handtrack as ht
import numpy as np
import pytest
from handtrack.config import TrackerConfig
from handtrack.ensemble import (
    MEMBER_SEED_STRIDE,
    EnsembleTracker,
    likeliest,
    make_tracker,
    member_threads,
)
from handtrack.io import read_json
from handtrack.pipeline import track
from handtrack.results import read_result
from handtrack.tracker import Tracker

N_FRAMES = 5  # of conftest's sequence
LIGHT = dict(
    finger_simplices=6,
    global_simplices=4,
    max_iter_discrete=10,
    max_iter_continuous=10,
    max_iter_global=15,
)


def likeliest_by_loops(kp, scores):
    """The likeliest estimate and its mean keypoint distance to the others, one pair at
    a time."""
    n = len(kp)
    best = max(range(n), key=lambda i: (scores[i], -i))
    others = [np.mean(np.hypot(*(kp[best] - kp[j]).T)) for j in range(n) if j != best]
    return best, sum(others) / max(n - 1, 1)


def test_likeliest_against_its_definition():
    rng = np.random.default_rng(0)
    for n in (1, 2, 3, 5):
        for _ in range(20):
            kp = rng.normal(0, 5, (n, 21, 2)) + rng.normal(0, 50, (1, 21, 2))
            kp[rng.integers(n)] += rng.normal(0, 40, (21, 2))  # one member far off
            scores = rng.normal(0, 1, n)
            got, spread = likeliest(kp, scores)
            want, want_spread = likeliest_by_loops(kp, scores)
            assert got == want
            assert spread == pytest.approx(want_spread, rel=1e-12)
    # The likeliest wins even when it is far from two that agree; ties go to the
    # lowest index; a single estimate is at distance 0 from the others.
    base = rng.normal(100, 20, (21, 2))
    kp = np.stack([base + 30, base, base - 0.5])
    assert likeliest(kp, [1.0, 0.0, 0.0])[0] == 0
    assert likeliest(kp, [0.0, 2.0, 2.0])[0] == 1
    right = base + [9.0, 0.0]
    assert likeliest(np.stack([base, right]), [-5.0, -2.0]) == (1, pytest.approx(9.0))
    assert likeliest(base[None], [3.0]) == (0, 0.0)
    with pytest.raises(ValueError, match="scores"):
        likeliest(kp, [0.0, 1.0])
    with pytest.raises(ValueError, match="scores"):
        likeliest(kp, [0.0, np.nan, 1.0])


@pytest.mark.parametrize("shape", [(0, 21, 2), (3, 21), (3, 21, 3)])
def test_likeliest_bad_shapes(shape):
    with pytest.raises(ValueError, match="keypoints_px"):
        likeliest(np.zeros(shape), np.zeros(shape[0]))


@pytest.fixture(scope="module")
def scene(sequence):
    """(camera, model, frames, frame 0's true state) of the sequence."""
    gt = read_json(sequence / "gt.json")
    camera = ht.Camera.from_json(sequence / "camera.json")
    model = ht.HandModel(ht.HandShape(float(gt["hand_length_mm"])))
    frames = [cv2.imread(str(p)) for p in sorted((sequence / "frames").iterdir())[:N_FRAMES]]
    return camera, model, frames, np.asarray(gt["frames"][0]["state"], dtype=float)


@pytest.mark.parametrize("n", [2, 3])
def test_members_track_as_single_trackers_and_the_likeliest_is_reported(scene, feasible, n):
    camera, model, frames, state0 = scene
    config = TrackerConfig(**LIGHT, ensemble=n)
    ensemble = make_tracker(model, camera, config, feasible, seed=7)
    assert isinstance(ensemble, EnsembleTracker) and len(ensemble.members) == n
    single = [
        Tracker(model, camera, TrackerConfig(**LIGHT), feasible, seed=7 + MEMBER_SEED_STRIDE * i)
        for i in range(n)
    ]
    # The members step side by side on member_threads' share of the cores; the
    # single trackers search on every core: threads change no result.
    assert {m.config.threads for m in ensemble.members} == {member_threads(0, n)}
    stepped_in = []  # the threads member 0 stepped in
    first_step = ensemble.members[0].step

    def step_and_note(frame):
        stepped_in.append(threading.current_thread())
        return first_step(frame)

    ensemble.members[0].step = step_and_note
    ensemble.initialise(frames[0], state0)
    for t in single:
        t.initialise(frames[0], state0)
    for frame in frames[1:]:
        est = ensemble.step(frame)
        alone = [t.step(frame) for t in single]
        # Each member is the single tracker with its seed, to the last bit (history:
        # the search's estimates; nothing polishes them here).
        for member, a in zip(ensemble.members, alone):
            np.testing.assert_array_equal(member.history[-1], a.state)
        kp = np.stack([camera.project(model.keypoints(a.state)) for a in alone])
        pick, spread = likeliest_by_loops(kp, [a.log_likelihood for a in alone])
        assert est.ensemble_member == pick
        np.testing.assert_array_equal(est.state, alone[pick].state)
        assert est.nfev == sum(a.nfev for a in alone)
        assert est.ensemble_spread_px == pytest.approx(spread, rel=1e-12)
        assert est.log_likelihood == max(a.log_likelihood for a in alone)
    assert isinstance(make_tracker(model, camera, TrackerConfig(**LIGHT), feasible), Tracker)
    assert stepped_in and threading.main_thread() not in stepped_in


def test_member_threads_share_the_cores():
    assert member_threads(8, 2) == 4 and member_threads(8, 3) == 2
    assert member_threads(3, 2) == 1 and member_threads(1, 3) == 1
    cores = len(os.sched_getaffinity(0))
    assert member_threads(0, 2) == max(1, cores // 2)


def test_members_in_turn_track_as_members_side_by_side(scene, feasible):
    camera, model, frames, state0 = scene
    config = TrackerConfig(**LIGHT, ensemble=2)
    pair = [
        EnsembleTracker(model, camera, config, feasible, 3, concurrent=c) for c in (True, False)
    ]
    assert pair[1].members[0].config.threads == config.threads  # in turn: every core
    for e in pair:
        e.initialise(frames[0], state0)
    for frame in frames[1:3]:
        a, b = (e.step(frame) for e in pair)
        np.testing.assert_array_equal(a.state, b.state)
        assert (a.ensemble_member, a.nfev) == (b.ensemble_member, b.nfev)


def test_track_writes_the_ensemble_fields(sequence, tmp_path, feasible):
    out = tmp_path / "result.json"
    track(
        sequence / "frames",
        sequence / "camera.json",
        sequence / "init.json",
        out,
        config=TrackerConfig(**LIGHT, ensemble=2),
        seed=1,
        progress=False,
        feasible=feasible,
        max_frames=N_FRAMES,
    )
    doc = read_result(out)
    assert doc["config"]["ensemble"] == 2 and len(doc["frames"]) == N_FRAMES
    for f in doc["frames"]:
        assert f["ensemble_member"] in (0, 1) and f["ensemble_spread_px"] >= 0


def test_cli_ensemble_flag(sequence, tmp_path):
    out = tmp_path / "r.json"
    args = [sys.executable, "-m", "handtrack", "track", str(sequence / "frames")]
    args += ["--camera", str(sequence / "camera.json"), "--init", str(sequence / "init.json")]
    args += ["--out", str(out), "--max-frames", "2", "--no-progress"]
    cfg = tmp_path / "light.json"
    cfg.write_text(json.dumps(LIGHT))
    r = subprocess.run(
        [*args, "--config", str(cfg), "--ensemble", "2"], capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr
    doc = read_result(out)
    assert doc["config"]["ensemble"] == 2 and "ensemble_member" in doc["frames"][1]
    r = subprocess.run([*args, "--ensemble", "0"], capture_output=True, text=True)
    assert r.returncode == 2 and "ensemble" in r.stderr and "Traceback" not in r.stderr
