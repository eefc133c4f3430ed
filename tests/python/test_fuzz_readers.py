"""The readers of user files (camera.json, init.json, config, glove data) under
random and near-valid bytes: each returns a valid value or raises ValueError.

The cases come from fuzz/fuzz_readers.py's ``check`` (the atheris target), here
driven by hypothesis; HANDTRACK_FUZZ_EXAMPLES sets the number of cases (the CI
default is small). The regression tests below are inputs that atheris found
escaping as other exceptions (a traceback on the command line) before the fix.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest
from handtrack import glove
from handtrack.config import TrackerConfig
from handtrack.io import read_init
from handtrack.model import Camera
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "fuzz"))
import fuzz_readers  # noqa: E402

EXAMPLES = int(os.environ.get("HANDTRACK_FUZZ_EXAMPLES", "25"))


@settings(
    max_examples=4 * EXAMPLES,
    deadline=None,
    database=None,
    suppress_health_check=list(HealthCheck),
)
@given(st.binary(max_size=600))
@example(b"\x01\x01\x00\x01\x00\x01")  # a well-formed init.json: its handedness is a string
def test_readers_return_or_raise_value_error(data):
    fuzz_readers.check(data)


def test_check_is_strict():
    """check() must let a non-ValueError through, or the fuzzing proves nothing."""
    orig = fuzz_readers.Camera.from_json
    try:
        fuzz_readers.Camera.from_json = classmethod(lambda cls, p: {}["boom"])
        with pytest.raises(KeyError):
            fuzz_readers.check(bytes([0, 1]))  # target 0: camera.json
    finally:
        fuzz_readers.Camera.from_json = orig


# ------------------------------------------------------- found by atheris


def test_damaged_mat_and_npy_files(tmp_path):
    mat = tmp_path / "X_Manipulation_bySubject.mat"
    for blob in (b"\xfb\xfb", b"MATLAB 5.0 MAT-file" + bytes(range(200)), b""):
        mat.write_bytes(blob)
        with pytest.raises(ValueError, match="X_Manipulation_bySubject.mat"):
            glove.load_west_hogan(mat)
    npy = tmp_path / "angles.npy"
    np.save(npy, np.zeros((3, 20)))
    blob = npy.read_bytes()
    for bad in (blob[:20], blob[:-8], b"\x93NUMPY" + b"\x01" * 50):
        npy.write_bytes(bad)
        with pytest.raises(ValueError, match="angles.npy"):
            glove.load_angles(npy)
    np.save(npy, np.zeros((3, 20), np.complex64))
    with pytest.raises(ValueError, match="real numbers"):
        glove.load_angles(npy)


def test_non_utf8_glove_text(tmp_path):
    p = tmp_path / "libras.csv"
    p.write_bytes(b"S01,\xff\xfe\r")
    with pytest.raises(ValueError, match="libras.csv: not a UTF-8"):
        glove.load_libras(p)
    header = ",".join(f"S{i:02d}" for i in range(1, 23)) + ",OUTPUT"
    p.write_text(header + "\r" + ",".join(["x"] * 22) + ",A\r")
    with pytest.raises(ValueError, match="libras.csv: non-numeric"):
        glove.load_libras(p)


@pytest.mark.parametrize(
    "change, needle",
    [
        ({"width": 1e400}, "width"),  # json reads 1e400 as inf
        ({"width": 2**70}, "width"),
        ({"height": 1e30}, "height"),
        ({"fx": 10**400}, "fx"),
        ({"dist": {"k1": 0}}, "dist"),
        ({"dist": [[0], [0, 0]]}, "dist"),
    ],
)
def test_camera_values_out_of_range(tmp_path, change, needle):
    p = tmp_path / "camera.json"
    doc = {"width": 160, "height": 120, "fx": 100, "fy": 100, "cx": 80, "cy": 60, **change}
    p.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=needle):
        Camera.from_json(p)


def test_init_keypoint_names_not_a_list(tmp_path):
    p = tmp_path / "init.json"
    for names in (7, "WRIST", None, {"a": 1}):
        p.write_text(json.dumps({"format": "handtrack-init/1", "keypoint_names": names}))
        with pytest.raises(ValueError, match="keypoint_names"):
            read_init(p)


@pytest.mark.parametrize(
    "cfg, needle",
    [
        ({"glove_data": 5}, "glove_data"),
        ({"two_stage": "no"}, "two_stage"),
        ({"velocity_damping": "x"}, "velocity_damping"),
        ({"lost_quality": None}, "lost_quality"),
        ({"threads": 10**9}, "threads"),
        ({"likelihood": {"sigma_e_px": "wide"}}, "sigma_e_px"),
    ],
)
def test_config_wrong_types_are_value_errors(tmp_path, cfg, needle):
    p = tmp_path / "cfg.json"
    p.write_text(json.dumps(cfg))
    with pytest.raises(ValueError, match=needle):
        TrackerConfig.from_file(p)
