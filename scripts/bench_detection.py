#!/usr/bin/env python3
"""Frames per second per core of each detector on 752 x 480 frames; prints a table, writes CSV.

    .venv/bin/python scripts/bench_detection.py [--frames 200] [--csv scripts/bench_detection.csv]

OpenCV runs on one thread (cv2.setNumThreads(1)) so the numbers are per core. The frames are
synthetic (sim/render/spots.py): eight saturated dots on a dark textured floor (indoors, the paper's
case) and the same dots on a bright floor (outdoors) where the threshold binary image fills
with texture blobs. The paper's path (cv2.findContours + cv2.moments) and the
connected-components path (cv2.connectedComponentsWithStats) of the threshold method run in the
same process on the same frames. The paper ran its detector at 16 frames/s on the on-board
computer next to the flight controller.

Each row is timed beside its baseline in the same run: the pre-issue-15 detectors
(tests/_detection_reference.py, the old code kept unchanged) on the same frames, and for the
paper's method raw OpenCV alone (cv2.threshold + cv2.findContours + cv2.moments of each
contour, no per-dot statistics), with the issue-15 goal. The "same dots" column says whether
both paths found the same dots (centres within 1e-9 px) on every frame.
"""
from __future__ import annotations

import argparse
import csv
import os
import platform
import sys
import time
from pathlib import Path

import cv2
import numpy as np


ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

import _detection_reference as reference  # noqa: E402  (the old detectors, the baseline)
from laserbench.algorithms.detection import default_params, detect  # noqa: E402
from laserbench.sim.render.spots import make_frame, random_centres  # noqa: E402

CASES = {
    # name: make_frame keyword arguments
    "indoor": dict(peak_dn=400.0, background_dn=25.0, contrast=0.3),
    "bright floor": dict(peak_dn=120.0, background_dn=150.0, contrast=0.3),
}

VARIANTS = [
    # label, method, parameter overrides, issue-15 goal in frames/s (None: no goal)
    ("threshold (paper: findContours)", "threshold", {"path": "contours"}, 10_000),
    ("threshold (connectedComponents)", "threshold", {"path": "components"}, None),
    ("weighted", "weighted", {}, None),
    ("adaptive", "adaptive", {}, 2_000),
    ("difference", "difference", {}, 2_000),
]


def raw_opencv(frames, threshold: float, repeat: int) -> float:
    """Frames/s of cv2.threshold + cv2.findContours + cv2.moments per contour, nothing else."""
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for f in frames:
            _, b = cv2.threshold(f.on, threshold, 255, cv2.THRESH_BINARY)
            for c in cv2.findContours(b, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)[0]:
                cv2.moments(c)
        best = min(best, time.perf_counter() - t0)
    return len(frames) / best


def same_dots(frames, method, over) -> bool:
    """Both paths found the same dots (centres within 1e-9 px) on every frame."""
    for f in frames:
        a = detect(f.on, method=method, image_off=f.off, params=default_params(method, **over))
        b = reference.detect(f.on, method=method, image_off=f.off,
                             params=reference.default_params(method, **over))
        if a.n != b.n or not np.allclose(a.uv, b.uv, rtol=0, atol=1e-9):
            return False
    return True


def bench(detect_fn, frames, method, params, repeat: int) -> tuple[float, float]:
    """Frames/s (best of ``repeat`` passes over ``frames``) and mean dots per frame."""
    best = np.inf
    n = 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        n = 0
        for f in frames:
            n += detect_fn(f.on, method=method, image_off=f.off, params=params).n
        best = min(best, time.perf_counter() - t0)
    return len(frames) / best, n / len(frames)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=200, help="distinct frames per case")
    ap.add_argument("--repeat", type=int, default=3, help="passes; the best is reported")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--csv", default=str(Path(__file__).with_suffix(".csv")),
                    help="CSV to write (default: next to this script)")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    rng = np.random.default_rng(args.seed)
    rows = []
    for case, kw in CASES.items():
        frames = [make_frame(rng, random_centres(rng, 8), **kw) for _ in range(args.frames)]
        raw = raw_opencv(frames, default_params("threshold").threshold, args.repeat)
        for label, method, over, goal in VARIANTS:
            fps, dots = bench(detect, frames, method, default_params(method, **over), args.repeat)
            old, _ = bench(reference.detect, frames, method,
                           reference.default_params(method, **over), args.repeat)
            rows.append({"case": case, "detector": label, "frames_per_s": round(fps, 1),
                         "old_frames_per_s": round(old, 1), "speedup": round(fps / old, 2),
                         "raw_opencv_frames_per_s": round(raw, 1) if goal == 10_000 else "",
                         "goal_frames_per_s": goal or "", "ms_per_frame": round(1e3 / fps, 3),
                         "dots_per_frame": round(dots, 2),
                         "same_dots": same_dots(frames, method, over)})
    load = os.getloadavg()
    print(f"# {platform.processor() or platform.machine()}, OpenCV {cv2.__version__}, "
          f"1 thread, 752 x 480, {args.frames} frames, best of {args.repeat}; load average "
          f"{load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} cpu(s)")
    print(f"| {'case':<12} | {'detector':<32} | {'frames/s':>9} | {'old':>7} | {'x':>5} | "
          f"{'raw cv2':>7} | {'goal':>6} | {'ms/frame':>8} | {'dots/frame':>10} | same |")
    print(f"|{'-' * 14}|{'-' * 34}|{'-' * 11}|{'-' * 9}|{'-' * 7}|{'-' * 9}|{'-' * 8}|"
          f"{'-' * 10}|{'-' * 12}|------|")
    for r in rows:
        raw = f"{r['raw_opencv_frames_per_s']:.0f}" if r["raw_opencv_frames_per_s"] else "-"
        goal = f"{r['goal_frames_per_s']}" if r["goal_frames_per_s"] else "-"
        print(f"| {r['case']:<12} | {r['detector']:<32} | {r['frames_per_s']:>9.0f} | "
              f"{r['old_frames_per_s']:>7.0f} | {r['speedup']:>5.1f} | {raw:>7} | {goal:>6} | "
              f"{r['ms_per_frame']:>8.3f} | {r['dots_per_frame']:>10.2f} | "
              f"{'yes' if r['same_dots'] else 'NO':>4} |")
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        print(f"wrote {args.csv}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
