"""The per-frame edge table (LikelihoodConfig.edge_table_directions) against numpy.

The table holds, for every pixel centre and each of D directions d pi / D, the sum of
the exact normal search (Sec. 5 edge term); a sample reads it interpolated, bilinear
in position and linear in direction. The reference is test_likelihood_kernels'
numpy re-derivation of the exact search, evaluated at the pixel centres.
"""

import math

import numpy as np
import pytest
from handtrack import _core
from test_likelihood_kernels import ref_log_pk, small_case_config, unit


def scene(rng, shape=(24, 31), density=0.15, pad=12):
    h, w = shape
    edges = (rng.random((h, w)) < density).astype(np.uint8)
    theta = rng.uniform(-np.pi, np.pi, (h, w)).astype(np.float32)
    obs = _core.Observation.from_maps(edges, np.zeros_like(edges), theta, pad_px=pad)
    return edges, theta, obs


def config(directions, gating, **kw):
    return small_case_config(gating, edge_table_directions=directions, **kw)


def direction(d, directions):
    """Direction d as the table builds it: float32 cosine and sine."""
    a = d * math.pi / directions
    return np.array([math.cos(a), math.sin(a)], np.float32).astype(np.float64)


def ref_sums(edges, theta, cfg, points, normals):
    """The exact search's sum (p_k - 1) from each point along each normal, in numpy
    (no inset: the table's cells are searched from the pixel centres themselves)."""
    exact = _core.LikelihoodConfig(
        **{**fields(cfg), "edge_table_directions": 0, "edge_inset_px": 0.0}
    )
    log_pk, margin = ref_log_pk(edges, theta, points, normals, np.ones(len(points), bool), exact)
    return np.expm1(log_pk), margin


def fields(cfg):
    """Every field of a LikelihoodConfig, by name."""
    names = [n for n in dir(cfg) if not n.startswith("_")]
    return {n: getattr(cfg, n) for n in names if not callable(getattr(cfg, n))}


@pytest.mark.parametrize("gating", [False, True])
@pytest.mark.parametrize("directions", [1, 4, 16])
def test_table_holds_the_exact_search_at_every_pixel_centre(gating, directions):
    rng = np.random.default_rng(3 + directions + gating)
    edges, theta, obs = scene(rng)
    cfg = config(directions, gating)
    table = _core.EdgeTable(obs, cfg)
    assert table.directions == directions
    h, w = edges.shape
    # Every pixel of the image and a band around it (searches reach in from outside).
    ys, xs = np.mgrid[-8 : h + 8, -8 : w + 8]
    points = np.stack([xs.ravel(), ys.ravel()], 1).astype(np.float64)
    nonzero = 0
    for d in range(directions):
        normals = np.tile(direction(d, directions), (len(points), 1))
        ref, margin = ref_sums(edges, theta, cfg, points, normals)
        assert margin > 1e-5  # gating decisions clear of float rounding
        got = np.array([table.at(d, int(x), int(y)) for x, y in points])
        np.testing.assert_allclose(got, ref, rtol=2e-6, atol=1e-4)  # float32 cells
        nonzero += np.count_nonzero(ref)
    assert nonzero > len(points) * directions // 10  # not vacuous
    # Beyond the padded grid: 0, like the search there.
    assert table.at(0, -13, 0) == 0.0 and table.at(0, 0, h + 12) == 0.0


def interpolated_ref(edges, theta, cfg, points, normals):
    """The table's reading at each sample, in numpy: bilinear between the four pixel
    centres around p - delta n, linear between the directions either side of the
    normal's angle folded into [0, pi)."""
    D = cfg.edge_table_directions
    p = points.astype(np.float32).astype(np.float64)
    n = normals.astype(np.float32).astype(np.float64)
    p = p - cfg.edge_inset_px * n
    angle = np.mod(np.arctan2(n[:, 1], n[:, 0]), np.pi)
    s = angle * D / np.pi
    d0 = np.floor(s).astype(int)
    fd = s - d0
    d0 %= D
    d1 = (d0 + 1) % D
    x0, y0 = np.floor(p[:, 0]), np.floor(p[:, 1])
    fx, fy = p[:, 0] - x0, p[:, 1] - y0
    out = np.zeros(len(p))
    for dd, wd in ((d0, 1 - fd), (d1, fd)):
        u = np.array([direction(d, D) for d in dd])
        for ox, oy, wxy in ((0, 0, (1 - fx) * (1 - fy)), (1, 0, fx * (1 - fy))) + (
            (0, 1, (1 - fx) * fy),
            (1, 1, fx * fy),
        ):
            corner = np.stack([x0 + ox, y0 + oy], 1)
            ref, _ = ref_sums(edges, theta, cfg, corner, u)
            out += wd * wxy * ref
    return out


@pytest.mark.parametrize("gating", [False, True])
@pytest.mark.parametrize("inset", [0.0, 0.75])
def test_samples_read_the_table_interpolated(gating, inset):
    rng = np.random.default_rng(11 + gating)
    edges, theta, obs = scene(rng)
    h, w = edges.shape
    cfg = config(8, gating, edge_inset_px=inset)
    k = 400
    points = rng.uniform([-4, -4], [w + 4, h + 4], (k, 2))
    normals = unit(rng.uniform(0, 2 * np.pi, k))
    ref = interpolated_ref(edges, theta, cfg, points, normals)
    got = _core.edge_log_terms(obs, points, normals, None, cfg)
    # The kernel's angle is a polynomial arctangent (|error| < 4e-6 rad): the blend
    # between two directions may be off by ~1e-5 of their difference.
    np.testing.assert_allclose(got, np.log1p(ref), rtol=1e-5, atol=1e-3)
    assert np.count_nonzero(ref) > k // 2
    total = _core.edge_log_likelihood(obs, points, normals, None, cfg)
    assert total == pytest.approx(np.log1p(ref).sum(), rel=1e-5)
    # A normal and its opposite read the same planes (the same position up to float32
    # rounding of the shifted points).
    flipped = _core.edge_log_terms(obs, points - 2 * inset * normals, -normals, None, cfg)
    np.testing.assert_allclose(flipped, got, rtol=1e-5, atol=1e-4)


def test_at_a_pixel_centre_along_a_direction_the_table_is_the_exact_search():
    """Where no interpolation happens, the table and the search are the same sum: the
    kernels' two paths agree without numpy in between."""
    rng = np.random.default_rng(5)
    edges, theta, obs = scene(rng)
    h, w = edges.shape
    D = 16
    xs, ys = np.meshgrid(np.arange(w), np.arange(h))
    points = np.stack([xs.ravel(), ys.ravel()], 1).astype(np.float64)
    # Directions at multiples of pi / 4, where the polynomial arctangent is exact, so
    # the blend gives the one direction's plane (to rounding).
    for d in (0, 4, 8, 12):
        normals = np.tile(direction(d, D), (len(points), 1))
        exact = _core.edge_log_terms(obs, points, normals, None, config(0, True))
        tabled = _core.edge_log_terms(obs, points, normals, None, config(D, True))
        np.testing.assert_allclose(tabled, exact, rtol=1e-6, atol=1e-5)
        assert np.count_nonzero(exact) > len(points) // 10


def test_bad_table_settings_raise():
    edges = np.zeros((20, 30), np.uint8)
    edges[:, 10] = 1
    obs = _core.Observation.from_maps(edges, np.zeros_like(edges), pad_px=4)
    pts, nrm = np.array([[10.0, 5.0]]), np.array([[1.0, 0.0]])
    for bad in (-1, 65):
        with pytest.raises(ValueError, match="edge_table_directions"):
            _core.edge_log_terms(
                obs, pts, nrm, None, _core.LikelihoodConfig(edge_table_directions=bad)
            )
    # The table needs a padding wider than the window (W = 10 here, pad 4).
    with pytest.raises(ValueError, match="pad_px"):
        _core.edge_log_terms(obs, pts, nrm, None, _core.LikelihoodConfig(edge_table_directions=8))
    with pytest.raises(ValueError, match="edge_table_directions"):
        _core.EdgeTable(obs, _core.LikelihoodConfig())
