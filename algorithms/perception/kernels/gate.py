"""The estimator's robustness per round: beam terms, noise and drift scales, the annealed dot
gate and the laser group test."""
from __future__ import annotations

import math

import numpy as np

from ._jit import _JIT, njit
from .gauss_newton import _solve3
from .select import median

__all__ = ["beam_terms", "group_test", "noise_scale", "drift_scale", "annealed_keep", "gate_round"]


@njit(**_JIT)
def beam_terms(Pl, G, res):
    """estimation._beam_terms: along, across (N,), ok (N,) and g (3, N) from the rank-one
    Jacobian J_i = Pl_i G_i^T and the residuals (N, 2)."""
    N = Pl.shape[1]
    along, across, ok, g = np.empty(N), np.empty(N), np.empty(N, np.bool_), np.empty((3, N))
    for i in range(N):
        nP = math.sqrt(Pl[0, i] * Pl[0, i] + Pl[1, i] * Pl[1, i])
        o = nP * abs(G[0, i]) > 0
        ok[i] = o
        f = (1.0 if G[0, i] > 0 else -1.0) / nP if o else 0.0
        u0, u1 = Pl[0, i] * f, Pl[1, i] * f
        ru, rv = res[i, 0], res[i, 1]
        along[i] = ru * u0 + rv * u1
        across[i] = rv * u0 - ru * u1
        fn = f * nP * nP
        g[0, i], g[1, i], g[2, i] = fn * G[0, i], fn * G[1, i], fn * G[2, i]
    return along, across, ok, g


@njit(**_JIT)
def group_test(a, g, laser, n_lasers, scale_px, h):
    """estimation._group_test (laser_group_test from the along-beam residuals a (N,) and the
    rows g (3, N)): (T, m, share), each (n_lasers,). The 3 x 3 systems are solved by Cramer's
    rule (:func:`_solve3`; the testable ones are well conditioned by the test before them)."""
    w = 1.0 / (scale_px * scale_px)
    Gj = np.zeros((n_lasers, 3, 3))
    ga, sg = np.zeros((n_lasers, 3)), np.zeros((n_lasers, 3))
    aa, m, sa = np.zeros(n_lasers), np.zeros(n_lasers), np.zeros(n_lasers)
    for i in range(len(a)):
        j = laser[i]
        ai = a[i]
        for p in range(3):
            gp = g[p, i]
            for q in range(3):
                Gj[j, p, q] += gp * g[q, i]
            ga[j, p] += gp * ai
            sg[j, p] += gp
        aa[j] += ai * ai
        m[j] += 1.0
        sa[j] += ai
    Gs = np.zeros((3, 3))
    for j in range(n_lasers):
        Gs += Gj[j]
    S = np.array([h, 1.0, 1.0])
    tr = 0.0
    for p in range(3):
        tr += Gs[p, p] * S[p] * S[p]
    T = np.full(n_lasers, np.nan)
    share = np.full(n_lasers, np.nan)
    Gm = np.empty((3, 3))
    delta, Gd, Ginv_c, c = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    for j in range(n_lasers):
        if not m[j] > 0:
            continue
        for p in range(3):
            for q in range(3):
                Gm[p, q] = Gs[p, q] - Gj[j, p, q]
        # testable: the least eigenvalue of S Gm S exceeds 1e-9 trace(S G S), i.e.
        # S Gm S - 1e-9 trace I is positive definite (its leading minors are positive)
        tau = 1e-9 * tr
        m00 = Gm[0, 0] * S[0] * S[0] - tau
        m01, m02 = Gm[0, 1] * S[0] * S[1], Gm[0, 2] * S[0] * S[2]
        m11, m12 = Gm[1, 1] * S[1] * S[1] - tau, Gm[1, 2] * S[1] * S[2]
        m22 = Gm[2, 2] * S[2] * S[2] - tau
        minor2 = m00 * m11 - m01 * m01
        det = m00 * (m11 * m22 - m12 * m12) - m01 * (m01 * m22 - m12 * m02) \
            + m02 * (m01 * m12 - m11 * m02)
        if not (m00 > 0 and minor2 > 0 and det > 0):
            continue
        # delta_j = -(A - A_j)^{-1} b_j; with e = a - g.delta_j on laser j's dots:
        # c_j = sum g e = ga - Gj delta,  e.e = aa - 2 delta.ga + delta^T Gj delta
        if not _solve3(Gm, ga[j], 0.0, delta):
            continue
        for p in range(3):
            delta[p] = -delta[p]
        for p in range(3):
            Gd[p] = Gj[j, p, 0] * delta[0] + Gj[j, p, 1] * delta[1] + Gj[j, p, 2] * delta[2]
            c[p] = ga[j, p] - Gd[p]
        ee = aa[j] - 2.0 * (delta[0] * ga[j, 0] + delta[1] * ga[j, 1] + delta[2] * ga[j, 2]) \
            + (delta[0] * Gd[0] + delta[1] * Gd[1] + delta[2] * Gd[2])
        if not _solve3(Gs, c, 0.0, Ginv_c):
            continue
        T[j] = w * (ee - (c[0] * Ginv_c[0] + c[1] * Ginv_c[1] + c[2] * Ginv_c[2]))
        se = sa[j] - (sg[j, 0] * delta[0] + sg[j, 1] * delta[1] + sg[j, 2] * delta[2])
        share[j] = se * se / max(m[j] * ee, 1e-300)
    return T, m, share


# --------------------------------------------------------------------------- the dot gate
#: median of the distance of a 2-D unit Gaussian from its mean (Rayleigh): sqrt(2 ln 2)
_RAYLEIGH_MEDIAN = math.sqrt(2.0 * math.log(2.0))


#: what np.nan_to_num makes of +inf
_DBL_MAX = float(np.finfo(np.float64).max)


@njit(**_JIT)
def _sum_sq_over(x, ok, scale):
    """(count, sum (x / scale)^2) over the entries where ``ok``."""
    n, ss = 0, 0.0
    for i in range(len(x)):
        if ok[i]:
            n += 1
            q = x[i] / scale
            ss += q * q
    return n, ss


@njit(**_JIT)
def noise_scale(across, ok, sigma_px, chi2_isf, mad_to_sigma):
    """estimation.noise_scale from the across-beam components (N,) and ok (N,): sigma_px while
    sum (across / sigma_px)^2 over the ok dots is within ``chi2_isf[count]`` (the chi-square
    quantile table of estimation._chi2_table, p 1e-3), else max(sigma_px, mad_to_sigma *
    median |across|)."""
    n, ss = _sum_sq_over(across, ok, sigma_px)
    if n == 0 or ss <= chi2_isf[n]:
        return sigma_px
    a = np.empty(n)
    t = 0
    for i in range(len(across)):
        if ok[i]:
            a[t] = abs(across[i])
            t += 1
    m = mad_to_sigma * median(a)
    return m if m > sigma_px else sigma_px


@njit(**_JIT)
def drift_scale(along, ok, laser, n_lasers, scale_px, chi2_isf, mad_to_sigma):
    """estimation.drift_scale from the along-beam components (N,), ok (N,) and the lasers (N,)
    (< n_lasers): 0 while sum (along / scale_px)^2 over the ok dots is within
    ``chi2_isf[count - 3]``, else the median over lasers with 3 or more ok dots of
    mad_to_sigma * median |a - median a| of their along-beam components a."""
    n, ss = _sum_sq_over(along, ok, scale_px)
    if n <= 3 or ss <= chi2_isf[n - 3]:
        return 0.0
    cnt = np.zeros(n_lasers, np.int64)
    for i in range(len(along)):
        if ok[i]:
            cnt[laser[i]] += 1
    mads = np.empty(n_lasers)
    n_mads = 0
    for j in range(n_lasers):
        if cnt[j] < 3:
            continue
        a = np.empty(cnt[j])
        t = 0
        for i in range(len(along)):
            if ok[i] and laser[i] == j:
                a[t] = along[i]
                t += 1
        a = np.abs(a - median(a))
        mads[n_mads] = mad_to_sigma * median(a)
        n_mads += 1
    return median(mads[:n_mads]) if n_mads else 0.0


@njit(**_JIT)
def annealed_keep(d, keep, excluded_dot, gate_sigma):
    """estimation's annealed gate: (new_keep (N,) bool, count), the dots with d <= gate_sigma
    max(1, spread) and not excluded, spread = median(d[keep]) / sqrt(2 ln 2) (per axis)."""
    N = len(d)
    n_keep = 0
    for i in range(N):
        if keep[i]:
            n_keep += 1
    dk = np.empty(n_keep)
    t = 0
    for i in range(N):
        if keep[i]:
            dk[t] = d[i]
            t += 1
    spread = median(dk) / _RAYLEIGH_MEDIAN if n_keep else math.nan
    gate = gate_sigma * (spread if spread > 1.0 else 1.0)
    out = np.empty(N, np.bool_)
    n_new = 0
    for i in range(N):
        out[i] = d[i] <= gate and not excluded_dot[i]
        if out[i]:
            n_new += 1
    return out, n_new


@njit(**_JIT)
def gate_round(h, Pl, G, res, res_all, t_all, laser, keep, excluded, gate):
    """One round of estimation._gated_fit after a solve, Eq. (27), over the kept dots: their
    beam terms (:func:`beam_terms`), the noise and drift scales (:func:`noise_scale`,
    :func:`drift_scale`; sigma_px and 0 when ``cluttered``), every dot's gate distance, the
    annealed gate (:func:`annealed_keep`) and, when it keeps the same dots, the laser group
    test (:func:`group_test`) against its thresholds.

    Parameters
    ----------
    h : altitude of the solve, m. Pl (2, M), G (3, M), res (M, 2) : the solve's rank-one
    Jacobian factors and residuals over the M kept dots. res_all (N, 2) : residuals of all N
    dots (NaN behind a laser). t_all (N, 2) : d(u, v)/dh of all dots, or (0, 2): then, when
    every dot is kept, G_0 Pl (the same rows). laser (N,), keep (N,) bool, excluded (n,) bool :
    the dots' lasers, the dots of the solve and the lasers rejected as a group.
    gate : (sigma_px, cluttered, gate_sigma, chi2_isf, mad_to_sigma, group_isf, group_effect,
    group_share), estimation._gate_params: the stated noise, px; whether the frames are
    cluttered; the gate in noise scales; the chi-square quantile tables by degrees of freedom
    at p = 1e-3 and at estimation.GROUP_P; MAD_TO_SIGMA; GROUP_EFFECT and GROUP_OFFSET_SHARE.

    Returns
    -------
    (status, scale, drift, new_keep (N,), n_new, stable, worst): status 1 when the
    anisotropic gate (drift > scale) needs ``t_all`` and none was given (the rest is then not
    filled in), else 0; new_keep: the dots whose distance in noise scales passes the annealed
    gate; stable: new_keep equals keep; worst: of the lasers failing the group test (only
    tested when stable with 3 or more dots), the one of the largest T / threshold (the first
    of equals), -1 when none fails.
    """
    sigma_px, cluttered, gate_sigma, chi2_isf, mad_to_sigma, group_isf, group_effect, \
        group_share = gate
    N, n = len(laser), len(excluded)
    M = Pl.shape[1]
    along, across, ok, g = beam_terms(Pl, G, res)
    sub_laser = np.empty(M, np.int64)
    t = 0
    for i in range(N):
        if keep[i]:
            sub_laser[t] = laser[i]
            t += 1
    if cluttered:
        scale, drift = sigma_px, 0.0
    else:
        scale = noise_scale(across, ok, sigma_px, chi2_isf, mad_to_sigma)
        drift = drift_scale(along, ok, sub_laser, n, scale, chi2_isf, mad_to_sigma)
    d = np.empty(N)
    if drift > scale:  # along the beams, the gate allows the vehicle's vertical drift
        if t_all.shape[0] != N and M != N:
            return 1, scale, drift, keep, 0, False, -1
        for i in range(N):
            if t_all.shape[0] == N:
                t0, t1 = t_all[i, 0], t_all[i, 1]
            else:
                t0, t1 = G[0, i] * Pl[0, i], G[0, i] * Pl[1, i]
            nt = np.hypot(t0, t1)
            f = 1.0 / nt if nt > 0 else 1.0
            u0, u1 = t0 * f, t1 * f
            ru, rv = res_all[i, 0], res_all[i, 1]
            al, ac = ru * u0 + rv * u1, rv * u0 - ru * u1
            qa, ql = ac / scale, al / drift
            q = qa * qa + ql * ql
            d[i] = math.sqrt(math.inf if math.isnan(q) else min(q, _DBL_MAX))
    else:
        for i in range(N):
            q = res_all[i, 0] * res_all[i, 0] + res_all[i, 1] * res_all[i, 1]
            if math.isnan(q):
                q = math.inf
            elif q == math.inf:
                q = _DBL_MAX  # np.nan_to_num's posinf
            d[i] = math.sqrt(q) / scale
    excluded_dot = np.empty(N, np.bool_)
    for i in range(N):
        excluded_dot[i] = excluded[laser[i]]
    new_keep, n_new = annealed_keep(d, keep, excluded_dot, gate_sigma)
    stable = True
    for i in range(N):
        if new_keep[i] != keep[i]:
            stable = False
            break
    worst = -1
    if stable and n_new >= 3:
        T, m, share = group_test(along, g, sub_laser, n, scale, h)
        best = -math.inf
        for j in range(n):
            thr = group_isf[max(int(m[j]), 1)]
            if T[j] > thr and T[j] > group_effect * m[j] and share[j] > group_share:
                if T[j] / thr > best:
                    best, worst = T[j] / thr, j
    return 0, scale, drift, new_keep, n_new, stable, worst
