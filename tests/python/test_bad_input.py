"""Bad user input, end to end: ``python -m handtrack track ...`` must exit 2 with
one line naming the problem and no traceback; library readers raise a
ValueError naming the file and the field.

Cases already covered elsewhere (not repeated here): FrameSource on corrupt,
truncated and unopenable videos, empty folders, mixed sizes and pixel-format
conversions (test_frames.py); the CLI on a missing camera.json, init keypoints
of the wrong shape, a camera size that differs from the frames, a missing
input and an --out folder that does not exist (test_tracker.py); config files
with unknown keys or bad values through TrackerConfig.from_file
(test_tracker.py); generic glove files that are empty, header-only or of the
wrong width through load_angles (test_glove.py); kill -9 of the writer and of
``handtrack track`` (test_results.py, test_tracker.py).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from typing import NamedTuple

import cv2
import numpy as np
import pytest
from handtrack.cli import main as cli_main
from handtrack.io import read_init
from handtrack.model import Camera
from handtrack.results import read_result
from handtrack.synth import make_sequence

# The lightest tracker that still runs every stage: these tests are about input
# handling, not accuracy. glove_data=None would search ../shared; an explicit
# folder of synthetic-free recordings is not needed for the error paths, which
# mostly fail before the feasible space is built.
FAST = dict(
    finger_simplices=4,
    global_simplices=2,
    max_alternations=1,
    max_iter_discrete=5,
    max_iter_continuous=5,
    max_iter_global=5,
    num_samples=64,
)


@pytest.fixture(scope="module")
def seq(tmp_path_factory):
    out = tmp_path_factory.mktemp("bad") / "seq"
    make_sequence("paper", out, n_frames=3, size=(160, 120), seed=2)
    (out / "fast.json").write_text(json.dumps(FAST))
    return out


class Run(NamedTuple):
    returncode: int
    stderr: str


_CAPFD = None


@pytest.fixture(autouse=True)
def _capture(capfd):
    global _CAPFD
    _CAPFD = capfd
    yield
    _CAPFD = None


def cli(*args, process=False, timeout=300):
    """``handtrack ARGS``: in this interpreter through cli.main (stderr captured at
    the file-descriptor level, so OpenCV's and FFmpeg's own output counts too), or
    with ``process=True`` as ``python -m handtrack`` in a child process (the real
    exit code; the in-process form skips ~3 s of start-up per case)."""
    args = [str(a) for a in args]
    if process:
        r = subprocess.run(
            [sys.executable, "-m", "handtrack", *args],
            capture_output=True,
            text=True,
            timeout=timeout,
        )
        return Run(r.returncode, r.stderr)
    _CAPFD.readouterr()
    try:
        rc = cli_main(args)
    except SystemExit as e:  # argparse errors
        rc = e.code
    return Run(rc, _CAPFD.readouterr().err)


def track_cli(
    seq,
    tmp_path,
    *,
    input=None,
    camera=None,
    init=None,
    out=None,
    config=None,
    extra=(),
    process=False,
):
    return cli(
        "track",
        input or seq / "frames",
        "--camera",
        camera or seq / "camera.json",
        "--init",
        init or seq / "init.json",
        "--out",
        out or tmp_path / "r.json",
        "--no-progress",
        "--config",
        config or seq / "fast.json",
        *extra,
        process=process,
    )


def assert_user_error(r, *needles):
    """Exit 2, exactly one line on stderr, naming every needle, no traceback."""
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    assert "Traceback" not in r.stderr, r.stderr[-2000:]
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("handtrack track: error: "), lines[0]
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def copy_frames(seq, dst, transform=None, names=None):
    dst.mkdir()
    files = sorted((seq / "frames").iterdir())
    for i, f in enumerate(files):
        img = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
        if transform is not None:
            img = transform(i, img)
        cv2.imwrite(str(dst / (names[i] if names else f.name)), img)
    return dst


# ------------------------------------------------------------------ video input


def test_cli_corrupt_video(seq, tmp_path):
    bad = tmp_path / "garbage.mp4"
    bad.write_bytes(np.random.default_rng(0).integers(0, 256, 5000, dtype=np.uint8).tobytes())
    # A real process: exit code 2 and FFmpeg's own complaints kept off stderr.
    r = track_cli(seq, tmp_path, input=bad, process=True)
    assert_user_error(r, "garbage.mp4", "OpenCV")
    empty = tmp_path / "empty.avi"
    empty.write_bytes(b"")
    assert_user_error(track_cli(seq, tmp_path, input=empty), "empty.avi")
    assert not (tmp_path / "r.json").exists()


def test_cli_video_opencv_cannot_open(seq, tmp_path):
    """A real .mp4 cut in half loses its index (moov atom): OpenCV cannot open it."""
    video = tmp_path / "v.mp4"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 30, (160, 120))
    assert w.isOpened()
    for f in sorted((seq / "frames").iterdir()) * 3:
        w.write(cv2.imread(str(f)))
    w.release()
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(video.read_bytes()[: video.stat().st_size // 2])
    assert not cv2.VideoCapture(str(cut)).isOpened()
    assert_user_error(track_cli(seq, tmp_path, input=cut), "cannot open", "cut.mp4")
    assert not (tmp_path / "r.json").exists()


def test_cli_truncated_video_tracks_the_frames_before_the_cut(seq, tmp_path):
    video = tmp_path / "v.avi"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 30, (160, 120))
    assert w.isOpened()
    frames = [cv2.imread(str(f)) for f in sorted((seq / "frames").iterdir())]
    for f in frames * 3:
        w.write(f)
    w.release()
    blob = video.read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(blob[: int(len(blob) * 0.6)])
    out = tmp_path / "r.json"
    r = track_cli(seq, tmp_path, input=cut, out=out)
    assert r.returncode == 0, r.stderr[-2000:]
    doc = read_result(out)
    n = len(doc["frames"])
    assert 1 <= n < 9 and doc["complete"]
    assert doc["input_truncated"] is True


# ------------------------------------------------------------------ frame folders


def test_cli_empty_frame_folder(seq, tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "notes.txt").write_text("no frames here")
    assert_user_error(track_cli(seq, tmp_path, input=tmp_path / "empty"), "holds no image frames")


def test_cli_mixed_frame_sizes_names_the_frame_and_keeps_the_finished_ones(seq, tmp_path):
    def shrink_last(i, img):
        return cv2.resize(img, (80, 60)) if i == 2 else img

    frames = copy_frames(seq, tmp_path / "mixed", shrink_last)
    out = tmp_path / "r.json"
    last = sorted(frames.iterdir())[-1].name
    r = track_cli(seq, tmp_path, input=frames, out=out, process=True)
    line = assert_user_error(r, last, "80x60")
    assert "160x120" in line
    doc = read_result(out)  # what was finished is still a valid file
    assert [f["index"] for f in doc["frames"]] == [0, 1] and "complete" not in doc


@pytest.mark.parametrize("kind", ["gray", "gray16", "bgra"])
def test_cli_converts_grayscale_16bit_and_rgba(seq, tmp_path, kind):
    def convert(i, img):
        if kind == "gray":
            return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        if kind == "gray16":
            return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY).astype(np.uint16) * 257
        return cv2.cvtColor(img, cv2.COLOR_BGR2BGRA)

    frames = copy_frames(seq, tmp_path / kind, convert)
    out = tmp_path / "r.json"
    r = track_cli(seq, tmp_path, input=frames, out=out, extra=("--max-frames", "1"))
    assert r.returncode == 0, r.stderr[-2000:]
    assert len(read_result(out)["frames"]) == 1


def test_cli_refuses_float_frames(seq, tmp_path):
    frames = tmp_path / "float"
    frames.mkdir()
    img = np.zeros((120, 160, 3), np.float32)
    assert cv2.imwrite(str(frames / "f0.tiff"), img)
    assert_user_error(track_cli(seq, tmp_path, input=frames), "f0.tiff", "float32")


def test_cli_corrupt_frame_file(seq, tmp_path):
    frames = copy_frames(seq, tmp_path / "c")
    first = sorted(frames.iterdir())[0]
    first.write_bytes(first.read_bytes()[:40])
    assert_user_error(track_cli(seq, tmp_path, input=frames), first.name, "cannot decode")


# ------------------------------------------------------------------ camera.json


@pytest.mark.parametrize(
    "text, needle",
    [
        ("{not json", "not valid JSON"),
        ("[1, 2]", "expected a JSON object"),
        ('{"width": 160, "height": 120, "fx": 100}', "missing field(s) fy, cx, cy"),
        ('{"width": 160.5, "height": 120, "fx": 1, "fy": 1, "cx": 1, "cy": 1}', "width"),
        ('{"width": true, "height": 120, "fx": 1, "fy": 1, "cx": 1, "cy": 1}', "width"),
        ('{"width": 160, "height": 120, "fx": -3, "fy": 1, "cx": 1, "cy": 1}', "fx"),
        ('{"width": 160, "height": 120, "fx": "a", "fy": 1, "cx": 1, "cy": 1}', "fx"),
        ('{"width": 160, "height": 120, "fx": NaN, "fy": 1, "cx": 1, "cy": 1}', "fx"),
        ('{"width": 0, "height": 120, "fx": 1, "fy": 1, "cx": 1, "cy": 1}', "width"),
        (
            '{"width": 160, "height": 120, "fx": 1, "fy": 1, "cx": 1, "cy": 1,'
            ' "dist": [0.1, 0, 0, 0]}',
            "distortion",
        ),
    ],
)
def test_cli_malformed_camera_json(seq, tmp_path, text, needle):
    cam = tmp_path / "camera.json"
    cam.write_text(text)
    assert_user_error(track_cli(seq, tmp_path, camera=cam), needle)


def test_cli_camera_size_differs_from_the_frames(seq, tmp_path):
    cam = tmp_path / "camera.json"
    doc = json.loads((seq / "camera.json").read_text())
    cam.write_text(json.dumps({**doc, "width": 320, "height": 240}))
    out = tmp_path / "r.json"
    assert_user_error(track_cli(seq, tmp_path, camera=cam, out=out), "320x240", "160x120")
    assert not out.exists()


def test_camera_json_library_errors_name_the_file(tmp_path):
    p = tmp_path / "cam.json"
    p.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ValueError, match="cam.json"):
        Camera.from_json(p)
    with pytest.raises(ValueError, match="is a directory"):
        Camera.from_json(tmp_path)


# ------------------------------------------------------------------ init.json


def _init_doc(seq):
    return json.loads((seq / "init.json").read_text())


@pytest.mark.parametrize(
    "change, needle",
    [
        (lambda d: "truncated", "not valid JSON"),
        (lambda d: {k: v for k, v in d.items() if k != "format"}, "format"),
        (lambda d: {**d, "format": "handtrack-init/9"}, "format"),
        (lambda d: {**d, "handedness": "both"}, "handedness must be 'right' or 'left'"),
        (lambda d: {k: v for k, v in d.items() if not k.startswith("keypoints")}, "needs"),
        (
            lambda d: {**d, "keypoint_names": d.get("keypoint_names", [])[::-1] or ["x"]},
            "keypoint_names",
        ),
        (lambda d: _set_kp(d, lambda kp: [[*p[:2], "x"] for p in kp]), "numbers"),
        (lambda d: _set_kp(d, lambda kp: [[p[0], p[1], -abs(p[2])] for p in kp]), "z > 0"),
        (lambda d: _set_kp(d, lambda kp: kp[:20]), "shape"),
        (lambda d: [1, 2, 3], "JSON object"),
    ],
)
def test_cli_malformed_init_json(seq, tmp_path, change, needle):
    init = tmp_path / "init.json"
    d = change(_init_doc(seq))
    init.write_text(d if isinstance(d, str) else json.dumps(d))
    if d == "truncated":
        init.write_text((seq / "init.json").read_text()[:50])
    assert_user_error(track_cli(seq, tmp_path, init=init), needle)


def _set_kp(d, fn):
    key = "keypoints_3d_mm" if "keypoints_3d_mm" in d else "keypoints_2d_px"
    return {**d, key: fn(d[key])}


def test_init_nan_keypoints_library(seq, tmp_path):
    d = _init_doc(seq)
    key = "keypoints_3d_mm" if "keypoints_3d_mm" in d else "keypoints_2d_px"
    d[key][3][0] = float("nan")
    p = tmp_path / "init.json"
    p.write_text(json.dumps(d))  # json writes NaN, which Python's reader accepts
    with pytest.raises(ValueError, match=f"init.json: {key} contains NaN"):
        read_init(p)


def test_cli_init_keypoints_outside_the_image(seq, tmp_path):
    d = _init_doc(seq)
    if "keypoints_3d_mm" in d:
        kp = np.asarray(d["keypoints_3d_mm"])
        kp[:, 0] += 5000.0  # far to the right, still in front of the camera
        d["keypoints_3d_mm"] = kp.tolist()
    else:
        d["keypoints_2d_px"] = (np.asarray(d["keypoints_2d_px"]) + 10000).tolist()
    init = tmp_path / "init.json"
    init.write_text(json.dumps(d))
    assert_user_error(track_cli(seq, tmp_path, init=init), "projects outside", "160x120")


# ------------------------------------------------------------------ config


@pytest.mark.parametrize(
    "cfg, needle",
    [
        ({"finger_simplices": 5, "bogus": 1}, "unknown key(s) bogus"),
        ({"finger_simplices": 0}, "finger_simplices"),
        ({"num_samples": 10}, "num_samples"),
        ({"circle_points": 3}, "circle_points"),
        ({"circle_points": 8.0}, "circle_points"),
        ({"circle_tolerance_px": -0.5}, "circle_tolerance_px"),
        ({"lost_quality": 2}, "lost_quality"),
        ({"method": "magic"}, "method"),
        ({"silhouette_reference": "hull"}, "silhouette_reference"),
        ({"foreground": "chroma"}, "foreground"),
        ({"background_threshold": -1}, "background_threshold"),
        ({"likelihood": {"sigma_e_px": -1}}, "sigma_e_px"),
        ({"cues": {"nope": 1}}, "nope"),
        ({"finger_simplices": "many"}, "finger_simplices"),
        ({"ensemble": 0}, "ensemble"),
        ({"ensemble": 2.5}, "ensemble"),
        ({"ensemble": 17}, "ensemble"),
        ([1, 2], "JSON object"),
        ({"glove_data": "/definitely/not/here"}, "glove_data"),
        ({"base": "fsat"}, "base 'fsat' is neither a shipped configuration"),
        ({"base": "cfg.json"}, "loop"),
    ],
)
def test_cli_bad_config(seq, tmp_path, cfg, needle):
    p = tmp_path / "cfg.json"
    p.write_text(json.dumps(cfg))
    r = track_cli(seq, tmp_path, config=p)
    assert_user_error(r, needle)


def test_cli_config_not_json(seq, tmp_path):
    p = tmp_path / "cfg.json"
    p.write_text("finger_simplices = 5\n")
    r = track_cli(seq, tmp_path, config=p)
    assert_user_error(r, "cfg.json", "not valid JSON")


# ------------------------------------------------------------------ glove data


@pytest.mark.parametrize(
    "content, needle",
    [
        ("", "no data rows"),
        ("S01,S02,OUTPUT\r0.1,0.2,A\r", "expected 23 columns"),
        (
            ",".join(f"S{i:02d}" for i in range(1, 23)) + ",OUTPUT\r" + "0.1," * 10 + "A\r",
            "columns, expected 23",
        ),
    ],
)
def test_cli_empty_or_wrong_width_glove_file(seq, tmp_path, content, needle):
    root = tmp_path / "glove"
    (root / "libras_cyberglove22").mkdir(parents=True)
    (root / "libras_cyberglove22" / "bad.csv").write_text(content)
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps({**FAST, "glove_data": str(root)}))
    r = track_cli(seq, tmp_path, config=cfg)
    assert_user_error(r, "bad.csv", needle)


def test_cli_glove_folder_without_recordings(seq, tmp_path):
    root = tmp_path / "glove"
    root.mkdir()
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps({**FAST, "glove_data": str(root)}))
    r = track_cli(seq, tmp_path, config=cfg)
    assert_user_error(r, "holds none of")


def test_result_names_the_feasible_space_it_searched(seq, tmp_path, monkeypatch):
    from handtrack import pipeline

    out = tmp_path / "r.json"
    r = track_cli(seq, tmp_path, out=out)
    assert r.returncode == 0, r.stderr[-2000:]
    found = pipeline.default_data_dir()  # ../shared/data beside this checkout, if there
    assert read_result(out)["feasible_space"] == (str(found) if found else "synthetic")
    # An install away from the recordings tracks with the synthetic set: result.json
    # says so, and so does stderr beside the progress bar.
    monkeypatch.setattr(pipeline, "default_data_dir", lambda: None)
    r = cli(
        *("track", seq / "frames", "--camera", seq / "camera.json", "--init"),
        *(seq / "init.json", "--out", out, "--config", seq / "fast.json"),
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert "the feasible space is the built-in synthetic set" in r.stderr
    assert read_result(out)["feasible_space"] == "synthetic"


# ------------------------------------------------------------------ outputs


def test_cli_output_path_that_cannot_be_written(seq, tmp_path):
    out_dir = tmp_path / "is_a_dir.json"
    out_dir.mkdir()
    assert_user_error(track_cli(seq, tmp_path, out=out_dir, process=True), "is_a_dir.json")
    # A parent that is a file, not a folder.
    (tmp_path / "plain").write_text("x")
    assert_user_error(track_cli(seq, tmp_path, out=tmp_path / "plain" / "r.json"), "--out")
    # Side outputs whose paths are folders.
    csv_dir = tmp_path / "angles.csv"
    csv_dir.mkdir()
    assert_user_error(
        track_cli(seq, tmp_path, out=tmp_path / "ok.json", extra=("--csv", csv_dir)), "angles.csv"
    )


def test_cli_missing_init_and_input_are_named(seq, tmp_path):
    assert_user_error(track_cli(seq, tmp_path, init=tmp_path / "nope.json"), "nope.json")
    single = tmp_path / "one.png"
    shutil.copy(sorted((seq / "frames").iterdir())[0], single)
    assert_user_error(track_cli(seq, tmp_path, input=single), "single image")
