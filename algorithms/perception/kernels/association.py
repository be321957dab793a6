"""The association's passes: predicted dots of plane hypotheses against the blobs, gated
pairs, and the plane of matched dots."""
from __future__ import annotations

import math

import numpy as np

from ._jit import _JIT, njit
from .model import _constants, _dot_row
from .select import median
from .triangulation import plane_fit

__all__ = ["nearest_d2", "assign_distances", "matched_fit"]


# --------------------------------------------------------------------------- association
@njit(**_JIT)
def nearest_d2(planes, sel, rows, blobs, camera):
    """Squared distance of each predicted dot to its nearest blob (association._nearest_d2).

    planes : (h (H,), p3 (H, 3)), the plane hypotheses; sel (m',) int : frames used;
    rows : (r, l, Rr, Rl), each (m n, 3): every (frame, laser) pair's rows, frame by frame;
    blobs : (uv_pad (m, kmax, 2), the blobs padded, counts (m,), blobs per frame);
    camera : (cam, kind, k) of :func:`camera_params`.
    Returns d2 (H, m', n) px^2 (inf where the predicted dot is not valid, or its frame has no
    blob) and valid (H, m', n).
    """
    h, p3 = planes
    r, l, Rr, Rl = rows
    uv_pad, counts = blobs
    cam, kind, k = camera
    H, M = len(h), len(sel)
    ct, kt = _constants(cam, k)
    n = r.shape[0] // uv_pad.shape[0]
    d2 = np.empty((H, M, n))
    valid = np.empty((H, M, n), np.bool_)
    for c in range(H):
        p0, p1, p2 = p3[c, 0], p3[c, 1], p3[c, 2]
        for i in range(M):
            f = sel[i]
            for j in range(n):
                q = f * n + j
                front, s, u, v, on = _dot_row(h[c], p0, p1, p2, q, r, l, Rr, Rl, ct,
                                              kind, kt)
                valid[c, i, j] = front and on
                best = math.inf
                for b in range(counts[f] if front and on else 0):
                    du, dv = u - uv_pad[f, b, 0], v - uv_pad[f, b, 1]
                    dd = du * du + dv * dv
                    if dd < best:
                        best = dd
                d2[c, i, j] = best
    return d2, valid


@njit(**_JIT)
def assign_distances(planes, idx, gate, rows, blobs, camera):
    """The distances and gated pairs of association._assign_many for C planes in frames idx.

    planes : (h (C,), p3 (C, 3)); idx (m',) : frames; gate (C,) px; rows : (r, l, Rr, Rl) as
    :func:`nearest_d2`'s; blobs : (uv_pad (m, kmax, 2), allowed (m, kmax, n) bool: the pairs
    that may be assigned); camera : (cam, kind, k).

    Returns
    -------
    d : (C, m', kmax, n) distance of blob k to the predicted dot of laser j, px (1e6 where the
        pair is not allowed or the dot not valid).
    conflict : (C, m') some blob is within the gate of two predicted dots, or a predicted dot
        within the gate of two blobs.
    n_pred : (C,) predicted valid dots.
    ci, fi, ki, ji : (M,) the pairs within the gate in the frames without a conflict, in the
        order of np.nonzero over (C, m', kmax, n).
    """
    h, p3 = planes
    r, l, Rr, Rl = rows
    uv_pad, allowed = blobs
    cam, kind, k = camera
    C, M, kmax = len(h), len(idx), uv_pad.shape[1]
    ct, kt = _constants(cam, k)
    n = r.shape[0] // uv_pad.shape[0]
    big = 1e6
    d = np.empty((C, M, kmax, n))
    conflict = np.zeros((C, M), np.bool_)
    n_pred = np.zeros(C, np.int64)
    pu, pv, pval = np.empty(n), np.empty(n), np.empty(n, np.bool_)
    cnt_k = np.empty(kmax, np.int64)
    cnt_j = np.empty(n, np.int64)
    total = 0
    for c in range(C):
        p0, p1, p2 = p3[c, 0], p3[c, 1], p3[c, 2]
        g = gate[c]
        for i in range(M):
            f = idx[i]
            for j in range(n):
                q = f * n + j
                front, s, u, v, on = _dot_row(h[c], p0, p1, p2, q, r, l, Rr, Rl, ct,
                                              kind, kt)
                pu[j], pv[j], pval[j] = u, v, front and on
                if front and on:
                    n_pred[c] += 1
            cnt_j[:] = 0
            for b in range(kmax):
                cnt_k[b] = 0
                for j in range(n):
                    if allowed[f, b, j] and pval[j]:
                        du, dv = uv_pad[f, b, 0] - pu[j], uv_pad[f, b, 1] - pv[j]
                        dd = math.sqrt(du * du + dv * dv)
                    else:
                        dd = big
                    d[c, i, b, j] = dd
                    if dd <= g:
                        cnt_k[b] += 1
                        cnt_j[j] += 1
                        total += 1
                if cnt_k[b] > 1:
                    conflict[c, i] = True
            for j in range(n):
                if cnt_j[j] > 1:
                    conflict[c, i] = True
    ci, fi = np.empty(total, np.int64), np.empty(total, np.int64)
    ki, ji = np.empty(total, np.int64), np.empty(total, np.int64)
    t = 0
    for c in range(C):
        for i in range(M):
            if conflict[c, i]:
                continue
            for b in range(kmax):
                for j in range(n):
                    if d[c, i, b, j] <= gate[c]:
                        ci[t], fi[t], ki[t], ji[t] = c, i, b, j
                        t += 1
    return d, conflict, n_pred, ci[:t], fi[:t], ki[:t], ji[:t]


@njit(**_JIT)
def matched_fit(Xworld, Dline, idx, fi, ki, ji):
    """association._refine's refit: the plane (plane_fit) through the triangulated points
    Xworld[idx[fi], ki, ji] (Xworld (m, kmax, n, 3)) of M matches, and the median of their
    distances Dline[idx[fi], ki, ji] from their beams' images (px; NaN when M = 0).

    Returns (ok, h, p3 (3,), median).
    """
    M = len(fi)
    P = np.empty((M, 3))
    dist = np.empty(M)
    for t in range(M):
        f, b, j = idx[fi[t]], ki[t], ji[t]
        for a in range(3):
            P[t, a] = Xworld[f, b, j, a]
        dist[t] = Dline[f, b, j]
    ok, h, p3 = plane_fit(P)
    med = median(dist) if M > 0 else math.nan
    return ok, h, p3, med
