"""Fuzz target for the readers of user files: camera.json, init.json, tracker
config JSON and the glove data loaders (generic CSV/.npy, LIBRAS CSV,
GraspDB14 text, CyberGlove III CSV, West & Hogan .mat).

Contract: a reader returns a value or raises ValueError naming the problem.
Any other exception (TypeError, KeyError, IndexError, scipy's MatReadError,
...) escapes to the command line as a traceback, so it is a bug and this
target lets it propagate for atheris to report.

    pip install atheris
    python fuzz/fuzz_readers.py -atheris_runs=200000          # N iterations
    python fuzz/fuzz_readers.py -max_total_time=600 fuzz/corpus  # 10 minutes

Without atheris, ``check(data)`` is a plain function over bytes;
tests/python/test_fuzz_extension.py drives it with hypothesis in CI.
"""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
import warnings
from pathlib import Path

try:
    import atheris
except ImportError:  # check() still works; only main() needs atheris
    atheris = None


def _imports():
    import numpy as np
    from handtrack import glove
    from handtrack.config import TrackerConfig
    from handtrack.io import read_init
    from handtrack.model import KEYPOINT_NAMES, Camera

    return np, glove, TrackerConfig, read_init, KEYPOINT_NAMES, Camera


if atheris is not None and __name__ == "__main__":
    with atheris.instrument_imports(include=["handtrack"]):
        np, glove, TrackerConfig, read_init, KEYPOINT_NAMES, Camera = _imports()
else:
    np, glove, TrackerConfig, read_init, KEYPOINT_NAMES, Camera = _imports()


def _templates():
    kp = (np.arange(63, dtype=float).reshape(21, 3) + [0, 0, 400]).tolist()
    return {
        "camera": {"width": 320, "height": 240, "fx": 300.0, "fy": 300.0, "cx": 160, "cy": 120},
        "init": {
            "format": "handtrack-init/1",
            "handedness": "right",
            "keypoint_names": KEYPOINT_NAMES,
            "keypoints_3d_mm": kp,
            "keypoints_2d_px": np.zeros((21, 2)).tolist(),
            "hand_length_mm": 185,
        },
        "config": {
            "method": "mcnm",
            "finger_simplices": 30,
            "num_samples": 200,
            "likelihood": {"sigma_e_px": 2.0},
            "cues": {"canny_low": 30},
            "lost_quality": 0.5,
            "prior_rot_deg": 0.0,
        },
    }


TEMPLATES = _templates()
GLOVE_DOFS = None


class Bytes:
    """A minimal consumer over the input bytes (so check() needs no atheris)."""

    def __init__(self, data: bytes):
        self.data = data
        self.pos = 0

    def byte(self) -> int:
        if self.pos >= len(self.data):
            return 0
        self.pos += 1
        return self.data[self.pos - 1]

    def rest(self) -> bytes:
        out = self.data[self.pos :]
        self.pos = len(self.data)
        return out

    def take(self, n: int) -> bytes:
        out = self.data[self.pos : self.pos + n]
        self.pos += len(out)
        return out


def _value(b: Bytes, depth: int = 0):
    """A JSON-able value of any type, from the bytes."""
    kind = b.byte() % 12
    if kind == 0:
        return None
    if kind == 1:
        return bool(b.byte() & 1)
    if kind == 2:
        return int.from_bytes(b.take(2), "little", signed=True)
    if kind == 3:
        return [math.nan, math.inf, -math.inf, 1e308, -0.0, 1e-320, 2**63, -(2**70)][b.byte() % 8]
    if kind == 4:
        raw = b.take(8).ljust(8, b"\0")
        return float(np.frombuffer(raw, dtype="<f8")[0])
    if kind == 5:
        return b.take(b.byte() % 8).decode("utf-8", "replace")
    if kind in (6, 7) and depth < 3:
        return [_value(b, depth + 1) for _ in range(b.byte() % 25)]
    if kind == 8 and depth < 3:
        return {str(_value(b, depth + 1)): _value(b, depth + 1) for _ in range(b.byte() % 4)}
    if kind == 9:
        n, m = b.byte() % 23, b.byte() % 4
        return [[float(b.byte()) for _ in range(m)] for _ in range(n)]
    return float(b.byte()) - 100.0


def _mutated_json(kind: str, b: Bytes) -> bytes:
    doc = json.loads(json.dumps(TEMPLATES[kind]))
    for _ in range(1 + b.byte() % 3):
        keys = list(doc) + ["extra_key"]
        key = keys[b.byte() % len(keys)]
        op = b.byte() % 4
        if op == 0:
            doc.pop(key, None)
        elif op == 1 and isinstance(doc.get(key), list) and doc[key]:
            # damage one element of a nested list (a keypoint row)
            i = b.byte() % len(doc[key])
            doc[key][i] = _value(b)
        else:
            doc[key] = _value(b)
    if b.byte() % 8 == 0:
        doc = _value(b)  # not even an object
    return json.dumps(doc).encode()


def _glove_file(b: Bytes, d: Path):
    """(loader, path) for one glove format, with bytes that are random or near-valid."""
    which = b.byte() % 6
    structured = b.byte() % 2 == 0
    if which == 0:  # generic CSV
        names = list(glove.FINGER_DOF_NAMES)
        if structured:
            cols = names[: b.byte() % 21] + (["x"] if b.byte() & 1 else [])
            rows = [",".join(cols)] + [
                ",".join(str(_value(b)) for _ in cols) for _ in range(b.byte() % 4)
            ]
            data = "\n".join(rows).encode()
        else:
            data = b.rest()
        p = d / "angles.csv"
        p.write_bytes(data)
        return glove.load_angles, p
    if which == 1:  # generic .npy
        p = d / "angles.npy"
        if structured:
            dtype = [np.float64, np.float32, np.int16, np.complex64, np.bool_, object][b.byte() % 6]
            shape = tuple(b.byte() % 22 for _ in range(b.byte() % 4))
            count = int(np.prod(shape)) if shape else 1
            vals = [_value(b) for _ in range(min(count, 30))]
            try:
                arr = np.resize(np.array(vals or [0.0], dtype=object), shape).astype(dtype)
            except (TypeError, ValueError, OverflowError):
                arr = np.zeros(shape)
            np.save(p, arr, allow_pickle=True)
            if b.byte() & 1:  # truncate it
                blob = p.read_bytes()
                p.write_bytes(blob[: b.byte() * len(blob) // 256])
        else:
            p.write_bytes(b"\x93NUMPY" + b.rest() if b.byte() & 1 else b.rest())
        return glove.load_angles, p
    if which == 2:  # LIBRAS CSV: S01..S22,OUTPUT with CR line ends
        if structured:
            ncol = 23 if b.byte() & 1 else b.byte() % 30
            header = [f"S{i:02d}" for i in range(1, ncol)] + ["OUTPUT"]
            rows = [",".join(header)] + [
                ",".join(str(_value(b)) for _ in range(23 if b.byte() & 1 else b.byte() % 30))
                for _ in range(b.byte() % 4)
            ]
            data = "\r".join(rows).encode()
        else:
            data = b.rest()
        p = d / "libras.csv"
        p.write_bytes(data)
        return glove.load_libras, p
    if which == 3:  # GraspDB14: Y M D h m s switch + 23 angles, space separated
        if structured:
            rows = [
                " ".join(str(_value(b)) for _ in range(30 if b.byte() & 1 else b.byte() % 40))
                for _ in range(b.byte() % 4)
            ]
            data = "\n".join(rows).encode()
        else:
            data = b.rest()
        p = d / "s1-rad-1.txt"
        p.write_bytes(data)
        return glove.load_graspdb14, p
    if which == 4:  # CyberGlove III: 16 rows x (1 + samples)
        if structured:
            nr = 16 if b.byte() & 1 else b.byte() % 20
            nc = b.byte() % 6
            data = "\n".join(
                ",".join(str(_value(b)) for _ in range(nc)) for _ in range(nr)
            ).encode()
        else:
            data = b.rest()
        p = d / "Joint_Angle_Data_radian.csv"
        p.write_bytes(data)
        return glove.load_cyberglove3, p
    # West & Hogan .mat
    p = d / "X_Manipulation_bySubject.mat"
    if structured:
        from scipy.io import savemat

        shape = tuple(1 + b.byte() % 30 for _ in range(1 + b.byte() % 3))
        val = np.resize(np.array([float(b.byte()) for _ in range(8)] or [0.0]), shape)
        if b.byte() & 1:
            cell = np.empty((1, 1 + b.byte() % 3), dtype=object)
            for i in range(cell.shape[1]):
                cell[0, i] = val
            val = cell
        names = ["X"] if b.byte() % 4 else ["X", "Y"]
        savemat(p, {n: val for n in names})
        if b.byte() & 1:
            blob = p.read_bytes()
            p.write_bytes(blob[: b.byte() * len(blob) // 256])
    else:
        p.write_bytes(b"MATLAB 5.0 MAT-file" + b.rest() if b.byte() & 1 else b.rest())
    return glove.load_west_hogan, p


def check(data: bytes) -> None:
    """One fuzz case: raises only if a reader fails with something other than ValueError."""
    b = Bytes(data)
    target = b.byte() % 4
    with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # e.g. numpy's "input contained no data"
        d = Path(tmp)
        try:
            if target < 3:
                kind = ("camera", "init", "config")[target]
                raw = _mutated_json(kind, b) if b.byte() % 4 else b.rest()
                p = d / f"{kind}.json"
                p.write_bytes(raw)
                if kind == "camera":
                    cam = Camera.from_json(p)
                    assert 1 <= cam.width <= 16384 and cam.fx > 0
                elif kind == "init":
                    out = read_init(p)
                    assert out.pop("handedness") in ("right", "left")
                    for v in out.values():
                        assert np.all(np.isfinite(v))
                else:
                    TrackerConfig.from_file(p)
            else:
                loader, p = _glove_file(b, d)
                theta = loader(p)
                assert theta.ndim == 2 and theta.shape[1] == 20, theta.shape
        except ValueError:
            pass


def main() -> None:
    atheris.Setup(sys.argv, check)
    atheris.Fuzz()


if __name__ == "__main__":
    if atheris is None:
        sys.exit("fuzz_readers: pip install atheris (or call check(data) from Python)")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    main()
