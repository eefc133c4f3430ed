"""``handtrack camera INPUT --hfov DEG --out camera.json``: a pinhole camera for a video
whose calibration is unknown, from its frame size and a horizontal field of view."""

from __future__ import annotations

import math
import re
from pathlib import Path


def camera_for(width: int, height: int, hfov_deg: float):
    """Square pixels, principal point at the image centre, fx = (width / 2) / tan(hfov / 2)."""
    from .model import Camera

    if not (isinstance(hfov_deg, (int, float)) and 1.0 <= hfov_deg <= 170.0):
        raise ValueError(f"--hfov: expected degrees in [1, 170], got {hfov_deg!r}")
    f = 0.5 * width / math.tan(math.radians(hfov_deg) / 2)
    return Camera(int(width), int(height), f, f, (width - 1) / 2.0, (height - 1) / 2.0)


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "camera",
        help="write camera.json for a video from its frame size and a field of view",
        description="Write a pinhole camera.json for INPUT (a video, a folder of frames, or "
        "WIDTHxHEIGHT) whose calibration is unknown: square pixels, the principal point at "
        "the image centre and the focal length that gives the horizontal field of view "
        "--hfov. Typical values: webcams 55-78 deg, phone main cameras 65-80 deg (in video "
        "mode often cropped narrower). A calibrated camera (cv2.calibrateCamera) is better: "
        "undistort the frames and write its matrix instead.",
    )
    p.add_argument("input", help="video file, folder of frames, or WIDTHxHEIGHT")
    p.add_argument("--hfov", required=True, type=float, help="horizontal field of view, degrees")
    p.add_argument("--out", required=True, type=Path, help="camera.json to write")
    p.set_defaults(func=run)


def run(args) -> int:
    from .frames import FrameSource
    from .io import write_json_atomic
    from .synth import parse_size

    if Path(args.input).exists():
        with FrameSource(args.input) as source:
            width, height = source.size
    elif re.fullmatch(r"\d+x\d+", args.input.lower()):
        width, height = parse_size(args.input)
    else:
        raise ValueError(f"INPUT: {args.input} is no video, folder of frames or WIDTHxHEIGHT")
    camera = camera_for(width, height, args.hfov)
    write_json_atomic(args.out, camera.to_dict())
    print(f"wrote {args.out}: {width}x{height}, fx = fy = {camera.fx:.1f} px ({args.hfov:g} deg)")
    return 0
