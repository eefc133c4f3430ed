"""The Monte Carlo Nelder-Mead simplex tracker (Lin, Wu & Huang, Sec. 4-5).

Python keeps the particle set {s, pi}; every search stage is one batched C++
call (``_core.run_stage``) that runs all simplices of the stage on all cores.

One frame:
  1. global stage: draw ``global_simplices`` particles by weight; around each,
     a random simplex over g (6-D); continuous NM over g with theta fixed;
  2. finger stage: draw ``finger_simplices`` particles, each taking a global
     pose from the global stage's results (by their weights) and its theta
     from the particle set; the initial simplex (the importance function) is
     made of samples of Psi near theta, or follows Psi's local principal
     directions there; two-stage NM^d -> NM^c over theta with g fixed (Eq. 2);
  3. repeat 1-2 until the estimate moves less than ``alternation_tol_mm``;
  new particles = Eq. 4 centroids; weight = p(z|x) if converged, else 0;
  particles are drawn in proportion to weight^(1/T) (``weight_temperature``,
  30 by default; T = 1 is the paper);
  4. beyond the paper, off by default (``refine_particles``): continuous NM over
     all 26 DOF from the best particles, kept where it scores better; then
     (``line_particles``) the best particles scored along the tracker's typical
     errors (ERROR_DIRECTIONS: a farther hand with straighter fingers first), moved
     where that scores better;
  5. beyond the paper, off by default (``polish_output``): the reported estimate is
     polished under a likelihood with a stronger silhouette term (global pose, then
     digit by digit), on the foreground near the estimate; the particles never see it.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
from scipy.spatial.transform import Rotation
from threadpoolctl import ThreadpoolController

from . import _core
from .config import TrackerConfig, dof_scales
from .model import DOF_LOWER, DOF_UPPER, Camera, HandModel, clip_to_limits
from .resampling import normalised_weights, systematic_resample

GLOBAL = list(range(6))
FINGERS = list(range(6, 26))
ALL = list(range(26))
DIGITS = [list(range(6 + 4 * d, 10 + 4 * d)) for d in range(5)]  # each digit's 4 angles

# The tracker's error directions (``line_particles``): the principal directions of
# (estimate - truth) over the 25 tracks of paper_one_pass on seeds 0-4, the seeds the
# configurations were tuned on (`python bench/error_anatomy.py --out OUT` prints the
# first). Units: the rotation (hand frame) in deg, the translation in mm, the finger
# angles in deg. The first (48 % of the error's variance) moves the hand away from the
# camera and straightens every finger, which keeps the hand's size in the image: a mode
# the alternating stages cannot leave. The second (17 %) flexes the MCP joints and
# straightens the PIP joints; the third (9 %) turns the palm and moves the thumb.
# Learned with the paper's edge term (edge_inset_px 0). With paper_one_pass.json's 0.5
# the first direction of the remaining error is within 31 deg of the first (cosine
# 0.85), with less depth in it (session 25); as the first line direction it tracked
# worse (BENCHMARKS.md, Tracker, session 26).
# fmt: off
ERROR_DIRECTIONS = np.array([
    [0.131, -0.016, -0.001, 0.002, 0.059, 0.394,     # rotation x y z, translation x y z
     -0.066, -0.101, -0.158, -0.282,                 # thumb CMC flex / abd, MCP, IP
     -0.290, 0.019, -0.189, -0.266,                  # index MCP flex / abd, PIP, DIP
     -0.319, 0.000, -0.107, -0.233,                  # middle
     -0.321, 0.018, -0.079, -0.210,                  # ring
     -0.307, 0.035, -0.183, -0.253],                 # pinky
    [0.027, 0.048, 0.001, 0.008, -0.003, -0.010,
     0.050, -0.030, -0.041, 0.029,
     -0.252, 0.006, 0.325, 0.116,
     -0.319, -0.007, 0.494, 0.162,
     -0.308, 0.049, 0.451, 0.179,
     -0.165, 0.052, 0.257, 0.083],
    [-0.177, 0.194, -0.004, 0.002, -0.005, -0.133,
     0.466, 0.106, -0.187, -0.445,
     0.211, -0.018, -0.084, -0.257,
     0.169, -0.040, 0.196, -0.163,
     0.128, 0.124, 0.314, -0.080,
     0.110, 0.200, 0.018, -0.225],
])
# fmt: on


@dataclass
class FrameEstimate:
    """What the tracker says about one frame."""

    state: np.ndarray  # (26,)
    log_likelihood: float
    quality: float  # silhouette F2 score of the estimate, 0..1 (see track_quality)
    lost: bool
    nfev: int  # likelihood evaluations this frame
    parts: object  # LikelihoodParts of the estimate
    polished: bool = False  # state is the output polish's (polish_output), not the search's
    # TrackerConfig.ensemble > 1 (handtrack.ensemble): the member reported, and its mean
    # 2-D keypoint distance to the other members' estimates (px).
    ensemble_member: int | None = None
    ensemble_spread_px: float | None = None


@lru_cache(maxsize=1)
def _blas_controller() -> ThreadpoolController:
    # Scans the loaded libraries once (~15 ms); numpy's BLAS is loaded by then.
    return ThreadpoolController()


def single_threaded_blas():
    """Context in which numpy's BLAS runs on one thread. A tracker step calls BLAS
    only for small products (the "principal" finger simplices' SVDs; until session 21
    the Psi neighbourhoods, (M, 20) x (20, |Psi|)), and OpenBLAS's workers busy-wait
    after each call, competing with the OpenMP threads of the next ``run_stage``: on
    2 cores that cost over a quarter of a frame's wall time (``configs/fast.json``:
    0.197 -> 0.144 s/frame, BENCHMARKS.md "Speed").
    The limit is process-wide while it lasts: trackers stepping in several threads
    at once may restore each other's setting out of order."""
    return _blas_controller().limit(limits=1, user_api="blas")


def track_quality(foreground_px: float, model_px: float, xor_px: float) -> float:
    """Silhouette F2 score of an estimate, 0..1: recall (model pixels that are
    foreground) weighted four times precision (foreground pixels the model explains).
    Recall-heavy because skin-coloured background near the hand is common and says
    nothing about the track, while a model off the hand loses recall at once. (Dice,
    the F1 score, flagged well-tracked frames on such backgrounds as lost.)"""
    overlap = 0.5 * (foreground_px + model_px - xor_px)
    if overlap <= 0 or model_px <= 0 or foreground_px <= 0:
        return 0.0
    recall, precision = overlap / model_px, overlap / foreground_px
    return float(5.0 * precision * recall / (4.0 * precision + recall))


def rotvecs_near(rotations: Rotation, reference: np.ndarray) -> np.ndarray:
    """Rotation vectors (M, 3) of ``rotations``, each the one closest to its row of
    ``reference`` (M, 3): r or its twin r (1 - 2 pi / |r|), the same rotation the other
    way round. scipy returns |r| <= pi; the tracker's vectors may be longer (nothing
    wraps them), and a simplex or an output must stay continuous with them."""
    r = np.atleast_2d(rotations.as_rotvec())
    reference = np.atleast_2d(reference)
    angle = np.linalg.norm(r, axis=1, keepdims=True)
    twin = r * (1.0 - 2.0 * np.pi / np.maximum(angle, 1e-300))
    closer = np.linalg.norm(twin - reference, axis=1) < np.linalg.norm(r - reference, axis=1)
    return np.where((closer & (angle[:, 0] > 1e-12))[:, None], twin, r)


def random_rotations(rng: np.random.Generator, m: int, n: int) -> np.ndarray:
    """(m, n, n) uniformly (Haar) distributed orthogonal matrices: Gaussian matrices
    orthonormalised column by column, i.e. the Q of their QR decomposition with a
    positive diagonal in R (Mezzadri 2007). Classical Gram-Schmidt, one pass
    (orthogonal to ~1e-11 at n = 26: plenty for simplex directions), in numpy's
    elementwise products and sums rather than ``np.linalg.qr``: LAPACK's result
    depends on the BLAS kernel OpenBLAS picks for the CPU (measured:
    ``OPENBLAS_CORETYPE=Sandybridge`` changed it), and so would the track."""
    a = rng.standard_normal((m, n, n))
    q = np.empty_like(a)
    for j in range(n):
        v = a[:, :, j]
        if j:
            coeffs = np.sum(q[:, :, :j] * v[:, :, None], axis=1)  # (m, j)
            v = v - np.sum(q[:, :, :j] * coeffs[:, None, :], axis=2)
        q[:, :, j] = v / np.sqrt(np.sum(v * v, axis=1, keepdims=True))
    return q


def mean_rotation(rotations: Rotation, weights: np.ndarray) -> Rotation:
    """Markley et al.'s weighted mean (what ``Rotation.mean`` computes): the unit
    quaternion q maximising sum_i w_i (q_i . q)^2, the principal eigenvector of
    M = sum_i w_i q_i q_i^T. Found by squaring M (normalised) until it is the projector
    onto that eigenvector, in numpy's elementwise products and sums: scipy's
    ``Rotation.mean`` calls LAPACK's eigensolver, whose last bits depend on the BLAS
    kernel OpenBLAS picks for the CPU (measured with ``OPENBLAS_CORETYPE``)."""
    q = np.atleast_2d(rotations.as_quat())
    w = np.asarray(weights, float)
    m = np.sum(w[:, None, None] * q[:, :, None] * q[:, None, :], axis=0)
    # Each squaring squares the ratio of the second eigenvalue to the first.
    for _ in range(64):
        m = m / np.max(np.abs(m))
        squared = np.sum(m[:, :, None] * m[None, :, :], axis=1)
        squared /= np.max(np.abs(squared))
        done = np.max(np.abs(squared - m)) < 1e-15
        m = squared
        if done:
            break
    # The projector's column with the largest diagonal entry spans the eigenvector.
    v = m[:, int(np.argmax(np.diagonal(m)))]
    return Rotation.from_quat(v / np.sqrt(np.sum(v * v)))


def average_states(states: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Weighted mean of states (N, 26): rotations averaged as quaternions (Markley's
    method, ``mean_rotation``), translation and angles arithmetically. The mean's
    rotation vector is the one nearest to the heaviest state's (``rotvecs_near``), so a
    mean of vectors longer than pi does not flip to the short twin."""
    w = np.asarray(weights, float)
    w = w / w.sum()
    out = np.einsum("n,nd->d", w, states)
    mean = mean_rotation(Rotation.from_rotvec(states[:, 0:3]), w)
    out[0:3] = rotvecs_near(mean, states[int(np.argmax(w)), 0:3])[0]
    return out


def _local_directions(samples: np.ndarray, min_std: float) -> tuple[np.ndarray, np.ndarray]:
    """Principal directions (20, 20, rows) and standard deviations (20,) of a neighbourhood."""
    c = samples - samples.mean(axis=0)
    _, s, vt = np.linalg.svd(c, full_matrices=True)
    std = np.zeros(vt.shape[0])
    std[: len(s)] = s / np.sqrt(max(len(samples) - 1, 1))
    return vt, np.maximum(std, min_std)


class Tracker:
    """MCNM tracker (``config.method == "mcnm"``) or the CONDENSATION baseline.

    >>> tracker = Tracker(model, camera, config, feasible_space, seed=0)
    >>> tracker.initialise(first_frame_bgr, init_state)
    >>> for frame in frames: estimate = tracker.step(frame)
    """

    def __init__(
        self,
        model: HandModel,
        camera: Camera,
        config: TrackerConfig | None = None,
        feasible: _core.FeasibleSpace | None = None,
        seed: int = 0,
    ):
        self.config = config = config or TrackerConfig()
        config.validate()
        self.model, self.camera = model, camera
        projection = config.projection_config()
        # The evaluators' projector, whose silhouette may skip rows (silhouette_row_step),
        # and one with every row for masks and outlines.
        self._search_projector = _core.Projector(model, camera, projection)
        projection.silhouette_row_step = 1
        self.projector = (
            self._search_projector
            if config.silhouette_row_step == 1
            else _core.Projector(model, camera, projection)
        )
        self._plain_evaluator = _core.HandEvaluator(
            self._search_projector, config.likelihood_config()
        )
        self.evaluator = self._plain_evaluator  # the search's (clutter_likelihood may swap it)
        self.polish_evaluator = (  # every row: its silhouette term is the strong one
            _core.HandEvaluator(self.projector, config.polish_likelihood_config())
            if config.polish_output
            else None
        )
        self.cues = config.cue_config()
        if config.method == "mcnm" and feasible is None:
            raise ValueError(
                "feasible: the MCNM tracker needs a FeasibleSpace (see build_feasible_space)"
            )
        if feasible is not None and feasible.dim != 20:
            raise ValueError(f"feasible: expected 20 finger angles per sample, got {feasible.dim}")
        self.feasible = feasible
        self._samples = None  # Psi's samples, loaded on first use
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.skin = None
        self.background = None
        self._background_unseen = None  # skin_static: 0/1 mask where frame 0 shows the hand
        self.particles = None  # (N, 26)
        self.log_weights = None  # (N,)
        self.history: list[np.ndarray] = []
        self._frames_seen = 0
        self._hidden_log = 0.0
        # The hidden-sample policy in use: clutter_hidden_samples on a clutter-heavy track.
        self.hidden_samples = config.hidden_samples
        # polish_output: frame 0's foreground precision near the hand, and whether it
        # passed polish_min_precision (set by initialise).
        self.polish_precision = None
        self.polish_active = False
        # clutter_likelihood: whether frame 0 found the foreground mostly clutter.
        self.clutter_active = False

    # ---- observation ----------------------------------------------------------
    def _check_frame(self, frame: np.ndarray) -> np.ndarray:
        frame = np.ascontiguousarray(frame)
        if frame.dtype != np.uint8 or frame.ndim != 3 or frame.shape[2] != 3:
            raise ValueError(
                f"frame: expected a BGR uint8 (H, W, 3) image, got {frame.dtype} {frame.shape}"
            )
        if frame.shape[:2] != (self.camera.height, self.camera.width):
            raise ValueError(
                f"frame: camera is {self.camera.width}x{self.camera.height} but the frame is "
                f"{frame.shape[1]}x{frame.shape[0]}"
            )
        return frame

    def observe(self, frame: np.ndarray) -> _core.Observation:
        """Image cues of a frame. The foreground is kept only near the last estimate
        (``foreground_roi_margin_px``): skin-coloured clutter elsewhere says nothing about
        the hand but would dominate the XOR area of the silhouette term."""
        frame = self._check_frame(frame)
        if self.config.foreground == "mog2":
            fg = self.background.apply(frame, self.cues)
        else:
            fg = self.skin.classify(frame, self.cues)
        if self.config.foreground == "skin_static":
            # Skin-coloured clutter seen on frame 0 stays where it was: drop skin pixels
            # that look like frame 0 there, except where the hand hid the background.
            fg = fg & (self.background.apply(frame, self.cues) | self._background_unseen)
        margin = self.config.foreground_roi_margin_px
        if margin > 0 and self.history:
            x0, y0, x1, y1 = self._bbox(self.history[-1])
            roi = np.zeros_like(fg)
            h, w = fg.shape
            roi[
                max(0, int(y0 - margin)) : min(h, int(y1 + margin) + 1),
                max(0, int(x0 - margin)) : min(w, int(x1 + margin) + 1),
            ] = 1
            fg = fg * roi
        obs = _core.Observation.from_frame(frame, foreground=fg, config=self.cues)
        c = self.config
        by_estimate = c.silhouette_reference == "estimate" or (
            self.clutter_active and c.clutter_reference == "estimate"
        )
        if by_estimate and self.history:
            obs.reference_area_px = max(
                self.evaluator.parts(obs, self.history[-1]).model_area_px, 1
            )
        return obs

    def _bbox(self, state: np.ndarray) -> tuple[float, float, float, float]:
        pts = np.vstack([p for p in self.projector.outlines(state) if len(p)])
        return pts[:, 0].min(), pts[:, 1].min(), pts[:, 0].max(), pts[:, 1].max()

    def learn_appearance(self, frame: np.ndarray, state: np.ndarray) -> None:
        """Learn the skin model from ``frame`` with the model silhouette of ``state`` as the
        label; a band around the outline is left out (it mixes hand and background)."""
        frame = self._check_frame(frame)
        sil = self.projector.silhouette(state)
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (7, 7))
        inner = cv2.erode(sil, kernel)
        outer = cv2.dilate(sil, kernel, iterations=2)
        valid = ((inner > 0) | (outer == 0)).astype(np.uint8)
        self.skin = _core.SkinModel()
        self.skin.learn(frame, inner, valid=valid)

    # ---- tracking ---------------------------------------------------------------
    def initialise(self, frame: np.ndarray, state: np.ndarray) -> None:
        """Start from a known state on ``frame`` (frame 0): learn the appearance, set
        every particle to the state."""
        state = np.asarray(state, dtype=float)
        if state.shape != (26,) or not np.all(np.isfinite(state)):
            raise ValueError(f"state: expected 26 finite values, got shape {state.shape}")
        state = clip_to_limits(state)
        sil = self.projector.silhouette(state)
        if self.config.foreground == "mog2":
            self.background = _core.BackgroundSubtractor.mog2()
        else:
            self.learn_appearance(frame, state)
        if self.config.foreground == "skin_static":
            self.background = _core.BackgroundSubtractor.from_image(
                frame, self.config.background_threshold
            )
            margin = self.config.background_margin_px
            self._background_unseen = self._band(sil, margin) if margin > 0 else sil
        n = (
            self.config.finger_simplices
            if self.config.method == "mcnm"
            else self.config.condensation_particles
        )
        self.particles = np.repeat(state[None], n, axis=0)
        self.log_weights = np.zeros(n)
        self.history = [state.copy()]
        c = self.config
        self.clutter_active = False
        self.evaluator = self._plain_evaluator
        self.hidden_samples = c.hidden_samples
        skin = c.foreground in ("skin", "skin_static")
        if (self.polish_evaluator is not None or c.clutter_likelihood) and skin:
            fg = self.observe(frame).foreground
            near = fg & self._band(sil, c.polish_band_px)
            self.polish_precision = float((near & sil).sum()) / max(int(near.sum()), 1)
            separated = self.polish_precision >= c.polish_min_precision
            self.polish_active = self.polish_evaluator is not None and separated
            if c.clutter_likelihood and not separated:
                self.clutter_active = True
                self.evaluator = _core.HandEvaluator(
                    self._search_projector, c.clutter_likelihood_config()
                )
                self.hidden_samples = c.clutter_hidden_samples or c.hidden_samples

    def step(self, frame: np.ndarray) -> FrameEstimate:
        if self.particles is None:
            raise RuntimeError("call initialise() before step()")
        with single_threaded_blas():
            return self._step(frame)

    def _step(self, frame: np.ndarray) -> FrameEstimate:
        obs = self.observe(frame)
        self._hidden_log = self.hidden_sample_log(self.evaluator, obs, self._frames_seen)
        self._frames_seen += 1
        if self.config.predict_velocity and len(self.history) >= 2:
            self._predict()
        if self.config.method == "mcnm":
            nfev = self._mcnm(obs)
        else:
            nfev = self._condensation(obs)
        est = self._estimate()
        # The foreground region and the velocity follow the search's own estimate, so
        # that the polish changes the output only.
        self.history.append(est.copy())
        self.history = self.history[-3:]
        if self.polish_active:
            est, polish_nfev = self._polish(obs, est)
            nfev += polish_nfev
        parts = self.evaluator.parts(obs, est)
        ll = float(self.score(obs, est)[0])
        quality = track_quality(obs.foreground_count, parts.model_area_px, parts.xor_px)
        return FrameEstimate(
            state=est,
            log_likelihood=ll,
            quality=float(quality),
            lost=bool(quality < self.config.lost_quality),
            nfev=int(nfev),
            parts=parts,
            polished=self.polish_active,
        )

    def _predict(self) -> None:
        """Damped constant velocity on the global pose (applied to every particle)."""
        a, b = self.history[-2], self.history[-1]
        d = self.config.velocity_damping
        dt = d * (b[3:6] - a[3:6])
        dr = Rotation.from_rotvec(b[0:3]) * Rotation.from_rotvec(a[0:3]).inv()
        dr = Rotation.from_rotvec(d * dr.as_rotvec())
        self.particles[:, 3:6] += dt
        turned = dr * Rotation.from_rotvec(self.particles[:, 0:3])
        self.particles[:, 0:3] = rotvecs_near(turned, self.particles[:, 0:3])

    def _estimate(self) -> np.ndarray:
        if self.config.estimate == "best":
            return self.particles[int(np.argmax(self.log_weights))].copy()
        w = normalised_weights(self.log_weights, self.config.weight_temperature)
        return clip_to_limits(average_states(self.particles, w))

    def _draw(self, n: int, log_weights: np.ndarray) -> np.ndarray:
        w = normalised_weights(log_weights, self.config.weight_temperature)
        return systematic_resample(w, self.rng, n)

    def _global_simplices(self, starts: np.ndarray) -> np.ndarray:
        """(M, 26) -> (M, 7, 6): the "stochastic" NM's simplices over g (Sec. 5)."""
        return self._random_simplices(starts[:, GLOBAL], self._global_steps(), rotation=True)

    def _global_steps(self) -> np.ndarray:
        c = self.config
        return dof_scales(c.global_step_rot_deg, c.global_step_trans_mm, c.global_step_depth_mm)

    def _refine_simplices(self, starts: np.ndarray) -> np.ndarray:
        """(M, 26) -> (M, 27, 26): simplices of the joint refinement over all DOF."""
        c = self.config
        steps = dof_scales(
            c.refine_step_rot_deg,
            c.refine_step_trans_mm,
            c.refine_step_depth_mm,
            c.refine_step_finger_deg,
        )
        return clip_to_limits(self._random_simplices(starts, steps, rotation=True))

    def _random_simplices(
        self,
        starts: np.ndarray,
        steps: np.ndarray,
        rng: np.random.Generator | None = None,
        rotation: bool = False,
    ) -> np.ndarray:
        """(M, n) starts -> (M, n + 1, n): a randomly rotated right-angled simplex around
        each start, edge i scaled by steps[i] along the rotated axes (drawn from ``rng``,
        by default the tracker's). ``rotation``: columns 0-2 are a rotation vector, and
        with ``rotation_steps`` "tangent" their offsets turn the start's rotation in the
        camera frame instead of adding to its vector (see TrackerConfig)."""
        m, n = starts.shape
        rng = self.rng if rng is None else rng
        offsets = np.transpose(random_rotations(rng, m, n), (0, 2, 1)) * steps
        simplices = np.repeat(starts[:, None, :], n + 1, axis=1)
        simplices[:, 1:, :] += offsets
        if rotation and self.config.rotation_steps == "tangent":
            start = np.repeat(starts[:, None, 0:3], n, axis=1).reshape(-1, 3)
            turned = Rotation.from_rotvec(offsets[:, :, 0:3].reshape(-1, 3)) * Rotation.from_rotvec(
                start
            )
            simplices[:, 1:, 0:3] = rotvecs_near(turned, start).reshape(m, n, 3)
        return simplices

    def _finger_simplices(self, starts: np.ndarray) -> np.ndarray:
        """(M, 26) -> (M, 21, 20): the importance function of the finger search. Vertex 0
        is the particle's theta; the other 20 are either samples of Psi drawn from its
        ``finger_neighbours`` nearest ("samples"; the last ``finger_wide_simplices``
        from its ``finger_wide_neighbours`` nearest, the ``finger_predicted_simplices``
        before them around a predicted theta), or steps along the local principal
        directions of that neighbourhood ("principal", Wu et al. [13])."""
        c = self.config
        m = len(starts)
        theta = starts[:, 6:]
        simplices = np.repeat(theta[:, None, :], 21, axis=1)
        psi = self.feasible if c.use_feasible_space else None
        if psi is None:  # the "without Psi" ablation: axis steps of 8 degrees
            signs = self.rng.choice([-1.0, 1.0], size=(m, 20))
            simplices[:, 1:, :] += (signs * np.radians(8.0))[:, :, None] * np.eye(20)
            return np.clip(simplices, DOF_LOWER[6:], DOF_UPPER[6:])
        k = min(c.finger_neighbours, psi.size)
        if c.finger_simplex == "samples":
            _, predicted, local = self._finger_blocks(m)
            centres = self._centres(theta[:local], predicted)
            simplices[:local, 1:, :] = self._neighbour_vertices(centres, k)
            if local < m:
                kw = min(c.finger_wide_neighbours or psi.size, psi.size)
                simplices[local:, 1:, :] = self._neighbour_vertices(theta[local:], kw)
        else:
            samples = self._psi_samples()
            idx, _ = psi.knn(theta, k)
            min_std = np.radians(c.finger_min_step_deg)
            for i in range(m):
                vt, std = _local_directions(samples[idx[i]], min_std)
                signs = self.rng.choice([-1.0, 1.0], size=20)
                simplices[i, 1:, :] += (signs * std * c.finger_step_scale)[:, None] * vt
        return np.clip(simplices, DOF_LOWER[6:], DOF_UPPER[6:])

    def _finger_blocks(self, m: int) -> tuple[int, int, int]:
        """Where each kind of the M finger simplices starts: the plain local ones come
        first, then the ``finger_tilt_simplices`` tilted, the
        ``finger_predicted_simplices`` predicted and the ``finger_wide_simplices`` wide
        ones. Returns the first tilted, predicted and wide index."""
        c = self.config
        wide = m - min(c.finger_wide_simplices, m)
        predicted = wide - min(c.finger_predicted_simplices, wide)
        tilted = predicted - min(c.finger_tilt_simplices, predicted)
        return tilted, predicted, wide

    def _tilt(self, starts: np.ndarray) -> None:
        """Turns the global pose of the ``finger_tilt_simplices`` finger starts just
        before the predicted and wide ones out of the image plane, in place: by
        ``finger_tilt_deg`` about a random axis in the camera's x-y plane, through the
        hand's root (the translation stays)."""
        c = self.config
        tilted, predicted, _ = self._finger_blocks(len(starts))
        n = predicted - tilted
        if n == 0:
            return
        rows = slice(tilted, predicted)
        phi = self.rng.uniform(0.0, 2.0 * np.pi, n)
        axis = np.stack([np.cos(phi), np.sin(phi), np.zeros(n)], axis=1)
        turned = Rotation.from_rotvec(np.radians(c.finger_tilt_deg) * axis) * Rotation.from_rotvec(
            starts[rows, 0:3]
        )
        starts[rows, 0:3] = rotvecs_near(turned, starts[rows, 0:3])

    def _centres(self, theta: np.ndarray, predicted: int) -> np.ndarray:
        """(local, 20) -> (local, 20): where the local finger simplices draw their
        vertices: each particle's theta, moved from row ``predicted`` on (the
        ``finger_predicted_simplices``) by the search estimate's change over the last
        frame."""
        centres = theta.copy()
        if predicted < len(theta) and len(self.history) >= 2:
            change = self.history[-1][6:] - self.history[-2][6:]
            moved = centres[predicted:] + change
            centres[predicted:] = np.clip(moved, DOF_LOWER[6:], DOF_UPPER[6:])
        return centres

    def _neighbour_vertices(self, theta: np.ndarray, k: int) -> np.ndarray:
        """(M, 20) -> (M, 20, 20): for each theta, 20 distinct samples of Psi drawn
        uniformly from its k nearest (a random permutation's head)."""
        m = len(theta)
        if m == 0:
            return np.empty((0, 20, 20))
        idx = self._wide_neighbours(theta, k)
        # argpartition + sorting the 20 picked: the same head as a full argsort of the
        # k keys (same draws, same track), at a third of the cost.
        keys = self.rng.random((m, k))
        pick = (
            np.argpartition(keys, 19, axis=1)[:, :20] if k > 20 else np.tile(np.arange(k), (m, 1))
        )
        pick = np.take_along_axis(
            pick, np.argsort(np.take_along_axis(keys, pick, axis=1), axis=1), axis=1
        )
        return self._psi_samples()[np.take_along_axis(idx, pick, axis=1)]

    def _psi_samples(self) -> np.ndarray:
        if self._samples is None:
            self._samples = np.asarray(self.feasible.samples)
        return self._samples

    def _wide_neighbours(self, theta: np.ndarray, k: int) -> np.ndarray:
        """Indices (M, k) of the k nearest samples of Psi for each theta, in increasing
        order.

        Not the FLANN tree: thousands of neighbours are several per cent of Psi, so the
        tree visits most leaves anyway; `FeasibleSpace.nearest_set` does it by brute
        force on both cores. Its set and order are the same on every CPU, which the
        float32 BLAS product and numpy's SIMD-dispatched argpartition used here before
        were not: the draws below index into this list, so the track depended on the
        CPU (measured: `NPY_DISABLE_CPU_FEATURES=X86_V3` changed it)."""
        uniq, inverse = np.unique(theta, axis=0, return_inverse=True)
        return self.feasible.nearest_set(uniq, k, num_threads=self.config.threads)[
            inverse.reshape(-1)
        ]

    def score(self, obs, states, *, evaluator=None, hidden_log=None) -> np.ndarray:
        """log p(z | x) of ``states`` (N, 26) or (26,) as the searches weigh them: this
        track's hidden-sample policy (``hidden_samples``, or ``clutter_hidden_samples`` on
        a clutter-heavy track), no temporal prior. Returns (N,).

        ``evaluator`` defaults to the search likelihood's, ``hidden_log`` to this
        frame's constant for hidden samples (``hidden_sample_log``)."""
        c = self.config
        return _core.tracking_log_likelihood(
            self.evaluator if evaluator is None else evaluator,
            obs,
            states,
            self.hidden_samples,
            self._hidden_log if hidden_log is None else hidden_log,
            num_threads=c.threads,
            hidden_blend=c.hidden_blend,
        ).ravel()

    def hidden_sample_log(self, evaluator, obs, frame_index: int) -> float:
        """What a hidden sample scores under "constant" and "blend": a random
        sample's mean log p_k on this frame (seeded by the frame); 0 otherwise."""
        if self.hidden_samples not in ("constant", "blend"):
            return 0.0
        return _core.clutter_edge_log(evaluator, obs, 4096, frame_index)

    def _run(
        self,
        obs,
        starts,
        simplices,
        free,
        two_stage,
        eps,
        max_iter,
        evaluator=None,
        hidden_log=None,
    ):
        c = self.config
        return _core.run_stage(
            self.evaluator if evaluator is None else evaluator,
            obs,
            starts,
            simplices,
            free,
            two_stage=two_stage,
            feasible=self.feasible if two_stage else None,
            eps_discrete=c.eps_discrete,
            eps_continuous=eps,
            max_iter_discrete=c.max_iter_discrete,
            max_iter_continuous=max_iter,
            adaptive=c.adaptive_coefficients,
            num_threads=c.threads,
            hidden=self.hidden_samples,
            hidden_sample_log=self._hidden_log if hidden_log is None else hidden_log,
            hidden_blend=c.hidden_blend,
            prior_sigma=c.prior_sigma(),
            stop_at_shrink=c.finger_stop_at_shrink and list(free) == FINGERS,
        )

    def _mcnm(self, obs) -> int:
        c = self.config
        nfev = 0
        particles, log_w = self.particles, self.log_weights
        previous = None
        for _ in range(c.max_alternations):
            # Global motion: continuous stochastic NM over g, theta fixed.
            starts = particles[self._draw(c.global_simplices, log_w)]
            g = self._run(
                obs,
                starts,
                self._global_simplices(starts),
                GLOBAL,
                False,
                c.eps_global,
                c.max_iter_global,
            )
            nfev += int(g["nfev"].sum())
            g_logw = np.where(g["converged"], g["log_likelihood"], -np.inf)
            if not np.isfinite(g_logw).any():
                g_logw = g["log_likelihood"]
            # Finger articulation: two-stage NM over theta, g fixed (Eq. 2).
            starts = particles[self._draw(c.finger_simplices, log_w)].copy()
            starts[:, :6] = g["state"][self._draw(c.finger_simplices, g_logw), :6]
            self._tilt(starts)
            two_stage = c.two_stage and c.use_feasible_space
            f = self._run(
                obs,
                starts,
                self._finger_simplices(starts),
                FINGERS,
                two_stage,
                c.eps_continuous,
                c.max_iter_continuous,
            )
            nfev += int(f["nfev"].sum())
            # Sec. 4: new particle = Eq. 4 centroid; weight p(z|x) if converged, else 0.
            particles = f["state"]
            log_w = np.where(f["converged"], f["log_likelihood"], -np.inf)
            # None converged (Eq. 3 within the iteration cap): every particle weighs its
            # likelihood rather than none. At the shipped budgets no finger simplex meets
            # Eq. 3, so this is the usual case (BENCHMARKS.md, session 12).
            if not np.isfinite(log_w).any():
                log_w = f["log_likelihood"]
            est = particles[int(np.argmax(log_w))]
            kp = self.model.keypoints(est)
            if (
                previous is not None
                and np.linalg.norm(kp - previous, axis=1).mean() < c.alternation_tol_mm
            ):
                break
            previous = kp
        if c.refine_particles > 0:
            nfev += self._refine(obs, particles, log_w)
        if c.line_particles > 0:
            nfev += self._line_search(obs, particles, log_w)
        self.particles, self.log_weights = particles, log_w
        return nfev

    def _refine(self, obs, particles: np.ndarray, log_w: np.ndarray) -> int:
        """Joint refinement (beyond the paper, ``refine_particles``): one continuous NM
        over all 26 DOF from each of the best particles; a particle takes the result
        only where it scores better. Updates ``particles`` and ``log_w`` in place."""
        c = self.config
        best = np.argsort(-log_w, kind="stable")[: c.refine_particles]
        starts = particles[best]
        r = self._run(
            obs, starts, self._refine_simplices(starts), ALL, False, c.eps_global, c.max_iter_refine
        )
        better = r["log_likelihood"] > log_w[best]
        particles[best[better]] = r["state"][better]
        log_w[best[better]] = r["log_likelihood"][better]
        return int(r["nfev"].sum())

    def _line_search(self, obs, particles: np.ndarray, log_w: np.ndarray) -> int:
        """``line_particles``: the best particles scored at +-1..line_steps x line_step
        along each of the first ``line_directions`` ERROR_DIRECTIONS in turn; each moves
        to its best point where that scores better. Updates ``particles`` and ``log_w``
        in place."""
        c = self.config
        best = np.argsort(-log_w, kind="stable")[: c.line_particles]
        t = c.line_step * np.concatenate(
            [-np.arange(c.line_steps, 0, -1), np.arange(1, c.line_steps + 1)]
        )
        for d, b in itertools.product(ERROR_DIRECTIONS[: c.line_directions], best):
            states = np.repeat(particles[b][None], len(t), axis=0)
            turn = Rotation.from_rotvec(np.radians(t[:, None] * d[None, :3]))
            states[:, :3] = rotvecs_near(
                Rotation.from_rotvec(particles[b, :3]) * turn, states[:, :3]
            )
            states[:, 3:6] += t[:, None] * d[3:6]
            states[:, 6:] += np.radians(t[:, None] * d[6:])
            states = clip_to_limits(states)
            ll = self.score(obs, states)
            j = int(np.argmax(ll))
            if ll[j] > log_w[b]:
                particles[b], log_w[b] = states[j], ll[j]
        return c.line_directions * len(best) * len(t)

    def _band(self, silhouette: np.ndarray, r: int) -> np.ndarray:
        """0/1 mask of the pixels within r px of a silhouette (all if r is 0)."""
        if r <= 0:
            return np.ones_like(silhouette)
        disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        return cv2.dilate(silhouette, disk)

    def _polish(self, obs, est: np.ndarray, evaluator=None, band_px=None) -> tuple[np.ndarray, int]:
        """The output polish (``polish_output``): coordinate-wise continuous NM under the
        polish likelihood, on the foreground within ``polish_band_px`` of the estimate's
        silhouette, the global pose first, then each digit's 4 angles; a block's
        best search replaces the estimate where it scores better. Its random simplices
        come from a stream of its own (seeded by the tracker's seed and the frame), so
        the tracker's draws, and with them the track, are those of a run without it.
        ``evaluator`` and ``band_px`` override the polish likelihood and the band (for
        bench/likelihood_floor.py, which polishes under the tracking likelihood)."""
        c = self.config
        evaluator = self.polish_evaluator if evaluator is None else evaluator
        band_px = c.polish_band_px if band_px is None else band_px
        rng = np.random.default_rng([self.seed, self._frames_seen])
        if band_px > 0:
            band = self._band(self.projector.silhouette(est), band_px)
            obs = obs.with_foreground(obs.foreground & band)
        hidden_log = self.hidden_sample_log(evaluator, obs, self._frames_seen - 1)
        best = self.score(obs, est, evaluator=evaluator, hidden_log=hidden_log)[0]
        nfev = 1
        finger_steps = np.full(4, np.radians(c.polish_step_finger_deg))
        blocks = [(GLOBAL, self._global_steps(), True)]  # (free, steps, has a rotation)
        blocks += [(digit, finger_steps, False) for digit in DIGITS]
        for free, steps, rotation in blocks:
            starts = np.repeat(est[None], c.polish_simplices, axis=0)
            simplices = self._random_simplices(starts[:, free], steps, rng, rotation=rotation)
            simplices = np.clip(simplices, DOF_LOWER[free], DOF_UPPER[free])
            r = self._run(
                obs,
                starts,
                simplices,
                free,
                False,
                c.eps_continuous,
                c.max_iter_polish,
                evaluator=evaluator,
                hidden_log=hidden_log,
            )
            nfev += int(r["nfev"].sum())
            i = int(np.argmax(r["log_likelihood"]))
            if r["log_likelihood"][i] > best:
                est, best = r["state"][i], r["log_likelihood"][i]
        return est.copy(), nfev

    def _condensation(self, obs) -> int:
        """CONDENSATION (Isard & Blake): resample, predict with noise, weight."""
        c = self.config
        n = c.condensation_particles
        idx = self._draw(n, self.log_weights)
        x = self.particles[idx].copy()
        sigma = dof_scales(
            c.condensation_rot_deg,
            c.condensation_trans_mm,
            c.condensation_depth_mm,
            c.condensation_finger_deg,
        )
        x += self.rng.standard_normal(x.shape) * sigma
        x = clip_to_limits(x)
        self.particles = x
        self.log_weights = self.score(obs, x)
        return n
