"""The MCNM tracker and CONDENSATION end to end on rendered sequences, plus its parts."""

import json
import os
import platform
import signal
import subprocess
import sys
import time

import cv2
import handtrack as ht
import numpy as np
import pytest
from handtrack.calibration import fit_to_keypoints_2d
from handtrack.config import TrackerConfig
from handtrack.metrics import evaluate_track
from handtrack.pipeline import track
from handtrack.resampling import (
    effective_sample_size,
    multinomial_resample,
    normalised_weights,
    systematic_resample,
)
from handtrack.results import read_result
from handtrack.synth import make_sequence
from handtrack.tracker import average_states
from scipy.spatial.transform import Rotation

FINGER_LIMITS = (ht.DOF_LOWER[6:], ht.DOF_UPPER[6:])

# A lighter configuration than the paper's, so the suite stays quick.
FAST = dict(
    finger_simplices=12,
    global_simplices=6,
    max_alternations=1,
    max_iter_discrete=25,
    max_iter_continuous=30,
    max_iter_global=40,
)


def run_track(sequence, tmp_path, feasible, name="result.json", **cfg):
    out = tmp_path / name
    config = TrackerConfig(**{**FAST, **cfg})
    track(
        sequence / "frames",
        sequence / "camera.json",
        sequence / "init.json",
        out,
        config=config,
        seed=5,
        progress=False,
        feasible=feasible,
    )
    return out


def load_sequence(sequence):
    """A rendered sequence's camera, ground truth, hand model and frame paths."""
    from handtrack.io import read_json

    cam = ht.Camera.from_json(sequence / "camera.json")
    gt = read_json(sequence / "gt.json", "gt.json")
    model = ht.HandModel(ht.HandShape(float(gt["hand_length_mm"])))
    return cam, gt, model, sorted((sequence / "frames").iterdir())


def test_resampling_is_proportional_and_guarded():
    rng = np.random.default_rng(0)
    w = np.array([0.1, 0.0, 0.6, 0.3])
    idx = systematic_resample(w, rng, 1000)
    counts = np.bincount(idx, minlength=4) / 1000
    np.testing.assert_allclose(counts, w, atol=1e-3)  # systematic: within one draw
    idx = multinomial_resample(w, rng, 20000)
    np.testing.assert_allclose(np.bincount(idx, minlength=4) / 20000, w, atol=0.015)
    assert idx.max() < 4  # the cumsum[-1] = 1 guard keeps every index in range
    np.testing.assert_allclose(
        normalised_weights(np.array([0.0, -np.inf, np.log(3)])), [0.25, 0.0, 0.75]
    )
    np.testing.assert_allclose(normalised_weights(np.full(3, -np.inf)), 1 / 3)
    # weight_temperature T: weights p^(1/T), so T = 2 takes square roots of the odds
    s3 = np.sqrt(3.0)
    np.testing.assert_allclose(
        normalised_weights(np.array([0.0, np.log(3)]), 2.0), [1 / (1 + s3), s3 / (1 + s3)]
    )
    assert effective_sample_size(np.ones(10)) == pytest.approx(10)
    with pytest.raises(ValueError, match="weights"):
        systematic_resample(np.array([-1.0, 2.0]), rng)


def test_average_states_averages_rotations_properly():
    r = Rotation.from_euler("z", [[170], [-170]], degrees=True).as_rotvec()
    states = np.zeros((2, 26))
    states[:, 0:3] = r
    states[:, 5] = [400, 500]
    mean = average_states(states, np.array([1.0, 1.0]))
    # The mean of +-170 deg about z is 180 deg, not 0.
    assert abs(Rotation.from_rotvec(mean[0:3]).magnitude() - np.pi) < 1e-9
    assert mean[5] == pytest.approx(450)


def test_average_states_keeps_the_rotation_vector_next_to_the_heaviest_state():
    """The tracker's vectors may be longer than pi (nothing wraps them); the mean's
    vector is written next to the heaviest state's, not as scipy's short twin."""
    axis = np.array([0.6, 0.0, 0.8])
    states = np.zeros((3, 26))
    states[:, 0:3] = np.radians([[185.0], [190.0], [195.0]]) * axis
    mean = average_states(states, np.array([0.25, 0.5, 0.25]))
    np.testing.assert_allclose(mean[0:3], np.radians(190.0) * axis, atol=1e-12)
    weights = np.array([0.1, 0.2, 0.7])
    mean = average_states(states, weights)
    assert np.linalg.norm(mean[0:3] - states[2, 0:3]) < np.radians(6)
    scipy_mean = Rotation.from_rotvec(states[:, 0:3]).mean(weights=weights)
    assert (Rotation.from_rotvec(mean[0:3]) * scipy_mean.inv()).magnitude() < 1e-12


def test_mean_rotation_equals_scipys_mean():
    """Against scipy's Rotation.mean (LAPACK's eigensolver): clustered sets like the
    particles', spread-out ones, and two rotations 170 deg apart."""
    from handtrack.tracker import mean_rotation

    rng = np.random.default_rng(8)
    for spread in (0.01, 0.3, 1.5):
        for _ in range(20):
            n = int(rng.integers(2, 40))
            r = Rotation.from_rotvec(rng.normal(0, 1, 3)) * Rotation.from_rotvec(
                rng.normal(0, spread, (n, 3))
            )
            w = rng.random(n)
            ours = mean_rotation(r, w)
            assert (ours * r.mean(weights=w).inv()).magnitude() < 1e-9
    pair = Rotation.from_euler("x", [[85], [-85]], degrees=True)
    assert abs(mean_rotation(pair, np.array([1.0, 1.0])).magnitude()) < 1e-12


def test_random_rotations_are_the_q_of_lapacks_qr():
    from handtrack.tracker import random_rotations

    for n in (6, 20, 26):
        q = random_rotations(np.random.default_rng(n), 5, n)
        ref, r = np.linalg.qr(np.random.default_rng(n).standard_normal((5, n, n)))
        ref *= np.sign(np.diagonal(r, axis1=1, axis2=2))[:, None, :]
        np.testing.assert_allclose(q, ref, atol=1e-9)
        np.testing.assert_allclose(
            np.einsum("mij,mik->mjk", q, q), np.broadcast_to(np.eye(n), (5, n, n)), atol=1e-9
        )


def test_tracker_likelihood_defaults_survive_a_partial_likelihood_config(tmp_path):
    raw = ht._core.LikelihoodConfig()
    assert not raw.orientation_gating  # the paper's terms
    assert TrackerConfig().likelihood_config().orientation_gating  # the tracker's default
    p = tmp_path / "cfg.json"
    p.write_text('{"likelihood": {"sigma_e_px": 3.0}}')
    lc = TrackerConfig.from_file(p).likelihood_config()
    assert lc.orientation_gating and lc.sigma_e_px == 3.0
    p.write_text('{"likelihood": {"orientation_gating": false}}')
    assert not TrackerConfig.from_file(p).likelihood_config().orientation_gating
    assert TrackerConfig().to_dict()["likelihood"] == {"orientation_gating": True}


def test_circle_points_reach_the_tracker_projector(sequence, feasible):
    """circle_points sets the polygon each cap circle is projected as (with the
    adaptive tolerance off): a finger's outline has 2 m vertices at most, and more
    than m when seen from the side; circle_tolerance_px reaches the projector too."""
    from handtrack.tracker import Tracker

    cam = ht.Camera.from_json(sequence / "camera.json")
    for m in (8, 16):
        config = TrackerConfig(circle_points=m, circle_tolerance_px=0)
        assert config.projection_config().circle_points == m
        assert TrackerConfig(circle_tolerance_px=0.5).projection_config().circle_tolerance_px == 0.5
        tracker = Tracker(ht.HandModel(), cam, config, feasible, seed=0)
        state = np.zeros(26)
        state[5] = 400.0  # 40 cm in front of the camera, fingers straight
        sizes = [len(p) for p in tracker.projector.outlines(state)[1:]]  # the 15 phalanges
        assert m < max(sizes) <= 2 * m, (m, sizes)


def test_silhouette_row_step_reaches_the_search_not_the_masks(sequence, feasible):
    """silhouette_row_step sets the search's projector: its XOR is the step times the
    count on the sampled rows. The output polish and the masks (skin label, polish band,
    outputs) keep every row."""
    from handtrack.io import read_json
    from handtrack.tracker import Tracker

    cam = ht.Camera.from_json(sequence / "camera.json")
    frame = cv2.imread(str(sorted((sequence / "frames").iterdir())[0]))
    state = np.asarray(read_json(sequence / "gt.json")["frames"][0]["state"])
    full = Tracker(ht.HandModel(), cam, TrackerConfig(), feasible, seed=0)
    sparse = Tracker(
        ht.HandModel(), cam, TrackerConfig(silhouette_row_step=2, polish_output=True), feasible, 0
    )
    assert sparse.projector.config.silhouette_row_step == 1
    sil = np.asarray(sparse.projector.silhouette(state))
    np.testing.assert_array_equal(sil, full.projector.silhouette(state))
    assert np.count_nonzero(sil[1::2]) > 0  # odd rows are there
    for t in (full, sparse):
        t.initialise(frame, state)
    obs = sparse.observe(frame)
    fg = np.asarray(obs.foreground).astype(bool)
    parts = sparse.evaluator.parts(obs, state)
    assert parts.xor_px == 2 * np.count_nonzero((fg ^ sil.astype(bool))[::2])
    assert parts.model_area_px == 2 * np.count_nonzero(sil[::2])
    every_row = np.count_nonzero(fg ^ sil.astype(bool))
    assert full.evaluator.parts(obs, state).xor_px == every_row
    assert sparse.polish_evaluator.parts(obs, state).xor_px == every_row  # the strong term
    with pytest.raises(ValueError, match="silhouette_row_step"):
        TrackerConfig(silhouette_row_step=0).validate()


@pytest.mark.parametrize(
    "text, needle",
    [
        ('{"finger_simplices": 5, "bogus": 1}', "unknown key"),
        ('{"finger_simplices": -5}', "finger_simplices"),
        ('{"likelihood": {"sigma_e_px": -1}}', "sigma_e"),
        ('{"likelihood": {"nope": 1}}', "nope"),
        ('{"feasible_dip_coupling": -0.5}', "feasible_dip_coupling"),
        ('{"hidden_samples": "median"}', "hidden_samples"),
        ('{"hidden_samples": "blend", "hidden_blend": 1.5}', "hidden_blend"),
    ],
)
def test_config_from_file_errors(tmp_path, text, needle):
    p = tmp_path / "cfg.json"
    p.write_text(text)
    with pytest.raises(ValueError, match=needle):
        TrackerConfig.from_file(p)


def test_config_from_file_reads_a_valid_file(tmp_path):
    # The twin of the table above, dropped with it in session 32: a valid file loads.
    p = tmp_path / "cfg.json"
    p.write_text('{"method": "mcnm", "finger_simplices": 7}')
    assert TrackerConfig.from_file(p).finger_simplices == 7


def test_config_base_is_the_starting_point_of_a_file(tmp_path):
    """A file's fields go over its "base" (a shipped name, or a path relative to
    the file, chained); dict-valued fields merge entry by entry, so a file that changes
    one likelihood field keeps its base's others; loops and missing bases are errors."""
    fast = TrackerConfig.load("fast")
    assert TrackerConfig.load("fast_pair") == fast.replace(ensemble=2)
    (tmp_path / "sub").mkdir()
    mid = tmp_path / "sub" / "mid.json"
    mid.write_text('{"base": "fast", "finger_simplices": 7, "likelihood": {"sigma_e_px": 3.0}}')
    top = tmp_path / "top.json"
    top.write_text('{"base": "sub/mid.json", "likelihood": {"edge_inset_px": 0.25}, "threads": 1}')
    config = TrackerConfig.from_file(top)
    assert config.finger_simplices == 7 and config.threads == 1
    assert config.global_simplices == fast.global_simplices
    assert fast.likelihood["edge_inset_px"] == 0.5 and "edge_table_directions" in fast.likelihood
    assert config.likelihood == {**fast.likelihood, "sigma_e_px": 3.0, "edge_inset_px": 0.25}
    assert config.clutter_likelihood == fast.clutter_likelihood
    assert "base" not in config.to_dict()
    for text, needle in [
        ('{"base": "../top.json"}', "loop"),
        ('{"base": "nowhere.json"}', "neither a shipped configuration .* nor a file"),
        ('{"base": 3}', "base must be"),
        ('{"base": "fast", "bogus": 1}', "unknown key"),
    ]:
        mid.write_text(text)
        with pytest.raises(ValueError, match=needle):
            TrackerConfig.from_file(top)


def test_fit_from_2d_keypoints_and_hand_length():
    cam = ht.Camera(320, 240, 300, 300, 159.5, 119.5)
    model = ht.HandModel(ht.HandShape(185))
    x = ht.rest_state((10, -40, 480), rotation=(np.pi, 0, 0))
    x[6:] = np.radians(np.tile([20, 0, 30, 20], 5))
    kp2d = cam.project(model.keypoints(x))
    fit = fit_to_keypoints_2d(kp2d, cam, hand_length_mm=185)
    assert fit.residual_mm.mean() < 1.0  # pixels
    with pytest.raises(ValueError, match="keypoints_2d_px"):
        fit_to_keypoints_2d(np.zeros((20, 2)), cam)


def test_track_quality_is_the_silhouette_f2_score():
    from handtrack.tracker import track_quality

    rng = np.random.default_rng(4)
    for _ in range(20):
        fg = rng.random((60, 80)) < rng.uniform(0.1, 0.6)
        model = rng.random((60, 80)) < rng.uniform(0.1, 0.6)
        tp = np.sum(fg & model)
        p, r = tp / fg.sum(), tp / model.sum()
        want = 5 * p * r / (4 * p + r)
        got = track_quality(fg.sum(), model.sum(), np.sum(fg ^ model))
        assert got == pytest.approx(want, rel=1e-12)
    assert track_quality(0, 100, 100) == 0.0 and track_quality(100, 0, 100) == 0.0


def test_quality_flags_a_model_moved_off_the_hand(sequence, feasible):
    """On a rendered frame the fitted pose is not lost; the same pose 60 mm to the side
    (off the hand, onto the background) is."""
    import cv2
    from handtrack.io import read_init
    from handtrack.pipeline import initial_fit
    from handtrack.tracker import Tracker, track_quality

    cam = ht.Camera.from_json(sequence / "camera.json")
    fit = initial_fit(read_init(sequence / "init.json"), cam)
    frame = cv2.imread(str(sorted((sequence / "frames").iterdir())[0]))
    tracker = Tracker(fit.model, cam, TrackerConfig(), feasible, seed=0)
    tracker.initialise(frame, fit.state)
    obs = tracker.observe(frame)
    moved = fit.state.copy()
    moved[3] += 60.0
    q = []
    for x in (fit.state, moved):
        parts = tracker.evaluator.parts(obs, x)
        q.append(track_quality(obs.foreground_count, parts.model_area_px, parts.xor_px))
    assert q[0] > 0.5 > q[1] and q[0] - q[1] > 0.2, q


def test_silhouette_reference_estimate_divides_by_the_last_estimates_area(sequence, feasible):
    """silhouette_reference "estimate": each observation divides the XOR by the model
    area of the last estimate (counted here from the projector's rasterised mask), so
    foreground clutter leaves the silhouette term's scale alone; "foreground" leaves
    it at 0 = |F|."""
    import cv2
    from handtrack.io import read_init
    from handtrack.pipeline import initial_fit
    from handtrack.tracker import Tracker

    cam = ht.Camera.from_json(sequence / "camera.json")
    fit = initial_fit(read_init(sequence / "init.json"), cam)
    frame = cv2.imread(str(sorted((sequence / "frames").iterdir())[0]))
    areas = {}
    for ref in ("foreground", "estimate"):
        config = TrackerConfig(silhouette_reference=ref, likelihood={"silhouette_linear": True})
        tracker = Tracker(fit.model, cam, config, feasible, seed=0)
        tracker.initialise(frame, fit.state)
        obs = tracker.observe(frame)
        areas[ref] = obs.reference_area_px
        parts = tracker.evaluator.parts(obs, fit.state)
        denominator = areas[ref] if ref == "estimate" else obs.foreground_count
        expected = -parts.xor_px / denominator / config.likelihood_config().sigma_s
        assert parts.silhouette_log == pytest.approx(expected, rel=1e-12)
    mask_px = np.count_nonzero(tracker.projector.silhouette(fit.state))
    assert areas["foreground"] == 0.0
    assert abs(areas["estimate"] - mask_px) <= 0.02 * mask_px, (areas, mask_px)


def test_joint_refinement_improves_only_the_best_particles(sequence, feasible):
    """refine_particles: the best particles, moved off the true pose in depth and in the
    fingers together (the coupling the alternation cannot follow), score clearly better
    after the 26-DOF refinement (by 59 and 104 log units here with the default wide
    steps; 52 and 65 with session 10's small ones); the others are untouched, and each
    new weight is the tracking log-likelihood of the new state. (Whether it tracks better
    is a benchmark question: BENCHMARKS.md, "Session 12".)"""
    import cv2
    from handtrack import _core
    from handtrack.tracker import Tracker

    cam, gt, model, frames = load_sequence(sequence)
    config = TrackerConfig(**{**FAST, "refine_particles": 2})
    tracker = Tracker(model, cam, config, feasible, seed=0)
    tracker.initialise(cv2.imread(str(frames[0])), np.asarray(gt["frames"][0]["state"]))
    obs = tracker.observe(cv2.imread(str(frames[4])))
    truth = np.clip(np.asarray(gt["frames"][4]["state"]), ht.DOF_LOWER, ht.DOF_UPPER)
    rng = np.random.default_rng(0)
    particles = np.repeat(truth[None], 5, axis=0)
    particles[:, 5] += 15.0  # 15 mm too far
    particles[:, 6:] += np.radians(8.0) * rng.standard_normal((5, 20))
    particles = np.clip(particles, ht.DOF_LOWER, ht.DOF_UPPER)
    log_w = np.asarray(_core.tracking_log_likelihood(tracker.evaluator, obs, particles))
    before_p, before_w = particles.copy(), log_w.copy()
    best = np.argsort(-log_w)[:2]
    nfev = tracker._refine(obs, particles, log_w)
    assert nfev > 2 * 27
    rest = np.setdiff1d(np.arange(5), best)
    assert np.array_equal(particles[rest], before_p[rest])
    assert np.array_equal(log_w[rest], before_w[rest])
    assert np.all(log_w[best] > before_w[best] + 20.0), (before_w[best], log_w[best])
    np.testing.assert_allclose(
        log_w[best], _core.tracking_log_likelihood(tracker.evaluator, obs, particles[best])
    )


def test_refine_particles_is_validated():
    with pytest.raises(ValueError, match="refine_particles"):
        TrackerConfig(finger_simplices=4, refine_particles=5)
    with pytest.raises(ValueError, match="refine_particles"):
        TrackerConfig(refine_particles=-1)
    with pytest.raises(ValueError, match="max_iter_refine"):
        TrackerConfig(max_iter_refine=0)
    with pytest.raises(ValueError, match="refine_step_depth_mm"):
        TrackerConfig(refine_step_depth_mm=0.0)


def test_step_holds_blas_to_one_thread_and_restores_it(sequence, feasible, monkeypatch):
    """Inside a tracker step numpy's BLAS runs on one thread (its spinning workers
    would compete with the search stages' OpenMP threads); the caller's setting is
    back once the step returns."""
    import cv2
    from handtrack.io import read_init
    from handtrack.pipeline import initial_fit
    from handtrack.tracker import Tracker
    from threadpoolctl import threadpool_info, threadpool_limits

    def blas_threads():
        return {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}

    # threadpoolctl must see numpy's own BLAS (older releases miss the scipy-openblas
    # build numpy ships), or the limit would not reach the products it is for.
    numpy_blas = [
        i for i in threadpool_info() if i["user_api"] == "blas" and "numpy" in i["filepath"]
    ]
    assert numpy_blas, threadpool_info()

    cam = ht.Camera.from_json(sequence / "camera.json")
    fit = initial_fit(read_init(sequence / "init.json"), cam)
    frames = sorted((sequence / "frames").iterdir())
    tracker = Tracker(fit.model, cam, TrackerConfig(**FAST), feasible, seed=0)
    tracker.initialise(cv2.imread(str(frames[0])), fit.state)
    seen = []
    original = Tracker._wide_neighbours

    def spy(self, theta, k):
        seen.append(blas_threads())
        return original(self, theta, k)

    monkeypatch.setattr(Tracker, "_wide_neighbours", spy)
    with threadpool_limits(limits=2, user_api="blas"):
        assert blas_threads() == {2}
        tracker.step(cv2.imread(str(frames[1])))
        assert blas_threads() == {2}
    assert seen and all(s == {1} for s in seen), seen


@pytest.mark.parametrize("mode", ["samples", "principal"])
def test_finger_simplices_come_from_the_feasible_neighbourhood(feasible, mode):
    """The importance function: with "samples" every non-start vertex is a distinct
    sample of Psi among the k nearest of the particle's theta (checked with scipy's exact
    kd-tree); with "principal" the vertices span the full 20-D space around theta."""
    from handtrack.tracker import Tracker
    from scipy.spatial import cKDTree

    model = ht.HandModel()
    cam = ht.Camera(320, 240, 300, 300, 160, 120)
    k = 200
    config = TrackerConfig(finger_simplex=mode, finger_neighbours=k)
    tracker = Tracker(model, cam, config, feasible, seed=1)
    samples = np.asarray(feasible.samples)
    starts = np.zeros((4, 26))
    starts[:, 6:] = samples[[10, 200, 3000, 9000]] + np.radians(1.0)
    simplices = tracker._finger_simplices(starts)
    assert simplices.shape == (4, 21, 20)
    np.testing.assert_array_equal(
        simplices[:, 0], np.clip(starts[:, 6:], ht.DOF_LOWER[6:], ht.DOF_UPPER[6:])
    )
    tree = cKDTree(samples)
    for i in range(4):
        edges = simplices[i, 1:] - simplices[i, 0]
        assert np.linalg.matrix_rank(edges, tol=1e-9) == 20  # a non-degenerate simplex
        if mode == "samples":
            _, nearest = tree.query(starts[i, 6:], k=k)
            d, row = tree.query(simplices[i, 1:])
            assert np.all(d < 1e-12)  # every vertex is a sample of Psi ...
            assert set(row) <= set(nearest) and len(set(row)) == 20  # ... distinct, nearby


@pytest.mark.parametrize("mode", ["rotvec", "tangent"])
def test_rotation_steps_turn_the_start_alike_in_every_orientation(feasible, mode):
    """rotation_steps: with "tangent" each global-simplex vertex's rotation is the start's
    turned by exactly its step (checked against the same draws in "rotvec" mode, which
    adds the offsets to the rotation vector), written continuously with the start's
    vector even past pi; translation steps are the same in both modes."""
    from handtrack.tracker import Tracker

    model, cam = ht.HandModel(), ht.Camera(320, 240, 300, 300, 160, 120)
    starts = np.zeros((3, 26))
    starts[:, 5] = 400
    starts[:, 0:3] = [[0.0, 0.0, 0.0], [np.pi, 0.0, 0.0], [3.3, 0.4, -0.2]]
    draws = {}
    for m in ("rotvec", mode):
        tracker = Tracker(model, cam, TrackerConfig(rotation_steps=m), feasible, seed=4)
        draws[m] = tracker._global_simplices(starts)
    plain, simplices = draws["rotvec"], draws[mode]
    offsets = plain[:, 1:, 0:3] - starts[:, None, 0:3]  # the drawn rotation steps
    np.testing.assert_array_equal(simplices[:, 0], starts[:, :6])
    np.testing.assert_array_equal(simplices[:, 1:, 3:], plain[:, 1:, 3:])
    start = Rotation.from_rotvec(np.repeat(starts[:, 0:3], 6, axis=0))
    vertex = Rotation.from_rotvec(simplices[:, 1:, 0:3].reshape(-1, 3))
    turn = (vertex * start.inv()).as_rotvec()
    step = offsets.reshape(-1, 3)
    if mode == "tangent":
        np.testing.assert_allclose(turn, step, atol=1e-12)
        # The vertices stay next to the start's vector (no jump to its twin).
        gap = np.linalg.norm(simplices[:, 1:, 0:3] - starts[:, None, 0:3], axis=2)
        assert gap.max() < 4 * np.linalg.norm(step, axis=1).max()
    else:
        np.testing.assert_array_equal(simplices, plain)
        # Added to r, a step turns the hand by all of it at r = 0, but at |r| = pi by
        # between 2 / pi (perpendicular to r) and all of it (along r).
        ratio = np.linalg.norm(turn, axis=1) / np.linalg.norm(step, axis=1)
        np.testing.assert_allclose(ratio[:6], 1.0, atol=1e-9)
        assert np.all(ratio[6:12] > 2 / np.pi - 1e-3) and np.all(ratio[6:12] < 1 + 1e-9)
        assert ratio[6:12].min() < 0.85
    with pytest.raises(ValueError, match="rotation_steps"):
        TrackerConfig(rotation_steps="euler").validate()


def test_wide_finger_simplices_reach_beyond_the_neighbourhood(feasible):
    """finger_wide_simplices: the last simplices draw their vertices from the
    finger_wide_neighbours nearest samples (0: all of Psi), the others from the
    finger_neighbours nearest (scipy's exact kd-tree says which those are)."""
    from handtrack.tracker import Tracker
    from scipy.spatial import cKDTree

    k, wide, m = 200, 2, 6
    config = TrackerConfig(
        finger_simplices=m,
        finger_neighbours=k,
        finger_wide_simplices=wide,
        finger_wide_neighbours=0,
    )
    tracker = Tracker(ht.HandModel(), ht.Camera(320, 240, 300, 300, 160, 120), config, feasible)
    samples = np.asarray(feasible.samples)
    starts = np.zeros((m, 26))
    starts[:, 6:] = samples[[10, 200, 3000, 9000, 10, 200]] + np.radians(1.0)
    simplices = tracker._finger_simplices(starts)
    tree = cKDTree(samples)
    outside = []
    for i in range(m):
        d, row = tree.query(simplices[i, 1:])
        assert np.all(d < 1e-12) and len(set(row)) == 20  # distinct samples of Psi
        _, nearest = tree.query(starts[i, 6:], k=k)
        outside.append(len(set(row) - set(nearest)))
    # k = 200 of ~40k samples: a uniform draw from all of Psi lands outside them.
    assert outside[: m - wide] == [0] * (m - wide) and min(outside[m - wide :]) >= 15, outside
    with pytest.raises(ValueError, match="finger_wide_simplices"):
        TrackerConfig(finger_simplices=4, finger_wide_simplices=5)
    with pytest.raises(ValueError, match="finger_wide_simplices"):
        TrackerConfig(finger_simplex="principal", finger_wide_simplices=1)
    with pytest.raises(ValueError, match="finger_wide_neighbours"):
        TrackerConfig(finger_wide_neighbours=10)


def test_predicted_finger_simplices_draw_around_the_moved_theta(feasible):
    """finger_predicted_simplices: the local simplices just before the wide ones draw
    their vertices from the k nearest samples of theta + the search estimate's last
    change (scipy's exact kd-tree says which those are); vertex 0 stays theta, the
    other simplices draw around theta, and without two frames of history nothing moves."""
    from handtrack.tracker import Tracker
    from scipy.spatial import cKDTree

    k, pred, wide, m = 200, 2, 1, 6
    config = TrackerConfig(
        finger_simplices=m,
        finger_neighbours=k,
        finger_predicted_simplices=pred,
        finger_wide_simplices=wide,
    )
    tracker = Tracker(ht.HandModel(), ht.Camera(320, 240, 300, 300, 160, 120), config, feasible)
    samples = np.asarray(feasible.samples)
    tree = cKDTree(samples)
    starts = np.zeros((m, 26))
    starts[:, 6:] = samples[[10, 200, 3000, 9000, 10, 200]] + np.radians(1.0)
    change = np.zeros(26)
    change[6:] = samples[15000] - samples[10]  # far: the two neighbourhoods differ
    tracker.history = [np.zeros(26), change]
    simplices = tracker._finger_simplices(starts)
    local = m - wide
    for i in range(local):
        centre = starts[i, 6:] + (change[6:] if i >= local - pred else 0.0)
        centre = np.clip(centre, ht.DOF_LOWER[6:], ht.DOF_UPPER[6:])
        _, nearest = tree.query(centre, k=k)
        d, row = tree.query(simplices[i, 1:])
        assert np.all(d < 1e-12) and set(row) <= set(nearest), i
        if i >= local - pred:  # not a draw around theta itself
            assert not set(row) <= set(tree.query(starts[i, 6:], k=k)[1]), i
        np.testing.assert_array_equal(simplices[i, 0], np.clip(starts[i, 6:], *FINGER_LIMITS))
    tracker.history = tracker.history[-1:]
    unmoved = tracker._finger_simplices(starts)
    for i in range(local):
        _, nearest = tree.query(starts[i, 6:], k=k)
        assert set(tree.query(unmoved[i, 1:])[1]) <= set(nearest), i
    with pytest.raises(ValueError, match="finger_predicted_simplices"):
        TrackerConfig(finger_simplices=4, finger_wide_simplices=2, finger_predicted_simplices=3)
    with pytest.raises(ValueError, match="finger_predicted_simplices"):
        TrackerConfig(finger_simplex="principal", finger_predicted_simplices=1)


def test_line_search_moves_the_best_particles_along_the_line(sequence, feasible):
    """line_particles: the best particles are scored at +-1..line_steps x line_step along
    ERROR_DIRECTIONS[0] (farther, fingers straighter) and move to the best point where it
    scores better; three steps back from a particle put three steps out is the truth.
    Particles beyond the best line_particles, and those with no better point, stay."""
    from handtrack.io import read_json
    from handtrack.tracker import ERROR_DIRECTIONS, Tracker

    cam = ht.Camera.from_json(sequence / "camera.json")
    frame = cv2.imread(str(sorted((sequence / "frames").iterdir())[0]))
    truth = np.asarray(read_json(sequence / "gt.json")["frames"][0]["state"], dtype=float)
    config = TrackerConfig(line_particles=1, line_steps=4, line_step=10.0)
    tracker = Tracker(ht.HandModel(), cam, config, feasible, seed=0)
    tracker.initialise(frame, truth)
    obs = tracker.observe(frame)

    def along(state, t):  # the line, re-derived: turn in the hand frame, then shift
        d = ERROR_DIRECTIONS[0]
        out = state.copy()
        turn = Rotation.from_rotvec(np.radians(t * d[:3]))
        out[0:3] = (Rotation.from_rotvec(state[0:3]) * turn).as_rotvec()
        out[3:6] += t * d[3:6]
        out[6:] += np.radians(t * d[6:])
        return np.clip(out, ht.DOF_LOWER, ht.DOF_UPPER)

    def score(states):
        return tracker.score(obs, states)

    out = along(truth, 30.0)
    steps = [-40, -30, -20, -10, 10, 20, 30, 40]
    line = np.stack([along(out, t) for t in steps])
    np.testing.assert_allclose(line[1], truth, atol=1e-9)  # 30 - 30: back at the truth
    far = truth.copy()
    far[5] += 80.0  # scores far worse: not among the best line_particles
    particles = np.stack([out, far])
    log_w = score(particles)
    assert log_w[0] > log_w[1]
    line_ll = score(line)
    assert line_ll.max() > log_w[0]  # the line holds a better point
    before = particles.copy()
    nfev = tracker._line_search(obs, particles, log_w)
    assert nfev == 1 * 2 * 4
    np.testing.assert_array_equal(particles[1], before[1])
    np.testing.assert_allclose(particles[0], line[int(np.argmax(line_ll))], atol=1e-9)
    np.testing.assert_allclose(log_w[0], line_ll.max(), rtol=0, atol=1e-9)
    # A particle at the best point of its own line does not move.
    at_best = np.stack([out])
    w = score(at_best)
    w[0] = line_ll.max() + 1e6  # nothing on its line scores better
    tracker._line_search(obs, at_best, w)
    np.testing.assert_array_equal(at_best[0], out)
    with pytest.raises(ValueError, match="line_particles"):
        TrackerConfig(line_particles=-1).validate()
    with pytest.raises(ValueError, match="line_directions"):
        TrackerConfig(line_directions=4).validate()
    # More directions: each scanned in turn, line_steps each way.
    three = Tracker(
        ht.HandModel(), cam, TrackerConfig(line_particles=1, line_directions=3), feasible
    )
    three.initialise(frame, truth)
    assert three._line_search(obs, np.stack([out]), score(out[None])) == 3 * 2 * 6


def test_error_directions_are_orthonormal():
    """The line search's directions are principal directions (printed to 3 decimals):
    orthonormal to that precision, the first moving the hand away from the camera."""
    from handtrack.tracker import ERROR_DIRECTIONS

    np.testing.assert_allclose(ERROR_DIRECTIONS @ ERROR_DIRECTIONS.T, np.eye(3), atol=5e-3)
    first = ERROR_DIRECTIONS[0]
    assert first[5] > 0.3 and np.all(first[[10, 14, 18, 22]] < -0.2)


def test_tilted_finger_starts_turn_out_of_the_image_plane(feasible):
    """finger_tilt_simplices: the starts just before the predicted and wide ones turn
    by finger_tilt_deg about an axis in the camera's x-y plane through the hand's
    root; everything else (their translation and theta, every other start) stays."""
    from handtrack.tracker import Tracker

    m, wide, pred, tilt, deg = 9, 2, 1, 3, 12.0
    config = TrackerConfig(
        finger_simplices=m,
        finger_wide_simplices=wide,
        finger_predicted_simplices=pred,
        finger_tilt_simplices=tilt,
        finger_tilt_deg=deg,
    )
    model = ht.HandModel()
    tracker = Tracker(model, ht.Camera(320, 240, 300, 300, 160, 120), config, feasible, seed=4)
    rng = np.random.default_rng(0)
    starts = np.zeros((m, 26))
    starts[:, 0:3] = Rotation.random(m, random_state=1).as_rotvec() * 1.3  # some |r| > pi
    starts[:, 3:6] = rng.uniform([-50, -50, 400], [50, 50, 600], (m, 3))
    starts[:, 6:] = np.asarray(feasible.samples)[rng.integers(0, feasible.size, m)]
    before = starts.copy()
    tracker._tilt(starts)
    turned = list(range(m - wide - pred - tilt, m - wide - pred))
    kept = [i for i in range(m) if i not in turned]
    np.testing.assert_array_equal(starts[kept], before[kept])
    np.testing.assert_array_equal(starts[:, 3:], before[:, 3:])
    for i in turned:
        R0 = Rotation.from_rotvec(before[i, 0:3]).as_matrix()
        R1 = Rotation.from_rotvec(starts[i, 0:3]).as_matrix()
        axis, angle = _axis_angle(R1 @ R0.T)  # the turn, in the camera frame
        assert abs(np.degrees(angle) - deg) < 1e-9 and abs(axis[2]) < 1e-9, (i, axis, angle)
        # The vector stays continuous with its start: nearer to it than its twin (the
        # same rotation the other way round, 2 pi - |r| about -r).
        r = starts[i, 0:3]
        twin = r * (1 - 2 * np.pi / np.linalg.norm(r))
        assert np.linalg.norm(r - before[i, 0:3]) < np.linalg.norm(twin - before[i, 0:3])
        # Through the root: every keypoint turns about the translation.
        kp0, kp1 = model.keypoints(before[i]), model.keypoints(starts[i])
        t = before[i, 3:6]
        np.testing.assert_allclose(kp1 - t, (kp0 - t) @ (R1 @ R0.T).T, atol=1e-9)
    axes = [
        _axis_angle(
            Rotation.from_rotvec(starts[i, 0:3]).as_matrix()
            @ Rotation.from_rotvec(before[i, 0:3]).as_matrix().T
        )[0]
        for i in turned
    ]
    assert min(np.linalg.norm(a - b) for a, b in zip(axes, axes[1:])) > 1e-3  # random axes
    with pytest.raises(ValueError, match="finger_tilt_simplices"):
        TrackerConfig(finger_simplices=4, finger_wide_simplices=2, finger_tilt_simplices=3)
    with pytest.raises(ValueError, match="finger_tilt_deg"):
        TrackerConfig(finger_tilt_deg=0)


def _axis_angle(R: np.ndarray) -> tuple[np.ndarray, float]:
    """Axis and angle of a rotation matrix, from its trace and skew part (not scipy)."""
    angle = np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))
    axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return axis / np.linalg.norm(axis), angle


def test_mcnm_tracks_a_rendered_sequence(sequence, tmp_path, feasible):
    out = run_track(sequence, tmp_path, feasible)
    doc = read_result(out)
    assert len(doc["frames"]) == 8 and doc["complete"]
    _, stats = evaluate_track(
        out, sequence / "gt.json", ht.Camera.from_json(sequence / "camera.json")
    )
    print(stats)
    # Over tracker seeds 0-5 this light search (tempered weights, the default) gives
    # 2.5-2.8 px on the sequence with finger motion from the real glove recordings,
    # 2.7-3.6 px with the synthetic motion used where ../shared/data is absent (a lost
    # track: > 10 px).
    assert stats["mean_px"] < 4.5 and stats["lost_frames"] == 0
    for f in doc["frames"]:
        assert 0 <= f["quality"] <= 1 and f["lost"] is False


def test_same_seed_gives_the_same_track(sequence, tmp_path, feasible):
    a = read_result(run_track(sequence, tmp_path, feasible, "a.json", threads=2))
    b = read_result(run_track(sequence, tmp_path, feasible, "b.json", threads=1))
    for fa, fb in zip(a["frames"], b["frames"]):
        assert fa["state"] == fb["state"]


def test_tracks_with_the_edge_table(sequence, tmp_path, feasible):
    """The shipped configurations' edge table (one per frame, shared by the search's,
    the clutter and the polish likelihoods): the same seed gives the same track on any
    number of threads, and it tracks about as well as the search (this light config,
    seed 5: 2.21 px against 2.08 over the 8 frames)."""
    table = {"likelihood": {"edge_table_directions": 16}, "polish_output": True}
    a = run_track(sequence, tmp_path, feasible, "a.json", threads=2, **table)
    b = run_track(sequence, tmp_path, feasible, "b.json", threads=1, **table)
    search = run_track(sequence, tmp_path, feasible, "c.json", polish_output=True)
    fa, fb = read_result(a)["frames"], read_result(b)["frames"]
    assert [f["state"] for f in fa] == [f["state"] for f in fb]
    assert [f["state"] for f in fa] != [f["state"] for f in read_result(search)["frames"]]
    camera = ht.Camera.from_json(sequence / "camera.json")
    _, stats = evaluate_track(a, sequence / "gt.json", camera)
    _, base = evaluate_track(search, sequence / "gt.json", camera)
    print(stats, base)
    assert stats["mean_px"] < 4.5 and stats["lost_frames"] == 0


@pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64"), reason="x86-64 kernels")
def test_the_track_does_not_depend_on_the_cpu_kernels(sequence, tmp_path):
    """The same seed gives the same track whichever SIMD kernels numpy, OpenBLAS and
    OpenCV pick for the CPU: here the default, numpy held to its x86-64-v2 baseline,
    OpenBLAS's generic SSE3 kernels and OpenCV's SSE3 ones (numpy's argpartition
    order and LAPACK's QR used to change it)."""
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps(FAST))
    kernels = {
        "default": {},
        "numpy x86-64-v2": {"NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4"},
        "OpenBLAS Prescott": {"OPENBLAS_CORETYPE": "Prescott"},
        "OpenCV SSE3": {"OPENCV_CPU_DISABLE": "AVX,AVX2,FMA3,FP16,SSE4.1,SSE4.2,POPCNT,SSSE3"},
    }
    states = {}
    for name, env in kernels.items():
        out = tmp_path / f"{name}.json"
        r = _cli(
            "track",
            str(sequence / "frames"),
            "--camera",
            str(sequence / "camera.json"),
            "--init",
            str(sequence / "init.json"),
            "--out",
            str(out),
            "--config",
            str(cfg),
            "--seed",
            "5",
            "--no-progress",
            env={**os.environ, **env},
        )
        assert r.returncode == 0, r.stderr
        states[name] = [f["state"] for f in read_result(out)["frames"]]
    assert len(states["default"]) == 8
    for name in kernels:
        assert states[name] == states["default"], name


@pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64"), reason="x86-64 kernels")
def test_the_frame_0_fit_does_not_depend_on_the_blas_kernels(sequence):
    """The 3-D fit (state and shape) ends on the same bits with OpenBLAS's generic
    kernels (least_squares' LAPACK calls moved it by ~1e-13 before it was snapped to
    a grid). Not the 2-D fit: see fit_to_keypoints_2d."""
    script = (
        "import sys, json, numpy as np; "
        "from handtrack.calibration import fit_to_keypoints; "
        "f = fit_to_keypoints(json.load(open(sys.argv[1]))['keypoints_3d_mm']); "
        "parts = [f.state, f.shape.base_mm, f.shape.length_mm]; "
        "sys.stdout.write(np.concatenate([np.ravel(p) for p in parts]).tobytes().hex())"
    )
    args = [sys.executable, "-c", script, str(sequence / "init.json")]
    fits = []
    for env in ({}, {"OPENBLAS_CORETYPE": "Prescott"}):
        r = subprocess.run(args, capture_output=True, text=True, env={**os.environ, **env})
        assert r.returncode == 0, r.stderr
        fits.append(r.stdout)
    assert fits[0] == fits[1]


def test_condensation_baseline_runs(sequence, tmp_path, feasible):
    out = run_track(
        sequence, tmp_path, feasible, "c.json", method="condensation", condensation_particles=300
    )
    assert len(read_result(out)["frames"]) == 8


def _cli(*args, **kw):
    return subprocess.run(
        [sys.executable, "-m", "handtrack", *args], capture_output=True, text=True, **kw
    )


def test_cli_user_errors_are_clear(sequence, tmp_path):
    base = ["track", str(sequence / "frames"), "--out", str(tmp_path / "r.json")]
    r = _cli(
        *base, "--camera", str(tmp_path / "missing.json"), "--init", str(sequence / "init.json")
    )
    assert r.returncode == 2 and "no such file" in r.stderr and "Traceback" not in r.stderr
    bad = tmp_path / "init.json"
    bad.write_text('{"format": "handtrack-init/1", "keypoints_3d_mm": [[1, 2, 3]]}')
    r = _cli(*base, "--camera", str(sequence / "camera.json"), "--init", str(bad))
    assert r.returncode == 2 and "keypoints_3d_mm" in r.stderr and "Traceback" not in r.stderr
    cam = tmp_path / "cam.json"
    cam.write_text(
        json.dumps({"width": 640, "height": 480, "fx": 600, "fy": 600, "cx": 320, "cy": 240})
    )
    r = _cli(*base, "--camera", str(cam), "--init", str(sequence / "init.json"))
    assert r.returncode == 2 and "640x480" in r.stderr and "Traceback" not in r.stderr
    r = _cli(
        "track",
        str(tmp_path / "nowhere"),
        "--camera",
        str(sequence / "camera.json"),
        "--init",
        str(sequence / "init.json"),
        "--out",
        str(tmp_path / "r.json"),
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr
    r = _cli(
        *base[:3],
        str(tmp_path / "no" / "dir.json"),
        "--camera",
        str(sequence / "camera.json"),
        "--init",
        str(sequence / "init.json"),
    )
    assert r.returncode == 2 and "does not exist" in r.stderr
    r = _cli(
        *base,
        *("--camera", str(sequence / "camera.json")),
        "--config",
        "fsat",
        "--init",
        str(sequence / "init.json"),
    )
    assert r.returncode == 2
    assert "shipped configuration (fast, fast_pair, paper_one_pass" in r.stderr


def test_cli_tracks_with_a_shipped_configuration_by_name(sequence, tmp_path):
    out = tmp_path / "r.json"
    r = _cli(
        *("track", str(sequence / "frames"), "--out", str(out), "--config", "realtime"),
        *("--camera", str(sequence / "camera.json"), "--init", str(sequence / "init.json")),
        *("--max-frames", "2", "--no-progress"),
    )
    assert r.returncode == 0, r.stderr
    doc = read_result(out)
    assert len(doc["frames"]) == 2
    assert doc["config"] == TrackerConfig.load("realtime").to_dict()
    # Without --config, an interactive run names the faster, better configuration.
    r = _cli(
        *("track", str(sequence / "frames"), "--out", str(out), "--max-frames", "1"),
        *("--camera", str(sequence / "camera.json"), "--init", str(sequence / "init.json")),
    )
    assert r.returncode == 0 and "--config paper_one_pass tracks better" in r.stderr


def test_kill_mid_run_leaves_a_valid_partial_result(tmp_path):
    seq = tmp_path / "long"
    make_sequence("paper", seq, n_frames=40, seed=1)
    out = tmp_path / "r.json"
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps(FAST))
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "handtrack",
            "track",
            str(seq / "frames"),
            "--camera",
            str(seq / "camera.json"),
            "--init",
            str(seq / "init.json"),
            "--out",
            str(out),
            "--config",
            str(cfg),
            "--no-progress",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.time() + 120
        while time.time() < deadline:
            if out.exists():
                try:
                    if len(json.loads(out.read_text())["frames"]) >= 3:
                        break
                except (json.JSONDecodeError, KeyError):
                    pass
            time.sleep(0.2)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    doc = read_result(out)
    n = len(doc["frames"])
    assert 3 <= n < 40 and "complete" not in doc
    assert [f["index"] for f in doc["frames"]] == list(range(n))


def test_shipped_configs_load_by_name_from_the_installed_package():
    """Every shipped configuration names only real TrackerConfig fields with valid
    values, is installed with the package, and loads by name; the repository's
    top-level configs/ is the same folder."""
    from pathlib import Path

    from handtrack.config import CONFIG_DIR, shipped_configs

    assert shipped_configs() == ["fast", "fast_pair", "paper_one_pass", "realtime"]
    repo_configs = Path(__file__).resolve().parents[2] / "configs"
    for name in shipped_configs():
        config = TrackerConfig.load(name)
        assert config.to_dict() != TrackerConfig().to_dict(), name
        assert config == TrackerConfig.from_file(CONFIG_DIR / f"{name}.json")
        assert config == TrackerConfig.from_file(repo_configs / f"{name}.json")
        assert config == TrackerConfig.load(repo_configs / f"{name}.json")
    with pytest.raises(ValueError, match="neither a file nor a shipped configuration"):
        TrackerConfig.load("fsat")


def test_velocity_prediction_moves_every_particle_by_the_damped_last_motion(feasible):
    """The damped constant-velocity prediction (predict_velocity): every particle
    translates by damping x the last frame-to-frame translation and turns by the damped
    last rotation, composed on the left (re-derived here with scipy); fingers stay."""
    from handtrack.tracker import Tracker

    cam = ht.Camera(320, 240, 300, 300, 160, 120)
    d = 0.7
    config = TrackerConfig(predict_velocity=True, velocity_damping=d)
    tracker = Tracker(ht.HandModel(), cam, config, feasible, seed=2)
    rng = np.random.default_rng(0)
    a = np.zeros(26)
    a[:3], a[3:6] = [0.1, -0.2, 0.05], [10.0, -5.0, 450.0]
    b = a.copy()
    b[:3], b[3:6] = [0.15, -0.1, 0.0], [14.0, -2.0, 440.0]
    particles = np.repeat(b[None], 30, axis=0)
    particles[:, :6] += rng.normal(0, [0.05, 0.05, 0.05, 3, 3, 5], (30, 6))
    particles[:, 6:] += rng.normal(0, 0.1, (30, 20))
    tracker.particles, tracker.history = particles.copy(), [a, b]
    tracker._predict()
    last = Rotation.from_rotvec(b[:3]) * Rotation.from_rotvec(a[:3]).inv()
    step = Rotation.from_rotvec(d * last.as_rotvec())
    expected = particles.copy()
    expected[:, 3:6] += d * (b[3:6] - a[3:6])
    expected[:, :3] = (step * Rotation.from_rotvec(particles[:, :3])).as_rotvec()
    np.testing.assert_allclose(tracker.particles, expected, atol=1e-12)
    np.testing.assert_array_equal(tracker.particles[:, 6:], particles[:, 6:])


def test_velocity_prediction_keeps_rotation_vectors_longer_than_pi_continuous(feasible):
    """A particle at |r| > pi turned by a small prediction stays next to its vector
    (scipy's as_rotvec alone would flip it to the short twin, 2 pi away in length)."""
    from handtrack.tracker import Tracker

    cam = ht.Camera(320, 240, 300, 300, 160, 120)
    tracker = Tracker(ht.HandModel(), cam, TrackerConfig(predict_velocity=True), feasible, seed=2)
    axis = np.array([0.0, 0.6, 0.8])
    a, b = np.zeros(26), np.zeros(26)
    a[:3], b[:3] = np.radians(188.0) * axis, np.radians(190.0) * axis
    a[5] = b[5] = 450.0
    particles = np.repeat(b[None], 4, axis=0)
    tracker.particles, tracker.history = particles.copy(), [a, b]
    tracker._predict()
    turned = np.radians(190.0 + 2.0 * tracker.config.velocity_damping) * axis
    np.testing.assert_allclose(tracker.particles[:, :3], np.repeat(turned[None], 4, 0), atol=1e-9)


@pytest.fixture(scope="module")
def clean_sequence(tmp_path_factory):
    """A sequence whose skin model separates the hand well (frame-0 precision 0.89;
    the ``sequence`` fixture's background has skin-coloured patches beside the hand: 0.62)."""
    out = tmp_path_factory.mktemp("seq") / "paper_clean"
    make_sequence("paper", out, n_frames=8, seed=7)
    return out


def _polish_pair(sequence, feasible):
    """Trackers without and with polish_output (same seed), on frame 0 of ``sequence``."""
    import cv2
    from handtrack.tracker import Tracker

    cam, gt, model, paths = load_sequence(sequence)
    frames = [cv2.imread(str(p)) for p in paths]
    trackers = {}
    for polish in (False, True):
        config = TrackerConfig(**{**FAST, "refine_particles": 2, "polish_output": polish})
        trackers[polish] = Tracker(model, cam, config, feasible, seed=1)
        trackers[polish].initialise(frames[0], np.asarray(gt["frames"][0]["state"]))
    return trackers, frames, gt, cam, model


def test_output_polish_changes_the_output_only(clean_sequence, feasible):
    """polish_output: the particles and weights of every frame are those of the same
    run without it (the polish draws from its own stream and the foreground region
    follows the search's estimate), each reported state scores at least the search's
    estimate under the polish likelihood (sigma_s 0.00625), and the output is closer to
    the ground truth over the sequence (2.38 -> 1.69 px here; polished under the
    tracking likelihood instead, 2.72 px). Whole tracks:
    BENCHMARKS.md, session 14."""
    from handtrack import _core

    trackers, frames, gt, cam, model = _polish_pair(clean_sequence, feasible)
    assert trackers[True].polish_active and trackers[True].polish_precision > 0.78
    errors = {False: [], True: []}
    for t in range(1, len(frames)):
        plain, polished = trackers[False].step(frames[t]), trackers[True].step(frames[t])
        assert np.array_equal(trackers[False].particles, trackers[True].particles)
        assert np.array_equal(trackers[False].log_weights, trackers[True].log_weights)
        assert polished.nfev > plain.nfev and polished.polished and not plain.polished
        obs = trackers[True].observe(frames[t])
        ll = _core.tracking_log_likelihood(
            trackers[True].polish_evaluator, obs, np.stack([plain.state, polished.state])
        )
        assert ll[1] >= ll[0] - 1e-9 * abs(ll[0])
        truth_px = np.asarray(gt["frames"][t]["keypoints_2d_px"])
        for key, est in ((False, plain), (True, polished)):
            px = cam.project(model.keypoints(est.state))
            errors[key].append(np.linalg.norm(px - truth_px, axis=1).mean())
    assert np.mean(errors[True]) < np.mean(errors[False]) - 0.3, errors


def test_output_polish_stays_off_where_frame_0_segmentation_is_poor(sequence, feasible):
    """Where the skin model marks much of the background near the hand (the ``sequence``
    fixture), the strong silhouette term would pull the hand towards it (2.1 -> 8.9 px
    when forced on), so the polish stays off: the output is the search's estimate."""
    trackers, frames, *_ = _polish_pair(sequence, feasible)
    assert trackers[True].polish_precision < 0.7 and not trackers[True].polish_active
    for frame in frames[1:4]:
        plain, polished = trackers[False].step(frame), trackers[True].step(frame)
        assert np.array_equal(plain.state, polished.state) and plain.nfev == polished.nfev
        assert not polished.polished


def test_result_json_says_whether_a_frame_was_polished(clean_sequence, tmp_path, feasible):
    for polish in (True, False):
        out = run_track(clean_sequence, tmp_path, feasible, f"r{polish}.json", polish_output=polish)
        frames = json.loads(out.read_text())["frames"]
        assert [f["polished"] for f in frames] == [polish] * len(frames)


def test_polish_fields_are_validated():
    with pytest.raises(ValueError, match="polish_likelihood"):
        TrackerConfig(polish_likelihood={"sigma_s": -1.0})
    with pytest.raises(ValueError, match="polish_likelihood"):
        TrackerConfig(polish_likelihood={"no_such_field": 1.0})
    with pytest.raises(ValueError, match="polish_simplices"):
        TrackerConfig(polish_simplices=0)
    with pytest.raises(ValueError, match="polish_output"):
        TrackerConfig(polish_output=1)


@pytest.mark.parametrize("fixture, clutter", [("clean_sequence", False), ("sequence", True)])
def test_clutter_likelihood_applies_only_where_frame_0_is_mostly_clutter(
    request, feasible, fixture, clutter
):
    """clutter_likelihood: a track whose frame-0 foreground near the hand fails
    polish_min_precision (the ``sequence`` fixture: 0.62) searches under these fields and
    divides the XOR by the last estimate's model area; a clean one (0.89) is unchanged."""
    import cv2

    seq = request.getfixturevalue(fixture)
    cam, gt, model, frames = load_sequence(seq)
    frame = cv2.imread(str(frames[0]))
    config = TrackerConfig(clutter_likelihood={"silhouette_linear": True, "sigma_s": 0.01})
    from handtrack.tracker import Tracker

    tracker = Tracker(model, cam, config, feasible, seed=0)
    tracker.initialise(frame, np.asarray(gt["frames"][0]["state"]))
    assert tracker.clutter_active is clutter
    assert (tracker.polish_precision < config.polish_min_precision) is clutter
    lik = tracker.evaluator.parts(tracker.observe(frame), tracker.history[-1])
    obs = tracker.observe(frame)
    area = lik.model_area_px if clutter else obs.foreground_count
    sigma = 0.01 if clutter else config.likelihood_config().sigma_s
    expected = -lik.xor_px / area / sigma if clutter else -0.5 * (lik.xor_px / area / sigma) ** 2
    assert lik.silhouette_log == pytest.approx(expected, rel=1e-12)
    assert obs.reference_area_px == (lik.model_area_px if clutter else 0.0)
    if clutter:  # initialised again on a clean frame-0 cue, the plain likelihood returns
        tracker.config.polish_min_precision = 0.0
        tracker.initialise(frame, np.asarray(gt["frames"][0]["state"]))
        assert not tracker.clutter_active
        obs = tracker.observe(frame)
        p = tracker.evaluator.parts(obs, tracker.history[-1])
        s = config.likelihood_config().sigma_s
        expected = -0.5 * (p.xor_px / obs.foreground_count / s) ** 2
        assert obs.reference_area_px == 0.0
        assert p.silhouette_log == pytest.approx(expected, rel=1e-12)


def test_clutter_reference_foreground_keeps_a_clutter_track_on_the_plain_search(
    sequence, clean_sequence, feasible
):
    """paper_one_pass.json's pairing: the edge inset everywhere, but clutter_likelihood
    {"edge_inset_px": 0} with clutter_reference "foreground". A clutter-heavy track (the
    ``sequence`` fixture) then tracks exactly as without the inset, frame for frame;
    a clean one searches under the inset."""
    import cv2
    from handtrack.tracker import Tracker

    light = {"finger_simplices": 6, "global_simplices": 3, "max_iter_discrete": 5}
    light |= {"max_iter_continuous": 5, "max_iter_global": 5, "threads": 1}
    hybrid = TrackerConfig(
        **light,
        likelihood={"edge_inset_px": 0.5},
        clutter_likelihood={"edge_inset_px": 0.0},
        clutter_reference="foreground",
    )
    with pytest.raises(ValueError, match="clutter_reference"):
        TrackerConfig(clutter_reference="area")
    for seq, clutter in ((sequence, True), (clean_sequence, False)):
        cam, gt, model, paths = load_sequence(seq)
        frames = [cv2.imread(str(f)) for f in paths[:4]]
        state0 = np.asarray(gt["frames"][0]["state"])
        a = Tracker(model, cam, hybrid, feasible, seed=1)
        a.initialise(frames[0], state0)
        b = Tracker(model, cam, TrackerConfig(**light), feasible, seed=1)
        b.initialise(frames[0], state0)
        assert a.clutter_active is clutter and not b.clutter_active
        # The edge term with the inset (clean) or without it (clutter), as b's.
        obs = b.observe(frames[1])
        edge = [t.evaluator.parts(obs, state0).edge_log for t in (a, b)]
        assert (edge[0] == edge[1]) is clutter, edge
        if not clutter:
            continue
        for frame in frames[1:]:
            assert a.observe(frame).reference_area_px == 0.0  # the foreground's |F|
            ea, eb = a.step(frame), b.step(frame)
            assert np.array_equal(ea.state, eb.state) and ea.nfev == eb.nfev


def test_clutter_hidden_samples_keeps_a_clutter_track_on_its_own_policy(
    sequence, clean_sequence, feasible
):
    """The shipped pairing "hidden_samples": "blend" with "clutter_hidden_samples":
    "mean": a clutter-heavy track (the ``sequence`` fixture) tracks exactly as with
    "mean" throughout, frame for frame; a clean one scores hidden samples by the blend,
    and so does a clutter track without the clutter policy (both differ from "mean")."""
    import cv2
    from handtrack.tracker import Tracker

    light = {"finger_simplices": 6, "global_simplices": 3, "max_iter_discrete": 5}
    light |= {"max_iter_continuous": 5, "max_iter_global": 5, "threads": 1}
    light |= {"clutter_likelihood": {"edge_inset_px": 0.0}, "clutter_reference": "foreground"}
    configs = {
        "paired": TrackerConfig(**light, hidden_samples="blend", clutter_hidden_samples="mean"),
        "blend": TrackerConfig(**light, hidden_samples="blend"),
        "mean": TrackerConfig(**light),
    }
    for seq, clutter in ((sequence, True), (clean_sequence, False)):
        cam, gt, model, paths = load_sequence(seq)
        frames = [cv2.imread(str(f)) for f in paths[:4]]
        trackers = {k: Tracker(model, cam, c, feasible, seed=1) for k, c in configs.items()}
        for t in trackers.values():
            t.initialise(frames[0], np.asarray(gt["frames"][0]["state"]))
            assert t.clutter_active is clutter
        policy = "mean" if clutter else "blend"
        assert trackers["paired"].hidden_samples == policy
        assert trackers["blend"].hidden_samples == "blend"
        same = {"paired": True, "blend": True}
        for frame in frames[1:]:
            ref = trackers["mean"].step(frame).state
            for k in same:
                same[k] &= bool(np.array_equal(trackers[k].step(frame).state, ref))
        assert same == {"paired": clutter, "blend": False}, same
    with pytest.raises(ValueError, match="clutter_hidden_samples"):
        TrackerConfig(clutter_hidden_samples="median")


def test_skin_static_foreground_drops_the_clutter_frame_0_showed(sequence, feasible):
    """foreground "skin_static": skin pixels that match frame 0 (every channel within
    background_threshold) are dropped, except near the initial silhouette, where frame 0
    showed the hand. Re-derived here in numpy (morphology off so masks compare exactly);
    on the ``sequence`` fixture, whose background has skin-coloured patches beside the
    hand, the foreground's precision against the true silhouette rises by ~0.5 while its recall
    stays."""
    import cv2
    from handtrack.tracker import Tracker

    cam, gt, model, frames = load_sequence(sequence)
    images = [cv2.imread(str(p)) for p in frames]
    raw = {"morph_open_iterations": 0, "morph_close_iterations": 0}
    trackers = {}
    for mode in ("skin", "skin_static"):
        cfg = TrackerConfig(foreground=mode, cues=raw, foreground_roi_margin_px=0)
        trackers[mode] = Tracker(model, cam, cfg, feasible, seed=0)
        trackers[mode].initialise(images[0], np.asarray(gt["frames"][0]["state"]))
    t = trackers["skin_static"]
    sil0 = t.projector.silhouette(np.clip(gt["frames"][0]["state"], ht.DOF_LOWER, ht.DOF_UPPER))
    unseen = cv2.dilate(sil0, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (21, 21))) > 0
    gains = []
    for i in range(1, len(images)):
        skin = trackers["skin"].observe(images[i]).foreground.astype(bool)
        static = t.observe(images[i]).foreground.astype(bool)
        diff = np.abs(images[i].astype(int) - images[0].astype(int)).max(axis=2) > 30
        np.testing.assert_array_equal(static, skin & (diff | unseen))
        truth = t.projector.silhouette(np.asarray(gt["frames"][i]["state"])).astype(bool)
        precision = [np.sum(m & truth) / max(m.sum(), 1) for m in (skin, static)]
        recall = [np.sum(m & truth) / truth.sum() for m in (skin, static)]
        assert recall[1] >= 0.95 * recall[0], (i, recall)
        gains.append(precision[1] - precision[0])
    assert min(gains) > 0.3, gains  # ~0.5 on every frame here


def test_finger_stop_at_shrink_ends_the_finger_searches_before_a_shrink(sequence, feasible):
    """finger_stop_at_shrink: the finger searches end where they would shrink, so they
    make no shrink and a frame fewer evaluations, the other stages shrink as before,
    and it still tracks (a few px off the truth)."""
    from handtrack import _core
    from handtrack.tracker import Tracker

    cam, gt, model, frames = load_sequence(sequence)
    counts = {}
    for stop in (False, True):
        config = TrackerConfig(**FAST, finger_stop_at_shrink=stop)
        tracker = Tracker(model, cam, config, feasible, seed=2)
        shrinks, other, real = [], [], _core.run_stage

        def spy(*a, real=real, shrinks=shrinks, other=other, **k):
            r = real(*a, **k)
            n = int(r["shrinks_discrete"].sum() + r["shrinks_continuous"].sum())
            (shrinks if k["two_stage"] else other).append(n)
            return r

        _core.run_stage = spy
        try:
            tracker.initialise(cv2.imread(str(frames[0])), np.asarray(gt["frames"][0]["state"]))
            ests = [tracker.step(cv2.imread(str(f))) for f in frames[1:4]]
        finally:
            _core.run_stage = real
        counts[stop] = (sum(shrinks), sum(e.nfev for e in ests), sum(other))
        px = [
            np.abs(cam.project(model.keypoints(e.state)) - np.asarray(g["keypoints_2d_px"])).mean()
            for e, g in zip(ests, gt["frames"][1:4])
        ]
        assert max(px) < 10, (stop, px)
    assert counts[False][0] > 0 and counts[True][0] == 0, counts
    assert counts[True][1] < 0.9 * counts[False][1], counts
    assert counts[True][2] > 0  # the global and joint searches still shrink
    with pytest.raises(ValueError, match="finger_stop_at_shrink"):
        TrackerConfig(finger_stop_at_shrink="yes")
