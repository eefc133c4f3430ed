"""Rendering the hand model: synthetic frames, model views and overlays.

The hand is ray cast per pixel against the model's exact solids (cone frustums
for the 15 phalanges, a convex slab for the palm) with a z-buffer, so
self-occlusion is right, and shaded Lambertian (one directional light plus
ambient) in a skin colour. Only the pixels inside the bounding box of the
projected outlines are cast, which keeps a 320x240 frame at a few milliseconds.

Synthetic frames composite that rendering over a cluttered background (see
:func:`make_background`), then add optical blur and Gaussian sensor noise.
Every random choice comes from the ``np.random.Generator`` passed in.

Conventions: images are BGR ``uint8`` (H, W, 3) as OpenCV uses them; pixel
``(u, v)`` is the centre of column u, row v (the same convention as
``Projector.silhouette``); camera frame x right, y down, z forward, mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .model import Camera, HandModel, Projector

SKIN_BGR = (120.0, 155.0, 215.0)  # a light skin tone, BGR
LIGHT_DIR = np.array([-0.35, -0.55, -1.0]) / np.linalg.norm([-0.35, -0.55, -1.0])
"""Unit vector from the surface towards the light, camera frame (upper left, in front)."""


@dataclass
class HandRendering:
    """One rendering of the hand over a region of the image.

    Attributes:
        depth_mm: (H, W) float, camera-frame depth z of the nearest surface, inf where empty.
        normal: (H, W, 3) float, unit outward surface normal (camera frame), 0 where empty.
        solid: (H, W) int, index of the visible solid (0 palm, 1..15 phalanges), -1 where empty.
    """

    depth_mm: np.ndarray
    normal: np.ndarray
    solid: np.ndarray

    @property
    def mask(self) -> np.ndarray:
        """(H, W) bool, pixels covered by the hand."""
        return self.solid >= 0


def _pixel_rays(camera: Camera, x0: int, y0: int, w: int, h: int) -> np.ndarray:
    """Viewing rays (h, w, 3) with z == 1 through the pixel centres of the box (x0, y0, w, h)."""
    u = np.arange(x0, x0 + w, dtype=float)
    v = np.arange(y0, y0 + h, dtype=float)
    d = np.empty((h, w, 3))
    d[..., 0] = ((u - camera.cx) / camera.fx)[None, :]
    d[..., 1] = ((v - camera.cy) / camera.fy)[:, None]
    d[..., 2] = 1.0
    return d


def _hit_frustum(d: np.ndarray, a: np.ndarray, b: np.ndarray, ra: float, rb: float):
    """Ray/frustum intersection for rays p = t d from the camera centre.

    d: (M, 3) rays with d.z == 1 (so t is the depth in mm); a, b: (3,) axis ends (mm);
    ra, rb: radii at a and b (mm). Returns t (M,) (inf on a miss) and normals (M, 3).
    """
    axis = b - a
    length = float(np.linalg.norm(axis))
    m = d.shape[0]
    t_best = np.full(m, np.inf)
    n_best = np.zeros((m, 3))
    if length < 1e-9:
        return t_best, n_best
    w = axis / length
    k = (rb - ra) / length  # radius slope along the axis
    alpha = d @ w  # s(t) = alpha t + beta: axial coordinate of the ray point
    beta = -float(a @ w)
    dd = np.einsum("ij,ij->i", d, d)
    da = d @ a
    aa = float(a @ a)
    r0 = ra + k * beta
    # |p - a|^2 - s^2 = r(s)^2, a quadratic in t.
    c2 = dd - alpha**2 - (k * alpha) ** 2
    c1 = -2.0 * da - 2.0 * alpha * beta - 2.0 * k * alpha * r0
    c0 = aa - beta**2 - r0**2
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = c1**2 - 4.0 * c2 * c0
        ok = (disc >= 0) & (np.abs(c2) > 1e-12)
        sq = np.sqrt(np.where(ok, disc, 0.0))
        for sign in (-1.0, 1.0):
            t = (-c1 + sign * sq) / (2.0 * c2)
            s = alpha * t + beta
            r = ra + k * s
            good = ok & (t > 0) & (s >= 0) & (s <= length) & (r >= 0) & (t < t_best)
            if np.any(good):
                p = d[good] * t[good, None]
                q = p - a
                radial = q - np.outer(q @ w, w)
                radial /= np.maximum(np.linalg.norm(radial, axis=1, keepdims=True), 1e-12)
                n = radial - k * w
                n /= np.linalg.norm(n, axis=1, keepdims=True)
                t_best[good] = t[good]
                n_best[good] = n
        # The two flat caps.
        for centre, radius, normal in ((a, ra, -w), (b, rb, w)):
            t = (centre @ w) / alpha  # n . (t d - centre) = 0 with n = ±w
            p = d * t[:, None]
            off = p - centre
            inside = np.einsum("ij,ij->i", off, off) <= radius**2
            good = np.isfinite(t) & (t > 0) & inside & (t < t_best) & ((d @ normal) < 0)
            t_best[good] = t[good]
            n_best[good] = normal
    return t_best, n_best


def _hit_slab(d: np.ndarray, corners: np.ndarray):
    """Ray/convex-prism intersection. corners (8, 3): face 0..3 and face 4..7 (mm).

    Returns t (M,) (inf on a miss) and the entry face's outward normal (M, 3).
    """
    centre = corners.mean(axis=0)
    faces = [(0, 1, 2, 3), (4, 5, 6, 7)] + [
        (i, (i + 1) % 4, (i + 1) % 4 + 4, i + 4) for i in range(4)
    ]
    m = d.shape[0]
    t_in = np.zeros(m)
    t_out = np.full(m, np.inf)
    n_in = np.zeros((m, 3))
    for f in faces:
        pts = corners[list(f)]
        # Newell's normal of the (nearly planar) quadrilateral, oriented outwards.
        n = np.cross(pts - pts.mean(axis=0), np.roll(pts, -1, axis=0) - pts.mean(axis=0)).sum(
            axis=0
        )
        norm = np.linalg.norm(n)
        if norm < 1e-12:
            continue
        n /= norm
        h = float(n @ pts.mean(axis=0))
        if n @ centre > h:
            n, h = -n, -h
        nd = d @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = h / nd
        entering = nd < 0
        upd = entering & (t > t_in)
        t_in[upd] = t[upd]
        n_in[upd] = n
        leaving = nd > 0
        t_out[leaving] = np.minimum(t_out[leaving], t[leaving])
        t_out[(nd == 0) & (h < 0)] = -np.inf  # parallel and outside
    hit = (t_in <= t_out) & (t_in > 0) & np.any(n_in != 0, axis=1)
    return np.where(hit, t_in, np.inf), n_in


def outline_box(projector: Projector, state: np.ndarray, pad: int = 2):
    """(x0, y0, w, h) pixel box around all projected outlines, clipped to the image, or None."""
    cam = projector.camera
    polys = [p for p in projector.outlines(state) if len(p) >= 3]
    if not polys:
        return None
    pts = np.vstack(polys)
    x0 = max(0, int(np.floor(pts[:, 0].min())) - pad)
    y0 = max(0, int(np.floor(pts[:, 1].min())) - pad)
    x1 = min(cam.width - 1, int(np.ceil(pts[:, 0].max())) + pad)
    y1 = min(cam.height - 1, int(np.ceil(pts[:, 1].max())) + pad)
    if x1 < x0 or y1 < y0:
        return None
    return x0, y0, x1 - x0 + 1, y1 - y0 + 1


def ray_cast(projector: Projector, state) -> HandRendering:
    """Ray cast the hand in ``state`` (26,) into the full image of ``projector.camera``."""
    cam = projector.camera
    model = projector.model
    state = np.asarray(state, dtype=float)
    H, W = cam.height, cam.width
    depth = np.full((H, W), np.inf)
    normal = np.zeros((H, W, 3))
    solid = np.full((H, W), -1, dtype=np.int32)
    box = outline_box(projector, state)
    if box is None:
        return HandRendering(depth, normal, solid)
    x0, y0, w, h = box
    d = _pixel_rays(cam, x0, y0, w, h).reshape(-1, 3)
    sol = model.solids(state)
    z = np.full(d.shape[0], np.inf)
    nz = np.zeros((d.shape[0], 3))
    idx = np.full(d.shape[0], -1, dtype=np.int32)
    t, n = _hit_slab(d, np.asarray(sol["palm_corners_mm"]))
    upd = t < z
    z[upd], nz[upd], idx[upd] = t[upd], n[upd], 0
    ends = np.asarray(sol["frustum_ends_mm"])
    radii = np.asarray(sol["frustum_radii_mm"])
    for i in range(ends.shape[0]):
        t, n = _hit_frustum(d, ends[i, :3], ends[i, 3:], radii[i, 0], radii[i, 1])
        upd = t < z
        z[upd], nz[upd], idx[upd] = t[upd], n[upd], i + 1
    depth[y0 : y0 + h, x0 : x0 + w] = z.reshape(h, w)
    normal[y0 : y0 + h, x0 : x0 + w] = nz.reshape(h, w, 3)
    solid[y0 : y0 + h, x0 : x0 + w] = idx.reshape(h, w)
    return HandRendering(depth, normal, solid)


def shade(rendering: HandRendering, color_bgr=SKIN_BGR, ambient: float = 0.35) -> np.ndarray:
    """Lambertian shading of a rendering: (H, W, 3) float BGR in 0..255, 0 where empty.

    Intensity = ambient + (1 - ambient) * max(0, n . LIGHT_DIR), times a gentle
    per-solid tint so neighbouring phalanges differ slightly.
    """
    lam = np.clip(rendering.normal @ LIGHT_DIR, 0.0, 1.0)
    inten = ambient + (1.0 - ambient) * lam
    tint = 1.0 + 0.04 * np.cos(1.7 * rendering.solid.astype(float))
    out = inten[..., None] * tint[..., None] * np.asarray(color_bgr, dtype=float)
    out[~rendering.mask] = 0.0
    return np.clip(out, 0.0, 255.0)


def _is_skin_like(bgr) -> bool:
    """True for colours a simple skin detector (YCrCb box) would call skin."""
    px = np.uint8([[np.clip(bgr, 0, 255)]])
    _, cr, cb = cv2.cvtColor(px, cv2.COLOR_BGR2YCrCb)[0, 0]
    return bool(133 <= cr <= 173 and 77 <= cb <= 127)


def _random_colour(rng: np.random.Generator, allow_skin: bool = False) -> tuple:
    while True:
        c = tuple(float(v) for v in rng.uniform(0, 255, size=3))
        if allow_skin or not _is_skin_like(c):
            return c


def _skin_like_colour(rng: np.random.Generator, base=SKIN_BGR) -> tuple:
    scale = rng.uniform(0.6, 1.05)
    jitter = rng.normal(0, 8, size=3)
    return tuple(float(v) for v in np.clip(np.asarray(base) * scale + jitter, 0, 255))


def make_background(
    width: int,
    height: int,
    rng: np.random.Generator,
    n_shapes: int = 40,
    skin_fraction: float = 0.04,
) -> np.ndarray:
    """A cluttered static background, BGR uint8 (height, width, 3).

    Layers: a two-colour gradient, low-frequency texture, ``n_shapes`` random
    rectangles / circles / lines / polygons in non-skin colours (their edges
    make clutter for the edge term), then a few skin-coloured patches
    covering about ``skin_fraction`` of the image (they challenge the
    foreground model without swamping it). Scales with the image size.
    """
    if width <= 0 or height <= 0:
        raise ValueError(f"size: expected positive width and height, got {width}x{height}")
    s = np.sqrt(width * height / (320.0 * 240.0))  # shape scale relative to 320x240
    c0 = np.asarray(_random_colour(rng))
    c1 = np.asarray(_random_colour(rng))
    ang = rng.uniform(0, 2 * np.pi)
    yy, xx = np.mgrid[0:height, 0:width].astype(float)
    g = (np.cos(ang) * xx / width + np.sin(ang) * yy / height) * 0.5 + 0.5
    img = (1 - g)[..., None] * c0 + g[..., None] * c1
    coarse = rng.normal(0, 18, size=(max(2, height // 24), max(2, width // 24), 3))
    img += cv2.resize(coarse, (width, height), interpolation=cv2.INTER_CUBIC)
    img = np.clip(img, 0, 255).astype(np.uint8)

    for _ in range(n_shapes):
        colour = _random_colour(rng)
        kind = rng.integers(0, 4)
        if kind == 0:
            p = (int(rng.integers(0, width)), int(rng.integers(0, height)))
            wh = rng.uniform(8, 70, size=2) * s
            q = (int(p[0] + wh[0]), int(p[1] + wh[1]))
            cv2.rectangle(img, p, q, colour, -1 if rng.random() < 0.6 else int(rng.integers(1, 4)))
        elif kind == 1:
            c = (int(rng.integers(0, width)), int(rng.integers(0, height)))
            r = int(rng.uniform(4, 30) * s)
            cv2.circle(
                img,
                c,
                r,
                colour,
                -1 if rng.random() < 0.5 else int(rng.integers(1, 4)),
                cv2.LINE_AA,
            )
        elif kind == 2:
            p = (int(rng.integers(0, width)), int(rng.integers(0, height)))
            q = (int(rng.integers(0, width)), int(rng.integers(0, height)))
            cv2.line(img, p, q, colour, int(rng.integers(1, 4)), cv2.LINE_AA)
        else:
            c = rng.uniform([0, 0], [width, height])
            pts = c + rng.normal(0, 18 * s, size=(int(rng.integers(3, 6)), 2))
            cv2.fillPoly(img, [np.round(pts).astype(np.int32)], colour, cv2.LINE_AA)

    target = skin_fraction * width * height
    covered = 0.0
    while covered < target:
        colour = _skin_like_colour(rng)
        c = (int(rng.integers(0, width)), int(rng.integers(0, height)))
        axes = (int(rng.uniform(5, 22) * s), int(rng.uniform(5, 22) * s))
        cv2.ellipse(img, c, axes, float(rng.uniform(0, 180)), 0, 360, colour, -1, cv2.LINE_AA)
        covered += np.pi * axes[0] * axes[1]
    return img


def composite(
    background: np.ndarray,
    rendering: HandRendering,
    rng: np.random.Generator | None = None,
    noise_sigma: float = 3.0,
    blur_sigma: float = 0.6,
    color_bgr=SKIN_BGR,
) -> np.ndarray:
    """Put the shaded hand over ``background`` (H, W, 3) uint8; blur, then add noise.

    noise_sigma: standard deviation of the Gaussian sensor noise (grey levels);
    needs ``rng`` when > 0. blur_sigma: Gaussian optical blur (px), 0 for none.
    Returns (H, W, 3) uint8.
    """
    if background.shape[:2] != rendering.solid.shape:
        raise ValueError(
            f"background: expected shape {rendering.solid.shape + (3,)}, got {background.shape}"
        )
    img = background.astype(float)
    m = rendering.mask
    img[m] = shade(rendering, color_bgr)[m]
    if blur_sigma > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur_sigma)
    if noise_sigma > 0:
        if rng is None:
            raise ValueError("rng: a np.random.Generator is needed for sensor noise")
        img += rng.normal(0.0, noise_sigma, size=img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def render_frame(
    projector: Projector,
    state,
    background: np.ndarray,
    rng: np.random.Generator | None = None,
    noise_sigma: float = 3.0,
    blur_sigma: float = 0.6,
    color_bgr=SKIN_BGR,
) -> tuple[np.ndarray, HandRendering]:
    """One synthetic frame: the hand in ``state`` (26,) over ``background``.

    Returns the BGR uint8 image (H, W, 3) and the :class:`HandRendering` behind it.
    """
    r = ray_cast(projector, state)
    return composite(background, r, rng, noise_sigma, blur_sigma, color_bgr), r


def render_model_view(
    model: HandModel,
    camera: Camera,
    state,
    background_bgr=(235, 235, 235),
    color_bgr=(150, 175, 225),
    view_rotation=None,
) -> np.ndarray:
    """The 3-D model in ``state`` (26,) seen by ``camera`` on a plain background.

    For the overlay video's "reconstructed model" panel. ``view_rotation``: an
    optional axis-angle (3,) rad, applied in the camera frame about the hand's
    centre (the mean of its keypoints), to see the model from another side.
    Returns BGR uint8 (camera.height, camera.width, 3), anti-aliased edges.
    """
    state = np.array(state, dtype=float)
    if view_rotation is not None:
        state = rotate_about(model, state, np.asarray(view_rotation, dtype=float))
    proj = Projector(model, camera)
    r = ray_cast(proj, state)
    img = np.empty((camera.height, camera.width, 3))
    img[:] = np.asarray(background_bgr, dtype=float)
    img[r.mask] = shade(r, color_bgr)[r.mask]
    # Dark rim where the visible solid changes, so overlapping parts stay readable.
    sol = r.solid
    rim = np.zeros(sol.shape, dtype=bool)
    dx = sol[:, 1:] != sol[:, :-1]
    dy = sol[1:, :] != sol[:-1, :]
    rim[:, 1:] |= dx
    rim[:, :-1] |= dx
    rim[1:, :] |= dy
    rim[:-1, :] |= dy
    img[rim & r.mask] *= 0.55  # outline and part boundaries, inside the hand only
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def rotate_about(model: HandModel, state: np.ndarray, rotvec: np.ndarray) -> np.ndarray:
    """The state (26,) turned by axis-angle ``rotvec`` (3,) rad about the hand's keypoint centre."""
    from scipy.spatial.transform import Rotation

    state = np.array(state, dtype=float)
    centre = model.keypoints(state).mean(axis=0)
    dr = Rotation.from_rotvec(rotvec)
    state[0:3] = (dr * Rotation.from_rotvec(state[0:3])).as_rotvec()
    state[3:6] = centre + dr.apply(state[3:6] - centre)
    return state


def draw_edge_samples(
    image: np.ndarray,
    samples,
    visible=None,
    normals=None,
    color_visible=(0, 255, 0),
    color_hidden=(0, 0, 255),
    normal_length_px: float = 5.0,
) -> np.ndarray:
    """Draw edge samples (K, 2) px on a copy of ``image`` (H, W, 3) uint8.

    visible: (K,) bool; hidden samples are drawn smaller in ``color_hidden``, under
    the visible ones.
    normals: optional (K, 2) unit outward normals, drawn as short ticks.
    Returns the annotated copy.
    """
    out = np.ascontiguousarray(image).copy()
    if out.ndim == 2:
        out = cv2.cvtColor(out, cv2.COLOR_GRAY2BGR)
    pts = np.asarray(samples, dtype=float).reshape(-1, 2)
    vis = np.ones(len(pts), dtype=bool) if visible is None else np.asarray(visible, bool).ravel()
    if vis.shape[0] != pts.shape[0]:
        raise ValueError(f"visible: expected shape ({pts.shape[0]},), got {vis.shape}")
    nrm = None if normals is None else np.asarray(normals, dtype=float).reshape(-1, 2)
    if nrm is not None and nrm.shape != pts.shape:
        raise ValueError(f"normals: expected shape {pts.shape}, got {nrm.shape}")
    order = np.concatenate([np.flatnonzero(~vis), np.flatnonzero(vis)])  # visible on top
    for i in order:
        p, v = pts[i], vis[i]
        if not np.all(np.isfinite(p)):
            continue
        c = (int(round(p[0])), int(round(p[1])))
        if v:
            if nrm is not None:
                q = p + normal_length_px * nrm[i]
                cv2.line(
                    out, c, (int(round(q[0])), int(round(q[1]))), color_visible, 1, cv2.LINE_AA
                )
            cv2.circle(out, c, 2, color_visible, -1, cv2.LINE_AA)
        else:
            cv2.circle(out, c, 1, color_hidden, -1)
    return out
