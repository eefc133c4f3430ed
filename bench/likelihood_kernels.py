"""Micro-benchmark of the likelihood kernels (Sec. 5), timed from C++.

A 320x240 cluttered frame with a hand-sized blob; K edge samples on the
blob's outline; the silhouette a ~6000 px ellipse over ~90 rows. Prints
microseconds per call. The full evaluation (FK + projection + these) is
bench/likelihood.py.

    python bench/likelihood_kernels.py [--repeats 100000]
"""

from __future__ import annotations

import argparse

import cv2
import numpy as np
from handtrack import _core


def scene(rng: np.random.Generator, width: int = 320, height: int = 240):
    image = np.full((height, width, 3), 120, np.uint8)
    for _ in range(150):  # clutter
        x, y = int(rng.integers(0, width)), int(rng.integers(0, height))
        colour = tuple(int(c) for c in rng.integers(0, 256, 3))
        cv2.rectangle(
            image, (x, y), (x + int(rng.integers(4, 40)), y + int(rng.integers(4, 40))), colour, -1
        )
    centre, axes = (160, 120), (42, 45)  # area ~ pi * 42 * 45 ~ 5900 px, 91 rows
    cv2.ellipse(image, centre, axes, 0, 0, 360, (110, 150, 210), -1)
    mask = np.zeros((height, width), np.uint8)
    cv2.ellipse(mask, centre, axes, 0, 0, 360, 1, -1)
    return image, mask, centre, axes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=100_000)
    parser.add_argument("--samples", type=int, default=200)
    parser.add_argument("--search-px", type=int, default=10)
    args = parser.parse_args()

    rng = np.random.default_rng(0)
    image, mask, centre, axes = scene(rng)
    obs = _core.Observation.from_frame(image, foreground=mask)
    t = np.linspace(0, 2 * np.pi, args.samples, endpoint=False)
    points = np.stack([centre[0] + axes[0] * np.cos(t), centre[1] + axes[1] * np.sin(t)], 1)
    normals = np.stack([axes[1] * np.cos(t), axes[0] * np.sin(t)], 1)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    points += rng.normal(0, 1.5, points.shape)  # a hypothesis near, not on, the outline
    model = np.roll(mask, 3, axis=1)
    spans = _core.spans_from_mask(model)

    print(
        f"observation {obs.width}x{obs.height}, |F| = {obs.foreground_count} px, "
        f"edge pixels = {int(obs.edges.sum())}"
    )
    print(
        f"K = {args.samples}, W = {args.search_px}; silhouette {int(model.sum())} px, "
        f"{len(spans)} spans"
    )
    for gating in (False, True):
        cfg = _core.LikelihoodConfig(search_px=args.search_px, orientation_gating=gating)
        s = _core._time_edge_log_likelihood(obs, points, normals, cfg, args.repeats)
        value = _core.edge_log_likelihood(obs, points, normals, None, cfg)
        print(
            f"edge term, gating={gating!s:5}: {s * 1e6:6.3f} us/call "
            f"({s * 1e9 / args.samples:5.1f} ns/sample)  sum log p_k = {value:.2f}"
        )
    s = _core._time_xor_count(obs, spans, args.repeats)
    print(
        f"xor count               : {s * 1e6:6.3f} us/call  A_xor = {_core.xor_count(obs, spans)}"
    )


if __name__ == "__main__":
    main()
