"""FeasibleSpace against scipy's cKDTree (recall on the real glove set), save/load,
batched shapes, and bad input."""

from pathlib import Path

import handtrack
import numpy as np
import pytest
from handtrack import glove
from scipy.spatial import cKDTree

REPO = Path(__file__).resolve().parents[2]
DATA = REPO / ".." / "shared" / "data"
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason="../shared/data not available")


@pytest.fixture(scope="module")
def real_glove():
    theta, _ = glove.load_feasible_samples(DATA)
    return theta


def queries_near(samples, n, rng):
    """Tracker-like queries: samples perturbed by a few degrees per joint."""
    i = rng.choice(samples.shape[0], n)
    return samples[i] + rng.normal(0.0, 0.05, (n, samples.shape[1]))


@needs_data
def test_recall_at_1_default_on_real_glove_set(real_glove):
    rng = np.random.default_rng(0)
    q = queries_near(real_glove, 2000, rng)
    fs = handtrack.FeasibleSpace(real_glove)  # default index
    _, truth = cKDTree(real_glove).query(q, k=1)
    recall = np.mean(fs.nearest(q) == truth)
    assert recall >= 0.99
    np.testing.assert_array_equal(fs.project(q), real_glove[truth])


@needs_data
def test_randomized_recall_and_knn_against_ckdtree(real_glove):
    rng = np.random.default_rng(1)
    q = queries_near(real_glove, 500, rng)
    d_ref, i_ref = cKDTree(real_glove).query(q, k=5)
    fs = handtrack.FeasibleSpace(real_glove, index="randomized", trees=4, checks=256)
    assert fs.index == "randomized" and fs.checks == 256
    assert np.mean(fs.nearest(q) == i_ref[:, 0]) > 0.9
    exact = handtrack.FeasibleSpace(real_glove)
    idx, dist = exact.knn(q, 5)
    np.testing.assert_array_equal(idx, i_ref)
    np.testing.assert_allclose(dist, d_ref, rtol=1e-12, atol=1e-12)


def test_shapes_single_query_and_threads():
    rng = np.random.default_rng(2)
    s = rng.normal(size=(1000, 20))
    fs = handtrack.FeasibleSpace(s)
    assert (fs.size, fs.dim, len(fs)) == (1000, 20, 1000)
    q = rng.normal(size=(37, 20))
    i = fs.nearest(q)
    assert i.shape == (37,) and i.dtype == np.int64
    assert fs.nearest(q[0]).shape == (1,)
    assert fs.project(q[0]).shape == (20,)
    idx, dist = fs.knn(q[3], 4)
    assert idx.shape == (4,) and dist.shape == (4,)
    np.testing.assert_array_equal(fs.nearest(q, num_threads=1), fs.nearest(q, num_threads=2))
    np.testing.assert_array_equal(fs.samples, s)


def test_save_load_round_trip(tmp_path):
    rng = np.random.default_rng(3)
    s = rng.normal(size=(3000, 20))
    q = rng.normal(size=(300, 20))
    for index in ("kdtree", "randomized"):
        fs = handtrack.FeasibleSpace(s, index=index, trees=2, checks=8)
        fs.save(tmp_path / f"{index}.bin")
        back = handtrack.FeasibleSpace.load(tmp_path / f"{index}.bin")
        assert back.index == index and back.size == 3000
        # With 8 checks the forest is approximate: equal answers mean the same forest.
        np.testing.assert_array_equal(back.nearest(q), fs.nearest(q))


def test_bad_input_raises_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="samples: expected at least one sample"):
        handtrack.FeasibleSpace(np.zeros((0, 20)))
    with pytest.raises(ValueError, match="samples: expected a 2-D array"):
        handtrack.FeasibleSpace(np.zeros(20))
    bad = np.zeros((5, 20))
    bad[2, 3] = np.nan
    with pytest.raises(ValueError, match="samples: expected finite"):
        handtrack.FeasibleSpace(bad)
    fs = handtrack.FeasibleSpace(np.random.default_rng(0).normal(size=(10, 20)))
    with pytest.raises(ValueError, match=r"theta: expected shape \(N, 20\)"):
        fs.nearest(np.zeros((3, 19)))
    with pytest.raises(ValueError, match="theta: expected finite"):
        fs.nearest(np.full(20, np.inf))
    with pytest.raises(ValueError, match="k: expected 1 <= k <= 10"):
        fs.knn(np.zeros(20), 11)
    with pytest.raises(ValueError, match="index: expected 'kdtree' or 'randomized'"):
        handtrack.FeasibleSpace(np.zeros((3, 20)), index="lsh")
    with pytest.raises(ValueError, match="trees"):
        handtrack.FeasibleSpace(np.zeros((3, 20)), index="randomized", trees=0)
    (tmp_path / "junk.bin").write_bytes(b"junk")
    with pytest.raises(ValueError, match="not a FeasibleSpace file"):
        handtrack.FeasibleSpace.load(tmp_path / "junk.bin")
    with pytest.raises(ValueError, match="cannot open"):
        handtrack.FeasibleSpace.load(tmp_path / "missing.bin")


def exact_set_bounds(samples, q, k):
    """The float64 distances of q to every sample and the k-th smallest: a float32
    answer must hold every sample clearly nearer and none clearly farther."""
    d = ((samples - q) ** 2).sum(axis=1)
    return d, np.partition(d, k - 1)[k - 1]


@pytest.mark.parametrize("k", [1, 20, 3000, 20000, 42689])
@needs_data
def test_nearest_set_is_the_exact_set_on_the_glove_data(real_glove, k):
    """On the real glove set: the k nearest by float64 distances (numpy, every
    sample), in increasing index order; the same on one thread and on two."""
    rng = np.random.default_rng(4)
    fs = handtrack.FeasibleSpace(real_glove)
    k = min(k, fs.size)
    q = queries_near(real_glove, 25, rng)
    got = fs.nearest_set(q, k)
    assert got.shape == (25, k) and got.dtype == np.int64
    np.testing.assert_array_equal(got, fs.nearest_set(q, k, num_threads=1))
    for row, theta in zip(got, q):
        assert np.all(np.diff(row) > 0)
        d, kth = exact_set_bounds(real_glove, theta, k)
        assert np.isin(np.flatnonzero(d < kth * (1 - 1e-5)), row).all()
        assert np.all(d[row] <= kth * (1 + 1e-5))


def test_nearest_set_ties_go_to_the_lowest_indices_and_shapes():
    """Exactly equidistant samples at the k-th distance: the lowest indices are
    taken. A single row gives a 1-D answer; k = size gives every index."""
    rng = np.random.default_rng(5)
    s = rng.normal(size=(5000, 20))
    s[100:4100] = s[7]  # 4,000 copies of one sample, ...
    q = s[7] + 0.25  # ... all exactly as far from q: the k-th falls among them
    d = ((s - q) ** 2).sum(axis=1)
    nearer = np.count_nonzero(d < d[7])
    fs = handtrack.FeasibleSpace(s)
    k = nearer + 50
    got = fs.nearest_set(q, k)
    assert got.shape == (k,)
    copies = np.concatenate([[7], np.arange(100, 4100)])
    np.testing.assert_array_equal(np.intersect1d(got, copies), copies[:50])
    np.testing.assert_array_equal(fs.nearest_set(q[None], 5000)[0], np.arange(5000))


def test_nearest_set_bad_input():
    fs = handtrack.FeasibleSpace(np.random.default_rng(0).normal(size=(10, 20)))
    with pytest.raises(ValueError, match="k: expected 1 <= k <= 10"):
        fs.nearest_set(np.zeros(20), 0)
    with pytest.raises(ValueError, match="k: expected 1 <= k <= 10"):
        fs.nearest_set(np.zeros(20), 11)
    with pytest.raises(ValueError, match=r"theta: expected shape \(N, 20\)"):
        fs.nearest_set(np.zeros((2, 21)), 3)
    with pytest.raises(ValueError, match="theta: expected finite"):
        fs.nearest_set(np.full(20, np.nan), 3)
    with pytest.raises(ValueError, match="float32 distances"):
        fs.nearest_set(np.full(20, 1e30), 3)
    huge = handtrack.FeasibleSpace(np.full((4, 20), 1e30))
    with pytest.raises(ValueError, match="float32 distances"):
        huge.nearest_set(np.zeros(20), 2)
