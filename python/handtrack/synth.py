"""Synthetic hand sequences with ground truth (``handtrack synth``).

Each sequence is a scripted motion of the model hand, rendered by
:mod:`handtrack.render` over a cluttered static background with sensor noise,
and written as::

    OUT_DIR/frames/frame_0000.png ...   BGR PNG frames
    OUT_DIR/camera.json                 intrinsics (DESIGN.md format)
    OUT_DIR/init.json                   frame 0 keypoints (handtrack-init/1)
    OUT_DIR/gt.json                     result.json format (handtrack-result/1) plus
                                        per frame "state" (26) and "joint_angles_deg"

Motions (after the paper's Sec. 5 sequence: "the fingers bend and extend while
the hand moves simultaneously"), all starting from a nearly open hand with the
palm towards the camera and the fingers up:

- ``paper``: fingers bend and extend (3 cycles) while the hand translates
  across the image and sways a little.
- ``palm_rotation``: the hand turns about its long axis (±50°) and rolls in the
  image plane, fingers moving slowly.
- ``fast_fingers``: fast open/close cycles (about 0.25 s each), the hand nearly still.
- ``fist``: open, close into a fist, hold, open again.
- ``approach_retreat``: towards the camera (490 -> 390 mm), away (590 mm) and back.

Timing: a script spans 150 frames at 30 fps. Longer sequences play the same
script more slowly; shorter ones play its beginning at full speed, so the
per-frame motion bounds (global motion within a few pixels and 3° per frame,
except ``fast_fingers`` for the fingers) hold for every length.

Finger motion: key poses taken from real CyberGlove recordings when they are
available (:mod:`handtrack.glove`, the West & Hogan set), picked by how closed
the hand is, and interpolated smoothly (cosine easing, each digit a little out
of phase with the others); without recordings a simple coupled-flexion
generator makes the key poses (DIP = 2/3 PIP, all fingers closing together).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from . import mirror
from .io import RESULT_FORMAT, write_init, write_json_atomic
from .model import (
    DOF_LOWER,
    DOF_NAMES,
    DOF_UPPER,
    KEYPOINT_NAMES,
    Camera,
    HandModel,
    HandShape,
    Projector,
)
from .render import make_background, render_frame

log = logging.getLogger(__name__)

FPS = 30.0
SCRIPT_FRAMES = 150  # the length over which every motion script is written
BASE_ROTATION = Rotation.from_rotvec([np.pi, 0.0, 0.0])
"""Hand frame -> camera frame: palm towards the camera, fingers up, thumb to the image right."""
HAND_LENGTH_MM = 185.0
FOCAL_PX_AT_320 = 300.0  # focal length for a 320x240 image; scales with the image
MARGIN_PX = 4  # keypoints must stay this far inside the image (at 320x240)

FINGER_LO = DOF_LOWER[6:]
FINGER_HI = DOF_UPPER[6:]
_FLEX = [0, 2, 3, 4, 6, 7, 8, 10, 11, 12, 14, 15, 16, 18, 19]  # flexion DOFs among the 20
_FINGER_FLEX = [4, 6, 7, 8, 10, 11, 12, 14, 15, 16, 18, 19]  # index..pinky MCP/PIP/DIP


def closure(theta: np.ndarray) -> np.ndarray:
    """How closed a hand is: mean flexion (rad) of the fingers' MCP/PIP/DIP. (..., 20) -> (...)."""
    return np.asarray(theta)[..., _FINGER_FLEX].mean(axis=-1)


# ----------------------------------------------------------------------------- finger poses


def coupled_pose(level: float, rng: np.random.Generator | None = None) -> np.ndarray:
    """A natural finger pose (20,) rad for closure ``level`` in [0, 1] (0 open, 1 fist).

    All fingers flex together (MCP, PIP, with DIP = 2/3 PIP); the fingers spread
    when open and close up when flexed; the thumb folds across. ``rng`` adds a
    small per-finger variation (±0.05 rad).
    """
    c = float(np.clip(level, 0.0, 1.0))
    th = np.zeros(20)
    # thumb: CMC flex, CMC abd, MCP, IP
    th[0:4] = [0.15 + 0.55 * c, 0.45 - 0.3 * c, 0.05 + 0.7 * c, 0.1 + 0.8 * c]
    spread = {1: 0.12, 2: 0.0, 3: 0.1, 4: 0.22}  # abduction when open, per finger
    for f in range(1, 5):
        o = 4 * f
        th[o + 0] = 0.05 + 1.35 * c  # MCP
        th[o + 1] = spread[f] * (1.0 - 0.8 * c)  # abduction
        th[o + 2] = 0.08 + 1.55 * c  # PIP
        th[o + 3] = (2.0 / 3.0) * th[o + 2]  # DIP
    if rng is not None:
        th[_FLEX] += rng.uniform(-0.05, 0.05, size=len(_FLEX))
        for f in range(1, 5):
            th[4 * f + 3] = (2.0 / 3.0) * th[4 * f + 2]
    return np.clip(th, FINGER_LO, FINGER_HI)


@dataclass
class FingerSource:
    """Key finger poses by closure level: real recordings if given, else :func:`coupled_pose`.

    samples: (N, 20) rad recorded poses in the model's order, or None.
    """

    samples: np.ndarray | None = None
    name: str = "synthetic"
    _order: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self):
        if self.samples is not None:
            self.samples = np.clip(np.asarray(self.samples, dtype=float), FINGER_LO, FINGER_HI)
            self._order = np.argsort(closure(self.samples), kind="stable")

    def key_pose(self, level, rng: np.random.Generator) -> np.ndarray:
        """A pose (20,) rad whose closure ranks at quantile ``level`` in [0, 1].

        ``level == "fist"``: a tight fist, always from :func:`coupled_pose` (the
        reach-to-grasp recordings hold no full fist).
        """
        if isinstance(level, str):
            if level != "fist":
                raise ValueError(f"key level: expected a number or 'fist', got {level!r}")
            return coupled_pose(1.0, rng)
        if self.samples is None:
            return coupled_pose(level, rng)
        n = len(self._order)
        centre = float(np.clip(level, 0.0, 1.0)) * (n - 1)
        half = max(1.0, 0.02 * n)
        lo, hi = int(max(0, centre - half)), int(min(n - 1, centre + half))
        return self.samples[self._order[rng.integers(lo, hi + 1)]].copy()


def finger_source(data_dir=None, kind: str = "auto") -> FingerSource:
    """The finger-motion source.

    kind: "auto" (real recordings from ``data_dir``, default the development
    checkout's ../shared/data, if present; else synthetic), "glove" (recordings
    required: ValueError without), or "synthetic".
    """
    if kind not in ("auto", "glove", "synthetic"):
        raise ValueError(f"finger source: expected auto, glove or synthetic, got {kind!r}")
    if kind == "synthetic":
        return FingerSource()
    try:
        from . import glove
    except ImportError as e:
        if kind == "glove":
            raise ValueError(f"finger source: glove loaders unavailable ({e})") from None
        return FingerSource()
    root = data_dir if data_dir is not None else glove.default_data_dir()
    if root is None:
        if kind == "glove":
            raise ValueError("finger source: no glove data directory found; pass --data-dir")
        # A warning, not a note: renderings from the generator measure another pose
        # distribution than the recordings' (BENCHMARKS.md, Tracker, session 25).
        log.warning("no glove data directory found; synthetic finger motion")
        return FingerSource()
    try:
        theta, _ = glove.load_feasible_samples(root, sources=["west_hogan"])
    except (ValueError, OSError) as e:
        if kind == "glove":
            raise ValueError(f"finger source: {e}") from None
        log.warning("no usable glove recordings (%s); synthetic finger motion", e)
        return FingerSource()
    theta = np.asarray(theta, dtype=float)
    if theta.ndim != 2 or theta.shape[1] != 20 or len(theta) < 100:
        if kind == "glove":
            raise ValueError(f"finger source: expected (N >= 100, 20) samples, got {theta.shape}")
        return FingerSource()
    return FingerSource(theta, name="west_hogan")


def _ease(u: np.ndarray) -> np.ndarray:
    """Cosine easing 0 -> 1 on u in [0, 1] (zero velocity at both ends)."""
    return 0.5 - 0.5 * np.cos(np.pi * np.clip(u, 0.0, 1.0))


def interpolate_keys(
    key_times: np.ndarray, key_poses: np.ndarray, times: np.ndarray, phase: np.ndarray
) -> np.ndarray:
    """Smooth finger trajectory (T, 20) through key poses.

    key_times (K,) increasing, in script frames; key_poses (K, 20) rad;
    times (T,) script frames; phase (5,) per-digit delay (script frames).
    Between keys each angle follows cosine easing; digit d is evaluated at
    ``times - phase[d]`` (clamped to the key range).
    """
    out = np.empty((len(times), 20))
    for d in range(5):
        t = np.clip(times - phase[d], key_times[0], key_times[-1])
        j = np.clip(np.searchsorted(key_times, t, side="right") - 1, 0, len(key_times) - 2)
        u = (t - key_times[j]) / (key_times[j + 1] - key_times[j])
        e = _ease(u)[:, None]
        sl = slice(4 * d, 4 * d + 4)
        out[:, sl] = (1 - e) * key_poses[j, sl] + e * key_poses[j + 1, sl]
    return out


# ----------------------------------------------------------------------------- scripts


@dataclass
class Script:
    """A motion over script time s in [0, SCRIPT_FRAMES] (frames at 30 fps).

    keys: finger key levels [(s, closure quantile in [0, 1] or "fist"), ...].
    centre: s (T,) -> (T, 3) hand centre offsets (mm) from the rest point.
    rotation: s (T,) -> (T, 3) axis-angle (rad) applied in the hand frame after BASE_ROTATION,
    and ``roll`` the same in the camera frame.
    phase_spread: max per-digit finger delay (script frames).
    """

    description: str
    keys: list
    centre: Callable[[np.ndarray], np.ndarray]
    rotation: Callable[[np.ndarray], np.ndarray]
    roll: Callable[[np.ndarray], np.ndarray]
    phase_spread: float = 3.0


def _sin(s, period, amp, phase=0.0):
    return amp * np.sin(2 * np.pi * s / period + phase)


def _zeros3(s):
    return np.zeros((len(s), 3))


def _alternating(period: float, open_level: float, closed_level: float, start_hold: float = 6):
    keys = [(0.0, open_level), (start_hold, open_level)]
    s, closed = start_hold, True
    while s < SCRIPT_FRAMES + period:
        s += period / 2
        keys.append((s, closed_level if closed else open_level))
        closed = not closed
    return keys


SEQUENCES: dict[str, Script] = {
    "paper": Script(
        "fingers bend and extend while the hand translates across the image",
        keys=_alternating(48.0, 0.03, 0.9),
        centre=lambda s: np.column_stack(
            [_sin(s, 150, 95.0), _sin(s, 75, 18.0), _sin(s, 150, 25.0, np.pi / 2) - 25.0]
        ),
        rotation=lambda s: np.column_stack([_sin(s, 100, 0.12), _sin(s, 150, 0.25), 0 * s]),
        roll=lambda s: np.column_stack([0 * s, 0 * s, _sin(s, 120, 0.12)]),
    ),
    "palm_rotation": Script(
        "the hand turns about its long axis and rolls in the image plane, fingers slowly",
        keys=[(0.0, 0.03), (10.0, 0.03), (60.0, 0.45), (110.0, 0.1), (150.0, 0.4)],
        centre=lambda s: np.column_stack([_sin(s, 150, 20.0), 0 * s, 0 * s]),
        rotation=lambda s: np.column_stack([0 * s, _sin(s, 150, np.radians(50.0)), 0 * s]),
        roll=lambda s: np.column_stack([0 * s, 0 * s, _sin(s, 75, np.radians(20.0))]),
    ),
    "fast_fingers": Script(
        "fast open/close cycles of the fingers, the hand nearly still",
        keys=_alternating(15.0, 0.03, 0.95, start_hold=3),
        centre=lambda s: np.column_stack([_sin(s, 150, 15.0), _sin(s, 100, 8.0), 0 * s]),
        rotation=lambda s: np.column_stack([0 * s, _sin(s, 150, 0.1), 0 * s]),
        roll=_zeros3,
        phase_spread=1.0,
    ),
    "fist": Script(
        "open hand, close into a fist, hold, open again",
        keys=[
            (0.0, 0.03),
            (20.0, 0.03),
            (60.0, "fist"),
            (95.0, "fist"),
            (135.0, 0.03),
            (150.0, 0.03),
        ],
        centre=lambda s: np.column_stack([_sin(s, 150, 25.0), _sin(s, 150, 10.0), 0 * s]),
        rotation=lambda s: np.column_stack([_sin(s, 150, 0.15), _sin(s, 100, 0.15), 0 * s]),
        roll=lambda s: np.column_stack([0 * s, 0 * s, _sin(s, 150, 0.1)]),
    ),
    "approach_retreat": Script(
        "the hand comes towards the camera (490 -> 390 mm), retreats (590 mm) and comes back",
        keys=[(0.0, 0.03), (15.0, 0.03), (55.0, 0.5), (95.0, 0.15), (150.0, 0.55)],
        centre=lambda s: np.column_stack([_sin(s, 150, 15.0), 0 * s, _sin(s, 150, -100.0)]),
        rotation=lambda s: np.column_stack([_sin(s, 150, 0.1), _sin(s, 75, 0.15), 0 * s]),
        roll=_zeros3,
    ),
}
REST_DEPTH_MM = 490.0  # depth of the hand centre at rest


def parse_size(text: str) -> tuple[int, int]:
    """'320x240' -> (320, 240); ValueError otherwise."""
    try:
        w, h = (int(v) for v in str(text).lower().split("x"))
    except ValueError:
        raise ValueError(f"size: expected WIDTHxHEIGHT such as 320x240, got {text!r}") from None
    if not (64 <= w <= 4096 and 48 <= h <= 4096):
        raise ValueError(f"size: expected 64..4096 x 48..4096 pixels, got {w}x{h}")
    return w, h


def make_camera(size=(320, 240)) -> Camera:
    """The synthetic camera: principal point at the centre, fx = fy = 300 px at 320x240 (scaled)."""
    w, h = size
    f = FOCAL_PX_AT_320 * min(w / 320.0, h / 240.0)
    return Camera(int(w), int(h), f, f, (w - 1) / 2.0, (h - 1) / 2.0)


def sequence_states(
    name: str,
    n_frames: int,
    rng: np.random.Generator,
    source: FingerSource | None = None,
    model: HandModel | None = None,
) -> np.ndarray:
    """The ground-truth states (n_frames, 26) of sequence ``name``.

    Finger key poses come from ``source`` (default synthetic), drawn with ``rng``.
    """
    if name not in SEQUENCES:
        raise ValueError(f"sequence: unknown {name!r}; expected one of {', '.join(SEQUENCES)}")
    if n_frames < 1:
        raise ValueError(f"n_frames: expected at least 1, got {n_frames}")
    sc = SEQUENCES[name]
    source = source or FingerSource()
    model = model or HandModel(HandShape(HAND_LENGTH_MM))
    s = np.arange(n_frames) * (SCRIPT_FRAMES / max(n_frames, SCRIPT_FRAMES))

    key_t = np.array([k[0] for k in sc.keys], dtype=float)
    key_poses = np.array([source.key_pose(level, rng) for _, level in sc.keys])
    phase = np.concatenate([[0.0], rng.uniform(0.0, sc.phase_spread, size=4)])
    theta = interpolate_keys(key_t, key_poses, s, phase)

    rot = Rotation.from_rotvec(sc.roll(s)) * BASE_ROTATION * Rotation.from_rotvec(sc.rotation(s))
    # Place the wrist so that the middle of the hand's long axis follows the path.
    centre_hand = np.array([0.0, 0.5 * model.shape.hand_length_mm, 0.0])
    centre = np.array([0.0, 0.0, REST_DEPTH_MM]) + sc.centre(s)
    states = np.zeros((n_frames, 26))
    states[:, 0:3] = rot.as_rotvec()
    states[:, 3:6] = centre - rot.apply(centre_hand)
    states[:, 6:] = np.clip(theta, FINGER_LO, FINGER_HI)
    return states


def gt_document(
    name: str,
    states: np.ndarray,
    model: HandModel,
    camera: Camera,
    finger_source_name: str,
    handedness: str = "right",
) -> dict:
    """gt.json contents: result.json format plus states and joint angles (degrees);
    a left hand's states as :mod:`handtrack.mirror` gives them."""
    kp3 = mirror.keypoints(model, states, handedness)
    kp2 = camera.project(kp3)
    frames = []
    for i, x in enumerate(states):
        frames.append(
            {
                "index": i,
                "keypoints_3d_mm": np.round(kp3[i], 4),
                "keypoints_2d_px": np.round(kp2[i], 4),
                "state": x,
                "joint_angles_deg": {n: float(np.degrees(v)) for n, v in zip(DOF_NAMES[6:], x[6:])},
            }
        )
    return {
        "format": RESULT_FORMAT,
        "keypoint_names": KEYPOINT_NAMES,
        "fps": FPS,
        "sequence": name,
        "description": SEQUENCES[name].description,
        "hand_length_mm": model.shape.hand_length_mm,
        "handedness": handedness,
        "finger_source": finger_source_name,
        "state_names": DOF_NAMES,
        "frames": frames,
    }


def make_sequence(
    name: str,
    out_dir,
    n_frames: int = 150,
    size=(320, 240),
    seed: int = 0,
    *,
    source: FingerSource | None = None,
    noise_sigma: float = 3.0,
    blur_sigma: float = 0.6,
    handedness: str = "right",
) -> dict:
    """Render sequence ``name`` into ``out_dir`` (frames/, camera.json, init.json, gt.json).

    size: (width, height) px; seed: all randomness (background, finger key
    poses, noise); source: finger poses (default :func:`finger_source` "auto");
    handedness: "left" writes the mirror image of the right hand's sequence
    (frames flipped, ground truth and init.json mirrored; the camera's principal
    point is the image centre, so camera.json is the same). Returns the gt.json
    document. Raises ValueError if the motion would leave the image at this size.
    """
    mirror.check_handedness(handedness)
    if name not in SEQUENCES:
        raise ValueError(f"sequence: unknown {name!r}; expected one of {', '.join(SEQUENCES)}")
    w, h = int(size[0]), int(size[1])
    source = source if source is not None else finger_source()
    ss = np.random.SeedSequence([int(seed), sorted(SEQUENCES).index(name)])
    rng_motion, rng_bg, rng_noise = (np.random.default_rng(c) for c in ss.spawn(3))

    model = HandModel(HandShape(HAND_LENGTH_MM))
    camera = make_camera((w, h))
    states = sequence_states(name, n_frames, rng_motion, source, model)
    left = handedness == "left"
    written_camera = mirror.mirror_camera(camera) if left else camera  # of the written frames
    doc = gt_document(
        name,
        mirror.mirror_state(states) if left else states,
        model,
        written_camera,
        source.name,
        handedness,
    )

    px = camera.project(model.keypoints(states))
    margin = MARGIN_PX * camera.fx / FOCAL_PX_AT_320
    inside = (px[..., 0] >= margin) & (px[..., 0] <= w - 1 - margin)
    inside &= (px[..., 1] >= margin) & (px[..., 1] <= h - 1 - margin)
    if not inside.all():
        bad = int(np.argmin(inside.all(axis=1)))
        raise ValueError(f"sequence {name!r}: the hand leaves the {w}x{h} image at frame {bad}")

    out = Path(out_dir)
    frames_dir = out / "frames"
    try:
        frames_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ValueError(f"cannot create {frames_dir}: {e}") from None
    for stale in frames_dir.glob("frame_*.png"):  # a longer earlier run must not leave frames
        stale.unlink()
    projector = Projector(model, camera)
    background = make_background(w, h, rng_bg)
    for i, x in enumerate(states):
        img, _ = render_frame(projector, x, background, rng_noise, noise_sigma, blur_sigma)
        img = mirror.view_frame(img, handedness)
        path = frames_dir / f"frame_{i:04d}.png"
        if not cv2.imwrite(str(path), img):
            raise ValueError(f"cannot write {path}")
    write_json_atomic(out / "camera.json", written_camera.to_dict())
    write_init(out / "init.json", doc["frames"][0]["keypoints_3d_mm"], handedness)
    write_json_atomic(out / "gt.json", doc)
    return doc


def make_all(
    out_dir,
    n_frames: int = 150,
    size=(320, 240),
    seed: int = 0,
    names=None,
    source: FingerSource | None = None,
    progress: Callable[[str], None] | None = None,
    handedness: str = "right",
) -> list[Path]:
    """Write every sequence (or ``names``) into ``out_dir/<name>/``; returns the folders."""
    names = list(SEQUENCES) if names is None else list(names)
    unknown = [n for n in names if n not in SEQUENCES]
    if unknown:
        raise ValueError(f"sequence: unknown {unknown}; expected some of {', '.join(SEQUENCES)}")
    source = source if source is not None else finger_source()
    dirs = []
    for n in names:
        d = Path(out_dir) / n
        make_sequence(n, d, n_frames, size, seed, source=source, handedness=handedness)
        if progress is not None:
            progress(f"wrote {d} ({n_frames} frames)")
        dirs.append(d)
    return dirs
