"""FrameSource: folders and videos through real OpenCV I/O, conversions, and every refusal."""

import threading

import cv2
import numpy as np
import pytest
from handtrack import Camera
from handtrack.frames import FrameSource, read_ahead

W, H = 96, 64


def frame(i: int) -> np.ndarray:
    """A distinct BGR test frame (H, W, 3) for index i: a colour ramp plus the number."""
    img = np.zeros((H, W, 3), np.uint8)
    img[:, :] = (10 * i % 256, 255 - 10 * i % 256, 100)
    cv2.putText(img, str(i), (10, 45), cv2.FONT_HERSHEY_SIMPLEX, 1.2, (255, 255, 255), 2)
    return img


def write_video(path, n, fps=25.0, fourcc="MJPG"):
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, (W, H))
    assert w.isOpened()
    for i in range(n):
        w.write(frame(i))
    w.release()
    return path


def write_folder(folder, n, names=None):
    folder.mkdir(exist_ok=True)
    for i in range(n):
        name = names[i] if names else f"frame_{i:04d}.png"
        assert cv2.imwrite(str(folder / name), frame(i))
    return folder


def test_folder_frames_in_name_order_exact(tmp_path):
    # Unpadded numbers: frame_10 must come after frame_9.
    names = [f"frame_{i}.png" for i in range(12)]
    folder = write_folder(tmp_path / "f", 12, names)
    (folder / "notes.txt").write_text("not a frame")
    src = FrameSource(folder)
    assert src.kind == "folder" and len(src) == 12 and src.size == (W, H) and src.fps == 30.0
    got = list(src)
    assert [i for i, _ in got] == list(range(12))
    for i, img in got:
        assert img.dtype == np.uint8 and img.shape == (H, W, 3)
        np.testing.assert_array_equal(img, frame(i))  # PNG is lossless
    assert src.frames_read == 12 and src.conversions == []
    assert FrameSource(folder, fps=12.5).fps == 12.5
    assert len(list(src)) == 12  # a second iteration starts again


def test_folder_is_read_lazily_and_a_bad_frame_is_named(tmp_path):
    folder = write_folder(tmp_path / "f", 4)
    (folder / "frame_0002.png").write_bytes(b"\x89PNG\r\n\x1a\n garbage")
    it = iter(FrameSource(folder))
    assert next(it)[0] == 0 and next(it)[0] == 1  # earlier frames still arrive
    with pytest.raises(ValueError, match=r"cannot decode frame .*frame_0002\.png"):
        next(it)


def test_read_ahead_reads_the_next_frame_while_the_caller_works(tmp_path):
    """Frame i + 1 is read while the caller still holds frame i (the caller waits for
    that read to start; without a worker it would wait forever), frames come in
    order and equal, and a bad frame raises where it would without the worker."""
    folder = write_folder(tmp_path / "f", 5)
    (folder / "frame_0003.png").write_bytes(b"\x89PNG\r\n\x1a\n garbage")
    started = [threading.Event() for _ in range(6)]

    def produce():
        for k, item in enumerate(FrameSource(folder)):
            yield item
            started[k + 1].set()  # the consumer asked for item k + 1 or the worker did

    got = []
    with pytest.raises(ValueError, match=r"cannot decode frame .*frame_0003\.png"):
        for i, img in read_ahead(produce()):
            assert started[i + 1].wait(timeout=30), f"frame {i + 1} was not read ahead"
            got.append(i)
            np.testing.assert_array_equal(img, frame(i))
    assert got == [0, 1, 2]


def test_read_ahead_closes_its_source_on_break(tmp_path):
    """Leaving the loop early closes the underlying iterator itself, after the read in
    flight (not only when the garbage collector gets to it: the test keeps a
    reference), and a video under it is released."""

    class Source:
        def __init__(self):
            self.closed_after = None
            self.produced = 0

        def __iter__(self):
            return self

        def __next__(self):
            self.produced += 1
            return self.produced

        def close(self):
            self.closed_after = self.produced

    src = Source()
    gen = read_ahead(src)
    assert next(gen) == 1
    gen.close()
    assert src.closed_after == 2  # item 2 was in flight when the caller left

    path = write_video(tmp_path / "v.avi", 6)
    video = FrameSource(path)
    gen = read_ahead(video)
    assert next(gen)[0] == 0 and video._cap is not None and video._cap.isOpened()
    gen.close()
    assert video._cap is None
    assert [i for i, _ in read_ahead(FrameSource(path))] == list(range(6))


def test_conversions_grayscale_rgba_16bit(tmp_path):
    folder = tmp_path / "f"
    folder.mkdir()
    grey = np.tile(np.arange(W, dtype=np.uint8), (H, 1))
    bgra = np.dstack([frame(1), np.full((H, W), 7, np.uint8)])
    deep = (grey.astype(np.uint16) * 257)[:, :, None].repeat(3, axis=2)
    deep[0, 0] = (65535, 0, 128)  # 128 / 257 rounds to 0
    for name, img in (("a_0.png", grey), ("a_1.png", bgra), ("a_2.png", deep)):
        assert cv2.imwrite(str(folder / name), img)
    src = FrameSource(folder)
    frames = [f for _, f in src]
    np.testing.assert_array_equal(frames[0], cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR))
    np.testing.assert_array_equal(frames[1], frame(1))
    expected = cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)
    expected[0, 0] = (255, 0, 0)
    np.testing.assert_array_equal(frames[2], expected)
    assert all(f.dtype == np.uint8 and f.shape == (H, W, 3) for f in frames)
    notes = " | ".join(src.conversions)
    assert "grayscale -> BGR (first: a_0.png)" in notes
    assert "BGRA -> BGR" in notes and "a_1.png" in notes
    assert "16-bit -> 8-bit" in notes and "a_2.png" in notes
    assert len(src.conversions) == 3  # once per kind, not once per frame
    assert src.describe()["conversions"] == src.conversions


def test_float_images_are_refused(tmp_path):
    folder = tmp_path / "f"
    folder.mkdir()
    assert cv2.imwrite(str(folder / "f_0.tiff"), np.full((H, W, 3), 0.5, np.float32))
    with pytest.raises(ValueError, match=r"f_0\.tiff: unsupported pixel type float32"):
        FrameSource(folder)


def test_mixed_sizes_name_the_file_and_both_sizes(tmp_path):
    folder = write_folder(tmp_path / "f", 3)
    assert cv2.imwrite(str(folder / "frame_0003.png"), np.zeros((40, 50, 3), np.uint8))
    src = FrameSource(folder)
    with pytest.raises(ValueError, match=r"frame_0003\.png is 50x40 but the first frame is 96x64"):
        list(src)
    assert src.frames_read == 3


def test_empty_and_missing_inputs(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="holds no image frames"):
        FrameSource(tmp_path / "empty")
    (tmp_path / "text").mkdir()
    (tmp_path / "text" / "a.txt").write_text("x")
    with pytest.raises(ValueError, match="holds no image frames"):
        FrameSource(tmp_path / "text")
    with pytest.raises(ValueError, match="no such file or folder"):
        FrameSource(tmp_path / "nope.mp4")
    cv2.imwrite(str(tmp_path / "one.png"), frame(0))
    with pytest.raises(ValueError, match="single image"):
        FrameSource(tmp_path / "one.png")
    with pytest.raises(ValueError, match="fps"):
        FrameSource(write_folder(tmp_path / "g", 1), fps=0)


@pytest.mark.parametrize("suffix,fourcc", [(".avi", "MJPG"), (".mp4", "mp4v")])
def test_video_streams_all_frames(tmp_path, suffix, fourcc):
    path = write_video(tmp_path / f"v{suffix}", 15, fps=25.0, fourcc=fourcc)
    with FrameSource(path) as src:
        assert src.kind == "video" and src.size == (W, H) and src.fps == pytest.approx(25.0)
        assert len(src) == 15
        n = 0
        for i, img in src:
            assert i == n and img.shape == (H, W, 3) and img.dtype == np.uint8
            # lossy codecs: close to the frame that was written, far from the others
            err = np.abs(img.astype(int) - frame(i)).mean()
            assert err < 12, err
            if i > 0:
                assert np.abs(img.astype(int) - frame(i - 1)).mean() > err
            n += 1
        assert n == 15 and src.frames_read == 15 and not src.truncated
    assert FrameSource(path, fps=10).fps == 10


def test_truncated_avi_yields_the_frames_before_the_cut(tmp_path):
    data = write_video(tmp_path / "v.avi", 20).read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[: len(data) // 2])
    src = FrameSource(cut)
    got = list(src)
    assert 0 < len(got) < 20
    assert src.truncated and src.frames_read == len(got)
    assert [i for i, _ in got] == list(range(len(got)))
    for i, img in got:
        assert np.abs(img.astype(int) - frame(i)).mean() < 12


def test_unopenable_videos(tmp_path):
    data = write_video(tmp_path / "v.mp4", 10, fourcc="mp4v").read_bytes()
    (tmp_path / "cut.mp4").write_bytes(data[: len(data) // 2])  # index (moov) lost
    with pytest.raises(ValueError, match=r"cannot open .*cut\.mp4"):
        FrameSource(tmp_path / "cut.mp4")
    (tmp_path / "junk.avi").write_bytes(b"RIFF" + bytes(range(256)) * 8)
    with pytest.raises(ValueError, match=r"junk\.avi"):
        FrameSource(tmp_path / "junk.avi")


def test_check_camera(tmp_path):
    src = FrameSource(write_folder(tmp_path / "f", 1))
    src.check_camera(Camera(W, H, 100.0, 100.0, W / 2, H / 2))
    with pytest.raises(ValueError, match="camera.json says 320x240 but frames are 96x64"):
        src.check_camera(Camera(320, 240, 300.0, 300.0, 160.0, 120.0))
