"""The camera and beam model of Eqs. (13)-(16) per dot (OpenCV pinhole with radial-tangential
or fisheye lens), inlined into the loops that need it, and the tangent basis of p3 (Eq. 24)."""
from __future__ import annotations

import functools
import math

import numpy as np

from ._jit import _INLINE, _JIT, njit

__all__ = ["camera_params", "project_rows", "angles3", "tangent_basis3"]


@functools.lru_cache(maxsize=64)
def camera_params(camera) -> tuple[np.ndarray, int, np.ndarray]:
    """(cam (6,), kind, k (5,)) of a :class:`laserbench.algorithms.core.io.Camera` (cached per
    camera: it is frozen and hashable)."""
    cam = np.array([camera.fx, camera.fy, camera.cx, camera.cy, camera.width, camera.height],
                   float)
    kind = 2 if camera.fisheye else (1 if camera.has_distortion else 0)
    k = np.zeros(5)
    k[:len(camera.distortion)] = camera.distortion
    cam.setflags(write=False)
    k.setflags(write=False)
    return cam, kind, k


# --------------------------------------------------------------------------- lens models
@njit(**_INLINE)
def _distort(kind, k, x, y):
    """geometry.distort at one point: (x_d, y_d)."""
    if kind == 0:
        return x, y
    if kind == 1:  # OpenCV radial-tangential (geometry._model_terms)
        k1, k2, p1, p2, k3 = k[0], k[1], k[2], k[3], k[4]
        r2 = x * x + y * y
        radial = 1 + k1 * r2 + k2 * (r2 * r2) + k3 * (r2 * (r2 * r2))  # x ** n as numba: core.jit
        return (x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
                y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y)
    # OpenCV fisheye (fisheye.distort)
    r = np.hypot(x, y)  # libm's, as numba's math.hypot (Python's own differs)
    th = math.atan(r)
    t2 = th * th
    td = th * (1.0 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))))
    s = td / r if r > 1e-12 else 1.0
    return s * x, s * y


@njit(**_INLINE)
def _distort_jac(kind, k, x, y):
    """geometry.distortion_jacobian at one point: (D00, D01, D11) (D10 = D01)."""
    if kind == 1:
        k1, k2, p1, p2, k3 = k[0], k[1], k[2], k[3], k[4]
        r2 = x * x + y * y
        rad = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        drad = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
        return (rad + 2.0 * x * x * drad + 2.0 * p1 * y + 6.0 * p2 * x,
                2.0 * x * y * drad + 2.0 * p1 * x + 2.0 * p2 * y,
                rad + 2.0 * y * y * drad + 6.0 * p1 * y + 2.0 * p2 * x)
    # fisheye.jacobian
    r = np.hypot(x, y)  # libm's, as numba's math.hypot (Python's own differs)
    th = math.atan(r)
    t2 = th * th
    td = th * (1.0 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))))
    dtd = 1.0 + t2 * (3.0 * k[0] + t2 * (5.0 * k[1] + t2 * (7.0 * k[2] + t2 * 9.0 * k[3])))
    if r < 1e-6:
        s, dsr = 1.0, 2.0 * (k[0] - 1.0 / 3.0)
    else:
        s, dsr = td / r, (dtd / (1.0 + r * r) * r - td) / (r * (r * r))
    return s + dsr * x * x, dsr * x * y, s + dsr * y * y


# --------------------------------------------------------------------------- Eqs. (13)-(16)
@njit(**_INLINE)
def _dot(h, p0, p1, p2, r0, r1, r2, l0, l1, l2, Rr0, Rr1, Rr2, Rl0, Rl1, Rl2, cam, kind, k):
    """Eqs. (13)-(16) for one dot and one plane (h, p3 = (p0, p1, p2)): (front, s, u, v, on
    image); where not front, (u, v) is the projection of (0, 0, 1), as in predict_dots."""
    alpha = p0 * Rl0 + p1 * Rl1 + p2 * Rl2  # Eq. (16): alpha = (R l) . p3
    beta = h * p2 - (p0 * Rr0 + p1 * Rr1 + p2 * Rr2)
    s = beta / alpha
    z = r2 + s * l2  # Eq. (13): rho = r + s l
    front = s > 0 and z > 1e-9 and s < math.inf
    if not front:
        x, y = 0.0, 0.0
    else:
        iz = 1.0 / z
        x, y = (r0 + s * l0) * iz, (r1 + s * l1) * iz
    if kind != 0:
        x, y = _distort(kind, k, x, y)
    u, v = cam[2] + cam[0] * x, cam[3] + cam[1] * y
    on = u >= -0.5 and u <= cam[4] - 0.5 and v >= -0.5 and v <= cam[5] - 0.5
    return front, s, u, v, on


@njit(**_INLINE)
def _constants(cam, k):
    """The packed camera (6,) and lens coefficients (5,) as tuples, for the per-dot helpers:
    held in registers through a loop (array elements would be re-read at every dot, the
    compiler not knowing that the outputs do not overlap them)."""
    return (cam[0], cam[1], cam[2], cam[3], cam[4], cam[5]), (k[0], k[1], k[2], k[3], k[4])


@njit(**_INLINE)
def _dot_row(h, p0, p1, p2, q, r, l, Rr, Rl, cam, kind, k):
    """:func:`_dot` of row q of the stacked (N, 3) arrays r, l, R r and R l."""
    return _dot(h, p0, p1, p2, r[q, 0], r[q, 1], r[q, 2], l[q, 0], l[q, 1], l[q, 2], Rr[q, 0],
                Rr[q, 1], Rr[q, 2], Rl[q, 0], Rl[q, 1], Rl[q, 2], cam, kind, k)


@njit(**_JIT)
def project_rows(h, p3, rows, camera, out):
    """Eqs. (13)-(16) for N dots and one plane (h, p3), as ``predict_dots`` (without
    Jacobians): writes uv (N, 2) px, s (N,) m and front (N,) (s > 0, finite, rho_3 > 1e-9)
    into ``out`` = (uv, s, front); returns the count of dots ``valid`` (front and on the image).

    rows : (r, l, Rr, Rl), each (3, N): the lasers (camera frame) and R r, R l (world axes).
    camera : (cam, kind, k) of :func:`camera_params`.
    """
    r, l, Rr, Rl = rows
    cam, kind, k = camera
    uv_out, s_out, front_out = out
    nvalid = 0
    ct, kt = _constants(cam, k)
    for i in range(r.shape[1]):
        front, s, u, v, on = _dot(h, p3[0], p3[1], p3[2], r[0, i], r[1, i], r[2, i], l[0, i],
                                  l[1, i], l[2, i], Rr[0, i], Rr[1, i], Rr[2, i], Rl[0, i],
                                  Rl[1, i], Rl[2, i], ct, kind, kt)
        s_out[i], front_out[i] = s, front
        uv_out[i, 0], uv_out[i, 1] = u, v
        if front and on:
            nvalid += 1
    return nvalid


@njit(**_JIT)
def angles3(p3):
    """estimation._angles (frames.angles_from_p3, the inverse of Eq. (24)): (theta, phi), rad."""
    nrm = math.sqrt(p3[0] * p3[0] + p3[1] * p3[1] + p3[2] * p3[2])
    return math.acos(min(1.0, max(-1.0, p3[2] / nrm))), math.atan2(p3[1] / nrm, p3[0] / nrm)


@njit(**_JIT)
def tangent_basis3(p3):
    """estimation.tangent_basis: orthonormal (3, 2) basis perpendicular to unit p3."""
    theta, phi = angles3(p3)
    st = math.sin(theta)
    B = np.empty((3, 2))
    if st > 1e-6:
        ct, sp, cp = math.cos(theta), math.sin(phi), math.cos(phi)
        B[0, 0], B[0, 1] = ct * cp, -sp
        B[1, 0], B[1, 1] = ct * sp, cp
        B[2, 0], B[2, 1] = -st, 0.0
        return B
    b0, b1, b2 = 1.0 - p3[0] * p3[0], -p3[0] * p3[1], -p3[0] * p3[2]
    nb = math.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
    b0, b1, b2 = b0 / nb, b1 / nb, b2 / nb
    B[0, 0], B[1, 0], B[2, 0] = b0, b1, b2
    B[0, 1] = p3[1] * b2 - p3[2] * b1
    B[1, 1] = p3[2] * b0 - p3[0] * b2
    B[2, 1] = p3[0] * b1 - p3[1] * b0
    return B
