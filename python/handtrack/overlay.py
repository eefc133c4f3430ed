"""Drawing the model over an image: silhouette tint and edge samples (paper Fig. 1)."""

from __future__ import annotations

import cv2
import numpy as np

from . import mirror

VISIBLE_BGR = (60, 220, 60)
HIDDEN_BGR = (40, 40, 230)
SILHOUETTE_BGR = (255, 160, 40)


def as_bgr(image: np.ndarray) -> np.ndarray:
    """uint8 grey, BGR or BGRA -> a BGR copy."""
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise ValueError(f"image: expected dtype uint8, got {image.dtype}")
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    if image.ndim == 3 and image.shape[2] == 3:
        return image.copy()
    if image.ndim == 3 and image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    raise ValueError(f"image: expected (H, W), (H, W, 3) or (H, W, 4), got {image.shape}")


def draw_model(
    image: np.ndarray,
    projector,
    state: np.ndarray,
    silhouette_alpha: float = 0.35,
    show_hidden: bool = True,
    normal_len_px: float = 0.0,
    handedness: str = "right",
) -> np.ndarray:
    """Return a BGR copy of ``image`` with the model's silhouette tinted and its
    edge samples drawn (visible green, hidden red). A left hand's ``state``
    (:mod:`handtrack.mirror`) is drawn as the right hand of the flipped image,
    flipped back; ``projector`` is then the flipped view's
    (``mirror.view_camera(camera, "left")``)."""
    if mirror.check_handedness(handedness) == "left":
        drawn = draw_model(
            mirror.mirror_frame(image),
            projector,
            mirror.mirror_state(state),
            silhouette_alpha,
            show_hidden,
            normal_len_px,
        )
        return mirror.mirror_frame(drawn)
    out = as_bgr(image)
    cam = projector.camera
    if out.shape[:2] != (cam.height, cam.width):
        raise ValueError(
            f"image: expected {cam.width}x{cam.height} to match the camera, got "
            f"{out.shape[1]}x{out.shape[0]}"
        )
    if silhouette_alpha > 0:
        mask = projector.silhouette(state).astype(bool)
        tint = np.array(SILHOUETTE_BGR, dtype=np.float32)
        out[mask] = ((1 - silhouette_alpha) * out[mask] + silhouette_alpha * tint).astype(np.uint8)
    s = projector.edge_samples(state)
    pts, nrm, vis = s["points_px"][0], s["normals"][0], s["visible"][0]
    radius = max(1, round(min(cam.width, cam.height) / 240))
    for p, n, v in zip(pts, nrm, vis):
        if not v and not show_hidden:
            continue
        colour = VISIBLE_BGR if v else HIDDEN_BGR
        c = (int(round(p[0] * 16)), int(round(p[1] * 16)))
        cv2.circle(out, c, radius * 16, colour, -1, cv2.LINE_AA, shift=4)
        if normal_len_px > 0 and v:
            e = p + normal_len_px * n
            cv2.line(
                out,
                c,
                (int(round(e[0] * 16)), int(round(e[1] * 16))),
                colour,
                1,
                cv2.LINE_AA,
                shift=4,
            )
    return out
