"""Turn a result.json from `handtrack track` into a BVH file for animation tools.

    python examples/export_bvh.py result.json out.bvh [--fps 30]

The hand shape is re-fitted from the first frame's keypoints, so the BVH's
bone offsets match the tracked hand.
"""

import argparse

import handtrack as ht
import numpy as np
from handtrack.bvh import write_bvh
from handtrack.results import read_result, result_arrays


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("result")
    ap.add_argument("out")
    ap.add_argument("--fps", type=float, default=None)
    args = ap.parse_args()
    doc = read_result(args.result)
    arrays = result_arrays(doc)
    states = arrays["state"]
    keep = np.all(np.isfinite(states), axis=1)
    if not keep.any():
        raise SystemExit(f"{args.result}: no frame has a state")
    fit = ht.fit_to_keypoints(arrays["keypoints_3d_mm"][np.argmax(keep)])
    fps = args.fps or doc.get("fps") or 30.0
    write_bvh(args.out, fit.model, states[keep], 1.0 / fps)
    print(f"wrote {args.out}: {keep.sum()} frames at {fps:g} fps")


if __name__ == "__main__":
    main()
