"""Passes of ``estimation.estimate`` over whole frames: label ranges, the dots a plane
explains, the first round of the gated fit of labelled frames, and the flood and clutter
test."""
from __future__ import annotations

import math

import numpy as np

from ._jit import _JIT, njit
from .gate import gate_round
from .gauss_newton import fit_summary, lm_solve
from .triangulation import labelled_rows

__all__ = ["int_range", "seen_pairs", "labelled_first_round", "blob_frames"]


# --------------------------------------------------------------------------- 3 x 3 algebra
@njit(**_JIT)
def int_range(a):
    """(min, max, sum) of an int array in one pass ((0, -1, 0) when empty)."""
    if len(a) == 0:
        return 0, -1, 0
    lo, hi, tot = a[0], a[0], 0
    for x in a:
        lo, hi, tot = min(lo, x), max(hi, x), tot + x
    return lo, hi, tot


@njit(**_JIT)
def seen_pairs(frame, laser, used, m, n):
    """estimation._explained's count: the (frame, laser) pairs of the used dots (explained, of
    m x n) and the others, (fi, lj) in np.nonzero's (row-major) order."""
    seen = np.zeros((m, n), np.bool_)
    for i in range(len(frame)):
        if used[i]:
            seen[frame[i], laser[i]] = True
    explained = 0
    for f in range(m):
        for j in range(n):
            if seen[f, j]:
                explained += 1
    fi = np.empty(m * n - explained, np.int64)
    lj = np.empty(m * n - explained, np.int64)
    t = 0
    for f in range(m):
        for j in range(n):
            if not seen[f, j]:
                fi[t], lj[t] = f, j
                t += 1
    return explained, fi, lj


@njit(**_JIT)
def labelled_first_round(frames, lasers, intrinsics, camera, solver, gate):
    """The first round of estimation._gated_fit on m frames whose dots all carry labels, in one
    call with the rows it needs: :func:`labelled_rows` (dots, beam rows, closed-form start),
    :func:`lm_solve` from the start's plane and :func:`gate_round` with every dot kept and no
    laser excluded, then :func:`fit_summary` of that solve.

    Parameters (each a tuple, unpacked by name below)
    ----------
    frames : (counts (m,), laser (K,), uv (K, 2), R (m, 3, 3)), as :func:`labelled_rows`.
    lasers : (r, l), each (n, 3). intrinsics : (fx, fy, cx, cy, xy) of :func:`labelled_rows`.
    camera : (cam, kind, k) of :func:`camera_params`. solver : (w, max_iter, tol) of
    :func:`lm_solve`. gate : (sigma_px, cluttered, gate_sigma, chi2_isf, mad_to_sigma,
    group_isf, group_effect, group_share) of :func:`gate_round`.

    Returns
    -------
    (done, dots, start, solution, round, summary, seen), each a tuple: dots = (fi (K,), R (K, 3, 3))
    and start = (Pw (K, 3), ok, h, p3) of :func:`labelled_rows`; solution = (h, p3,
    iterations, converged, B, res) of :func:`lm_solve`; round = (keep (K,) all True, scale,
    drift, new_keep, n_new, stable, worst) of :func:`gate_round`; summary = :func:`fit_summary`'s
    at info = w J^T J; seen = :func:`seen_pairs` of the m frames with every dot used. ``done``
    is False where the round could not be made here (no plane through the triangulated points,
    a start outside the model's domain, or a gate that needs the along-beam directions): then
    only dots and start are meaningful. (The beam rows and
    the Jacobian factors stay here: a later round makes its own.)
    """
    counts, laser = frames[0], frames[1]
    dots, beams, start = labelled_rows(frames, lasers, intrinsics)
    fi = dots[0]
    ok, h, p3 = start[1], start[2], start[3]
    w = solver[0]
    K, n = len(laser), lasers[0].shape[0]
    keep = np.ones(K, np.bool_)
    # the placeholders of a round not made: zeros, not np.empty (no uninitialised memory out)
    solution = (h, p3, 0, False, np.zeros((3, 2)), np.empty((0, 2)))
    round_ = (keep, math.nan, math.nan, keep, 0, False, -1)
    summary = (False, np.zeros((3, 3)), np.zeros((3, 3)), math.nan, math.nan, math.nan, 0, 0)
    seen = (0, np.empty(0, np.int64), np.empty(0, np.int64))
    if not ok:
        return False, dots, start, solution, round_, summary, seen
    status, (h1, p31, it, converged), (B, JtJ, Pl, G, res) = lm_solve(h, p3, beams, camera,
                                                                      solver)
    if status < 0:
        return False, dots, start, solution, round_, summary, seen
    solution = (h1, p31, it, converged, B, res)
    status, scale, drift, new_keep, n_new, stable, worst = gate_round(
        h1, Pl, G, res, res, np.empty((0, 2)), laser, keep, np.zeros(n, np.bool_), gate)
    if status != 0:
        return False, dots, start, solution, round_, summary, seen
    round_ = (keep, scale, drift, new_keep, n_new, stable, worst)
    info = np.empty((3, 3))
    for a in range(3):
        for b in range(3):
            info[a, b] = w * JtJ[a, b]
    summary = fit_summary(info, h1, p31, B, res, laser, keep, n)
    return True, dots, start, solution, round_, summary, seen_pairs(fi, laser, keep,
                                                                     len(counts), n)


@njit(**_JIT)
def blob_frames(counts, laser, flood_blobs, clutter_blobs):
    """estimation.estimate's per-frame test of m frames (counts (m,) blobs each, their labels
    laser (K,)): a frame with some unlabelled blob is flooded with counts >= flood_blobs, and
    cluttered, when not flooded, with counts > clutter_blobs.

    Returns (flooded (m,) bool, frames flooded, their blobs, frames cluttered)."""
    m = len(counts)
    flooded = np.zeros(m, np.bool_)
    n_flooded, blobs_flooded, n_cluttered = 0, 0, 0
    q = 0
    for f in range(m):
        unlabelled = False
        for _ in range(counts[f]):
            if laser[q] < 0:
                unlabelled = True
            q += 1
        if unlabelled and counts[f] >= flood_blobs:
            flooded[f] = True
            n_flooded += 1
            blobs_flooded += counts[f]
        elif unlabelled and counts[f] > clutter_blobs:
            n_cluttered += 1
    return flooded, n_flooded, blobs_flooded, n_cluttered
