"""Benchmark metrics of a track against ground truth, and an angle plot.

Per frame (frames matched by "index"; GT frames missing from the result are
counted in ``missing_frames`` and not evaluated):

- ``err_px``: mean over the 21 keypoints of the 2-D distance (px);
- ``err_mm``: mean over the 21 keypoints of the 3-D distance (mm);
- ``err_angle_deg``: mean absolute error over the 20 finger DOFs (deg), from
  "state" (rad) when both frames have one, else from "joint_angles_deg";
- ``lost``: ``err_px > 0.2 * scale_px``, with ``scale_px`` the GT distance in
  the image between WRIST and MIDDLE_FINGER_MCP in that frame. A result frame
  without keypoints (null) is lost, with NaN errors.

Summary means skip NaN entries.
"""

from __future__ import annotations

import math

import numpy as np

from .model import DOF_NAMES, KEYPOINT_NAMES
from .results import FINGER_DOF_NAMES, read_result, result_arrays

LOST_FRACTION = 0.2
WRIST = KEYPOINT_NAMES.index("WRIST")
MIDDLE_MCP = KEYPOINT_NAMES.index("MIDDLE_FINGER_MCP")
DEFAULT_PLOT_DOFS = (
    "thumb_cmc_flex",
    "thumb_mcp_flex",
    "index_mcp_flex",
    "index_pip_flex",
    "middle_mcp_abd",
    "ring_pip_flex",
)


def _load(doc_or_path, what: str) -> dict:
    if isinstance(doc_or_path, list):  # a bare list of frame records
        doc_or_path = {
            "format": "handtrack-result/1",
            "keypoint_names": KEYPOINT_NAMES,
            "frames": doc_or_path,
        }
    try:
        return read_result(doc_or_path)
    except ValueError as e:
        raise ValueError(f"{what}: {e}") from None


def _finger_angles_deg(doc: dict) -> np.ndarray:
    """(N, 20) finger angles in degrees: from "state" if present, else "joint_angles_deg"."""
    out = np.full((len(doc["frames"]), 20), np.nan)
    for i, fr in enumerate(doc["frames"]):
        if fr.get("state") is not None:
            out[i] = np.degrees(np.asarray(fr["state"], dtype=float)[6:])
        elif isinstance(fr.get("joint_angles_deg"), dict):
            ja = fr["joint_angles_deg"]
            out[i] = [np.nan if ja.get(n) is None else float(ja[n]) for n in FINGER_DOF_NAMES]
    return out


def _keypoints_2d(doc: dict, arrays: dict, camera, what: str) -> np.ndarray:
    kp2 = arrays["keypoints_2d_px"]
    missing = np.isnan(kp2).all(axis=(1, 2)) & ~np.isnan(arrays["keypoints_3d_mm"]).any(axis=(1, 2))
    if np.any(missing):
        if camera is None:
            raise ValueError(f"{what}: frames without keypoints_2d_px need a camera to project")
        kp2 = kp2.copy()
        kp2[missing] = camera.project(arrays["keypoints_3d_mm"][missing])
    return kp2


def evaluate_track(result, gt, camera=None) -> tuple[dict, dict]:
    """Compare a track with ground truth.

    result, gt: result.json paths, parsed documents, or (result only) a list
    of frame records; camera: used only to project 3-D keypoints of frames
    that lack ``keypoints_2d_px``.

    Returns (per_frame, summary). per_frame: {"index" (M,) int, "err_px" (M,),
    "err_mm" (M,), "err_angle_deg" (M,), "scale_px" (M,), "lost" (M,) bool}
    over the M GT frames present in the result, in GT order. summary:
    {"n_frames": M, "missing_frames", "mean_px", "mean_mm", "mean_angle_deg",
    "lost_frames", "lost_pct", "first_lost" (frame index or None)}.
    """
    res = _load(result, "result")
    ref = _load(gt, "ground truth")
    ra, ga = result_arrays(res), result_arrays(ref)
    r2 = _keypoints_2d(res, ra, camera, "result")
    g2 = _keypoints_2d(ref, ga, camera, "ground truth")
    r_ang, g_ang = _finger_angles_deg(res), _finger_angles_deg(ref)

    pos = {}
    for j, idx in enumerate(ra["index"]):
        if idx in pos:
            raise ValueError(f"result: frame index {idx} appears twice")
        pos[int(idx)] = j
    gi = [j for j, idx in enumerate(ga["index"]) if int(idx) in pos]
    ri = [pos[int(ga["index"][j])] for j in gi]
    gi_a, ri_a = np.asarray(gi, dtype=int), np.asarray(ri, dtype=int)

    err_px = np.linalg.norm(r2[ri_a] - g2[gi_a], axis=-1).mean(axis=-1)
    err_mm = np.linalg.norm(ra["keypoints_3d_mm"][ri_a] - ga["keypoints_3d_mm"][gi_a], axis=-1)
    err_mm = err_mm.mean(axis=-1)
    err_ang = np.abs(r_ang[ri_a] - g_ang[gi_a]).mean(axis=-1)
    scale = np.linalg.norm(g2[gi_a, WRIST] - g2[gi_a, MIDDLE_MCP], axis=-1)
    with np.errstate(invalid="ignore"):
        lost = ~(err_px <= LOST_FRACTION * scale)  # NaN error (no estimate) counts as lost

    index = ga["index"][gi_a]
    per_frame = {
        "index": index,
        "err_px": err_px,
        "err_mm": err_mm,
        "err_angle_deg": err_ang,
        "scale_px": scale,
        "lost": lost,
    }

    def nanmean(a):
        a = a[np.isfinite(a)]
        return float(a.mean()) if a.size else math.nan

    m = len(gi)
    n_lost = int(lost.sum())
    summary = {
        "n_frames": m,
        "missing_frames": len(ga["index"]) - m,
        "mean_px": nanmean(err_px),
        "mean_mm": nanmean(err_mm),
        "mean_angle_deg": nanmean(err_ang),
        "lost_frames": n_lost,
        "lost_pct": 100.0 * n_lost / m if m else math.nan,
        "first_lost": int(index[np.argmax(lost)]) if n_lost else None,
    }
    return per_frame, summary


def plot_angles(result, gt, out_png, dofs=None, fps: float | None = None, title=None) -> None:
    """Plot tracked vs ground-truth finger angles (deg) over time into ``out_png``.

    result, gt: as for :func:`evaluate_track`; dofs: finger DOF names (default
    :data:`DEFAULT_PLOT_DOFS`), one subplot each in a grid of up to 3 columns;
    fps: x axis in seconds if given, else frame index. Uses matplotlib's Agg
    canvas directly (no global backend change). Raises ValueError for unknown
    DOF names or an unwritable path.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    dofs = list(DEFAULT_PLOT_DOFS if dofs is None else dofs)
    unknown = [d for d in dofs if d not in FINGER_DOF_NAMES]
    if unknown or not dofs:
        raise ValueError(
            f"dofs: unknown {', '.join(unknown) or '(empty list)'}; expected finger DOFs such as "
            f"{', '.join(DOF_NAMES[6:10])}"
        )
    res, ref = _load(result, "result"), _load(gt, "ground truth")
    series = []
    for doc in (res, ref):
        idx = np.array([fr["index"] for fr in doc["frames"]], dtype=float)
        t = idx / fps if fps else idx
        series.append((t, _finger_angles_deg(doc)))
    ncol = min(3, len(dofs))
    nrow = math.ceil(len(dofs) / ncol)
    fig = Figure(figsize=(4.0 * ncol, 2.6 * nrow), constrained_layout=True)
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrow, ncol, squeeze=False)
    for k, name in enumerate(dofs):
        ax = axes[k // ncol][k % ncol]
        j = FINGER_DOF_NAMES.index(name)
        (tr, ar), (tg, ag) = series
        ax.plot(tg, ag[:, j], color="0.3", lw=1.5, label="ground truth")
        ax.plot(tr, ar[:, j], color="tab:red", lw=1.0, label="tracked")
        ax.set_title(name, fontsize=9)
        ax.set_ylabel("deg", fontsize=8)
        ax.set_xlabel("time (s)" if fps else "frame", fontsize=8)
        ax.tick_params(labelsize=7)
        if k == 0:
            ax.legend(fontsize=7)
    for k in range(len(dofs), nrow * ncol):
        axes[k // ncol][k % ncol].set_visible(False)
    if title:
        fig.suptitle(title, fontsize=10)
    try:
        fig.savefig(str(out_png), dpi=100)
    except OSError as e:
        raise ValueError(f"cannot write plot {out_png}: {e}") from None
