"""Outlines, edge samples, self-occlusion and silhouette against ray casting and OpenCV."""

import cv2
import handtrack as ht
import numpy as np
import pytest
from reference import random_states, ray_cast
from scipy.ndimage import distance_transform_edt

CAM = ht.Camera(320, 240, 300.0, 300.0, 159.5, 119.5)


@pytest.fixture(scope="module")
def projector():
    return ht.Projector(ht.HandModel(), CAM)


@pytest.fixture(scope="module")
def poses():
    return random_states(np.random.default_rng(11), 50)


def iou(a, b):
    a, b = a.astype(bool), b.astype(bool)
    return (a & b).sum() / max((a | b).sum(), 1)


def test_silhouette_matches_ray_casting(projector, poses):
    scores = []
    for x in poses:
        label, _ = ray_cast(projector.model, CAM, x)
        scores.append(iou(projector.silhouette(x), label >= 0))
    print(f"IoU vs ray casting: min {min(scores):.4f} mean {np.mean(scores):.4f}")
    assert min(scores) >= 0.99


def test_silhouette_matches_opencv_fill_of_outlines(projector, poses):
    # OpenCV's fill rule includes pixels the boundary passes through, ours only
    # pixel centres inside: they may differ on the one-pixel rim, nowhere else.
    for x in poses[:10]:
        ref = np.zeros((CAM.height, CAM.width), np.uint8)
        rim = np.zeros((CAM.height, CAM.width), bool)
        for poly in projector.outlines(x):
            if len(poly) >= 3:
                one = np.zeros_like(ref)
                pts = np.round(poly * 16).astype(np.int32)  # 4 fractional bits
                cv2.fillConvexPoly(one, pts, 1, lineType=cv2.LINE_8, shift=4)
                ref |= one
                rim |= cv2.morphologyEx(one, cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8)) > 0
        ours = projector.silhouette(x)
        diff = ours != ref
        assert not np.any(diff & ~rim)
        assert (ours & ref).sum() / ref.sum() > 0.9


def test_silhouette_roi_is_a_crop_of_the_full_frame(projector, poses):
    full = projector.silhouette(poses[0])
    crop = projector.silhouette(poses[0], roi=(40, 30, 200, 150))
    np.testing.assert_array_equal(crop, full[30:180, 40:240])


def test_edge_samples_shapes_and_normals(projector, poses):
    s = projector.edge_samples(poses[:5])
    K = projector.config.num_samples
    assert s["points_px"].shape == (5, K, 2) and s["visible"].dtype == bool
    assert sum(projector.samples_per_solid) == K
    n = np.linalg.norm(s["normals"], axis=-1)
    np.testing.assert_allclose(n[s["visible"]], 1.0, atol=1e-5)
    # Outward: a step along the normal leaves the sample's own solid polygon.
    x = poses[0]
    polys = projector.outlines(x)
    one = projector.edge_samples(x)
    for p, nrm, solid in zip(one["points_px"][0], one["normals"][0], one["solid"]):
        poly = polys[solid].astype(np.float32)
        assert cv2.pointPolygonTest(poly, tuple(map(float, p + 1.0 * nrm)), False) < 0
        assert cv2.pointPolygonTest(poly, tuple(map(float, p - 1.0 * nrm)), False) > 0


def test_batched_edge_samples_equal_per_state(projector, poses):
    batched = projector.edge_samples(poses[:8])
    for i, x in enumerate(poses[:8]):
        one = projector.edge_samples(x)
        for key in ("points_px", "normals", "visible", "depth_mm"):
            np.testing.assert_array_equal(batched[key][i], one[key][0])


def test_stage_times_reports_every_step_and_refuses_bad_input(projector, poses):
    # A diagnostic (bench/projection_stages.py): the contract, not the speed.
    t = projector.stage_times(poses[:4], rounds=2)
    assert set(t) == {"forward_us", "outlines_us", "edge_samples_us", "silhouette_us"}
    assert all(np.isfinite(v) and v > 0 for v in t.values())
    assert set(projector.stage_times(poses[0], rounds=1)) == set(t)  # one (26,) state
    bad = poses[:2].copy()
    bad[1, 7] = np.nan
    with pytest.raises(ValueError, match="states"):
        projector.stage_times(bad)
    with pytest.raises(ValueError, match="rounds"):
        projector.stage_times(poses[:2], rounds=0)
    with pytest.raises(ValueError, match="states"):
        projector.stage_times(np.zeros((2, 25)))
    with pytest.raises(ValueError, match="states"):
        projector.stage_times(np.zeros((0, 26)))


def _hausdorff_px(p, q):
    """Symmetric Hausdorff distance between the boundaries of two convex polygons (px),
    by OpenCV's pointPolygonTest from each one's vertices to the other's boundary."""

    def one_way(a, b):
        contour = b.astype(np.float32).reshape(-1, 1, 2)
        return max(abs(cv2.pointPolygonTest(contour, (float(u), float(v)), True)) for u, v in a)

    return max(one_way(p, q), one_way(q, p))


def test_general_hull_switch_gives_the_same_outlines_within_the_tolerance(projector, poses):
    # ProjectionConfig.general_hull: frustum outlines as the convex hull of the two cap
    # polygons instead of the direct outline (tangent points and cap arcs). Both are
    # inscribed in the true outline within circle_tolerance_px (0.25 px), so they lie
    # within twice that of each other, and the silhouettes differ on rim pixels only
    # (tests/cpp/test_projection.cpp covers end-on and edge-on views).
    cfg = ht.ProjectionConfig()
    assert cfg.general_hull is False
    cfg.general_hull = True
    general = ht.Projector(projector.model, CAM, cfg)
    tol = 2 * cfg.circle_tolerance_px
    for x in poses[:10]:
        for si, (p, q) in enumerate(zip(projector.outlines(x), general.outlines(x))):
            assert len(p) == len(q) == 0 or _hausdorff_px(p, q) <= tol + 1e-6, si
        a, b = projector.silhouette(x), general.silhouette(x)
        rim = cv2.morphologyEx(a, cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8)) > 0
        assert not np.any((a != b) & ~rim)
    ea, eb = projector.edge_samples(poses), general.edge_samples(poses)
    np.testing.assert_array_equal(ea["solid"], eb["solid"])
    assert np.mean(ea["visible"] == eb["visible"]) > 0.99


@pytest.mark.parametrize("tol", [0.25, 0.5, 1.0])
def test_adaptive_cap_polygons_stay_within_the_tolerance(tol, poses):
    """circle_tolerance_px: every frustum outline keeps within tol px of the same
    outline with 64-gon caps (distances by OpenCV's pointPolygonTest), and uses
    fewer points where the fingers look small."""
    dense_cfg = ht.ProjectionConfig()
    dense_cfg.circle_points = 64
    dense = ht.Projector(ht.HandModel(), CAM, dense_cfg)
    cfg = ht.ProjectionConfig()
    cfg.circle_points = 64
    cfg.circle_tolerance_px = tol
    adaptive = ht.Projector(ht.HandModel(), CAM, cfg)
    worst, sizes = 0.0, []
    for x in poses:
        for si, (p, q) in enumerate(zip(adaptive.outlines(x), dense.outlines(x))):
            if si == 0 or len(q) == 0:  # the palm slab has no circles
                continue
            contour = p.astype(np.float32).reshape(-1, 1, 2)
            d = [abs(cv2.pointPolygonTest(contour, (float(u), float(v)), True)) for u, v in q]
            worst = max(worst, max(d))
            sizes.append(len(p))
    print(f"tol {tol}: worst {worst:.3f} px, outline vertices {np.mean(sizes):.1f} (dense 66)")
    assert worst <= tol
    assert np.mean(sizes) < 40


def test_finger_in_front_of_palm_hides_palm_samples():
    # Palm towards the camera (hand frame +z = palmar points at the camera),
    # fingers up, index finger flexed 90 degrees at the MCP and PIP: it lies
    # in front of the palm.
    x = ht.rest_state((0, 60, 450), rotation=(0, np.pi, 0))
    x[ht.DOF_NAMES.index("index_mcp_flex")] = np.radians(80)
    x[ht.DOF_NAMES.index("index_pip_flex")] = np.radians(100)
    proj = ht.Projector(ht.HandModel(), CAM)
    s = proj.edge_samples(x)
    solid, vis, pts = s["solid"], s["visible"][0], s["points_px"][0]
    polys = proj.outlines(x)
    index_solids = [4, 5, 6]
    palm = solid == 0
    covered = np.array(
        [
            any(
                cv2.pointPolygonTest(polys[j].astype(np.float32), tuple(map(float, p)), True) > 1.0
                for j in index_solids
            )
            for p in pts
        ]
    )
    assert np.any(palm & covered), "construction failed: no palm sample behind the finger"
    assert not np.any(vis[palm & covered]), "palm samples behind the flexed finger must be hidden"
    assert np.all(vis[palm & (pts[:, 1] < 159)]), "the wrist edge of the palm stays visible"
    # The flexed finger's own samples in front of the palm are visible.
    assert vis[np.isin(solid, index_solids)].mean() > 0.5


def test_visible_samples_lie_on_label_boundaries(projector, poses):
    """A visible sample must sit on a boundary of the ray-cast label map (within 1 px)."""
    fractions = []
    for x in poses[:25]:
        label, _ = ray_cast(projector.model, CAM, x)
        boundary = np.zeros_like(label, dtype=bool)
        boundary[:, 1:] |= label[:, 1:] != label[:, :-1]
        boundary[:, :-1] |= label[:, 1:] != label[:, :-1]
        boundary[1:, :] |= label[1:, :] != label[:-1, :]
        boundary[:-1, :] |= label[1:, :] != label[:-1, :]
        dist = distance_transform_edt(~boundary)
        s = projector.edge_samples(x)
        p = s["points_px"][0][s["visible"][0]]
        inside = (
            (p[:, 0] >= 0)
            & (p[:, 0] <= CAM.width - 1)
            & (p[:, 1] >= 0)
            & (p[:, 1] <= CAM.height - 1)
        )
        p = np.round(p[inside]).astype(int)
        d = dist[p[:, 1], p[:, 0]]
        fractions.append(np.mean(d <= 1.0))
    print(
        f"visible samples within 1 px of a label boundary: min {min(fractions):.3f}, "
        f"mean {np.mean(fractions):.4f}"
    )
    assert np.mean(fractions) >= 0.99 and min(fractions) >= 0.95


def test_projector_bad_input(projector):
    with pytest.raises(ValueError, match="states"):
        projector.edge_samples(np.zeros((2, 7)))
    x = ht.rest_state()
    x[0] = np.inf
    with pytest.raises(ValueError, match="finite"):
        projector.silhouette(x)
    with pytest.raises(ValueError, match="roi"):
        projector.silhouette(ht.rest_state(), roi=(0, 0, 0, 5))
    # Finite but absurd global values overflow to NaN image points (found by ASan +
    # hypothesis: the hull then overran its buffer); refused, naming the DOF.
    for i, v in ((0, 1e300), (3, -1e200), (5, 1e7)):
        x = ht.rest_state()
        x[i] = v
        for call in (projector.edge_samples, projector.outlines, projector.silhouette):
            with pytest.raises(ValueError, match=ht.DOF_NAMES[i]):
                call(x)
    cfg = ht.ProjectionConfig()
    cfg.num_samples = 3
    with pytest.raises(ValueError, match="num_samples"):
        ht.Projector(ht.HandModel(), CAM, cfg)
