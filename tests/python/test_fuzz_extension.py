"""Property-based fuzzing of every function and class handtrack._core exposes.

Each call gets random shapes, dtypes (float/int/bool/complex/float16),
memory layouts (C, Fortran, strided, reversed), NaN/inf/huge values, empty
arrays, wrong channel counts and non-arrays. The contract: a valid result or
a Python exception (ValueError, TypeError, RuntimeError) -- never a crash,
never garbage. A crash (segfault, abort, sanitizer report) kills the pytest
process, which is the failure this file exists to catch; run it under
scripts/sanitize.sh to turn silent memory errors into crashes too.

Profile: HANDTRACK_FUZZ_EXAMPLES sets max_examples per test (default 25, the
CI profile). HANDTRACK_FUZZ_REPORT=path appends {"test": cases} JSON lines,
which is how the totals in BENCHMARKS.md were counted.
"""

from __future__ import annotations

import json
import os
import pickle
from pathlib import Path

import numpy as np
import pytest
from handtrack import _core
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

EXAMPLES = int(os.environ.get("HANDTRACK_FUZZ_EXAMPLES", "25"))
FUZZ = settings(
    max_examples=EXAMPLES,
    deadline=None,
    database=None,
    suppress_health_check=list(HealthCheck),
)
OK_ERRORS = (ValueError, TypeError, RuntimeError)
CASES: dict[str, int] = {}


def _count(name: str) -> None:
    CASES[name] = CASES.get(name, 0) + 1


def teardown_module(module):
    path = os.environ.get("HANDTRACK_FUZZ_REPORT")
    if path and CASES:
        with open(path, "a", encoding="utf-8") as f:
            f.write(json.dumps({"examples_setting": EXAMPLES, **CASES}) + "\n")


def _validated(cfg):
    cfg.validate()
    return cfg


def call(name, fn, *args, **kwargs):
    """fn(*args) -> result, or None if it raised one of the allowed exceptions."""
    _count(name)
    try:
        return fn(*args, **kwargs)
    except OK_ERRORS:
        return None


# ---------------------------------------------------------------- strategies

DTYPES = [
    np.float64,
    np.float32,
    np.float16,
    np.int64,
    np.int32,
    np.uint8,
    np.uint16,
    np.bool_,
    np.complex128,
]
LAYOUTS = ["C", "F", "strided", "reversed"]


def relayout(a: np.ndarray, how: str) -> np.ndarray:
    if how == "F":
        return np.asfortranarray(a)
    if how == "strided" and a.ndim >= 1:
        wide = np.repeat(a, 2, axis=-1)
        return wide[..., ::2]
    if how == "reversed" and a.ndim >= 1:
        return np.ascontiguousarray(a[::-1])[::-1]
    return a


@st.composite
def any_array(draw, max_dims=4, max_side=8):
    """Any dtype, any shape (empty included), any layout, any values."""
    dtype = draw(st.sampled_from(DTYPES))
    shape = draw(hnp.array_shapes(min_dims=0, max_dims=max_dims, min_side=0, max_side=max_side))
    a = draw(hnp.arrays(dtype, shape))
    return relayout(a, draw(st.sampled_from(LAYOUTS)))


WILD_FLOATS = st.one_of(
    st.floats(-1e3, 1e3),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, 1e300, -1e300, 1e154, 3e9, np.nan, np.inf, -np.inf]),
)


@st.composite
def float_array(draw, shape, elements=WILD_FLOATS, dtypes=(np.float64, np.float32, np.int32)):
    """An array of a given (valid) shape: right shape, wild values, any layout."""
    dtype = draw(st.sampled_from(dtypes))
    a = draw(hnp.arrays(np.float64, shape, elements=elements))
    if np.dtype(dtype).kind != "f":
        a = np.nan_to_num(np.clip(a, -1e6, 1e6)).astype(dtype)
    else:
        with np.errstate(over="ignore"):
            a = a.astype(dtype)
    return relayout(a, draw(st.sampled_from(LAYOUTS)))


def rows(cols, max_rows=5, elements=WILD_FLOATS):
    return st.one_of(
        hnp.array_shapes(min_dims=1, max_dims=1, min_side=0, max_side=max_rows).map(
            lambda s: (s[0], cols)
        ),
        st.just((cols,)),
    ).flatmap(lambda shape: float_array(shape, elements))


def argument(valid):
    """Mostly a well-shaped value, sometimes anything at all."""
    junk = st.one_of(
        any_array(),
        st.none(),
        st.integers(-5, 5),
        st.floats(allow_nan=True),
        st.text(max_size=3),
        st.lists(st.floats(allow_nan=True), max_size=4),
        st.just([[1.0, 2.0], [3.0]]),
    )
    return st.one_of(valid, valid, valid, junk)


@st.composite
def states(draw, n_max=4):
    """(N, 26) or (26,) states: plausible poses, with wild entries mixed in."""
    lo, hi = np.asarray(_core.DOF_LOWER), np.asarray(_core.DOF_UPPER)
    one = draw(st.booleans())
    n = 1 if one else draw(st.integers(0, n_max))
    u = draw(hnp.arrays(np.float64, (n, 26), elements=st.floats(0, 1)))
    x = lo + u * (np.minimum(hi, 1e4) - np.maximum(lo, -1e4))
    x[:, 5] = draw(st.floats(-100, 2000))
    x[:, 3:5] = draw(st.floats(-600, 600))
    if draw(st.booleans()):
        mask = draw(hnp.arrays(np.bool_, x.shape))
        x[mask] = draw(WILD_FLOATS)
    x = x[0] if one else x
    return relayout(x, draw(st.sampled_from(LAYOUTS)))


# ------------------------------------------------------------- fixed objects

W, H = 48, 36
CAMERA = _core.Camera(W, H, 60.0, 60.0, 24.0, 18.0)
MODEL = _core.HandModel()
PCFG = _core.ProjectionConfig()
PCFG.num_samples = 64
PROJECTOR = _core.Projector(MODEL, CAMERA, PCFG)
EVALUATOR = _core.HandEvaluator(PROJECTOR)
_rng = np.random.default_rng(0)
EDGES = (_rng.random((H, W)) < 0.2).astype(np.uint8)
FG = np.zeros((H, W), np.uint8)
FG[8:28, 12:36] = 1
OBS = _core.Observation.from_maps(EDGES, FG, None, 8)
FEASIBLE = _core.FeasibleSpace(_rng.uniform(-1, 1, (40, 3)))
REST = np.zeros(26)
REST[5] = 300.0


def images(channels=(1, 3), sizes=(0, 12)):
    """uint8 images (mostly) of random size/channels and layout, or other dtypes."""

    @st.composite
    def build(draw):
        h = draw(st.integers(*sizes))
        w = draw(st.integers(*sizes))
        c = draw(st.sampled_from([None, 1, 2, 3, 4]))
        shape = (h, w) if c is None else (h, w, c)
        dtype = draw(st.sampled_from([np.uint8] * 6 + [np.bool_, np.uint16, np.float32, np.int8]))
        a = draw(hnp.arrays(dtype, shape))
        return relayout(a, draw(st.sampled_from(["C", "C", "C"] + LAYOUTS)))

    return build()


# ---------------------------------------------------------- hand model


@FUZZ
@given(st.floats(allow_nan=True, allow_infinity=True), st.data())
def test_hand_shape_and_model(length, data):
    shape = call("HandShape", _core.HandShape, length)
    if shape is None:
        shape = _core.HandShape()
    field = data.draw(st.sampled_from(["base_mm", "length_mm", "radius_mm", "palm", "wrist"]))
    if field in ("palm", "wrist"):
        name = "palm_thickness_mm" if field == "palm" else "wrist_width_mm"
        call("HandShape.set", setattr, shape, name, data.draw(argument(WILD_FLOATS)))
    else:
        cur = np.asarray(getattr(shape, field))
        value = data.draw(argument(float_array(cur.shape)))
        call("HandShape.set", setattr, shape, field, value)
    call("HandShape.validate", shape.validate)
    copy = pickle.loads(pickle.dumps(shape.copy()))
    np.testing.assert_array_equal(np.asarray(copy.length_mm), np.asarray(shape.length_mm))
    model = call("HandModel", _core.HandModel, shape)
    if model is None:
        return
    x = data.draw(argument(states()))
    kp = call("keypoints_flat", model.keypoints_flat, x)
    if kp is not None:
        xa = np.asarray(x, dtype=float).reshape(-1, 26)
        assert kp.shape == (xa.shape[0], 63)
        if np.all(np.abs(xa) < 1e6):
            assert np.all(np.isfinite(kp))
    d = call("solids", model.solids, x)
    if d is not None:
        assert d["frustum_ends_mm"].shape == (15, 6) and d["palm_corners_mm"].shape == (8, 3)


@FUZZ
@given(
    st.tuples(*[st.one_of(st.integers(-10, 20000), WILD_FLOATS)] * 6),
    argument(rows(3)),
)
def test_camera(params, points):
    cam = call("Camera", _core.Camera, *params)
    if cam is None:
        return
    assert 1 <= cam.width <= 16384 and cam.fx > 0
    px = call("project_flat", cam.project_flat, points)
    if px is not None:
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        assert px.shape == (p.shape[0], 2)
        ok = np.all(np.isfinite(p), axis=1) & (p[:, 2] > 1) & np.all(np.abs(p) < 1e6, axis=1)
        assert np.all(np.isfinite(px[ok]))


# ---------------------------------------------------------- projection


@FUZZ
@given(
    st.integers(-10, 200_000),
    st.integers(-10, 100),
    WILD_FLOATS,
    WILD_FLOATS,
    WILD_FLOATS,
    argument(states()),
    st.one_of(
        st.none(),
        st.tuples(*[st.integers(-(2**31), 2**31 - 1)] * 4),
        st.tuples(
            st.integers(-60, 60), st.integers(-60, 60), st.integers(-2, 80), st.integers(-2, 80)
        ),
        st.lists(st.integers(-5, 50), max_size=6),
    ),
)
def test_projector(num_samples, circle_points, circle_tol, near, tol, x, roi):
    cfg = _core.ProjectionConfig()
    for name, v in (
        ("num_samples", num_samples),
        ("circle_points", circle_points),
        ("circle_tolerance_px", circle_tol),
        ("near_mm", near),
        ("occlusion_tolerance_mm", tol),
    ):
        call("ProjectionConfig.set", setattr, cfg, name, v)
    if cfg.num_samples > 2000 or cfg.circle_points > 64:
        cfg.num_samples = min(cfg.num_samples, 2000)
    proj = call("Projector", _core.Projector, MODEL, CAMERA, cfg)
    if proj is None:
        proj = PROJECTOR
    es = call("edge_samples", proj.edge_samples, x)
    if es is not None:
        k = proj.config.num_samples
        assert es["points_px"].shape[1:] == (k, 2) and es["solid"].shape == (k,)
        assert np.all(es["visible"] <= np.isfinite(es["points_px"]).all(axis=2))
    outl = call("outlines", proj.outlines, x)
    if outl is not None:
        assert len(outl) == _core.NUM_SOLIDS
    m = call("silhouette", proj.silhouette, x, roi)
    if m is not None:
        assert m.dtype == np.uint8 and set(np.unique(m)) <= {0, 1}
        if roi is None:
            assert m.shape == (H, W)


# ---------------------------------------------------------- image cues

CUE_FIELDS = {
    "blur_sigma_px": WILD_FLOATS,
    "canny_low": WILD_FLOATS,
    "canny_high": WILD_FLOATS,
    "sobel_aperture": st.integers(-3, 9),
    "canny_l2": st.booleans(),
    "morph_kernel_px": st.integers(-5, 50),
    "morph_open_iterations": st.integers(-3, 5),
    "morph_close_iterations": st.integers(-3, 5),
    "skin_threshold_llr": WILD_FLOATS,
    "search_pad_px": st.integers(-5, 2000),
}


@st.composite
def cue_configs(draw):
    kw = draw(
        st.dictionaries(st.sampled_from(sorted(CUE_FIELDS) + ["bogus"]), st.none(), max_size=3)
    )
    kw = {k: (draw(CUE_FIELDS[k]) if k in CUE_FIELDS else 1) for k in kw}
    cfg = call("CueConfig", lambda: _core.CueConfig(**kw))
    # The image functions below get validated configs only (they document that).
    if cfg is None or call("CueConfig.validate", _validated, cfg) is None:
        cfg = _core.CueConfig()
    repr(cfg)
    return cfg


@FUZZ
@given(images(), argument(images()), cue_configs(), st.integers(-4, 300), st.data())
def test_skin_background_observation(bgr, mask, cfg, bins, data):
    skin = call("SkinModel", _core.SkinModel, bins)
    if skin is None:
        skin = _core.SkinModel()
    else:
        assert skin.table.shape == (skin.bins, skin.bins)
    table = data.draw(argument(float_array((skin.bins, skin.bins))))
    call("SkinModel.from_table", _core.SkinModel.from_table, table)
    valid = data.draw(st.one_of(st.none(), images()))
    smooth = data.draw(st.one_of(st.floats(0, 5), WILD_FLOATS))
    prior = data.draw(st.one_of(st.floats(0, 1), WILD_FLOATS))
    call("SkinModel.learn", skin.learn, bgr, mask, valid, smooth, prior)
    assert np.all(np.isfinite(skin.table))
    m = call("SkinModel.classify", skin.classify, bgr, cfg)
    if m is not None:
        assert m.shape == bgr.shape[:2] and set(np.unique(m)) <= {0, 1}
    llr = call("SkinModel.log_likelihood_ratio", skin.log_likelihood_ratio, bgr)
    if llr is not None:
        assert llr.shape == bgr.shape[:2] and not np.any(np.isnan(llr))

    thr = data.draw(st.one_of(st.floats(0, 100), WILD_FLOATS))
    bg = call("BackgroundSubtractor.from_image", _core.BackgroundSubtractor.from_image, bgr, thr)
    if bg is not None:
        frame = data.draw(st.one_of(st.just(bgr), images()))
        fg = call("BackgroundSubtractor.apply", bg.apply, frame, cfg)
        if fg is not None:
            assert fg.shape == bgr.shape[:2]
    mog = call(
        "BackgroundSubtractor.mog2",
        _core.BackgroundSubtractor.mog2,
        data.draw(st.integers(-3, 50)),
        data.draw(WILD_FLOATS),
        data.draw(st.booleans()),
        data.draw(WILD_FLOATS),
    )
    if mog is not None:
        assert mog.is_mog2
        for _ in range(2):
            call("BackgroundSubtractor.apply", mog.apply, data.draw(images()), cfg)

    fg_arg = data.draw(st.one_of(st.none(), images()))
    obs = call(
        "Observation.from_frame",
        _core.Observation.from_frame,
        bgr,
        fg_arg,
        cfg,
        data.draw(st.one_of(st.none(), st.just(skin))),
    )
    if obs is not None:
        assert (obs.height, obs.width) == bgr.shape[:2]
        assert obs.edges.shape == bgr.shape[:2]
        assert 0 <= obs.foreground_count <= obs.width * obs.height
        assert obs.row_prefix.shape == (obs.height, obs.width + 1)
        assert np.all(np.isfinite(obs.orientation))


@FUZZ
@given(images(sizes=(0, 20)), argument(images(sizes=(0, 20))), st.data())
def test_observation_from_maps(edges, fg, data):
    orient = data.draw(
        st.one_of(
            st.none(), argument(float_array(edges.shape[:2], dtypes=(np.float32, np.float64)))
        )
    )
    pad = data.draw(st.one_of(st.integers(0, 70), st.integers(-(2**31), 2**31 - 1)))
    obs = call("Observation.from_maps", _core.Observation.from_maps, edges, fg, orient, pad)
    if obs is None:
        return
    assert obs.edges.shape == (obs.height, obs.width) and obs.pad_px == pad
    assert int(obs.row_prefix[:, -1].sum()) == obs.foreground_count
    repr(obs)
    # The likelihood kernels on this observation, with points anywhere.
    pts = data.draw(rows(2, max_rows=6))
    nrm = data.draw(float_array(np.asarray(pts).shape))
    cfg = data.draw(likelihood_configs())
    v = call("edge_log_likelihood", _core.edge_log_likelihood, obs, pts, nrm, None, cfg)
    if v is not None:
        assert np.isfinite(v)


# ---------------------------------------------------------- likelihood

LIK_FIELDS = {
    "sigma_e_px": WILD_FLOATS,
    "q": st.one_of(st.floats(0, 1), WILD_FLOATS),
    "lambda_per_px": WILD_FLOATS,
    "search_px": st.integers(-5, 100),
    "orientation_gating": st.booleans(),
    "orientation_tolerance_rad": WILD_FLOATS,
    "edge_table_directions": st.integers(-2, 70),
    "sigma_s": WILD_FLOATS,
    "silhouette_linear": st.booleans(),
    "silhouette_relative": st.booleans(),
    "silhouette_min_area_px": WILD_FLOATS,
    "silhouette_uncovered_weight": WILD_FLOATS,
    "edge_weight": WILD_FLOATS,
    "silhouette_weight": WILD_FLOATS,
}


@st.composite
def likelihood_configs(draw):
    kw = draw(st.dictionaries(st.sampled_from(sorted(LIK_FIELDS)), st.none(), max_size=3))
    kw = {k: draw(LIK_FIELDS[k]) for k in kw}
    cfg = call("LikelihoodConfig", lambda: _core.LikelihoodConfig(**kw))
    if cfg is None or call("LikelihoodConfig.validate", _validated, cfg) is None:
        cfg = _core.LikelihoodConfig()
    repr(cfg)
    return cfg


@FUZZ
@given(images(sizes=(1, 20)), st.data())
def test_edge_table(edges, data):
    pad = data.draw(st.integers(0, 40))
    fg = np.zeros(edges.shape[:2], np.uint8)
    obs = call("Observation.from_maps", _core.Observation.from_maps, edges, fg, None, pad)
    if obs is None:
        return
    cfg = data.draw(likelihood_configs())
    table = call("EdgeTable", _core.EdgeTable, obs, cfg)
    if table is None:
        return
    assert table.directions == cfg.edge_table_directions >= 1
    d = data.draw(st.integers(-2, table.directions + 2))
    x, y = data.draw(st.integers(-100, 100)), data.draw(st.integers(-100, 100))
    v = call("EdgeTable.at", table.at, d, x, y)
    assert v is not None and np.isfinite(v) and v >= 0
    args = [data.draw(WILD_FLOATS) for _ in range(4)]
    v = call("EdgeTable.sum", table.sum, *args)
    # Off the grid, and for non-finite positions or normals, the sum is 0, not NaN.
    assert v is not None and np.isfinite(v) and v > -1e-9


@FUZZ
@given(argument(rows(2, max_rows=8)), st.data())
def test_edge_kernels(points, data):
    shape = points.shape if isinstance(points, np.ndarray) else (3, 2)
    normals = data.draw(argument(float_array(shape)))
    visible = data.draw(
        st.one_of(
            st.none(),
            hnp.arrays(np.bool_, (shape[0],) if len(shape) == 2 else (1,)),
            any_array(max_dims=2),
        )
    )
    cfg = data.draw(likelihood_configs())
    s = call("edge_log_likelihood", _core.edge_log_likelihood, OBS, points, normals, visible, cfg)
    t = call("edge_log_terms", _core.edge_log_terms, OBS, points, normals, visible, cfg)
    if s is not None:
        assert np.isfinite(s)
    if t is not None:
        assert np.all(np.isfinite(t))
        assert s is not None and s == pytest.approx(t.sum(), rel=1e-6, abs=1e-6)
    call(
        "_time_edge_log_likelihood",
        _core._time_edge_log_likelihood,
        OBS,
        points,
        normals,
        cfg,
        data.draw(st.integers(-1, 2)),
    )


@st.composite
def spans_or_masks(draw):
    kind = draw(st.sampled_from(["mask", "spans", "junk"]))
    if kind == "mask":
        h = draw(st.sampled_from([H, H, 0, 1, H + 1]))
        w = draw(st.sampled_from([W, W, 0, W - 1]))
        return relayout(
            draw(hnp.arrays(draw(st.sampled_from([np.uint8, np.bool_])), (h, w))),
            draw(st.sampled_from(LAYOUTS)),
        )
    if kind == "spans":
        n = draw(st.integers(0, 6))
        el = st.one_of(st.integers(-2, W + 2), st.integers(-(2**62), 2**62))
        dtype = draw(st.sampled_from([np.int64, np.int32, np.uint16, np.uint64]))
        a = draw(hnp.arrays(np.int64, (n, draw(st.sampled_from([3, 3, 2, 4]))), elements=el))
        if dtype != np.int64:
            a = a.astype(dtype)
        return relayout(a, draw(st.sampled_from(LAYOUTS)))
    return draw(any_array(max_dims=3))


@FUZZ
@given(spans_or_masks(), likelihood_configs(), st.data())
def test_silhouette_kernels(ms, cfg, data):
    n = call("xor_count", _core.xor_count, OBS, ms)
    if n is not None:
        assert 0 <= n <= W * H
    v = call("silhouette_log_likelihood", _core.silhouette_log_likelihood, OBS, ms, cfg)
    if v is not None:
        assert not np.isnan(v)
    call("_time_xor_count", _core._time_xor_count, OBS, ms, data.draw(st.integers(-1, 2)))
    sp = call("spans_from_mask", _core.spans_from_mask, ms)
    if sp is not None:
        assert sp.ndim == 2 and sp.shape[1] == 3
        m = np.asarray(ms)
        assert int((sp[:, 2] - sp[:, 1]).sum()) == int(np.count_nonzero(m))
        if m.shape == (H, W):
            assert _core.xor_count(OBS, sp) == _core.xor_count(OBS, m)
    pts = data.draw(rows(2, max_rows=4))
    nrm = data.draw(float_array(np.shape(pts)))
    vis = data.draw(st.one_of(st.none(), any_array(max_dims=1)))
    p = call("likelihood_parts", _core.likelihood_parts, OBS, pts, nrm, vis, ms, cfg)
    if p is not None:
        assert np.isfinite(p.edge_log) and not np.isnan(p.log_likelihood)
        repr(p)


# ---------------------------------------------------------- feasible space


@FUZZ
@given(
    argument(st.integers(1, 30).flatmap(lambda n: float_array((n, 3)))),
    st.sampled_from(["kdtree", "randomized", "bogus"]),
    st.integers(-2, 6),
    st.integers(-2, 200),
    st.integers(-2, 20),
    st.data(),
)
def test_feasible_space(samples, index, trees, checks, leaf, data):
    fs = call(
        "FeasibleSpace",
        _core.FeasibleSpace,
        samples,
        index=index,
        trees=trees,
        checks=checks,
        leaf_max_size=leaf,
    )
    if fs is None:
        fs = FEASIBLE
    repr(fs)
    theta = data.draw(argument(rows(fs.dim, max_rows=6)))
    k = data.draw(st.integers(-1, fs.size + 1))
    threads = data.draw(st.integers(-2, 3))
    r = call("FeasibleSpace.knn", fs.knn, theta, k, num_threads=threads)
    if r is not None:
        idx, dist = r
        assert np.all((idx >= 0) & (idx < fs.size))
        assert np.all(np.isfinite(dist)) and np.all(dist >= 0)
        assert np.all(np.diff(np.atleast_2d(dist), axis=1) >= -1e-9)
    near = call("FeasibleSpace.nearest", fs.nearest, theta, num_threads=threads)
    if near is not None:
        assert np.all((near >= 0) & (near < fs.size))
    proj = call("FeasibleSpace.project", fs.project, theta, num_threads=threads)
    if proj is not None:
        assert np.all(np.isfinite(proj))


@settings(FUZZ, max_examples=max(5, EXAMPLES // 5))
@given(st.binary(max_size=300), st.integers(0, 400), st.data())
def test_feasible_space_load_corrupt_files(junk, cut, data):
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        good = os.path.join(d, "good.bin")
        fs = _core.FeasibleSpace(
            np.asarray(data.draw(st.integers(1, 20)) * [[0.5, 1, 2]]),
            index=data.draw(st.sampled_from(["kdtree", "randomized"])),
        )
        fs.save(good)
        blob = Path(good).read_bytes()
        # A randomized forest's size varies from build to build (FLANN seeds from
        # std::random_device): draw a position independent of it, so hypothesis
        # replays the same case.
        pos = data.draw(st.integers(0, 2**20)) % max(len(blob), 1)
        variants = [junk, blob[:cut], blob[:pos] + junk + blob[pos + len(junk) :]]
        for v in variants:
            path = os.path.join(d, "bad.bin")
            with open(path, "wb") as f:
                f.write(v)
            loaded = call("FeasibleSpace.load", _core.FeasibleSpace.load, path)
            if loaded is not None:
                # Whatever loaded must answer queries within its own sample set.
                if loaded.dim >= 1 and loaded.size >= 1:
                    i = call("FeasibleSpace.nearest", loaded.nearest, np.zeros(loaded.dim))
                    if i is not None:
                        assert 0 <= int(i[0]) < loaded.size


def test_feasible_space_load_every_damaged_byte_and_cut(tmp_path):
    """Deterministic form of the case above that once killed the interpreter:
    FLANN's loader throws from a destructor (std::terminate) on a damaged index,
    so load() must refuse every one-byte change and every truncation first."""
    for index in ("kdtree", "randomized"):
        fs = _core.FeasibleSpace(np.arange(36.0).reshape(12, 3) % 7, index=index)
        good = tmp_path / f"{index}.bin"
        fs.save(str(good))
        blob = good.read_bytes()
        back = _core.FeasibleSpace.load(str(good))
        assert back.size == 12 and back.dim == 3
        bad = tmp_path / "bad.bin"
        for i in range(len(blob)):
            for v in (blob[:i] + bytes([blob[i] ^ 0x5A]) + blob[i + 1 :], blob[:i]):
                bad.write_bytes(v)
                with pytest.raises(ValueError, match="load: "):
                    _core.FeasibleSpace.load(str(bad))


# ---------------------------------------------------------- Nelder-Mead

OBJECTIVES = ["sphere", "quadratic", "rosenbrock", "griewank", "shekel", "six_hump_camel", "x"]
COEF = st.one_of(st.sampled_from([1.0, 2.0, 0.5, 0.5]), WILD_FLOATS)


@FUZZ
@given(
    st.sampled_from(OBJECTIVES),
    argument(st.integers(1, 5).flatmap(lambda n: float_array((n + 1, n)))),
    st.booleans(),
    st.integers(-2, 4),
    st.data(),
)
def test_nelder_mead(objective, simplex, use_feasible, offset, data):
    feasible = FEASIBLE if use_feasible else None
    eps = data.draw(st.one_of(st.floats(1e-9, 1), WILD_FLOATS))
    it = data.draw(st.integers(-1, 40))
    coef = [data.draw(COEF) for _ in range(4)]
    reseed = data.draw(st.booleans())

    def fun(x):
        assert isinstance(x, np.ndarray) and x.dtype == np.float64 and x.ndim == 1
        kind = data.draw(st.sampled_from(["ok", "ok", "ok", "nan", "vector", "str", "raise"]))
        if kind == "ok":
            return float(np.sum(np.minimum(x * x, 1e300)))
        if kind == "nan":
            return np.nan
        if kind == "vector":
            return x
        if kind == "str":
            return "f"
        raise ValueError("objective failed")

    r = call(
        "_nelder_mead", _core._nelder_mead, fun, simplex, feasible, offset, eps, it, *coef, reseed
    )
    if r is not None:
        n = simplex.shape[1]
        assert np.shape(r.simplex) == (n + 1, n) and np.shape(r.x) == (n,)
        assert r.nit <= max(it, 0) and repr(r)
    n = simplex.shape[-1] if isinstance(simplex, np.ndarray) and simplex.ndim else 2
    single = data.draw(argument(float_array((n,))))
    steps = data.draw(argument(float_array((n,))))
    s0 = call("make_initial_simplex", _core.make_initial_simplex, single, steps)
    if s0 is not None:
        assert s0.shape == (s0.shape[1] + 1, s0.shape[1])
    v = call("test_objective", _core.test_objective, objective, single)
    if v is not None:
        assert isinstance(v, float)


@FUZZ
@given(
    st.sampled_from(OBJECTIVES),
    argument(
        st.tuples(st.integers(1, 3), st.integers(1, 4)).flatmap(
            lambda mn: float_array((mn[0], mn[1] + 1, mn[1]))
        )
    ),
    st.booleans(),
    st.integers(-1, 3),
    st.data(),
)
def test_nelder_mead_batches(objective, simplices, use_feasible, offset, data):
    feasible = FEASIBLE if use_feasible else None
    eps = [data.draw(st.one_of(st.floats(1e-9, 1), WILD_FLOATS)) for _ in range(2)]
    it = [data.draw(st.integers(-1, 30)) for _ in range(2)]
    coef = [data.draw(COEF) for _ in range(4)]
    threads = data.draw(st.integers(-1, 2))
    r = call(
        "_nelder_mead_batch",
        _core._nelder_mead_batch,
        objective,
        simplices,
        feasible,
        offset,
        eps[0],
        it[0],
        *coef,
        True,
        threads,
    )
    if r is not None:
        assert len(r) == simplices.shape[0]
        for res in r:
            assert res.nit <= max(it[0], 0) and np.shape(res.x) == (simplices.shape[2],)
    t = call(
        "_two_stage_nelder_mead_batch",
        _core._two_stage_nelder_mead_batch,
        objective,
        simplices,
        feasible,
        offset,
        eps[0],
        eps[1],
        it[0],
        it[1],
        *coef,
        True,
        threads,
    )
    if t is not None:
        assert len(t) == simplices.shape[0]
        for res in t:
            assert res.nit == res.discrete.nit + res.continuous.nit
            assert res.nfev == res.discrete.nfev + res.continuous.nfev


# ---------------------------------------------------------- whole-state evaluation


@FUZZ
@given(argument(states()), likelihood_configs(), st.data())
def test_evaluator(x, cfg, data):
    ev = call("HandEvaluator", _core.HandEvaluator, PROJECTOR, cfg)
    if ev is None:
        ev = EVALUATOR
    obs = data.draw(
        st.sampled_from(
            [
                OBS,
                OBS,
                _core.Observation.from_maps(np.ones((5, 7), np.uint8), np.ones((5, 7), np.uint8)),
            ]
        )
    )
    ll = call(
        "HandEvaluator.log_likelihood", ev.log_likelihood, obs, x, data.draw(st.integers(-1, 2))
    )
    if ll is not None:
        assert not np.any(np.isnan(ll))
    p = call("HandEvaluator.parts", ev.parts, obs, x)
    if p is not None:
        assert not np.isnan(p.objective)
    f = call("HandEvaluator.objective", ev.objective, obs, x)
    if f is not None:
        assert not np.any(np.isnan(f))
    # Wild arguments in every position; then a real policy with a wild weight.
    hidden = data.draw(st.one_of(st.floats(-10, 10), WILD_FLOATS))
    blend = {"hidden_blend": data.draw(st.one_of(st.floats(0, 1), WILD_FLOATS))}
    for args, kwargs in (
        ((hidden, data.draw(st.integers(-1, 2))), {}),
        (("blend", data.draw(st.one_of(st.floats(-5, 5), WILD_FLOATS))), blend),
    ):
        t = call(
            "tracking_log_likelihood", _core.tracking_log_likelihood, ev, obs, x, *args, **kwargs
        )
        if t is not None:
            assert not np.any(np.isnan(t))
    c = call(
        "clutter_edge_log",
        _core.clutter_edge_log,
        ev,
        obs,
        data.draw(st.integers(-2, 300)),
        data.draw(st.integers(0, 2**32 - 1)),
    )
    if c is not None:
        assert np.isfinite(c)
    assert ev.projector.camera.width == W


@FUZZ
@given(
    st.integers(0, 3),
    st.lists(st.integers(-3, 30), min_size=0, max_size=4),
    st.booleans(),
    st.data(),
)
def test_run_stage(m, free, two_stage, data):
    fixed = data.draw(argument(st.just(np.tile(REST, (m, 1)))))
    n = len(free)
    simplices = data.draw(argument(float_array((m, n + 1, n), elements=st.floats(-0.3, 0.3))))
    feasible = data.draw(
        st.sampled_from(
            [None, FEASIBLE, _core.FeasibleSpace(_rng.uniform(-0.5, 0.5, (30, max(n, 1))))]
        )
    )
    prior = data.draw(st.one_of(st.none(), argument(float_array((26,)))))
    r = call(
        "run_stage",
        _core.run_stage,
        EVALUATOR,
        OBS,
        fixed,
        simplices,
        free,
        two_stage=two_stage,
        feasible=feasible,
        eps_discrete=data.draw(st.one_of(st.floats(1e-6, 1), WILD_FLOATS)),
        max_iter_discrete=data.draw(st.integers(-1, 8)),
        max_iter_continuous=data.draw(st.integers(-1, 8)),
        num_threads=data.draw(st.integers(-1, 2)),
        hidden_sample_log=data.draw(st.one_of(st.floats(-5, 5), WILD_FLOATS)),
        prior_sigma=prior,
    )
    if r is not None:
        assert r["state"].shape == (m, 26)
        assert np.all(np.isfinite(r["state"]))
        keep = [i for i in range(26) if i not in free]
        np.testing.assert_array_equal(r["state"][:, keep], np.tile(REST, (m, 1))[:, keep])


def test_every_exposed_name_is_fuzzed():
    """A new binding must get a fuzz test: the list below is dir(_core)."""
    src = Path(__file__).read_text(encoding="utf-8")
    public = [n for n in dir(_core) if not n.startswith("__")]
    constants = {n for n in public if not callable(getattr(_core, n))}
    results = {"NelderMeadResult", "TwoStageResult", "LikelihoodParts"}  # outputs only
    missing = [
        n for n in public if n not in constants and n not in results and f"_core.{n}" not in src
    ]
    assert missing == []
