"""The overlay video, laid out like the paper's Figure 1.

Each output frame is a panel (2H, W, 3): on top the input frame with the
tracked model's projected edge samples (visible green, hidden red, from
:func:`handtrack.overlay.draw_model`), beneath it the reconstructed 3-D model
rendered by :func:`handtrack.render.render_model_view` on a plain background.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from . import mirror
from .model import Projector
from .overlay import as_bgr, draw_model
from .render import render_model_view

FOURCC_BY_SUFFIX = {".mp4": "mp4v", ".avi": "MJPG"}
LOST_BGR = (0, 0, 255)
TEXT_BGR = (255, 255, 255)


def _label(img: np.ndarray, text: str, colour) -> None:
    scale = max(0.35, img.shape[0] / 600.0)
    org = (4, int(14 * scale / 0.4))
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, colour, 1, cv2.LINE_AA)


def overlay_panel(
    image: np.ndarray,
    model,
    camera,
    state,
    *,
    projector=None,
    text: str | None = None,
    lost: bool = False,
    silhouette_alpha: float = 0.0,
    view_rotation=None,
    handedness: str = "right",
) -> np.ndarray:
    """One Figure-1 panel: BGR uint8 (2 * camera.height, camera.width, 3).

    image: the input frame (H, W) or (H, W, 3|4) uint8, H x W = camera size;
    state: (26,) rad/mm, or None for a frame without an estimate (input frame
    only, blank model view); text: a label drawn top left (red if ``lost``);
    silhouette_alpha: tint of the model silhouette in the top half (0 = edge
    samples only, as in the paper); view_rotation: axis-angle (3,) rad to see
    the model from another side in the bottom half; handedness: "left" for a
    left hand's state (:mod:`handtrack.mirror`): the model is drawn in the
    flipped image and both halves are flipped back. ``projector``, if given,
    must be for ``mirror.view_camera(camera, handedness)``.
    """
    if state is None:
        top = as_bgr(image)
        if top.shape[:2] != (camera.height, camera.width):
            raise ValueError(
                f"image: expected {camera.width}x{camera.height} to match the camera, got "
                f"{top.shape[1]}x{top.shape[0]}"
            )
        bottom = np.full_like(top, 235)
    else:
        cam = mirror.view_camera(camera, handedness)
        projector = projector if projector is not None else Projector(model, cam)
        top = draw_model(
            image, projector, state, silhouette_alpha=silhouette_alpha, handedness=handedness
        )
        bottom = mirror.view_frame(
            render_model_view(
                model, cam, mirror.view(state, handedness), view_rotation=view_rotation
            ),
            handedness,
        )
    if text:
        _label(top, text, LOST_BGR if lost else TEXT_BGR)
    if lost:
        cv2.rectangle(top, (0, 0), (top.shape[1] - 1, top.shape[0] - 1), LOST_BGR, 2)
    return np.vstack([top, bottom])


class OverlayVideoWriter:
    """Writes the overlay video panel by panel.

    path: .mp4 (codec mp4v) or .avi (MJPG); fps: frames per second;
    frame_size: (width, height) px of the *input* frames (the video is
    width x 2*height); model, camera: the calibrated HandModel and its Camera
    (needed to draw; must match frame_size).
    Raises ValueError for another suffix, a bad size, or a file OpenCV cannot open.
    """

    def __init__(self, path, fps: float, frame_size, model, camera, handedness: str = "right"):
        self.path = Path(path)
        suffix = self.path.suffix.lower()
        if suffix not in FOURCC_BY_SUFFIX:
            raise ValueError(
                f"overlay: {self.path} must end in .mp4 or .avi, got {suffix or 'no suffix'!r}"
            )
        if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
            raise ValueError(f"fps: expected a positive number, got {fps!r}")
        w, h = (int(v) for v in frame_size)
        if w <= 0 or h <= 0:
            raise ValueError(f"frame_size: expected positive (width, height), got {frame_size!r}")
        if (camera.width, camera.height) != (w, h):
            raise ValueError(
                f"camera: {camera.width}x{camera.height} does not match frame_size {w}x{h}"
            )
        self.frame_size = (w, h)
        self.model, self.camera = model, camera
        self.handedness = mirror.check_handedness(handedness)
        self.projector = Projector(model, mirror.view_camera(camera, handedness))
        self.n_frames = 0
        if not self.path.parent.is_dir():
            raise ValueError(f"overlay: cannot write {self.path}: no folder {self.path.parent}")
        fourcc = cv2.VideoWriter_fourcc(*FOURCC_BY_SUFFIX[suffix])
        self._w = cv2.VideoWriter(str(self.path), fourcc, float(fps), (w, 2 * h))
        if not self._w.isOpened():
            self._w.release()
            self._w = None
            raise ValueError(
                f"overlay: OpenCV cannot open {self.path} for writing "
                f"({FOURCC_BY_SUFFIX[suffix]}, {w}x{2 * h})"
            )

    def write(self, image, state, *, text: str | None = None, lost: bool = False) -> None:
        """Add one panel for input ``image`` (H, W[, C]) uint8 and ``state`` (26,) or None."""
        if self._w is None:
            raise ValueError(f"{self.path}: the overlay writer is closed")
        panel = overlay_panel(
            image,
            self.model,
            self.camera,
            state,
            projector=self.projector,
            text=text,
            lost=lost,
            handedness=self.handedness,
        )
        self._w.write(panel)
        self.n_frames += 1

    def close(self) -> None:
        """Finish the file. Safe to call twice."""
        if self._w is not None:
            self._w.release()
            self._w = None

    def __enter__(self) -> OverlayVideoWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
