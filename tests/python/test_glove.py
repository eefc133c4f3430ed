"""Glove loaders, the sensor -> DOF mapping on known poses, the generic format,
cleaning, and the synthetic generator's coverage of the real recordings."""

from pathlib import Path

import numpy as np
import pytest
from handtrack import glove, synthetic_glove

REPO = Path(__file__).resolve().parents[2]
DATA = REPO / ".." / "shared" / "data"
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason="../shared/data not available")
DEG = np.pi / 180


def col(name):
    return glove.FINGER_DOF_NAMES.index(name)


def test_mapping_table_on_a_synthetic_sensor_row():
    raw = np.zeros((1, 23))
    raw[0, glove.I_MCP] = -1.0  # glove flexion is negative
    raw[0, glove.T_ROT] = -1.0  # the thumb-rotation offset
    raw[0, glove.MI_ABD] = -0.2  # index spread away from middle
    raw[0, glove.RM_ABD] = 0.1
    raw[0, glove.LR_ABD] = 0.15
    raw[0, glove.I_ABD] = 0.5  # not implemented on CyberGloves: ignored
    t = glove.from_cyberglove(raw)[0]
    assert t[col("index_mcp_flex")] == pytest.approx(1.0)
    assert t[col("thumb_cmc_flex")] == pytest.approx(0.0)
    assert t[col("index_mcp_abd")] == pytest.approx(0.2)
    assert t[col("middle_mcp_abd")] == 0.0
    assert t[col("ring_mcp_abd")] == pytest.approx(0.1)
    assert t[col("pinky_mcp_abd")] == pytest.approx(0.25)
    assert np.count_nonzero(t) == 4


@needs_data
def test_libras_known_poses():
    theta, labels = glove.load_libras(DATA / "libras_cyberglove22", return_labels=True)
    assert theta.shape == (3100, 20)
    fingers = ("index", "middle", "ring", "pinky")
    med = {c: np.median(theta[labels == c], axis=0) for c in ("A", "S", "B", "V")}
    for fist in ("A", "S"):  # fists: every finger flexed at MCP and PIP
        for f in fingers:
            assert med[fist][col(f"{f}_pip_flex")] > 60 * DEG, (fist, f)
            assert med[fist][col(f"{f}_mcp_flex")] > 35 * DEG, (fist, f)
    for f in fingers:  # B: flat hand, fingers straight
        assert abs(med["B"][col(f"{f}_mcp_flex")]) < 25 * DEG, f
        assert abs(med["B"][col(f"{f}_pip_flex")]) < 35 * DEG, f
    # V: index and middle straight, ring and pinky flexed -- checks the column order.
    for f in ("index", "middle"):
        assert abs(med["V"][col(f"{f}_pip_flex")]) < 20 * DEG, f
    for f in ("ring", "pinky"):
        assert med["V"][col(f"{f}_pip_flex")] > 60 * DEG, f
    # Spread fingers in V against the flat B.
    assert med["V"][col("ring_mcp_abd")] > med["B"][col("ring_mcp_abd")] + 20 * DEG


@needs_data
def test_other_loaders_shapes_and_flexion_sign():
    wh = glove.load_west_hogan(DATA / "west_hogan_cyberglove23")
    gd = glove.load_graspdb14(DATA / "graspdb14_cyberglove")
    cg = glove.load_cyberglove3(DATA / "cyberglove3_test")
    assert wh.shape == (165_174 + 35_000, 20)
    assert gd.shape == (10_739, 20)
    assert cg.shape == (10_000, 20)
    # Reach-to-grasp and manipulation: fingers flexed on the whole (positive).
    for f in ("index", "middle", "ring", "pinky"):
        assert np.median(wh[:, col(f"{f}_mcp_flex")]) > 20 * DEG
        assert np.median(wh[:, col(f"{f}_pip_flex")]) > 20 * DEG
    assert np.all(cg[:, [col(f"{f}_mcp_abd") for f in ("index", "middle", "ring", "pinky")]] == 0)
    # The annotation file is not read as a recording.
    one = glove.load_graspdb14(DATA / "graspdb14_cyberglove" / "01_ex01-rad-002-grasp-su01.txt")
    assert one.shape == (231, 20)


@needs_data
def test_load_feasible_samples_reports_drops():
    theta, reports = glove.load_feasible_samples(DATA)
    by = {r.source: r for r in reports}
    assert set(by) >= {"west_hogan", "graspdb14", "libras", "cyberglove3"}
    wh = by["west_hogan"]
    # The raw logger repeats samples: ~25k distinct rows among 165k (SOURCE.md).
    assert wh.duplicates_dropped > 140_000
    assert sum(r.rows_kept for r in reports if r.source != "all") >= theta.shape[0]
    assert len(np.unique(theta, axis=0)) == theta.shape[0]
    assert np.all(theta >= glove.FINGER_LOWER) and np.all(theta <= glove.FINGER_UPPER)
    assert theta.shape[0] > 20_000
    assert "duplicates" in str(wh)


def test_clean_samples_counts():
    lo, hi = glove.FINGER_LOWER, glove.FINGER_UPPER
    good = (lo + hi) / 2
    bad = good.copy()
    bad[col("ring_pip_flex")] = hi[col("ring_pip_flex")] + 0.1
    nan = good.copy()
    nan[0] = np.nan
    rows = np.array([good, good, bad, nan, good + 0.01])
    clean, rep = glove.clean_samples(rows, "t")
    assert clean.shape == (2, 20)
    np.testing.assert_array_equal(clean[0], good)  # order and first occurrence kept
    assert (rep.duplicates_dropped, rep.out_of_limit_dropped, rep.non_finite_dropped) == (1, 1, 1)
    assert rep.rows_kept == 2
    assert rep.out_of_limit_by_dof == {"ring_pip_flex": 1}


def test_generic_format_round_trip(tmp_path):
    rng = np.random.default_rng(3)
    theta = synthetic_glove.generate(50, rng=rng)
    for name in ("a.csv", "a.npy"):
        glove.save_angles(tmp_path / name, theta)
        np.testing.assert_array_equal(glove.load_angles(tmp_path / name), theta)
    # Columns in any order are put into the model order.
    names = list(glove.FINGER_DOF_NAMES)
    perm = rng.permutation(20)
    lines = [",".join(names[i] for i in perm)]
    lines += [",".join(repr(float(v)) for v in row[perm]) for row in theta]
    (tmp_path / "perm.csv").write_text("\n".join(lines) + "\n")
    np.testing.assert_array_equal(glove.load_angles(tmp_path / "perm.csv"), theta)


def test_generic_format_errors_name_the_file(tmp_path):
    (tmp_path / "empty.csv").write_text("")
    with pytest.raises(ValueError, match="empty.csv.*empty"):
        glove.load_angles(tmp_path / "empty.csv")
    (tmp_path / "hdr.csv").write_text(",".join(glove.FINGER_DOF_NAMES) + "\n")
    with pytest.raises(ValueError, match="hdr.csv: no data rows"):
        glove.load_angles(tmp_path / "hdr.csv")
    (tmp_path / "wide.csv").write_text(
        ",".join(glove.FINGER_DOF_NAMES[:19]) + ",x\n" + "0," * 19 + "0\n"
    )
    with pytest.raises(ValueError, match="wide.csv.*missing.*pinky_dip_flex"):
        glove.load_angles(tmp_path / "wide.csv")
    np.save(tmp_path / "w.npy", np.zeros((3, 19)))
    with pytest.raises(ValueError, match=r"w.npy.*\(3, 19\)"):
        glove.load_angles(tmp_path / "w.npy")
    (tmp_path / "l.csv").write_text("S01,S02,OUTPUT\r1,2,A\r")
    with pytest.raises(ValueError, match="l.csv: expected 23 columns"):
        glove.load_libras(tmp_path / "l.csv")
    with pytest.raises(ValueError, match="no such file"):
        glove.load_angles(tmp_path / "missing.csv")


def test_synthetic_generator_is_seeded_coupled_and_in_limits():
    a = synthetic_glove.generate(2000, rng=np.random.default_rng(7))
    b = synthetic_glove.generate(2000, rng=np.random.default_rng(7))
    np.testing.assert_array_equal(a, b)
    assert a.shape == (2000, 20)
    assert np.all(a >= glove.FINGER_LOWER) and np.all(a <= glove.FINGER_UPPER)
    for f in ("index", "middle", "ring", "pinky"):
        pip, dip = a[:, col(f"{f}_pip_flex")], a[:, col(f"{f}_dip_flex")]
        inside = (pip > 0.1) & (pip < 1.4)  # away from the clipped ends
        ratio = np.median(dip[inside] / pip[inside])
        assert ratio == pytest.approx(2 / 3, abs=0.05), f
    # About 7 latent dimensions: 7 principal components carry nearly all variance.
    ev = np.linalg.eigvalsh(np.cov(a.T))[::-1]
    assert ev[:7].sum() / ev.sum() > 0.9
    assert ev[:5].sum() / ev.sum() < 0.97
    theta, reports = glove.load_feasible_samples(None, synthetic_size=3000, seed=1)
    assert theta.shape[0] == 3000 and reports[0].source == "synthetic"
    with pytest.raises(TypeError, match="rng"):
        synthetic_glove.generate(10, rng=0)


@needs_data
def test_synthetic_covers_real_better_than_uniform():
    real, _ = glove.load_feasible_samples(DATA)
    real = real[np.random.default_rng(0).choice(real.shape[0], 1500, replace=False)]  # for speed
    syn = synthetic_glove.generate(20_000, rng=np.random.default_rng(0))
    uni = np.random.default_rng(0).uniform(glove.FINGER_LOWER, glove.FINGER_UPPER, (20_000, 20))
    c_syn = synthetic_glove.coverage(real, syn)
    c_uni = synthetic_glove.coverage(real, uni)
    assert c_syn["median_rad"] < 0.85 * c_uni["median_rad"]


FINGERS = ("index", "middle", "ring", "pinky")
PIP = [col(f"{f}_pip_flex") for f in FINGERS]
DIP = [col(f"{f}_dip_flex") for f in FINGERS]


def test_couple_dip_sets_each_fingers_dip_from_its_pip():
    """couple_dip: DIP = ratio x PIP for the four fingers (clipped to the limits),
    every other angle, the thumb's included, unchanged; bad input refused."""
    rng = np.random.default_rng(3)
    theta = rng.uniform(glove.FINGER_LOWER, glove.FINGER_UPPER, (50, 20))
    out = glove.couple_dip(theta, 2.0 / 3.0)
    expected = theta.copy()
    expected[:, DIP] = np.clip(
        theta[:, PIP] * 2 / 3, glove.FINGER_LOWER[DIP], glove.FINGER_UPPER[DIP]
    )
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-15)
    changed = np.flatnonzero((out != theta).any(axis=0))
    assert {glove.FINGER_DOF_NAMES[i] for i in changed} <= {f"{f}_dip_flex" for f in FINGERS}
    assert np.all(glove.couple_dip(theta, 2.0) <= glove.FINGER_UPPER)  # clipped
    with pytest.raises(ValueError, match="theta"):
        glove.couple_dip(theta[:, :19])
    with pytest.raises(ValueError, match="ratio"):
        glove.couple_dip(theta, float("nan"))
    with pytest.raises(ValueError, match="dip_coupling"):  # refused, not ignored
        glove.load_feasible_samples(None, synthetic_size=10, dip_coupling=-0.5)


@needs_data
def test_dip_coupling_adds_fists_to_the_recordings():
    """load_feasible_samples(dip_coupling=2/3): the recordings first, in order, then
    their coupled copies; the recordings hold almost no fist (every PIP > 80 deg with
    every DIP > 45 deg: 18 of ~42,700), the coupled set over ten times as many (339)."""
    plain, _ = glove.load_feasible_samples(DATA)
    coupled, _ = glove.load_feasible_samples(DATA, dip_coupling=2.0 / 3.0)
    np.testing.assert_array_equal(coupled[: len(plain)], plain)
    extra = coupled[len(plain) :]
    expected = np.minimum(extra[:, PIP] * 2 / 3, glove.FINGER_UPPER[DIP])
    np.testing.assert_allclose(extra[:, DIP], expected, rtol=0, atol=1e-15)
    assert len(np.unique(coupled, axis=0)) == len(coupled)

    def fists(t):
        return int(((t[:, PIP] > 80 * DEG).all(1) & (t[:, DIP] > 45 * DEG).all(1)).sum())

    assert fists(plain) < 50 and fists(coupled) >= 10 * fists(plain), (fists(plain), fists(coupled))
