"""Full likelihood evaluations per second: FK + projection + Sec. 5 terms (Eq. 5).

Scene: a frame rendered from the model (shaded hand on clutter, sensor
noise, skin colour learned from the true silhouette); states: the true state
perturbed as a tracker's simplex vertices are (rotation 3 deg, translation
5 mm, finger angles 9 deg, per DOF, Gaussian). Times
HandEvaluator.log_likelihood on one core and on all cores, at 320x240 and
640x480, for K = 100, 200, 400 edge samples, search half-window W.

In the same run, a straightforward reference: the same C++ projection
(outlines, edge samples), then full-frame rasterisation (cv2.fillConvexPoly per solid),
cv2.bitwise_xor and cv2.countNonZero for the silhouette term, and the
per-sample normal search in numpy for the edge term. Then what reusing the
palm saves (ProjectionConfig.reuse_solids) on a finger search's states, whose
global pose is held, and on states whose global pose moves. The last line
printed is one JSON object of named figures.

    python bench/likelihood.py [--states 2000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time

import cv2
import handtrack as ht
import numpy as np
from handtrack import _core, render, synth


def make_scene(size, K, seed=0, frame=40):
    model = ht.HandModel(ht.HandShape(synth.HAND_LENGTH_MM))
    cam = synth.make_camera(size)
    rng = np.random.default_rng(seed)
    states = synth.sequence_states("paper", 150, rng, synth.FingerSource(), model)
    x = states[frame]
    pc = ht.ProjectionConfig()
    pc.num_samples = K
    proj = ht.Projector(model, cam, pc)
    img, r = render.render_frame(proj, x, render.make_background(*size, rng), rng)
    skin = ht.SkinModel()
    skin.learn(img, r.mask.astype(np.uint8))
    obs = ht.Observation.from_frame(img, skin=skin)
    return proj, obs, x


def perturbed(x, n, rng):
    s = np.tile(x, (n, 1))
    s[:, 0:3] += rng.normal(0, math.radians(3), (n, 3))
    s[:, 3:6] += rng.normal(0, 5, (n, 3))
    s[:, 6:] += rng.normal(0, math.radians(9), (n, 20))
    return np.clip(s, ht.DOF_LOWER, ht.DOF_UPPER)


def held_global(x, n, rng):
    """n states as a finger search evaluates them: x's global pose, its finger angles
    perturbed by 9 deg per DOF (Gaussian)."""
    s = np.tile(x, (n, 1))
    s[:, 6:] += rng.normal(0, math.radians(9), (n, 20))
    return np.clip(s, ht.DOF_LOWER, ht.DOF_UPPER)


RIM = np.ones((3, 3), np.uint8)  # the pixels next to the silhouette's boundary


def best_time(fn, repeats):
    best = math.inf
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


class Reference:
    """Sec. 5 written plainly: OpenCV rasterisation + XOR, numpy normal search."""

    def __init__(self, proj, obs, cfg):
        self.proj, self.cfg = proj, cfg
        self.edges = obs.edges
        self.fg = obs.foreground.astype(np.uint8)
        self.fg_count = int(np.count_nonzero(self.fg))
        self.steps = np.arange(-cfg.search_px, cfg.search_px + 1, dtype=np.float64)
        c = 1.0 / (math.sqrt(2 * math.pi) * cfg.sigma_e_px * cfg.q * cfg.lambda_per_px)
        self.weights = c * np.exp(-(self.steps**2) / (2 * cfg.sigma_e_px**2))

    def log_likelihood(self, x):
        edge, xor = self.terms(x)
        a = xor / max(self.fg_count, self.cfg.silhouette_min_area_px)
        return edge - 0.5 * (a / self.cfg.sigma_s) ** 2

    def silhouette(self, x):
        mask = np.zeros_like(self.fg)
        # One call per solid: the silhouette is the union of the outlines, and a
        # single fillPoly of all of them fills by the even-odd rule, leaving
        # every overlap (a finger over the palm) empty.
        for p in self.proj.outlines(x):
            if len(p) >= 3:
                cv2.fillConvexPoly(mask, np.round(p * 16).astype(np.int32), 1, shift=4)
        return mask

    def terms(self, x):
        xor = cv2.countNonZero(cv2.bitwise_xor(self.silhouette(x), self.fg))
        s = self.proj.edge_samples(x)
        vis = s["visible"][0]
        p, n = s["points_px"][0][vis], s["normals"][0][vis]
        ix = np.floor(p[:, :1] + self.steps * n[:, :1] + 0.5).astype(int)
        iy = np.floor(p[:, 1:] + self.steps * n[:, 1:] + 0.5).astype(int)
        h, w = self.edges.shape
        inside = (ix >= 0) & (iy >= 0) & (ix < w) & (iy < h)
        hit = inside & (self.edges[np.where(inside, iy, 0), np.where(inside, ix, 0)] != 0)
        edge = np.log1p((hit * self.weights).sum(axis=1)).sum()
        return edge, xor


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=2000)
    parser.add_argument("--reference-states", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    cores = os.cpu_count() or 1
    cfg = ht.LikelihoodConfig()
    W = cfg.search_px
    print(f"machine: {platform.processor() or platform.machine()}, {cores} cores")
    print(f"search window W = {W} (2W+1 = {2 * W + 1} pixels per sample), {args.states} states")
    print(
        f"{'size':>8} {'K':>4} {'us/eval 1 core':>15} {'evals/s 1 core':>15} "
        f"{'evals/s all':>12} {'ref us/eval':>12} {'speedup':>8}"
    )
    figures = {"search_px": W, "cores": cores}
    rng = np.random.default_rng(1)
    for size, K in (((320, 240), 100), ((320, 240), 200), ((320, 240), 400), ((640, 480), 200)):
        proj, obs, x = make_scene(size, K)
        if (size, K) == ((320, 240), 200):
            scene = proj, obs, x  # the scene of the rows below
        ev = _core.HandEvaluator(proj, cfg)
        states = perturbed(x, args.states, rng)

        def run(threads, ev=ev, obs=obs, states=states):
            return ev.log_likelihood(obs, states, num_threads=threads)

        t1 = best_time(lambda: run(1), args.repeats)
        tn = best_time(lambda: run(0), args.repeats)
        ref = Reference(proj, obs, cfg)
        sub = states[: args.reference_states]
        # The reference must compute the same thing, else the ratio means
        # nothing: the edge term to rounding; the XOR up to OpenCV's fill rule,
        # which also fills pixels the boundary crosses (ours: pixel centres
        # inside), so at most the outlines' rim pixels differ.
        for s in sub[:5]:
            p = ev.parts(obs, s)
            edge, xor = ref.terms(s)
            assert abs(edge - p.edge_log) < 1e-6 * max(1.0, abs(edge)), (edge, p.edge_log)
            rim = cv2.countNonZero(cv2.morphologyEx(ref.silhouette(s), cv2.MORPH_GRADIENT, RIM))
            assert abs(xor - p.xor_px) <= rim, (xor, p.xor_px, rim)
        tr = best_time(lambda sub=sub, ref=ref: [ref.log_likelihood(s) for s in sub], 1)
        us1, usr = t1 / len(states) * 1e6, tr / len(sub) * 1e6
        tag = f"{size[0]}x{size[1]}" + ("" if K == 200 else f"_K{K}")
        figures[f"us_per_eval_1core_{tag}"] = round(us1, 2)
        figures[f"evals_per_s_1core_{tag}"] = round(len(states) / t1)
        figures[f"evals_per_s_{cores}cores_{tag}"] = round(len(states) / tn)
        figures[f"reference_us_per_eval_{tag}"] = round(usr, 1)
        figures[f"speedup_vs_reference_{tag}"] = round(usr / us1, 1)
        print(
            f"{size[0]}x{size[1]:<4} {K:>4} {us1:>15.2f} {len(states) / t1:>15.0f} "
            f"{len(states) / tn:>12.0f} {usr:>12.1f} {usr / us1:>7.1f}x"
        )
    palm_reuse(args, figures, rng, scene)
    edge_table_rows(args, figures, rng, scene)
    shipped_search_models(args, figures, rng, scene)
    print(json.dumps(figures))


def shipped_search_models(args, figures, rng, scene) -> None:
    """One evaluation as each configs/*.json's search runs it: its edge samples, cap
    polygons, XOR row step and likelihood (gating, edge inset), on the same scene
    (320x240), one core; the global pose perturbed and held (a finger search's)."""
    from handtrack.config import CONFIG_DIR, TrackerConfig

    configs = sorted(CONFIG_DIR.glob("*.json"))
    proj, obs, x = scene
    mixed = perturbed(x, args.states, rng)
    held = held_global(x, args.states, rng)
    print("the search's evaluation in each shipped configuration (320x240, 1 core):")
    print(
        f"{'config':>16} {'K':>4} {'caps':>5} {'rows':>5} {'inset':>6} {'gating':>7} "
        f"{'mixed us':>9} {'held us':>8}"
    )
    for path in configs:
        cfg = TrackerConfig.from_file(path)
        pc, lc = cfg.projection_config(), cfg.likelihood_config()
        ev = _core.HandEvaluator(ht.Projector(proj.model, proj.camera, pc), lc)
        us = {}
        for name, states in (("mixed", mixed), ("held", held)):
            t = best_time(lambda ev=ev, s=states: ev.log_likelihood(obs, s, num_threads=1), 3)
            us[name] = t / len(states) * 1e6
            figures[f"us_per_eval_1core_320x240_{path.stem}_{name}"] = round(us[name], 2)
        print(
            f"{path.stem:>16} {pc.num_samples:>4} {pc.circle_points:>5} "
            f"{pc.silhouette_row_step:>5} {lc.edge_inset_px:>6} {lc.orientation_gating!s:>7} "
            f"{us['mixed']:>9.2f} {us['held']:>8.2f}"
        )


def interleaved_us(evaluators, obs, states, rounds):
    """CPU microseconds per evaluation of each evaluator, asked in turn for `rounds`
    rounds (the order alternating), the median over rounds; and the median of the
    per-round ratios first / each (the box is shared, so ratios within a round)."""
    times = [[] for _ in evaluators]
    for r in range(rounds):
        order = range(len(evaluators)) if r % 2 else reversed(range(len(evaluators)))
        for i in order:
            t0 = time.process_time()
            evaluators[i].log_likelihood(obs, states, num_threads=1)
            times[i].append(time.process_time() - t0)
    us = [float(np.median(t)) / len(states) * 1e6 for t in times]
    ratios = [float(np.median(np.array(times[0]) / np.array(t))) for t in times]
    return us, ratios


def edge_table_rows(args, figures, rng, scene) -> None:
    """The edge term from the per-frame table (LikelihoodConfig.edge_table_directions =
    16) against the per-sample search, on the K = 200 scene at 320x240, one core:
    ungated (the defaults of the table above) and gated (the tracker's). The table is
    a discretisation of the same term, so values agree closely, not exactly; its
    build, once per frame, is timed on its own."""
    proj, obs, x = scene
    states = perturbed(x, args.states, rng)
    ref_us = figures.get("reference_us_per_eval_320x240")
    for gated in (False, True):
        search = ht.LikelihoodConfig(orientation_gating=gated)
        table = ht.LikelihoodConfig(orientation_gating=gated, edge_table_directions=16)
        evs = [_core.HandEvaluator(proj, c) for c in (search, table)]
        a, b = (ev.log_likelihood(obs, states, num_threads=1) for ev in evs)
        # The same term on a grid: the ranking of the states must survive.
        assert np.corrcoef(a, b)[0, 1] > 0.95, np.corrcoef(a, b)
        (us_search, us_table), (_, ratio) = interleaved_us(evs, obs, states, 6 * args.repeats)
        builds = []
        for _ in range(10):
            t0 = time.process_time()
            _core.EdgeTable(obs, table)
            builds.append(time.process_time() - t0)
        build_ms = float(np.median(builds)) * 1e3
        tag = "_gated" if gated else ""
        figures[f"us_per_eval_1core_320x240_edge_table{tag}"] = round(us_table, 2)
        figures[f"us_per_eval_1core_320x240_search{tag}"] = round(us_search, 2)
        figures[f"edge_table_speedup_320x240{tag}"] = round(ratio, 3)
        figures[f"edge_table_build_ms_320x240{tag}"] = round(build_ms, 2)
        line = (
            f"edge table (D = 16, {'gated' if gated else 'ungated'}): {us_search:.2f} -> "
            f"{us_table:.2f} us/eval, {ratio:.3f}x; build {build_ms:.2f} ms per frame; "
            f"log p vs the search: r = {np.corrcoef(a, b)[0, 1]:.4f}, "
            f"mean |diff| {np.abs(a - b).mean():.2f}"
        )
        if ref_us and not gated:
            figures["speedup_vs_reference_320x240_edge_table"] = round(ref_us / us_table, 1)
            line += f"; {ref_us / us_table:.1f}x the reference"
        print(line)


def palm_reuse(args, figures, rng, scene) -> None:
    """What reusing the palm (ProjectionConfig.reuse_solids) saves where a finger search
    evaluates: the global pose held, the fingers perturbed. Same scene (320x240, K =
    200); the two evaluators give identical values. One core, CPU time of the two
    asked in turn, median of the per-round ratios (the box is shared)."""
    proj, obs, x = scene
    cfg = ht.LikelihoodConfig()
    off_cfg = ht.ProjectionConfig()
    off_cfg.reuse_solids = False
    on = _core.HandEvaluator(proj, cfg)
    off = _core.HandEvaluator(ht.Projector(proj.model, proj.camera, off_cfg), cfg)
    held = held_global(x, args.states, rng)
    mixed = perturbed(x, args.states, rng)
    for name, states in (("fingers", held), ("mixed", mixed)):
        assert np.array_equal(
            on.log_likelihood(obs, states, num_threads=1),
            off.log_likelihood(obs, states, num_threads=1),
        )
        (us_off, us_on), (_, ratio) = interleaved_us([off, on], obs, states, 10 * args.repeats)
        figures[f"us_per_eval_1core_320x240_{name}_palm_reused"] = round(us_on, 2)
        figures[f"us_per_eval_1core_320x240_{name}_palm_recomputed"] = round(us_off, 2)
        figures[f"palm_reuse_speedup_320x240_{name}"] = round(ratio, 3)
        print(
            f"palm reuse, {name} states (global pose {'held' if name == 'fingers' else 'moved'}): "
            f"{us_off:.2f} -> {us_on:.2f} us/eval on one core, {ratio:.3f}x"
        )


if __name__ == "__main__":
    main()
