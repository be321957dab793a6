#!/usr/bin/env python3
"""Frames per second per core of each detector on 752 x 480 frames; prints a table, writes CSV.

    .venv/bin/python scripts/bench_detection.py [--frames 400] [--csv bench_detection.csv]

OpenCV runs on one thread (cv2.setNumThreads(1)) so the numbers are per core. The frames are
synthetic (sim/render/spots.py): eight saturated dots on a dark textured floor (indoors, the paper's
case) and the same dots on a bright floor (outdoors) where the threshold binary image fills
with texture blobs. The paper's path (cv2.findContours + cv2.moments) and the
connected-components path (cv2.connectedComponentsWithStats) of the threshold method run in the
same process on the same frames. The paper ran its detector at 16 frames/s on the on-board
computer next to the flight controller.
"""
from __future__ import annotations

import argparse
import csv
import platform
import sys
import time
from pathlib import Path

import cv2
import numpy as np


from laserbench.algorithms.detection import default_params, detect  # noqa: E402
from laserbench.sim.render.spots import make_frame, random_centres  # noqa: E402

CASES = {
    # name: make_frame keyword arguments
    "indoor": dict(peak_dn=400.0, background_dn=25.0, contrast=0.3),
    "bright floor": dict(peak_dn=120.0, background_dn=150.0, contrast=0.3),
}

VARIANTS = [
    ("threshold (paper: findContours)", "threshold", {"path": "contours"}),
    ("threshold (connectedComponents)", "threshold", {"path": "components"}),
    ("weighted", "weighted", {}),
    ("adaptive", "adaptive", {}),
    ("difference", "difference", {}),
]


def bench(frames, method, params, repeat: int) -> tuple[float, float]:
    """Frames/s (best of ``repeat`` passes over ``frames``) and mean dots per frame."""
    best = np.inf
    n = 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        n = 0
        for f in frames:
            n += detect(f.on, method=method, image_off=f.off, params=params).n
        best = min(best, time.perf_counter() - t0)
    return len(frames) / best, n / len(frames)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=200, help="distinct frames per case")
    ap.add_argument("--repeat", type=int, default=3, help="passes; the best is reported")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--csv", default=None, help="also write the table here")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    rng = np.random.default_rng(args.seed)
    rows = []
    for case, kw in CASES.items():
        frames = [make_frame(rng, random_centres(rng, 8), **kw) for _ in range(args.frames)]
        for label, method, over in VARIANTS:
            params = default_params(method, **over)
            fps, dots = bench(frames, method, params, args.repeat)
            rows.append({"case": case, "detector": label, "frames_per_s": round(fps, 1),
                         "ms_per_frame": round(1e3 / fps, 3), "dots_per_frame": round(dots, 2)})
    print(f"# {platform.processor() or platform.machine()}, OpenCV {cv2.__version__}, "
          f"1 thread, 752 x 480, {args.frames} frames, best of {args.repeat}")
    print(f"| {'case':<12} | {'detector':<32} | {'frames/s':>9} | {'ms/frame':>8} | {'dots/frame':>10} |")
    print(f"|{'-' * 14}|{'-' * 34}|{'-' * 11}|{'-' * 10}|{'-' * 12}|")
    for r in rows:
        print(f"| {r['case']:<12} | {r['detector']:<32} | {r['frames_per_s']:>9.0f} | "
              f"{r['ms_per_frame']:>8.3f} | {r['dots_per_frame']:>10.2f} |")
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
