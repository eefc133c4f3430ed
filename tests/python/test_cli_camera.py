"""``handtrack camera``: camera.json from a frame size and a horizontal field of view."""

import json
import math

import cv2
import numpy as np
from handtrack.cli import main
from handtrack.model import Camera


def test_focal_length_gives_the_field_of_view(tmp_path):
    out = tmp_path / "camera.json"
    assert main(["camera", "640x480", "--hfov", "90", "--out", str(out)]) == 0
    cam = Camera.from_json(out)
    assert (cam.width, cam.height, cam.cx, cam.cy) == (640, 480, 319.5, 239.5)
    assert cam.fx == cam.fy and math.isclose(cam.fx, 320.0)  # tan(45 deg) = 1
    # The left and right image edges lie on rays 2 x 45 deg apart.
    left, right = (np.linalg.solve(cam.matrix, [u, 239.5, 1.0]) for u in (-0.5, 639.5))
    angle = math.degrees(math.acos(left @ right / np.linalg.norm(left) / np.linalg.norm(right)))
    assert abs(angle - 90.0) < 1e-9


def test_size_is_read_from_a_folder_of_frames(tmp_path):
    frames = tmp_path / "frames"
    frames.mkdir()
    for i in range(2):
        cv2.imwrite(str(frames / f"f{i}.png"), np.zeros((90, 120, 3), np.uint8))
    out = tmp_path / "camera.json"
    assert main(["camera", str(frames), "--hfov", "60", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert (d["width"], d["height"]) == (120, 90)
    assert math.isclose(d["fx"], 60 / math.tan(math.radians(30)))


def test_bad_input_is_a_clear_error(tmp_path, capsys):
    out = str(tmp_path / "c.json")
    assert main(["camera", str(tmp_path / "missing.mp4"), "--hfov", "60", "--out", out]) == 2
    assert "no video, folder of frames or WIDTHxHEIGHT" in capsys.readouterr().err
    assert main(["camera", "640x480", "--hfov", "0.5", "--out", out]) == 2
    assert "--hfov" in capsys.readouterr().err
    assert main(["camera", "10x10", "--hfov", "60", "--out", out]) == 2
    assert "size" in capsys.readouterr().err
