"""Centred smoothing of the reported states (beyond the paper; ``smooth_output``).

A tracked estimate jitters from frame to frame (its orientation by a median 2.9 deg
a frame on the rendered sequences, where the true palm turns 0.3-4 deg), and the
errors of neighbouring frames are partly independent. Averaging each reported state
with its two neighbours, weights (1/4, 1/2, 1/4), removes part of that jitter at the
cost of one frame of latency (BENCHMARKS.md, Tracker, session 16). Only the output
changes: the tracker's particles never see the smoothed states.

Rotations are averaged on SO(3) with scipy's weighted mean, the translation and the
finger angles linearly (the tracker's ``average_states``). The first and the last
frame stand in for their missing neighbour (as ``mode="nearest"`` filters do).
"""

from __future__ import annotations

import numpy as np

from .model import STATE_DIM, clip_to_limits
from .tracker import average_states

WEIGHTS = np.array([0.25, 0.5, 0.25])


def smooth_state(previous: np.ndarray, current: np.ndarray, following: np.ndarray) -> np.ndarray:
    """The (1/4, 1/2, 1/4) average of three (26,) states, centred on ``current``."""
    states = np.stack([previous, current, following]).astype(float)
    if states.shape != (3, STATE_DIM) or not np.all(np.isfinite(states)):
        raise ValueError(f"states: expected three finite ({STATE_DIM},) states")
    out = average_states(states, WEIGHTS)  # its rotation vector stays near current's
    return clip_to_limits(out)


class OutputSmoother:
    """Streams (item, state) pairs and gives each back, one frame late, with its
    state smoothed; ``item`` is anything that travels with the frame (its index,
    image, quality ...).

    >>> smoother = OutputSmoother()
    >>> for item, state in stream:
    ...     for item_out, smoothed in smoother.push(item, state): write(item_out, smoothed)
    >>> for item_out, smoothed in smoother.flush(): write(item_out, smoothed)
    """

    def __init__(self) -> None:
        self._pending: list[tuple[object, np.ndarray]] = []  # at most the last two frames
        self._previous: np.ndarray | None = None  # the last frame given back, unsmoothed

    def push(self, item, state) -> list[tuple[object, np.ndarray]]:
        """Take a frame's (item, state); give back the previous frame, if any, smoothed."""
        state = np.asarray(state, dtype=float).copy()
        if state.shape != (STATE_DIM,) or not np.all(np.isfinite(state)):
            raise ValueError(f"state: expected {STATE_DIM} finite values, got shape {state.shape}")
        self._pending.append((item, state))
        return [self._release(following=state)] if len(self._pending) == 2 else []

    def flush(self) -> list[tuple[object, np.ndarray]]:
        """The frame still held back (call at the end, or when a run is interrupted)."""
        out = [self._release(following=self._pending[0][1])] if self._pending else []
        self._previous = None
        return out

    def _release(self, following: np.ndarray) -> tuple[object, np.ndarray]:
        item, current = self._pending.pop(0)
        previous = current if self._previous is None else self._previous
        self._previous = current
        return item, smooth_state(previous, current, following)
