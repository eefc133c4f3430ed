"""Reading and writing the file formats of DESIGN.md (camera.json, init.json, result.json)."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from .mirror import check_handedness
from .model import KEYPOINT_NAMES

INIT_FORMAT = "handtrack-init/1"
RESULT_FORMAT = "handtrack-result/1"


def read_json(path, what: str = "JSON file"):
    """Parse a JSON file; any problem becomes a ValueError naming the file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ValueError(f"{what}: no such file: {path}") from None
    except IsADirectoryError:
        raise ValueError(f"{what}: {path} is a directory, expected a file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ValueError(f"{what}: cannot read {path}: {e}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise ValueError(f"{what}: {path} is not valid JSON ({e})") from None


def _keypoint_array(value, shape, field: str, source: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{source}: {field} must be numbers, shape {shape}") from None
    if arr.shape != shape:
        raise ValueError(f"{source}: {field} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{source}: {field} contains NaN or inf")
    return arr


def read_init(path) -> dict:
    """init.json -> {"handedness", "keypoints_3d_mm": (21, 3) and/or "keypoints_2d_px":
    (21, 2), optionally "hand_length_mm"}."""
    d = read_json(path, "init.json")
    src = str(path)
    if not isinstance(d, dict):
        raise ValueError(f"{src}: expected a JSON object")
    if d.get("format") != INIT_FORMAT:
        raise ValueError(f"{src}: format must be {INIT_FORMAT!r}, got {d.get('format')!r}")
    handedness = check_handedness(d.get("handedness", "right"), src)
    names = d.get("keypoint_names", KEYPOINT_NAMES)
    if not isinstance(names, list) or names != KEYPOINT_NAMES:
        raise ValueError(f"{src}: keypoint_names must be the 21 MediaPipe names in order")
    out = {"handedness": handedness}
    if "keypoints_3d_mm" in d:
        out["keypoints_3d_mm"] = _keypoint_array(
            d["keypoints_3d_mm"], (21, 3), "keypoints_3d_mm", src
        )
        if np.any(out["keypoints_3d_mm"][:, 2] <= 0):
            raise ValueError(f"{src}: keypoints_3d_mm must lie in front of the camera (z > 0)")
    if "keypoints_2d_px" in d:
        out["keypoints_2d_px"] = _keypoint_array(
            d["keypoints_2d_px"], (21, 2), "keypoints_2d_px", src
        )
    if "keypoints_3d_mm" not in out and "keypoints_2d_px" not in out:
        raise ValueError(f"{src}: needs keypoints_3d_mm (21 x 3) or keypoints_2d_px (21 x 2)")
    if "hand_length_mm" in d:
        v = d["hand_length_mm"]
        if not isinstance(v, (int, float)) or not (80 <= v <= 400):
            raise ValueError(f"{src}: hand_length_mm must be a number in [80, 400], got {v!r}")
        out["hand_length_mm"] = float(v)
    return out


def write_init(path, keypoints_3d_mm, handedness: str = "right") -> None:
    kp = np.asarray(keypoints_3d_mm, dtype=float).reshape(21, 3)
    check_handedness(handedness)
    write_json_atomic(
        path,
        {
            "format": INIT_FORMAT,
            "handedness": handedness,
            "keypoint_names": KEYPOINT_NAMES,
            "keypoints_3d_mm": np.round(kp, 4).tolist(),
        },
    )


def _clean(obj):
    """JSON-safe copy: numpy -> lists, non-finite floats -> None."""
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def write_json_atomic(path, obj) -> None:
    """Write JSON through a temporary file and rename, so a reader never sees half a file."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "w", encoding="utf-8") as f:
            json.dump(_clean(obj), f, separators=(",", ":"))
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise ValueError(f"cannot write {path}: {e}") from None
