"""States per second for forward kinematics + projection + edge sampling (K ~ 200).

Usage: python bench/kinematics.py [--n 20000]
Runs on one core (OMP_NUM_THREADS=1 is set before the core is loaded) and
prints a table; the last line is one JSON object of named figures. Times are
the process's CPU time (time.process_time): on a shared machine wall time
measures the other users' load, CPU time much less so.
"""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

import handtrack as ht  # noqa: E402
import numpy as np  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402


def random_states(rng, n):
    x = np.zeros((n, 26))
    x[:, 6:] = rng.uniform(ht.DOF_LOWER[6:], ht.DOF_UPPER[6:], size=(n, 20)) * 0.5
    x[:, 0:3] = Rotation.random(n, random_state=1).as_rotvec()
    x[:, 3:6] = [0, 0, 450]
    return x


def best_of(fn, repeats=3):
    times = []
    for _ in range(repeats):
        t = time.process_time()
        fn()
        times.append(time.process_time() - t)
    return min(times)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=20000)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    states = random_states(rng, args.n)
    model = ht.HandModel()
    cam = ht.Camera(320, 240, 300, 300, 159.5, 119.5)
    proj = ht.Projector(model, cam)
    K = proj.config.num_samples

    t_fk = best_of(lambda: model.keypoints_flat(states))
    t_proj = best_of(lambda: proj.edge_samples(states))
    fig = {
        "fk_states_per_s_1core": args.n / t_fk,
        "fk_projection_edge_samples_states_per_s_1core": args.n / t_proj,
        "us_per_state_fk_projection_edge_samples": 1e6 * t_proj / args.n,
        "K": K,
        "circle_points": proj.config.circle_points,
        "image": "320x240",
    }
    print(f"forward kinematics only          : {fig['fk_states_per_s_1core']:12.0f} states/s")
    print(
        f"FK + projection + {K} edge samples: "
        f"{fig['fk_projection_edge_samples_states_per_s_1core']:12.0f} states/s "
        f"({fig['us_per_state_fk_projection_edge_samples']:.2f} us/state, includes output copy)"
    )
    print(json.dumps(fig))


if __name__ == "__main__":
    main()
