"""Left hands: tracked as the right hand of the flipped frames, reported mirrored back."""

import json

import bvh
import cv2
import numpy as np
import pytest
from handtrack import HandModel, HandShape, mirror
from handtrack.bvh import bvh_channels, write_bvh
from handtrack.config import TrackerConfig
from handtrack.io import read_init
from handtrack.model import Camera
from handtrack.pipeline import initial_fit, track
from handtrack.results import frame_record, read_result
from handtrack.synth import make_sequence
from handtrack.video import overlay_panel
from scipy.spatial.transform import Rotation
from test_bvh import bvh_forward_kinematics, random_states
from test_tracker import FAST

M = np.diag([-1.0, 1.0, 1.0])


@pytest.fixture(scope="module")
def model():
    return HandModel(HandShape(180.0))


def test_mirror_state_is_the_conjugate_pose_and_its_own_inverse():
    x = random_states(50, np.random.default_rng(0))
    y = mirror.mirror_state(x)
    np.testing.assert_array_equal(mirror.mirror_state(y), x)
    R, Ry = Rotation.from_rotvec(x[:, 0:3]).as_matrix(), Rotation.from_rotvec(y[:, 0:3]).as_matrix()
    np.testing.assert_allclose(Ry, M @ R @ M, atol=1e-12)  # a proper rotation again
    np.testing.assert_array_equal(y[:, 3:6], x[:, 3:6] @ M)
    np.testing.assert_array_equal(y[:, 6:], x[:, 6:])


def test_left_keypoints_are_the_right_ones_mirrored(model):
    x = random_states(20, np.random.default_rng(1))
    left = mirror.keypoints(model, mirror.mirror_state(x), "left")
    np.testing.assert_array_equal(left, model.keypoints(x) @ M)
    # The left hand's frame: +x towards the little finger, +y to the middle MCP.
    kp = left[0]
    R = Rotation.from_rotvec(mirror.mirror_state(x[0])[0:3]).as_matrix()
    towards_pinky = kp[17] - kp[5]  # index MCP -> pinky MCP
    assert towards_pinky @ R[:, 0] > 0.8 * np.linalg.norm(towards_pinky)
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_mirrored_camera_sees_the_flipped_image(model):
    cam = Camera(320, 240, 300.0, 310.0, 150.25, 121.0)
    flipped = mirror.mirror_camera(cam)
    assert flipped.cx == 319 - 150.25 and flipped.cy == cam.cy
    kp = model.keypoints(random_states(5, np.random.default_rng(2)))
    np.testing.assert_allclose(
        flipped.project(mirror.mirror_points_3d(kp)),
        mirror.mirror_points_2d(cam.project(kp), cam.width),
        atol=1e-9,
    )
    img = np.arange(240 * 320, dtype=np.uint32).reshape(240, 320)
    np.testing.assert_array_equal(mirror.mirror_frame(img)[:, 319 - 17], img[:, 17])


def test_left_bvh_forward_kinematics_gives_the_left_keypoints(tmp_path, model):
    x = random_states(6, np.random.default_rng(3))
    left = mirror.mirror_state(x)
    path = tmp_path / "left.bvh"
    write_bvh(path, model, left, 1 / 30, handedness="left")
    text = path.read_text()
    assert "-0.000000" not in text
    kp_bvh = bvh_forward_kinematics(bvh.Bvh(text))
    np.testing.assert_allclose(kp_bvh, mirror.keypoints(model, left, "left"), atol=1e-3)
    # Mirroring twice is the right hand's file.
    ch = bvh_channels(left, "left")
    flip = np.ones(51)
    flip[[0, *range(3, 51, 3), *range(5, 51, 3)]] = -1
    np.testing.assert_allclose(ch * flip, bvh_channels(x), atol=1e-9)


def test_left_overlay_is_the_right_overlay_flipped(model):
    cam = Camera(160, 120, 150.0, 150.0, 79.5, 59.5)
    rng = np.random.default_rng(4)
    x = np.zeros(26)
    x[0:3] = [np.pi, 0, 0]  # palm towards the camera, fingers up
    x[3:6] = [10.0, 30.0, 450.0]
    image = rng.integers(0, 255, (120, 160, 3), dtype=np.uint8)
    right = overlay_panel(image, model, cam, x)
    left = overlay_panel(
        mirror.mirror_frame(image),
        model,
        mirror.mirror_camera(cam),
        mirror.mirror_state(x),
        handedness="left",
    )
    np.testing.assert_array_equal(left, mirror.mirror_frame(right))
    assert np.any(left[:120] != mirror.mirror_frame(image))  # the model was drawn


def test_handedness_is_checked(tmp_path, model):
    with pytest.raises(ValueError, match="handedness must be 'right' or 'left'"):
        frame_record(0, np.zeros(26), model, Camera(64, 48, 50, 50, 32, 24), handedness="up")
    with pytest.raises(ValueError, match="handedness must be 'right' or 'left'"):
        write_bvh(tmp_path / "x.bvh", model, np.zeros((1, 26)), 0.1, handedness="Left")


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    """A rendered right-hand sequence and its mirror image: the same motion by a left
    hand, frames flipped, principal point mirrored, init.json mirrored and marked left."""
    root = tmp_path_factory.mktemp("hands")
    right = root / "right"
    make_sequence("paper", right, n_frames=6, seed=7)
    left = root / "left"
    (left / "frames").mkdir(parents=True)
    for f in sorted((right / "frames").iterdir()):
        cv2.imwrite(str(left / "frames" / f.name), cv2.flip(cv2.imread(str(f)), 1))
    cam = json.loads((right / "camera.json").read_text())
    cam["cx"] = (cam["width"] - 1) - cam["cx"]
    (left / "camera.json").write_text(json.dumps(cam))
    init = json.loads((right / "init.json").read_text())
    init["handedness"] = "left"
    if "keypoints_3d_mm" in init:
        init["keypoints_3d_mm"] = [[-p[0], p[1], p[2]] for p in init["keypoints_3d_mm"]]
    if "keypoints_2d_px" in init:
        init["keypoints_2d_px"] = [[cam["width"] - 1 - p[0], p[1]] for p in init["keypoints_2d_px"]]
    (left / "init.json").write_text(json.dumps(init))
    return right, left


def test_read_init_returns_the_handedness(pair):
    right, left = pair
    assert read_init(right / "init.json")["handedness"] == "right"
    init = read_init(left / "init.json")
    assert init["handedness"] == "left"
    camera = Camera.from_json(left / "camera.json")
    with pytest.raises(ValueError, match="left hand's"):
        initial_fit(init, camera)  # a right-hand fit to a left hand would be garbage
    fit = initial_fit(mirror.mirror_init(init, camera), mirror.mirror_camera(camera))
    expected = initial_fit(read_init(right / "init.json"), Camera.from_json(right / "camera.json"))
    np.testing.assert_array_equal(fit.state, expected.state)


def test_a_left_hand_tracks_as_the_mirrored_right_hand(pair, tmp_path, feasible):
    docs = {}
    for name, seq in zip(("right", "left"), pair):
        out = tmp_path / f"{name}.json"
        track(
            seq / "frames",
            seq / "camera.json",
            seq / "init.json",
            out,
            config=TrackerConfig(**FAST, threads=1),
            seed=5,
            progress=False,
            feasible=feasible,
            bvh_path=tmp_path / f"{name}.bvh",
            csv_path=tmp_path / f"{name}.csv",
            overlay_path=tmp_path / f"{name}.avi",
        )
        docs[name] = read_result(out)
    right, left = docs["right"], docs["left"]
    assert right["handedness"] == "right" and left["handedness"] == "left"
    width = left["camera"]["width"]
    assert len(left["frames"]) == len(right["frames"]) == 6
    for fr, fl in zip(right["frames"], left["frames"]):
        np.testing.assert_array_equal(fl["state"], mirror.mirror_state(fr["state"]))
        np.testing.assert_array_equal(
            fl["keypoints_3d_mm"], mirror.mirror_points_3d(fr["keypoints_3d_mm"])
        )
        np.testing.assert_allclose(
            fl["keypoints_2d_px"],
            mirror.mirror_points_2d(fr["keypoints_2d_px"], width),
            atol=2e-4,  # two projections, each rounded to 1e-4 px
        )
        assert fl["joint_angles_deg"] == fr["joint_angles_deg"]
        assert fl["quality"] == fr["quality"] and fl["lost"] == fr["lost"]
    kp_left = bvh_forward_kinematics(bvh.Bvh((tmp_path / "left.bvh").read_text()))
    kp_right = bvh_forward_kinematics(bvh.Bvh((tmp_path / "right.bvh").read_text()))
    np.testing.assert_allclose(kp_left, kp_right @ M, atol=1e-3)
    video = cv2.VideoCapture(str(tmp_path / "left.avi"))
    assert int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == 6
    video.release()
    csv_left = np.genfromtxt(tmp_path / "left.csv", delimiter=",", names=True)
    assert csv_left["global_ry_rad"][0] == pytest.approx(left["frames"][0]["state"][1], abs=1e-6)


def test_synth_left_is_the_right_sequence_mirrored(pair, tmp_path):
    right, _ = pair
    left = tmp_path / "left"
    make_sequence("paper", left, n_frames=6, seed=7, handedness="left")
    for fr, fl in zip(sorted((right / "frames").iterdir()), sorted((left / "frames").iterdir())):
        np.testing.assert_array_equal(cv2.imread(str(fl)), cv2.flip(cv2.imread(str(fr)), 1))
    assert json.loads((left / "camera.json").read_text()) == json.loads(
        (right / "camera.json").read_text()
    )  # the principal point is the image centre
    gr, gl = (json.loads((d / "gt.json").read_text()) for d in (right, left))
    assert gl["handedness"] == "left" and gr["handedness"] == "right"
    width = json.loads((right / "camera.json").read_text())["width"]
    for fr, fl in zip(gr["frames"], gl["frames"]):
        np.testing.assert_array_equal(fl["state"], mirror.mirror_state(fr["state"]))
        np.testing.assert_array_equal(
            fl["keypoints_3d_mm"], mirror.mirror_points_3d(fr["keypoints_3d_mm"])
        )
        np.testing.assert_allclose(
            fl["keypoints_2d_px"], mirror.mirror_points_2d(fr["keypoints_2d_px"], width), atol=2e-4
        )
    init = read_init(left / "init.json")
    assert init["handedness"] == "left"
    np.testing.assert_array_equal(init["keypoints_3d_mm"], gl["frames"][0]["keypoints_3d_mm"])


def test_render_cli_draws_a_left_state_as_the_right_one_flipped(tmp_path, model, capsys):
    from handtrack.cli import main

    cam = {"width": 160, "height": 120, "fx": 150.0, "fy": 150.0, "cx": 70.25, "cy": 59.5}
    (tmp_path / "right_cam.json").write_text(json.dumps(cam))
    (tmp_path / "left_cam.json").write_text(json.dumps({**cam, "cx": 159 - cam["cx"]}))
    x = np.zeros(26)
    x[0:3] = [np.pi, 0, 0]
    x[3:6] = [10.0, 30.0, 450.0]
    x[6:] = 0.3
    image = np.random.default_rng(5).integers(0, 255, (120, 160, 3), dtype=np.uint8)
    cv2.imwrite(str(tmp_path / "right.png"), image)
    cv2.imwrite(str(tmp_path / "left.png"), cv2.flip(image, 1))
    for name, state, extra in (
        ("right", x, []),
        ("left", mirror.mirror_state(x), ["--handedness", "left"]),
    ):
        (tmp_path / f"{name}.json").write_text(json.dumps({"state": state.tolist()}))
        argv = ["render", "--camera", str(tmp_path / f"{name}_cam.json"), "--hand-length", "180"]
        argv += ["--state", str(tmp_path / f"{name}.json")]
        argv += ["--image", str(tmp_path / f"{name}.png")]
        assert main([*argv, "--out", str(tmp_path / f"{name}_out.png"), *extra]) == 0
    right, left = (cv2.imread(str(tmp_path / f"{n}_out.png")) for n in ("right", "left"))
    assert np.any(right != image)  # the model was drawn
    np.testing.assert_array_equal(left, cv2.flip(right, 1))
    # The state file may say which hand it is: then no flag is needed, and a flag
    # that contradicts it is refused rather than drawing the other hand.
    said = tmp_path / "said_left.json"
    said.write_text(json.dumps({"state": mirror.mirror_state(x).tolist(), "handedness": "left"}))
    argv = ["render", "--camera", str(tmp_path / "left_cam.json"), "--hand-length", "180"]
    argv += ["--state", str(said), "--image", str(tmp_path / "left.png")]
    assert main([*argv, "--out", str(tmp_path / "said_out.png")]) == 0
    np.testing.assert_array_equal(cv2.imread(str(tmp_path / "said_out.png")), left)
    assert main([*argv, "--out", str(tmp_path / "no.png"), "--handedness", "right"]) == 2
    assert "is a left hand's" in capsys.readouterr().err
    assert not (tmp_path / "no.png").exists()
    said.write_text(json.dumps({"state": x.tolist(), "handedness": "both"}))
    assert main([*argv, "--out", str(tmp_path / "no.png")]) == 2
    assert "handedness must be 'right' or 'left'" in capsys.readouterr().err
