"""Forward kinematics, camera and calibration against independent references."""

import json

import cv2
import handtrack as ht
import numpy as np
import pytest
from reference import fk_keypoints, random_states


@pytest.fixture(scope="module")
def rng():
    return np.random.default_rng(7)


def test_state_layout_names_and_limits():
    assert ht.STATE_DIM == 26 and len(ht.DOF_NAMES) == 26 and len(set(ht.DOF_NAMES)) == 26
    assert ht.KEYPOINT_NAMES[0] == "WRIST" and ht.KEYPOINT_NAMES[20] == "PINKY_TIP"
    assert np.all(ht.DOF_LOWER < ht.DOF_UPPER)


def test_forward_kinematics_matches_numpy_rederivation(rng):
    shape = ht.HandShape(172.0)
    model = ht.HandModel(shape)
    states = random_states(rng, 40)
    got = model.keypoints(states)
    assert got.shape == (40, 21, 3)
    rest = np.asarray(ht._core.THUMB_REST_ROTATION)
    for x, kp in zip(states, got):
        np.testing.assert_allclose(kp, fk_keypoints(shape, x, rest), atol=1e-9)


def test_batched_keypoints_equal_per_state_loop(rng):
    model = ht.HandModel()
    states = random_states(rng, 100)
    batched = model.keypoints(states)
    for x, kp in zip(states, batched):
        np.testing.assert_array_equal(model.keypoints(x), kp)


def test_rest_pose_geometry():
    shape = ht.HandShape(185.0)
    kp = ht.HandModel(shape).keypoints(ht.rest_state((0, 0, 400)))
    # Straight middle finger: wrist to tip equals the hand length, along +y.
    np.testing.assert_allclose(kp[12] - kp[0], [0, 185.0, 0], atol=1e-9)
    assert shape.hand_length_mm == pytest.approx(185.0)
    # Flexion bends towards the palm (+z of the hand frame).
    x = ht.rest_state((0, 0, 400))
    x[ht.DOF_NAMES.index("index_mcp_flex")] = np.pi / 2
    kp2 = ht.HandModel(shape).keypoints(x)
    assert kp2[8, 2] - kp2[5, 2] > 50
    # Abduction of the index is radial (+x), of the pinky ulnar (-x).
    y = ht.rest_state((0, 0, 400))
    y[ht.DOF_NAMES.index("index_mcp_abd")] = 0.3
    y[ht.DOF_NAMES.index("pinky_mcp_abd")] = 0.3
    kp3 = ht.HandModel(shape).keypoints(y)
    assert kp3[8, 0] > kp[8, 0] + 10 and kp3[20, 0] < kp[20, 0] - 10


def test_projection_matches_cv2_project_points(rng):
    cam = ht.Camera(640, 480, 612.5, 608.25, 321.7, 238.2)
    pts = rng.uniform([-200, -200, 100], [200, 200, 2000], size=(500, 3))
    ours = cam.project(pts)
    ref, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), cam.matrix, None)
    np.testing.assert_allclose(ours, ref.reshape(-1, 2), atol=1e-6)
    assert cam.project(pts.reshape(50, 10, 3)).shape == (50, 10, 2)


def test_calibration_round_trip_100_random_states(rng):
    states = random_states(rng, 100)
    shape = ht.HandShape(190.0)
    model = ht.HandModel(shape)
    errors = []
    for x in states:
        kp = model.keypoints(x)
        fit = ht.fit_to_keypoints(kp)
        errors.append(np.linalg.norm(fit.model.keypoints(fit.state) - kp, axis=1).mean())
        assert np.all(fit.state[6:] >= ht.DOF_LOWER[6:] - 1e-9)
        assert np.all(fit.state[6:] <= ht.DOF_UPPER[6:] + 1e-9)
    assert np.mean(errors) < 1.0, np.mean(errors)


def test_calibration_with_fixed_shape_recovers_pose(rng):
    model = ht.HandModel()
    x = random_states(rng, 1)[0]
    kp = model.keypoints(x)
    fit = ht.fit_to_keypoints(kp, fit_shape=False)
    assert fit.mean_error_mm < 1.0


def _interhand_right_hands(data):
    """Yield (name, 21x3 camera-frame mm in MediaPipe order) for the InterHand samples."""
    d = data / "mmpose_hand_samples" / "interhand2.6m"
    joints = json.loads((d / "test_interhand2.6m_joint_3d.json").read_text())
    cams = json.loads((d / "test_interhand2.6m_camera.json").read_text())
    info = json.loads((d / "test_interhand2.6m_data.json").read_text())
    for img in info["images"]:
        cap, cam_id, frame = str(img["capture"]), str(img["camera"]), str(img["frame_idx"])
        j = joints[cap][frame]
        world = np.asarray(j["world_coord"], dtype=float)[:21]
        valid = np.asarray(j["joint_valid"]).ravel()[:21]
        if not np.all(valid > 0):
            continue
        R = np.asarray(cams[cap]["camrot"][cam_id], dtype=float)
        c = np.asarray(cams[cap]["campos"][cam_id], dtype=float)
        cam_pts = (R @ (world - c).T).T
        # InterHand order per finger is tip..base, wrist last; MediaPipe is wrist first, base..tip.
        order = [20] + [f * 4 + (3 - k) for f in range(5) for k in range(4)]
        yield img["file_name"], cam_pts[order]


def test_calibration_fits_real_interhand_keypoints(shared_data):
    residuals = []
    for name, kp in _interhand_right_hands(shared_data):
        fit = ht.fit_to_keypoints(kp)
        residuals.append(fit.mean_error_mm)
        print(f"{name}: mean residual {fit.mean_error_mm:.2f} mm, max {fit.residual_mm.max():.2f}")
    assert residuals, "no fully valid right hand in the InterHand samples"
    # The model's fingers are planar chains; real ones are not quite. A few mm at most.
    assert np.mean(residuals) < 4.0, residuals


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.zeros((21, 2)), "shape"),
        (np.full((21, 3), np.nan), "finite"),
        (np.zeros((20, 3)), "shape"),
    ],
)
def test_calibration_bad_input(bad, match):
    with pytest.raises(ValueError, match=match):
        ht.fit_to_keypoints(bad)


def test_model_bad_input():
    model = ht.HandModel()
    with pytest.raises(ValueError, match="states"):
        model.keypoints(np.zeros((3, 25)))
    x = ht.rest_state()
    x[7] = np.nan
    with pytest.raises(ValueError, match="finite"):
        model.keypoints(x)
    x = ht.rest_state()
    x[5] = -10
    with pytest.raises(ValueError, match="front of the camera"):
        model.keypoints(x)
    with pytest.raises(ValueError, match="states"):
        model.keypoints(np.array(["a"] * 26))
    with pytest.raises(ValueError, match="hand_length_mm"):
        ht.HandShape(20.0)
    with pytest.raises(ValueError, match="hand_length_mm"):
        ht.HandShape(float("nan"))
    shape = ht.HandShape()
    lengths = shape.length_mm.copy()
    lengths[1, 1] = -3
    shape.length_mm = lengths
    with pytest.raises(ValueError, match="length_mm"):
        ht.HandModel(shape)


@pytest.mark.parametrize(
    "text, match",
    [
        ("{", "not valid JSON"),
        ('{"width": 320}', "missing"),
        ('{"width": 320, "height": 240, "fx": -1, "fy": 300, "cx": 160, "cy": 120}', "fx"),
        ('{"width": 32.5, "height": 240, "fx": 1, "fy": 300, "cx": 160, "cy": 120}', "width"),
        ('{"width": 320, "height": 240, "fx": "a", "fy": 300, "cx": 160, "cy": 120}', "fx"),
        (
            '{"width": 320, "height": 240, "fx": 300, "fy": 300, "cx": 160, "cy": 120,'
            ' "dist": [0.1, 0, 0, 0, 0]}',
            "distortion",
        ),
        ("[1, 2]", "JSON object"),
    ],
)
def test_camera_json_errors(tmp_path, text, match):
    p = tmp_path / "camera.json"
    p.write_text(text)
    with pytest.raises(ValueError, match=match):
        ht.Camera.from_json(p)


def test_camera_json_round_trip(tmp_path):
    p = tmp_path / "camera.json"
    p.write_text(
        json.dumps(
            {
                "width": 320,
                "height": 240,
                "fx": 300,
                "fy": 301,
                "cx": 160,
                "cy": 120,
                "dist": [0] * 5,
            }
        )
    )
    cam = ht.Camera.from_json(p)
    assert cam.to_dict() == {
        "width": 320,
        "height": 240,
        "fx": 300,
        "fy": 301,
        "cx": 160,
        "cy": 120,
    }
    with pytest.raises(ValueError, match="no such file"):
        ht.Camera.from_json(tmp_path / "missing.json")
