"""Data-glove recordings -> the model's 20 finger angles (state[6:26], radians).

The feasible configuration space Psi (paper Sec. 2) is the set of finger
configurations real hands make. This module reads CyberGlove recordings, maps
their sensors onto the model's degrees of freedom, removes exact duplicates and
rows outside the anatomical limits, and falls back on the synthetic generator
(:mod:`handtrack.synthetic_glove`) when no recording is available.

Mapping (CyberGlove -> model), all values in radians
----------------------------------------------------
The 22/23-sensor CyberGlove order used by West & Hogan, GraspDB14 and LIBRAS:
``T_ROT T_MCP T_IP TI_ABD | I_MCP I_PIP I_DIP I_ABD | M_MCP M_PIP M_DIP MI_ABD |
R_MCP R_PIP R_DIP RM_ABD | L_MCP L_PIP L_DIP LR_ABD | PALM_ARCH W_PITCH [W_YAW]``.
The VirtualHand SDK reports flexion as *negative* (a fist gives about -1.5 rad
at the finger MCPs and PIPs), the model has flexion positive towards the palm,
so flexion channels change sign. Abduction sensors measure the spread between
two neighbouring fingers, while the model has one abduction angle per finger
relative to the middle finger.

=================  ======================  ====  ======  =============================
model DOF          glove sensor            sign  offset  note
=================  ======================  ====  ======  =============================
thumb_cmc_flex     T_ROT (thumb rotation)  -1    -1.0    see below
thumb_cmc_abd      TI_ABD                  +1    0
thumb_mcp_flex     T_MCP                   -1    0
thumb_ip_flex      T_IP                    -1    0
<f>_mcp_flex       <F>_MCP                 -1    0       f = index, middle, ring, pinky
<f>_pip_flex       <F>_PIP                 -1    0
<f>_dip_flex       <F>_DIP                 -1    0
index_mcp_abd      MI_ABD                  -1    0       spreading index from middle is
                                                         negative on the glove
middle_mcp_abd     (none)                  --    --      filled with 0: the reference
ring_mcp_abd       RM_ABD                  +1    0
pinky_mcp_abd      RM_ABD + LR_ABD         +1    0       pinky vs middle = ring + spread
(dropped)          I_ABD, PALM_ARCH,       --    --      I_ABD is not implemented on
                   W_PITCH, W_YAW                        CyberGloves; the rest has no DOF
=================  ======================  ====  ======  =============================

model = sign * (sensor - offset); for T_ROT that is ``-(T_ROT + 1.0)``.
No recording holds a calibration pose for the thumb rotation; -1.0 rad is about
its value at rest in the GraspDB14 calibration file (median -0.97) and, among
-1.3, -1.0, -0.8 and -0.65, the offset that keeps the most rows inside the
model's thumb CMC range. The signs of the abduction channels were read off the LIBRAS
hand shapes B (fingers together) against 5 and V (spread). These choices are
checked in tests/python/test_glove.py on known poses: LIBRAS A and S (fists),
B (flat hand), V (index and middle extended, ring and pinky flexed).

CyberGlove III ``getAngle`` logs (cyberglove3_test) give only 15 flexion
angles, finger-major (thumb: roll, MCP, IP; fingers: MCP, PIP, DIP); the same
signs and offset apply and the five abduction DOFs are filled with 0.

Generic format (bring your own recording): :func:`load_angles` reads a CSV with
a header naming the 20 DOFs (any order, names as in ``handtrack.DOF_NAMES``
without the global ones) or a ``.npy`` of shape (N, 20) in the model order; all
in radians.
"""

from __future__ import annotations

import csv
import io
import logging
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import _core

__all__ = [
    "FINGER_DOF_NAMES",
    "FINGER_LOWER",
    "FINGER_UPPER",
    "CleanReport",
    "clean_samples",
    "default_data_dir",
    "from_cyberglove",
    "load_angles",
    "load_cyberglove3",
    "load_feasible_samples",
    "load_graspdb14",
    "load_libras",
    "load_west_hogan",
    "save_angles",
]

log = logging.getLogger(__name__)

FINGER_OFFSET = 6
FINGER_DOF_NAMES: tuple[str, ...] = tuple(_core.DOF_NAMES[FINGER_OFFSET:])
FINGER_LOWER = np.asarray(_core.DOF_LOWER[FINGER_OFFSET:], dtype=float)
FINGER_UPPER = np.asarray(_core.DOF_UPPER[FINGER_OFFSET:], dtype=float)
N_FINGER = len(FINGER_DOF_NAMES)  # 20

# Glove column indices (22/23-sensor CyberGlove order, see the module docstring).
T_ROT, T_MCP, T_IP, TI_ABD = 0, 1, 2, 3
I_MCP, I_PIP, I_DIP, I_ABD = 4, 5, 6, 7
M_MCP, M_PIP, M_DIP, MI_ABD = 8, 9, 10, 11
R_MCP, R_PIP, R_DIP, RM_ABD = 12, 13, 14, 15
L_MCP, L_PIP, L_DIP, LR_ABD = 16, 17, 18, 19
THUMB_ROT_OFFSET_RAD = -1.0


def _dof(name: str) -> int:
    return FINGER_DOF_NAMES.index(name)


def from_cyberglove(raw: np.ndarray, *, source: str = "glove") -> np.ndarray:
    """(N, >=20) CyberGlove sensor rows (22/23-sensor order) -> (N, 20) model angles."""
    raw = np.asarray(raw, dtype=float)
    if raw.ndim != 2 or raw.shape[1] < 20:
        raise ValueError(
            f"{source}: expected (N, 22) or (N, 23) CyberGlove sensor rows, got shape {raw.shape}"
        )
    out = np.zeros((raw.shape[0], N_FINGER))
    out[:, _dof("thumb_cmc_flex")] = -(raw[:, T_ROT] - THUMB_ROT_OFFSET_RAD)
    out[:, _dof("thumb_cmc_abd")] = raw[:, TI_ABD]
    out[:, _dof("thumb_mcp_flex")] = -raw[:, T_MCP]
    out[:, _dof("thumb_ip_flex")] = -raw[:, T_IP]
    for finger, (mcp, pip, dip) in {
        "index": (I_MCP, I_PIP, I_DIP),
        "middle": (M_MCP, M_PIP, M_DIP),
        "ring": (R_MCP, R_PIP, R_DIP),
        "pinky": (L_MCP, L_PIP, L_DIP),
    }.items():
        out[:, _dof(f"{finger}_mcp_flex")] = -raw[:, mcp]
        out[:, _dof(f"{finger}_pip_flex")] = -raw[:, pip]
        out[:, _dof(f"{finger}_dip_flex")] = -raw[:, dip]
    out[:, _dof("index_mcp_abd")] = -raw[:, MI_ABD]
    out[:, _dof("middle_mcp_abd")] = 0.0
    out[:, _dof("ring_mcp_abd")] = raw[:, RM_ABD]
    out[:, _dof("pinky_mcp_abd")] = raw[:, RM_ABD] + raw[:, LR_ABD]
    return out


def _require_rows(a: np.ndarray, path: Path, what: str) -> np.ndarray:
    if a.size == 0 or a.shape[0] == 0:
        raise ValueError(f"{path}: no data rows ({what})")
    return a


def _read_text(path: Path) -> str:
    try:
        with open(path, encoding="utf-8", newline="") as fh:
            return fh.read()
    except UnicodeDecodeError as e:
        raise ValueError(f"{path}: not a UTF-8 text file ({e})") from None
    except OSError as e:
        raise ValueError(f"{path}: cannot read ({e})") from None


def _iter_files(path_or_dir, pattern: str) -> list[Path]:
    p = Path(path_or_dir)
    if p.is_dir():
        files = sorted(f for f in p.glob(pattern) if f.is_file())
        if not files:
            raise ValueError(f"{p}: no files matching {pattern!r}")
        return files
    if not p.exists():
        raise ValueError(f"{p}: no such file or directory")
    return [p]


def _float_array(value, path: Path, what: str) -> np.ndarray:
    """value as a float array; ValueError naming the file if it is not numeric."""
    if isinstance(value, np.ndarray) and value.dtype.kind not in "biuf":
        if value.dtype != object:
            raise ValueError(f"{path}: {what} must be real numbers, got dtype {value.dtype}")
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError) as e:
        raise ValueError(f"{path}: {what} must be real numbers ({e})") from None


def _mat_rows(path: Path) -> np.ndarray:
    """All n x 23 rows of a West & Hogan .mat: a cell array of (n, 23) arrays or
    an (n, 23, subjects) array."""
    from scipy.io import loadmat

    try:
        mat = loadmat(str(path))
    except Exception as e:  # scipy's parser fails on damaged files in many ways
        raise ValueError(f"{path}: not a readable MATLAB file ({type(e).__name__}: {e})") from None
    keys = [k for k in mat if not k.startswith("__")]
    if len(keys) != 1:
        raise ValueError(f"{path}: expected one variable, found {keys}")
    v = mat[keys[0]]
    if not isinstance(v, np.ndarray):
        raise ValueError(f"{path}: {keys[0]} is not an array")
    if v.dtype == object:
        parts = [_float_array(c, path, keys[0]) for c in v.ravel() if np.size(c)]
    elif v.ndim == 3:
        v = _float_array(v, path, keys[0])
        parts = [v[:, :, s] for s in range(v.shape[2])]
    else:
        parts = [_float_array(v, path, keys[0])]
    for a in parts:
        if a.ndim != 2 or a.shape[1] != 23:
            raise ValueError(
                f"{path}: expected n x 23 joint angles, got a block of shape {a.shape}"
            )
    if not parts:
        raise ValueError(f"{path}: no data rows")
    return np.vstack(parts)


# West & Hogan files holding joint angles X (the V_/VAF_/t_ files hold synergies
# and time stamps). The preprocessed R2G sets are resampled from the raw one.
WEST_HOGAN_FILES = ("X_R2G_SUBJECTbyOBJECT_raw.mat", "X_Manipulation_bySubject.mat")


def load_west_hogan(path_or_dir) -> np.ndarray:
    """West & Hogan CyberGlove (23 angles, rad): a directory (the raw reach-to-grasp
    and the manipulation recordings) or one X_*.mat file -> (N, 20)."""
    p = Path(path_or_dir)
    files = [p / f for f in WEST_HOGAN_FILES] if p.is_dir() else [p]
    files = [f for f in files if f.exists()]
    if not files:
        raise ValueError(f"{p}: none of {WEST_HOGAN_FILES} found")
    return from_cyberglove(np.vstack([_mat_rows(f) for f in files]), source=str(p))


def load_graspdb14(path_or_dir) -> np.ndarray:
    """GraspDB14 rows ``Y M D h m s switch`` + 23 angles (rad) -> (N, 20). A
    directory reads every ``*-rad-*.txt`` recording (not the annotation files)."""
    parts = []
    for f in _iter_files(path_or_dir, "*-rad-*.txt"):
        if "annot" in f.name:
            continue
        a = np.loadtxt(f, ndmin=2)
        _require_rows(a, f, "expected 30 space-separated columns")
        if a.shape[1] != 30:
            raise ValueError(
                f"{f}: expected 30 columns (6 time, switch, 23 angles), got {a.shape[1]}"
            )
        parts.append(a[:, 7:])
    if not parts:
        raise ValueError(f"{path_or_dir}: no GraspDB14 recordings")
    return from_cyberglove(np.vstack(parts), source=str(path_or_dir))


def load_libras(path_or_dir, *, return_labels: bool = False):
    """LIBRAS static hand shapes: CSV ``S01..S22,OUTPUT`` with CR line endings ->
    (N, 20) (and the (N,) labels if ``return_labels``)."""
    parts, labels = [], []
    for f in _iter_files(path_or_dir, "*.csv"):
        text = _read_text(f).replace("\r\n", "\n").replace("\r", "\n")
        rows = [r for r in csv.reader(io.StringIO(text)) if r]
        if len(rows) < 2:
            raise ValueError(f"{f}: no data rows (expected a header S01..S22,OUTPUT and rows)")
        header, body = rows[0], rows[1:]
        if len(header) != 23 or header[-1].strip().upper() != "OUTPUT":
            raise ValueError(
                f"{f}: expected 23 columns S01..S22,OUTPUT, got {len(header)}: {header[:3]}..."
            )
        bad = [i for i, r in enumerate(body) if len(r) != 23]
        if bad:
            raise ValueError(f"{f}: row {bad[0] + 2} has {len(body[bad[0]])} columns, expected 23")
        try:
            parts.append(np.array([[float(x) for x in r[:22]] for r in body]))
        except ValueError as e:
            raise ValueError(f"{f}: non-numeric sensor value ({e})") from None
        labels += [r[22].strip() for r in body]
    theta = from_cyberglove(np.vstack(parts), source=str(path_or_dir))
    return (theta, np.array(labels)) if return_labels else theta


def load_cyberglove3(path_or_dir) -> np.ndarray:
    """CyberGlove III getAngle log, transposed (16 rows x samples, first column
    padding; rows 1-15 flexion angles finger-major, row 16 the datenum) -> (N, 20),
    abductions 0. A directory reads ``Joint_Angle_Data_radian.csv``."""
    p = Path(path_or_dir)
    f = p / "Joint_Angle_Data_radian.csv" if p.is_dir() else p
    if not f.exists():
        raise ValueError(f"{f}: no such file")
    a = np.loadtxt(f, delimiter=",", ndmin=2)
    if a.shape[0] != 16 or a.shape[1] < 2:
        raise ValueError(
            f"{f}: expected 16 rows (15 angles + datenum) x (1 + samples) columns, got {a.shape}"
        )
    x = a[:15, 1:].T  # (N, 15): thumb (roll, MCP, IP), then (MCP, PIP, DIP) per finger
    raw = np.zeros((x.shape[0], 23))
    cols = [T_ROT, T_MCP, T_IP, I_MCP, I_PIP, I_DIP, M_MCP, M_PIP, M_DIP]
    cols += [R_MCP, R_PIP, R_DIP, L_MCP, L_PIP, L_DIP]
    raw[:, cols] = x
    return from_cyberglove(raw, source=str(f))


def load_angles(path) -> np.ndarray:
    """Generic recording: ``.npy`` (N, 20) in the model order, or CSV with a header
    naming the 20 finger DOFs (any order; extra columns are an error). Radians."""
    p = Path(path)
    if not p.exists():
        raise ValueError(f"{p}: no such file")
    if p.suffix == ".npy":
        try:
            a = np.load(p, allow_pickle=False)
        except Exception as e:  # numpy's reader: ValueError, EOFError, OSError, ...
            raise ValueError(f"{p}: not a readable .npy file ({type(e).__name__}: {e})") from None
        if not isinstance(a, np.ndarray):
            raise ValueError(f"{p}: expected a .npy array, got {type(a).__name__}")
        if a.ndim != 2 or a.shape[1] != N_FINGER or a.shape[0] == 0:
            raise ValueError(f"{p}: expected a non-empty (N, {N_FINGER}) array, got {a.shape}")
        return _float_array(a, p, "angles")
    rows = [r for r in csv.reader(io.StringIO(_read_text(p), newline="")) if r]
    if not rows:
        raise ValueError(f"{p}: empty file (expected a header naming the {N_FINGER} DOFs)")
    header = [h.strip() for h in rows[0]]
    missing = [n for n in FINGER_DOF_NAMES if n not in header]
    extra = [h for h in header if h not in FINGER_DOF_NAMES]
    if missing or extra or len(header) != N_FINGER:
        raise ValueError(
            f"{p}: header must name the {N_FINGER} finger DOFs {FINGER_DOF_NAMES}; "
            f"missing {missing}, unknown {extra}"
        )
    if len(rows) < 2:
        raise ValueError(f"{p}: no data rows")
    bad = [i for i, r in enumerate(rows[1:]) if len(r) != N_FINGER]
    if bad:
        raise ValueError(
            f"{p}: row {bad[0] + 2} has {len(rows[bad[0] + 1])} columns, expected {N_FINGER}"
        )
    try:
        a = np.array([[float(x) for x in r] for r in rows[1:]])
    except ValueError as e:
        raise ValueError(f"{p}: non-numeric value ({e})") from None
    order = [header.index(n) for n in FINGER_DOF_NAMES]
    return a[:, order]


def save_angles(path, theta: np.ndarray) -> None:
    """Write (N, 20) radians as CSV with the DOF header (or .npy by suffix)."""
    theta = np.asarray(theta, dtype=float)
    if theta.ndim != 2 or theta.shape[1] != N_FINGER:
        raise ValueError(f"theta: expected shape (N, {N_FINGER}), got {theta.shape}")
    p = Path(path)
    if p.suffix == ".npy":
        np.save(p, theta)
        return
    with open(p, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(FINGER_DOF_NAMES)
        w.writerows(theta.tolist())


@dataclass
class CleanReport:
    """What :func:`clean_samples` dropped, per source."""

    source: str
    rows_read: int
    duplicates_dropped: int
    out_of_limit_dropped: int
    non_finite_dropped: int = 0
    # DOF name -> rows (among the unique, finite ones) outside that DOF's limits.
    out_of_limit_by_dof: dict[str, int] = field(default_factory=dict)

    @property
    def rows_kept(self) -> int:
        return (
            self.rows_read
            - self.duplicates_dropped
            - self.out_of_limit_dropped
            - self.non_finite_dropped
        )

    def __str__(self) -> str:
        worst = sorted(self.out_of_limit_by_dof.items(), key=lambda kv: -kv[1])[:3]
        return (
            f"{self.source}: read {self.rows_read}, kept {self.rows_kept}; dropped "
            f"{self.duplicates_dropped} duplicates, {self.out_of_limit_dropped} out of limits "
            f"(most often {worst}), {self.non_finite_dropped} non-finite"
        )


def clean_samples(theta: np.ndarray, source: str = "samples") -> tuple[np.ndarray, CleanReport]:
    """Drop non-finite rows, exact duplicates (first occurrence kept, order kept)
    and rows with any angle outside the model's limits."""
    theta = np.asarray(theta, dtype=float)
    if theta.ndim != 2 or theta.shape[1] != N_FINGER:
        raise ValueError(f"{source}: expected shape (N, {N_FINGER}), got {theta.shape}")
    n = theta.shape[0]
    finite = np.isfinite(theta).all(axis=1)
    t = theta[finite]
    _, first = np.unique(t, axis=0, return_index=True)
    t = t[np.sort(first)]
    outside = (t < FINGER_LOWER) | (t > FINGER_UPPER)
    by_dof = {name: int(c) for name, c in zip(FINGER_DOF_NAMES, outside.sum(axis=0)) if c}
    keep = ~outside.any(axis=1)
    report = CleanReport(
        source=source,
        rows_read=n,
        duplicates_dropped=int(finite.sum()) - t.shape[0],
        out_of_limit_dropped=int((~keep).sum()),
        non_finite_dropped=int(n - finite.sum()),
        out_of_limit_by_dof=by_dof,
    )
    return t[keep], report


def _check_dip_ratio(ratio, name: str) -> None:
    if not (np.isfinite(ratio) and 0.0 <= ratio <= 2.0):
        raise ValueError(f"{name}: expected a number in [0, 2], got {ratio!r}")


def couple_dip(theta: np.ndarray, ratio: float = 2.0 / 3.0) -> np.ndarray:
    """Copies of finger poses (N, 20) with each finger's DIP flexion set to ``ratio``
    times its PIP flexion (the thumb unchanged), clipped to the limits.

    In an actively flexing finger the DIP joint follows the PIP joint, DIP ~ 2/3 PIP
    (Rijpkema & Girard 1991), but CyberGlove DIP sensors read little of it: across the
    four recordings DIP flexion has a median of 1-9 deg and a 99th percentile of 37-67,
    and only 18 of ~42,700 samples have every PIP above 80 deg with every DIP above 45,
    so Psi holds almost no fist."""
    theta = np.asarray(theta, dtype=float)
    if theta.ndim != 2 or theta.shape[1] != N_FINGER:
        raise ValueError(f"theta: expected shape (N, {N_FINGER}), got {theta.shape}")
    _check_dip_ratio(ratio, "ratio")
    out = theta.copy()
    for finger in ("index", "middle", "ring", "pinky"):
        pip, dip = _dof(f"{finger}_pip_flex"), _dof(f"{finger}_dip_flex")
        out[:, dip] = ratio * theta[:, pip]
    return np.clip(out, FINGER_LOWER, FINGER_UPPER)


def default_data_dir() -> Path | None:
    """``../shared/data`` next to a development checkout, if it exists."""
    here = Path(__file__).resolve()
    for parent in here.parents:
        cand = parent.parent / "shared" / "data"
        if (parent / "pyproject.toml").exists() and cand.is_dir():
            return cand
    return None


# Source name -> (folder under the data directory, loader).
SOURCES = {
    "west_hogan": ("west_hogan_cyberglove23", load_west_hogan),
    "graspdb14": ("graspdb14_cyberglove", load_graspdb14),
    "libras": ("libras_cyberglove22", load_libras),
    "cyberglove3": ("cyberglove3_test", load_cyberglove3),
}


def load_feasible_samples(
    data_dir=None,
    *,
    sources: Iterable[str] | None = None,
    synthetic_size: int = 50_000,
    seed: int = 0,
    dip_coupling: float = 0.0,
) -> tuple[np.ndarray, list[CleanReport]]:
    """Psi as a deduplicated, in-limit (N, 20) array and one report per source.

    With ``data_dir`` (a folder holding the recordings' folders), every available
    source in ``sources`` (default: all four) is read; with ``data_dir=None`` the
    synthetic generator makes ``synthetic_size`` samples from ``seed`` -- the
    package never needs ../shared. Duplicates across sources are dropped too.
    ``dip_coupling`` > 0 adds, for every recorded sample, a copy with DIP =
    dip_coupling x PIP (:func:`couple_dip`).
    """
    _check_dip_ratio(dip_coupling, "dip_coupling")  # 0 (off) included
    if data_dir is None:
        from .synthetic_glove import generate

        theta, report = clean_samples(
            generate(synthetic_size, rng=np.random.default_rng(seed)), "synthetic"
        )
        log.info("%s", report)
        return theta, [report]
    root = Path(data_dir)
    if not root.is_dir():
        raise ValueError(f"data_dir: {root} is not a directory")
    names = list(SOURCES) if sources is None else list(sources)
    unknown = [s for s in names if s not in SOURCES]
    if unknown:
        raise ValueError(f"sources: unknown {unknown}; expected some of {list(SOURCES)}")
    parts, reports = [], []
    for name in names:
        folder, loader = SOURCES[name]
        if not (root / folder).is_dir():
            continue
        clean, report = clean_samples(loader(root / folder), name)
        log.info("%s", report)
        parts.append(clean)
        reports.append(report)
    if not parts:
        raise ValueError(f"data_dir: {root} holds none of {[SOURCES[s][0] for s in names]}")
    if dip_coupling > 0:
        parts.append(couple_dip(np.vstack(parts), dip_coupling))
    theta, merged = clean_samples(np.vstack(parts), "all")
    if merged.duplicates_dropped:
        reports.append(merged)
    return theta, reports
