"""Output smoothing (``smooth_output``): the filter against an independent quaternion
re-derivation, the one-frame-late stream, and the pipeline: the smoothed track is the
unsmoothed one filtered, frame for frame, also when a run is interrupted."""

import json

import numpy as np
import pytest
from handtrack.model import DOF_LOWER, DOF_UPPER
from handtrack.results import read_result
from handtrack.smoothing import OutputSmoother, smooth_state
from handtrack.tracker import Tracker
from scipy.spatial.transform import Rotation
from test_tracker import run_track


def _random_states(rng, n, base_rotvec):
    states = rng.uniform(DOF_LOWER, DOF_UPPER, (n, 26))
    states[:, 3:6] = rng.normal([0, 0, 400], 20, (n, 3))
    base = Rotation.from_rotvec(base_rotvec)
    for i in range(n):
        states[i, 0:3] = (base * Rotation.from_rotvec(rng.normal(0, 0.1, 3))).as_rotvec()
    return states


def _quaternion_mean(rotvecs, weights):
    """The weighted chordal mean: the principal eigenvector of sum w q q^T (Markley et al.)."""
    q = Rotation.from_rotvec(rotvecs).as_quat()
    m = np.einsum("i,ij,ik->jk", weights, q, q)
    return Rotation.from_quat(np.linalg.eigh(m)[1][:, -1])


@pytest.mark.parametrize("base", [(0.0, 0.0, 0.0), (np.pi, 0.0, 0.0), (2.0, -1.5, 1.0)])
def test_smooth_state_matches_a_quaternion_rederivation(base):
    rng = np.random.default_rng(1)
    for _ in range(20):
        a, b, c = _random_states(rng, 3, np.asarray(base))
        out = smooth_state(a, b, c)
        np.testing.assert_allclose(out[3:], 0.25 * a[3:] + 0.5 * b[3:] + 0.25 * c[3:], atol=1e-12)
        ref = _quaternion_mean(np.stack([a[:3], b[:3], c[:3]]), np.array([0.25, 0.5, 0.25]))
        assert (Rotation.from_rotvec(out[:3]) * ref.inv()).magnitude() < 1e-9
        # The same rotation, written as close to the middle state's vector as possible.
        twin = out[:3] * (1 - 2 * np.pi / np.linalg.norm(out[:3]))
        assert np.linalg.norm(out[:3] - b[:3]) <= np.linalg.norm(twin - b[:3]) + 1e-12


def test_rotation_vectors_longer_than_pi_stay_continuous():
    """The tracker's vectors may exceed pi; the average must not flip to the twin."""
    axis = np.array([1.0, 0.2, 0.1]) / np.linalg.norm([1.0, 0.2, 0.1])
    states = np.zeros((3, 26))
    states[:, 5] = 400
    states[:, 0:3] = np.outer([3.50, 3.55, 3.60], axis)  # 200-206 deg
    out = smooth_state(*states)
    np.testing.assert_allclose(out[:3], 3.55 * axis, atol=1e-9)


def test_the_stream_is_one_frame_late_and_filters_like_the_offline_filter():
    rng = np.random.default_rng(2)
    states = _random_states(rng, 7, np.array([np.pi, 0, 0]))
    smoother = OutputSmoother()
    got = []
    for i, s in enumerate(states):
        ready = smoother.push(i, s)
        assert [k for k, _ in ready] == ([i - 1] if i else [])
        got += ready
    got += smoother.flush()
    assert [k for k, _ in got] == list(range(7))
    padded = np.vstack([states[:1], states, states[-1:]])  # mode="nearest" at the ends
    for i, s in got:
        np.testing.assert_array_equal(s, smooth_state(*padded[i : i + 3]))
    # A single frame comes back as it went in; flush empties the stream.
    one = OutputSmoother()
    assert one.push("a", states[0]) == []
    [(item, s)] = one.flush()
    assert item == "a" and np.allclose(s, states[0]) and one.flush() == []


def test_bad_states_are_refused():
    smoother = OutputSmoother()
    bad = np.zeros(26)
    bad[4] = np.nan
    with pytest.raises(ValueError, match="finite"):
        smoother.push(0, bad)
    with pytest.raises(ValueError, match="26"):
        smoother.push(0, np.zeros(25))
    with pytest.raises(ValueError, match="finite"):
        smooth_state(np.zeros(26), bad, np.zeros(26))


def _states(path):
    return np.array([f["state"] for f in read_result(path)["frames"]])


def test_pipeline_smooths_the_output_only(sequence, tmp_path, feasible):  # noqa: F811
    raw = _states(run_track(sequence, tmp_path, feasible, "raw.json", smooth_output=False))
    out = run_track(sequence, tmp_path, feasible, "smooth.json", smooth_output=True)
    doc = read_result(out)
    smooth = _states(out)
    assert len(smooth) == len(raw) and [f["smoothed"] for f in doc["frames"]] == [True] * len(raw)
    padded = np.vstack([raw[:1], raw, raw[-1:]])
    expected = np.array([smooth_state(*padded[i : i + 3]) for i in range(len(raw))])
    # The search is the same (its particles never see the smoothed states).
    np.testing.assert_allclose(smooth, expected, rtol=0, atol=1e-12)
    assert not np.allclose(smooth, raw)
    assert doc["complete"] and doc["frames_tracked"] == len(raw)


def test_an_interrupted_smoothed_run_keeps_every_finished_frame(
    sequence,  # noqa: F811
    tmp_path,
    feasible,  # noqa: F811
    monkeypatch,
):
    raw = _states(run_track(sequence, tmp_path, feasible, "raw.json", smooth_output=False))
    step = Tracker.step
    calls = {"n": 0}

    def interrupted_step(self, frame):
        if calls["n"] == 5:
            raise KeyboardInterrupt
        calls["n"] += 1
        return step(self, frame)

    monkeypatch.setattr(Tracker, "step", interrupted_step)
    out = run_track(sequence, tmp_path, feasible, "cut.json", smooth_output=True)
    doc = json.loads(out.read_text())
    assert doc["interrupted"] and len(doc["frames"]) == 5
    cut = raw[:5]
    padded = np.vstack([cut[:1], cut, cut[-1:]])
    expected = np.array([smooth_state(*padded[i : i + 3]) for i in range(5)])
    np.testing.assert_allclose(_states(out), expected, rtol=0, atol=1e-12)
