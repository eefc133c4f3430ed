"""bench/paper_table.py end to end on a tiny budget: two seeds give two renderings,
two tracks, and a summary with the spread over seeds."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]


def test_paper_table_over_two_seeds(tmp_path):
    cfg = tmp_path / "light.json"
    cfg.write_text(json.dumps({"condensation_particles": 100, "threads": 1}))
    out = tmp_path / "table"
    run = subprocess.run(
        [sys.executable, str(REPO / "bench" / "paper_table.py"), "--frames", "3"]
        + ["--sequences", "paper", "--methods", "condensation", "--seeds", "0", "1"]
        + ["--out", str(out), "--config", str(cfg), "--fingers", "synthetic"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    figures = json.loads(run.stdout.strip().splitlines()[-1])
    assert figures["seeds"] == [0, 1] and figures["finger_source"] == "synthetic"
    assert len(figures["condensation_paper_lost_frames_per_seed"]) == 2
    assert (
        figures["condensation_paper_lost_frames_per_seed"][0]
        == (figures["condensation_paper_lost_frames"])
    )
    per_seed = []
    for name in ("paper_synthetic_condensation.json", "paper_s1_synthetic_condensation.json"):
        frames = json.loads((out / name).read_text())["frames"]
        assert len(frames) == 3
    for seq in ("paper_3_synthetic", "paper_3_s1_synthetic"):
        gt = json.loads((out / "sequences" / seq / "gt.json").read_text())
        per_seed.append(np.array(gt["frames"][1]["keypoints_2d_px"]))
    assert not np.allclose(per_seed[0], per_seed[1])  # each seed renders its own sequence
    lines = [ln for ln in run.stdout.splitlines() if ln.startswith("paper ")]
    px = [float(ln.split(" px ")[1].split()[0]) for ln in lines]
    assert len(px) == 2
    assert abs(figures["condensation_mean_px"] - np.mean(px)) < 0.01  # printed to 2 decimals
    assert abs(figures["condensation_mean_px_sd_over_seeds"] - np.std(px)) < 0.01


def test_paper_table_builds_psi_from_its_config(tmp_path):
    """Psi follows --config (its glove_data here): a folder with no recordings in it
    is refused by name, before any sequence is rendered."""
    empty = tmp_path / "no_gloves"
    empty.mkdir()
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps({"glove_data": str(empty)}))
    run = subprocess.run(
        [sys.executable, str(REPO / "bench" / "paper_table.py"), "--frames", "3"]
        + ["--sequences", "paper", "--methods", "mcnm", "--out", str(tmp_path / "t")]
        + ["--config", str(cfg)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode != 0 and "no_gloves" in run.stderr, run.stderr[-2000:]
    assert not (tmp_path / "t" / "sequences").exists()


def test_clutter_set_names_the_clutter_heavy_renderings(tmp_path):
    """--clutter-set tracks the paper-like sequence of the eight seeds whose frame-0
    foreground fails the precision gate, whatever --sequences and --seeds say."""
    cfg = tmp_path / "light.json"
    cfg.write_text(json.dumps({"condensation_particles": 50, "threads": 1}))
    run = subprocess.run(
        [sys.executable, str(REPO / "bench" / "paper_table.py"), "--frames", "2"]
        + ["--sequences", "fist", "--seeds", "0", "--methods", "condensation"]
        + ["--clutter-set", "--out", str(tmp_path / "t"), "--config", str(cfg)]
        + ["--fingers", "synthetic"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    figures = json.loads(run.stdout.strip().splitlines()[-1])
    assert figures["sequences"] == ["paper"]
    assert figures["seeds"] == [3, 6, 9, 35, 53, 68, 89, 97]
    rendered = sorted(p.name for p in (tmp_path / "t" / "sequences").iterdir())
    assert rendered == sorted(f"paper_2_s{s}_synthetic" for s in figures["seeds"])


def test_concurrent_runs_do_not_render_over_each_others_frames(tmp_path):
    """Two runs sharing --out used to render the same sequence at once, and the second
    deleted the frames the first was reading. Now each renders into a folder of its own
    and renames it into place: four processes asking at once all get a complete
    rendering, equal to one made alone, and leave no scratch folder behind. (The old
    code failed this in about one run of three: the race needs the timing; the next
    test checks the mechanism itself.)"""
    code = (
        "import sys; sys.path.insert(0, sys.argv[1]); from pathlib import Path;"
        "from paper_table import finger_motion, rendered_sequence;"
        "import cv2, hashlib; seq = rendered_sequence(Path(sys.argv[2]), 'paper', 12, 5,"
        " finger_motion('synthetic'));"
        "frames = sorted((seq / 'frames').iterdir()); h = hashlib.sha256();"
        "[h.update(cv2.imread(str(f)).tobytes()) for f in frames];"
        "print(len(frames), h.hexdigest())"
    )
    shared = tmp_path / "shared"
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", code, str(REPO / "bench"), str(shared)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(4)
    ]
    seen = []
    for p in procs:
        out, err = p.communicate(timeout=600)
        assert p.returncode == 0, err[-2000:]  # e.g. a frame deleted under cv2.imread
        seen.append(out.strip())
    alone = tmp_path / "alone"
    ref_out = subprocess.run(
        [sys.executable, "-c", code, str(REPO / "bench"), str(alone)],
        check=True,
        timeout=600,
        capture_output=True,
        text=True,
    ).stdout.strip()
    assert ref_out.startswith("12 ") and seen == [ref_out] * 4, (seen, ref_out)
    seq, ref = (d / "sequences" / "paper_12_s5_synthetic" for d in (shared, alone))
    assert sorted(p.name for p in (shared / "sequences").iterdir()) == ["paper_12_s5_synthetic"]
    for f in sorted((ref / "frames").iterdir()):
        assert (seq / "frames" / f.name).read_bytes() == f.read_bytes(), f.name
    assert (seq / "gt.json").read_text() == (ref / "gt.json").read_text()
    # An interrupted render (no gt.json) is replaced, a complete one reused untouched.
    (seq / "gt.json").unlink()
    (seq / "frames" / "frame_0000.png").write_bytes(b"not a png")
    subprocess.run([sys.executable, "-c", code, str(REPO / "bench"), str(shared)], check=True)
    assert (seq / "frames" / "frame_0000.png").read_bytes() == (
        ref / "frames" / "frame_0000.png"
    ).read_bytes()
    stamp = (seq / "gt.json").stat().st_mtime_ns
    subprocess.run([sys.executable, "-c", code, str(REPO / "bench"), str(shared)], check=True)
    assert (seq / "gt.json").stat().st_mtime_ns == stamp


def test_a_sequence_is_never_rendered_where_a_run_may_read_it(tmp_path, monkeypatch):
    """The mechanism behind the test above, without its timing: make_sequence writes
    into a scratch folder, and the sequence's own folder only ever appears complete."""
    sys.path.insert(0, str(REPO / "bench"))
    try:
        import paper_table
    finally:
        sys.path.remove(str(REPO / "bench"))
    real, seen = paper_table.make_sequence, []
    final = tmp_path / "sequences" / "paper_4_s2_synthetic"

    def spy(name, out_dir, **kw):
        assert not final.exists()  # nothing to read before the rename
        seen.append(Path(out_dir))
        return real(name, out_dir, **kw)

    monkeypatch.setattr(paper_table, "make_sequence", spy)
    seq = paper_table.rendered_sequence(
        tmp_path, "paper", 4, 2, paper_table.finger_motion("synthetic")
    )
    assert seq == final and len(seen) == 1 and seen[0] != final
    assert seen[0].parent == final.parent and not seen[0].exists()
    assert (seq / "gt.json").exists() and len(list((seq / "frames").iterdir())) == 4


def _paper_table(*args):
    return subprocess.run(
        [sys.executable, str(REPO / "bench" / "paper_table.py"), "--frames", "2"]
        + ["--sequences", "paper", "--methods", "condensation", *args],
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_a_rendering_of_other_finger_motion_is_refused(tmp_path):
    """A snapshot installed outside the checkout found no recordings and rendered seeds
    20-24 from the generator under the glove folders' names (session 25). Now the
    generator's renderings have folders of their own, and a folder whose gt.json names
    another finger source is refused by name instead of being tracked."""
    cfg = tmp_path / "light.json"
    cfg.write_text(json.dumps({"condensation_particles": 50, "threads": 1}))
    common = ["--out", str(tmp_path / "t"), "--config", str(cfg), "--fingers", "synthetic"]
    first = _paper_table(*common)
    assert first.returncode == 0, first.stderr[-2000:]
    assert "finger motion: synthetic" in first.stdout
    gt_path = tmp_path / "t" / "sequences" / "paper_2_synthetic" / "gt.json"
    gt = json.loads(gt_path.read_text())
    assert gt["finger_source"] == "synthetic"
    gt["finger_source"] = "west_hogan"
    gt_path.write_text(json.dumps(gt))
    second = _paper_table(*common)
    assert second.returncode != 0
    assert "paper_2_synthetic was rendered from 'west_hogan'" in second.stderr, second.stderr
    assert "Traceback" not in second.stderr


def test_glove_fingers_come_from_the_configs_glove_data(tmp_path, shared_data):
    """--fingers glove renders from the recordings of --config's glove_data, into the
    folders without a suffix, and says so."""
    cfg = tmp_path / "light.json"
    cfg.write_text(
        json.dumps({"condensation_particles": 50, "threads": 1, "glove_data": str(shared_data)})
    )
    run = _paper_table("--out", str(tmp_path / "t"), "--config", str(cfg), "--fingers", "glove")
    assert run.returncode == 0, run.stderr[-2000:]
    assert "finger motion: west_hogan" in run.stdout
    gt = json.loads((tmp_path / "t" / "sequences" / "paper_2" / "gt.json").read_text())
    assert gt["finger_source"] == "west_hogan"
    assert json.loads(run.stdout.strip().splitlines()[-1])["finger_source"] == "west_hogan"


def test_tracker_seed_offset_draws_other_tracks_of_the_same_renderings(tmp_path):
    cfg = tmp_path / "light.json"
    cfg.write_text(json.dumps({"condensation_particles": 100, "threads": 1}))
    out = tmp_path / "table"

    def run(offset):
        r = subprocess.run(
            [sys.executable, str(REPO / "bench" / "paper_table.py"), "--frames", "3"]
            + ["--sequences", "paper", "--methods", "condensation", "--seed", "0"]
            + ["--out", str(out), "--config", str(cfg), "--fingers", "synthetic"]
            + ["--tracker-seed-offset", str(offset)],
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert r.returncode == 0, r.stderr[-2000:]
        figures = json.loads(r.stdout.strip().splitlines()[-1])
        assert figures["tracker_seed_offset"] == offset
        frames = json.loads((out / "paper_synthetic_condensation.json").read_text())["frames"]
        gt = (out / "sequences" / "paper_3_synthetic" / "gt.json").read_text()
        return np.array([f["state"] for f in frames]), gt

    base, gt0 = run(0)
    other, gt7 = run(7)
    again, _ = run(7)
    assert gt0 == gt7  # the same rendering, tracked again
    np.testing.assert_array_equal(other, again)  # the offset is a seed like any other
    assert not np.allclose(base[1:], other[1:])  # other draws, another track
