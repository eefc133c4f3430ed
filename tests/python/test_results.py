"""result.json streaming (valid after every frame, and after kill -9), frame records, angles.csv."""

import csv
import json
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from handtrack import DOF_NAMES, KEYPOINT_NAMES, Camera, HandModel, HandShape, rest_state
from handtrack.io import RESULT_FORMAT
from handtrack.results import (
    AnglesCsvWriter,
    ResultWriter,
    csv_state_columns,
    frame_record,
    read_result,
    result_arrays,
)

CAMERA = Camera(320, 240, 300.0, 300.0, 159.5, 119.5)
MODEL = HandModel(HandShape(180.0))


def state_for(i: int) -> np.ndarray:
    """A deterministic (26,) state for frame i (rad, mm)."""
    x = rest_state((5.0 * np.sin(i), 0.0, 420.0 + i), (0.1 * np.cos(i), 0.2, 0.05 * i))
    x[6:] = 0.3 * (1 + np.sin(0.1 * i + np.arange(20)))
    x[7::4] = 0.1 * np.sin(0.2 * i)  # abductions
    return x


def test_frame_record_fields():
    x = state_for(3)
    rec = frame_record(3, x, MODEL, CAMERA, quality=-12.5, lost=True, extra={"iterations": 7})
    kp3 = MODEL.keypoints(x)
    np.testing.assert_allclose(rec["keypoints_3d_mm"], kp3, atol=1e-4)
    np.testing.assert_allclose(rec["keypoints_2d_px"], CAMERA.project(kp3), atol=1e-4)
    assert rec["keypoints_3d_mm"].shape == (21, 3) and rec["keypoints_2d_px"].shape == (21, 2)
    np.testing.assert_array_equal(rec["state"], x)
    np.testing.assert_array_equal(rec["rotvec_rad"], x[0:3])
    np.testing.assert_array_equal(rec["translation_mm"], x[3:6])
    ja = rec["joint_angles_deg"]
    assert list(ja) == DOF_NAMES[6:]
    assert ja["index_mcp_flex"] == pytest.approx(np.degrees(x[10]))
    assert ja["pinky_dip_flex"] == pytest.approx(np.degrees(x[25]))
    assert rec["quality"] == -12.5 and rec["lost"] is True and rec["iterations"] == 7
    assert rec["index"] == 3
    with pytest.raises(ValueError, match="may not replace standard field.*state"):
        frame_record(0, x, MODEL, CAMERA, extra={"state": 1})
    with pytest.raises(ValueError, match=r"state: expected shape \(26,\)"):
        frame_record(0, x[:20], MODEL, CAMERA)


def test_file_is_valid_json_after_every_frame(tmp_path):
    path = tmp_path / "result.json"
    meta = {"method": "mcnm", "camera": CAMERA.to_dict(), "seed": 3}
    w = ResultWriter(path, KEYPOINT_NAMES, meta)
    doc = json.loads(path.read_text())
    assert doc["frames"] == [] and doc["format"] == RESULT_FORMAT and doc["method"] == "mcnm"
    assert "complete" not in doc
    for i in range(6):
        w.write_frame(frame_record(i, state_for(i), MODEL, CAMERA, quality=float(i)))
        doc = read_result(path)  # parses and validates while the writer is open
        assert [f["index"] for f in doc["frames"]] == list(range(i + 1))
        assert doc["camera"] == CAMERA.to_dict() and "complete" not in doc
    w.close({"frames_read": 6, "truncated": False})
    w.close()
    doc = read_result(path)
    assert doc["complete"] is True and doc["frames_read"] == 6 and len(doc["frames"]) == 6
    arr = result_arrays(doc)
    states = np.array([state_for(i) for i in range(6)])
    np.testing.assert_array_equal(arr["state"], states)  # full precision survives JSON
    np.testing.assert_allclose(arr["keypoints_3d_mm"], MODEL.keypoints(states), atol=1e-4)
    assert arr["index"].tolist() == list(range(6)) and not arr["lost"].any()


def test_non_finite_values_become_null_and_stay_readable(tmp_path):
    path = tmp_path / "r.json"
    with ResultWriter(path) as w:
        rec = frame_record(0, state_for(0), MODEL, CAMERA, quality=float("nan"))
        w.write_frame(rec)
        w.write_frame({"index": 1, "keypoints_3d_mm": None, "keypoints_2d_px": None, "lost": True})
    text = path.read_text()
    assert "NaN" not in text
    doc = read_result(path)
    assert doc["frames"][0]["quality"] is None and doc["complete"] is True
    arr = result_arrays(doc)
    assert np.isnan(arr["keypoints_2d_px"][1]).all() and np.isnan(arr["state"][1]).all()
    assert arr["lost"].tolist() == [False, True]


def test_errors(tmp_path):
    with pytest.raises(ValueError, match="cannot write result file"):
        ResultWriter(tmp_path / "no" / "such" / "dir.json")
    (tmp_path / "adir").mkdir()
    with pytest.raises(ValueError, match="cannot write result file"):
        ResultWriter(tmp_path / "adir")
    with pytest.raises(ValueError, match="written by ResultWriter"):
        ResultWriter(tmp_path / "r.json", meta={"frames": []})
    w = ResultWriter(tmp_path / "r.json", meta={"method": "mcnm"})
    with pytest.raises(ValueError, match="missing field.*keypoints_2d_px"):
        w.write_frame({"index": 0, "keypoints_3d_mm": None})
    with pytest.raises(ValueError, match=r"field\(s\) method already in the file"):
        w.close({"method": "x"})
    w.close()
    with pytest.raises(ValueError, match="closed"):
        w.write_frame({})


def test_read_result_validation(tmp_path):
    good = {"format": RESULT_FORMAT, "keypoint_names": KEYPOINT_NAMES, "frames": []}
    read_result(good)
    cases = [
        ({**good, "format": "other/1"}, "format must be"),
        ({**good, "keypoint_names": KEYPOINT_NAMES[::-1]}, "keypoint_names"),
        ({**good, "frames": {}}, "'frames' must be a list"),
        ({**good, "frames": [{"index": -1}]}, "index must be a non-negative integer"),
        ({**good, "frames": [{"index": 0, "keypoints_3d_mm": [[0, 0, 1]] * 20}]}, "missing"),
        (
            {
                **good,
                "frames": [
                    {"index": 0, "keypoints_3d_mm": [[0, 0, 1]] * 20, "keypoints_2d_px": None}
                ],
            },
            r"frames\[0\]\.keypoints_3d_mm: expected shape \(21, 3\)",
        ),
    ]
    for doc, msg in cases:
        with pytest.raises(ValueError, match=msg):
            read_result(doc)
    (tmp_path / "bad.json").write_text('{"format": ')
    with pytest.raises(ValueError, match="not valid JSON"):
        read_result(tmp_path / "bad.json")


KILL_SCRIPT = textwrap.dedent(
    """
    import sys
    import numpy as np
    from handtrack import Camera, HandModel, HandShape, rest_state
    from handtrack.results import ResultWriter, frame_record

    sys.path.insert(0, {test_dir!r})
    from test_results import CAMERA, MODEL, state_for

    w = ResultWriter(sys.argv[1], meta={{"method": "mcnm"}}, fsync_every=5)
    i = 0
    while True:
        w.write_frame(frame_record(i, state_for(i), MODEL, CAMERA, quality=-float(i)))
        print(i, flush=True)
        i += 1
    """
)


@pytest.mark.parametrize("kill_after", [3, 40])
def test_kill_minus_nine_leaves_a_valid_prefix(tmp_path, kill_after):
    script = tmp_path / "writer.py"
    script.write_text(KILL_SCRIPT.format(test_dir=str(Path(__file__).parent)))
    path = tmp_path / "result.json"
    proc = subprocess.Popen(
        [sys.executable, str(script), str(path)], stdout=subprocess.PIPE, text=True
    )
    try:
        written = -1
        deadline = time.monotonic() + 60
        while written < kill_after and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            written = int(line)
        proc.send_signal(signal.SIGKILL)  # mid-loop: the writer never gets to close()
    finally:
        proc.wait(timeout=30)
        proc.stdout.close()
    assert proc.returncode == -signal.SIGKILL
    assert written >= kill_after, "the writer did not get going"
    doc = read_result(path)  # parses
    assert "complete" not in doc and doc["method"] == "mcnm"
    frames = doc["frames"]
    assert len(frames) >= written + 1  # every frame reported as finished is there
    for i, fr in enumerate(frames):  # a prefix, each frame complete and right
        expected = frame_record(i, state_for(i), MODEL, CAMERA, quality=-float(i))
        assert fr["index"] == i and fr["quality"] == -float(i)
        np.testing.assert_array_equal(fr["state"], expected["state"])
        np.testing.assert_allclose(fr["keypoints_3d_mm"], expected["keypoints_3d_mm"])
        np.testing.assert_allclose(fr["keypoints_2d_px"], expected["keypoints_2d_px"])
        assert fr["joint_angles_deg"] == expected["joint_angles_deg"]


def test_angles_csv(tmp_path):
    path = tmp_path / "angles.csv"
    cols = csv_state_columns()
    assert cols[:6] == DOF_NAMES[:6] and "index_mcp_flex_deg" in cols and len(cols) == 26
    w = AnglesCsvWriter(path, fps=20.0)
    for i in range(3):
        w.write_row(i, state_for(i), quality=-1.5 * i, lost=(i == 2))
        rows = list(csv.reader(path.read_text().splitlines()))  # streamed: readable while open
        assert len(rows) == i + 2
    w.write_row(3, state_for(3), quality=None)
    w.close()
    rows = list(csv.DictReader(path.read_text().splitlines()))
    assert list(rows[0]) == ["index", "time_s", "quality", "lost", *cols]
    assert [r["index"] for r in rows] == ["0", "1", "2", "3"]
    assert float(rows[2]["time_s"]) == pytest.approx(0.1)
    assert rows[2]["lost"] == "1" and rows[1]["lost"] == "0"
    assert float(rows[1]["quality"]) == -1.5 and rows[3]["quality"] == ""
    x = state_for(2)
    assert float(rows[2]["index_mcp_flex_deg"]) == pytest.approx(np.degrees(x[10]), abs=1e-6)
    assert float(rows[2]["global_tz_mm"]) == pytest.approx(x[5], abs=1e-6)
    assert float(rows[2]["global_rx_rad"]) == pytest.approx(x[0], abs=1e-6)
    with pytest.raises(ValueError, match="cannot write angles CSV"):
        AnglesCsvWriter(tmp_path / "no" / "a.csv", fps=30)
    with pytest.raises(ValueError, match="fps"):
        AnglesCsvWriter(tmp_path / "b.csv", fps=0)
