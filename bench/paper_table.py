"""The paper's claim, measured: MCNM vs CONDENSATION-5000 and two ablations on
synthetic sequences with ground truth.

Usage: python bench/paper_table.py [--frames 150] [--sequences paper fist ...]
                                   [--methods mcnm condensation mcnm_nmc_only mcnm_no_psi]
                                   [--out bench/out/paper_table] [--seeds 0 1 2]
                                   [--clutter-set] [--config cfg.json]

Per method: mean 2-D keypoint error (px), mean 3-D error (mm), mean joint-angle
error (deg), lost frames (mean 2-D error > 0.2 x the ground-truth wrist-to-
middle-MCP length in px), first lost frame, seconds per frame. The last line
is one JSON object of named figures (`{method}_paper_lost_frames` is the first
seed's paper-like sequence; with several seeds `..._per_seed` lists them all).

A tracked sequence is chaotic (once the hand is lost, the rest follows), so
one seed per cell says little: --seeds renders every sequence once per seed
(and tracks it with that seed), and the summary gives the mean over all runs
and, per method, the spread (standard deviation) of the per-seed means.

--tracker-seed-offset N tracks each rendering with tracker seed (its seed + N)
instead: the same sequences, other random draws. Two runs that differ only in
it show how far two tracks of the same code apart are luck, the yardstick for
a change that should not change accuracy (BENCHMARKS.md, Tracker, session 29).
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import shutil
import time
from pathlib import Path

import handtrack as ht
import numpy as np
from handtrack.config import TrackerConfig, config_path, read_config_dict
from handtrack.metrics import evaluate_track
from handtrack.pipeline import load_feasible_space, track
from handtrack.synth import FingerSource, finger_source, make_sequence

METHODS = {
    "mcnm": {},  # the paper's configuration: 30 finger + 10 global simplices, NM^d -> NM^c
    "condensation": {"method": "condensation", "condensation_particles": 5000},
    "mcnm_nmc_only": {"two_stage": False},  # ablation: continuous NM only over theta
    "mcnm_no_psi": {"use_feasible_space": False},  # ablation: no feasible space at all
}
SEQUENCES = ["paper", "palm_rotation", "fast_fingers", "fist", "approach_retreat"]
# The paper-like renderings of seeds 0-101 whose frame-0 skin mask fails the
# polish's precision gate (BENCHMARKS.md, Tracker, session 18): skin-coloured
# clutter near the hand, the failure the 10-seed set under-samples.
CLUTTER_SEEDS = [3, 6, 9, 35, 53, 68, 89, 97]


@functools.cache
def finger_motion(kind: str = "auto", data_dir: str | None = None) -> FingerSource:
    """The finger motion the renderings are made from (``synth.finger_source``): the
    glove recordings in ``data_dir`` (default: those next to a development checkout),
    or the built-in generator. Loaded once per process."""
    return finger_source(data_dir, kind)


def rendered_sequence(
    out: Path, name: str, frames: int, seed: int, source: FingerSource | None = None
) -> Path:
    """out/sequences/NAME_FRAMES[_sSEED][_synthetic], rendered on first use from
    ``source`` (default ``finger_motion()``). Seed 0 keeps the folder name of single-seed
    runs, so their renderings are reused. Finger motion from the built-in generator gets
    its own folders: a rendering is reused only if gt.json names the same source, since
    a snapshot installed outside the checkout once found no recordings, fell back to the
    generator and measured a different pose distribution under the glove folders' names
    (BENCHMARKS.md, Tracker, session 25).

    Rendered into a folder of this process's own and renamed into place: two benchmark
    runs sharing the folder used to render the same sequence at once, and the second
    deleted the frames the first was reading (a track of garbage, measured as lost)."""
    source = source if source is not None else finger_motion()
    suffix = ("" if seed == 0 else f"_s{seed}") + ("_synthetic" if source.samples is None else "")
    seq = out / "sequences" / f"{name}_{frames}{suffix}"
    if (seq / "gt.json").exists():  # gt.json is written last: the folder is complete
        made_from = json.loads((seq / "gt.json").read_text()).get("finger_source")
        if made_from != source.name:
            raise ValueError(
                f"{seq} was rendered from {made_from!r} finger motion, not {source.name!r}: "
                "delete it or use another --out"
            )
        return seq
    tmp = seq.with_name(f".{seq.name}.{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    make_sequence(name, tmp, n_frames=frames, seed=seed, source=source)
    if not (seq / "gt.json").exists():
        shutil.rmtree(seq, ignore_errors=True)  # what an interrupted render left
        try:
            os.rename(tmp, seq)
        except OSError:  # another run renamed its rendering there first
            if not (seq / "gt.json").exists():
                raise
    shutil.rmtree(tmp, ignore_errors=True)
    return seq


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--sequences", nargs="+", default=SEQUENCES)
    ap.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    ap.add_argument("--out", type=Path, default=Path("bench/out/paper_table"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--seeds", type=int, nargs="+", help="several seeds (overrides --seed)")
    ap.add_argument(
        "--tracker-seed-offset",
        type=int,
        default=0,
        help="track each rendering with tracker seed (its seed + N): other draws, same frames",
    )
    ap.add_argument("--config", type=Path, help="base TrackerConfig JSON for every method")
    ap.add_argument(
        "--clutter-set",
        action="store_true",
        help=f"the paper-like sequence of seeds {CLUTTER_SEEDS} (skin-coloured clutter; "
        "overrides --sequences and --seeds)",
    )
    ap.add_argument(
        "--fingers",
        choices=["auto", "glove", "synthetic"],
        default="auto",
        help="finger motion of the renderings: the glove recordings of --config's glove_data\n"
        "(else those next to the checkout) if found (auto, with a warning if not), required\n"
        "(glove), or the built-in generator (synthetic, folders named *_synthetic)",
    )
    args = ap.parse_args()
    if args.clutter_set:
        args.sequences, args.seeds = ["paper"], CLUTTER_SEEDS
    base = read_config_dict(config_path(args.config)) if args.config else {}
    args.out.mkdir(parents=True, exist_ok=True)
    feasible = load_feasible_space(TrackerConfig(**base), seed=args.seed)  # its glove_data, ...
    source = finger_motion(args.fingers, base.get("glove_data"))
    print(f"finger motion: {source.name}", flush=True)
    seeds = args.seeds or [args.seed]
    rows = {m: [] for m in args.methods}
    for seed in seeds:
        for name in args.sequences:
            seq = rendered_sequence(args.out, name, args.frames, seed, source)
            suffix = seq.name[len(f"{name}_{args.frames}") :]  # result files carry the folder's
            camera = ht.Camera.from_json(seq / "camera.json")
            for method in args.methods:
                config = TrackerConfig(**{**base, **METHODS[method]})
                out = args.out / f"{name}{suffix}_{method}.json"
                t = time.perf_counter()
                summary = track(
                    seq / "frames",
                    seq / "camera.json",
                    seq / "init.json",
                    out,
                    config=config,
                    seed=seed + args.tracker_seed_offset,
                    progress=False,
                    feasible=feasible,
                )
                seconds = time.perf_counter() - t
                _, s = evaluate_track(out, seq / "gt.json", camera)
                s.update(
                    sequence=name,
                    seed=seed,
                    s_per_frame=seconds / summary.frames,
                    evals_per_frame=summary.evaluations / summary.frames,
                )
                rows[method].append(s)
                print(
                    f"{name:17s} {seed:4d} {method:14s} px {s['mean_px']:7.2f}  mm "
                    f"{s['mean_mm']:7.1f}  deg {s['mean_angle_deg']:6.1f}  lost "
                    f"{s['lost_pct']:5.1f}%  first lost {s['first_lost']!s:>4}  s/frame "
                    f"{s['s_per_frame']:.3f}",
                    flush=True,
                )
    print()
    print(
        f"{'method':14s} {'px':>7s} {'mm':>7s} {'deg':>6s} {'lost %':>7s} {'s/frame':>8s}"
        f" {'frames/s':>8s} {'evals/frame':>11s}"
    )
    figures = {
        "frames_per_sequence": args.frames,
        "sequences": args.sequences,
        "seeds": seeds,
        "tracker_seed_offset": args.tracker_seed_offset,
        "finger_source": source.name,
    }
    for method, rs in rows.items():
        px = float(np.mean([r["mean_px"] for r in rs]))
        mm = float(np.mean([r["mean_mm"] for r in rs]))
        deg = float(np.mean([r["mean_angle_deg"] for r in rs]))
        lost = float(np.mean([r["lost_pct"] for r in rs]))
        spf = float(np.mean([r["s_per_frame"] for r in rs]))
        epf = float(np.mean([r["evals_per_frame"] for r in rs]))
        # Spread over seeds: the standard deviation of the per-seed means (0 for one seed).
        per_seed = [
            (
                np.mean([r["mean_px"] for r in rs if r["seed"] == sd]),
                np.mean([r["lost_pct"] for r in rs if r["seed"] == sd]),
            )
            for sd in seeds
        ]
        px_sd, lost_sd = (float(v) for v in np.std(per_seed, axis=0))
        print(
            f"{method:14s} {px:7.2f} {mm:7.1f} {deg:6.1f} {lost:7.1f} {spf:8.3f} {1 / spf:8.2f}"
            f" {epf:11.0f}"
            + (
                f"   (over seeds: px sd {px_sd:.2f}, lost sd {lost_sd:.1f})"
                if len(seeds) > 1
                else ""
            )
        )
        figures.update(
            {
                f"{method}_mean_px": px,
                f"{method}_mean_mm": mm,
                f"{method}_mean_deg": deg,
                f"{method}_lost_pct": lost,
                f"{method}_fps": 1 / spf,
                f"{method}_evals_per_frame": epf,
                f"{method}_mean_px_sd_over_seeds": px_sd,
                f"{method}_lost_pct_sd_over_seeds": lost_sd,
            }
        )
        paper = {r["seed"]: r for r in rs if r["sequence"] == "paper"}
        if seeds[0] in paper:  # the first seed's, as before there were several
            figures[f"{method}_paper_lost_frames"] = paper[seeds[0]]["lost_frames"]
            figures[f"{method}_paper_first_lost"] = paper[seeds[0]]["first_lost"]
        if len(paper) > 1:
            figures[f"{method}_paper_lost_frames_per_seed"] = [
                paper[sd]["lost_frames"] for sd in seeds if sd in paper
            ]
    print(json.dumps(figures))


if __name__ == "__main__":
    try:
        main()
    except ValueError as e:  # bad input (a config, a stale rendering): the message, not a trace
        raise SystemExit(f"paper_table: {e}") from None
