#!/usr/bin/env python3
"""Frames per second per core of each detector on 752 x 480 frames; prints a table, writes CSV.

    .venv/bin/python scripts/bench_detection.py [--frames 40] [--repeat 7] [--csv PATH] [--breakdown]

OpenCV runs on one thread (cv2.setNumThreads(1)) so the numbers are per core. The frames are
synthetic (sim/render_plan/spots.py): eight saturated dots on a dark textured floor (indoors, the
paper's case) and the same dots on a bright floor (outdoors) where the threshold binary image
fills with texture blobs; the difference detector's off frame is moved by a random sub-pixel
shift of up to 6 px (hover motion between the exposures). The paper ran its detector at 16
frames/s on the on-board computer next to the flight controller.

Each row is timed beside its raw OpenCV baseline in the same run, on the same frames, best of
``--repeat`` passes, the passes of new and raw alternating:

* old: the older detectors' frames/s on these frames (the default seed), recorded by
  scripts/make_golden.py at the commit and on the machine named in tests/data/golden/bench.json
  (compare it with today's only on that machine);
* raw cv2: the OpenCV calls of the method on the whole frame and nothing else (no Python per
  blob, no statistics): for the paper's method cv2.threshold + cv2.findContours + cv2.moments
  of each contour (the goals' "raw OpenCV"); for the others the background (cv2.resize /
  cv2.medianBlur / cv2.resize), the registration (cv2.phaseCorrelate at half resolution,
  cv2.warpAffine, cv2.dilate), cv2.subtract, the seed/hysteresis masks and
  cv2.connectedComponentsWithStats;
* goal: the speed target (threshold >= 10,000, adaptive and difference >= 2,000 frames/s).

"agree" compares the new detections with the older detectors' recorded ones frame by frame:
"same" when the centres matched within 1e-9 px and the areas exactly; otherwise the largest centre difference of the dots both found
within 1 px and the total difference in dot count (only the difference detector's registration
changed method: coarse-to-fine Lucas-Kanade, and the off frame shifted by a compiled bilinear
resampling at 1/32 px steps, within 1 DN of cv2.warpAffine given the same steps;
tests/test_detection_fast.py).
"""
from __future__ import annotations

import argparse
import csv
import hashlib
import json
import os
import platform
import sys
import time
from pathlib import Path

import cv2
import numpy as np


# these time the compiled loops in their steady state (a first run's tiers: cold_start.py)
os.environ.setdefault("LASERBENCH_KERNELS", "compiled")
from laserbench.algorithms.perception.detection import default_params, detect
from laserbench.sim.render_plan.spots import SpotFrame, make_frame, random_centres

ROOT = Path(__file__).resolve().parent.parent
GOLDEN = ROOT / "tests" / "data" / "golden"

CASES = {
    # name: make_frame keyword arguments
    "indoor": dict(peak_dn=400.0, background_dn=25.0, contrast=0.3),
    "bright floor": dict(peak_dn=120.0, background_dn=150.0, contrast=0.3),
}

MAX_SHIFT_PX = 6.0  # motion of the scene between the on and off exposures


def _background(im):
    small = cv2.resize(im, (im.shape[1] // 8, im.shape[0] // 8), interpolation=cv2.INTER_AREA)
    return cv2.resize(cv2.medianBlur(small, 5), (im.shape[1], im.shape[0]),
                      interpolation=cv2.INTER_LINEAR)


def _components(mask):
    return cv2.connectedComponentsWithStats(mask, connectivity=8, ltype=cv2.CV_16U)


def raw_threshold(f):
    _, b = cv2.threshold(f.on, 200, 255, cv2.THRESH_BINARY)
    for c in cv2.findContours(b, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)[0]:
        cv2.moments(c)


def raw_components(f):
    _components(cv2.threshold(f.on, 200, 255, cv2.THRESH_BINARY)[1])


def raw_weighted(f):
    s = cv2.subtract(f.on, _background(f.on), dtype=cv2.CV_16S)
    cv2.threshold(f.on, 200, 255, cv2.THRESH_BINARY)
    _components(cv2.compare(s, 18, cv2.CMP_GT))


def raw_adaptive(f):
    s = cv2.subtract(f.on, _background(f.on), dtype=cv2.CV_16S)
    cv2.compare(s, 30, cv2.CMP_GT)
    _components(cv2.compare(s, 15, cv2.CMP_GT))


def raw_difference(f):
    half = [cv2.resize(x, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA).astype(np.float32)
            for x in (f.off, f.on)]
    (du, dv), _ = cv2.phaseCorrelate(half[0], half[1])
    off = cv2.warpAffine(f.off, np.float32([[1, 0, 2 * du], [0, 1, 2 * dv]]),
                         (f.off.shape[1], f.off.shape[0]), flags=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REPLICATE)
    d = cv2.subtract(f.on, cv2.dilate(off, np.ones((3, 3), np.uint8)), dtype=cv2.CV_16S)
    cv2.compare(d, 30, cv2.CMP_GT)
    _components(cv2.compare(d, 15, cv2.CMP_GT))


VARIANTS = [
    # label, method, parameter overrides, raw OpenCV baseline, issue-15 goal (frames/s)
    ("threshold (paper: findContours)", "threshold", {"path": "contours"}, raw_threshold, 10_000),
    ("threshold (connectedComponents)", "threshold", {"path": "components"}, raw_components,
     None),
    ("weighted", "weighted", {}, raw_weighted, None),
    ("adaptive", "adaptive", {}, raw_adaptive, 2_000),
    ("difference", "difference", {}, raw_difference, 2_000),
]


def _sha(a) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()


def agreement(frames, method, over, old, key) -> str:
    """"same" when the new detections and the older detectors' recorded ones (``old``, arrays
    under ``key``/frame/uv and /area) agree (centres within 1e-9 px, areas exactly), else the
    largest centre difference (px) of the dots both found within 1 px and the total dot-count
    difference."""
    worst, dn, same = 0.0, 0, True
    for k, f in enumerate(frames):
        a = detect(f.on, method=method, image_off=f.off, params=default_params(method, **over))
        b_uv, b_area = old[f"{key}/{k}/uv"], old[f"{key}/{k}/area"]
        dn += a.n - len(b_uv)
        if a.n != len(b_uv) or not np.allclose(a.uv, b_uv, rtol=0, atol=1e-9) or \
                not np.array_equal(a.area, b_area):
            same = False
        if a.n and len(b_uv):
            dist = np.linalg.norm(a.uv[:, None] - b_uv[None], axis=2).min(axis=1)
            if (dist < 1.0).any():
                worst = max(worst, float(dist[dist < 1.0].max()))
    return "same" if same else f"{worst:.3f} px, {dn:+d} dots"


def timed(fns, frames, repeat: int) -> list[float]:
    """Frames/s of each ``fn(frame)``, best of ``repeat`` passes over ``frames``; the passes of
    the functions alternate, so that a change of the machine's load reaches all of them."""
    best = [np.inf] * len(fns)
    for _ in range(repeat):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            for f in frames:
                fn(f)
            best[i] = min(best[i], time.perf_counter() - t0)
    return [len(frames) / b for b in best]


def breakdown(frames, repeat: int) -> list[tuple[str, str, float]]:
    """Per-stage time (us, best over frames and passes) of the detectors at their defaults:
    what is left of them, stage by stage (the stages' inputs prepared beforehand)."""
    from laserbench.algorithms.perception import _detect_kernels as K
    from laserbench.algorithms.perception import detection as det

    pt, pa, pd = (det.default_params(m) for m in ("threshold", "adaptive", "difference"))

    def best(fn, args):
        t = np.inf
        for _ in range(repeat):
            for a in args:
                t0 = time.perf_counter()
                fn(a)
                t = min(t, time.perf_counter() - t0)
        return 1e6 * t

    on = [f.on for f in frames]
    H, W = on[0].shape
    idx = range(len(on))
    flags = [K.tile_flags(im, 200.0, 200.0) for im in on]
    boxes = [K.tile_windows(fl, det._TILE, H, W, det._MAX_CONTOUR_WINDOWS, det._CONTOUR_SHARE)[0]
             for fl in flags]
    bgs = [det._Background(im, pa.cell, pa.window) for im in on]
    hist = [b.hist for b in bgs]
    noise = det._robust_sigma_of_counts(det._SIGNAL_VALUES, hist[0])
    T = max(pa.k_sigma * noise, pa.min_threshold)
    low = det._hysteresis_level(T, noise, pa.grow)
    shifts = [det._register_shift(f.off, f.on) or (0.0, 0.0) for f in frames]
    aligned = [det._shift_frame(f.off, *d) for f, d in zip(frames, shifts)]
    dil = [np.empty_like(a) for a in aligned]
    for a, o, d in zip(aligned, on, dil):
        K.difference_stats(o, a, 0.0, 0.0, False, pd.dilate_off, 8, d)
    quarter = [(det._area_level(f.off, 2), det._area_level(f.on, 2)) for f in frames]
    eighth = [(K.halved_mean_free(a), K.halved_mean_free(b)) for a, b in quarter]
    return [
        ("threshold", "total", best(lambda im: det.detect(im, params=pt), on)),
        ("threshold", "tile flags (one pass over the frame)",
         best(lambda im: K.tile_flags(im, 200.0, 200.0), on)),
        ("threshold", "windows (tile groups, merged boxes)",
         best(lambda i: K.tile_windows(flags[i], det._TILE, H, W, det._MAX_CONTOUR_WINDOWS,
                                       det._CONTOUR_SHARE), idx)),
        ("threshold", "contour step (flags, windows, mosaic, findContours, sums)",
         best(lambda i: det._threshold_contours(on[i], 200.0), idx)),
        ("adaptive", "total", best(lambda im: det.detect(im, method="adaptive", params=pa), on)),
        ("adaptive", "cell means + median (1/8 frame)",
         best(lambda im: det._background_cells(im, pa.cell, pa.window), on)),
        ("adaptive", "background pass (B, band maxima, histogram)",
         best(lambda im: det._Background(im, pa.cell, pa.window), on)),
        ("adaptive", "robust noise (from the histogram)",
         best(lambda i: det._robust_sigma_of_counts(det._SIGNAL_VALUES, hist[i]), idx)),
        ("adaptive", "windows + signal in them + blobs",
         best(lambda i: det._windowed_blobs(lambda bx: bgs[i].fill(bx)[0], T, low, on[i], pa,
                                            "adaptive", T, bgs[i].bands), idx)),
        ("adaptive", "median of B (bright floors: the headroom cap)",
         best(lambda i: K.frame_median(bgs[i].B), idx)),
        ("difference", "total", best(lambda f: det.detect(f.on, method="difference",
                                                          image_off=f.off, params=pd), frames)),
        ("difference", "registration: the shift's estimate (_register_shift)",
         best(lambda f: det._register_shift(f.off, f.on), frames)),
        ("difference", "  1/4 levels of both frames (cell means)",
         best(lambda f: (det._area_level(f.off, 2), det._area_level(f.on, 2)), frames)),
        ("difference", "  1/8 mean-free levels",
         best(lambda i: (K.halved_mean_free(quarter[i][0]), K.halved_mean_free(quarter[i][1])),
              idx)),
        ("difference", "  phase correlation (1/8, one complex DFT for both frames)",
         best(lambda i: det._phase_correlate(*eighth[i]), idx)),
        ("difference", "  the same by cv2.phaseCorrelate",
         best(lambda i: cv2.phaseCorrelate(*eighth[i], det._hann_window(eighth[i][0].shape)),
              idx)),
        ("difference", "  Lucas-Kanade refinement (1/4)",
         best(lambda i: det._refine_shift(*quarter[i], np.asarray(shifts[i]) / 4.0), idx)),
        ("difference", "  shift of the off frame (compiled; in the pass below)",
         best(lambda i: det._shift_frame(frames[i].off, *shifts[i]), idx)),
        ("difference", "  the same shift by cv2.warpAffine",
         best(lambda i: cv2.warpAffine(frames[i].off, np.float32([[1, 0, shifts[i][0]],
                                                                  [0, 1, shifts[i][1]]]),
                                       (W, H), flags=cv2.INTER_LINEAR,
                                       borderMode=cv2.BORDER_REPLICATE), idx)),
        ("difference", "difference pass (shift, dilate, D, bands, histogram)",
         best(lambda i: K.difference_stats(on[i], frames[i].off, *shifts[i], True, pd.dilate_off,
                                           8, dil[i]), idx)),
        ("difference", "  the same without the shift (off frame as it is)",
         best(lambda i: K.difference_stats(on[i], aligned[i], 0.0, 0.0, False, pd.dilate_off,
                                           8, dil[i]), idx)),
        ("difference", "median of the dilated off frame (bright floors)",
         best(lambda i: K.frame_median(dil[i]), idx)),
    ]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=40, help="distinct frames per case")
    ap.add_argument("--repeat", type=int, default=7, help="passes; the best is reported")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--breakdown", action="store_true",
                    help="also print the detectors' time per stage")
    ap.add_argument("--csv", default=str(Path(__file__).with_suffix(".csv")),
                    help="CSV to write (default: next to this script)")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    rng = np.random.default_rng(args.seed)
    golden = json.loads((GOLDEN / "bench.json").read_text())
    with np.load(GOLDEN / "bench.npz") as z:
        old_dots = {k: z[k] for k in z.files}
    rows = []
    frames_by_case = {}
    for case, kw in CASES.items():
        frames = []
        for _ in range(args.frames):
            f = make_frame(rng, random_centres(rng, 8), **kw)
            M = np.float32([[1, 0, 0], [0, 1, 0]])
            M[:, 2] = rng.uniform(-MAX_SHIFT_PX, MAX_SHIFT_PX, 2)
            off = cv2.warpAffine(f.off, M, (f.off.shape[1], f.off.shape[0]),
                                 flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            frames.append(SpotFrame(f.on, off, f.centres))
        frames_by_case[case] = frames
        frames_sha = hashlib.sha256("".join(_sha(f.on) + _sha(f.off) for f in frames).encode()
                                    ).hexdigest()
        for v, (label, method, over, raw_fn, goal) in enumerate(VARIANTS):
            p_new = default_params(method, **over)
            fps, raw = timed(
                [lambda f: detect(f.on, method=method, image_off=f.off, params=p_new), raw_fn],
                frames, args.repeat)
            rec = golden["rows"].get(f"detect {case} {method} {json.dumps(over, sort_keys=True)}")
            recorded = (rec is not None and rec["frames_sha"] == frames_sha and args.seed == 0
                        and args.frames == 40)  # the recorded run's frames
            old = rec["frames_per_s"] if recorded else float("nan")
            dots = np.mean([detect(f.on, method=method, image_off=f.off, params=p_new).n
                            for f in frames])
            rows.append({"case": case, "detector": label, "frames_per_s": round(fps, 1),
                         "old_frames_per_s": round(old, 1), "speedup": round(fps / old, 2),
                         "raw_opencv_frames_per_s": round(raw, 1),
                         "goal_frames_per_s": goal or "",
                         "share_of_goal": round(fps / goal, 2) if goal else "",
                         "ms_per_frame": round(1e3 / fps, 3), "dots_per_frame": round(dots, 2),
                         "agreement": agreement(frames, method, over, old_dots,
                                                f"bench/{case}/{v}") if recorded else
                         "not recorded (seed 0, 40 frames are)"})
    load = os.getloadavg()
    print(f"# {platform.processor() or platform.machine()}, OpenCV {cv2.__version__}, "
          f"1 thread, 752 x 480, {args.frames} frames, best of {args.repeat}; load average "
          f"{load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} cpu(s)")
    print(f"# old: recorded at {golden['commit'][:12]} by {golden['made_by']} on "
          f"{golden['machine']}")
    print(f"| {'case':<12} | {'detector':<32} | {'frames/s':>8} | {'old':>6} | {'x':>5} | "
          f"{'raw cv2':>7} | {'goal':>6} | {'of goal':>7} | {'ms/frame':>8} | {'dots':>7} | "
          f"{'agree':<20} |")
    print(f"|{'-' * 14}|{'-' * 34}|{'-' * 10}|{'-' * 8}|{'-' * 7}|{'-' * 9}|{'-' * 8}|"
          f"{'-' * 9}|{'-' * 10}|{'-' * 9}|{'-' * 22}|")
    for r in rows:
        goal = f"{r['goal_frames_per_s']}" if r["goal_frames_per_s"] else "-"
        share = f"{r['share_of_goal']:.2f}" if r["share_of_goal"] != "" else "-"
        print(f"| {r['case']:<12} | {r['detector']:<32} | {r['frames_per_s']:>8.0f} | "
              f"{r['old_frames_per_s']:>6.0f} | {r['speedup']:>5.1f} | "
              f"{r['raw_opencv_frames_per_s']:>7.0f} | {goal:>6} | {share:>7} | "
              f"{r['ms_per_frame']:>8.3f} | {r['dots_per_frame']:>7.2f} | {r['agreement']:<20} |")
    if args.breakdown:
        for case, frames in frames_by_case.items():
            print(f"\n# time per stage, {case} frames, best single call (us)")
            for method, stage, us in breakdown(frames, args.repeat):
                print(f"| {method:<10} | {stage:<48} | {us:>8.1f} |")
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        print(f"wrote {args.csv}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
