"""The registration of the off frame to the on frame: the pyramid levels, phase correlation
(packed DFT input, cross-power spectrum, peak) and the Lucas-Kanade refinement."""
from __future__ import annotations

import numpy as np

from ._jit import _jit, njit
from .detection_background import cell_means_pair

__all__ = ["gaussian_blur", "refine_shift", "phase_pack", "cross_power", "correlation_peak",
           "halved_mean_free", "registration_levels"]


# --------------------------------------------------------------------------- registration
@njit(cache=True, nogil=True, inline="always")
def _reflect101(i, n):
    """cv2.BORDER_REFLECT_101 index of i in [0, n) (n >= 2, |overhang| < n)."""
    if i < 0:
        return -i
    if i >= n:
        return 2 * n - 2 - i
    return i


@_jit
def gaussian_blur(img, gk):
    """Separable blur of ``img`` (H, W) with the odd kernel ``gk`` (k,) float32, borders
    reflected (cv2.BORDER_REFLECT_101, cv2.GaussianBlur's default): (H, W) float32; rows then
    columns, the taps summed in order in vectorised passes over a row (one pass for a 5-tap
    kernel; the sums in float32, in a different order than OpenCV's: equal to ~1e-6
    relative)."""
    H, W = img.shape
    k = gk.shape[0]
    r = k // 2
    tmp = np.empty((H, W), np.float32)
    pad = np.empty(W + 2 * r, np.float32)
    for y in range(H):
        src = img[y]
        mid = pad[r:]
        for x in range(W):
            mid[x] = np.float32(src[x])
        for x in range(r):
            pad[x] = np.float32(src[r - x])
            pad[W + r + x] = np.float32(src[W - 2 - x])
        t = tmp[y]
        g0 = gk[0]
        if k == 5:  # the same sums in the same order, in one loop (ALIGN_BLUR's kernel)
            g1, g2, g3, g4 = gk[1], gk[2], gk[3], gk[4]
            p1, p2, p3, p4 = pad[1:], pad[2:], pad[3:], pad[4:]
            for x in range(W):
                t[x] = (((g0 * pad[x] + g1 * p1[x]) + g2 * p2[x]) + g3 * p3[x]) + g4 * p4[x]
            continue
        for x in range(W):
            t[x] = g0 * pad[x]
        for j in range(1, k):
            g = gk[j]
            p = pad[j:]
            for x in range(W):
                t[x] += g * p[x]
    out = np.empty((H, W), np.float32)
    for y in range(H):
        o = out[y]
        s = tmp[_reflect101(y - r, H)]
        g0 = gk[0]
        if k == 5:
            g1, g2, g3, g4 = gk[1], gk[2], gk[3], gk[4]
            s1, s2 = tmp[_reflect101(y - 1, H)], tmp[y]
            s3, s4 = tmp[_reflect101(y + 1, H)], tmp[_reflect101(y + 2, H)]
            for x in range(W):
                o[x] = (((g0 * s[x] + g1 * s1[x]) + g2 * s2[x]) + g3 * s3[x]) + g4 * s4[x]
            continue
        for x in range(W):
            o[x] = g0 * s[x]
        for j in range(1, k):
            s = tmp[_reflect101(y - r + j, H)]
            g = gk[j]
            for x in range(W):
                o[x] += g * s[x]
    return out


@njit(cache=True, nogil=True, fastmath={"reassoc"}, tier="compiled")
def refine_shift(off, on, du, dv, gk, clip, iterations):
    """Lucas-Kanade refinement of the translation (du, dv) px with ``on(x) = off(x - d)`` (the
    algorithm of ``detection._refine_shift``, in one compiled pass per step).

    Both frames (H, W) blurred by ``gk`` (:func:`gaussian_blur`); over the frame less a margin
    m = ceil(max |d|) + 2 px the gradient g = Sobel(on) / 8 (px^-1) and H = sum g g^T; each of
    ``iterations`` Gauss-Newton steps resamples the blurred off frame at x - d (bilinear, every
    sample inside the frame), takes the residual r = on - off(x - d) clipped at ``clip`` times
    its mean magnitude and updates d <- d - H^-1 sum g r. Sums over a row in float32 (vectorised),
    over the rows in float64. Returns (du, dv, ok):
    ok False (d unchanged) where the frame is too small for the margin or has no texture."""
    H, W = on.shape
    m = np.int64(np.ceil(max(abs(du), abs(dv)))) + 2
    if min(H, W) <= 2 * m + 4:
        return du, dv, False
    A = gaussian_blur(off, gk)
    B = gaussian_blur(on, gk)
    h, w = H - 2 * m, W - 2 * m
    gx = np.empty((h, w), np.float32)
    gy = np.empty((h, w), np.float32)
    e = np.float32(0.125)
    two = np.float32(2.0)
    hxx = hxy = hyy = 0.0
    for y in range(h):  # rows sliced so that every index is x + a constant >= 0 (vectorised)
        a0, a1, a2 = B[y + m - 1, m - 1:], B[y + m, m - 1:], B[y + m + 1, m - 1:]
        ox, oy = gx[y], gy[y]
        sxx = sxy = syy = np.float32(0.0)  # a row's sums in float32 (8 lanes), rows in float64
        for x in range(w):
            u = e * ((a0[x + 2] - a0[x]) + two * (a1[x + 2] - a1[x]) + (a2[x + 2] - a2[x]))
            v = e * ((a2[x] - a0[x]) + two * (a2[x + 1] - a0[x + 1]) + (a2[x + 2] - a0[x + 2]))
            ox[x] = u
            oy[x] = v
            sxx += u * u
            sxy += u * v
            syy += v * v
        hxx += sxx
        hxy += sxy
        hyy += syy
    det = hxx * hyy - hxy * hxy
    if not det > 1e-9 * max(hxx * hyy, 1e-30):
        return du, dv, False
    r = np.empty((h, w), np.float32)
    for _ in range(iterations):
        # off(x - d): integer offset and constant bilinear weights (every sample inside)
        sx, sy = -du, -dv
        ix, iy = np.int64(np.floor(sx)), np.int64(np.floor(sy))
        fx, fy = np.float32(sx - ix), np.float32(sy - iy)
        gx0, gy0 = np.float32(1.0) - fx, np.float32(1.0) - fy
        l1 = 0.0
        for y in range(h):
            s0, s1 = A[y + m + iy, m + ix:], A[y + m + iy + 1, m + ix:]
            b = B[y + m, m:]
            ry = r[y]
            t = np.float32(0.0)
            for x in range(w):
                top = gx0 * s0[x] + fx * s0[x + 1]
                bot = gx0 * s1[x] + fx * s1[x + 1]
                q = b[x] - (gy0 * top + fy * bot)
                ry[x] = q
                t += abs(q)
            l1 += t
        cmax = np.float32(clip * l1 / (h * w))
        if not cmax > 0:
            cmax = np.float32(np.inf)
        bx = by = 0.0
        for y in range(h):
            ry, ox, oy = r[y], gx[y], gy[y]
            tx = ty = np.float32(0.0)
            for x in range(w):
                q = min(max(ry[x], -cmax), cmax)
                tx += ox[x] * q
                ty += oy[x] * q
            bx += tx
            by += ty
        du -= (hyy * bx - hxy * by) / det
        dv -= (hxx * by - hxy * bx) / det
    return du, dv, True


# --------------------------------------------------------------------------- phase correlation
@_jit
def phase_pack(a, b, win, M, N):
    """The two real frames ``a`` and ``b`` (h, w) float32, each times the window ``win`` (h, w),
    as the real and imaginary parts of one complex (M, N, 2) float32 frame, zero-padded to the
    DFT size M x N (one complex DFT then transforms both: :func:`cross_power`)."""
    h, w = a.shape
    z = np.zeros((M, N, 2), np.float32)
    for y in range(h):
        ra, rb, rw, o = a[y], b[y], win[y], z[y]
        for x in range(w):
            o[x, 0] = ra[x] * rw[x]
            o[x, 1] = rb[x] * rw[x]
    return z


@_jit
def cross_power(F):
    """The normalised cross-power spectrum C = P / |P|, P = A conj(B), of the two real frames
    packed by :func:`phase_pack`, from their joint DFT ``F`` (M, N, 2) float32: A(k) = (F(k) +
    conj F(-k)) / 2 and B(k) = (F(k) - conj F(-k)) / 2i (cv2.phaseCorrelate's mulSpectrums,
    magSpectrums and divSpectrums, in float32; C = 0 where P = 0, and |P| is floored at the
    smallest normal float32). (M, N, 2) float32, Hermitian
    by construction (its inverse DFT is real). The spectrum's planes and their mirror images
    F(-k) are laid out first, so that the arithmetic runs in vectorised loops."""
    M, N = F.shape[0], F.shape[1]
    fr, fi = np.empty((M, N), np.float32), np.empty((M, N), np.float32)
    gr, gi = np.empty((M, N), np.float32), np.empty((M, N), np.float32)
    for k in range(M):
        src, mir = F[k], F[(M - k) % M]
        a, b, c, d = fr[k], fi[k], gr[k], gi[k]
        for j in range(N):
            a[j] = src[j, 0]
            b[j] = src[j, 1]
        c[0], d[0] = mir[0, 0], mir[0, 1]
        for j in range(1, N):
            c[j] = mir[N - j, 0]
            d[j] = mir[N - j, 1]
    C = np.empty((M, N, 2), np.float32)
    pr, pi = np.empty(N, np.float32), np.empty(N, np.float32)
    tiny = np.float32(np.finfo(np.float32).tiny)
    for k in range(M):
        a, b, c, d = fr[k], fi[k], gr[k], gi[k]
        for j in range(N):  # A = ((a + c) / 2, (b - d) / 2), B = ((b + d) / 2, (c - a) / 2)
            ar, ai = a[j] + c[j], b[j] - d[j]
            br, bi = b[j] + d[j], c[j] - a[j]
            u, v = ar * br + ai * bi, ai * br - ar * bi  # 4 P: the scale cancels in P / |P|
            s = np.float32(1.0) / np.sqrt(max(u * u + v * v, tiny))  # P = 0: C = 0
            pr[j] = u * s
            pi[j] = v * s
        ck = C[k]
        for j in range(N):
            ck[j, 0] = pr[j]
            ck[j, 1] = pi[j]
    return C


@_jit
def correlation_peak(c):
    """cv2.phaseCorrelate's last steps on the real (M, N) correlation surface ``c`` (even M and
    N; the unscaled inverse DFT of :func:`cross_power`): its quadrants swapped (fftShift), the
    first maximum in row order (minMaxLoc), the weighted centroid (x, y) of the 5 x 5 window
    around it clipped to the frame, and that window's sum (the response, before the division by
    M N), the sums in float64."""
    M, N = c.shape
    ym, xm = M // 2, N // 2
    s = np.empty((M, N), np.float32)
    rmax = np.empty(M, np.float32)
    for y in range(M):  # shifted row y is c's row (y + ym) % M, rolled by xm
        src, dst = c[(y + ym) % M], s[y]
        for x in range(N - xm):
            dst[x] = src[x + xm]
        for x in range(xm):
            dst[N - xm + x] = src[x]
        m = dst[0]
        for x in range(N):
            m = max(m, dst[x])
        rmax[y] = m
    py = 0
    for y in range(M):
        if rmax[y] > rmax[py]:
            py = y
    px = 0
    row = s[py]
    while row[px] != rmax[py]:
        px += 1
    sx = sy = tot = 0.0
    for y in range(max(py - 2, 0), min(py + 2, M - 1) + 1):
        row = s[y]
        for x in range(max(px - 2, 0), min(px + 2, N - 1) + 1):
            v = np.float64(row[x])
            sx += x * v
            sy += y * v
            tot += v
    d = tot + np.finfo(np.float64).eps
    return sx / d, sy / d, tot


@_jit
def halved_mean_free(img):
    """cv2.resize(img, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA) of an (H, W) uint8
    frame with even H and W (2 x 2 means, halves rounded up: (a + b + c + d + 2) >> 2, what
    OpenCV's fast area path computes), as float32 less its mean: (H / 2, W / 2) float32, the
    input of the phase correlation."""
    H, W = img.shape
    h, w = H // 2, W // 2
    out = np.empty((h, w), np.float32)
    total = 0
    for y in range(h):
        r0, r1 = img[2 * y], img[2 * y + 1]
        o = out[y]
        for x in range(w):
            v = (np.int32(r0[2 * x]) + np.int32(r0[2 * x + 1]) + np.int32(r1[2 * x])
                 + np.int32(r1[2 * x + 1]) + np.int32(2)) >> np.int32(2)
            o[x] = np.float32(v)
            total += v
    mean = np.float32(total / (h * w))
    for y in range(h):
        o = out[y]
        for x in range(w):
            o[x] -= mean
    return out


@_jit
def registration_levels(off, on):
    """The difference detector's registration levels of both frames (H, W) uint8, H and W
    multiples of 8, in one call: their 1/4 levels (:func:`cell_means` of 4 x 4 px cells, for
    the Lucas-Kanade refinement) and the mean-free halves of those (:func:`halved_mean_free`,
    the phase correlation's 1/8 levels): (fo, fn, a, b)."""
    fo, fn = cell_means_pair(off, on, 4)
    return fo, fn, halved_mean_free(fo), halved_mean_free(fn)
