"""Image cues: edges, orientation, skin model, background subtraction, bad input."""

import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import handtrack as ht
import numpy as np
import pytest
from handtrack import _core
from handtrack.cues import load_skin_model, save_skin_model

DATA = Path(__file__).resolve().parents[2] / "../shared/data"
FREIHAND = DATA / "mmpose_hand_samples" / "freihand"


def bgr_of_ycrcb(y, cr, cb):
    return cv2.cvtColor(np.array([[[y, cr, cb]]], np.uint8), cv2.COLOR_YCrCb2BGR)[0, 0]


def textured(rng, h, w, shapes=60):
    """Random clutter: overlapping rectangles of random colours."""
    image = np.full((h, w, 3), 128, np.uint8)
    for _ in range(shapes):
        x, y = int(rng.integers(0, w)), int(rng.integers(0, h))
        dx, dy = int(rng.integers(3, w // 4)), int(rng.integers(3, h // 4))
        colour = tuple(int(c) for c in rng.integers(0, 256, 3))
        cv2.rectangle(image, (x, y), (x + dx, y + dy), colour, -1)
    return image


# ---- Observation ----


def test_edges_and_orientation_match_opencv_python():
    """The same pipeline through opencv-python (an independent OpenCV build)."""
    rng = np.random.default_rng(0)
    bgr = textured(rng, 120, 160)
    cv2.rectangle(bgr, (40, 30), (100, 80), (220, 200, 180), -1)
    cfg = _core.CueConfig()
    obs = _core.Observation.from_frame(bgr, foreground=np.zeros((120, 160), np.uint8), config=cfg)
    gray = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    gray = cv2.GaussianBlur(gray, (0, 0), cfg.blur_sigma_px, borderType=cv2.BORDER_REPLICATE)
    gx = cv2.Sobel(gray, cv2.CV_16S, 1, 0, ksize=3, borderType=cv2.BORDER_REPLICATE)
    gy = cv2.Sobel(gray, cv2.CV_16S, 0, 1, ksize=3, borderType=cv2.BORDER_REPLICATE)
    ref = cv2.Canny(gx, gy, cfg.canny_low, cfg.canny_high, L2gradient=True) > 0
    edges = obs.edges.astype(bool)
    assert edges.sum() > 500
    # Library versions may differ on a few hysteresis ties; demand near-identity.
    assert np.count_nonzero(edges ^ ref) <= 0.01 * edges.sum()
    both = edges & ref
    expected = np.arctan2(gy[both].astype(float), gx[both].astype(float))
    got = obs.orientation[both].astype(float)
    np.testing.assert_allclose(np.cos(got), np.cos(expected), atol=1e-5)
    np.testing.assert_allclose(np.sin(got), np.sin(expected), atol=1e-5)
    assert np.all(obs.orientation[~edges] == 0)


def test_foreground_tables():
    rng = np.random.default_rng(1)
    bgr = textured(rng, 50, 70)
    fg = (rng.random((50, 70)) < 0.3).astype(np.uint8) * 255  # nonzero = foreground
    obs = _core.Observation.from_frame(bgr, foreground=fg)
    np.testing.assert_array_equal(obs.foreground, (fg > 0).astype(np.uint8))
    np.testing.assert_array_equal(obs.row_prefix[:, 0], 0)
    np.testing.assert_array_equal(obs.row_prefix[:, 1:], np.cumsum(fg > 0, axis=1))
    assert obs.foreground_count == np.count_nonzero(fg)
    assert (obs.width, obs.height) == (70, 50)
    # Without a foreground the skin model classifies it (default: the CrCb box).
    skin = np.zeros((50, 70, 3), np.uint8)
    skin[:, :35] = bgr_of_ycrcb(150, 150, 105)
    obs = _core.Observation.from_frame(skin)
    assert obs.foreground[:, :30].all() and not obs.foreground[:, 40:].any()


def test_with_foreground_keeps_the_edges_and_replaces_the_foreground():
    """What the output polish does to cut the foreground to a band: the same edges and
    orientation as the frame's own observation, the new foreground's tables, and the
    same likelihoods as an observation built from the frame with that foreground."""
    rng = np.random.default_rng(2)
    bgr = textured(rng, 120, 160)
    obs = _core.Observation.from_frame(bgr, foreground=np.ones((120, 160), np.uint8))
    obs.reference_area_px = 500.0
    fg = (rng.random((120, 160)) < 0.4).astype(np.uint8)
    band = obs.with_foreground(fg)
    np.testing.assert_array_equal(band.edges, obs.edges)
    np.testing.assert_array_equal(band.orientation, obs.orientation)
    np.testing.assert_array_equal(band.foreground, fg)
    np.testing.assert_array_equal(band.row_prefix[:, 1:], np.cumsum(fg, axis=1))
    assert band.foreground_count == fg.sum() and band.reference_area_px == 0.0
    assert obs.foreground_count == 120 * 160  # the original is untouched
    fresh = _core.Observation.from_frame(bgr, foreground=fg)
    cam = ht.Camera(160, 120, 150.0, 150.0, 79.5, 59.5)
    states = ht.rest_state((0, 0, 300)) + rng.normal(0, 0.05, (20, 26))
    for table in (0, 16):
        cfg = _core.LikelihoodConfig()
        cfg.orientation_gating = True
        cfg.edge_table_directions = table
        ev = _core.HandEvaluator(ht.Projector(ht.HandModel(), cam), cfg)
        np.testing.assert_array_equal(
            ev.log_likelihood(band, states), ev.log_likelihood(fresh, states)
        )
    with pytest.raises(ValueError, match="foreground"):
        obs.with_foreground(np.ones((120, 161), np.uint8))
    with pytest.raises(ValueError, match="foreground"):
        obs.with_foreground(np.ones((120, 160), np.float32))


# ---- Skin model ----


def test_default_skin_model_is_the_crcb_box():
    model = _core.SkinModel()
    table = model.table
    assert table.shape == (32, 32) and table.dtype == np.float32
    centres = (np.arange(32) + 0.5) * 8
    in_box = ((centres >= 133) & (centres <= 173))[:, None] & ((centres >= 77) & (centres <= 127))[
        None
    ]
    assert np.all(table[in_box] > 0) and np.all(table[~in_box] < 0)


def test_learned_skin_model_adopts_the_labels_and_round_trips(tmp_path):
    bgr = np.empty((60, 60, 3), np.uint8)
    bgr[:] = bgr_of_ycrcb(120, 150, 105)  # box colour, labelled background here
    mask = np.zeros((60, 60), np.uint8)
    cv2.circle(mask, (30, 30), 15, 1, -1)
    bgr[mask > 0] = bgr_of_ycrcb(120, 100, 170)  # far outside the box, labelled skin
    cfg = _core.CueConfig(morph_kernel_px=0)
    model = _core.SkinModel()
    assert np.count_nonzero(model.classify(bgr, cfg) & mask) == 0
    model.learn(bgr, mask.astype(bool))
    np.testing.assert_array_equal(model.classify(bgr, cfg), mask)
    llr = model.log_likelihood_ratio(bgr)
    assert llr.dtype == np.float32 and np.all(llr[mask > 0] > 0) and np.all(llr[mask == 0] < 0)
    save_skin_model(tmp_path / "skin.npz", model)
    loaded = load_skin_model(tmp_path / "skin.npz")
    np.testing.assert_array_equal(loaded.table, model.table)
    np.testing.assert_array_equal(loaded.classify(bgr, cfg), mask)


def skin_scene():
    rng = np.random.default_rng(3)
    bgr = cv2.GaussianBlur(rng.integers(0, 256, (90, 120, 3), dtype=np.uint8), (0, 0), 2)
    mask = np.zeros((90, 120), np.uint8)
    cv2.circle(mask, (60, 45), 25, 1, -1)
    bgr[mask > 0] = np.clip(bgr[mask > 0] * 0.3 + bgr_of_ycrcb(130, 150, 110) * 0.7, 0, 255)
    return bgr, mask


def test_learned_skin_table_matches_a_numpy_rederivation():
    """The table of learn(): chroma histograms (numpy), smoothed by OpenCV-python's
    float64 Gaussian blur, normalised and mixed with the priors, then log(p_skin) -
    log(p_bg) clipped to +-30."""
    bgr, mask = skin_scene()
    model = _core.SkinModel()
    model.learn(bgr, mask, smoothing_bins=1.5, prior_weight=0.05)
    crcb = cv2.cvtColor(bgr, cv2.COLOR_BGR2YCrCb)[..., 1:] // 8

    def hist(select):
        h = np.zeros((32, 32))
        np.add.at(h, (crcb[..., 0][select], crcb[..., 1][select]), 1.0)
        h = cv2.GaussianBlur(h, (0, 0), 1.5, 1.5, borderType=cv2.BORDER_REPLICATE)
        return h / h.sum()

    centres = (np.arange(32) + 0.5) * 8
    in_box = ((centres >= 133) & (centres <= 173))[:, None] & ((centres >= 77) & (centres <= 127))
    box = np.where(in_box, 1.0, 1e-3)
    p_skin = 0.95 * hist(mask > 0) + 0.05 * box / box.sum()
    p_bg = 0.95 * hist(mask == 0) + 0.05 / 1024
    want = np.clip(np.log(p_skin) - np.log(p_bg), -30, 30)
    np.testing.assert_allclose(model.table, want, rtol=1e-5, atol=1e-5)


def test_skin_tables_do_not_depend_on_opencvs_cpu_kernels():
    """The default and a learned table are bit for bit the same with OpenCV's
    AVX/SSE4 kernels turned off (its CV_32F log and blur differed in the last bits)."""
    script = (
        "import sys, numpy as np; sys.path.insert(0, sys.argv[1]); "
        "from test_image_cues import skin_scene; from handtrack import _core; "
        "bgr, mask = skin_scene(); m = _core.SkinModel(); d = m.table; m.learn(bgr, mask); "
        "sys.stdout.write(np.concatenate([d, m.table]).tobytes().hex())"
    )
    here = str(Path(__file__).parent)
    tables = []
    for env in ({}, {"OPENCV_CPU_DISABLE": "AVX,AVX2,FMA3,FP16,SSE4.1,SSE4.2,POPCNT,SSSE3"}):
        r = subprocess.run(
            [sys.executable, "-c", script, here],
            capture_output=True,
            text=True,
            env={**os.environ, **env},
        )
        assert r.returncode == 0, r.stderr
        tables.append(r.stdout)
    assert tables[0] == tables[1]


def freihand_labels(image, keypoints):
    """Labels for a FreiHAND sample from its 21 annotated 2-D keypoints.

    skin: the keypoints' convex hull dilated by 4 px (it misses some finger
    and palm pixels and includes some background between fingers);
    ignored: a 15 px band around the hull, and the forearm, a strip from the
    wrist away from the middle-finger MCP two palm widths wide (skin that the
    hull does not cover); background: everything else. Approximate, so the
    test compares the two models on the same labels rather than demanding a
    high score.
    """
    h, w = image.shape[:2]
    hull = np.zeros((h, w), np.uint8)
    cv2.fillConvexPoly(hull, cv2.convexHull(keypoints.astype(np.int32)), 1)
    skin = cv2.dilate(hull, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (9, 9)))
    ignored = cv2.dilate(hull, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (31, 31)))
    wrist, middle_mcp = keypoints[0], keypoints[9]
    palm_width = np.linalg.norm(keypoints[5] - keypoints[17])
    far = wrist + 10 * (wrist - middle_mcp)
    cv2.line(
        ignored, tuple(int(v) for v in wrist), tuple(int(v) for v in far), 1, int(2 * palm_width)
    )
    ignored[skin > 0] = 0
    return skin, ignored == 0


def balanced_accuracy(pred, truth, select):
    p, t = pred[select] > 0, truth[select] > 0
    return 0.5 * ((p & t).sum() / t.sum() + (~p & ~t).sum() / (~t).sum())


@pytest.mark.skipif(not FREIHAND.is_dir(), reason="needs ../shared/data (mmpose_hand_samples)")
def test_learned_skin_model_beats_the_default_on_held_out_pixels():
    meta = json.loads((FREIHAND / "test_freihand.json").read_text())
    files = {im["id"]: im["file_name"] for im in meta["images"]}
    rng = np.random.default_rng(0)
    cfg = _core.CueConfig(morph_kernel_px=0)  # judge the per-pixel classifier
    scores = []
    for ann in meta["annotations"]:
        bgr = cv2.imread(str(FREIHAND / files[ann["image_id"]]))
        keypoints = np.array(ann["keypoints"], float).reshape(-1, 3)[:, :2]
        skin, valid = freihand_labels(bgr, keypoints)
        train = valid & (rng.random(valid.shape) < 0.5)  # learn on half of the pixels,
        test = valid & ~train  # score on the other half
        default = _core.SkinModel().classify(bgr, cfg)
        learned = _core.SkinModel()
        learned.learn(bgr, skin, valid=train)
        scores.append(
            (
                balanced_accuracy(default, skin, test),
                balanced_accuracy(learned.classify(bgr, cfg), skin, test),
            )
        )
    scores = np.array(scores)
    assert len(scores) == 8
    assert scores[:, 1].mean() > scores[:, 0].mean() + 0.01
    assert np.count_nonzero(scores[:, 1] >= scores[:, 0] - 0.01) >= 7


# ---- Background subtraction ----


def blob_sequence(rng, frames, empty_frames=0, h=120, w=160, radius=14):
    """Static clutter with sensor noise; after `empty_frames`, a disc moving
    left to right."""
    background = textured(rng, h, w)
    for i in range(empty_frames + frames):
        frame = background + rng.normal(0, 3, background.shape)
        frame = np.clip(frame, 0, 255).astype(np.uint8)
        truth = np.zeros((h, w), np.uint8)
        if i >= empty_frames:
            cv2.circle(truth, (20 + 5 * (i - empty_frames), 60), radius, 1, -1)
            frame[truth > 0] = (60, 170, 220)
        yield background, frame, truth


def iou(a, b):
    a, b = a.astype(bool), b.astype(bool)
    return np.count_nonzero(a & b) / np.count_nonzero(a | b)


def test_static_background_finds_the_blob():
    rng = np.random.default_rng(2)
    for background, frame, truth in blob_sequence(rng, 5):
        sub = _core.BackgroundSubtractor.from_image(background, threshold=30)
        assert not sub.is_mog2
        assert iou(sub.apply(frame), truth) > 0.9


def test_mog2_finds_the_moving_blob():
    rng = np.random.default_rng(3)
    sub = _core.BackgroundSubtractor.mog2()
    assert sub.is_mog2
    # The camera sees the empty scene first, as a tracker's would before the hand enters.
    scores = []
    for i, (_, frame, truth) in enumerate(blob_sequence(rng, 25, empty_frames=20)):
        fg = sub.apply(frame)
        assert fg.dtype == np.uint8 and fg.max() <= 1
        if i >= 20:
            scores.append(iou(fg, truth))
        elif i >= 5:
            assert np.count_nonzero(fg) < 0.01 * fg.size, i
    # Where the disc crosses clutter of its own colour some pixels are lost.
    assert min(scores) > 0.75 and np.mean(scores) > 0.9


# ---- Bad input ----


def test_bad_input_raises_value_error_naming_the_argument():
    ok = np.zeros((20, 30, 3), np.uint8)
    with pytest.raises(ValueError, match="bgr.*uint8"):
        _core.Observation.from_frame(ok.astype(np.float32))
    with pytest.raises(ValueError, match="bgr.*shape"):
        _core.Observation.from_frame(ok[:, :, 0].copy())
    with pytest.raises(ValueError, match="bgr.*shape"):
        _core.Observation.from_frame(np.zeros((20, 30, 4), np.uint8))
    with pytest.raises(ValueError, match="bgr.*non-empty"):
        _core.Observation.from_frame(np.zeros((0, 30, 3), np.uint8))
    with pytest.raises(ValueError, match="bgr.*contiguous"):
        _core.Observation.from_frame(ok[:, ::2])
    with pytest.raises(ValueError, match="foreground"):
        _core.Observation.from_frame(ok, foreground=np.zeros((20, 31), np.uint8))
    with pytest.raises(ValueError, match="foreground"):
        _core.Observation.from_frame(ok, foreground=np.zeros((20, 30), np.int32))
    with pytest.raises(ValueError, match="sobel_aperture"):
        _core.Observation.from_frame(ok, config=_core.CueConfig(sobel_aperture=4))
    with pytest.raises(ValueError, match="bgr"):
        _core.SkinModel().classify(np.zeros((20, 30), np.uint8))
    with pytest.raises(ValueError, match="mask"):
        _core.SkinModel().learn(ok, np.zeros((20, 29), np.uint8))
    with pytest.raises(ValueError, match="valid"):
        _core.SkinModel().learn(ok, np.zeros((20, 30), np.uint8), valid=np.zeros((2, 2), np.uint8))
    for smoothing in (-1.0, np.nan, 1e12):
        with pytest.raises(ValueError, match="smoothing_bins"):
            _core.SkinModel().learn(ok, np.zeros((20, 30), np.uint8), smoothing_bins=smoothing)
    with pytest.raises(ValueError, match="bins"):
        _core.SkinModel(bins=30)
    with pytest.raises(ValueError, match="table"):
        _core.SkinModel.from_table(np.zeros((8, 4), np.float32))
    with pytest.raises(ValueError, match="table"):
        _core.SkinModel.from_table(np.full((8, 8), np.nan, np.float32))
    with pytest.raises(ValueError, match="background"):
        _core.BackgroundSubtractor.from_image(np.zeros((20, 30), np.uint8))
    sub = _core.BackgroundSubtractor.from_image(ok)
    with pytest.raises(ValueError, match="bgr"):
        sub.apply(np.zeros((21, 30, 3), np.uint8))
    with pytest.raises(ValueError, match="history"):
        _core.BackgroundSubtractor.mog2(history=0)
    with pytest.raises(TypeError, match="nonsense"):
        _core.CueConfig(nonsense=3)
