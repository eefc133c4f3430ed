"""Several independent trackers of one video, reported by their medoid (beyond the paper).

A track of the paper's tracker is chaotic: the same frames tracked with other random
draws lose the hand in other places (BENCHMARKS.md, Tracker, session 29). So
``TrackerConfig.ensemble`` = N runs N trackers side by side, member i with seed
``seed + 1000 i``, each with its own particles, and reports on every frame the
estimate of the member whose 2-D keypoints lie nearest the others' (the medoid:
the least summed mean keypoint distance; of two members, the one of higher
likelihood). A member that has lost the hand is
outvoted while the others agree. The members never see each other's estimates, so
member i tracks exactly as a single tracker with its seed would. (Handing the
medoid's particles to members far from it was measured and dropped: BENCHMARKS.md,
Tracker, session 31.) N times the evaluations of one tracker.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .tracker import FrameEstimate, Tracker

MEMBER_SEED_STRIDE = 1000  # member i's seed is seed + MEMBER_SEED_STRIDE * i


def keypoint_distances(keypoints_px: np.ndarray) -> np.ndarray:
    """(N, K, 2) keypoints of N estimates -> (N, N) mean keypoint distances (px)."""
    kp = np.asarray(keypoints_px, dtype=float)
    if kp.ndim != 3 or kp.shape[0] < 1 or kp.shape[2] != 2:
        raise ValueError(f"keypoints_px: expected (N, K, 2) with N >= 1, got {kp.shape}")
    return np.linalg.norm(kp[:, None] - kp[None, :], axis=-1).mean(axis=-1)


def medoid(keypoints_px: np.ndarray, scores=None) -> tuple[int, float]:
    """(N, K, 2) keypoints of N estimates -> (index of the medoid, its mean distance
    to the others in px). Ties go to the highest of ``scores`` (N,) where given, then
    to the lowest index; one estimate is its own medoid at distance 0. Two estimates
    always tie, so with two members the better-scoring one is reported."""
    totals = keypoint_distances(keypoints_px).sum(axis=1)
    n = len(totals)
    if scores is None:
        scores = np.zeros(n)
    scores = np.asarray(scores, dtype=float)
    if scores.shape != (n,) or np.isnan(scores).any():
        raise ValueError(f"scores: expected ({n},) numbers without NaN, got {scores}")
    best = int(np.lexsort((np.arange(n), -scores, totals))[0])
    return best, float(totals[best] / max(n - 1, 1))


class EnsembleTracker:
    """N :class:`Tracker` members with seeds ``seed + 1000 i``; ``step`` returns the
    medoid member's estimate, with ``nfev`` summed over the members and
    ``ensemble_spread_px`` (the medoid's mean keypoint distance to the others) set."""

    def __init__(self, model, camera, config, feasible, seed: int = 0):
        n = config.ensemble
        self.camera, self.model = camera, model
        self.members = [
            Tracker(model, camera, config, feasible, seed=seed + MEMBER_SEED_STRIDE * i)
            for i in range(n)
        ]

    def initialise(self, frame: np.ndarray, state: np.ndarray) -> None:
        for member in self.members:
            member.initialise(frame, state)

    def step(self, frame: np.ndarray) -> FrameEstimate:
        estimates = [member.step(frame) for member in self.members]
        keypoints = np.stack(
            [self.camera.project(self.model.keypoints(e.state)) for e in estimates]
        )
        pick, spread = medoid(keypoints, [e.log_likelihood for e in estimates])
        return replace(
            estimates[pick],
            nfev=sum(e.nfev for e in estimates),
            ensemble_member=pick,
            ensemble_spread_px=spread,
        )


def make_tracker(model, camera, config, feasible, seed: int = 0):
    """A :class:`Tracker`, or an :class:`EnsembleTracker` where ``config.ensemble`` > 1."""
    if config.ensemble > 1:
        return EnsembleTracker(model, camera, config, feasible, seed=seed)
    return Tracker(model, camera, config, feasible, seed=seed)
