"""Track a video with your own loop, using the library API directly.

    python examples/track_frame_by_frame.py INPUT camera.json init.json [--frames N] [--smooth]

INPUT is a video file or a folder of frames; init.json holds frame 0's 21
keypoints (DESIGN.md). Prints the wrist position and index-finger angles per
frame; a real application would drive a robot hand or an avatar here. A left
hand (init.json's "handedness": "left") is tracked as the right hand of the
flipped frames and its state mirrored back (handtrack.mirror), as
``handtrack track`` does.
--smooth reports each frame one frame late, averaged with its neighbours
(handtrack.smoothing.OutputSmoother, what ``"smooth_output": true`` does in
``handtrack track``).
"""

import argparse

import handtrack as ht
import numpy as np
from handtrack import mirror
from handtrack.config import TrackerConfig
from handtrack.frames import FrameSource
from handtrack.io import read_init
from handtrack.pipeline import initial_fit, load_feasible_space
from handtrack.smoothing import OutputSmoother
from handtrack.tracker import Tracker


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("input")
    ap.add_argument("camera")
    ap.add_argument("init")
    ap.add_argument("--frames", type=int, default=None)
    ap.add_argument("--smooth", action="store_true")
    args = ap.parse_args()

    camera = ht.Camera.from_json(args.camera)
    init = read_init(args.init)
    left = init["handedness"] == "left"
    if left:  # the tracker sees a right hand: the flipped frames, by the mirrored camera
        init, camera = mirror.mirror_init(init, camera), mirror.mirror_camera(camera)
    fit = initial_fit(init, camera)  # model shape + frame-0 state
    config = TrackerConfig(max_alternations=1)  # lighter than the paper's default
    tracker = Tracker(fit.model, camera, config, load_feasible_space(config), seed=0)
    index_flex = [ht.DOF_NAMES.index(n) for n in ("index_mcp_flex", "index_pip_flex")]
    smoother = OutputSmoother() if args.smooth else None

    def report(i, state, est):
        state = mirror.mirror_state(state) if left else state  # the left hand's own
        wrist = state[3:6]
        angles = np.degrees(state[index_flex])
        print(
            f"frame {i:4d}  wrist {np.round(wrist, 1)} mm  index MCP/PIP "
            f"{angles[0]:5.1f} {angles[1]:5.1f} deg  quality {est.quality:.2f}"
            f"{'  LOST' if est.lost else ''}{'  (smoothed)' if smoother else ''}"
        )

    with FrameSource(args.input) as frames:
        for i, frame in frames:
            if args.frames is not None and i >= args.frames:
                break
            frame = mirror.mirror_frame(frame) if left else frame
            if i == 0:
                tracker.initialise(frame, fit.state)
            est = tracker.step(frame)
            if smoother is None:
                report(i, est.state, est)
            else:  # frame i - 1 comes out now, averaged with frames i - 2 and i
                for (j, e), state in smoother.push((i, est), est.state):
                    report(j, state, e)
    for (j, e), state in smoother.flush() if smoother else []:
        report(j, state, e)  # the last frame


if __name__ == "__main__":
    main()
