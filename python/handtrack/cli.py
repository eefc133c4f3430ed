"""The ``handtrack`` command line. User errors print one clear line and exit 2."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from . import cli_camera, cli_synth, cli_track


class UserError(Exception):
    """A problem with the user's input: reported without a traceback."""


def read_state(path) -> tuple[np.ndarray, float | None, str | None]:
    """state.json: a list of 26 numbers, or {"state": [...26], "hand_length_mm": L,
    "handedness": "right" | "left"} (both optional). Returns the state, the length and
    the handedness (None where the file does not say)."""
    from .io import read_json
    from .mirror import check_handedness

    d = read_json(path, "state file")
    length = handedness = None
    if isinstance(d, dict):
        if "state" not in d:
            raise ValueError(f"{path}: expected a list of 26 numbers or an object with 'state'")
        length = d.get("hand_length_mm")
        if "handedness" in d:
            handedness = check_handedness(d["handedness"], str(path))
        d = d["state"]
    try:
        x = np.asarray(d, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{path}: state must be 26 numbers") from None
    if x.shape != (26,):
        raise ValueError(f"{path}: state must be 26 numbers, got shape {x.shape}")
    return x, length, handedness


def cmd_render(args) -> int:
    import cv2

    from . import mirror
    from .model import Camera, HandModel, HandShape, Projector
    from .overlay import draw_model

    cam = Camera.from_json(args.camera)
    x, length, handedness = read_state(args.state)
    if args.handedness and handedness and args.handedness != handedness:
        raise UserError(
            f"--handedness {args.handedness}: the state file {args.state} is a {handedness} hand's"
        )
    handedness = args.handedness or handedness or "right"
    model = HandModel(HandShape(length or args.hand_length))
    proj = Projector(model, mirror.view_camera(cam, handedness))
    if args.image:
        img = cv2.imread(str(args.image), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise UserError(f"--image: cannot read {args.image}")
        if img.dtype != np.uint8:
            img = cv2.convertScaleAbs(img, alpha=255.0 / max(float(img.max()), 1.0))
    else:
        img = np.full((cam.height, cam.width, 3), 40, np.uint8)
    out = draw_model(img, proj, x, normal_len_px=args.normals, handedness=handedness)
    if not cv2.imwrite(str(args.out), out):
        raise UserError(f"--out: cannot write {args.out}")
    print(f"wrote {args.out}")
    return 0


def cmd_demo(args) -> int:
    from .demo import run_demo

    return run_demo(
        Path(args.out),
        seed=args.seed,
        frames=args.frames,
        sequence=args.sequence,
        handedness=args.handedness,
        config=args.config,
    )


def build_parser() -> argparse.ArgumentParser:
    from .mirror import HANDEDNESS
    from .synth import SEQUENCES

    p = argparse.ArgumentParser(prog="handtrack", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("render", help="draw the model's edge samples and silhouette for a state")
    r.add_argument("--camera", required=True, type=Path, help="camera.json")
    r.add_argument(
        "--state",
        required=True,
        type=Path,
        help="JSON: 26 numbers, or {'state': [...], 'hand_length_mm': L, 'handedness': 'left'}",
    )
    r.add_argument("--image", type=Path, help="background image (default: grey)")
    r.add_argument("--out", required=True, type=Path, help="output PNG")
    r.add_argument("--hand-length", type=float, default=185.0, help="hand length in mm")
    r.add_argument("--normals", type=float, default=0.0, help="draw normals of this length (px)")
    r.add_argument(
        "--handedness",
        choices=HANDEDNESS,
        help="the state is a left or right hand's (result.json's handedness); default: the "
        "state file's 'handedness', else right",
    )
    r.set_defaults(func=cmd_render)

    d = sub.add_parser("demo", help="synthesise a short sequence, track it, write video and plot")
    d.add_argument("--out", type=Path, default=Path("out/demo"), help="output folder")
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--frames", type=int, default=60, help="length of the demo sequence")
    d.add_argument(
        "--sequence",
        default="paper",
        choices=list(SEQUENCES),
        help="which synthetic motion (default paper: fingers bend while the hand moves)",
    )
    d.add_argument("--handedness", choices=HANDEDNESS, default="right")
    d.add_argument("--config", help=cli_track.CONFIG_HELP)
    d.set_defaults(func=cmd_demo)

    cli_track.add_parser(sub)
    cli_synth.add_parser(sub)
    cli_camera.add_parser(sub)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (UserError, ValueError, FileNotFoundError) as e:
        print(f"handtrack {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"handtrack {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
