"""``handtrack synth OUT_DIR``: synthetic sequences with ground truth (:mod:`handtrack.synth`)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def _size(text: str) -> tuple[int, int]:
    from .synth import parse_size

    try:
        return parse_size(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected at least 1, got {v}")
    return v


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``synth`` subcommand on an argparse subparsers object."""
    from .mirror import HANDEDNESS
    from .synth import SEQUENCES

    p = subparsers.add_parser(
        "synth",
        help="render synthetic sequences with ground truth (frames, camera, init, gt)",
        description="Render the hand model over cluttered backgrounds with sensor noise. "
        "Writes OUT_DIR/<sequence>/{frames/, camera.json, init.json, gt.json}. Sequences: "
        + "; ".join(f"{k}: {v.description}" for k, v in SEQUENCES.items()),
    )
    p.add_argument("out_dir", type=Path, metavar="OUT_DIR", help="output folder")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--size", type=_size, default=(320, 240), help="WxH pixels (default 320x240)")
    p.add_argument("--frames", type=_positive_int, default=150, help="frames per sequence")
    p.add_argument(
        "--sequence",
        nargs="+",
        choices=list(SEQUENCES),
        metavar="NAME",
        help=f"only these sequences (default all: {', '.join(SEQUENCES)})",
    )
    p.add_argument(
        "--fingers",
        choices=["auto", "glove", "synthetic"],
        default="auto",
        help="finger motion source: real glove recordings if found (auto), required (glove), "
        "or the built-in generator (synthetic)",
    )
    p.add_argument("--data-dir", type=Path, help="folder holding the glove recordings")
    p.add_argument(
        "--handedness",
        choices=HANDEDNESS,
        default="right",
        help="a left hand is the mirror image of the right hand's sequence (default right)",
    )
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    """Run ``handtrack synth``; user errors raise ValueError (the CLI prints them, exit 2)."""
    from .synth import finger_source, make_all

    if args.data_dir is not None and not args.data_dir.is_dir():
        raise ValueError(f"--data-dir: {args.data_dir} is not a directory")
    if args.out_dir.exists() and not args.out_dir.is_dir():
        raise ValueError(f"OUT_DIR: {args.out_dir} exists and is not a directory")
    source = finger_source(args.data_dir, args.fingers)
    t0 = time.perf_counter()
    make_all(
        args.out_dir,
        n_frames=args.frames,
        size=args.size,
        seed=args.seed,
        names=args.sequence,
        source=source,
        progress=lambda msg: print(msg, file=sys.stdout, flush=True),
        handedness=args.handedness,
    )
    print(
        f"finger motion: {source.name}; {time.perf_counter() - t0:.1f} s",
        file=sys.stdout,
    )
    return 0


def main(argv=None) -> int:
    """Stand-alone entry (``python -m handtrack.cli_synth``) with the same error handling."""
    parser = argparse.ArgumentParser(prog="handtrack")
    sub = parser.add_subparsers(dest="command", required=True)
    add_parser(sub)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except ValueError as e:
        print(f"handtrack synth: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
