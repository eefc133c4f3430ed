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


@needs_data
def test_principal_axes_frame_gives_the_same_neighbours(real_glove):
    """The default trees live in the samples' principal-axis frame; the answers must
    be those of the trees in the samples' own frame, bit for bit, and scipy's, both
    near the data and as far off it as NM^d's reflections go."""
    rng = np.random.default_rng(4)
    plain = handtrack.FeasibleSpace(real_glove, principal_axes=False)
    rotated = handtrack.FeasibleSpace(real_glove)
    assert rotated.principal_axes and not plain.principal_axes
    tree = cKDTree(real_glove)
    for sigma in (0.0, 0.05, 0.3):
        i = rng.choice(real_glove.shape[0], 300)
        q = real_glove[i] + rng.normal(0.0, sigma, (300, 20))
        for k in (1, 22):
            i_rot, d_rot = rotated.knn(q, k)
            i_plain, d_plain = plain.knn(q, k)
            np.testing.assert_array_equal(i_rot, i_plain)
            np.testing.assert_array_equal(d_rot, d_plain)
            d_ref, i_ref = tree.query(q, k=k)
            d_ref, i_ref = d_ref.reshape(d_rot.shape), i_ref.reshape(i_rot.shape)
            np.testing.assert_allclose(d_rot, d_ref, rtol=1e-12)
            # Equal distances (quantised glove angles) come by sample index here,
            # in scipy's order there, and scipy's sums round differently.
            np.testing.assert_array_equal(np.sort(i_rot, axis=1), np.sort(i_ref, axis=1))
            if k > 1:
                tied = d_rot[:, 1:] == d_rot[:, :-1]
                assert tied.any() or sigma > 0  # queries on samples meet ties
                assert np.all((np.diff(i_rot, axis=1) > 0) | ~tied)


def test_principal_axes_on_a_flat_cloud():
    """Samples on a tilted 3-D plane in 20-D (rank-deficient covariance, as glove
    sets with coupled joints are): still exact against brute force."""
    rng = np.random.default_rng(5)
    basis = np.linalg.qr(rng.normal(size=(20, 3)))[0].T  # (3, 20), orthonormal rows
    s = rng.normal(size=(2000, 3)) @ basis + 0.7
    q = rng.normal(size=(200, 3)) @ basis + rng.normal(0.0, 0.5, (200, 20)) + 0.7
    idx, dist = handtrack.FeasibleSpace(s).knn(q, 3)
    d2 = ((q[:, None, :] - s[None, :, :]) ** 2).sum(-1)
    ref = np.argsort(d2, axis=1)[:, :3]
    np.testing.assert_array_equal(idx, ref)
    np.testing.assert_allclose(dist, np.sqrt(np.take_along_axis(d2, ref, 1)), rtol=1e-12)


@pytest.mark.parametrize("principal_axes", [True, False])
@pytest.mark.parametrize("index", ["kdtree", "randomized"])
def test_ties_go_to_the_lowest_index(index, principal_axes):
    """Integer lattice points (exact squared distances) queried at half-integer
    points, where many samples tie: the k nearest are the first k by (distance,
    index), whatever the tree and its frame."""
    rng = np.random.default_rng(7)
    grid = np.stack(np.meshgrid(*[np.arange(4.0)] * 4, indexing="ij"), -1).reshape(-1, 4)
    s = np.hstack([grid, np.zeros((len(grid), 16))])[rng.permutation(len(grid))]
    q = np.hstack([rng.integers(0, 6, (300, 4)) * 0.5, np.zeros((300, 16))])
    fs = handtrack.FeasibleSpace(
        s, index=index, trees=4, checks=100_000, principal_axes=principal_axes
    )
    d2 = ((q[:, None, :] - s[None, :, :]) ** 2).sum(-1)
    idx = np.broadcast_to(np.arange(len(s)), d2.shape)
    order = np.lexsort((idx, d2), axis=1)[:, :5]
    for k in (1, 5):
        got, dist = fs.knn(q, k)
        np.testing.assert_array_equal(got.reshape(-1, k), order[:, :k])
    assert (np.sort(d2, axis=1)[:, 0] == np.sort(d2, axis=1)[:, 1]).mean() > 0.5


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
        for principal_axes in (True, False):
            fs = handtrack.FeasibleSpace(
                s, index=index, trees=2, checks=8, principal_axes=principal_axes
            )
            path = tmp_path / f"{index}-{principal_axes}.bin"
            fs.save(path)
            back = handtrack.FeasibleSpace.load(path)
            assert back.index == index and back.size == 3000
            assert back.principal_axes == principal_axes
            # With 8 checks the forest is approximate: equal answers mean the same
            # forest, in the same frame.
            np.testing.assert_array_equal(back.nearest(q), fs.nearest(q))


def _fnv1a(data: bytes) -> int:
    h = 14695981039346656037
    for b in data:
        h = ((h ^ b) * 1099511628211) % 2**64
    return h


def test_loads_version_2_files(tmp_path):
    """Files written before the principal-axis frame (signature HTFSPC02: no frame
    flag after the header) still load, as trees in the samples' own frame."""
    rng = np.random.default_rng(6)
    s = rng.normal(size=(200, 20))
    fs = handtrack.FeasibleSpace(s, principal_axes=False)
    fs.save(tmp_path / "v3.bin")
    v3 = (tmp_path / "v3.bin").read_bytes()
    assert v3[:8] == b"HTFSPC03"
    header = 8 + 8 + 4 * 5  # signature, size, dim, type, trees, checks, leaf size
    body = v3[8:header] + v3[header + 4 : -16]  # drop the frame flag and the trailer
    trailer = len(body).to_bytes(8, "little") + _fnv1a(body).to_bytes(8, "little")
    (tmp_path / "v2.bin").write_bytes(b"HTFSPC02" + body + trailer)
    back = handtrack.FeasibleSpace.load(tmp_path / "v2.bin")
    assert not back.principal_axes and back.size == 200
    q = rng.normal(size=(50, 20))
    np.testing.assert_array_equal(back.knn(q, 4)[0], fs.knn(q, 4)[0])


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
