"""Camera rays, beam rows and the closed-form start: each dot's closest point of its ray and
its beam, and the plane through those points."""
from __future__ import annotations

import math

import numpy as np

from . import lapack
from ._jit import _JIT, njit

__all__ = ["triangulate_rows", "ray_rows", "beam_rows", "labelled_rows", "plane_fit",
           "ray_line_rows"]


# --------------------------------------------------------------------------- closed-form start
@njit(**_JIT)
def _rotate_cols(R9, x, out):
    """out[:, i] = R_i x_i for K attitudes R9 (9, K) (row-major R_i per column) and x (3, K)
    (a loop without branches over contiguous rows, which the compiler runs on several dots at
    once)."""
    for i in range(x.shape[1]):
        x0, x1, x2 = x[0, i], x[1, i], x[2, i]
        out[0, i] = R9[0, i] * x0 + R9[1, i] * x1 + R9[2, i] * x2
        out[1, i] = R9[3, i] * x0 + R9[4, i] * x1 + R9[5, i] * x2
        out[2, i] = R9[6, i] * x0 + R9[7, i] * x1 + R9[8, i] * x2


@njit(**_JIT)
def _unit_rays(x, y, d):
    """d (3, K) = (x, y, 1) / |(x, y, 1)| of the normalised image points x, y (K,)."""
    for i in range(len(x)):
        n = math.sqrt(x[i] * x[i] + y[i] * y[i] + 1.0)
        d[0, i], d[1, i], d[2, i] = x[i] / n, y[i] / n, 1.0 / n


@njit(**_JIT)
def _normalised(u, v, fx, fy, cx, cy, x, y):
    """x, y (K,) = ((u - cx) / fx, (v - cy) / fy): pixels to the normalised image plane."""
    for i in range(len(u)):
        x[i], y[i] = (u[i] - cx) / fx, (v[i] - cy) / fy


@njit(**_JIT)
def _midpoints(d, rr, ll, X):
    """geometry.triangulate's point of each dot i, camera frame: the midpoint of the shortest
    segment between the camera ray t d_i (unit) and the beam rr_i + s ll_i (unit ll), into X
    (3, K); d, rr, ll (3, K)."""
    for i in range(d.shape[1]):
        a0, a1, a2 = d[0, i], d[1, i], d[2, i]
        r0, r1, r2 = rr[0, i], rr[1, i], rr[2, i]
        l0, l1, l2 = ll[0, i], ll[1, i], ll[2, i]
        b = a0 * l0 + a1 * l1 + a2 * l2
        # minimise |t d - (r + s l)|^2 over t, s (|d| = |l| = 1; w = -r)
        dw = -(a0 * r0 + a1 * r1 + a2 * r2)
        lw = -(l0 * r0 + l1 * r1 + l2 * r2)
        den = 1.0 - b * b
        den = den if abs(den) >= 1e-15 else 1e-15
        t = (b * lw - dw) / den
        s = (lw - b * dw) / den
        X[0, i] = 0.5 * (t * a0 + r0 + s * l0)
        X[1, i] = 0.5 * (t * a1 + r1 + s * l1)
        X[2, i] = 0.5 * (t * a2 + r2 + s * l2)


@njit(**_JIT)
def _gather(laser, r, l, R, rr, ll, R9):
    """The rows of K dots: rr, ll (3, K) their lasers' r, l (n, 3) and, when R (K, 3, 3) has
    K attitudes, R9 (9, K) (row-major per column)."""
    rot = R.shape[0] == len(laser)
    for i in range(len(laser)):
        j = laser[i]
        for a in range(3):
            rr[a, i], ll[a, i] = r[j, a], l[j, a]
        if rot:
            for a in range(3):
                for b in range(3):
                    R9[3 * a + b, i] = R[i, a, b]


@njit(**_JIT)
def _transpose3(X):
    """(K, 3) of rows X (3, K)."""
    out = np.empty((X.shape[1], 3))
    for i in range(X.shape[1]):
        out[i, 0], out[i, 1], out[i, 2] = X[0, i], X[1, i], X[2, i]
    return out


@njit(**_JIT)
def triangulate_rows(d0, d1, d2, r, l, laser, R):
    """geometry.triangulate: the midpoint of the shortest segment between the camera ray d_k
    (unit, camera frame) and the beam r_j + s l_j of laser j = ``laser[k]``, for k dots
    (:func:`_midpoints`, rotated by :func:`_rotate_cols`).

    d0, d1, d2 : (k,) the ray's coordinates; r, l : (n, 3) the rig; laser : (k,) int.
    R : (k, 3, 3) attitudes to rotate each point to world axes, or (0, 3, 3) for none.

    Returns X (k, 3), m (camera frame, or world axes with R).
    """
    K = len(d0)
    rot = R.shape[0] == K and K > 0
    rr, ll, R9 = np.empty((3, K)), np.empty((3, K)), np.empty((9, K if rot else 0))
    _gather(laser, r, l, R, rr, ll, R9)
    d = np.empty((3, K))
    d[0], d[1], d[2] = d0, d1, d2
    X = np.empty((3, K))
    _midpoints(d, rr, ll, X)
    if rot:
        Xw = np.empty((3, K))
        _rotate_cols(R9, X, Xw)
        return _transpose3(Xw)
    return _transpose3(X)


@njit(**_JIT)
def ray_rows(uv, fx, fy, cx, cy, xy):
    """geometry._ray_rows: the unit camera rays (x, y, 1) / |(x, y, 1)| of K pixels uv (K, 2),
    as three (K,) rows, with (x, y) = ((u - cx) / fx, (v - cy) / fy) (a camera without
    distortion: pass xy (0, 2)) or the undistorted normalised xy (K, 2) given
    (:func:`_normalised`, :func:`_unit_rays`)."""
    K = uv.shape[0]
    x, y = np.empty(K), np.empty(K)
    if xy.shape[0] == K and K > 0:
        for i in range(K):  # not x[:] = xy[:, 0]: that compiles numba's shape-error message
            x[i], y[i] = xy[i, 0], xy[i, 1]
    else:
        u, v = uv[:, 0].copy(), uv[:, 1].copy()
        _normalised(u, v, fx, fy, cx, cy, x, y)
    d = np.empty((3, K))
    _unit_rays(x, y, d)
    return d[0], d[1], d[2]


@njit(**_JIT)
def beam_rows(R, laser, r, l, uv):
    """estimation._Beams: r, l, Rr = R r, Rl = R l (each (3, N)) and u, v (N,) of N dots with
    attitudes R (N, 3, 3), lasers ``laser`` (N,) of the rig r, l (n, 3) and pixels uv (N, 2)
    (:func:`_gather`, :func:`_rotate_cols`)."""
    N = len(laser)
    rr, ll, R9 = np.empty((3, N)), np.empty((3, N)), np.empty((9, N))
    _gather(laser, r, l, R, rr, ll, R9)
    Rr, Rl = np.empty((3, N)), np.empty((3, N))
    _rotate_cols(R9, rr, Rr)
    _rotate_cols(R9, ll, Rl)
    return rr, ll, Rr, Rl, uv[:, 0].copy(), uv[:, 1].copy()


@njit(**_JIT)
def labelled_rows(frames, lasers, intrinsics):
    """estimation's labelled dots of m frames in one pass: every dot's frame index and
    attitude, its beam rows (as :func:`beam_rows`) and its triangulated point in world axes
    (as :func:`ray_rows` and :func:`triangulate_rows`), for the closed-form start.

    frames : (counts (m,), dots per frame; laser (K,), labels all in 0 .. n - 1; uv (K, 2) px;
    Rf (m, 3, 3), the frames' attitudes). lasers : (r, l), each (n, 3), the rig.
    intrinsics : (fx, fy, cx, cy, xy), px, with xy (K, 2) the undistorted normalised points,
    or (0, 2) for a camera without distortion.

    Returns ((fi (K,), R (K, 3, 3)), the six rows (r, l, Rr, Rl, u, v) of beam_rows, (Pw (K, 3),
    and the plane through Pw, :func:`plane_fit`'s ok, h, p3)).
    """
    counts, laser, uv, Rf = frames
    r, l = lasers
    fx, fy, cx, cy, xy = intrinsics
    K = len(laser)
    fi = np.empty(K, np.int64)
    R = np.empty((K, 3, 3))
    q = 0
    for f in range(len(counts)):
        for _ in range(counts[f]):
            fi[q] = f
            for a in range(3):
                for b in range(3):
                    R[q, a, b] = Rf[f, a, b]
            q += 1
    rr, ll, R9 = np.empty((3, K)), np.empty((3, K)), np.empty((9, K))
    _gather(laser, r, l, R, rr, ll, R9)
    Rr, Rl = np.empty((3, K)), np.empty((3, K))
    _rotate_cols(R9, rr, Rr)
    _rotate_cols(R9, ll, Rl)
    u, v = uv[:, 0].copy(), uv[:, 1].copy()
    x, y = np.empty(K), np.empty(K)
    if xy.shape[0] == K and K > 0:
        for i in range(K):  # not x[:] = xy[:, 0]: that compiles numba's shape-error message
            x[i], y[i] = xy[i, 0], xy[i, 1]
    else:
        _normalised(u, v, fx, fy, cx, cy, x, y)
    d, X, Xw = np.empty((3, K)), np.empty((3, K)), np.empty((3, K))
    _unit_rays(x, y, d)
    _midpoints(d, rr, ll, X)
    _rotate_cols(R9, X, Xw)
    Pw = _transpose3(Xw)
    ok, h, p3 = plane_fit(Pw)
    return (fi, R), (rr, ll, Rr, Rl, u, v), (Pw, ok, h, p3)


@njit(**_JIT)
def plane_fit(P):
    """geometry.fit_plane: (ok, h, p3) of the plane through points P (k, 3), world axes.

    The right singular vectors of P - c (c the centroid) are the eigenvectors of the 3 x 3
    scatter matrix (one small eigen-problem instead of a (k, 3) SVD); its eigenvalues are the
    squared singular values, so sv_2 < 1e-6 max(sv_1, 1e-12) (singular values descending)
    reads ev_1 < 1e-12 max(ev_2, 1e-24). p3 is the eigenvector of the least eigenvalue,
    pointing down; h = p3 . c / p3_3. Not ok: fewer than 3 points, a non-finite one, collinear
    points, p3_3 < 1e-3, or h not positive and finite.
    """
    K = P.shape[0]
    p3 = np.zeros(3)
    if K < 3:
        return False, math.nan, p3
    c = np.zeros(3)
    for i in range(K):
        for a in range(3):
            if not math.isfinite(P[i, a]):
                return False, math.nan, p3
            c[a] += P[i, a]
    c /= K
    C = np.zeros((3, 3))
    for i in range(K):
        q0, q1, q2 = P[i, 0] - c[0], P[i, 1] - c[1], P[i, 2] - c[2]
        C[0, 0] += q0 * q0
        C[0, 1] += q0 * q1
        C[0, 2] += q0 * q2
        C[1, 1] += q1 * q1
        C[1, 2] += q1 * q2
        C[2, 2] += q2 * q2
    C[1, 0], C[2, 0], C[2, 1] = C[0, 1], C[0, 2], C[1, 2]
    ev, V = lapack.eigh(C)
    if max(ev[1], 0.0) < 1e-12 * max(ev[2], 1e-24):
        return False, math.nan, p3
    sign = -1.0 if V[2, 0] < 0 else 1.0
    for a in range(3):
        p3[a] = sign * V[a, 0]
    if p3[2] < 1e-3:
        return False, math.nan, p3
    h = (p3[0] * c[0] + p3[1] * c[1] + p3[2] * c[2]) / p3[2]
    if not (h > 0 and math.isfinite(h)):
        return False, math.nan, p3
    return True, h, p3


@njit(**_JIT)
def ray_line_rows(d, r, l, fxy, R):
    """geometry.ray_line_distance: for every dot k (unit camera ray d[k], (K, 3)) and laser j
    (r, l (n, 3)) the closest points of the ray t d and the beam r + s l, and the distance of
    the dot from the beam's image in the normalised image plane times f = sqrt(fx fy) = ``fxy``.

    R : (K, 3, 3) attitudes to rotate the points to world axes, or (0, 3, 3) for none.
    Returns dist (K, n) px (inf where s <= 0, the point is behind the camera or the lines are
    parallel) and X (K, n, 3), m.
    """
    K, n = d.shape[0], r.shape[0]
    dist = np.empty((K, n))
    X = np.empty((K, n, 3))
    rot = R.shape[0] == K and K > 0
    for i in range(K):
        d0, d1, d2 = d[i, 0], d[i, 1], d[i, 2]
        ex0, ey0 = d0 / d2, d1 / d2
        for j in range(n):
            r0, r1, r2 = r[j, 0], r[j, 1], r[j, 2]
            l0, l1, l2 = l[j, 0], l[j, 1], l[j, 2]
            # closest points of t d (camera ray) and r + s l (beam): min |t d - r - s l|^2
            b = d0 * l0 + d1 * l1 + d2 * l2
            dr = d0 * r0 + d1 * r1 + d2 * r2
            lr = l0 * r0 + l1 * r1 + l2 * r2
            den = 1.0 - b * b
            s = (b * dr - lr) / den
            X0, X1, X2 = r0 + s * l0, r1 + s * l1, r2 + s * l2
            if rot:
                X[i, j, 0] = R[i, 0, 0] * X0 + R[i, 0, 1] * X1 + R[i, 0, 2] * X2
                X[i, j, 1] = R[i, 1, 0] * X0 + R[i, 1, 1] * X1 + R[i, 1, 2] * X2
                X[i, j, 2] = R[i, 2, 0] * X0 + R[i, 2, 1] * X1 + R[i, 2, 2] * X2
            else:
                X[i, j, 0], X[i, j, 1], X[i, j, 2] = X0, X1, X2
            if not (s > 0 and X2 > 1e-9 and den > 1e-12):
                dist[i, j] = math.inf
                continue
            # the beam's image line passes through proj(X) with the direction of proj'(l)
            bx, by = X0 / X2, X1 / X2
            dx, dy = l0 - bx * l2, l1 - by * l2
            nrm = math.sqrt(dx * dx + dy * dy)
            dx /= nrm
            dy /= nrm
            ex, ey = ex0 - bx, ey0 - by
            along = ex * dx + ey * dy
            px, py = ex - along * dx, ey - along * dy
            dist[i, j] = math.sqrt(px * px + py * py) * fxy
    return dist, X
