"""All tracker knobs in one place, with the paper's defaults; loadable from JSON."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import _core

# Where the tracker departs from LikelihoodConfig's defaults (the paper's Sec. 5 terms).
# Orientation gating: an edge pixel counts only where the image gradient is within 30 deg
# of the sample normal. Clutter and the hand's own inner edges (a curled finger in front
# of the palm) then stop matching outline samples that cross them at an angle; measured
# on the paper table (BENCHMARKS.md: seven sequence runs, 6.18 px and 17.1 % lost frames
# against 7.13 px and 23.7 % ungated; single runs swing either way).
TRACKER_LIKELIHOOD_DEFAULTS = {"orientation_gating": True}

CONFIG_DIR = Path(__file__).resolve().parent / "configs"  # the shipped configurations
# How hidden edge samples may score (TrackerConfig.hidden_samples, tracker.hpp).
HIDDEN_SAMPLE_POLICIES = ("mean", "constant", "blend", "drop")


def dof_scales(rot_deg, trans_mm, depth_mm, finger_deg=None) -> np.ndarray:
    """A per-DOF scale in state units (rad, mm), from degrees and millimetres: the three
    rotation components, x and y translation, depth, then (unless finger_deg is None)
    the 20 finger angles. Simplex steps, noise and prior widths are all of this form."""
    scales = [np.radians(rot_deg)] * 3 + [trans_mm, trans_mm, depth_mm]
    if finger_deg is not None:
        scales += [np.radians(finger_deg)] * 20
    return np.array(scales, dtype=float)


@dataclass
class TrackerConfig:
    """Configuration of the MCNM tracker and of the CONDENSATION baseline.

    Angles in degrees and lengths in mm where the name says so.
    """

    method: str = "mcnm"  # "mcnm" or "condensation"
    # --- MCNM (Sec. 4, 5): 30 finger simplices, 10 global simplices ---
    finger_simplices: int = 30
    global_simplices: int = 10
    max_alternations: int = 3  # global stage + finger stage, repeated
    alternation_tol_mm: float = 1.0  # stop when the estimate's keypoints move less (mean)
    global_step_rot_deg: float = 4.0  # initial simplex size over g
    global_step_trans_mm: float = 6.0
    global_step_depth_mm: float = 12.0
    # How a simplex's rotation steps (global search, refinement, polish) apply to the
    # rotation vector r of its start: "rotvec" adds them to r's coordinates, where a
    # step perpendicular to r turns the hand by only 2 sin(|r|/2) / |r| of it (0.64 at
    # |r| = pi, the pose of an upright hand facing the camera, where every rendered
    # sequence lies); "tangent" turns the start's rotation by the step in the camera
    # frame, the same in every orientation. configs/paper_one_pass.json: "tangent" with
    # 3-deg steps, 3.75 -> 3.31 px over 25 tracks (palm_rotation 5.70 -> 3.61); fast.json
    # got worse with it alone (session 16) and better with it and paper_one_pass's later
    # additions together (session 26); the default was not measured with it (BENCHMARKS.md).
    rotation_steps: str = "rotvec"
    # Initial finger simplex (the importance function): "samples" = 20 samples of Psi drawn
    # from the particle's finger_neighbours nearest (wide exploration along the manifold);
    # "principal" = steps along the local principal directions of those neighbours.
    finger_simplex: str = "samples"
    finger_neighbours: int = 3000  # k nearest samples of Psi around the particle's theta
    # Beyond the paper: the last finger_wide_simplices of the finger simplices ("samples"
    # only) draw their vertices from the finger_wide_neighbours nearest samples instead
    # (0: from all of Psi). A track whose fingers lag behind a fast curl sits far outside
    # its 3000 nearest samples of the truth (80-140 deg away in 20-D on the paper sequence),
    # and a few simplices spanning half of Psi let the search jump back. Drawing from all
    # of Psi tracked worse (palm_rotation seed 3: 4.00 -> 8.35 px; BENCHMARKS.md, session 15).
    finger_wide_simplices: int = 0
    finger_wide_neighbours: int = 20000
    # Beyond the paper: the finger_predicted_simplices local simplices just before the
    # wide ones ("samples" only) draw their vertices around theta + the last frame-to-
    # frame change of the search's estimate (vertex 0 stays the particle's theta). A fast
    # curl moves the truth ~13 deg (20-D) a frame on the paper sequence and the track
    # falls behind; these simplices look where the fingers are going. Measured and off
    # everywhere: 5 of paper_one_pass.json's 30 gave 3.39 px / 1.2 % lost against
    # 3.31 / 0.9 over 25 tracks (BENCHMARKS.md, session 17); 2 of fast.json's 10, 50
    # tracks with two sets of random draws: 3.32 and 3.49 px against fast's 3.43-3.46,
    # luck (BENCHMARKS.md, Tracker, session 33).
    finger_predicted_simplices: int = 0
    # Beyond the paper: the finger_tilt_simplices local simplices just before the
    # predicted ones start from their global pose turned out of the image plane (about
    # a random axis in the camera's x-y plane through the hand's root) by
    # finger_tilt_deg, so that the finger search refits theta under a tilt the
    # alternation cannot reach: a tilted palm with compensating flexion is a joint mode
    # in which each stage holds the other's wrong half fixed. Measured and off
    # everywhere: 5 of paper_one_pass.json's 30 at 12 deg gave 3.63 px / 3.1 % lost
    # against 3.69 / 3.2 on the 50 held-out tracks and 3.30 / 1.4 against 3.39 / 1.7 on
    # seeds 0-4, within the noise; palm_rotation gained, fast_fingers lost
    # (BENCHMARKS.md, session 23). 2 of fast.json's 10: 3.32 px against 3.43-3.46 over
    # 50 tracks, better in 27, and with 2 predicted ones too 3.44 (session 33): luck.
    finger_tilt_simplices: int = 0
    finger_tilt_deg: float = 12.0
    finger_step_scale: float = 1.0  # "principal": simplex steps in local standard deviations
    finger_min_step_deg: float = 2.0  # "principal": smallest step
    eps_discrete: float = 1e-3  # Eq. 3 for NM^d (rad^2 summed over vertices)
    eps_continuous: float = 1e-5  # Eq. 3 for NM^c (stricter, Sec. 3.2)
    eps_global: float = 1e-3  # Eq. 3 for the global search (mixed rad / mm units)
    max_iter_discrete: int = 40
    max_iter_continuous: int = 60
    max_iter_global: int = 60
    adaptive_coefficients: bool = True  # Gao & Han's NM coefficients for high dimension
    # Beyond the paper: each finger search (NM^d and NM^c) ends where Nelder-Mead would
    # shrink, i.e. where both contractions failed, instead of shrinking the simplex.
    # With the adaptive coefficients a shrink moves each vertex only 1/n of the way to
    # the best one and costs n = 20 evaluations: up to a third of the finger search's
    # evaluations went to shrinks. Measured and off everywhere: paper_one_pass.json
    # runs at ~10 frames/s instead of ~7.5-8 with it, but gave 3.89 px / 4.5 % lost
    # against 3.69 / 3.2 on the 50 held-out tracks; the same for every stage lost the
    # palm's rotation (palm_rotation 3.17 -> 5.26 px over 4 tracks; BENCHMARKS.md,
    # session 23).
    finger_stop_at_shrink: bool = False
    # Particle weights p(z|x)^(1/T); T = 1 is the paper's p(z|x). With T = 1 a frame's
    # particles differ by tens to hundreds of log units, one takes all the weight and the
    # next frame restarts every simplex from it; T = 30 keeps several hypotheses alive
    # (15 tracks at the paper's search budget: 4.20 px / 4.8 % lost against 5.11 / 9.9 % at T = 1;
    # BENCHMARKS.md, session 11).
    weight_temperature: float = 30.0
    predict_velocity: bool = False  # damped constant-velocity prediction of g (beyond the paper)
    velocity_damping: float = 0.7
    use_feasible_space: bool = True  # False: the "without Psi" ablation (NM^c over theta)
    # Beyond the paper: > 0 adds to Psi a copy of every glove sample with each finger's
    # DIP flexion set to this times its PIP flexion (2/3 is the biomechanical coupling);
    # the recordings' DIP sensors read almost no flexion, so Psi holds no fist
    # (glove.couple_dip). Recordings only: the synthetic fallback set is left as it is.
    # Off everywhere: with 2/3 on paper_one_pass.json the fist tracks gained (3.90 ->
    # 3.65 px) and the glove-driven ones lost (fast_fingers 2.76 -> 3.29), 3.37 px
    # against 3.09 over 13 tracks (BENCHMARKS.md, session 17).
    feasible_dip_coupling: float = 0.0
    two_stage: bool = True  # False: the "NM^c only" ablation (continuous search from Psi starts)
    estimate: str = "best"  # "best" particle or weighted "mean" (rotations averaged properly)
    # Beyond the paper: joint refinement. After the alternation, the best
    # ``refine_particles`` particles each get one continuous NM over all 26 DOF at once
    # (a randomly rotated simplex with these steps, at most ``max_iter_refine``
    # iterations), kept where it scores better. The alternation holds g or theta fixed
    # and cannot leave an optimum where rotation, depth and finger errors compensate
    # each other in the image. The steps are wide on purpose: small ones (2 deg, 3 mm,
    # 8 mm, 4 deg) polish the particle in its own basin and tracked worse; these are the
    # best of four sizes (fast.json + 2 refined particles, 15 tracks: 5.48 -> 4.49 px;
    # BENCHMARKS.md, session 12). 0 = off, the paper's tracker (configs/*.json turn it on).
    refine_particles: int = 0
    max_iter_refine: int = 150
    refine_step_rot_deg: float = 15.0
    refine_step_trans_mm: float = 15.0
    refine_step_depth_mm: float = 40.0
    refine_step_finger_deg: float = 20.0
    # Beyond the paper: line searches along the tracker's typical errors (the
    # tracker's ERROR_DIRECTIONS; the first is a farther hand with straighter fingers;
    # BENCHMARKS.md, Tracker, session 24). After the refinement the best
    # ``line_particles`` particles are scored at ``line_steps`` points each way along
    # each of the first ``line_directions`` directions, ``line_step`` apart (units of
    # a direction: ~0.4 mm of depth and ~0.1-0.3 deg per finger flexion along the
    # first), and move to the best point where it scores better. 0 = off; 2 in
    # paper_one_pass.json (50 held-out tracks: 3.69 -> 3.49 px, better in 36). There
    # it pairs with "likelihood": {"edge_inset_px": 0.5}, under which the likelihood
    # peaks at the true depth: the line search then moves particles towards the truth
    # rather than towards the edge term's farther hand (on tracks that are not
    # clutter-heavy, see clutter_reference; 110 tracks: 3.44 -> 3.24 px, better in 66;
    # BENCHMARKS.md, Tracker, session 25).
    line_particles: int = 0
    line_directions: int = 1
    line_steps: int = 6
    line_step: float = 10.0
    # Beyond the paper: polish of the reported estimate (``polish_output``). The search's
    # likelihood keeps the silhouette term weak (sigma_s 0.025): with a strong one the
    # particles slide into a closer hand with more curled fingers that fills the same
    # silhouette (fist and palm_rotation were lost). Near the track, though, a strong
    # silhouette term pulls the fingertips onto the image, where the weak one leaves
    # optima ~4.8 px off that score as high as the truth's (BENCHMARKS.md, session 14).
    # So each frame's estimate is polished under ``likelihood`` with ``polish_likelihood``
    # over it: continuous NM over the global pose (global_step_* steps), then over each
    # digit's 4 angles in turn, ``polish_simplices`` searches per block, each kept where
    # it scores better (15 iterations: ~440 evaluations a frame; 40 gained another 0.07 px
    # over 25 tracks for 2.7x the cost). Only the output changes: the particles, their
    # weights and the foreground region follow the unpolished estimate, and the polish
    # draws its random simplices from its own stream, so a track's search is the same with
    # or without it.
    polish_output: bool = False
    polish_likelihood: dict = field(default_factory=lambda: {"sigma_s": 0.00625})
    polish_simplices: int = 2
    max_iter_polish: int = 15
    polish_step_finger_deg: float = 10.0
    # The polish's silhouette term sees the foreground only this close to the search's
    # estimate: skin-coloured clutter farther off would pull the strong term's hand
    # towards it (0: all of the frame's foreground).
    polish_band_px: int = 12
    # The polish trusts the foreground only where the skin model separates the hand from
    # its surroundings: on frame 0 at least this fraction of the foreground in the band
    # around the initial pose's silhouette must lie on it, else the track is not
    # polished (nor is one with foreground "mog2"). Eight rendered sequences: at 0.62
    # and 0.74 the polish made the output worse, at >= 0.78 better; the 25 benchmark
    # tracks range 0.62-0.89.
    polish_min_precision: float = 0.75
    # Beyond the paper: each reported state averaged with its two neighbours, weights
    # (1/4, 1/2, 1/4), rotations on SO(3) (handtrack.smoothing). One frame of latency;
    # the search never sees the smoothed states. Over 25 tracks: paper_one_pass 3.87 ->
    # 3.75 px (BENCHMARKS.md, session 16), these defaults 4.25 -> 4.05 px, better in 25
    # of 25 (session 17). Applied by handtrack.pipeline.track (the ``handtrack track``
    # command); Tracker.step returns the unsmoothed estimate.
    smooth_output: bool = True
    # Beyond the paper, off (1): N independent trackers (seeds seed + 1000 i) and, per
    # frame, the estimate of the likeliest (handtrack.ensemble). N times the evaluations,
    # stepped side by side on the cores.
    ensemble: int = 1
    # How hidden edge samples score (cpp/include/handtrack/tracker.hpp): "mean" of the
    # visible ones, "constant" = what a random sample scores on this frame, "blend" =
    # hidden_blend x the mean + (1 - hidden_blend) x that constant, or "drop" as in the
    # paper (which favours poses that show more outline). Over 50 tracks (BENCHMARKS.md,
    # Tracker, sessions 33-34), fast.json with "mean" 3.43-3.46 px, "constant" 4.20,
    # "blend" 3.17-3.33 (three random draws; hidden_blend 0.25: 3.27, 0.75: 3.41).
    # "blend" in every shipped configuration; the default stays "mean" (the paper's
    # schedule was not tracked with "blend").
    hidden_samples: str = "mean"
    hidden_blend: float = 0.5  # "blend": the visible mean's weight, in [0, 1]
    # The policy on a track whose frame 0 fails polish_min_precision (clutter_likelihood
    # on): "" = hidden_samples. "blend" loses such tracks for good (paper seed 3: 3.5-
    # 6.6 px with "mean" at four random draws, 37-60 px with "blend"; session 34), so the
    # shipped configurations keep "mean" there.
    clutter_hidden_samples: str = ""
    # Temporal prior around each search's start (beyond the paper); 0 turns a group off.
    prior_rot_deg: float = 0.0
    prior_trans_mm: float = 0.0
    prior_finger_deg: float = 0.0
    # --- CONDENSATION baseline ---
    condensation_particles: int = 5000
    condensation_rot_deg: float = 2.0
    condensation_trans_mm: float = 4.0
    condensation_depth_mm: float = 8.0
    condensation_finger_deg: float = 4.0
    # --- observation model ---
    num_samples: int = 200  # K edge samples
    circle_points: int = 16  # each cap circle projected as this polygon (4..64); the most
    circle_tolerance_px: float = 0.25  # > 0: fewer points where the polygon stays this close
    # The search's silhouette XOR from every silhouette_row_step-th image row, times
    # the step (1: every row, the paper's). 2 halves the silhouette's cost for an
    # estimate of the XOR (BENCHMARKS.md, Tracker, session 24). The output polish,
    # whose silhouette term is 16x stronger, and the masks (the skin model's label,
    # the polish's band, outputs) always use every row. 4 in paper_one_pass.json
    # (~1.08x a frame; 50 held-out tracks: 3.69 -> 3.73 px, within the noise).
    silhouette_row_step: int = 1
    # "skin" (learned from frame 0), "mog2", or "skin_static": skin pixels that differ
    # from frame 0 by more than background_threshold grey levels in some channel (a
    # static camera: skin-coloured clutter stays put), except within background_margin_px
    # of the initial pose's silhouette, where frame 0 shows the hand, not the background.
    # A moving camera makes every pixel differ: plain skin again. Measured with
    # paper_one_pass (BENCHMARKS.md, session 18): 50 tracks 3.59 -> 3.52 px (better in
    # 25), 7 held-out clutter-heavy paper tracks 7.62 -> 5.13 px (better in 6); fast.json
    # got worse (20 tracks: 3.66 -> 4.17 px, better in 5), so it stays off. Where the
    # hand passes over background of its own colour, its own pixels drop out too.
    foreground: str = "skin"
    background_threshold: float = 30.0
    background_margin_px: int = 10
    # Foreground kept this close to the last estimate's box (0: all of the frame). 12 in
    # fast.json: 3.54 px against 3.43 over 50 tracks, better in 20 (BENCHMARKS.md,
    # Tracker, session 33).
    foreground_roi_margin_px: float = 30.0
    # What the relative silhouette term divides the XOR area by: "foreground" = the
    # frame's foreground area |F| (the default); "estimate" = the last estimate's model
    # area, which skin-coloured clutter in F does not inflate (beyond the paper). Measured
    # with "likelihood": {"silhouette_linear": true, "sigma_s": 0.00625}: on the four
    # tracks whose foreground is mostly clutter (paper seeds 3, 6, 9, fast_fingers seed 4)
    # 3.50 / 10.85 / 3.48 / 2.74 -> 4.68 / 4.66 / 5.85 / 3.69 px, better only where the
    # track was lost; 8 clean tracks got worse (3.08 -> 3.60 px, better in 3). Off
    # (BENCHMARKS.md, session 18).
    silhouette_reference: str = "foreground"
    # LikelihoodConfig fields over ``likelihood`` for the search of a track whose frame 0
    # fails polish_min_precision (the foreground near the hand is mostly skin-coloured
    # clutter); such a track also divides the XOR by the last estimate's model area, as
    # silhouette_reference "estimate" does. Empty: off (beyond the paper). Measured with
    # {"silhouette_linear": true, "sigma_s": 0.00625} on 9 of the 10 such tracks in 190
    # renderings (paper seeds 3, 6, 9, 35, 53, 68, 89, 97, fast_fingers seed 4): 6.62 ->
    # 5.67 px and 195 -> 163 lost frames, but better in only 3 of 9 (two lost tracks
    # recovered: paper 6 10.85 -> 4.66, paper 97 15.33 -> 3.28 px); BENCHMARKS.md,
    # session 18. Clean tracks are unchanged by construction.
    clutter_likelihood: dict = field(default_factory=dict)
    # What such a clutter-heavy track divides the XOR by: "estimate" (the last
    # estimate's model area, as above) or "foreground" (|F|, as a clean track does).
    # paper_one_pass.json: {"edge_inset_px": 0} with "foreground", so that a clutter-
    # heavy track searches under the paper's edge term, exactly as without the inset:
    # on the 12 such tracks measured the inset was worse in 10 (BENCHMARKS.md, Tracker,
    # session 25). With "estimate" and the default silhouette term (not the linear one
    # above) a foreground 3x the hand's area pulls the hand off within frames.
    clutter_reference: str = "estimate"
    # LikelihoodConfig fields, over TRACKER_LIKELIHOOD_DEFAULTS (a field left out keeps
    # the tracker's default, not LikelihoodConfig's).
    likelihood: dict = field(default_factory=lambda: dict(TRACKER_LIKELIHOOD_DEFAULTS))
    cues: dict = field(default_factory=dict)  # CueConfig fields
    # --- track quality ---
    lost_quality: float = 0.5  # quality (silhouette F2 score, 0..1) below this: lost
    threads: int = 0  # 0: all cores
    glove_data: str | None = (
        None  # folder of glove recordings (None: bundled search, else synthetic)
    )

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        def number(v):
            return isinstance(v, (int, float)) and not isinstance(v, bool)

        def integer(v):
            return isinstance(v, int) and not isinstance(v, bool)

        def check(cond, name, expected):
            if not cond:
                raise ValueError(f"config: {name} must be {expected}, got {getattr(self, name)!r}")

        check(self.method in ("mcnm", "condensation"), "method", "'mcnm' or 'condensation'")
        check(self.estimate in ("best", "mean"), "estimate", "'best' or 'mean'")
        check(
            self.rotation_steps in ("rotvec", "tangent"),
            "rotation_steps",
            "'rotvec' or 'tangent'",
        )
        check(
            self.finger_simplex in ("samples", "principal"),
            "finger_simplex",
            "'samples' or 'principal'",
        )
        check(
            self.foreground in ("skin", "mog2", "skin_static"),
            "foreground",
            "'skin', 'mog2' or 'skin_static'",
        )
        check(
            number(self.background_threshold) and 0 <= self.background_threshold <= 255,
            "background_threshold",
            "in [0, 255] grey levels",
        )
        check(
            integer(self.background_margin_px) and 0 <= self.background_margin_px <= 1000,
            "background_margin_px",
            "an integer number of pixels in [0, 1000]",
        )
        check(
            self.silhouette_reference in ("foreground", "estimate"),
            "silhouette_reference",
            "'foreground' or 'estimate'",
        )
        check(
            self.clutter_reference in ("foreground", "estimate"),
            "clutter_reference",
            "'foreground' or 'estimate'",
        )
        check(
            self.hidden_samples in HIDDEN_SAMPLE_POLICIES,
            "hidden_samples",
            "'mean', 'constant', 'blend' or 'drop'",
        )
        check(
            self.clutter_hidden_samples in ("", *HIDDEN_SAMPLE_POLICIES),
            "clutter_hidden_samples",
            "'' (as hidden_samples), 'mean', 'constant', 'blend' or 'drop'",
        )
        check(
            number(self.hidden_blend) and 0 <= self.hidden_blend <= 1,
            "hidden_blend",
            "a number in [0, 1]",
        )
        for name in ("prior_rot_deg", "prior_trans_mm", "prior_finger_deg"):
            v = getattr(self, name)
            check(
                number(v) and v >= 0,
                name,
                "a non-negative number (0: no prior)",
            )
        for name in (
            "finger_simplices",
            "global_simplices",
            "max_alternations",
            "finger_neighbours",
            "max_iter_discrete",
            "max_iter_continuous",
            "max_iter_global",
            "max_iter_refine",
            "polish_simplices",
            "max_iter_polish",
            "condensation_particles",
        ):
            v = getattr(self, name)
            check(
                integer(v) and 1 <= v <= 1_000_000,
                name,
                "a positive integer",
            )
        check(self.finger_neighbours >= 20, "finger_neighbours", "at least 20")
        check(
            integer(self.finger_wide_neighbours)
            and (self.finger_wide_neighbours == 0 or 20 <= self.finger_wide_neighbours <= 10**9),
            "finger_wide_neighbours",
            "0 (all of Psi) or an integer of at least 20",
        )
        check(
            integer(self.finger_wide_simplices)
            and 0 <= self.finger_wide_simplices <= self.finger_simplices,
            "finger_wide_simplices",
            "an integer in [0, finger_simplices]",
        )
        check(
            integer(self.finger_predicted_simplices)
            and 0 <= self.finger_predicted_simplices
            and self.finger_predicted_simplices + self.finger_wide_simplices
            <= self.finger_simplices,
            "finger_predicted_simplices",
            "an integer in [0, finger_simplices - finger_wide_simplices]",
        )
        check(
            integer(self.finger_tilt_simplices)
            and 0 <= self.finger_tilt_simplices
            and self.finger_tilt_simplices
            + self.finger_predicted_simplices
            + self.finger_wide_simplices
            <= self.finger_simplices,
            "finger_tilt_simplices",
            "an integer in [0, finger_simplices - finger_wide_simplices"
            " - finger_predicted_simplices]",
        )
        check(
            number(self.finger_tilt_deg) and 0 < self.finger_tilt_deg <= 90,
            "finger_tilt_deg",
            "a number in (0, 90]",
        )
        check(
            self.finger_predicted_simplices == 0 or self.finger_simplex == "samples",
            "finger_predicted_simplices",
            '0 unless finger_simplex is "samples"',
        )
        check(
            self.finger_wide_simplices == 0 or self.finger_simplex == "samples",
            "finger_wide_simplices",
            '0 unless finger_simplex is "samples" (wide simplices draw samples of Psi)',
        )
        check(
            integer(self.line_particles) and 0 <= self.line_particles <= self.finger_simplices,
            "line_particles",
            "an integer in [0, finger_simplices] (0: no line search)",
        )
        check(
            integer(self.line_directions) and 1 <= self.line_directions <= 3,
            "line_directions",
            "an integer in [1, 3]",
        )
        check(integer(self.line_steps) and 1 <= self.line_steps <= 100, "line_steps", "in [1, 100]")
        check(number(self.line_step) and 0 < self.line_step <= 1000, "line_step", "in (0, 1000]")
        check(
            integer(self.refine_particles) and 0 <= self.refine_particles <= self.finger_simplices,
            "refine_particles",
            "an integer in [0, finger_simplices] (0: no joint refinement)",
        )
        for name in (
            "alternation_tol_mm",
            "global_step_rot_deg",
            "global_step_trans_mm",
            "global_step_depth_mm",
            "refine_step_rot_deg",
            "refine_step_trans_mm",
            "refine_step_depth_mm",
            "refine_step_finger_deg",
            "polish_step_finger_deg",
            "finger_step_scale",
            "finger_min_step_deg",
            "eps_discrete",
            "eps_continuous",
            "eps_global",
            "weight_temperature",
            "condensation_rot_deg",
            "condensation_trans_mm",
            "condensation_depth_mm",
            "condensation_finger_deg",
        ):
            v = getattr(self, name)
            check(
                number(v) and 0 < v < 1e6,
                name,
                "a positive number",
            )

        for name in (
            "adaptive_coefficients",
            "predict_velocity",
            "use_feasible_space",
            "two_stage",
            "polish_output",
            "smooth_output",
            "finger_stop_at_shrink",
        ):
            check(isinstance(getattr(self, name), bool), name, "true or false")
        check(
            self.glove_data is None or isinstance(self.glove_data, str),
            "glove_data",
            "a folder path (string) or null",
        )
        check(
            number(self.velocity_damping) and 0 <= self.velocity_damping <= 1,
            "velocity_damping",
            "in [0, 1]",
        )
        check(
            isinstance(self.foreground_roi_margin_px, (int, float))
            and 0 <= self.foreground_roi_margin_px <= 10000,
            "foreground_roi_margin_px",
            "a number of pixels in [0, 10000]",
        )
        check(
            number(self.lost_quality) and 0 <= self.lost_quality <= 1, "lost_quality", "in [0, 1]"
        )
        check(
            integer(self.num_samples) and 64 <= self.num_samples <= 5000,
            "num_samples",
            "an integer in [64, 5000]",
        )
        check(
            integer(self.circle_points) and 4 <= self.circle_points <= 64,
            "circle_points",
            "an integer in [4, 64]",
        )
        check(
            number(self.circle_tolerance_px) and 0 <= self.circle_tolerance_px <= 100,
            "circle_tolerance_px",
            "a number of pixels in [0, 100] (0: always circle_points)",
        )
        check(
            integer(self.silhouette_row_step) and 1 <= self.silhouette_row_step <= 8,
            "silhouette_row_step",
            "an integer in [1, 8] (1: every row)",
        )
        check(
            integer(self.threads) and 0 <= self.threads <= 1024,
            "threads",
            "an integer in [0, 1024] (0: all cores)",
        )
        for name in ("likelihood", "polish_likelihood", "clutter_likelihood"):
            check(
                isinstance(getattr(self, name), dict), name, "an object of LikelihoodConfig fields"
            )
        check(isinstance(self.cues, dict), "cues", "an object of CueConfig fields")
        check(
            integer(self.polish_band_px) and 0 <= self.polish_band_px <= 1000,
            "polish_band_px",
            "an integer number of pixels in [0, 1000] (0: no band)",
        )
        check(
            integer(self.ensemble) and 1 <= self.ensemble <= 16,
            "ensemble",
            "an integer number of trackers in [1, 16]",
        )
        check(
            number(self.polish_min_precision) and 0 <= self.polish_min_precision <= 1,
            "polish_min_precision",
            "in [0, 1]",
        )
        check(
            number(self.feasible_dip_coupling) and 0 <= self.feasible_dip_coupling <= 2,
            "feasible_dip_coupling",
            "in [0, 2] (0: Psi as recorded)",
        )
        self.likelihood_config()  # validates the field names and values
        self.polish_likelihood_config()
        self.clutter_likelihood_config()
        self.cue_config()

    def _likelihood_over(self, name: str, overrides: dict) -> _core.LikelihoodConfig:
        """``overrides`` over ``likelihood`` over TRACKER_LIKELIHOOD_DEFAULTS; errors name
        the field ``name``."""
        fields = {**TRACKER_LIKELIHOOD_DEFAULTS, **self.likelihood, **overrides}
        return _apply(_core.LikelihoodConfig(), fields, name)

    def likelihood_config(self) -> _core.LikelihoodConfig:
        return self._likelihood_over("likelihood", {})

    def clutter_likelihood_config(self) -> _core.LikelihoodConfig:
        """The search's likelihood on clutter-heavy tracks: ``clutter_likelihood`` over
        ``likelihood``."""
        return self._likelihood_over("clutter_likelihood", self.clutter_likelihood)

    def polish_likelihood_config(self) -> _core.LikelihoodConfig:
        """The output polish's likelihood: ``polish_likelihood`` over ``likelihood``."""
        return self._likelihood_over("polish_likelihood", self.polish_likelihood)

    def cue_config(self) -> _core.CueConfig:
        return _apply(_core.CueConfig(), self.cues, "cues")

    def prior_sigma(self):
        """(26,) temporal prior std (rad, mm; 0 = none), or None when every group is off."""
        if not (self.prior_rot_deg or self.prior_trans_mm or self.prior_finger_deg):
            return None
        return dof_scales(
            self.prior_rot_deg, self.prior_trans_mm, self.prior_trans_mm, self.prior_finger_deg
        )

    def projection_config(self) -> _core.ProjectionConfig:
        p = _core.ProjectionConfig()
        p.num_samples = self.num_samples
        p.circle_points = self.circle_points
        p.circle_tolerance_px = float(self.circle_tolerance_px)
        p.silhouette_row_step = self.silhouette_row_step
        return p

    @classmethod
    def from_dict(cls, d: dict, source: str = "config") -> TrackerConfig:
        if not isinstance(d, dict):
            raise ValueError(f"{source}: expected a JSON object")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"{source}: unknown key(s) {', '.join(unknown)}")
        try:
            return cls(**d)
        except (TypeError, ValueError) as e:
            raise ValueError(f"{source}: {e}") from None

    @classmethod
    def from_file(cls, path) -> TrackerConfig:
        """A JSON file of TrackerConfig fields. ``"base"``: the configuration it starts
        from (a shipped one's name, or a file's path relative to this file's folder),
        whose fields it replaces; see :func:`read_config_dict`."""
        return cls.from_dict(read_config_dict(path), source=str(path))

    @classmethod
    def load(cls, spec) -> TrackerConfig:
        """A configuration shipped with the package by name (:func:`shipped_configs`),
        else a JSON file's path."""
        return cls.from_file(config_path(spec))

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def replace(self, **changes) -> TrackerConfig:
        return dataclasses.replace(self, **changes)


def shipped_configs() -> list[str]:
    """Names of the configurations in the package's configs/ folder (README, "Which
    configuration"); the repository's top-level configs/ is a link to it."""
    return sorted(p.stem for p in CONFIG_DIR.glob("*.json"))


def config_path(spec) -> Path:
    """The JSON file of a configuration: a shipped one's by name, else ``spec`` itself."""
    name = str(spec)
    if name in shipped_configs():
        return CONFIG_DIR / f"{name}.json"
    path = Path(spec)
    if not path.exists() and path.suffix != ".json":
        raise ValueError(
            f"config: {name!r} is neither a file nor a shipped configuration "
            f"({', '.join(shipped_configs())})"
        )
    return path


# Fields that hold a dict of another config's fields (likelihood, cues, ...): a file's
# entries go over its base's one by one, so {"base": "fast", "likelihood":
# {"sigma_e_px": 3.0}} keeps fast's edge inset and edge table.
_DICT_FIELDS = tuple(f.name for f in dataclasses.fields(TrackerConfig) if f.type == "dict")


def read_config_dict(path, _chain: tuple = ()) -> dict:
    """A config file's fields with its ``"base"`` chain resolved: the base's fields, then
    this file's over them (dict-valued fields such as ``likelihood`` merged entry by
    entry). The base is a shipped configuration's name or a path relative to the
    file's folder, and may have a base of its own."""
    from .io import read_json

    path = Path(path)
    d = read_json(path, "config file")
    if not isinstance(d, dict) or "base" not in d:
        return d
    d = dict(d)
    base = d.pop("base")
    if not isinstance(base, str) or not base:
        raise ValueError(f"{path}: base must be a configuration's name or a file's path")
    base_path = config_path(base) if base in shipped_configs() else path.parent / base
    chain = (*_chain, path.resolve())
    if base_path.resolve() in chain:
        raise ValueError(f"{path}: base {base!r} leads back to {base_path} (a loop)")
    if not base_path.exists():
        raise ValueError(
            f"{path}: base {base!r} is neither a shipped configuration "
            f"({', '.join(shipped_configs())}) nor a file ({base_path})"
        )
    merged = read_config_dict(base_path, chain)
    if not isinstance(merged, dict):
        raise ValueError(f"config file: {base_path} (the base of {path}): expected a JSON object")
    for key, value in d.items():
        if key in _DICT_FIELDS and isinstance(value, dict) and isinstance(merged.get(key), dict):
            value = {**merged[key], **value}
        merged[key] = value
    return merged


def _apply(obj, fields: dict, what: str):
    for k, v in fields.items():
        if k.startswith("_") or not hasattr(obj, k):
            raise ValueError(f"config: unknown {what} field {k!r}")
        try:
            setattr(obj, k, v)
        except TypeError:
            raise ValueError(f"config: {what}.{k} has the wrong type: {v!r}") from None
    if hasattr(obj, "validate"):
        try:
            obj.validate()
        except ValueError as e:
            raise ValueError(f"config: {what}: {e}") from None
    return obj
