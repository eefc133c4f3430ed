"""Build the feasible finger space Psi from your own glove recording.

    python examples/build_feasible_space.py recording.csv psi.flann

recording.csv: one row per sample, a header naming the 20 finger DOFs
(handtrack.DOF_NAMES[6:]), radians; or an (N, 20) .npy. Duplicates and rows
outside the joint limits are dropped (and counted); the kd-tree index is
saved so trackers can load it without rebuilding.
"""

import argparse

import handtrack as ht
import numpy as np
from handtrack.glove import clean_samples, load_angles


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("recording")
    ap.add_argument("out")
    args = ap.parse_args()
    theta = load_angles(args.recording)
    theta, report = clean_samples(theta, source=args.recording)
    print(report)
    space = ht.FeasibleSpace(theta)  # single exact kd-tree (FLANN), repeatable
    space.save(args.out)
    # [theta]+ of a slightly perturbed sample is (usually) the sample itself.
    probe = theta[: min(5, len(theta))] + 1e-4
    print("nearest of 5 probes:", space.nearest(probe), "size", space.size)
    loaded = ht.FeasibleSpace.load(args.out)
    assert np.array_equal(loaded.nearest(probe), space.nearest(probe))
    print(f"saved {args.out}")


if __name__ == "__main__":
    main()
