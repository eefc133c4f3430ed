"""Overlay video: Figure-1 panels written with cv2.VideoWriter and read back."""

import cv2
import numpy as np
import pytest
from handtrack import HandModel, HandShape, Projector, render, synth
from handtrack.overlay import HIDDEN_BGR, VISIBLE_BGR
from handtrack.video import OverlayVideoWriter, overlay_panel

CAMERA = synth.make_camera((160, 120))
MODEL = HandModel(HandShape(180.0))


@pytest.fixture(scope="module")
def states():
    return synth.sequence_states("paper", 5, np.random.default_rng(0), synth.FingerSource(), MODEL)


def background():
    return np.full((CAMERA.height, CAMERA.width, 3), 40, np.uint8)


def test_panel_layout(states):
    x = states[2]
    panel = overlay_panel(background(), MODEL, CAMERA, x)
    h, w = CAMERA.height, CAMERA.width
    assert panel.shape == (2 * h, w, 3) and panel.dtype == np.uint8
    # Bottom half: exactly the model view of the tracked state.
    np.testing.assert_array_equal(panel[h:], render.render_model_view(MODEL, CAMERA, x))
    # Top half: the input with edge samples drawn where the model projects, nothing elsewhere.
    top = panel[:h]
    changed = np.any(top != 40, axis=2)
    s = Projector(MODEL, CAMERA).edge_samples(x)
    pts = s["points_px"][0]
    vis = s["visible"][0]
    assert changed.sum() > 50
    u, v = np.rint(pts[vis]).astype(int).T
    inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    assert changed[v[inside], u[inside]].mean() > 0.9
    sil = Projector(MODEL, CAMERA).silhouette(x).astype(bool)
    far = cv2.dilate(sil.astype(np.uint8), np.ones((9, 9), np.uint8)) == 0
    assert not changed[far].any()
    colours = {tuple(c) for c in top[changed].reshape(-1, 3)}
    assert VISIBLE_BGR in colours and HIDDEN_BGR in colours


def test_panel_without_estimate_and_lost_label(states):
    img = background()
    p = overlay_panel(img, MODEL, CAMERA, None, text="frame 3")
    h = CAMERA.height
    assert p.shape == (2 * h, CAMERA.width, 3)
    assert np.all(p[h:] == 235)
    assert np.any(p[:h] != 40)  # the label
    lost = overlay_panel(img, MODEL, CAMERA, states[0], lost=True)
    assert tuple(lost[0, CAMERA.width // 2]) == (0, 0, 255)  # red frame around a lost frame
    with pytest.raises(ValueError, match="expected 160x120"):
        overlay_panel(np.zeros((10, 10, 3), np.uint8), MODEL, CAMERA, None)


@pytest.mark.parametrize("suffix", [".mp4", ".avi"])
def test_write_and_read_back(tmp_path, states, suffix):
    path = tmp_path / f"overlay{suffix}"
    size = (CAMERA.width, CAMERA.height)
    with OverlayVideoWriter(path, 25.0, size, MODEL, CAMERA) as w:
        for i, x in enumerate(states):
            w.write(background(), x, text=f"{i}")
        assert w.n_frames == 5
    cap = cv2.VideoCapture(str(path))
    assert cap.isOpened()
    n = 0
    first = None
    while True:
        ok, img = cap.read()
        if not ok:
            break
        assert img.shape == (2 * CAMERA.height, CAMERA.width, 3)
        if first is None:
            first = img
        n += 1
    cap.release()
    assert n == 5
    # Lossy, but the bottom half still shows the rendered model of frame 0.
    ref = render.render_model_view(MODEL, CAMERA, states[0]).astype(int)
    assert np.abs(first[CAMERA.height :].astype(int) - ref).mean() < 6


def test_errors(tmp_path):
    size = (CAMERA.width, CAMERA.height)
    with pytest.raises(ValueError, match=r"must end in \.mp4 or \.avi"):
        OverlayVideoWriter(tmp_path / "o.mkv", 25, size, MODEL, CAMERA)
    with pytest.raises(ValueError, match="no folder"):
        OverlayVideoWriter(tmp_path / "missing" / "o.mp4", 25, size, MODEL, CAMERA)
    (tmp_path / "d.mp4").mkdir()
    with pytest.raises(ValueError, match="cannot open"):
        OverlayVideoWriter(tmp_path / "d.mp4", 25, size, MODEL, CAMERA)
    with pytest.raises(ValueError, match="does not match frame_size"):
        OverlayVideoWriter(tmp_path / "o.mp4", 25, (320, 240), MODEL, CAMERA)
    with pytest.raises(ValueError, match="fps"):
        OverlayVideoWriter(tmp_path / "o.mp4", 0, size, MODEL, CAMERA)
    w = OverlayVideoWriter(tmp_path / "o.avi", 25, size, MODEL, CAMERA)
    w.close()
    with pytest.raises(ValueError, match="closed"):
        w.write(background(), None)
