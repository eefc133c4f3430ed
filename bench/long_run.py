"""Long run: resident memory of ``handtrack track`` over a 5000-frame video.

Usage: python bench/long_run.py [--frames 5000] [--size 160x120] [--threads 1]
                                [--out bench/out/long_run]

Renders the 150-frame "paper" synthetic sequence at a small size, writes it to
an MJPG .avi played forwards and backwards (ping-pong, so the motion stays
continuous) up to --frames frames, then runs the real command line
``python -m handtrack track video.avi ... --csv angles.csv`` with a cheap
configuration in a child process. Once a second the parent reads the child's
VmRSS from /proc/PID/status and the number of finished frames (rows of
angles.csv). At the end it checks result.json holds every frame and reports
RSS at fixed frame counts, the RSS growth after warm-up (a least-squares
slope, in MiB per 1000 frames, and max - min), and the size the decoded video
would take in memory (the growth a reader holding the whole video would show).

The last line is one JSON object of named figures; samples.csv in --out has
every (seconds, frames, rss_mib) sample.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from handtrack.results import read_result
from handtrack.synth import make_sequence, parse_size

# Cheap but complete: every stage of the MCNM tracker runs, with few simplices.
CHEAP = dict(
    finger_simplices=4,
    global_simplices=2,
    max_alternations=1,
    max_iter_discrete=8,
    max_iter_continuous=8,
    max_iter_global=12,
    num_samples=64,
)
WARMUP_FRAMES = 500


def rss_mib(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def frames_done(csv_path: Path) -> int:
    try:
        with open(csv_path, "rb") as f:
            return max(f.read().count(b"\n") - 1, 0)  # minus the header row
    except OSError:
        return 0


def write_video(seq: Path, path: Path, n_frames: int, size) -> int:
    frames = [cv2.imread(str(p)) for p in sorted((seq / "frames").iterdir())]
    cycle = list(range(len(frames))) + list(range(len(frames) - 2, 0, -1))
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, size)
    if not w.isOpened():
        raise SystemExit(f"long_run: cannot write {path}")
    for i in range(n_frames):
        w.write(frames[cycle[i % len(cycle)]])
    w.release()
    return path.stat().st_size


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--frames", type=int, default=5000)
    ap.add_argument("--size", default="160x120")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("bench/out/long_run"))
    args = ap.parse_args()
    size = parse_size(args.size)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)

    seq = out / "seq"
    make_sequence("paper", seq, n_frames=150, size=size, seed=0)
    video = out / "video.avi"
    video_bytes = write_video(seq, video, args.frames, size)
    decoded_mib = args.frames * size[0] * size[1] * 3 / 2**20
    cfg = out / "cfg.json"
    cfg.write_text(json.dumps({**CHEAP, "threads": args.threads}))
    result, csv_path = out / "result.json", out / "angles.csv"
    for p in (result, csv_path):
        p.unlink(missing_ok=True)

    cmd = [
        sys.executable, "-m", "handtrack", "track", str(video),
        "--camera", str(seq / "camera.json"), "--init", str(seq / "init.json"),
        "--out", str(result), "--csv", str(csv_path), "--config", str(cfg), "--no-progress",
    ]  # fmt: skip
    print(f"long_run: {args.frames} frames {size[0]}x{size[1]}, video {video_bytes / 2**20:.1f} MiB"
          f" ({decoded_mib:.0f} MiB decoded); {' '.join(cmd[1:4])} ...", flush=True)  # fmt: skip
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    samples = []  # (seconds, frames, rss_mib)
    next_print = 0
    while proc.poll() is None:
        rss = rss_mib(proc.pid)
        if rss is not None:
            n = frames_done(csv_path)
            samples.append((time.perf_counter() - t0, n, rss))
            if n >= next_print:
                print(f"  {samples[-1][0]:7.0f} s  frame {n:5d}  RSS {rss:7.1f} MiB", flush=True)
                next_print = n + 500
        time.sleep(1.0)
    stdout, stderr = proc.communicate()
    seconds = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"long_run: handtrack track failed ({proc.returncode}): {stderr[-2000:]}")
    doc = read_result(result)
    n_res = len(doc["frames"])
    assert n_res == args.frames and doc.get("complete"), (n_res, doc.get("complete"))
    assert [f["index"] for f in doc["frames"]] == list(range(args.frames))

    with open(out / "samples.csv", "w", encoding="utf-8") as f:
        f.write("seconds,frames,rss_mib\n")
        for s in samples:
            f.write(f"{s[0]:.1f},{s[1]},{s[2]:.2f}\n")
    arr = np.array(samples)
    after = arr[arr[:, 1] >= min(WARMUP_FRAMES, args.frames // 10)]
    slope = np.polyfit(after[:, 1], after[:, 2], 1)[0] * 1000.0 if len(after) > 2 else float("nan")

    def rss_at(frame):
        i = int(np.searchsorted(arr[:, 1], frame))
        return round(float(arr[min(i, len(arr) - 1), 2]), 1)

    marks = [m for m in (100, 250, 500, 1000, 2000, 3000, 4000, 5000) if m <= args.frames]
    lost = sum(bool(fr.get("lost")) for fr in doc["frames"])
    summary = {
        "frames": args.frames,
        "size": f"{size[0]}x{size[1]}",
        "threads": args.threads,
        "seconds": round(seconds, 1),
        "fps": round(args.frames / seconds, 2),
        "lost_frames": lost,
        "samples": len(samples),
        "rss_mib_at_frame": {str(m): rss_at(m) for m in marks},
        "rss_mib_peak": round(float(arr[:, 2].max()), 1),
        "warmup_frames": int(after[0, 1]) if len(after) else None,
        "rss_mib_after_warmup_min": round(float(after[:, 2].min()), 1) if len(after) else None,
        "rss_mib_after_warmup_max": round(float(after[:, 2].max()), 1) if len(after) else None,
        "rss_slope_mib_per_1000_frames": round(float(slope), 3),
        "video_mib": round(video_bytes / 2**20, 1),
        "decoded_video_mib": round(decoded_mib, 1),
        "result_json_mib": round(result.stat().st_size / 2**20, 1),
    }
    print(stdout.strip())
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
