"""``handtrack track``: track a video or a folder of frames."""

from __future__ import annotations

import sys
from pathlib import Path

from .config import shipped_configs

# The --config option of every command that tracks (track, demo).
CONFIG_HELP = (
    "tracker configuration: a JSON file, or the name of a shipped one "
    f"({', '.join(shipped_configs())}; default: the paper's own schedule)"
)


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "track",
        help="track a hand in a video or a folder of frames",
        description="Track the hand in INPUT from the pose in init.json and write result.json "
        "(and optionally an overlay video, an angles CSV and a BVH file) as frames finish.",
    )
    p.add_argument("input", type=Path, help="video file or folder of frames")
    p.add_argument("--camera", required=True, type=Path, help="camera.json")
    p.add_argument("--init", required=True, type=Path, help="init.json (frame 0 keypoints)")
    p.add_argument("--out", required=True, type=Path, help="result.json")
    p.add_argument("--method", choices=["mcnm", "condensation"], default=None)
    p.add_argument("--overlay", type=Path, help="overlay video (.mp4 or .avi)")
    p.add_argument("--csv", type=Path, help="joint angles per frame (.csv)")
    p.add_argument("--bvh", type=Path, help="motion as BVH")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--config", help=CONFIG_HELP)
    p.add_argument(
        "--ensemble",
        type=int,
        metavar="N",
        help="track with N independent trackers and report the likeliest (N times the "
        'time; overrides the configuration\'s "ensemble")',
    )
    p.add_argument("--max-frames", type=int, help="stop after this many frames")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    from .config import TrackerConfig
    from .pipeline import feasible_data_dir, track

    config = TrackerConfig.load(args.config) if args.config else TrackerConfig()
    if args.method:
        config = config.replace(method=args.method)
    if args.ensemble is not None:
        config = config.replace(ensemble=args.ensemble)
    for name in ("overlay", "csv", "bvh"):
        path = getattr(args, name)
        if path is not None and not path.parent.is_dir():
            raise ValueError(f"--{name}: folder {path.parent} does not exist")
    if not args.out.parent.is_dir():
        raise ValueError(f"--out: folder {args.out.parent} does not exist")
    # Notes go with the progress bar (--no-progress: errors only); result.json records
    # which feasible space was searched either way.
    if config.method == "mcnm" and feasible_data_dir(config) is None and not args.no_progress:
        print(
            'handtrack track: no glove recordings found (config "glove_data", or '
            "../shared/data beside a checkout): the feasible space is the built-in "
            "synthetic set",
            file=sys.stderr,
        )
    if args.config is None and config.method == "mcnm" and not args.no_progress:
        print(
            "handtrack track: the paper's own schedule (no --config); --config paper_one_pass "
            "tracks better at ~4x the speed (README, 'Which configuration')",
            file=sys.stderr,
        )
    summary = track(
        args.input,
        args.camera,
        args.init,
        args.out,
        config=config,
        seed=args.seed,
        overlay_path=args.overlay,
        csv_path=args.csv,
        bvh_path=args.bvh,
        max_frames=args.max_frames,
        progress=not args.no_progress,
    )
    state = "interrupted after" if summary.interrupted else "tracked"
    print(
        f"{state} {summary.frames} frames in {summary.seconds:.1f} s ({summary.fps:.2f} frames/s), "
        f"{summary.lost_frames} lost; wrote {args.out}"
    )
    return 130 if summary.interrupted else 0
