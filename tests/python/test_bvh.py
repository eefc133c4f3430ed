"""BVH export: read back with the PyPI ``bvh`` parser; FK of the file reproduces the model."""

import bvh
import numpy as np
import pytest
from handtrack import DOF_LOWER, DOF_UPPER, KEYPOINT_NAMES, HandModel, HandShape
from handtrack.bvh import (
    JOINT_NAMES,
    BvhWriter,
    bvh_channels,
    euler_zxy,
    from_euler_zxy,
    write_bvh,
)
from scipy.spatial.transform import Rotation


def random_states(n, rng):
    x = np.zeros((n, 26))
    x[:, 0:3] = Rotation.random(n, random_state=rng.integers(1 << 31)).as_rotvec()
    x[:, 3:6] = rng.uniform([-80, -60, 300], [80, 60, 600], size=(n, 3))
    x[:, 6:] = rng.uniform(DOF_LOWER[6:], DOF_UPPER[6:], size=(n, 20))
    return x


def bvh_forward_kinematics(doc: bvh.Bvh) -> np.ndarray:
    """Joint positions (N, 21, 3) in MediaPipe order from a parsed BVH, by composing
    OFFSETs and Z-X-Y channel rotations (scipy's intrinsic "ZXY", independent of the module)."""
    n = doc.nframes
    out = np.zeros((n, 21, 3))
    names = doc.get_joints_names()
    for f in range(n):
        glob = {}
        for name in names:
            chans = doc.joint_channels(name)
            vals = doc.frame_joint_channels(f, name, chans)
            rot = dict(zip(chans, vals))
            r = Rotation.from_euler(
                "ZXY", [rot["Zrotation"], rot["Xrotation"], rot["Yrotation"]], degrees=True
            ).as_matrix()
            offset = np.array(doc.joint_offset(name), dtype=float)
            parent = doc.joint_parent(name)
            if parent is None:
                p = offset + np.array([rot["Xposition"], rot["Yposition"], rot["Zposition"]])
                R = r
            else:
                pp, pr = glob[parent.name]
                p = pp + pr @ offset
                R = pr @ r
            glob[name] = (p, R)
            k = 0 if name == "Hand" else KEYPOINT_NAMES.index(name)
            out[f, k] = p
            end = doc.get_joint(name).children
            for child in end:
                if child.value and child.value[0] == "End" and child.value[1] == "Site":
                    tip_offset = np.array([float(v) for v in child["OFFSET"]])
                    out[f, k + 1] = p + R @ tip_offset
    return out


@pytest.fixture(scope="module")
def model():
    shape = HandShape(175.0)
    shape.length_mm = np.asarray(shape.length_mm) * np.linspace(0.9, 1.1, 15).reshape(5, 3)
    return HandModel(shape)


def test_hierarchy_channels_and_frame_count(tmp_path, model):
    x = random_states(7, np.random.default_rng(1))
    path = tmp_path / "out.bvh"
    write_bvh(path, model, x, 1 / 25)
    doc = bvh.Bvh(path.read_text())
    assert doc.get_joints_names() == ["Hand", *JOINT_NAMES]
    assert JOINT_NAMES[0] == "THUMB_CMC" and JOINT_NAMES[3] == "INDEX_FINGER_MCP"
    assert doc.nframes == 7
    assert doc.frame_time == pytest.approx(0.04)
    assert doc.joint_channels("Hand") == [
        "Xposition",
        "Yposition",
        "Zposition",
        "Zrotation",
        "Xrotation",
        "Yrotation",
    ]
    for name in JOINT_NAMES:
        assert doc.joint_channels(name) == ["Zrotation", "Xrotation", "Yrotation"]
    # Parents follow the digit chains; offsets are the model's bone vectors (mm).
    assert doc.joint_parent("THUMB_MCP").name == "THUMB_CMC"
    assert doc.joint_parent("PINKY_MCP").name == "Hand"
    sh = model.shape
    np.testing.assert_allclose(doc.joint_offset("RING_FINGER_MCP"), sh.base_mm[3], atol=1e-6)
    np.testing.assert_allclose(
        doc.joint_offset("MIDDLE_FINGER_DIP"), [0, sh.length_mm[2, 1], 0], atol=1e-6
    )
    assert len(doc.frames[0]) == 6 + 3 * 15


def test_forward_kinematics_of_bvh_reproduces_model_keypoints(tmp_path, model):
    rng = np.random.default_rng(2)
    x = random_states(12, rng)
    x[0, 0:3] = Rotation.from_euler("ZXY", [30, 90, 0], degrees=True).as_rotvec()  # gimbal lock
    path = tmp_path / "fk.bvh"
    write_bvh(path, model, x, 1 / 30)
    kp_bvh = bvh_forward_kinematics(bvh.Bvh(path.read_text()))
    kp = model.keypoints(x)
    assert np.abs(kp_bvh - kp).max() < 1e-3  # mm, after %.6f formatting


def test_finger_base_channels_are_abduction_and_flexion(model):
    x = random_states(3, np.random.default_rng(3))
    ch = bvh_channels(x)
    # index (digit 1): Z = -abd, X = flex, Y = 0; ring (digit 3): Z = +abd.
    np.testing.assert_allclose(ch[:, 6 + 9 * 1], -np.degrees(x[:, 11]))
    np.testing.assert_allclose(ch[:, 6 + 9 * 1 + 1], np.degrees(x[:, 10]))
    np.testing.assert_allclose(ch[:, 6 + 9 * 3], np.degrees(x[:, 19]))
    np.testing.assert_allclose(ch[:, 6 + 9 * 1 + 2], 0.0)
    # PIP of the middle finger: X only.
    np.testing.assert_allclose(ch[:, 6 + 9 * 2 + 3 : 6 + 9 * 2 + 6].T[[0, 2]], 0.0)
    np.testing.assert_allclose(ch[:, 6 + 9 * 2 + 4], np.degrees(x[:, 16]))
    np.testing.assert_allclose(ch[:, 0:3], x[:, 3:6])


def test_euler_zxy_round_trip_and_matches_scipy():
    rng = np.random.default_rng(4)
    R = Rotation.random(200, random_state=5).as_matrix()
    a = euler_zxy(R)
    np.testing.assert_allclose(from_euler_zxy(a), R, atol=1e-12)
    ref = Rotation.from_matrix(R).as_euler("ZXY")
    np.testing.assert_allclose(from_euler_zxy(ref), R, atol=1e-12)
    for x_deg in (90.0, -90.0):
        Rl = Rotation.from_euler("ZXY", [rng.uniform(-90, 90), x_deg, 20], degrees=True)
        np.testing.assert_allclose(
            from_euler_zxy(euler_zxy(Rl.as_matrix())), Rl.as_matrix(), atol=1e-9
        )


def test_streaming_writer_frame_count_is_right_when_not_closed(tmp_path, model):
    x = random_states(5, np.random.default_rng(6))
    path = tmp_path / "stream.bvh"
    w = BvhWriter(path, model, 1 / 30)
    for i in range(3):
        w.write_frame(x[i])
    doc = bvh.Bvh(path.read_text())  # still open: flushed, count patched
    assert doc.nframes == 3 and len(doc.frames) == 3
    w.write_frames(x[3:])
    w.close()
    w.close()
    doc = bvh.Bvh(path.read_text())
    assert doc.nframes == 5 and len(doc.frames) == 5
    np.testing.assert_allclose(bvh_forward_kinematics(doc), model.keypoints(x), atol=1e-3)


def test_errors(tmp_path, model):
    with pytest.raises(ValueError, match="cannot write BVH"):
        BvhWriter(tmp_path / "missing" / "x.bvh", model, 1 / 30)
    with pytest.raises(ValueError, match="frame_time_s"):
        BvhWriter(tmp_path / "x.bvh", model, 0.0)
    w = BvhWriter(tmp_path / "y.bvh", model, 1 / 30)
    with pytest.raises(ValueError, match=r"states: expected shape \(N, 26\)"):
        w.write_frame(np.zeros(25))
    bad = random_states(1, np.random.default_rng(0))
    bad[0, 7] = np.nan
    with pytest.raises(ValueError, match="finite"):
        w.write_frames(bad)
    w.close()
    with pytest.raises(ValueError, match="closed"):
        w.write_frames(bad)
