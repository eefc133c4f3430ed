"""``handtrack demo``: the bundled default job."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from .model import Camera, HandModel, Projector, rest_state
from .overlay import draw_model


def run_demo(out: Path, seed: int = 0, frames: int = 60) -> int:
    """Render the model through a short finger motion and write the overlays."""
    out.mkdir(parents=True, exist_ok=True)
    cam = Camera(320, 240, 300.0, 300.0, 159.5, 119.5)
    proj = Projector(HandModel(), cam)
    rng = np.random.default_rng(seed)
    bg = rng.integers(30, 90, size=(240, 320, 3), dtype=np.uint8)
    for i in range(frames):
        x = rest_state((10 * np.sin(i / 10), -60, 520), rotation=(0, np.pi, 0))
        flex = 0.5 * (1 - np.cos(2 * np.pi * i / frames))
        x[6:] = flex * np.tile([0.6, 0.0, 1.0, 0.7], 5)
        cv2.imwrite(str(out / f"frame_{i:04d}.png"), draw_model(bg, proj, x))
    print(f"wrote {frames} overlay frames to {out}")
    return 0
