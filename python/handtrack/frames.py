"""Input frames for the tracker: a video file or a folder of images, streamed.

:class:`FrameSource` opens INPUT and yields ``(index, frame)`` pairs one at a
time, each frame a BGR ``uint8`` array (H, W, 3). Nothing holds more than one
decoded frame, so a video of any length streams.

Conversions (recorded once each in :attr:`FrameSource.conversions`, no
warnings): grayscale -> BGR, BGRA -> BGR (alpha dropped), 16-bit -> 8-bit by
``round(v / 257)`` (65535 -> 255). Any other dtype (float TIFF, 32-bit) is
refused with a ValueError naming the file.

Errors are ValueErrors that name the input: a path that does not exist, a
video OpenCV cannot open or decode, an empty folder, an unreadable image, or a
frame whose size differs from the first frame's. A truncated video yields the
frames before the damage and then ends; :attr:`FrameSource.truncated` tells.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from pathlib import Path

import cv2
import numpy as np

# FFmpeg writes its own diagnostics ("moov atom not found", "Invalid data found
# when processing input") straight to stderr, around our one-line error. It
# reads this variable when OpenCV first opens a file with it; a user's own
# setting wins.
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")  # AV_LOG_QUIET


@contextmanager
def _quiet_opencv():
    """OpenCV's own warnings ("backend is generally available but can't be used
    to capture by name") off while we probe a file: our error says what failed."""
    log = getattr(getattr(cv2, "utils", None), "logging", None)
    if log is None:
        yield
        return
    prev = log.getLogLevel()
    log.setLogLevel(log.LOG_LEVEL_ERROR)
    try:
        yield
    finally:
        log.setLogLevel(prev)


IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
DEFAULT_FOLDER_FPS = 30.0


def _natural_key(path: Path):
    """Sort key: name order, with digit runs compared as numbers (frame_9 < frame_10)."""
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", path.name)]


def to_bgr8(image: np.ndarray, source: str) -> tuple[np.ndarray, list[str]]:
    """Any image OpenCV decodes -> (BGR uint8 (H, W, 3), notes of the conversions made).

    source: the file name used in error messages. Raises ValueError for
    dtypes other than uint8/uint16 and for channel counts other than 1, 3, 4.
    """
    notes = []
    if image.dtype == np.uint16:
        image = np.rint(image.astype(np.float32) / 257.0).astype(np.uint8)
        notes.append("16-bit -> 8-bit (value / 257)")
    elif image.dtype != np.uint8:
        raise ValueError(
            f"{source}: unsupported pixel type {image.dtype}; expected 8- or 16-bit integer "
            "images (convert the frames to 8-bit PNG)"
        )
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim == 2:
        image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
        notes.append("grayscale -> BGR")
    elif image.ndim == 3 and image.shape[2] == 4:
        image = cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
        notes.append("BGRA -> BGR (alpha dropped)")
    elif not (image.ndim == 3 and image.shape[2] == 3):
        raise ValueError(
            f"{source}: unsupported image shape {image.shape}; expected 1, 3 or 4 channels"
        )
    return np.ascontiguousarray(image), notes


class FrameSource:
    """Frames of a video file or of a folder of images, read lazily.

    Attributes:
        path: the INPUT path.
        kind: "video" or "folder".
        fps: frames per second (the video's; folders: 30 unless ``fps`` is given;
            a video that reports no rate also gets 30). ``fps`` overrides both.
        size: (width, height) px of every frame.
        conversions: notes such as "grayscale -> BGR (first: frame_0000.png)",
            one per kind of conversion applied so far.
        frames_read: frames yielded by the last (or current) iteration (under
            :func:`read_ahead`, that counts the frame read ahead).
        truncated: True once an iteration of a video ended before the frame
            count the container announced (a damaged or cut file).

    Iterating yields ``(index, frame)`` with frame BGR uint8 (H, W, 3); each
    iteration starts again from the first frame. Use as a context manager or
    call :meth:`close` to release an open video.
    """

    def __init__(self, path, fps: float | None = None):
        self.path = Path(path)
        self.conversions: list[str] = []
        self._conversion_kinds: set[str] = set()
        self.frames_read = 0
        self.truncated = False
        self._cap = None
        if fps is not None and not (
            isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0
        ):
            raise ValueError(f"fps: expected a positive number, got {fps!r}")
        if not self.path.exists():
            raise ValueError(f"input: no such file or folder: {self.path}")
        if self.path.is_dir():
            self.kind = "folder"
            self._files = sorted(
                (
                    p
                    for p in self.path.iterdir()
                    if p.suffix.lower() in IMAGE_EXTENSIONS
                    and not p.name.startswith(".")
                    and p.is_file()
                ),
                key=_natural_key,
            )
            if not self._files:
                raise ValueError(
                    f"input: folder {self.path} holds no image frames "
                    f"({', '.join(e[1:] for e in IMAGE_EXTENSIONS)})"
                )
            first = self._read_image(self._files[0])
            self.size = (first.shape[1], first.shape[0])
            self._n_frames: int | None = len(self._files)
            self.fps = float(fps) if fps is not None else DEFAULT_FOLDER_FPS
        else:
            if self.path.suffix.lower() in IMAGE_EXTENSIONS:
                raise ValueError(
                    f"input: {self.path} is a single image; pass the folder that holds the frames"
                )
            self.kind = "video"
            cap = self._open_video()
            try:
                ok, frame = cap.read()
                if not ok or frame is None:
                    raise ValueError(
                        f"input: OpenCV opened {self.path} but could not decode a single frame "
                        "(corrupt or unsupported video)"
                    )
                frame = self._convert(frame, self.path.name)
                self.size = (frame.shape[1], frame.shape[0])
                count = cap.get(cv2.CAP_PROP_FRAME_COUNT)
                self._n_frames = int(count) if math.isfinite(count) and count > 0 else None
                video_fps = cap.get(cv2.CAP_PROP_FPS)
            finally:
                cap.release()
            if fps is not None:
                self.fps = float(fps)
            elif math.isfinite(video_fps) and 0 < video_fps < 1000:
                self.fps = float(video_fps)
            else:
                self.fps = DEFAULT_FOLDER_FPS

    # -- opening and decoding -------------------------------------------------

    def _open_video(self):
        for api in (cv2.CAP_FFMPEG, cv2.CAP_ANY):
            with _quiet_opencv():
                cap = cv2.VideoCapture(str(self.path), api)
            if cap.isOpened():
                return cap
            cap.release()
        raise ValueError(
            f"input: OpenCV cannot open {self.path} as a video (corrupt, truncated or an "
            "unsupported format)"
        )

    def _convert(self, image: np.ndarray, name: str) -> np.ndarray:
        out, notes = to_bgr8(image, name)
        for n in notes:
            if n not in self._conversion_kinds:
                self._conversion_kinds.add(n)
                self.conversions.append(f"{n} (first: {name})")
        return out

    def _read_image(self, path: Path) -> np.ndarray:
        try:
            data = np.fromfile(str(path), dtype=np.uint8)
        except OSError as e:
            raise ValueError(f"input: cannot read frame {path}: {e}") from None
        with _quiet_opencv():  # "PNG input buffer is incomplete": our error names the file
            img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
        if img is None:
            raise ValueError(f"input: cannot decode frame {path} (corrupt or not an image)")
        return self._convert(img, path.name)

    def _check_size(self, frame: np.ndarray, name: str) -> None:
        h, w = frame.shape[:2]
        if (w, h) != self.size:
            raise ValueError(
                f"input: frame {name} is {w}x{h} but the first frame is "
                f"{self.size[0]}x{self.size[1]}; all frames must have the same size"
            )

    # -- the public interface -------------------------------------------------

    def __len__(self) -> int:
        """Number of frames: the folder's file count or the video's announced count.

        Raises TypeError when a video does not announce its length (see
        :attr:`n_frames`, which is None then).
        """
        if self._n_frames is None:
            raise TypeError(f"{self.path}: the video does not say how many frames it has")
        return self._n_frames

    @property
    def n_frames(self) -> int | None:
        """Number of frames if known (announced by the container for videos), else None."""
        return self._n_frames

    def __iter__(self) -> Iterator[tuple[int, np.ndarray]]:
        self.frames_read = 0
        if self.kind == "folder":
            for i, p in enumerate(self._files):
                frame = self._read_image(p)
                self._check_size(frame, p.name)
                self.frames_read = i + 1
                yield i, frame
            return
        self.close()
        self.truncated = False
        self._cap = self._open_video()
        try:
            i = 0
            while True:
                ok, frame = self._cap.read()
                if not ok or frame is None:
                    break
                frame = self._convert(frame, f"{self.path.name} frame {i}")
                self._check_size(frame, f"{i} of {self.path.name}")
                self.frames_read = i + 1
                yield i, frame
                i += 1
            if self._n_frames is not None and self.frames_read < self._n_frames:
                self.truncated = True
        finally:
            self.close()

    def check_camera(self, camera) -> None:
        """Raise ValueError unless ``camera`` (width, height attributes, px) matches the frames."""
        if (camera.width, camera.height) != tuple(self.size):
            raise ValueError(
                f"camera.json says {camera.width}x{camera.height} but frames are "
                f"{self.size[0]}x{self.size[1]}"
            )

    def describe(self) -> dict:
        """A JSON-ready summary for result metadata: input, kind, fps, size, counts, notes."""
        return {
            "input": str(self.path),
            "kind": self.kind,
            "fps": self.fps,
            "width": self.size[0],
            "height": self.size[1],
            "n_frames_announced": self._n_frames,
            "frames_read": self.frames_read,
            "truncated": self.truncated,
            "conversions": list(self.conversions),
        }

    def close(self) -> None:
        """Release the video, if one is open. Safe to call twice."""
        if self._cap is not None:
            self._cap.release()
            self._cap = None

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        n = "?" if self._n_frames is None else self._n_frames
        return (
            f"FrameSource({str(self.path)!r}, kind={self.kind}, {self.size[0]}x{self.size[1]}, "
            f"{n} frames, {self.fps:g} fps)"
        )


_END = object()


def read_ahead(items: Iterable) -> Iterator:
    """The items of ``items`` in order, each next one produced on a worker thread
    while the caller works on the current one: decoding a frame (OpenCV releases
    the GIL) overlaps the tracker's Python bookkeeping between its search stages.
    At most one item is in flight, so frames still stream. An exception raised
    while producing item i reaches the caller when it asks for item i, as it
    would without the worker; closing this generator waits for the read in
    flight, then closes ``items`` (a :class:`FrameSource` iteration releases its
    video)."""
    it = iter(items)
    pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="handtrack-read-ahead")
    try:
        pending = pool.submit(next, it, _END)
        while True:
            item = pending.result()
            if item is _END:
                return
            pending = pool.submit(next, it, _END)
            yield item
    finally:
        pool.shutdown(wait=True)
        close = getattr(it, "close", None)
        if close is not None:
            close()
