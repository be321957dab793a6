"""The difference detector's pass (the off frame shifted at 1/32 px steps, dilated, and
subtracted) and its fill."""
from __future__ import annotations

import numpy as np

from ._jit import _jit, njit
from .detection_tiles import (_band_and_histogram, _copy_row, _histogram_total, _max_of, _max_row,
                              _new_histogram)

__all__ = ["difference_stats", "difference_fill", "shift_frame"]


@njit(cache=True, nogil=True, inline="always")
def _max3(u, v, w):
    m = u if u > v else v
    return m if m > w else w


@njit(cache=True, nogil=True, inline="always")
def _dilated_row(img, y, r, H, col, out):
    """Row y of cv2.dilate(F, ones((2 r + 1, 2 r + 1))) of an (H, W) frame F (the maximum over
    the window's pixels inside the frame) into ``out`` (W,); ``col`` (W,) scratch. F's row j is
    ``img[j % img.shape[0]]``: the frame itself, or a ring of its last 2 r + 1 rows. The column
    maxima first, then the row's; r = 1 (the default) in three-way loops. Whole rows, plain loop
    indices."""
    n, W = img.shape
    if r == 1 and W > 1:  # rows clamped to the frame: a repeated row does not change a maximum
        a0, a1, a2 = img[max(y - 1, 0) % n], img[y % n], img[min(y + 1, H - 1) % n]
        for i in range(W):
            col[i] = _max3(a0[i], a1[i], a2[i])
        for i in range(1, W - 1):
            out[i] = _max3(col[i - 1], col[i], col[i + 1])
        out[0] = max(col[0], col[1])
        out[W - 1] = max(col[W - 2], col[W - 1])
        return
    top = img[max(y - r, 0) % n]
    for i in range(W):
        col[i] = top[i]
    for yy in range(max(y - r, 0) + 1, min(y + r + 1, H)):
        row = img[yy % n]
        for i in range(W):
            a, b = col[i], row[i]
            col[i] = a if a > b else b
    for i in range(W):
        out[i] = col[i]
    for d in range(1, r + 1):  # shifted maxima
        for i in range(W - d):
            a, b = out[i], col[i + d]
            out[i] = a if a > b else b
        for i in range(d, W):
            a, b = out[i], col[i - d]
            out[i] = a if a > b else b


@_jit
def difference_stats(on, off, du, dv, shifted, r, m, dil):
    """One pass of the difference signal D = on - dilate_r(off'), zero within m px of the edges
    (not stored), off' the off frame moved by (du, dv) px (:func:`shift_frame`, made row by
    row in the same pass and not stored) when ``shifted``, else ``off`` itself: (the column
    maxima of D over bands of 8 rows (ceil(H / 8), W) int16, the histogram (511,) int64 of D at
    even rows and columns, bin = value + 255, the maximum of the dilated off frame). The dilated
    off frame itself is written into ``dil`` (H, W) uint8 (r = 0: off'), for
    :func:`difference_fill` and :func:`frame_median`."""
    H, W = on.shape
    bands = np.empty(((H + 7) // 8, W), np.int16)
    hist = _new_histogram()
    col = np.empty(W, np.uint8)
    sig = np.empty(W, np.int16)
    fmax = np.zeros(W, np.uint8)
    n = 2 * r + 1
    ring = np.empty((n, W), np.uint8)  # off' row j at j % n
    w = _shift_weights(du, dv)
    rows = np.empty((2, W), np.uint16)
    have = np.array([-1, -1])
    made = 0  # off' rows 0 .. made - 1 are made
    for y in range(H):
        while made <= min(y + r, H - 1):
            if shifted:
                _shifted_frame_row(off, made, w, rows, have, ring[made % n])
            else:
                _copy_row(ring[made % n], off[made])
            made += 1
        drow = dil[y]
        if r > 0:
            _dilated_row(ring, y, r, H, col, drow)
        else:
            _copy_row(drow, ring[0])
        if y < m or y >= H - m:
            for i in range(W):
                sig[i] = 0
        else:
            a = on[y]
            for i in range(W):
                sig[i] = np.int16(a[i]) - np.int16(drow[i])
            for i in range(min(m, W)):
                sig[i] = 0
            for i in range(max(W - m, 0), W):
                sig[i] = 0
        _max_row(fmax, drow)
        _band_and_histogram(bands, hist, y, sig)
    return bands, _histogram_total(hist), _max_of(fmax)


@_jit
def difference_fill(on, dil, m, boxes, signal):
    """Write D = on - dil of :func:`difference_stats` (``dil`` the dilated off frame it wrote)
    into ``signal`` (H, W) int16 inside ``boxes`` only, zero within m px of the edges."""
    H, W = on.shape
    for k in range(boxes.shape[0]):
        x0, y0, x1, y1 = boxes[k, 0], boxes[k, 1], boxes[k, 2], boxes[k, 3]
        for y in range(y0, y1):
            dst = signal[y]
            if y < m or y >= H - m:
                for i in range(x0, x1):
                    dst[i] = 0
                continue
            a, b = on[y], dil[y]
            for i in range(x0, x1):
                inside = i >= m and i < W - m
                dst[i] = np.int16(a[i]) - np.int16(b[i]) if inside else 0


#: Sub-pixel steps of the off frame's shift (:func:`shift_frame`): its fractional part is rounded
#: to 1/SHIFT_STEPS px, as in OpenCV's fixed-point warps (INTER_BITS = 5), so that the
#: bilinear weights are small integers and a row is resampled in 16-bit lanes.
SHIFT_STEPS = 32


@njit(cache=True, nogil=True, inline="always")
def _shifted_pixel(src, x, kx, ax, bx, out):
    W = src.shape[0]
    a = np.uint16(src[min(max(x + kx, 0), W - 1)])
    b = np.uint16(src[min(max(x + kx + 1, 0), W - 1)])
    out[x] = np.uint16(np.uint16((a << np.uint16(5)) + np.uint16(bx * np.uint16(b - a)))
                       + np.uint16(2)) >> np.uint16(2)


@_jit
def _shifted_row(src, kx, ax, bx, out):
    """Row ``src`` (W,) uint8 resampled at x + kx + bx / 32 (bilinear, edges replicated) into
    ``out`` (W,) uint16 in units of 1/8 DN: (ax a + bx b + 2) >> 2 with ax = 32 - bx, a, b the
    pixels x + kx and x + kx + 1 (at most 2040, so that the vertical step's products fit 16
    bits), computed as 32 a + bx (b - a) in 16-bit wrap-around arithmetic (the same value: it
    lies in 0 .. 8160; one product instead of two). ``ax`` and ``bx`` are uint16: a kernel of
    its own, not inlined, so that LLVM runs the loop in 16-bit vector lanes (inlined into a
    caller with wider integers, it did not)."""
    W = src.shape[0]
    two = np.uint16(2)
    i0, i1 = max(0, -kx), min(W, W - 1 - kx)  # x with both pixels inside the row
    if i1 > i0:
        p0, p1, o = src[i0 + kx:], src[i0 + kx + 1:], out[i0:]
        for x in range(i1 - i0):
            a = np.uint16(p0[x])
            t = np.uint16((a << np.uint16(5)) + np.uint16(bx * np.uint16(np.uint16(p1[x]) - a)))
            o[x] = np.uint16(t + two) >> two
    for x in range(0, min(i0, W)):  # the borders
        _shifted_pixel(src, x, kx, ax, bx, out)
    for x in range(max(i1, i0, 0), W):
        _shifted_pixel(src, x, kx, ax, bx, out)


@_jit
def _lerped_rows(t0, t1, ay, by, out):
    """``out`` (W,) uint8 = (ay t0 + by t1 + 128) >> 8 of two :func:`_shifted_row` rows, ay = 32 -
    by (at most 65,280: 16-bit lanes and one product, as there; the value rounded half up)."""
    for x in range(out.shape[0]):
        a = t0[x]
        v = np.uint16((a << np.uint16(5)) + np.uint16(by * np.uint16(t1[x] - a)))
        out[x] = np.uint8(np.uint16(v + np.uint16(128)) >> np.uint16(8))


@njit(cache=True, nogil=True, inline="always")
def _shift_steps(d):
    """The whole and sub-pixel parts (k, q) of a source offset -d px: -d = k + q / SHIFT_STEPS
    rounded to the nearest step (halves to even), 0 <= q < SHIFT_STEPS."""
    t = np.int64(np.rint(-d * SHIFT_STEPS))
    return t // SHIFT_STEPS, t % SHIFT_STEPS


@njit(cache=True, nogil=True, inline="always")
def _shift_weights(du, dv):
    """The integer offsets and bilinear weights of a shift by (du, dv) px (:func:`shift_frame`):
    source pixel x + kx + bx / 32, row y + ky + by / 32; (kx, ky, ax, bx, ay, by) with
    ax = 32 - bx and ay = 32 - by (int64; :func:`_shifted_frame_row` hands them on as uint16)."""
    kx, qx = _shift_steps(du)
    ky, qy = _shift_steps(dv)
    return kx, ky, SHIFT_STEPS - qx, qx, SHIFT_STEPS - qy, qy


@njit(cache=True, nogil=True, inline="always")
def _shifted_frame_row(img, y, w, rows, have, out):
    """Row y of :func:`shift_frame` into ``out`` (W,) uint8, ``w`` :func:`_shift_weights`.
    ``rows`` (2, W) uint16 holds the horizontally resampled source rows ``have`` (2,) (-1:
    none), source row j in slot j & 1 (the two rows of an output row are neighbours, or one row
    at a border), reused from output row to output row without copies."""
    kx, ky, ax, bx, ay, by = w
    H = img.shape[0]
    s0, s1 = min(max(y + ky, 0), H - 1), min(max(y + ky + 1, 0), H - 1)
    if have[s0 & 1] != s0:
        _shifted_row(img[s0], kx, np.uint16(ax), np.uint16(bx), rows[s0 & 1])
        have[s0 & 1] = s0
    if have[s1 & 1] != s1:
        _shifted_row(img[s1], kx, np.uint16(ax), np.uint16(bx), rows[s1 & 1])
        have[s1 & 1] = s1
    _lerped_rows(rows[s0 & 1], rows[s1 & 1], np.uint16(ay), np.uint16(by), out)


@_jit
def shift_frame(img, du, dv):
    """The frame moved by (du, dv) px: out(x, y) = img(x - du, y - dv), bilinear, borders
    replicated (what cv2.warpAffine(img, [[1, 0, du], [0, 1, dv]], INTER_LINEAR,
    BORDER_REPLICATE) computes). (H, W) uint8 in, (H, W) uint8 out. The shift is the same at
    every pixel: one integer offset and one pair of weights for the whole frame, its sub-pixel
    part rounded to 1/:data:`SHIFT_STEPS` px (as in OpenCV's fixed-point warps; within 1 DN of
    cv2.warpAffine given the rounded shift, tests/test_detection_fast.py); each source row is
    interpolated once, in 16-bit fixed point (vectorised loops), the result rounded half up."""
    H, W = img.shape
    out = np.empty((H, W), np.uint8)
    w = _shift_weights(du, dv)
    rows = np.empty((2, W), np.uint16)  # the two source rows of the current output row
    have = np.array([-1, -1])  # which source row each holds
    for y in range(H):
        _shifted_frame_row(img, y, w, rows, have, out[y])
    return out
