"""The whole-state likelihood (projection + Sec. 5 terms, Eq. 5 in log space).

Batched evaluation against a per-state loop, the basin of the true state on
frames rendered from the model, the fitted pose on real InterHand2.6M
images, and argument checking.
"""

import json

import cv2
import handtrack as ht
import numpy as np
import pytest
from handtrack import _core, render, synth
from test_hand_model import _interhand_right_hands

SIZE = (320, 240)
FRAMES = (10, 60, 110)  # of the 150-frame "paper" script: open, closing, closed-ish

# Perturbation magnitudes per DOF kind: rotation about the camera axes through
# the hand centre (deg), wrist translation (mm; depth is seen only through
# scale, so larger steps), finger angles (deg).
ROT_DEG = (3.0, 6.0, 12.0)
TRANS_MM = (3.0, 6.0, 12.0)
DEPTH_MM = (5.0, 10.0, 20.0)
FINGER_DEG = (10.0, 20.0, 40.0)
# A finger DOF is only judged where the solids it moves show this many
# visible edge samples in the true pose (else the image says little about it).
MIN_VISIBLE_SAMPLES = 8


def _moved_solids(dof: int) -> list[int]:
    """Solids whose pose depends on finger DOF `dof` (6..25)."""
    digit, k = divmod(dof - 6, 4)
    first_bone = {0: 0, 1: 0, 2: 1, 3: 2}[k]  # flex/abd of the base joint, then PIP, DIP
    return [1 + 3 * digit + b for b in range(first_bone, 3)]


@pytest.fixture(scope="module")
def rendered():
    """Frames of the model, shaded on clutter with sensor noise; skin learned from the truth."""
    model = ht.HandModel(ht.HandShape(synth.HAND_LENGTH_MM))
    cam = synth.make_camera(SIZE)
    proj = ht.Projector(model, cam)
    rng = np.random.default_rng(5)
    states = synth.sequence_states("paper", 150, rng, synth.FingerSource(), model)
    background = render.make_background(*SIZE, rng)
    frames = []
    for f in FRAMES:
        x = states[f]
        img, r = render.render_frame(proj, x, background, rng, noise_sigma=3.0)
        skin = ht.SkinModel()
        skin.learn(img, r.mask.astype(np.uint8))  # as the tracker does from its first frame
        frames.append((x, ht.Observation.from_frame(img, skin=skin)))
    return model, proj, _core.HandEvaluator(proj), frames


@pytest.mark.parametrize("table_directions", [0, 16])
def test_batched_equals_per_state_loop_exactly(rendered, table_directions):
    _, proj, ev, frames = rendered
    if table_directions:
        cfg = _core.LikelihoodConfig(edge_table_directions=table_directions)
        ev = _core.HandEvaluator(proj, cfg)
    x, obs = frames[0]
    rng = np.random.default_rng(3)
    states = np.tile(x, (64, 1))
    states[:, 0:3] += rng.normal(0, 0.1, (64, 3))
    states[:, 3:6] += rng.normal(0, 10, (64, 3))
    states[:, 6:] += rng.normal(0, 0.3, (64, 20))
    states = np.clip(states, ht.DOF_LOWER, ht.DOF_UPPER)
    loop = np.array([ev.parts(obs, s).log_likelihood for s in states])
    for threads in (1, 2, 0):
        batched = ev.log_likelihood(obs, states, num_threads=threads)
        np.testing.assert_array_equal(batched, loop)
    # The terms differ across states, so equality is not trivially of constants.
    assert np.unique(loop).size == len(loop)
    # float32 and list input convert to the same states.
    np.testing.assert_array_equal(ev.log_likelihood(obs, states.tolist()), loop)
    # objective = -log p inside the limits.
    np.testing.assert_array_equal(ev.objective(obs, states), -loop)


def _perturb(model, x, dof, magnitude, sign):
    """x with DOF `dof` moved by sign * magnitude; None where the limits cut it below half."""
    y = x.copy()
    if dof < 3:
        axis = np.zeros(3)
        axis[dof] = sign * np.radians(magnitude)
        return render.rotate_about(model, x, axis)
    if dof < 6:
        y[dof] += sign * magnitude
        return y
    y[dof] = np.clip(x[dof] + sign * np.radians(magnitude), ht.DOF_LOWER[dof], ht.DOF_UPPER[dof])
    return y if abs(y[dof] - x[dof]) >= 0.5 * np.radians(magnitude) else None


def _magnitudes(dof):
    return ROT_DEG if dof < 3 else (DEPTH_MM if dof == 5 else TRANS_MM) if dof < 6 else FINGER_DEG


def test_true_state_is_the_best_nearby_on_rendered_frames(rendered):
    model, proj, ev, frames = rendered
    # margin[dof][magnitude index] = smallest log p(true) - log p(perturbed) over frames and signs
    margin = np.full((26, 3), np.inf)
    judged = np.zeros(26, dtype=int)  # frames in which the DOF was judged
    unobservable = []
    for f, (x, obs) in zip(FRAMES, frames):
        base = ev.log_likelihood(obs, x)[0]
        samples = proj.edge_samples(x)
        visible, solid = samples["visible"][0], samples["solid"]
        for dof in range(26):
            if dof >= 6:
                n_vis = int(visible[np.isin(solid, _moved_solids(dof))].sum())
                if n_vis < MIN_VISIBLE_SAMPLES:
                    unobservable.append(f"{ht.DOF_NAMES[dof]}@{f} ({n_vis} visible samples)")
                    continue
            judged[dof] += 1
            for j, mag in enumerate(_magnitudes(dof)):
                ys = [_perturb(model, x, dof, mag, s) for s in (1, -1)]
                ys = np.array([y for y in ys if y is not None])
                if len(ys):
                    worst = base - ev.log_likelihood(obs, ys).max()
                    margin[dof, j] = min(margin[dof, j], worst)

    print("\nbasin per DOF: smallest perturbation from which the true state scores higher")
    print("at that magnitude and all larger ones (both signs, all judged frames)")
    widths = {}
    for dof in range(26):
        mags = _magnitudes(dof)
        unit = "deg" if dof < 3 or dof >= 6 else "mm"
        ok = margin[dof] > 0
        # Smallest magnitude from which every larger one is also won.
        width = next((mags[j] for j in range(3) if ok[j:].all()), None)
        widths[ht.DOF_NAMES[dof]] = width
        cells = " ".join(f"{m:>4g}{unit}:{v:+7.1f}" for m, v in zip(mags, margin[dof]))
        print(f"  {ht.DOF_NAMES[dof]:<16} judged in {judged[dof]}/3  {cells}  basin >= {width}")
    print("not judged (moved parts barely visible):", ", ".join(unobservable) or "none")

    # Global pose, every frame: x/y translation from 3 mm, depth from 10 mm
    # (5 mm changes the scale by 1%), rotation from 6 deg.
    for dof in range(6):
        lo = 0 if dof in (3, 4) else 1
        assert (margin[dof, lo:] > 0).all(), (ht.DOF_NAMES[dof], margin[dof])
    # Fingers, where the moved parts are visible: a 40 deg error at the base
    # or middle joint always loses; index..pinky MCP flexion/abduction and
    # thumb CMC abduction lose from 20 deg. Not asserted: the distal joints
    # (DIP, thumb IP) move only the ~20 mm tip, whose outline changes by a few
    # px against clutter edges and whose silhouette change is ~1% of the
    # hand's area, so the Sec. 5 terms barely see them (margins printed above).
    for dof in range(6, 26):
        k = (dof - 6) % 4
        if judged[dof] == 0 or k == 3:
            continue
        assert margin[dof, 2] > 0, (ht.DOF_NAMES[dof], margin[dof])
        if (k in (0, 1) and dof >= 10) or dof == 7:
            assert margin[dof, 1] > 0, (ht.DOF_NAMES[dof], margin[dof])
    # Most finger DOFs must actually have been judged.
    assert (judged[6:] > 0).sum() >= 16, judged


def _interhand_frames(data):
    """(name, bgr image, camera, 21x3 keypoints) for the fully valid right hands."""
    d = data / "mmpose_hand_samples" / "interhand2.6m"
    cams = json.loads((d / "test_interhand2.6m_camera.json").read_text())
    info = json.loads((d / "test_interhand2.6m_data.json").read_text())
    by_name = {img["file_name"]: img for img in info["images"]}
    for name, kp in _interhand_right_hands(data):
        img = by_name[name]
        cap, cam_id = str(img["capture"]), str(img["camera"])
        fx, fy = cams[cap]["focal"][cam_id]
        cx, cy = cams[cap]["princpt"][cam_id]
        bgr = cv2.imread(str(d / name))
        # The samples are whole 334x512 (or 512x334) frames, not crops: the
        # stored principal point applies as is (the keypoints project into
        # the annotated bbox with it).
        assert bgr.shape[:2] == (img["height"], img["width"])
        yield name, bgr, ht.Camera(img["width"], img["height"], fx, fy, cx, cy), kp


def test_fitted_pose_beats_clearly_wrong_poses_on_interhand(shared_data):
    """The pose fitted to the ground-truth 3-D keypoints vs clearly perturbed poses.

    Cues: Canny edges; skin colour learned from the fitted pose's silhouette
    in the same image, as the tracker learns it from its initial pose (the
    built-in colour prior marks much of these studio backgrounds as skin). One
    sample (image2017) is a monochrome frame: there the edge term alone.
    Perturbations: the wrist moved sideways by 20 px equivalent (x and y, both
    signs), the hand turned by 20 deg about each camera axis through its centre,
    all fingers curled by 45 deg at MCP and PIP, and all fingers straightened.
    """
    results = []
    for name, bgr, cam, kp in _interhand_frames(shared_data):
        fit = ht.fit_to_keypoints(kp)
        config = ht.LikelihoodConfig()
        grey = bool(np.all(bgr[..., 0] == bgr[..., 2]))
        if grey:  # a monochrome frame: no colour cue, so the edge term alone
            config.silhouette_weight = 0.0
        ev = _core.HandEvaluator(ht.Projector(fit.model, cam), config)
        x = fit.state
        skin = ht.SkinModel()
        skin.learn(bgr, ev.projector.silhouette(x))
        obs = ht.Observation.from_frame(bgr, skin=skin)
        z = x[5]
        px_mm = 20.0 * z / cam.fx  # 20 px at the wrist's depth
        wrong = {}
        for i, label in ((3, "x"), (4, "y")):
            for s in (1, -1):
                y = x.copy()
                y[i] += s * px_mm
                wrong[f"shift {label}{'+' if s > 0 else '-'}20px"] = y
        for i in range(3):
            axis = np.zeros(3)
            axis[i] = np.radians(20.0)
            wrong[f"rotate {'xyz'[i]} 20deg"] = render.rotate_about(fit.model, x, axis)
        curl = x.copy()
        for d in range(1, 5):
            curl[6 + 4 * d] += np.radians(45.0)
            curl[6 + 4 * d + 2] += np.radians(45.0)
        wrong["curl fingers 45deg"] = np.clip(curl, ht.DOF_LOWER, ht.DOF_UPPER)
        flat = x.copy()
        flat[6:] = 0.0
        wrong["fingers straight"] = np.clip(flat, ht.DOF_LOWER, ht.DOF_UPPER)
        names = list(wrong)
        scores = ev.log_likelihood(obs, np.array([wrong[k] for k in names]))
        base = ev.log_likelihood(obs, x)[0]
        terms = "edge term only (grey frame)" if grey else "edge + silhouette"
        print(
            f"\n{name}: {terms}: fitted pose log p = {base:.1f}, fit residual "
            f"{fit.mean_error_mm:.1f} mm; change under each perturbation:"
        )
        for k, v in zip(names, scores):
            print(f"  {k:<20} {v - base:+8.1f}")
        results.append((name, base, dict(zip(names, scores))))
    assert results, "no fully valid right hand in the InterHand samples"
    losses = [(n, k) for n, b, d in results for k, v in d.items() if v >= b]
    total = sum(len(d) for _, _, d in results)
    print(f"perturbations scoring at least the fitted pose: {len(losses)}/{total}: {losses}")
    # Cylinders against a real hand (and a second hand in two of the frames),
    # yet every one of these clearly wrong poses scores lower.
    assert not losses, losses


# ---- bad input ----


def test_hidden_sample_policies_credit_what_tracker_hpp_says(rendered):
    """tracking_log_likelihood adds, per hidden sample, edge_weight times: nothing
    ('drop'), hidden_sample_log ('constant'), the visible samples' mean log p_k
    ('mean'), or b x that mean + (1 - b) x hidden_sample_log ('blend'), re-derived
    here from the evaluator's parts."""
    _, proj, _, frames = rendered
    ev = _core.HandEvaluator(proj, _core.LikelihoodConfig(edge_weight=0.7))
    x, obs = frames[1]
    rng = np.random.default_rng(11)
    states = np.tile(x, (6, 1))
    states[:, 6:] += rng.normal(0, 0.4, (6, 20))
    states = np.clip(states, ht.DOF_LOWER, ht.DOF_UPPER)
    parts = [ev.parts(obs, s) for s in states]
    base = np.array([p.log_likelihood for p in parts])
    hidden = np.array([proj.config.num_samples - p.visible_samples for p in parts])
    mean = np.array([p.edge_log / p.visible_samples for p in parts])
    assert np.all(hidden > 0) and np.unique(hidden).size > 1  # the credit differs by state
    h = -0.8  # a constant unlike any mean

    def score(policy, **kw):
        return _core.tracking_log_likelihood(ev, obs, states, policy, h, **kw)

    np.testing.assert_array_equal(score("drop"), base)
    np.testing.assert_allclose(score("constant"), base + 0.7 * h * hidden, rtol=1e-12)
    np.testing.assert_allclose(score("mean"), base + 0.7 * mean * hidden, rtol=1e-12)
    for b in (0.0, 0.25, 0.5, 1.0):
        want = base + 0.7 * (b * mean + (1 - b) * h) * hidden
        np.testing.assert_allclose(score("blend", hidden_blend=b), want, rtol=1e-12)
    np.testing.assert_array_equal(score("blend", hidden_blend=1.0), score("mean"))
    for bad in (-0.1, 1.5, np.nan):
        with pytest.raises(ValueError, match="hidden_blend"):
            score("blend", hidden_blend=bad)
    with pytest.raises(ValueError, match="hidden"):
        score("median")


def test_bad_input_raises_value_error_naming_the_argument(rendered):
    _, proj, ev, frames = rendered
    x, obs = frames[0]
    with pytest.raises(ValueError, match="states"):
        ev.log_likelihood(obs, np.zeros((3, 25)))
    with pytest.raises(ValueError, match="states"):
        ev.log_likelihood(obs, np.zeros((2, 3, 26)))
    with pytest.raises(ValueError, match="states"):
        ev.log_likelihood(obs, np.array([["a"] * 26]))
    nan = x.copy()
    nan[7] = np.nan
    with pytest.raises(ValueError, match="states"):
        ev.log_likelihood(obs, np.stack([x, nan]))
    with pytest.raises(ValueError, match="state"):
        ev.parts(obs, nan)
    with pytest.raises(ValueError, match="states"):
        ev.objective(obs, nan)
    small = ht.Observation.from_frame(np.zeros((120, 160, 3), np.uint8))
    with pytest.raises(ValueError, match="observation"):
        ev.log_likelihood(small, x)
    with pytest.raises(ValueError, match="observation"):
        ev.parts(small, x)
    # The image cues refuse bad frames before any evaluation.
    with pytest.raises(ValueError, match="bgr"):
        ht.Observation.from_frame(np.zeros((240, 320, 3), np.float32))
    with pytest.raises(ValueError, match="bgr"):
        ht.Observation.from_frame(np.zeros((240, 320), np.uint8))
    with pytest.raises(ValueError, match="bgr"):
        ht.Observation.from_frame(np.zeros((240, 320, 4), np.uint8))
    with pytest.raises(ValueError, match="bgr"):
        ht.Observation.from_frame(np.zeros((0, 320, 3), np.uint8))
    # An empty batch is fine and gives an empty result.
    assert ev.log_likelihood(obs, np.zeros((0, 26))).shape == (0,)
