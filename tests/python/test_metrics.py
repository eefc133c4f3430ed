"""Benchmark metrics against hand computations on constructed tracks; the angle plot."""

import math

import cv2
import numpy as np
import pytest
from handtrack import HandModel, HandShape, synth
from handtrack.io import RESULT_FORMAT
from handtrack.metrics import evaluate_track, plot_angles
from handtrack.model import DOF_NAMES, KEYPOINT_NAMES
from handtrack.results import ResultWriter, frame_record

WRIST, MIDDLE_MCP = 0, 9


def gt_frame(i):
    """GT frame i: 2-D keypoints with WRIST at (10, 10) and MIDDLE_MCP 100 px to its right."""
    kp2 = np.zeros((21, 2))
    kp2[:, 0] = 10 + 5 * np.arange(21)
    kp2[:, 1] = 10 + i
    kp2[WRIST] = (10, 10 + i)
    kp2[MIDDLE_MCP] = (110, 10 + i)
    kp3 = np.column_stack([kp2, np.full(21, 400.0)])
    state = np.zeros(26)
    state[5] = 400.0
    state[6:] = np.radians(np.arange(20))
    return {
        "index": i,
        "keypoints_2d_px": kp2.tolist(),
        "keypoints_3d_mm": kp3.tolist(),
        "state": state.tolist(),
    }


def doc(frames):
    return {"format": RESULT_FORMAT, "keypoint_names": KEYPOINT_NAMES, "frames": frames}


def shifted(fr, d2=(0.0, 0.0), d3=(0.0, 0.0, 0.0), dangle_deg=0.0):
    out = dict(fr)
    out["keypoints_2d_px"] = (np.asarray(fr["keypoints_2d_px"]) + d2).tolist()
    out["keypoints_3d_mm"] = (np.asarray(fr["keypoints_3d_mm"]) + d3).tolist()
    s = np.asarray(fr["state"], dtype=float).copy()
    s[6:] += np.radians(dangle_deg)
    out["state"] = s.tolist()
    return out


def test_constructed_track():
    gt = doc([gt_frame(i) for i in range(6)])
    g = gt["frames"]
    result = [
        shifted(g[0]),  # exact
        shifted(g[1], d2=(3, 4), d3=(0, 0, 10), dangle_deg=2.0),  # 5 px, 10 mm, 2 deg
        shifted(g[2], d2=(30, 0), d3=(6, 8, 0)),  # 30 px > 0.2 * 100 px: lost
        shifted(g[3], d2=(0, 20)),  # exactly 20 px: not lost (rule is ">")
        {  # frame 4: angles only as joint_angles_deg (no state), 1 deg off on one DOF
            "index": 4,
            "keypoints_2d_px": g[4]["keypoints_2d_px"],
            "keypoints_3d_mm": g[4]["keypoints_3d_mm"],
            "joint_angles_deg": {
                n: float(k) + (20.0 if k == 7 else 0.0) for k, n in enumerate(DOF_NAMES[6:])
            },
        },
        # frame 5 missing from the result
    ]
    per, s = evaluate_track(result, gt)
    np.testing.assert_array_equal(per["index"], [0, 1, 2, 3, 4])
    np.testing.assert_allclose(per["err_px"], [0, 5, 30, 20, 0], atol=1e-12)
    np.testing.assert_allclose(per["err_mm"], [0, 10, 10, 0, 0], atol=1e-12)
    np.testing.assert_allclose(per["err_angle_deg"], [0, 2, 0, 0, 1], atol=1e-9)
    np.testing.assert_allclose(per["scale_px"], 100.0)
    assert per["lost"].tolist() == [False, False, True, False, False]
    assert s["n_frames"] == 5 and s["missing_frames"] == 1
    assert s["mean_px"] == pytest.approx(55 / 5)
    assert s["mean_mm"] == pytest.approx(20 / 5)
    assert s["mean_angle_deg"] == pytest.approx(3 / 5)
    assert s["lost_frames"] == 1 and s["lost_pct"] == pytest.approx(20.0)
    assert s["first_lost"] == 2


def test_no_estimate_is_lost_and_2d_from_camera():
    gt = doc([gt_frame(i) for i in range(3)])
    g = gt["frames"]
    none = {"index": 0, "keypoints_2d_px": None, "keypoints_3d_mm": None}
    per, s = evaluate_track([none, shifted(g[1]), shifted(g[2])], gt)
    assert per["lost"].tolist() == [True, False, False] and s["first_lost"] == 0
    assert math.isnan(per["err_px"][0]) and s["mean_px"] == 0.0
    assert s["lost_frames"] == 1

    # A result frame with only 3-D keypoints is projected with the camera.
    model = HandModel(HandShape(180.0))
    camera = synth.make_camera((320, 240))
    states = synth.sequence_states("paper", 3, np.random.default_rng(1), synth.FingerSource())
    gt2 = synth.gt_document("paper", states, model, camera, "synthetic")
    frames = [frame_record(i, x, model, camera) for i, x in enumerate(states)]
    del frames[1]["keypoints_2d_px"]
    frames[1]["keypoints_2d_px"] = None
    with pytest.raises(ValueError, match="need a camera"):
        evaluate_track(frames, gt2)
    per, s = evaluate_track(frames, gt2, camera)
    assert s["mean_px"] < 1e-3 and s["mean_mm"] < 1e-3 and s["mean_angle_deg"] < 1e-9
    assert s["lost_frames"] == 0 and s["first_lost"] is None


def test_real_track_errors_match_numpy(tmp_path):
    model = HandModel(HandShape(180.0))
    camera = synth.make_camera((320, 240))
    states = synth.sequence_states("fist", 8, np.random.default_rng(2), synth.FingerSource())
    gt = synth.gt_document("fist", states, model, camera, "synthetic")
    noisy = states.copy()
    rng = np.random.default_rng(3)
    noisy[:, 6:] += rng.normal(0, 0.05, size=(8, 20))
    noisy[5:, 3] += 60.0  # the hand jumps 60 mm sideways from frame 5 on: lost
    path = tmp_path / "result.json"
    with ResultWriter(path) as w:
        for i, x in enumerate(noisy):
            w.write_frame(frame_record(i, x, model, camera))
    per, s = evaluate_track(path, gt)
    k3, g3 = model.keypoints(noisy), model.keypoints(states)
    k2, g2 = camera.project(k3), camera.project(g3)
    e2 = np.linalg.norm(k2 - g2, axis=-1).mean(axis=1)
    np.testing.assert_allclose(per["err_px"], e2, atol=1e-3)
    np.testing.assert_allclose(per["err_mm"], np.linalg.norm(k3 - g3, axis=-1).mean(1), atol=1e-3)
    np.testing.assert_allclose(
        per["err_angle_deg"], np.degrees(np.abs(noisy - states)[:, 6:]).mean(axis=1), atol=1e-9
    )
    scale = np.linalg.norm(g2[:, 0] - g2[:, 9], axis=-1)
    assert per["lost"].tolist() == (e2 > 0.2 * scale).tolist()
    assert per["lost"][5:].all() and not per["lost"][:5].any()
    assert s["first_lost"] == 5 and s["lost_frames"] == 3

    png = tmp_path / "angles.png"
    plot_angles(path, gt, png, fps=30.0, title="fist")
    img = cv2.imread(str(png))
    assert img is not None and img.shape[0] > 200 and img.shape[1] > 600
    plot_angles(path, gt, tmp_path / "two.png", dofs=["index_mcp_flex", "pinky_dip_flex"])
    assert cv2.imread(str(tmp_path / "two.png")).shape[1] < img.shape[1]
    with pytest.raises(ValueError, match="unknown global_tx_mm"):
        plot_angles(path, gt, png, dofs=["global_tx_mm"])
    with pytest.raises(ValueError, match="cannot write plot"):
        plot_angles(path, gt, tmp_path / "no" / "x.png")


def test_duplicate_index_and_bad_input():
    gt = doc([gt_frame(0)])
    with pytest.raises(ValueError, match="appears twice"):
        evaluate_track([gt_frame(0), gt_frame(0)], gt)
    with pytest.raises(ValueError, match="ground truth: .*format"):
        evaluate_track([gt_frame(0)], {"format": "x"})
