"""Streaming the tracker's outputs: result.json (DESIGN.md format) and angles.csv.

result.json is written frame by frame so that an interrupted run (even
``kill -9``) leaves a valid JSON file holding every finished frame. The file
always has the shape::

    {"format": "handtrack-result/1", "keypoint_names": [...], <meta>..., "frames": [f0, f1, ...]}

and each new frame overwrites the closing ``]}`` with ``,<frame>]}`` in one
write. :meth:`ResultWriter.close` appends ``"complete": true`` (and any summary
fields) after the frames, so a reader can tell a finished run from an
interrupted one by that key.

Per-frame record (see :func:`frame_record`): ``index``, ``keypoints_3d_mm``
(21 x 3, camera frame), ``keypoints_2d_px`` (21 x 2), ``state`` (26, the layout
of ``state.hpp``: rad and mm), ``rotvec_rad`` (3), ``translation_mm`` (3),
``joint_angles_deg`` ({finger DOF name: degrees} for the 20 finger DOFs),
``quality`` and ``lost``.
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

import numpy as np

from . import mirror
from .io import RESULT_FORMAT, _clean, read_json
from .model import DOF_NAMES, KEYPOINT_NAMES, STATE_DIM

FINGER_DOF_NAMES: list[str] = DOF_NAMES[6:]
"""The 20 finger DOF names, also the keys of ``joint_angles_deg``."""

REQUIRED_FRAME_KEYS = ("index", "keypoints_3d_mm", "keypoints_2d_px")


def _dumps(obj) -> bytes:
    return json.dumps(_clean(obj), separators=(",", ":"), allow_nan=False).encode("utf-8")


def frame_record(
    index: int,
    state,
    model,
    camera,
    quality: float | None = None,
    lost: bool = False,
    extra: dict | None = None,
    handedness: str = "right",
) -> dict:
    """The result.json record of one frame.

    index: frame number (0-based); state: (26,) rad/mm; model: HandModel (the
    calibrated one); camera: Camera; quality: a score of the fit (e.g. the
    log-likelihood of the estimate), None if unknown; lost: the tracker's lost
    flag; extra: more JSON-ready fields (may not replace the standard ones);
    handedness: "left" for a left hand's state (see :mod:`handtrack.mirror`).
    Keypoints are rounded to 1e-4 mm / px; the state keeps full precision.
    """
    x = np.asarray(state, dtype=float)
    if x.shape != (STATE_DIM,):
        raise ValueError(f"state: expected shape ({STATE_DIM},), got {x.shape}")
    kp3 = mirror.keypoints(model, x, handedness)  # (21, 3) mm
    kp2 = camera.project(kp3)  # (21, 2) px
    rec = {
        "index": int(index),
        "keypoints_3d_mm": np.round(kp3, 4),
        "keypoints_2d_px": np.round(kp2, 4),
        "state": x,
        "rotvec_rad": x[0:3],
        "translation_mm": x[3:6],
        "joint_angles_deg": {n: float(np.degrees(v)) for n, v in zip(FINGER_DOF_NAMES, x[6:])},
        "quality": None if quality is None else float(quality),
        "lost": bool(lost),
    }
    if extra:
        clash = sorted(set(extra) & set(rec))
        if clash:
            raise ValueError(f"extra: may not replace standard field(s) {', '.join(clash)}")
        rec.update(extra)
    return rec


class ResultWriter:
    """Writes result.json one frame at a time; the file is valid JSON after every frame.

    path: the output file (replaced); keypoint_names: the 21 names written to
    the header; meta: extra top-level fields written before "frames" (camera,
    input, method, seed, ...). fsync_every: fsync the file after this many
    frames (and always at close); flushing happens after every frame, so a
    killed process loses nothing the kernel has been given.

    Raises ValueError if the path cannot be written.
    """

    def __init__(
        self,
        path,
        keypoint_names=KEYPOINT_NAMES,
        meta: dict | None = None,
        fsync_every: int = 10,
    ):
        self.path = Path(path)
        self.n_frames = 0
        self.fsync_every = max(1, int(fsync_every))
        self._f = None
        meta = dict(meta or {})
        for k in ("format", "keypoint_names", "frames", "complete"):
            if k in meta:
                raise ValueError(f"meta: {k!r} is written by ResultWriter itself")
        self._keys = {"format", "keypoint_names", "frames", "complete", *meta}
        header = {"format": RESULT_FORMAT, "keypoint_names": list(keypoint_names), **meta}
        head = _dumps(header)[:-1] + b',"frames":['
        # The first version goes through a temporary file and a rename, so even a
        # kill during the header leaves either the old file or a valid new one.
        tmp = self.path.with_name(f".{self.path.name}.tmp{os.getpid()}")
        try:
            with open(tmp, "wb") as f:
                f.write(head + b"]}")
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
            self._f = open(self.path, "r+b")
        except OSError as e:
            try:
                tmp.unlink(missing_ok=True)
            except OSError:
                pass
            raise ValueError(f"cannot write result file {self.path}: {e}") from None
        self._end = len(head)  # offset of the closing "]}"

    def write_frame(self, frame: dict) -> None:
        """Append one frame record (a dict, normally from :func:`frame_record`)."""
        if self._f is None:
            raise ValueError(f"{self.path}: the result writer is closed")
        missing = [k for k in REQUIRED_FRAME_KEYS if k not in frame]
        if missing:
            raise ValueError(f"frame: missing field(s) {', '.join(missing)}")
        body = (b"," if self.n_frames else b"") + _dumps(frame)
        self._append(body + b"]}")
        self._end += len(body)
        self.n_frames += 1
        if self.n_frames % self.fsync_every == 0:
            self._sync()

    def _append(self, data: bytes) -> None:
        try:
            self._f.seek(self._end)
            self._f.write(data)
            self._f.flush()
        except OSError as e:
            raise ValueError(f"cannot write result file {self.path}: {e}") from None

    def _sync(self) -> None:
        try:
            os.fsync(self._f.fileno())
        except OSError as e:
            raise ValueError(f"cannot write result file {self.path}: {e}") from None

    def close(self, summary: dict | None = None) -> None:
        """Finish the file: append ``"complete": true`` and ``summary`` fields after
        the frames, then fsync. Safe to call twice."""
        if self._f is None:
            return
        summary = dict(summary or {})
        clash = sorted(set(summary) & self._keys)
        if clash:
            raise ValueError(f"summary: field(s) {', '.join(clash)} already in the file")
        tail = b'],"complete":true'
        for k, v in summary.items():
            tail += b"," + _dumps(str(k)) + b":" + _dumps(v)
        try:
            self._append(tail + b"}")
            self._sync()
        finally:
            self._f.close()
            self._f = None

    def __enter__(self) -> ResultWriter:
        return self

    def __exit__(self, exc_type, *exc) -> None:
        if exc_type is None:
            self.close()
        elif self._f is not None:  # leave the file valid but not marked complete
            self._sync()
            self._f.close()
            self._f = None


def _check_array(value, shape, what: str) -> None:
    if value is None:  # a frame without an estimate (non-finite values become null)
        return
    arr = np.asarray(value, dtype=object)
    if arr.shape != shape:
        raise ValueError(f"{what}: expected shape {shape}, got {arr.shape}")


def read_result(path_or_doc) -> dict:
    """Read and validate a result.json (path) or an already parsed document (dict).

    Checks format, keypoint names, and every frame's index and keypoint shapes
    (21 x 3 mm, 21 x 2 px; null allowed for a frame without an estimate) and,
    if present, state (26). Returns the document (frames in file order).
    Raises ValueError naming the file and the frame on any problem.
    """
    if isinstance(path_or_doc, dict):
        doc, src = path_or_doc, "result"
    else:
        doc, src = read_json(path_or_doc, "result.json"), str(path_or_doc)
    if not isinstance(doc, dict):
        raise ValueError(f"{src}: expected a JSON object")
    if doc.get("format") != RESULT_FORMAT:
        raise ValueError(f"{src}: format must be {RESULT_FORMAT!r}, got {doc.get('format')!r}")
    if list(doc.get("keypoint_names", [])) != KEYPOINT_NAMES:
        raise ValueError(f"{src}: keypoint_names must be the 21 MediaPipe names in order")
    frames = doc.get("frames")
    if not isinstance(frames, list):
        raise ValueError(f"{src}: 'frames' must be a list")
    for j, fr in enumerate(frames):
        where = f"{src}: frames[{j}]"
        if not isinstance(fr, dict):
            raise ValueError(f"{where}: expected an object")
        idx = fr.get("index")
        if isinstance(idx, bool) or not isinstance(idx, int) or idx < 0:
            raise ValueError(f"{where}: index must be a non-negative integer, got {idx!r}")
        for k in ("keypoints_3d_mm", "keypoints_2d_px"):
            if k not in fr:
                raise ValueError(f"{where}: missing {k}")
        _check_array(fr["keypoints_3d_mm"], (21, 3), f"{where}.keypoints_3d_mm")
        _check_array(fr["keypoints_2d_px"], (21, 2), f"{where}.keypoints_2d_px")
        if "state" in fr:
            _check_array(fr["state"], (STATE_DIM,), f"{where}.state")
    return doc


def result_arrays(doc: dict) -> dict:
    """Frames of a validated result document as arrays (NaN where a value is null).

    Returns {"index": (N,) int, "keypoints_3d_mm": (N, 21, 3), "keypoints_2d_px":
    (N, 21, 2), "state": (N, 26) (NaN rows for frames without one), "lost": (N,) bool}.
    """
    frames = doc["frames"]
    n = len(frames)

    def arr(key, shape):
        out = np.full((n,) + shape, np.nan)
        for i, fr in enumerate(frames):
            v = fr.get(key)
            if v is not None:
                out[i] = np.asarray(v, dtype=float)  # None entries become NaN
        return out

    return {
        "index": np.array([fr["index"] for fr in frames], dtype=int),
        "keypoints_3d_mm": arr("keypoints_3d_mm", (21, 3)),
        "keypoints_2d_px": arr("keypoints_2d_px", (21, 2)),
        "state": arr("state", (STATE_DIM,)),
        "lost": np.array([bool(fr.get("lost", False)) for fr in frames], dtype=bool),
    }


def csv_state_columns() -> list[str]:
    """Names of the 26 state columns of angles.csv, with units.

    Global rotation stays axis-angle in rad (``global_rx_rad`` ...), translation
    in mm, finger angles in degrees (``index_mcp_flex_deg`` ...).
    """
    return DOF_NAMES[:6] + [f"{n}_deg" for n in FINGER_DOF_NAMES]


class AnglesCsvWriter:
    """angles.csv, one row per frame, flushed after every row.

    Columns: index, time_s (index / fps), quality, lost (0/1), then the 26
    state columns of :func:`csv_state_columns`. Raises ValueError if the path
    cannot be written.
    """

    def __init__(self, path, fps: float):
        self.path = Path(path)
        if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
            raise ValueError(f"fps: expected a positive number, got {fps!r}")
        self.fps = float(fps)
        self.columns = ["index", "time_s", "quality", "lost", *csv_state_columns()]
        try:
            self._f = open(self.path, "w", newline="", encoding="utf-8")
            self._w = csv.writer(self._f)
            self._w.writerow(self.columns)
            self._f.flush()
        except OSError as e:
            raise ValueError(f"cannot write angles CSV {self.path}: {e}") from None

    def write_row(self, index: int, state, quality: float | None = None, lost: bool = False):
        """Append frame ``index`` with ``state`` (26,) rad/mm; non-finite values are left empty."""
        if self._f is None:
            raise ValueError(f"{self.path}: the CSV writer is closed")
        x = np.asarray(state, dtype=float)
        if x.shape != (STATE_DIM,):
            raise ValueError(f"state: expected shape ({STATE_DIM},), got {x.shape}")
        values = np.concatenate([x[:6], np.degrees(x[6:])])

        def fmt(v):
            return "" if v is None or not math.isfinite(v) else f"{v:.6f}"

        row = [int(index), f"{index / self.fps:.6f}", fmt(quality), int(bool(lost))]
        row += [fmt(float(v)) for v in values]
        try:
            self._w.writerow(row)
            self._f.flush()
        except OSError as e:
            raise ValueError(f"cannot write angles CSV {self.path}: {e}") from None

    def close(self) -> None:
        if self._f is not None:
            try:
                self._f.flush()
                os.fsync(self._f.fileno())
            finally:
                self._f.close()
                self._f = None

    def __enter__(self) -> AnglesCsvWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
