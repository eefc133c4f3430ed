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

The members step side by side, one Python thread each. On its own a member keeps a
2-core machine only ~80 % busy (its Python bookkeeping runs on one core, and its
smallest stages, a few simplices each, do not fill two), and another member's search
fills those gaps. Threads change no result: a member's searches give the same answer
on any number of threads, so the side-by-side members track exactly as they would
one after another (``concurrent=False``).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace

import numpy as np

from .tracker import FrameEstimate, Tracker, single_threaded_blas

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


def member_threads(threads: int, members: int) -> int:
    """The search threads of each of ``members`` side-by-side members, of ``threads``
    (0: every core this process may use). On 2 cores fast_pair ran 1.14x as fast with
    its two members side by side on one thread each as with them in turn on two each,
    but only 1.09x side by side on two each: four busy threads on two cores get in
    each other's way (BENCHMARKS.md, Tracker, session 32)."""
    if threads <= 0:
        threads = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 0
        threads = threads or os.cpu_count() or 1
    return max(1, threads // members)


class EnsembleTracker:
    """N :class:`Tracker` members with seeds ``seed + 1000 i``; ``step`` returns the
    medoid member's estimate, with ``nfev`` summed over the members and
    ``ensemble_spread_px`` (the medoid's mean keypoint distance to the others) set.
    ``concurrent``: the members step in threads of their own (the default), else one
    after another (same results; bench/frame_profile.py times stages that way)."""

    def __init__(self, model, camera, config, feasible, seed: int = 0, concurrent: bool = True):
        n = config.ensemble
        self.camera, self.model = camera, model
        if concurrent:
            config = config.replace(threads=member_threads(config.threads, n))
        self.members = [
            Tracker(model, camera, config, feasible, seed=seed + MEMBER_SEED_STRIDE * i)
            for i in range(n)
        ]
        self._pool = ThreadPoolExecutor(n, thread_name_prefix="ensemble") if concurrent else None

    def _each(self, call) -> list:
        """``call(member)`` for every member, side by side where concurrent."""
        if self._pool is None:
            return [call(member) for member in self.members]
        # Every member limits BLAS to one thread while it steps, and that limit is
        # process-wide: hold it here, so that no member's exit lifts another's.
        with single_threaded_blas():
            return list(self._pool.map(call, self.members))

    def initialise(self, frame: np.ndarray, state: np.ndarray) -> None:
        self._each(lambda member: member.initialise(frame, state))

    def step(self, frame: np.ndarray) -> FrameEstimate:
        estimates = self._each(lambda member: member.step(frame))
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
