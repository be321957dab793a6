#!/usr/bin/env python3
"""Benchmark of the estimation core against scipy.optimize.least_squares (same process, same data)
and against the older implementation's recorded answers and times.

    .venv/bin/python scripts/bench_estimation.py [--csv bench_estimation.csv] [--repeats 200]
        [--accuracy N] [--breakdown] [--compile] [--before WORKTREE]

Rows:
- estimate: h, p3 from 100 frames x 8 lasers (labelled, sigma 0.3 px), closed-form start
  included, called as a user would: ``estimate(frames, rig)`` on a list of MeasurementFrame
  (as read from a measurements file), and ``estimate(StackedFrames(R, counts, laser, uv), rig)``
  on arrays a flight loop keeps (the StackedFrames construction and its checks are timed too);
  beside them least_squares over the paper's x = (h, theta, phi) with a 2-point
  finite-difference Jacobian, started from the same closed-form start (start time not counted),
  and the older estimator's answer and median time on the same data (frame list), recorded by
  scripts/make_golden.py at the commit named in tests/data/golden/bench.json (on the machine
  named there: compare its times with today's only on that machine).
  Goal: <= 0.3 ms and >= 5x scipy.
- estimate, unlabelled: 40 frames, 20 % dots missing, 2 spurious blobs per frame (association
  included); beside it the older implementation's recorded answer and time; no scipy
  counterpart. Goal: <= 5 ms.
- calibrate: Theta (Eq. 21, 24 parameters) from 800 frames from "nominal offsets, lasers parallel
  to the optical axis"; beside it least_squares over Theta with a finite-difference Jacobian.
Times are medians of repeated runs (ours and scipy interleaved, so load changes hit both alike);
"vs old" and "vs scipy" are the differences of the answers. The compiled loops
(algorithms/perception/kernels/, numba) are compiled before the timed runs (numba's on-disk cache);
``--compile`` measures that one-time cost in fresh processes: the first labelled and
unlabelled estimate with an empty cache (compiling), then again with the cache filled.
``--before`` times the estimator of another checkout (a git worktree of an earlier commit, its
``algorithms/`` imported under another name) beside this one, interleaved in the same run, on
the data of the first three rows, and checks that both give the same bits.
"""
from __future__ import annotations

import argparse
import csv
import hashlib
import importlib.util
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy
from scipy.optimize import least_squares

ROOT = Path(__file__).resolve().parent.parent
#: the older estimator's answers and times on this benchmark's data (scripts/make_golden.py)
GOLDEN = json.loads((ROOT / "tests" / "data" / "golden" / "bench.json").read_text())


def _test_helper(name: str):
    """One module of tests/ by its file (the synthetic-data maker), not tests/ on sys.path."""
    spec = importlib.util.spec_from_file_location(name, ROOT / "tests" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


_synth = _test_helper("_estimation_synth")
make_frames, random_attitudes = _synth.make_frames, _synth.random_attitudes
# these time the compiled loops in their steady state (a first run's tiers: cold_start.py)
os.environ.setdefault("LASERBENCH_KERNELS", "compiled")
from laserbench.algorithms.perception.calibration import calibrate, nominal_rig  # noqa: E402
from laserbench.algorithms.perception.estimation import (LabelledDots, StackedFrames, estimate,  # noqa: E402
                                              initial_guess)
from laserbench.algorithms.core.frames import angles_from_p3, normal_angle_between, p3_from_angles  # noqa: E402
from laserbench.algorithms.perception.geometry import PaperRigModel, predict_dots  # noqa: E402
from laserbench.algorithms.perception.rigs import default_rig  # noqa: E402


def median_time(fn, repeats: int) -> float:
    fn()  # warm up
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def median_times(fns, repeats: int, best: list | None = None) -> list[float]:
    """Median times of several callables, run interleaved (a, b, a, b, ...); their best
    (least) times are appended to ``best`` when given (on a loaded machine the best times
    are the steadier comparison)."""
    for fn in fns:
        fn()  # warm up
    ts = [[] for _ in fns]
    for _ in range(repeats):
        for t, fn in zip(ts, fns):
            t0 = time.perf_counter()
            fn()
            t.append(time.perf_counter() - t0)
    if best is not None:
        best.extend(float(np.min(t)) for t in ts)
    return [float(np.median(t)) for t in ts]


def _difference(a, b_h, b_p3) -> str:
    return f"|dh| {abs(a.h - b_h):.1e} m, normal {normal_angle_between(a.p3, b_p3):.1e} rad"


def _old(row: str, est) -> tuple[dict, str]:
    """The recorded older answer of ``row`` and how ``est`` differs from it."""
    old = GOLDEN["rows"][row]
    same = (hashlib.sha256(np.ascontiguousarray(est.dots.laser, np.int64).tobytes()).hexdigest()
            == old["labels_sha"] and hashlib.sha256(est.used.tobytes()).hexdigest()
            == old["used_sha"])
    return old, (f"{_difference(est, old['h'], np.array(old['p3']))}, "
                 f"{'same' if same else 'DIFFERENT'} labels and dots used")


def bench_estimate(repeats: int, rng: np.random.Generator) -> list[dict]:
    rig = default_rig()
    x_true = np.array([1.0, np.deg2rad(20.0), np.deg2rad(50.0)])
    frames = make_frames(rig, *x_true, random_attitudes(rng, 100), rng, 0.3)
    st = StackedFrames.from_frames(frames)
    arrays = (st.R, st.counts, st.laser, st.uv)  # the caller's arrays
    ours = estimate(frames, rig)
    ours_st = estimate(StackedFrames(*arrays), rig)
    dots = LabelledDots.from_frames(frames)
    r, l = rig.r[dots.laser], rig.l[dots.laser]

    def residual(x):
        return (dots.uv - predict_dots(rig.camera, x[0], p3_from_angles(x[1], x[2]), dots.R, r,
                                       l).uv).ravel() / 0.3

    h0, p30 = initial_guess(rig, dots)
    x0 = np.array([h0, *map(float, angles_from_p3(p30))])
    kw = dict(jac="2-point", method="trf", x_scale="jac", xtol=1e-12, ftol=1e-12, gtol=1e-12)
    fit = least_squares(residual, x0, **kw)
    best = []
    # each of our two calls runs right after a foreign one (scipy, the other form), so that
    # neither finds the caches warmed by the same call
    t_ours, t_sp, t_st = median_times(
        [lambda: estimate(frames, rig), lambda: least_squares(residual, x0, **kw),
         lambda: estimate(StackedFrames(*arrays), rig)], repeats, best)
    rows = []
    for task, est, t, b in (("estimate 100 frames x 8 lasers (frames)", ours, t_ours, best[0]),
                            ("estimate 100 x 8, labelled (StackedFrames)", ours_st, t_st,
                             best[2])):
        old, vs_old = _old("estimate labelled", est)
        rows.append({
            "task": task, "ours_ms": 1e3 * t, "old_ms": old["ms"], "scipy_ms": 1e3 * t_sp,
            "old_ratio": 1e-3 * old["ms"] / t, "scipy_ratio": t_sp / t, "ours_best_ms": 1e3 * b,
            "old_best_ms": float("nan"), "scipy_best_ms": 1e3 * best[1],
            "goal": "<= 0.3 ms, >= 5x scipy",
            "vs_old": vs_old,
            "vs_scipy": _difference(est, fit.x[0], p3_from_angles(fit.x[1], fit.x[2])),
            "error_vs_truth": f"h {abs(est.h - x_true[0]) / x_true[0] * 100:.3f} %, normal "
                              f"{np.rad2deg(normal_angle_between(est.p3, p3_from_angles(*x_true[1:]))):.3f} deg"})
    return rows


def bench_unlabelled(repeats: int, rng: np.random.Generator) -> dict:
    rig = default_rig()
    x_true = np.array([1.0, np.deg2rad(20.0), np.deg2rad(50.0)])
    frames = make_frames(rig, *x_true, random_attitudes(rng, 40), rng, 0.3, labelled=False,
                         missing=0.2, spurious=2)
    ours = estimate(frames, rig)
    best = []
    t, = median_times([lambda: estimate(frames, rig)], max(5, repeats // 10), best)
    old, vs_old = _old("estimate unlabelled", ours)
    return {"task": "estimate 40 frames unlabelled (+assoc.)", "ours_ms": 1e3 * t,
            "old_ms": old["ms"], "scipy_ms": float("nan"), "old_ratio": 1e-3 * old["ms"] / t,
            "scipy_ratio": float("nan"), "ours_best_ms": 1e3 * best[0],
            "old_best_ms": float("nan"), "scipy_best_ms": float("nan"),
            "goal": "<= 5 ms",
            "vs_old": vs_old,
            "vs_scipy": f"{ours.dots_rejected} rejected of {ours.dots_used + ours.dots_rejected}",
            "error_vs_truth": f"h {abs(ours.h - 1.0) * 100:.3f} %, normal "
                              f"{np.rad2deg(normal_angle_between(ours.p3, p3_from_angles(*x_true[1:]))):.3f} deg"}


def bench_calibrate(repeats: int, rng: np.random.Generator) -> dict:
    rig = default_rig()
    frames = []
    for _ in range(800):
        h = rng.uniform(0.6, 2.0)
        th, ph = np.deg2rad(rng.uniform(0, 30)), rng.uniform(-np.pi, np.pi)
        frames += make_frames(rig, h, th, ph, random_attitudes(rng, 1, 5.0), rng, 0.3,
                              with_truth=True)
    init = nominal_rig(rig)
    ours = calibrate(frames, init)
    t_ours = median_time(lambda: calibrate(frames, init), max(3, repeats // 20))

    mdl = PaperRigModel.from_rig(init)
    Rs = np.concatenate([np.broadcast_to(f.R, (len(f.laser), 3, 3)) for f in frames])
    uv = np.concatenate([f.uv for f in frames])
    lab = np.concatenate([f.laser for f in frames])
    hs = np.concatenate([np.full(len(f.laser), f.h) for f in frames])
    p3s = np.concatenate([np.broadcast_to(f.p3, (len(f.laser), 3)) for f in frames])

    def residual(theta):
        rr, ll = mdl.rl(mdl.local_from_theta(theta))
        return (uv - predict_dots(rig.camera, hs, p3s, Rs, rr[lab], ll[lab]).uv).ravel() / 0.3

    th0 = mdl.theta(init)
    kw = dict(jac="2-point", method="trf", x_scale="jac", xtol=1e-12, ftol=1e-12, gtol=1e-12)
    fit = least_squares(residual, th0, **kw)
    t_sp = median_time(lambda: least_squares(residual, th0, **kw), 3)
    rig_sp = mdl.rig(fit.x)
    return {"task": "calibrate 800 frames (24 params)", "ours_ms": 1e3 * t_ours,
            "old_ms": float("nan"), "scipy_ms": 1e3 * t_sp, "old_ratio": float("nan"),
            "scipy_ratio": t_sp / t_ours, "ours_best_ms": float("nan"), "old_best_ms": float("nan"),
            "scipy_best_ms": float("nan"), "goal": "<= 1000 ms", "vs_old": "",
            "vs_scipy": f"|dr| {np.abs(ours.rig.r - rig_sp.r).max():.1e} m, "
                          f"|dl| {np.abs(ours.rig.l - rig_sp.l).max():.1e}",
            "error_vs_truth": f"|dr| {np.abs(ours.rig.r - rig.r).max() * 1e3:.3f} mm, "
                              f"|dl| {np.rad2deg(np.abs(ours.rig.l - rig.l).max()):.4f} deg"}


def breakdown(repeats: int, seed: int) -> list[tuple[str, float]]:
    """Where the labelled estimate's time goes: each stage of ``estimate`` timed on its own
    (medians, ms, warm caches: the stages add up to less than the whole, whose data no longer
    all sit in the cache), on the data of the first row (the same seed). All-labelled frames
    take one compiled call for the dots' rows and the first round of the gated fit
    (``_kernels.labelled_first_round``), whose stages are timed one by one too."""
    from laserbench.algorithms.perception import estimation as E
    K = E._kernels
    rig = default_rig()
    rng = np.random.default_rng(seed)
    frames = make_frames(rig, 1.0, np.deg2rad(20.0), np.deg2rad(50.0), random_attitudes(rng, 100),
                         rng, 0.3)
    counts, lab, uv, R = flat = E._frame_arrays(frames)
    cam = rig.camera
    camera = K.camera_params(cam)
    n = len(lab)
    w = 1 / 0.3**2
    gate = E._gate_params(0.3, False, E.GATE_SIGMA, n)
    intrinsics = (float(cam.fx), float(cam.fy), float(cam.cx), float(cam.cy), E._NO_ROWS)
    first_args = ((counts, lab, uv, R), (rig.r, rig.l), intrinsics, camera,
                  (w, 50, E.SOLVE_TOL), gate)
    rows_args = ((counts, lab, uv, R), (rig.r, rig.l), intrinsics)
    (fi, _), beams, (_, _, h0, p30) = K.labelled_rows(*rows_args)
    solver = (w, 50, E.SOLVE_TOL)
    _, (h, p3, _, _), (B, JtJ, Pl, G, res) = K.lm_solve(h0, p30, beams, camera, solver)
    keep, excluded = np.ones(n, bool), np.zeros(rig.n, bool)
    st = StackedFrames.from_frames(frames)
    arrays = (st.R, st.counts, st.laser, st.uv)
    stages = [
        ("read the 100 frame objects (_frame_arrays)", lambda: E._frame_arrays(frames)),
        ("one compiled call (labelled_first_round):", lambda: K.labelled_first_round(*first_args)),
        ("  dots, beam rows, triangulation, plane fit",
         lambda: K.labelled_rows(*rows_args)),
        ("  Gauss-Newton, Eq. (27) (lm_solve)",
         lambda: K.lm_solve(h0, p30, beams, camera, solver)),
        ("  dot gate + laser group test (gate_round)",
         lambda: K.gate_round(h, Pl, G, res, res, E._NO_ROWS, lab, keep, excluded, gate)),
        ("  fit summary + dots the plane explains",
         lambda: (K.fit_summary(JtJ / 0.3**2, h, p3, B, res, lab, keep, rig.n),
                  K.seen_pairs(fi, lab, keep, len(counts), rig.n))),
        ("the call, gated fit, checks, Estimate",
         lambda: E._estimate_all_labelled(rig, *flat, rig.n - 1, 0.3, E.GATE_SIGMA, 50,
                                          E.MIN_LASERS, E.MIN_EXPLAINED)),
        ("whole estimate (frame objects)", lambda: estimate(frames, rig)),
        ("whole estimate (StackedFrames)", lambda: estimate(StackedFrames(*arrays), rig)),
    ]
    return [(name, 1e3 * median_time(fn, repeats)) for name, fn in stages]


_FIRST_CALLS = """
import sys, time
t0 = time.perf_counter()
import importlib.util
spec = importlib.util.spec_from_file_location("_estimation_synth", {synth!r})
synth = importlib.util.module_from_spec(spec)
spec.loader.exec_module(synth)
make_frames, random_attitudes = synth.make_frames, synth.random_attitudes
import numpy as np
from laserbench.algorithms.perception.estimation import estimate
from laserbench.algorithms.perception.rigs import default_rig
rng = np.random.default_rng(0)
rig = default_rig()
fl = make_frames(rig, 1.0, 0.3, 0.5, random_attitudes(rng, 20), rng, 0.3)
fu = make_frames(rig, 1.0, 0.3, 0.5, random_attitudes(rng, 20), rng, 0.3, labelled=False,
                 missing=0.2, spurious=2)
t1 = time.perf_counter()
estimate(fl, rig)
t2 = time.perf_counter()
estimate(fu, rig)
t3 = time.perf_counter()
print(t1 - t0, t2 - t1, t3 - t2)
"""


def _estimation_of(tree: Path):
    """The ``perception.estimation`` module of the checkout ``tree``, imported as
    ``lb_before.algorithms...`` (its package ``__init__`` and compatibility aliases left out)."""
    import types
    top = types.ModuleType("lb_before")
    top.__path__ = []
    algorithms = types.ModuleType("lb_before.algorithms")
    algorithms.__path__ = [str(tree / "algorithms")]
    sys.modules.update({"lb_before": top, "lb_before.algorithms": algorithms})
    import importlib
    return importlib.import_module("lb_before.algorithms.perception.estimation")


def before_after(tree: Path, repeats: int, seed: int) -> list[tuple[str, float, float, bool]]:
    """(case, before ms, now ms, same bits) of the estimator of ``tree`` and this one, timed
    interleaved (medians) on the data of the first three rows (the same seed)."""
    old = _estimation_of(tree)
    rig = default_rig()
    rng = np.random.default_rng(seed)
    x = (1.0, np.deg2rad(20.0), np.deg2rad(50.0))
    labelled = make_frames(rig, *x, random_attitudes(rng, 100), rng, 0.3)
    unlabelled = make_frames(rig, *x, random_attitudes(rng, 40), rng, 0.3, labelled=False,
                             missing=0.2, spurious=2)
    st = StackedFrames.from_frames(labelled)
    st_old = old.StackedFrames(st.R, st.counts, st.laser, st.uv)
    out = []
    for case, a, b, reps in (
            ("labelled 100 x 8 (frames)", lambda: old.estimate(labelled, rig),
             lambda: estimate(labelled, rig), repeats),
            ("labelled 100 x 8 (StackedFrames)", lambda: old.estimate(st_old, rig),
             lambda: estimate(st, rig), repeats),
            ("unlabelled 40 frames", lambda: old.estimate(unlabelled, rig),
             lambda: estimate(unlabelled, rig), max(5, repeats // 10))):
        ea, eb = a(), b()
        same = all(np.array_equal(getattr(ea, f), getattr(eb, f), equal_nan=True)
                   for f in ("h", "p3", "covariance", "covariance_tangent", "residuals", "used"))
        t_a, t_b = median_times([a, b], reps)
        out.append((case, 1e3 * t_a, 1e3 * t_b, same))
    return out


def compile_cost() -> list[tuple[str, float, float, float]]:
    """First calls in fresh processes: (case, import s, first labelled s, first unlabelled s)
    with an empty numba cache (compiling every kernel), then with that cache filled."""
    code = _FIRST_CALLS.format(synth=str(ROOT / "tests" / "_estimation_synth.py"))
    out = []
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for case in ("empty cache (compile)", "cache filled"):
            res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                                 text=True, check=True)
            out.append((case, *map(float, res.stdout.split())))
    return out


def accuracy(cases: int, rng: np.random.Generator) -> list[dict]:
    """The issue's accuracy statement: 40 frames, 8 lasers, sigma 0.3 px, 3 deg attitude jitter,
    h 0.5-1.6 m, theta 0-35 deg; labelled, and unlabelled with 20 % missing + 2 blobs/frame."""
    rig = default_rig()
    out = []
    for name, kw in (("labelled", {}),
                     ("unlabelled, 20% missing, 2 spurious/frame",
                      dict(labelled=False, missing=0.2, spurious=2))):
        eh, en = [], []
        for _ in range(cases):
            h = rng.uniform(0.5, 1.6)
            th, ph = np.deg2rad(rng.uniform(0, 35)), rng.uniform(-np.pi, np.pi)
            frames = make_frames(rig, h, th, ph, random_attitudes(rng, 40, 3.0), rng, 0.3, **kw)
            e = estimate(frames, rig)
            eh.append(abs(e.h - h) / h * 100)
            en.append(np.rad2deg(normal_angle_between(e.p3, p3_from_angles(th, ph))))
        eh, en = np.array(eh), np.array(en)
        out.append({"case": name, "cases": cases, "h_err_pct_median": np.median(eh),
                    "h_err_pct_p95": np.percentile(eh, 95), "h_err_pct_max": eh.max(),
                    "normal_err_deg_median": np.median(en),
                    "normal_err_deg_p95": np.percentile(en, 95), "normal_err_deg_max": en.max()})
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--csv", "--out", dest="out", default=str(Path(__file__).with_suffix(".csv")),
                    help="CSV to write (default: next to this script)")
    ap.add_argument("--repeats", type=int, default=200, help="timed runs of the fast rows")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--accuracy", type=int, default=0, metavar="N",
                    help="also run the accuracy statement over N random cases per row")
    ap.add_argument("--breakdown", action="store_true",
                    help="also time each stage of the labelled estimate (where the time goes)")
    ap.add_argument("--compile", action="store_true",
                    help="also time the compiled loops' one-time compile in fresh processes")
    ap.add_argument("--before", type=Path, metavar="WORKTREE",
                    help="also time the estimator of this checkout beside ours (same run)")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    rows = [*bench_estimate(args.repeats, rng), bench_unlabelled(args.repeats, rng),
            bench_calibrate(args.repeats, rng)]
    head = (f"{'task':43s} {'ours ms':>8s} {'old ms':>8s} {'scipy ms':>9s} {'old/ours':>8s} "
            f"{'scipy/ours':>10s}  {'goal':23s} vs old; vs scipy; error vs truth")
    print(f"# numpy {np.__version__}, scipy {scipy.__version__}, python {platform.python_version()}, "
          f"{platform.machine()}, {os.cpu_count()} cpu(s); medians of repeated runs; load average "
          f"{' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    print(f"# old: recorded at {GOLDEN['commit'][:12]} by {GOLDEN['made_by']} on "
          f"{GOLDEN['machine']} (load average {GOLDEN['load_average'][0]:.2f})")
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['task']:43s} {r['ours_ms']:8.3f} {r['old_ms']:8.3f} {r['scipy_ms']:9.2f} "
              f"{r['old_ratio']:8.1f} {r['scipy_ratio']:10.1f}  {r['goal']:23s} "
              f"{r['vs_old'] or '-'}; {r['vs_scipy']}; {r['error_vs_truth']}")
    for r in rows:
        if np.isfinite(r["ours_best_ms"]):
            print(f"  best of the runs, {r['task']}: ours {r['ours_best_ms']:.3f} ms"
                  + (f", scipy {r['scipy_best_ms']:.3f} ms "
                     f"({r['scipy_best_ms'] / r['ours_best_ms']:.1f}x)"
                     if np.isfinite(r["scipy_best_ms"]) else ""))
    with open(args.out, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {args.out}", file=sys.stderr)
    if args.breakdown:
        print()
        print(f"{'labelled estimate, stage (run alone)':48s} {'ms':>7s}")
        for name, ms in breakdown(args.repeats, args.seed):
            print(f"{name:48s} {ms:7.3f}")
    if args.before:
        head = subprocess.run(["git", "-C", str(args.before), "rev-parse", "--short", "HEAD"],
                              capture_output=True, text=True).stdout.strip()
        print()
        print(f"{'before (' + head + ') and now, same run':36s} {'before ms':>10s} "
              f"{'now ms':>8s} {'now/before':>10s}  same bits")
        for case, t_a, t_b, same in before_after(args.before.resolve(), args.repeats,
                                                 args.seed):
            print(f"{case:36s} {t_a:10.3f} {t_b:8.3f} {t_b / t_a:10.3f}  {same}")
    if args.compile:
        print()
        print(f"{'first calls in a fresh process':32s} {'import s':>9s} {'labelled s':>11s} "
              f"{'unlabelled s':>13s}")
        for case, t_imp, t_lab, t_unl in compile_cost():
            print(f"{case:32s} {t_imp:9.2f} {t_lab:11.2f} {t_unl:13.2f}")
    if args.accuracy:
        acc = accuracy(args.accuracy, rng)
        print()
        print(f"{'accuracy (40 frames, 0.3 px)':44s} {'|dh|/h %: median':>16s} {'p95':>7s} "
              f"{'max':>7s}   {'normal deg: median':>18s} {'p95':>7s} {'max':>7s}")
        for a in acc:
            print(f"{a['case']:44s} {a['h_err_pct_median']:16.4f} {a['h_err_pct_p95']:7.4f} "
                  f"{a['h_err_pct_max']:7.4f}   {a['normal_err_deg_median']:18.4f} "
                  f"{a['normal_err_deg_p95']:7.4f} {a['normal_err_deg_max']:7.4f}")
        acc_out = str(Path(args.out).with_name(Path(args.out).stem + "_accuracy.csv"))
        with open(acc_out, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(acc[0]))
            w.writeheader()
            w.writerows(acc)
        print(f"wrote {acc_out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
