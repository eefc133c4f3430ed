"""The Sec. 5 likelihood kernels against direct numpy implementations."""

import math

import numpy as np
import pytest
from handtrack import _core


def ref_log_pk(edges, theta, points, normals, visible, cfg):
    """log p_k of Sec. 5 written out in numpy, one row of steps per sample.

    p_k = 1 + 1/(sqrt(2 pi) sigma_e q lambda) sum_m exp(-(z_m - x_k)^2 / 2 sigma_e^2),
    z_m the edge pixels round(x_k - delta n_k + s n_k), s = -W..W (delta: edge_inset_px),
    off-image pixels never edges.
    Returns (log p_k per sample, smallest gating margin seen at an edge pixel).
    """
    # The kernel stores sample positions as float32 (EdgeSample).
    p = points.astype(np.float32).astype(np.float64)
    n = normals.astype(np.float32).astype(np.float64)
    p = p - cfg.edge_inset_px * n  # where the edge is expected: delta px inside the outline
    steps = np.arange(-cfg.search_px, cfg.search_px + 1, dtype=np.float64)
    px = p[:, :1] + steps * n[:, :1]
    py = p[:, 1:] + steps * n[:, 1:]
    ix = np.floor(px + 0.5)
    iy = np.floor(py + 0.5)
    h, w = edges.shape
    inside = (ix >= 0) & (iy >= 0) & (ix < w) & (iy < h)
    ixc = np.where(inside, ix, 0).astype(int)
    iyc = np.where(inside, iy, 0).astype(int)
    hit = inside & (edges[iyc, ixc] != 0)
    margin = np.inf
    if cfg.orientation_gating:
        t = theta[iyc, ixc].astype(np.float64)
        dot = np.abs(np.cos(t) * n[:, :1] + np.sin(t) * n[:, 1:])
        cos_tol = math.cos(cfg.orientation_tolerance_rad)
        if hit.any():
            margin = np.abs(dot - cos_tol)[hit].min()
        hit &= dot >= cos_tol
    scale = 1.0 / (math.sqrt(2 * math.pi) * cfg.sigma_e_px * cfg.q * cfg.lambda_per_px)
    weights = scale * np.exp(-(steps**2) / (2 * cfg.sigma_e_px**2))
    log_pk = np.log(1.0 + (hit * weights).sum(axis=1))
    return np.where(visible, log_pk, 0.0), margin


def random_spans(rng, h, w, rows):
    """Random valid spans (sorted, non-overlapping) and the mask they cover."""
    mask = np.zeros((h, w), np.uint8)
    spans = []
    for y in sorted(rng.choice(h, size=rows, replace=False)):
        cuts = np.sort(rng.choice(w + 1, size=2 * rng.integers(1, 4), replace=False))
        for b, e in cuts.reshape(-1, 2):
            spans.append((y, b, e))
            mask[y, b:e] = 1
    return np.array(spans, dtype=np.int64).reshape(-1, 3), mask


def unit(angles):
    return np.stack([np.cos(angles), np.sin(angles)], axis=1)


# ---- XOR (silhouette term) ----


@pytest.mark.parametrize("shape", [(1, 1), (7, 13), (240, 320)])
def test_xor_count_equals_numpy_on_random_masks(shape):
    rng = np.random.default_rng(sum(shape))
    for density in (0.0, 0.2, 0.7, 1.0):
        fg = (rng.random(shape) < density).astype(np.uint8)
        obs = _core.Observation.from_maps(np.zeros(shape, np.uint8), fg)
        assert obs.foreground_count == np.count_nonzero(fg)
        np.testing.assert_array_equal(obs.row_prefix[:, 1:], np.cumsum(fg, axis=1))
        for model_density in (0.0, 0.5, 1.0):
            model = rng.random(shape) < model_density
            expected = int(np.count_nonzero(fg.astype(bool) ^ model))
            assert _core.xor_count(obs, model) == expected
            assert _core.xor_count(obs, model.astype(np.uint8)) == expected
            spans = _core.spans_from_mask(model)
            assert _core.xor_count(obs, spans) == expected


def test_xor_count_equals_numpy_on_random_span_sets():
    rng = np.random.default_rng(42)
    h, w = 60, 90
    fg = (rng.random((h, w)) < 0.4).astype(np.uint8)
    obs = _core.Observation.from_maps(np.zeros((h, w), np.uint8), fg)
    for _ in range(50):
        spans, mask = random_spans(rng, h, w, rows=int(rng.integers(1, h)))
        assert _core.xor_count(obs, spans) == np.count_nonzero(fg.astype(bool) ^ mask.astype(bool))
    empty = np.zeros((0, 3), np.int64)
    assert _core.xor_count(obs, empty) == np.count_nonzero(fg)


@pytest.mark.parametrize("row_step", [2, 3, 8])
def test_xor_count_with_a_row_step_equals_numpy_on_the_sampled_rows(row_step):
    """row_step: the XOR on the rows y % row_step == 0, times the step; a mask's other
    rows are ignored. Out-of-range steps are a ValueError, not a crash."""
    rng = np.random.default_rng(row_step)
    h, w = 61, 90
    fg = (rng.random((h, w)) < 0.4).astype(np.uint8)
    obs = _core.Observation.from_maps(np.zeros((h, w), np.uint8), fg)
    for _ in range(20):
        spans, mask = random_spans(rng, h, w, rows=int(rng.integers(1, h)))
        xor = fg.astype(bool) ^ mask.astype(bool)
        expected = row_step * int(np.count_nonzero(xor[::row_step]))
        assert _core.xor_count(obs, spans, row_step=row_step) == expected
        assert _core.xor_count(obs, mask, row_step=row_step) == expected
    for bad in (0, -1, 9):
        with pytest.raises(ValueError, match="row_step"):
            _core.xor_count(obs, mask, row_step=bad)


def silhouette_scene(seed, model_fraction=0.3):
    """A random foreground (0/1 uint8), a random model mask (bool), and the observation
    of the foreground alone, 50 x 40 px."""
    rng = np.random.default_rng(seed)
    fg = (rng.random((50, 40)) < 0.3).astype(np.uint8)
    model = rng.random((50, 40)) < model_fraction
    return fg, model, _core.Observation.from_maps(np.zeros_like(fg), fg)


def test_silhouette_log_likelihood_is_the_paper_form():
    fg, model, obs = silhouette_scene(1)
    a_xor = np.count_nonzero(fg.astype(bool) ^ model)
    cfg = _core.LikelihoodConfig(sigma_s=0.2)
    expected = -0.5 * (a_xor / np.count_nonzero(fg) / 0.2) ** 2
    assert _core.silhouette_log_likelihood(obs, model, cfg) == pytest.approx(expected, rel=1e-12)
    cfg = _core.LikelihoodConfig(sigma_s=300.0, silhouette_relative=False)
    expected = -0.5 * (a_xor / 300.0) ** 2
    assert _core.silhouette_log_likelihood(obs, model, cfg) == pytest.approx(expected, rel=1e-12)


def test_silhouette_linear_form_and_reference_area():
    # log p_s = -A / sigma_s, A = XOR / reference area (|F| unless the observation names one).
    fg, model, obs = silhouette_scene(3)
    a_xor = np.count_nonzero(fg.astype(bool) ^ model)
    lin = _core.LikelihoodConfig(sigma_s=0.2, silhouette_linear=True)
    sq = _core.LikelihoodConfig(sigma_s=0.2)
    assert obs.reference_area_px == 0.0
    got = _core.silhouette_log_likelihood(obs, model, lin)
    assert got == pytest.approx(-a_xor / np.count_nonzero(fg) / 0.2, rel=1e-12)
    obs.reference_area_px = 123.0
    got = _core.silhouette_log_likelihood(obs, model, lin)
    assert got == pytest.approx(-a_xor / 123.0 / 0.2, rel=1e-12)
    got = _core.silhouette_log_likelihood(obs, model, sq)
    assert got == pytest.approx(-0.5 * (a_xor / 123.0 / 0.2) ** 2, rel=1e-12)
    px = _core.LikelihoodConfig(sigma_s=300.0, silhouette_relative=False, silhouette_linear=True)
    assert _core.silhouette_log_likelihood(obs, model, px) == pytest.approx(-a_xor / 300.0)
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="reference_area_px"):
            obs.reference_area_px = bad
    assert obs.reference_area_px == 123.0


@pytest.mark.parametrize("w", [0.0, 0.3, 1.0, 2.5])
def test_silhouette_uncovered_weight_weighs_the_two_halves_of_the_xor(w):
    # A = |M minus F| + w |F minus M|, counted directly in numpy.
    fg, model, obs = silhouette_scene(2, 0.45)  # a model larger than F: the halves differ
    on_background = np.count_nonzero(model & ~fg.astype(bool))
    uncovered = np.count_nonzero(fg.astype(bool) & ~model)
    assert on_background != uncovered
    area = on_background + w * uncovered
    cfg = _core.LikelihoodConfig(
        sigma_s=300.0, silhouette_relative=False, silhouette_uncovered_weight=w
    )
    expected = -0.5 * (area / 300.0) ** 2
    assert _core.silhouette_log_likelihood(obs, model, cfg) == pytest.approx(expected, rel=1e-12)
    cfg = _core.LikelihoodConfig(sigma_s=0.2, silhouette_uncovered_weight=w)
    expected = -0.5 * (area / np.count_nonzero(fg) / 0.2) ** 2
    assert _core.silhouette_log_likelihood(obs, model, cfg) == pytest.approx(expected, rel=1e-12)


# ---- Edge term ----


def test_edge_term_on_constructed_cases():
    h, w = 30, 40
    edges = np.zeros((h, w), np.uint8)
    edges[:, 20] = 1  # a vertical edge line at x = 20
    edges[5, 5] = 1
    # A narrow pad sends the samples near the border down the bounds-checked path.
    obs = _core.Observation.from_maps(edges, np.zeros_like(edges), pad_px=2)
    cfg = _core.LikelihoodConfig()
    points = np.array(
        [
            [20.0, 15.0],  # on the line, normal across it: one hit at s = 0
            [17.2, 15.0],  # 2.8 px left: hit at s = 3
            [20.0, 15.0],  # normal along the line: hits at every step
            [8.0, 9.0],  # (5, 5) on its diagonal, (8,9) - 5 * (0.6, 0.8) = (5, 5)
            [2.0, 2.0],  # nothing within reach
            [-5.0, 15.0],  # outside the image, line reaches x = 5: nothing
            [45.0, 15.0],  # outside the image; its search (x = 35..55) stays outside
            [26.0, -3.0],  # outside; the diagonal search meets the line at (20, 5)
        ]
    )
    normals = np.array(
        [[1, 0], [1, 0], [0, 1], [0.6, 0.8], [1, 0], [1, 0], [1, 0], [-0.6, 0.8]], dtype=np.float64
    )
    visible = np.ones(len(points), bool)
    got = _core.edge_log_terms(obs, points, normals, visible, cfg)
    ref, _ = ref_log_pk(edges, None, points, normals, visible, cfg)
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=0)
    scale = 1 / (math.sqrt(2 * math.pi) * 2.0 * 0.1 * 0.05)
    assert got[0] == pytest.approx(math.log1p(scale), rel=1e-12)
    assert got[1] == pytest.approx(math.log1p(scale * math.exp(-9 / 8)), rel=1e-12)
    assert got[4] == 0.0 and got[5] == 0.0 and got[6] == 0.0
    assert got[7] > 0.0  # slow (bounds-checked) path still finds in-image edges
    total = _core.edge_log_likelihood(obs, points, normals, visible, cfg)
    assert total == pytest.approx(ref.sum(), rel=1e-9)


def check_edge_terms_against_numpy(rng, shape, density, pad, cfg, k, beyond_px):
    """Random edges and orientations of `density`, k random samples reaching beyond_px
    past the image, 90 % visible: the kernels' log p_k and their sum equal ref_log_pk.
    Returns the reference log p_k."""
    h, w = shape
    edges = (rng.random((h, w)) < density).astype(np.uint8)
    theta = rng.uniform(-np.pi, np.pi, (h, w)).astype(np.float32)
    obs = _core.Observation.from_maps(edges, np.zeros_like(edges), theta, pad_px=pad)
    points = rng.uniform([-beyond_px, -beyond_px], [w + beyond_px, h + beyond_px], (k, 2))
    normals = unit(rng.uniform(0, 2 * np.pi, k))
    visible = rng.random(k) < 0.9
    ref, margin = ref_log_pk(edges, theta, points, normals, visible, cfg)
    # Gating compares float32 cosines with a float64 reference: keep clear of the boundary.
    assert margin > 1e-5
    got = _core.edge_log_terms(obs, points, normals, visible, cfg)
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-12)
    total = _core.edge_log_likelihood(obs, points, normals, visible, cfg)
    assert total == pytest.approx(ref.sum(), rel=1e-9)
    return ref


def small_case_config(gating, **fields):
    """A likelihood for small random cases: a 6 px window, a 0.4 rad gate if gating."""
    return _core.LikelihoodConfig(
        sigma_e_px=1.5,
        q=0.2,
        lambda_per_px=0.02,
        search_px=6,
        orientation_gating=gating,
        orientation_tolerance_rad=0.4,
        **fields,
    )


@pytest.mark.parametrize("gating", [False, True])
@pytest.mark.parametrize("pad", [0, 4, 32])
@pytest.mark.parametrize("inset", [0.0, 0.75, -2.5])
def test_edge_term_equals_numpy_on_random_cases(gating, pad, inset):
    cfg = small_case_config(gating, edge_inset_px=inset)
    rng = np.random.default_rng(100 + pad + gating)
    ref = check_edge_terms_against_numpy(rng, (24, 31), 0.2, pad, cfg, k=200, beyond_px=8)
    assert np.count_nonzero(ref) > (20 if gating else 60)  # not vacuous


@pytest.mark.parametrize("gating", [False, True])
@pytest.mark.parametrize("search_px", [0, 1, 2, 5, 9, 10, 11, 15, 16, 17, 31, 32, 33, 64])
def test_edge_term_equals_numpy_at_every_window_size(search_px, gating):
    """Windows up to 16 px run a kernel compiled for their size, larger ones a loop over
    W (in 64-step blocks past W = 31); all must give the formula. The points reach
    beyond the padded map, so every size also runs the bounds-checked path."""
    cfg = _core.LikelihoodConfig(
        sigma_e_px=max(1.0, search_px / 3),
        search_px=search_px,
        orientation_gating=gating,
        orientation_tolerance_rad=0.4,
        edge_inset_px=min(0.5, search_px),
    )
    rng = np.random.default_rng(7 + search_px)
    ref = check_edge_terms_against_numpy(rng, (40, 53), 0.15, 4, cfg, k=600, beyond_px=6)
    assert np.count_nonzero(ref) > 10  # not vacuous


def test_edge_inset_moves_the_expected_edge_inside_the_outline():
    edges = np.zeros((30, 40), np.uint8)
    edges[:, 20] = 1  # an edge line at x = 20
    obs = _core.Observation.from_maps(edges, np.zeros_like(edges))
    scale = 1 / (math.sqrt(2 * math.pi) * 2.0 * 0.1 * 0.05)
    outward = np.array([[1.0, 0.0]])
    for x, inset, s in [(21.0, 1.0, 0), (20.0, 1.0, 1), (24.0, 2.0, 2), (18.0, -2.0, 0)]:
        cfg = _core.LikelihoodConfig(edge_inset_px=inset)
        got = _core.edge_log_terms(obs, np.array([[x, 15.0]]), outward, None, cfg)[0]
        # The search runs from x - inset: the line is s px from where the edge is expected.
        assert got == pytest.approx(math.log1p(scale * math.exp(-(s**2) / 8)), rel=1e-12), x
    for bad in (float("nan"), 10.5, -11.0):
        with pytest.raises(ValueError, match="edge_inset_px"):
            _core.edge_log_terms(
                obs,
                np.array([[20.0, 15.0]]),
                outward,
                None,
                _core.LikelihoodConfig(edge_inset_px=bad),
            )


def test_gating_keeps_parallel_edges_either_sign():
    edges = np.zeros((20, 20), np.uint8)
    edges[10, 12] = 1
    cfg = _core.LikelihoodConfig(orientation_gating=True, orientation_tolerance_rad=0.3)
    pt, nrm = np.array([[10.0, 10.0]]), np.array([[1.0, 0.0]])
    for t, kept in [(0.0, True), (np.pi, True), (-0.25, True), (np.pi / 2, False), (0.4, False)]:
        theta = np.zeros((20, 20), np.float32)
        theta[10, 12] = t
        obs = _core.Observation.from_maps(edges, np.zeros_like(edges), theta)
        value = _core.edge_log_likelihood(obs, pt, nrm, None, cfg)
        assert (value > 0) == kept, t
        assert _core.edge_log_likelihood(obs, pt, nrm, None, _core.LikelihoodConfig()) > 0


def test_no_edges_gives_zero_per_sample():
    obs = _core.Observation.from_maps(np.zeros((40, 40), np.uint8), np.zeros((40, 40), np.uint8))
    rng = np.random.default_rng(0)
    points = rng.uniform(0, 40, (100, 2))
    normals = unit(rng.uniform(0, 2 * np.pi, 100))
    np.testing.assert_array_equal(_core.edge_log_terms(obs, points, normals), np.zeros(100))


def test_real_edges_prefer_the_true_outline():
    """On a frame's Canny edges, samples on a drawn outline beat shifted ones."""
    import cv2

    bgr = np.full((240, 320, 3), 40, np.uint8)
    cv2.circle(bgr, (160, 120), 50, (90, 140, 200), -1)
    obs = _core.Observation.from_frame(bgr, foreground=np.zeros((240, 320), np.uint8))
    a = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    normals = unit(a)
    on = np.array([160, 120]) + 50 * normals
    cfg = _core.LikelihoodConfig(orientation_gating=True)
    best = _core.edge_log_likelihood(obs, on, normals, None, cfg)
    for shift in (3.0, 6.0):
        shifted = _core.edge_log_likelihood(obs, on + [shift, 0], normals, None, cfg)
        assert shifted < best
    assert best > 200 * 2.0  # most samples find their edge


def test_likelihood_parts_combine_eq5():
    rng = np.random.default_rng(3)
    edges = (rng.random((50, 60)) < 0.1).astype(np.uint8)
    fg = (rng.random((50, 60)) < 0.4).astype(np.uint8)
    model = rng.random((50, 60)) < 0.4
    obs = _core.Observation.from_maps(edges, fg)
    points = rng.uniform(0, 50, (80, 2))
    normals = unit(rng.uniform(0, 2 * np.pi, 80))
    visible = rng.random(80) < 0.8
    cfg = _core.LikelihoodConfig(edge_weight=0.5, silhouette_weight=2.0)
    parts = _core.likelihood_parts(obs, points, normals, visible, model, cfg)
    edge = _core.edge_log_likelihood(obs, points, normals, visible, cfg)
    sil = _core.silhouette_log_likelihood(obs, model, cfg)
    assert parts.edge_log == pytest.approx(edge, rel=1e-12)
    assert parts.silhouette_log == pytest.approx(sil, rel=1e-12)
    assert parts.xor_px == np.count_nonzero(fg.astype(bool) ^ model)
    assert parts.model_area_px == np.count_nonzero(model)
    assert parts.visible_samples == np.count_nonzero(visible)
    assert parts.log_likelihood == pytest.approx(0.5 * edge + 2.0 * sil, rel=1e-12)
    assert parts.objective == -parts.log_likelihood


# ---- Config and bad input ----


def test_config_fields_are_settable_and_validated():
    cfg = _core.LikelihoodConfig(search_px=5, q=0.3)
    cfg.sigma_e_px = 1.25
    assert (cfg.search_px, cfg.q, cfg.sigma_e_px) == (5, 0.3, 1.25)
    assert "sigma_e_px=1.25" in repr(cfg) and "search_px=5" in repr(cfg)
    with pytest.raises(TypeError, match="bogus"):
        _core.LikelihoodConfig(bogus=1)
    obs = _core.Observation.from_maps(np.zeros((5, 5), np.uint8), np.zeros((5, 5), np.uint8))
    pts, nrm = np.zeros((1, 2)), np.array([[1.0, 0.0]])
    for field, value in [
        ("sigma_e_px", 0.0),
        ("q", 1.5),
        ("search_px", 65),
        ("sigma_s", -1.0),
        ("silhouette_uncovered_weight", -0.5),
    ]:
        with pytest.raises(ValueError, match=field):
            _core.edge_log_likelihood(obs, pts, nrm, None, _core.LikelihoodConfig(**{field: value}))


def test_bad_input_raises_value_error_naming_the_argument():
    obs = _core.Observation.from_maps(np.zeros((10, 10), np.uint8), np.zeros((10, 10), np.uint8))
    pts, nrm = np.zeros((3, 2)), unit(np.zeros(3))
    with pytest.raises(ValueError, match="points"):
        _core.edge_log_likelihood(obs, np.zeros((3, 3)), nrm)
    with pytest.raises(ValueError, match="points"):
        _core.edge_log_likelihood(obs, np.array([[np.nan, 1.0]] * 3), nrm)
    with pytest.raises(ValueError, match="normals"):
        _core.edge_log_likelihood(obs, pts, unit(np.zeros(2)))
    with pytest.raises(ValueError, match="normals"):
        _core.edge_log_likelihood(obs, pts, np.full((3, 2), np.inf))
    with pytest.raises(ValueError, match="visible"):
        _core.edge_log_likelihood(obs, pts, nrm, np.ones(3, np.int32))
    with pytest.raises(ValueError, match="visible"):
        _core.edge_log_likelihood(obs, pts, nrm, np.ones(2, bool))
    with pytest.raises(ValueError, match="mask_or_spans"):
        _core.xor_count(obs, np.zeros((10, 11), np.uint8))
    with pytest.raises(ValueError, match="mask_or_spans"):
        _core.xor_count(obs, np.zeros((10, 10), np.float64))
    with pytest.raises(ValueError, match="mask_or_spans"):
        _core.xor_count(obs, np.zeros((4, 2), np.int64))
    with pytest.raises(ValueError, match=r"spans\[1\]"):
        _core.xor_count(obs, np.array([[3, 0, 4], [2, 0, 4]]))  # unsorted
    with pytest.raises(ValueError, match=r"spans\[0\]"):
        _core.xor_count(obs, np.array([[3, 0, 11]]))  # beyond the image
    with pytest.raises(ValueError, match="edges"):
        _core.Observation.from_maps(np.zeros((10, 10), np.float32), np.zeros((10, 10), np.uint8))
    with pytest.raises(ValueError, match="foreground"):
        _core.Observation.from_maps(np.zeros((10, 10), np.uint8), np.zeros((9, 10), np.uint8))
    with pytest.raises(ValueError, match="orientation"):
        _core.Observation.from_maps(
            np.ones((10, 10), np.uint8), np.zeros((10, 10), np.uint8), np.full((10, 10), np.nan)
        )
