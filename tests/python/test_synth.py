"""Synthetic sequences: rendering, ground truth, motion bounds, files, CLI."""

from __future__ import annotations

import json

import cv2
import handtrack as ht
import numpy as np
import pytest
from handtrack import render, synth
from handtrack.io import INIT_FORMAT, RESULT_FORMAT, read_init
from scipy.spatial.transform import Rotation

SIZE = (320, 240)
SYNTHETIC = synth.FingerSource()


@pytest.fixture(scope="module")
def model():
    return ht.HandModel(ht.HandShape(synth.HAND_LENGTH_MM))


@pytest.fixture(scope="module")
def camera():
    return synth.make_camera(SIZE)


@pytest.fixture(scope="module")
def fist_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth") / "fist"
    synth.make_sequence("fist", out, n_frames=12, size=SIZE, seed=3, source=SYNTHETIC)
    return out


def _iou(a, b):
    a, b = a.astype(bool), b.astype(bool)
    return (a & b).sum() / max(1, (a | b).sum())


def test_same_seed_same_frames_other_seed_other_frames(tmp_path, fist_dir):
    synth.make_sequence("fist", tmp_path / "a", n_frames=12, size=SIZE, seed=3, source=SYNTHETIC)
    synth.make_sequence("fist", tmp_path / "b", n_frames=12, size=SIZE, seed=4, source=SYNTHETIC)
    for i in (0, 11):
        name = f"frames/frame_{i:04d}.png"
        assert (tmp_path / "a" / name).read_bytes() == (fist_dir / name).read_bytes()
        assert (tmp_path / "b" / name).read_bytes() != (fist_dir / name).read_bytes()
    assert (tmp_path / "a/gt.json").read_bytes() == (fist_dir / "gt.json").read_bytes()


def test_files_in_documented_formats(fist_dir, model, camera):
    frames = sorted((fist_dir / "frames").glob("*.png"))
    assert [f.name for f in frames] == [f"frame_{i:04d}.png" for i in range(12)]
    img = cv2.imread(str(frames[0]), cv2.IMREAD_UNCHANGED)
    assert img.shape == (240, 320, 3) and img.dtype == np.uint8

    cam = ht.Camera.from_json(fist_dir / "camera.json")
    assert cam.to_dict() == camera.to_dict()
    assert set(json.loads((fist_dir / "camera.json").read_text())) == {
        "width", "height", "fx", "fy", "cx", "cy"
    }  # fmt: skip

    init = json.loads((fist_dir / "init.json").read_text())
    assert init["format"] == INIT_FORMAT and init["handedness"] == "right"
    assert init["keypoint_names"] == ht.KEYPOINT_NAMES

    gt = json.loads((fist_dir / "gt.json").read_text())
    assert gt["format"] == RESULT_FORMAT and gt["keypoint_names"] == ht.KEYPOINT_NAMES
    assert gt["fps"] == synth.FPS and gt["sequence"] == "fist"
    assert [f["index"] for f in gt["frames"]] == list(range(12))
    f = gt["frames"][5]
    assert np.shape(f["keypoints_3d_mm"]) == (21, 3) and np.shape(f["keypoints_2d_px"]) == (21, 2)
    assert len(f["state"]) == 26
    assert list(f["joint_angles_deg"]) == ht.DOF_NAMES[6:]
    np.testing.assert_allclose(list(f["joint_angles_deg"].values()), np.degrees(f["state"][6:]))
    np.testing.assert_allclose(init["keypoints_3d_mm"], gt["frames"][0]["keypoints_3d_mm"])


def test_gt_keypoints_are_the_model_and_camera_projection(fist_dir, model, camera):
    gt = json.loads((fist_dir / "gt.json").read_text())
    states = np.array([f["state"] for f in gt["frames"]])
    kp3 = np.array([f["keypoints_3d_mm"] for f in gt["frames"]])
    kp2 = np.array([f["keypoints_2d_px"] for f in gt["frames"]])
    np.testing.assert_allclose(kp3, model.keypoints(states), atol=1e-3)
    np.testing.assert_allclose(kp2, camera.project(kp3), atol=1e-3)


def test_rendered_frame_is_the_model_silhouette(fist_dir, model, camera):
    """The pixels the hand changes (noise and blur off) are the Projector's silhouette."""
    gt = json.loads((fist_dir / "gt.json").read_text())
    proj = ht.Projector(model, camera)
    bg = render.make_background(*SIZE, np.random.default_rng(0))
    for i in (0, 6, 11):
        x = np.array(gt["frames"][i]["state"])
        img, r = render.render_frame(proj, x, bg, noise_sigma=0.0, blur_sigma=0.0)
        changed = np.any(img != bg, axis=2)
        sil = proj.silhouette(x)
        assert sil.sum() > 2000
        assert _iou(changed, sil) >= 0.95
        assert _iou(r.mask, sil) >= 0.97
    # And the frame written to disk (noise, blur, its own background) puts the
    # hand there too: skin-coloured where the silhouette is.
    img = cv2.imread(str(fist_dir / "frames/frame_0000.png")).astype(float)
    sil = proj.silhouette(np.array(gt["frames"][0]["state"])).astype(bool)
    core = cv2.erode(sil.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    b, g, rr = img[core].mean(axis=0)
    assert rr > g > b  # skin: red > green > blue


def test_ray_cast_depth_and_normals_are_exact(model, camera):
    """Palm facing the camera: the palm face depth and normal; a finger's front surface."""
    x = ht.rest_state((0.0, 60.0, 450.0), (np.pi, 0.0, 0.0))
    proj = ht.Projector(model, camera)
    r = render.ray_cast(proj, x)
    sol = model.solids(x)
    corners = sol["palm_corners_mm"]
    near_face = corners[:4] if corners[:4, 2].mean() < corners[4:, 2].mean() else corners[4:]
    u, v = np.rint(camera.project(near_face.mean(axis=0))).astype(int)
    assert r.solid[v, u] == 0
    assert r.depth_mm[v, u] == pytest.approx(near_face[:, 2].mean(), abs=0.2)
    np.testing.assert_allclose(r.normal[v, u], [0, 0, -1], atol=1e-6)
    # Middle finger proximal phalanx (frustum 6 = solid 7): axis parallel to the
    # image plane, so the nearest surface is one radius in front of the axis.
    a, b = sol["frustum_ends_mm"][6, :3], sol["frustum_ends_mm"][6, 3:]
    ra, rb = sol["frustum_radii_mm"][6]
    mid = 0.5 * (a + b)
    u, v = np.rint(camera.project(mid)).astype(int)
    assert r.solid[v, u] == 7
    assert r.depth_mm[v, u] == pytest.approx(mid[2] - 0.5 * (ra + rb), abs=0.3)
    assert np.all(np.isinf(r.depth_mm[~r.mask]))


@pytest.mark.parametrize("name", list(synth.SEQUENCES))
def test_motion_in_limits_in_view_and_smooth(name, model, camera):
    states = synth.sequence_states(name, 150, np.random.default_rng(1), SYNTHETIC, model)
    assert states.shape == (150, 26)
    assert np.all(states >= ht.DOF_LOWER) and np.all(states <= ht.DOF_UPPER)
    px = camera.project(model.keypoints(states))
    assert np.all((px >= 0) & (px <= [SIZE[0] - 1, SIZE[1] - 1]))
    height = px[..., 1].max(axis=1) - px[..., 1].min(axis=1)
    assert 100 <= height[0] <= 140  # hand 100-140 px tall when open
    palm = px[:, [0, 5, 9, 13, 17]].mean(axis=1)
    assert np.linalg.norm(np.diff(palm, axis=0), axis=1).max() <= 4.0
    rot = Rotation.from_rotvec(states[:, :3])
    assert np.degrees((rot[1:] * rot[:-1].inv()).magnitude()).max() <= 3.0
    fingers = np.degrees(np.abs(np.diff(states[:, 6:], axis=0))).max()
    if name == "fast_fingers":
        assert fingers >= 10.0  # fast on purpose
    else:
        assert fingers <= 8.0
    assert synth.closure(states[0, 6:]) < 0.3  # starts from a nearly open hand


def test_paper_sequence_translates_while_fingers_bend(model, camera):
    states = synth.sequence_states("paper", 150, np.random.default_rng(0), SYNTHETIC, model)
    palm = camera.project(model.keypoints(states))[:, 9]
    assert np.ptp(palm[:, 0]) > 0.3 * SIZE[0]
    c = synth.closure(states[:, 6:])
    assert c.max() - c.min() > 0.8
    # at least two full bend/extend cycles
    crossings = np.count_nonzero(np.diff(np.sign(c - 0.5 * (c.max() + c.min()))))
    assert crossings >= 4


def test_short_sequences_are_the_start_of_the_script(model):
    long = synth.sequence_states("palm_rotation", 150, np.random.default_rng(2), SYNTHETIC, model)
    short = synth.sequence_states("palm_rotation", 20, np.random.default_rng(2), SYNTHETIC, model)
    np.testing.assert_allclose(short, long[:20])
    slow = synth.sequence_states("palm_rotation", 300, np.random.default_rng(2), SYNTHETIC, model)
    np.testing.assert_allclose(slow[::2], long, atol=1e-9)


def test_init_fit_reproduces_frame0(fist_dir, model):
    init = read_init(fist_dir / "init.json")
    gt = json.loads((fist_dir / "gt.json").read_text())
    fit = ht.fit_to_keypoints(init["keypoints_3d_mm"])
    target = model.keypoints(np.array(gt["frames"][0]["state"]))
    assert np.linalg.norm(fit.model.keypoints(fit.state) - target, axis=1).max() < 1.0


def test_finger_source_draws_recorded_poses_by_closure():
    rng = np.random.default_rng(0)
    rec = ht.DOF_LOWER[6:] + rng.random((500, 20)) * (ht.DOF_UPPER[6:] - ht.DOF_LOWER[6:])
    src = synth.FingerSource(rec, name="test")
    lo, hi = src.key_pose(0.0, rng), src.key_pose(1.0, rng)
    assert any(np.array_equal(lo, r) for r in rec) and any(np.array_equal(hi, r) for r in rec)
    c = synth.closure(rec)
    assert synth.closure(lo) <= np.quantile(c, 0.05) and synth.closure(hi) >= np.quantile(c, 0.95)
    fist = src.key_pose("fist", rng)
    assert synth.closure(fist) > 1.2
    with pytest.raises(ValueError, match="fist"):
        src.key_pose("open", rng)


def test_coupled_pose_dip_follows_pip():
    th = synth.coupled_pose(0.7, np.random.default_rng(0))
    for f in range(1, 5):
        assert th[4 * f + 3] == pytest.approx(2.0 / 3.0 * th[4 * f + 2])
    assert synth.closure(synth.coupled_pose(0.0)) < synth.closure(synth.coupled_pose(1.0))


def test_glove_finger_source_from_recordings(shared_data):
    src = synth.finger_source(shared_data, "glove")
    assert src.name == "west_hogan" and src.samples.shape[1] == 20
    rng = np.random.default_rng(0)
    assert synth.closure(src.key_pose(0.05, rng)) < synth.closure(src.key_pose(0.95, rng))


def test_finger_source_errors(tmp_path):
    with pytest.raises(ValueError, match="finger source"):
        synth.finger_source(None, "bogus")
    assert synth.finger_source(tmp_path, "auto").name == "synthetic"
    with pytest.raises(ValueError, match="finger source"):
        synth.finger_source(tmp_path, "glove")


def test_model_view_and_edge_sample_drawing(model, camera):
    x = ht.rest_state((0.0, 60.0, 450.0), (np.pi, 0.0, 0.0))
    proj = ht.Projector(model, camera)
    view = render.render_model_view(model, camera, x, background_bgr=(235, 235, 235))
    assert view.shape == (240, 320, 3)
    assert _iou(np.any(view != 235, axis=2), proj.silhouette(x)) >= 0.95
    side = render.render_model_view(model, camera, x, view_rotation=(0.0, np.pi / 2, 0.0))
    assert np.any(side != 235, axis=2).sum() < 0.6 * proj.silhouette(x).sum()  # seen edge-on

    es = proj.edge_samples(x[None])
    pts, vis = es["points_px"][0], es["visible"][0]
    blank = np.zeros((240, 320, 3), np.uint8)
    out = render.draw_edge_samples(blank, pts, vis)
    assert not blank.any()  # drawn on a copy
    assert vis.any() and (~vis).any()
    for p, v in zip(pts, vis):
        u, w = int(round(p[0])), int(round(p[1]))
        if v:
            assert tuple(out[w, u]) == (0, 255, 0)
        elif np.linalg.norm(pts[vis] - p, axis=1).min() > 4:
            assert tuple(out[w, u]) == (0, 0, 255)
    with pytest.raises(ValueError, match="visible"):
        render.draw_edge_samples(blank, pts, vis[:-1])


def test_background_is_cluttered_with_a_little_skin():
    bg = render.make_background(320, 240, np.random.default_rng(5))
    assert bg.shape == (240, 320, 3) and bg.dtype == np.uint8
    edges = cv2.Canny(cv2.cvtColor(bg, cv2.COLOR_BGR2GRAY), 50, 150)
    assert edges.mean() / 255 > 0.02  # clutter: many edges
    ycc = cv2.cvtColor(bg, cv2.COLOR_BGR2YCrCb)
    skin = (ycc[..., 1] >= 133) & (ycc[..., 1] <= 173) & (ycc[..., 2] >= 77) & (ycc[..., 2] <= 127)
    assert 0.005 < skin.mean() < 0.25
    np.testing.assert_array_equal(bg, render.make_background(320, 240, np.random.default_rng(5)))


def _cli(argv):
    try:
        from handtrack.cli import main
    except ImportError:
        from handtrack.cli_synth import main
    return main(argv)


def test_cli_writes_sequences(tmp_path, capsys):
    out = tmp_path / "seqs"
    argv = ["synth", str(out), "--frames", "3", "--size", "160x120", "--seed", "1"]
    assert _cli(argv + ["--sequence", "fist", "paper", "--fingers", "synthetic"]) == 0
    for name in ("fist", "paper"):
        assert len(list((out / name / "frames").glob("frame_*.png"))) == 3
        cam = json.loads((out / name / "camera.json").read_text())
        assert (cam["width"], cam["height"]) == (160, 120)
        assert (out / name / "init.json").is_file() and (out / name / "gt.json").is_file()
    assert not (out / "palm_rotation").exists()
    assert "wrote" in capsys.readouterr().out
    # A shorter run into the same folder leaves no stale frames behind.
    assert _cli(argv[:3] + ["2"] + argv[4:] + ["--sequence", "fist", "--fingers", "synthetic"]) == 0
    assert len(list((out / "fist" / "frames").glob("frame_*.png"))) == 2
    assert len(json.loads((out / "fist" / "gt.json").read_text())["frames"]) == 2


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--size", "320by240"], "WIDTHxHEIGHT"),
        (["--sequence", "nope"], "invalid choice"),
        (["--frames", "0"], "at least 1"),
    ],
)
def test_cli_bad_arguments_exit_2(tmp_path, capsys, extra, message):
    with pytest.raises(SystemExit) as e:
        _cli(["synth", str(tmp_path / "o")] + extra)
    assert e.value.code == 2
    assert message in capsys.readouterr().err


def test_cli_user_error_is_one_line_exit_2(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert _cli(["synth", str(f), "--frames", "2", "--fingers", "synthetic"]) == 2
    err = capsys.readouterr().err
    assert "not a directory" in err and "Traceback" not in err
    missing = tmp_path / "missing"
    assert _cli(["synth", str(tmp_path / "o"), "--data-dir", str(missing)]) == 2
    assert "--data-dir" in capsys.readouterr().err
