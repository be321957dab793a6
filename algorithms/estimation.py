"""Altitude and ground-plane estimate from laser dots, Sec. III.C.2, Eqs. (24)-(27).

The batch estimator minimises J = 1/2 dy^T W dy, Eq. (19), with W = I / sigma^2 (sigma: pixel
noise, px) over the dots of m frames, by Gauss-Newton, Eq. (27), with Levenberg-Marquardt damping
so that no step can increase the cost.

Parameterisation. The paper's state is x = (h, theta, phi), Eq. (25), with p3 from Eq. (24). Near
theta = 0 (level ground, the common case) phi is undefined and d p3/d phi -> 0, so H^T W H of Eq.
(27) becomes singular. The iteration therefore works on (h, p3) with p3 on the unit sphere,
updated in the plane tangent to the current p3: p3 <- normalise(p3 + B t), B (3, 2) orthonormal
and perpendicular to p3. That is non-singular everywhere. At the end the covariance
(H^T W H)^{-1} over (h, t) is mapped to (h, theta, phi) by the Jacobian of Eq. (24)'s inverse;
at the pole (sin theta < 1e-6) phi is reported as 0 and the theta and phi rows and columns of
that covariance are NaN (the tangent-plane covariance stays finite and is reported too).

Start. No guess is needed: each labelled dot is triangulated as the closest point of its camera
ray and its laser beam, the points are rotated to world axes with R, and a plane is fitted by SVD;
its normal (pointing down) is p3 and h follows from p3 . c = h p3_3 for the centroid c.

Robustness. After convergence, dots whose residual exceeds the gate are dropped and the fit
repeated from the current estimate, until the set of kept dots no longer changes. The gate is
``gate_sigma`` sigma (a chi-square gate with 2 degrees of freedom), with sigma replaced by the
robust spread of the residuals (median-based) while that is larger: a fit pulled by gross outliers first drops only the
grossest, and data noisier than the stated sigma is not thrown away wholesale. If fewer than half
of the dots survive, no plane fits them (NoAnswer). The covariance uses the stated sigma; an
``rms_px`` well above ``sigma_px`` says the stated sigma is too small.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .errors import BadInput, NoAnswer
from .frames import angles_from_p3
from .geometry import fit_plane, predict_dots, triangulate
from .io import MeasurementFrame, Rig

#: 2-dof chi-square gate at a false-rejection rate of 1e-4: sqrt(-2 ln 1e-4) sigma.
GATE_SIGMA = float(np.sqrt(-2.0 * np.log(1e-4)))


@dataclass(frozen=True, eq=False)
class LabelledDots:
    """Dots with known lasers, flattened over frames.

    Attributes
    ----------
    R : (N, 3, 3) attitude of each dot's frame.
    uv : (N, 2) measured pixel coordinates, px.
    laser : (N,) laser index.
    frame : (N,) index of the dot's frame in the input sequence.
    """

    R: np.ndarray
    uv: np.ndarray
    laser: np.ndarray
    frame: np.ndarray

    @property
    def n(self) -> int:
        return len(self.laser)

    @classmethod
    def from_frames(cls, frames: Sequence[MeasurementFrame]) -> "LabelledDots":
        """The labelled dots of ``frames`` (dots with ``laser == -1`` are left out)."""
        if not frames:
            return cls(np.zeros((0, 3, 3)), np.zeros((0, 2)), np.zeros(0, int), np.zeros(0, int))
        counts = np.array([len(f.laser) for f in frames])
        lab = np.concatenate([f.laser for f in frames]).astype(int)
        uv = np.concatenate([f.uv for f in frames]).reshape(-1, 2)
        fi = np.repeat(np.arange(len(frames)), counts)
        keep = lab >= 0
        R = np.stack([f.R for f in frames])[fi[keep]]
        return cls(R, uv[keep], lab[keep], fi[keep])

    def subset(self, keep: np.ndarray) -> "LabelledDots":
        return LabelledDots(self.R[keep], self.uv[keep], self.laser[keep], self.frame[keep])


@dataclass(frozen=True, eq=False)
class Estimate:
    """Result of :func:`estimate`.

    Attributes
    ----------
    h : altitude of the camera above the plane along e3, m.
    p3 : (3,) unit downward ground normal, world frame.
    theta, phi : Eq. (24) angles of p3, rad (phi = 0 at the pole).
    covariance : (3, 3) (H^T W H)^{-1} over (h, theta, phi) in (m, rad, rad); NaN rows/columns
        for theta and phi at the pole (see the module docstring).
    covariance_tangent : (3, 3) the same over (h, t1, t2), t the tangent-plane rotation of p3
        along ``tangent_basis`` (m, rad, rad); always finite.
    tangent_basis : (3, 2) orthonormal basis B of the plane perpendicular to p3.
    rms_px : RMS of the 2 N residual components of the kept dots, px.
    iterations : Gauss-Newton iterations, summed over the re-solves.
    converged : the last solve met the step tolerance.
    dots_used, dots_rejected : kept dots, and dots dropped by the gate or by association.
    residuals : (N, 2) measured minus predicted (u, v) of every labelled dot, px (after the final
        fit; NaN where the model is undefined).
    used : (N,) which labelled dots were kept.
    dots : the labelled dots the fit saw (from the input labels or from association).
    """

    h: float
    p3: np.ndarray
    theta: float
    phi: float
    covariance: np.ndarray
    covariance_tangent: np.ndarray
    tangent_basis: np.ndarray
    rms_px: float
    iterations: int
    converged: bool
    dots_used: int
    dots_rejected: int
    residuals: np.ndarray
    used: np.ndarray
    dots: LabelledDots

    @property
    def x(self) -> np.ndarray:
        """The paper's state (h, theta, phi), Eq. (25)."""
        return np.array([self.h, self.theta, self.phi])


# --------------------------------------------------------------------------- pieces
def tangent_basis(p3: np.ndarray) -> np.ndarray:
    """Orthonormal (3, 2) basis of the plane perpendicular to unit p3.

    Away from the pole it is (d p3/d theta, d p3/d phi / sin theta) of Eq. (24); near the pole it
    is the limit along phi = 0, i.e. (e1, e2) at p3 = e3.
    """
    theta, phi = angles_from_p3(p3)
    st = np.sin(theta)
    if st > 1e-6:
        ct, sp, cp = np.cos(theta), np.sin(phi), np.cos(phi)
        return np.array([[ct * cp, -sp], [ct * sp, cp], [-st, 0.0]])
    b1 = np.array([1.0, 0.0, 0.0]) - p3[0] * p3
    b1 /= np.linalg.norm(b1)
    return np.column_stack([b1, np.cross(p3, b1)])


def initial_guess(rig: Rig, dots: LabelledDots) -> tuple[float, np.ndarray]:
    """Closed-form start (h, p3): triangulate every dot, fit a plane (see module docstring).

    Falls back to level ground (p3 = e3, h = median depth along e3) when the points do not span
    a plane.
    """
    X = triangulate(rig, dots.uv, dots.laser)  # camera frame
    Pw = np.einsum("nij,nj->ni", dots.R, X)
    fit = fit_plane(Pw)
    if fit is not None:
        return fit
    h = float(np.median(Pw[:, 2]))
    if not h > 0:
        raise NoAnswer("no plane fits the dots: they do not lie below the camera")
    return h, np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True, eq=False)
class _Solve:
    h: float
    p3: np.ndarray
    info: np.ndarray  # (3, 3) J^T J / sigma^2 over (h, t) at the solution
    B: np.ndarray
    res: np.ndarray  # (N, 2)
    iterations: int
    converged: bool


def _residuals(rig: Rig, h, p3, r, l, Rr, Rl, uv, jac):
    pred = predict_dots(rig.camera, h, p3, None, r, l, jac=jac, Rr=Rr, Rl=Rl)
    return pred, uv - pred.uv


def _jacobian(pred, B: np.ndarray) -> np.ndarray:
    """(2N, 3) d(u, v)/d(h, t) with t the tangent-plane coordinates of p3 along B."""
    N = len(pred.uv)
    J = np.empty((N, 2, 3))
    J[:, :, 0] = pred.duv_dh
    J[:, :, 1:] = pred.duv_dp3 @ B
    return J.reshape(-1, 3)


def solve(rig: Rig, dots: LabelledDots, h0: float, p30: np.ndarray, sigma_px: float = 0.3,
          max_iter: int = 50, tol: float = 1e-9) -> _Solve:
    """Levenberg-Marquardt-damped Gauss-Newton, Eq. (27), on (h, p3) in the tangent plane.

    Parameters
    ----------
    dots : labelled dots (N >= 3).
    h0, p30 : start, m and unit (3,).
    sigma_px : pixel noise; W = I / sigma^2.
    tol : stop when |dh| / h and |dt| (rad) of an accepted step both fall below it, or when
        the step is below 1e-3 standard deviations (dx^T H^T W H dx < 1e-6).
    """
    r, l = rig.r[dots.laser], rig.l[dots.laser]
    uv = dots.uv
    Rr = np.einsum("nij,nj->ni", dots.R, r)  # fixed over the iteration
    Rl = np.einsum("nij,nj->ni", dots.R, l)
    w = 1.0 / sigma_px**2
    h, p3 = float(h0), np.asarray(p30, float) / np.linalg.norm(p30)
    pred, res = _residuals(rig, h, p3, r, l, Rr, Rl, uv, True)
    if not np.all(pred.front):
        # start outside the model's domain (dot behind a laser): level ground at the median depth
        h, p3 = float(np.median(pred.rho[:, 2])) if np.any(pred.front) else 1.0, np.array([0, 0, 1.0])
        pred, res = _residuals(rig, h, p3, r, l, Rr, Rl, uv, True)
        if not np.all(pred.front):
            raise NoAnswer("no plane start puts every dot ahead of its laser")
    cost = 0.5 * w * float(np.sum(res * res))
    lam = 1e-5
    converged = False
    it = 0
    for it in range(1, max_iter + 1):
        B = tangent_basis(p3)
        J = _jacobian(pred, B)
        A = w * (J.T @ J)
        g = w * (J.T @ res.reshape(-1))
        step_ok = False
        for _ in range(30):
            Ad = A + lam * np.diag(np.diag(A))
            try:
                dx = np.linalg.solve(Ad, g)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            h_new = h + dx[0]
            p3_new = p3 + B @ dx[1:]
            p3_new /= np.linalg.norm(p3_new)
            if h_new > 0 and p3_new[2] > 0:
                pred_new, res_new = _residuals(rig, h_new, p3_new, r, l, Rr, Rl, uv, True)
                if np.all(pred_new.front):
                    cost_new = 0.5 * w * float(np.sum(res_new * res_new))
                    if cost_new <= cost:
                        step_ok = True
                        break
            lam *= 4.0
        if not step_ok:
            # No damped step lowers the cost: a minimum to rounding error, provided the full
            # Gauss-Newton step there is statistically negligible (< 0.1 standard deviation).
            try:
                dx0 = np.linalg.solve(A, g)
                converged = bool(dx0 @ A @ dx0 < 1e-2)
            except np.linalg.LinAlgError:
                converged = False
            break
        # stop when the step is negligible against the estimate's own spread (dx^T A dx is
        # its squared length in standard deviations), or below ``tol`` in absolute terms
        small = (float(dx @ A @ dx) < 1e-6
                 or (abs(dx[0]) < tol * max(h, 1e-3) and np.linalg.norm(dx[1:]) < tol))
        rel = (cost - cost_new) <= 1e-15 * max(cost, 1e-300)
        h, p3, pred, res, cost = h_new, p3_new, pred_new, res_new, cost_new
        lam = max(lam / 3.0, 1e-12)
        if small or rel:
            converged = True
            break
    B = tangent_basis(p3)
    J = _jacobian(pred, B)
    return _Solve(h, p3, w * (J.T @ J), B, res, it, converged)


def sol_rms(sol: "_Solve") -> float:
    """RMS of the residual components of a solve, px."""
    return float(np.sqrt(np.mean(sol.res**2)))


def _information_ok(info: np.ndarray, h: float) -> bool:
    """The geometry is observable: (H^T W H) is well conditioned once h is scaled to 1."""
    S = np.diag([h, 1.0, 1.0])
    ev = np.linalg.eigvalsh(S @ info @ S)
    return bool(ev[0] > 1e-10 * ev[-1] and ev[0] > 0)


def covariance_angles(cov_t: np.ndarray, p3: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Map the (h, t1, t2) covariance to (h, theta, phi) through Eq. (24)'s inverse.

    d theta = -d p3_3 / sin theta and d phi = (p3_1 d p3_2 - p3_2 d p3_1) / sin^2 theta with
    d p3 = B dt; NaN for theta and phi at the pole (sin theta < 1e-6).
    """
    st2 = p3[0] ** 2 + p3[1] ** 2
    G = np.eye(3)
    if st2 < 1e-12:
        out = np.full((3, 3), np.nan)
        out[0, 0] = cov_t[0, 0]
        return out
    st = np.sqrt(st2)
    dtheta = np.array([0.0, 0.0, -1.0 / st]) @ B
    dphi = np.array([-p3[1], p3[0], 0.0]) / st2 @ B
    G[1, 1:], G[2, 1:] = dtheta, dphi
    return G @ cov_t @ G.T


# --------------------------------------------------------------------------- the estimator
def estimate_labelled(rig: Rig, dots: LabelledDots, sigma_px: float = 0.3,
                      gate_sigma: float = GATE_SIGMA, max_iter: int = 50,
                      start: tuple[float, np.ndarray] | None = None,
                      rejected_before: int = 0) -> Estimate:
    """Estimate (h, p3) from labelled dots, with the chi-square gate (module docstring).

    Parameters
    ----------
    rig : calibrated rig.
    dots : labelled dots.
    sigma_px : pixel noise sigma, px (W = I / sigma^2).
    gate_sigma : residual gate in units of sigma (inf: keep every dot).
    start : optional (h, p3) start; default the closed-form start.
    rejected_before : dots already dropped upstream (association), added to ``dots_rejected``.

    Raises
    ------
    NoAnswer : fewer than 3 dots, unobservable geometry, no convergence, or fewer than half of
        the dots (or 3) within the gate (no plane fits them).
    BadInput : a laser index beyond the rig.
    """
    if not sigma_px > 0:
        raise ValueError("sigma_px must be positive")
    if dots.n < 3:
        raise NoAnswer(f"too few dots: {dots.n} labelled dot(s), need at least 3")
    if dots.laser.max() >= rig.n:
        raise BadInput(f"laser index {int(dots.laser.max())} but the rig has {rig.n} lasers",
                       field="laser")
    h, p3 = start if start is not None else initial_guess(rig, dots)
    keep = np.ones(dots.n, bool)
    iterations = 0
    for _ in range(20):
        solved_keep = keep
        sub = dots if keep.all() else dots.subset(keep)
        if sub.n < 3:
            raise NoAnswer(f"too few dots after rejecting outliers: {sub.n} left, need at least 3")
        sol = solve(rig, sub, h, p3, sigma_px, max_iter)
        iterations += sol.iterations
        h, p3 = sol.h, sol.p3
        if keep.all():
            res_all = sol.res
        else:
            pred = predict_dots(rig.camera, h, p3, dots.R, rig.r[dots.laser], rig.l[dots.laser])
            res_all = np.where(pred.front[:, None], dots.uv - pred.uv, np.nan)
        d = np.sqrt(np.nan_to_num(np.sum(res_all**2, -1), nan=np.inf)) / sigma_px
        # Annealed gate: a fit pulled by gross outliers has a wide robust spread, so only the
        # grossest go first; the gate shrinks to gate_sigma as the fit recovers.
        spread = np.median(d[keep]) / np.sqrt(2.0 * np.log(2.0))  # per-axis, from the 2-D median
        new_keep = d <= gate_sigma * max(1.0, spread)
        if new_keep.sum() < 3:
            break
        if np.array_equal(new_keep, keep):
            break
        keep = new_keep
    keep = solved_keep  # the set the last solve used
    if keep.sum() < max(3, 0.5 * dots.n):
        raise NoAnswer(f"no plane fits the dots: rms {sol_rms(sol):.3g} px, "
                       f"{int(keep.sum())} of {dots.n} dots within the gate")
    if not _information_ok(sol.info, h):
        raise NoAnswer(f"unobservable geometry: the {int(keep.sum())} dot(s) do not determine "
                       "the altitude and both inclination angles")
    if not sol.converged:
        raise NoAnswer(f"Gauss-Newton did not converge in {max_iter} iterations")
    cov_t = np.linalg.inv(sol.info)
    theta, phi = angles_from_p3(p3)
    theta, phi = float(theta), float(phi)
    if np.sin(theta) < 1e-6:
        phi = 0.0
    rms = float(np.sqrt(np.mean(sol.res**2)))
    return Estimate(h=h, p3=p3, theta=theta, phi=phi,
                    covariance=covariance_angles(cov_t, p3, sol.B), covariance_tangent=cov_t,
                    tangent_basis=sol.B, rms_px=rms, iterations=iterations,
                    converged=sol.converged, dots_used=int(keep.sum()),
                    dots_rejected=int((~keep).sum()) + rejected_before, residuals=res_all,
                    used=keep, dots=dots)


def estimate(frames: Sequence[MeasurementFrame], rig: Rig, sigma_px: float = 0.3,
             gate_sigma: float = GATE_SIGMA, max_iter: int = 50, seed: int = 0) -> Estimate:
    """Altitude and ground plane from the dots of ``frames``, Eqs. (24)-(27).

    When every dot is labelled the labels are used; otherwise the dots are first associated with
    lasers by :func:`algorithms.association.associate` (known labels are kept as constraints),
    which also rejects spurious blobs.

    Parameters
    ----------
    frames : measurement frames (attitude R and dots each).
    rig : calibrated rig.
    sigma_px : pixel noise sigma, px.
    gate_sigma : chi-square residual gate in sigma.
    seed : seed of the association's random sampling (the result is deterministic for a seed).

    Raises
    ------
    NoAnswer : too few dots, unobservable geometry, no convergence or no consistent association.
    """
    labels = np.concatenate([f.laser for f in frames]) if frames else np.zeros(0, int)
    if len(labels) < 3:
        raise NoAnswer(f"too few dots: {len(labels)} in {len(frames)} frame(s), need at least 3")
    if np.all(labels >= 0):
        return estimate_labelled(rig, LabelledDots.from_frames(frames), sigma_px, gate_sigma,
                                 max_iter)
    from .association import assign_to_plane, associate

    assoc = associate(frames, rig, sigma_px=sigma_px, seed=seed)
    est = estimate_labelled(rig, LabelledDots.from_frames(assoc.frames), sigma_px, gate_sigma,
                            max_iter, start=assoc.start, rejected_before=assoc.rejected)
    # Re-check the association against the fitted plane, which predicts the dots better than
    # the association's own SVD plane; refit if it finds more dots.
    gate = max(1.5, 6.0 * sigma_px, 6.0 * est.rms_px)
    again = assign_to_plane(frames, rig, est.h, est.p3, gate)
    n_again = sum(len(f.laser) for f in again.frames)
    if n_again > est.dots_used:
        est2 = estimate_labelled(rig, LabelledDots.from_frames(again.frames), sigma_px,
                                 gate_sigma, max_iter, start=(est.h, est.p3),
                                 rejected_before=again.rejected)
        if est2.dots_used > est.dots_used:
            return est2
    return est
