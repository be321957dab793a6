"""The Levenberg-Marquardt-damped Gauss-Newton loop of Eq. (27) on (h, p3) in the tangent
plane, its model rows, and what the estimator reports of a fit (information test,
covariance over (h, theta, phi))."""
from __future__ import annotations

import math

import numpy as np

from . import lapack
from ._jit import _JIT, njit
from .model import _constants, _distort, _distort_jac, angles3, tangent_basis3

__all__ = ["lm_solve", "solution_rows", "information_ok", "covariance_angles3", "fit_summary"]


@njit(**_JIT)
def _rows(h, p3, B, r, l, Rr, Rl, u, v, cam, kind, k, Pl, G, res, JtJ, Jtr, W):
    """The model at (h, p3) (estimation.solve): the residuals, the rank-one Jacobian rows
    d(u, v)/d(h, t) = Pl g^T of every dot and the Gauss-Newton sums J^T J = sum |Pl|^2 g g^T,
    J^T res = sum (Pl . res) g; fills Pl (2, N), G (3, N), res (N, 2), JtJ (3, 3), Jtr (3,),
    with W (4, N) scratch.

    Returns (ok, |res|^2): ok False (and the outputs partly filled) where some dot is not ahead
    of its laser and of the camera (s > 0 finite, rho_3 > 1e-9): the model is undefined there.

    Three passes: the beam model per dot without branches (Eqs. (13)-(16): s = beta / alpha,
    the normalised image point (x, y) of rho and d(x, y)/ds, and g), which the compiler runs on
    several dots at once; the lens model on (x, y) where the camera has one; then the residuals,
    Pl and the sums, dot by dot in order (the same arithmetic, so the same bits, as one pass).
    """
    N = r.shape[1]
    fx, fy, cx, cy = cam[0], cam[1], cam[2], cam[3]
    p0, p1, p2 = p3[0], p3[1], p3[2]
    B00, B10, B20, B01, B11, B21 = B[0, 0], B[1, 0], B[2, 0], B[0, 1], B[1, 1], B[2, 1]
    hp2 = h * p2
    bad = 0
    for i in range(N):
        alpha = p0 * Rl[0, i] + p1 * Rl[1, i] + p2 * Rl[2, i]  # Eq. (16): alpha = (R l) . p3
        beta = hp2 - (p0 * Rr[0, i] + p1 * Rr[1, i] + p2 * Rr[2, i])
        s = beta / alpha
        z = r[2, i] + s * l[2, i]  # Eq. (13): rho = r + s l
        bad += not (s > 0) or not (s < math.inf) or not (z > 1e-9)
        iz = 1.0 / z
        x, y = (r[0, i] + s * l[0, i]) * iz, (r[1, i] + s * l[1, i]) * iz
        W[0, i], W[1, i] = x, y
        W[2, i], W[3, i] = (l[0, i] - x * l[2, i]) * iz, (l[1, i] - y * l[2, i]) * iz  # d/ds
        ia = 1.0 / alpha
        ds0, ds1, ds2 = Rr[0, i] + s * Rl[0, i], Rr[1, i] + s * Rl[1, i], Rr[2, i] + s * Rl[2, i]
        G[0, i] = p2 * ia
        G[1, i] = -(B00 * ds0 + B10 * ds1 + B20 * ds2) * ia + h * ia * B20
        G[2, i] = -(B01 * ds0 + B11 * ds1 + B21 * ds2) * ia + h * ia * B21
    if bad:
        return False, 0.0
    if kind != 0:
        _, kt = _constants(cam, k)
        for i in range(N):
            x, y, dx, dy = W[0, i], W[1, i], W[2, i], W[3, i]
            d00, d01, d11 = _distort_jac(kind, kt, x, y)
            W[2, i], W[3, i] = d00 * dx + d01 * dy, d01 * dx + d11 * dy
            W[0, i], W[1, i] = _distort(kind, kt, x, y)
    c2 = 0.0
    j00 = j01 = j02 = j11 = j12 = j22 = t0 = t1 = t2 = 0.0
    for i in range(N):
        ru, rv = u[i] - (cx + fx * W[0, i]), v[i] - (cy + fy * W[1, i])
        c2 += ru * ru + rv * rv
        res[i, 0], res[i, 1] = ru, rv
        P0, P1 = W[2, i] * fx, W[3, i] * fy
        Pl[0, i], Pl[1, i] = P0, P1
        g0, g1, g2 = G[0, i], G[1, i], G[2, i]
        q = P0 * P0 + P1 * P1
        a = P0 * ru + P1 * rv
        j00 += q * g0 * g0
        j01 += q * g0 * g1
        j02 += q * g0 * g2
        j11 += q * g1 * g1
        j12 += q * g1 * g2
        j22 += q * g2 * g2
        t0 += a * g0
        t1 += a * g1
        t2 += a * g2
    JtJ[0, 0], JtJ[0, 1], JtJ[0, 2] = j00, j01, j02
    JtJ[1, 0], JtJ[1, 1], JtJ[1, 2] = j01, j11, j12
    JtJ[2, 0], JtJ[2, 1], JtJ[2, 2] = j02, j12, j22
    Jtr[0], Jtr[1], Jtr[2] = t0, t1, t2
    return True, c2


@njit(**_JIT)
def _solve3(A, g, lam, out):
    """x of (A + lam diag(A)) x = g by Cramer's rule (estimation's damped 3 x 3 step); False
    when singular or not finite."""
    a, b, c = A[0, 0] * (1.0 + lam), A[0, 1], A[0, 2]
    d, e, f = A[1, 0], A[1, 1] * (1.0 + lam), A[1, 2]
    p, q, r = A[2, 0], A[2, 1], A[2, 2] * (1.0 + lam)
    c0, c1, c2 = e * r - f * q, f * p - d * r, d * q - e * p
    det = a * c0 + b * c1 + c * c2
    if det == 0.0 or not math.isfinite(det):
        return False
    g0, g1, g2 = g[0], g[1], g[2]
    out[0] = (g0 * c0 + b * (f * g2 - g1 * r) + c * (g1 * q - e * g2)) / det
    out[1] = (a * (g1 * r - f * g2) + g0 * c1 + c * (d * g2 - g1 * p)) / det
    out[2] = (a * (e * g2 - g1 * q) + b * (g1 * p - d * g2) + g0 * c2) / det
    return math.isfinite(out[0]) and math.isfinite(out[1]) and math.isfinite(out[2])


@njit(**_JIT)
def _quad3(A, x):
    s = 0.0
    for i in range(3):
        for j in range(3):
            s += x[i] * A[i, j] * x[j]
    return s


@njit(**_JIT)
def lm_solve(h, p3, beams, camera, solver):
    """Levenberg-Marquardt-damped Gauss-Newton, Eq. (27), on (h, p3) in the tangent plane (the
    loop of estimation.solve). Each trial step evaluates the model with its rows at once
    (:func:`_rows`), so an accepted step's rows are the next iteration's normal equations.

    Parameters
    ----------
    h, p3 : the start, m and (3,). beams : (r, l, Rr, Rl, u, v), estimation._Beams' rows: the
    lasers in the camera frame and in world axes (R r, R l), each (3, N), and the measured dots
    u, v (N,) px. camera : (cam, kind, k) of :func:`camera_params`. solver : (w, max_iter,
    tol): the weight 1 / sigma^2, the iteration limit and estimation.solve's step tolerance.

    Returns
    -------
    (status, state, rows): status -1 when the model is undefined at the start (a dot behind
    its laser; nothing else is meaningful then), else 0; state = (h, p3 (3,), iterations,
    converged); rows = (B (3, 2), JtJ (3, 3), Pl (2, N), G (3, N), res (N, 2)) at that state.
    """
    r, l, Rr, Rl, u, v = beams
    cam, kind, k = camera
    w, max_iter, tol = solver
    N = r.shape[1]
    p = p3 / math.sqrt(p3[0] * p3[0] + p3[1] * p3[1] + p3[2] * p3[2])
    # zeros, not empty: where the model is undefined at the start they are returned part-filled
    Pl, G, res = np.zeros((2, N)), np.zeros((3, N)), np.zeros((N, 2))
    Pl2, G2, res2 = np.empty((2, N)), np.empty((3, N)), np.empty((N, 2))
    W = np.empty((4, N))
    JtJ, Jtr, JtJ2, Jtr2 = np.zeros((3, 3)), np.empty(3), np.empty((3, 3)), np.empty(3)
    A, g, dx, p_new = np.empty((3, 3)), np.empty(3), np.empty(3), np.empty(3)
    B = tangent_basis3(p)
    ok, c2 = _rows(h, p, B, r, l, Rr, Rl, u, v, cam, kind, k, Pl, G, res, JtJ, Jtr, W)
    if not ok:
        return -1, (h, p, 0, False), (B, JtJ, Pl, G, res)
    cost = 0.5 * w * c2
    lam = 1e-5
    converged = False
    it = 0
    for it in range(1, max_iter + 1):
        for a in range(3):
            g[a] = w * Jtr[a]
            for b in range(3):
                A[a, b] = w * JtJ[a, b]
        step_ok = False
        h_new, cost_new, B_new = h, cost, B
        for _ in range(30):
            if not _solve3(A, g, lam, dx):
                lam *= 10.0
                continue
            h_new = h + dx[0]
            for a in range(3):
                p_new[a] = p[a] + (B[a, 0] * dx[1] + B[a, 1] * dx[2])
            nn = math.sqrt(p_new[0] * p_new[0] + p_new[1] * p_new[1] + p_new[2] * p_new[2])
            for a in range(3):
                p_new[a] /= nn
            if h_new > 0 and p_new[2] > 0:
                B_new = tangent_basis3(p_new)
                ok, c2 = _rows(h_new, p_new, B_new, r, l, Rr, Rl, u, v, cam, kind, k, Pl2, G2,
                               res2, JtJ2, Jtr2, W)
                if ok:
                    cost_new = 0.5 * w * c2
                    if cost_new <= cost:
                        step_ok = True
                        break
            lam *= 4.0
        if not step_ok:
            # no damped step lowers the cost: a minimum to rounding, provided the full step
            # there is statistically negligible (< 0.1 standard deviation)
            converged = _solve3(A, g, 0.0, dx) and _quad3(A, dx) < 1e-2
            break
        small = (_quad3(A, dx) < 1e-6
                 or (abs(dx[0]) < tol * max(h, 1e-3) and np.hypot(dx[1], dx[2]) < tol))
        rel = (cost - cost_new) <= 1e-15 * max(cost, 1e-300)
        h, cost, B = h_new, cost_new, B_new
        p = p_new.copy()
        Pl, Pl2, G, G2, res, res2 = Pl2, Pl, G2, G, res2, res  # the accepted step's rows
        JtJ, JtJ2, Jtr, Jtr2 = JtJ2, JtJ, Jtr2, Jtr
        lam = max(lam / 3.0, 1e-12)
        if small or rel:
            converged = True
            break
    return 0, (h, p, it, converged), (B, JtJ, Pl, G, res)


@njit(**_JIT)
def solution_rows(h, p3, beams, camera):
    """(B (3, 2), JtJ (3, 3), Pl (2, N), G (3, N), res (N, 2)) at (h, p3): the tangent basis,
    J^T J and the rank-one Jacobian rows and residuals (:func:`_rows`; the model must be
    defined there). beams, camera : as :func:`lm_solve`'s."""
    r, l, Rr, Rl, u, v = beams
    cam, kind, k = camera
    N = r.shape[1]
    B = tangent_basis3(p3)
    Pl, G, res = np.empty((2, N)), np.empty((3, N)), np.empty((N, 2))
    JtJ, Jtr = np.empty((3, 3)), np.empty(3)
    _rows(h, p3, B, r, l, Rr, Rl, u, v, cam, kind, k, Pl, G, res, JtJ, Jtr, np.empty((4, N)))
    return B, JtJ, Pl, G, res


@njit(**_JIT)
def information_ok(info, h):
    """estimation's observability test: the least eigenvalue of S info S, S = diag(h, 1, 1),
    exceeds 1e-10 times the largest, and 0."""
    A = np.empty((3, 3))
    for a in range(3):
        for b in range(3):
            A[a, b] = info[a, b] * (h if a == 0 else 1.0) * (h if b == 0 else 1.0)
    ev = lapack.eigvalsh(A)
    return ev[0] > 1e-10 * ev[2] and ev[0] > 0


@njit(**_JIT)
def covariance_angles3(cov_t, p3, B):
    """estimation.covariance_angles: G cov_t G^T, G = d(h, theta, phi) / d(h, t1, t2) of
    estimation.angles_jacobian; NaN for theta and phi at the pole (p3_1^2 + p3_2^2 < 1e-12)."""
    p1, p2 = p3[0], p3[1]
    st2 = p1 * p1 + p2 * p2
    out = np.full((3, 3), np.nan)
    if st2 < 1e-12:
        out[0, 0] = cov_t[0, 0]
        return out
    st = math.sqrt(st2)
    G = np.zeros((3, 3))
    G[0, 0] = 1.0
    G[1, 1], G[1, 2] = -B[2, 0] / st, -B[2, 1] / st
    G[2, 1], G[2, 2] = (p1 * B[1, 0] - p2 * B[0, 0]) / st2, (p1 * B[1, 1] - p2 * B[0, 1]) / st2
    C = np.zeros((3, 3))
    for a in range(3):
        for b in range(3):
            for c in range(3):
                C[a, b] += G[a, c] * cov_t[c, b]
    for a in range(3):
        for b in range(3):
            acc = 0.0
            for c in range(3):
                acc += C[a, c] * G[b, c]
            out[a, b] = acc
    return out


@njit(**_JIT)
def fit_summary(info, h, p3, B, res, laser, keep, n_lasers):
    """What estimation checks and reports of a gated fit: (info_ok, cov_t (3, 3), cov (3, 3),
    theta, phi, rms, n_kept, n_lasers_used).

    info (3, 3) : H^T W H over (h, t) of the last solve; h, p3 : the fit's state; B (3, 2) :
    the solve's tangent basis; res (M, 2) : its residuals, px; laser (N,), keep (N,) bool : the
    dots' lasers and the dots it kept. info_ok is :func:`information_ok`, cov_t = info^-1
    (LAPACK, as np.linalg.inv), cov = :func:`covariance_angles3`, (theta, phi) =
    :func:`angles3` with phi = 0 at the pole (sin theta < 1e-6), rms over the 2 M residual
    components, and the kept dots and the distinct lasers among them.
    """
    ok = information_ok(info, h)
    cov_t = lapack.inv(info) if ok else np.full((3, 3), np.nan)  # (refused when not ok)
    theta, phi = angles3(p3)
    if math.sin(theta) < 1e-6:
        phi = 0.0
    cov = covariance_angles3(cov_t, p3, B)
    ss = 0.0
    for i in range(res.shape[0]):
        ss += res[i, 0] * res[i, 0] + res[i, 1] * res[i, 1]
    rms = math.sqrt(ss / (2 * res.shape[0])) if res.shape[0] else math.nan
    seen = np.zeros(n_lasers, np.bool_)
    n_kept = 0
    for i in range(len(laser)):
        if keep[i]:
            n_kept += 1
            seen[laser[i]] = True
    n_used = 0
    for j in range(n_lasers):
        if seen[j]:
            n_used += 1
    return ok, cov_t, cov, theta, phi, rms, n_kept, n_used
