"""Benchmark of ``laserbench render``'s renderer: frames per second and the centroid noise the
render quality leaves, for the default quality and baselines, in one run.

Usage::

    .venv/bin/python scripts/bench_render.py [--frames 20] [--repeats 8] [--csv out.csv]

Configurations (all 752 x 480, default scene indoors at h = 1 m, 20 deg board):
- ``full-frame lasers``: the laser light rendered over the whole frame at the ambient spp
  (the baseline: what a single render of every light gives);
- ``crop lasers (default)``: lasers only in crops around the ray-cast dots (16 spp there),
  ambient 4 spp;
- ``crop lasers, ambient 1 spp``: the fast setting toward 32 frames/s.

Frames/s counts one full exposure (render + sensor + truth + PNG encoding), measured over
``--frames`` consecutive hover frames after one warm-up frame, the configurations interleaved
frame by frame so that they share the machine's (fluctuating) load; ``cpu s/fr`` is the
process CPU time per frame (all render threads), which on an idle 2-core machine bounds the
wall time per frame from below by about cpu/2. Centroid noise: the same pose
is rendered ``--repeats`` times with different sampler seeds and no sensor noise; the std of
each dot's intensity-weighted centroid of the laser pass over those seeds is the noise the
render leaves (averaged over dots), and the mean offset from the ray-cast truth its bias.
"""
from __future__ import annotations

import argparse
import csv
import os
import sys
import time
from dataclasses import replace

import numpy as np


from laserbench.sim.render import backend as R  # noqa: E402
from laserbench.sim.scene.pose import hover_poses  # noqa: E402
from laserbench.sim.scene.description import Scene, with_overrides  # noqa: E402
from laserbench.sim.sensor import Readout  # noqa: E402


def centroid(img, uv, half=7):
    u0, v0 = int(round(uv[0])), int(round(uv[1]))
    win = img[v0 - half:v0 + half + 1, u0 - half:u0 + half + 1].astype(float)
    vv, uu = np.mgrid[v0 - half:v0 + half + 1, u0 - half:u0 + half + 1]
    return np.array([np.sum(win * uu), np.sum(win * vv)]) / np.sum(win)


class Config:
    """One renderer set-up being timed; frames of all configs are interleaved so that every
    config sees the same (shared, fluctuating) machine load."""

    def __init__(self, name, scene, frames):
        self.name, self.scene = name, scene
        self.fr = R.FrameRenderer(scene)
        self.poses = hover_poses(scene, frames + 1, np.random.default_rng(0))
        self.readout = Readout.for_scene(scene)
        self.camera = self.readout.sequence()
        self.camera.auto.settle(self.readout.rate(self.fr.passes(self.poses[0], 0)))  # warm-up: compiles kernels
        self.wall = self.cpu = 0.0

    def frame(self, k):
        w0, c0 = time.perf_counter(), time.process_time()
        pose = self.poses[k]
        truth = self.fr.truth(pose)
        p = self.fr.passes(pose, k, True, truth)
        ex = self.camera.expose(self.readout.rate(p), np.random.default_rng(k))
        R._png_bytes(ex.dn)
        self.wall += time.perf_counter() - w0
        self.cpu += time.process_time() - c0

    def centroid_stats(self, repeats):
        pose = self.poses[1]
        truth = self.fr.truth(pose)
        vis = [d for d in truth.dots if d.visible]
        cents = np.array([[centroid(self.fr.passes(pose, 1000 + s, True, truth).laser, d.uv)
                           for d in vis] for s in range(repeats)])
        uv = np.array([d.uv for d in vis])
        noise = float(np.mean(np.linalg.norm(cents.std(axis=0, ddof=1), axis=1)))
        bias = float(np.mean(np.linalg.norm(cents.mean(axis=0) - uv, axis=1)))
        return noise, bias


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=8)
    ap.add_argument("--csv", default=None)
    args = ap.parse_args(argv)
    base = with_overrides(Scene(), inclination_deg=20.0)
    configs = [
        ("full-frame lasers", replace(base, render=replace(base.render, laser_mode="full"))),
        ("crop lasers (default)", base),
        ("crop lasers, ambient 1 spp", replace(base, render=replace(base.render, spp=1))),
    ]
    load0 = os.getloadavg()[0]
    runs = [Config(n, s, args.frames) for n, s in configs]
    for k in range(1, args.frames + 1):
        for c in runs:
            c.frame(k)
    rows = []
    for c in runs:
        noise, bias = c.centroid_stats(args.repeats)
        r = c.scene.render
        rows.append({"config": c.name, "spp": r.spp,
                     "laser_spp": r.laser_spp if r.laser_mode == "crop" else r.spp,
                     "fps": args.frames / c.wall, "cpu_s_per_frame": c.cpu / args.frames,
                     "centroid_noise_px": noise, "centroid_bias_px": bias, "variant": c.fr.variant})
    # the CLI's path: render_sequence overlaps the read-out and file writing with rendering
    import tempfile
    seq_rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for c, label in ((runs[1], "default"), (runs[2], "ambient 1 spp")):
            R.render_sequence(c.scene, 1, 0, os.path.join(tmp, "warm"), renderer=c.fr)
            w0, c0 = time.perf_counter(), time.process_time()
            R.render_sequence(c.scene, args.frames, 1, os.path.join(tmp, label), renderer=c.fr)
            seq_rows.append((c, label, args.frames / (time.perf_counter() - w0),
                             (time.process_time() - c0) / args.frames))
    print(f"load average (1 min) before / after: {load0:.2f} / {os.getloadavg()[0]:.2f} "
          f"on {os.cpu_count()} cores shared with other jobs")
    print(f"{'config':30s} {'spp':>4s} {'laser':>6s} {'frames/s':>9s} {'cpu s/fr':>9s} "
          f"{'noise px':>9s} {'bias px':>8s}")
    for r in rows:
        print(f"{r['config']:30s} {r['spp']:4d} {r['laser_spp']:6d} {r['fps']:9.2f} "
              f"{r['cpu_s_per_frame']:9.3f} {r['centroid_noise_px']:9.4f} {r['centroid_bias_px']:8.4f}")
    for c, label, fps, cpu in seq_rows:
        row = next(r for r in rows if r["config"] == c.name)
        print(f"{'render_sequence (' + label + ', writes PNGs; read-out overlapped)':60s} "
              f"{fps:9.2f} {cpu:9.3f}")
        rows.append({**row, "config": f"render_sequence {label}", "fps": fps,
                     "cpu_s_per_frame": cpu})
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)


if __name__ == "__main__":
    main()
