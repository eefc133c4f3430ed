"""Several independent trackers of one video, reported by the likeliest (beyond the paper).

A track of the paper's tracker is chaotic: the same frames tracked with other random
draws lose the hand in other places (BENCHMARKS.md, Tracker, session 29). So
``TrackerConfig.ensemble`` = N runs N trackers side by side, member i with seed
``seed + 1000 i``, each with its own particles, and reports on every frame the
estimate of the member with the highest log-likelihood (each under its own
observation). The members never see each other's estimates, so member i tracks
exactly as a single tracker with its seed would. N times the evaluations of one
tracker.

Measured against other rules (BENCHMARKS.md, Tracker, sessions 31-32): the medoid in
2-D keypoints (the member nearest the others, so that one that has lost the hand is
outvoted) was worse than the likeliest of the same three members in both
configurations tried (paper_one_pass: 3.25 against 3.11 px on seeds 10-19); the best
silhouette score, or every estimate scored again on one shared observation, were no
better; handing the medoid's particles to members far from it was luck.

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


def likeliest(keypoints_px: np.ndarray, scores) -> tuple[int, float]:
    """(N, K, 2) keypoints of N estimates and their (N,) scores -> (index of the highest
    score, the lowest index among equals; that estimate's mean keypoint distance to the
    others in px, 0 for a single estimate)."""
    distances = keypoint_distances(keypoints_px)
    n = len(distances)
    scores = np.asarray(scores, dtype=float)
    if scores.shape != (n,) or np.isnan(scores).any():
        raise ValueError(f"scores: expected ({n},) numbers without NaN, got {scores}")
    best = int(np.argmax(scores))
    return best, float(distances[best].sum() / max(n - 1, 1))


def member_threads(threads: int, members: int) -> int:
    """The search threads of each of ``members`` side-by-side members, of ``threads``
    (0: every core this process may use). On 2 cores fast_pair ran 1.14x as fast with
    its two members side by side on one thread each as with them in turn on two each,
    but only 1.09x side by side on two each: four busy threads on two cores get in
    each other's way (BENCHMARKS.md, Tracker, session 32)."""
    if threads <= 0:
        linux = hasattr(os, "sched_getaffinity")
        threads = len(os.sched_getaffinity(0)) if linux else (os.cpu_count() or 1)
    return max(1, threads // members)


class EnsembleTracker:
    """N :class:`Tracker` members with seeds ``seed + 1000 i``; ``step`` returns the
    likeliest member's estimate, with ``nfev`` summed over the members and
    ``ensemble_spread_px`` (its mean keypoint distance to the others) set.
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
        pick, spread = likeliest(keypoints, [e.log_likelihood for e in estimates])
        return replace(
            estimates[pick],
            nfev=sum(e.nfev for e in estimates),
            ensemble_member=pick,
            ensemble_spread_px=spread,
        )


def make_tracker(model, camera, config, feasible, seed: int = 0, concurrent: bool = True):
    """A :class:`Tracker`, or an :class:`EnsembleTracker` where ``config.ensemble`` > 1
    (its members side by side unless ``concurrent`` is False)."""
    if config.ensemble > 1:
        return EnsembleTracker(model, camera, config, feasible, seed=seed, concurrent=concurrent)
    return Tracker(model, camera, config, feasible, seed=seed)
