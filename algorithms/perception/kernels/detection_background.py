"""The local background (cell means, their median and up-sampling), its statistics and fill,
and the medians and robust sigma of integer histograms."""
from __future__ import annotations

import numpy as np

from ._jit import _jit, njit
from .detection_tiles import (_band_and_histogram, _copy_row, _histogram_total, _max_of,
                              _new_histogram)

__all__ = ["cell_means", "cell_means_pair", "background_rows", "background_stats",
           "background_fill", "median_of_counts", "robust_sigma_of_counts", "count_at_most",
           "frame_median"]


@_jit
def cell_means(image, cell):
    """(H // cell, W // cell) uint8 means of the cell x cell px cells of ``image`` (H, W) uint8,
    rounded half to even: what cv2.resize(..., INTER_AREA) gives when the frame is a whole
    number of cells and ``cell`` a power of two of at least 4 (the mean is then exact in
    float32; for 2 x 2 cells OpenCV rounds halves up instead). ``cell`` <= 257 (the column
    sums are uint16); rows summed in vectorised loops, then the cells' columns: for ``cell`` <=
    64 four neighbouring column sums at a time, read as one 64-bit word (two shifted adds sum
    its four 16-bit lanes into the lowest, which holds at most 4 x 64 x 255 < 2^16), so that no
    loop gathers with a stride (:func:`_cell_row`)."""
    H, W = image.shape
    out = np.empty((H // cell, W // cell), np.uint8)
    scratch = _cell_scratch(W, cell)
    for cy in range(H // cell):
        _cell_row(image, cy, cell, scratch, out[cy])
    return out


@_jit
def cell_means_pair(a, b, cell):
    """:func:`cell_means` of two frames of one shape, their cell rows made in turn (two memory
    streams at once: faster than one frame after the other where the frames come from memory
    rather than the cache)."""
    H, W = a.shape
    oa = np.empty((H // cell, W // cell), np.uint8)
    ob = np.empty((H // cell, W // cell), np.uint8)
    sa, sb = _cell_scratch(W, cell), _cell_scratch(W, cell)
    for cy in range(H // cell):
        _cell_row(a, cy, cell, sa, oa[cy])
        _cell_row(b, cy, cell, sb, ob[cy])
    return oa, ob


@njit(cache=True, nogil=True, inline="always")
def _cell_scratch(W, cell):
    """The buffers of :func:`_cell_row` for a frame W px wide: the column sums (uint16, padded
    to whole 64-bit words), the words' lane sums and the cells' sums."""
    w = W // cell
    n = w * cell
    return np.empty(n + (-n) % 4, np.uint16), np.empty(w * max(cell // 4, 1), np.uint64), \
        np.empty(w, np.uint32)


@njit(cache=True, nogil=True, inline="always")
def _cell_row(image, cy, cell, scratch, o):
    """Cell row cy of :func:`cell_means` into ``o`` (W // cell,) uint8."""
    acc, wsum, hs = scratch
    W = image.shape[1]
    w = W // cell
    n = w * cell
    words = acc.view(np.uint64)
    q = cell // 4
    inv = 1.0 / (cell * cell)
    s16, s32, m16 = np.uint64(16), np.uint64(32), np.uint64(0xFFFF)
    y0 = cy * cell
    _copy_row(acc[:n], image[y0, :n])
    for y in range(y0 + 1, y0 + cell):
        row = image[y]
        for i in range(n):
            acc[i] = np.uint16(acc[i] + np.uint16(row[i]))
    if cell % 4 == 0 and cell <= 64:
        for j in range(w * q):
            t = words[j]
            t = t + (t >> s16)
            t = t + (t >> s32)
            wsum[j] = t & m16
        if q == 1:  # cells of 4 px (a loop with a stride of q gathers)
            for cx in range(w):
                hs[cx] = np.uint32(wsum[cx])
        else:
            for cx in range(w):
                t = np.uint32(0)
                for k in range(q):
                    t += np.uint32(wsum[cx * q + k])
                hs[cx] = t
    else:
        for cx in range(w):
            hs[cx] = 0
        for k in range(cell):
            for cx in range(w):
                hs[cx] += acc[cx * cell + k]
    for cx in range(w):
        o[cx] = np.uint8(np.rint(hs[cx] * inv))


@_jit
def background_rows(cells, xi0, xi1, xa0, xa1):
    """The horizontal pass of cv2.resize(cells, ..., INTER_LINEAR) for 8-bit images: each cell
    row resampled to the frame's W columns with the fixed-point taps ``xi0, xi1, xa0, xa1``
    (``detection._linear_taps``), S = c[xi0] xa0 + c[xi1] xa1, kept as S >> 4 (h, W) int16
    (what the vertical pass multiplies). The taps' cells are gathered first, then weighted in
    a vectorised int32 loop."""
    h = cells.shape[0]
    W = xi0.shape[0]
    out = np.empty((h, W), np.int16)
    e0 = np.empty(W, np.int32)
    e1 = np.empty(W, np.int32)
    four = np.int32(4)
    for r in range(h):
        c = cells[r]
        for i in range(W):
            e0[i] = c[np.uintp(xi0[i])]
            e1[i] = c[np.uintp(xi1[i])]
        row = out[r]
        for i in range(W):
            row[i] = np.int32(np.int32(e0[i] * xa0[i]) + np.int32(e1[i] * xa1[i])) >> four
    return out


@njit(cache=True, nogil=True, inline="always")
def _background_row(rows, y, yi0, yi1, yb0, yb1, out):
    """Row y of the background (the vertical pass of cv2's INTER_LINEAR on 8-bit images:
    B = ((b0 t0) >> 16 + (b1 t1) >> 16 + 2) >> 2, t the rows' S >> 4) into ``out`` (W,).
    Whole rows, plain loop indices, every step cast back to int32 (|b t| < 2^27): numba
    computes integers in 64 bits, which halves the vector lanes."""
    t0, t1 = rows[yi0[y]], rows[yi1[y]]
    b0, b1 = np.int32(yb0[y]), np.int32(yb1[y])
    s16, two = np.int32(16), np.int32(2)
    for i in range(out.shape[0]):
        p0 = np.int32(np.int32(b0 * np.int32(t0[i])) >> s16)
        p1 = np.int32(np.int32(b1 * np.int32(t1[i])) >> s16)
        out[i] = np.int32(np.int32(p0 + p1) + two) >> two


@_jit
def background_stats(image, rows, yi0, yi1, yb0, yb1, B):
    """One pass over the frame of the signal ``image - B`` (B from :func:`background_rows` and
    the row taps, written into ``B`` (H, W) uint8 for :func:`frame_median`): (the column maxima
    of the signal over bands of 8 rows (ceil(H / 8), W) int16, for :func:`flags_from_bands`; the
    histogram (511,) int64 of the signal at even rows and columns, bin = value + 255; the
    maximum of B)."""
    H, W = image.shape
    bands = np.empty(((H + 7) // 8, W), np.int16)
    hist = _new_histogram()
    brow = np.empty(W, np.int16)
    bmax = np.zeros(W, np.int16)
    sig = np.empty(W, np.int16)
    for y in range(H):
        _background_row(rows, y, yi0, yi1, yb0, yb1, brow)
        src, dst = image[y], B[y]
        for i in range(W):
            b = brow[i]
            sig[i] = np.int16(src[i]) - b
            dst[i] = np.uint8(b)
            m = bmax[i]
            bmax[i] = m if m > b else b
        _band_and_histogram(bands, hist, y, sig)
    return bands, _histogram_total(hist), _max_of(bmax)


@_jit
def background_fill(image, rows, yi0, yi1, yb0, yb1, boxes, signal, B):
    """Write the signal ``image - B`` (int16) into ``signal`` (H, W) and, when ``B`` is (H, W)
    too, the background, inside the windows ``boxes`` (k, 4) [x0, y0, x1, y1) only."""
    write_b = B.shape[0] == image.shape[0]
    brow = np.empty(image.shape[1], np.int16)
    for k in range(boxes.shape[0]):
        x0, y0, x1, y1 = boxes[k, 0], boxes[k, 1], boxes[k, 2], boxes[k, 3]
        sub = brow[x0:x1]
        for y in range(y0, y1):
            # the window's columns only: rows[:, x0:x1] are the horizontal pass there
            _background_row(rows[:, x0:x1], y, yi0, yi1, yb0, yb1, sub)
            src, dst = image[y, x0:x1], signal[y, x0:x1]
            for i in range(x1 - x0):
                dst[i] = np.int16(src[i]) - sub[i]
            if write_b:
                out = B[y, x0:x1]
                for i in range(x1 - x0):
                    out[i] = sub[i]


# --------------------------------------------------------------------------- statistics
@njit(cache=True, nogil=True, inline="always")
def _kth_of_counts(values, counts, k):
    """The k-th smallest (0-based) of the multiset of ``values`` (ascending) with ``counts``."""
    c = 0
    for i in range(counts.shape[0]):
        c += counts[i]
        if c > k:
            return values[i]
    return values[counts.shape[0] - 1]


@_jit
def median_of_counts(values, counts):
    """np.median of the multiset (``values`` ascending, ``counts`` >= 0 their multiplicities):
    the middle element, or the mean of the two middle ones (in the values' type)."""
    n = 0
    for i in range(counts.shape[0]):
        n += counts[i]
    hi = _kth_of_counts(values, counts, n // 2)
    if n % 2:
        return hi
    lo = _kth_of_counts(values, counts, n // 2 - 1)
    return (lo + hi) / values.dtype.type(2)


@_jit
def robust_sigma_of_counts(values32, counts, clip, iterations, mad_to_sigma):
    """``detection.robust_sigma`` of the multiset of ``values32`` (ascending, float32) with
    multiplicities ``counts`` (int64, >= 0; zero counts are ignored).

    The float32 steps of the sample statistic (np.median, |x - med|, the clip window) in
    float32; the clipped mean and spread from exact float64 sums of c v and c v^2 over the
    kept run of values (|v - med| is V-shaped in v)."""
    nv = values32.shape[0]
    med = np.float64(median_of_counts(values32, counts))
    m32 = np.float32(med)
    # |v - med| in ascending order without a sort: the values are ascending, so the deviations
    # fall to the median's place and rise after it; merge the two runs from there outwards
    dev = np.empty(nv, np.float32)
    dcount = np.empty(nv, np.int64)
    hi = 0
    while hi < nv and values32[hi] < m32:
        hi += 1
    lo = hi - 1
    for k in range(nv):
        if lo >= 0 and (hi >= nv or m32 - values32[lo] <= values32[hi] - m32):
            dev[k], dcount[k] = m32 - values32[lo], counts[lo]
            lo -= 1
        else:
            dev[k], dcount[k] = values32[hi] - m32, counts[hi]
            hi += 1
    sigma = max(mad_to_sigma * np.float64(median_of_counts(dev, dcount)), 0.5)
    for _ in range(iterations):
        m32 = np.float32(med)
        lim = np.float32(clip * sigma)
        i0, i1 = -1, -1
        for i in range(nv):
            if abs(values32[i] - m32) <= lim:
                if i0 < 0:
                    i0 = i
                i1 = i + 1
        if i0 < 0:
            break
        n = 0
        s1 = 0.0
        s2 = 0.0
        for i in range(i0, i1):
            c = counts[i]
            v = np.float64(values32[i])
            n += c
            s1 += c * v
            s2 += c * v * v
        if n < 2:
            break
        med = s1 / n
        sigma = max(np.sqrt(max(s2 - med * s1, 0.0) / n), 1e-6)
    return sigma


#: Interleaved histogram copies of the whole-frame histogram (:func:`_count_row`).
_MEDIAN_COPIES = 8


@njit(cache=True, nogil=True, inline="always")
def _count_row(hist, row, copies):
    """Add the values of ``row`` (W,) (0..255) to ``hist`` (copies * 256,) int32, sample j in
    copy j mod copies (the copies keep equal neighbours' increments from waiting on each
    other)."""
    W = row.shape[0]
    full = W - W % copies
    for j in range(0, full, copies):
        for c in range(copies):
            hist[np.uintp(np.int32(row[j + c]) + np.int32(c * 256))] += 1
    for j in range(full, W):
        hist[np.uintp(row[j])] += 1


@njit(cache=True, nogil=True, inline="always")
def _median_of_copies(hist, copies):
    counts = np.zeros(256, np.int64)
    for c in range(copies):
        for b in range(256):
            counts[b] += hist[c * 256 + b]
    return median_of_counts(np.arange(256).astype(np.float64), counts)


#: The exact median's guess (:func:`frame_median`): every _SAMPLE_STEP-th pixel of every
#: _SAMPLE_STEP-th row, and the window of values around the sample's median whose counts are
#: taken over the whole frame.
_SAMPLE_STEP = 4


_MEDIAN_WINDOW = 2  # values median - 2 .. median + 2 of the sample


@njit(cache=True, nogil=True, inline="always")
def _counts_at_most(img, thr):
    """#(img <= t) (int64) for each threshold t of ``thr`` (k,) uint8 over the (H, W) uint8
    frame: per threshold a vectorised compare-and-add into uint8 column counters, flushed every
    255 rows."""
    H, W = img.shape
    k = thr.shape[0]
    acc = np.zeros((k, W), np.uint8)
    tot = np.zeros(k, np.int64)
    rows = 0
    for y in range(H):
        row = img[y]
        for j in range(k):
            a = acc[j]
            t = thr[j]
            for i in range(W):
                a[i] += np.uint8(row[i] <= t)
        rows += 1
        if rows == 255 or y == H - 1:
            for j in range(k):
                a = acc[j]
                c = np.int64(0)  # not a Python int: uint8 + int stays uint8 in numpy
                for i in range(W):
                    c += a[i]
                    a[i] = 0
                tot[j] += c
            rows = 0
    return tot


@_jit
def count_at_most(img, t):
    """#(img <= t) over the (H, W) uint8 frame (int64; t < 0: 0, t >= 255: H W): one vectorised
    compare-and-add pass (:func:`_counts_at_most`)."""
    if t < 0:
        return 0
    if t >= 255:
        return img.size
    return _counts_at_most(img, np.full(1, t, np.uint8))[0]


@njit(cache=True, nogil=True, inline="always")
def _kth_in_window(lo, below, counts, k):
    """The k-th smallest (0-based) value when ``below`` values lie under ``lo`` and
    ``counts[j]`` values are <= lo + j; -1 when it is not in lo .. lo + len(counts) - 1."""
    if below > k:
        return -1
    for j in range(counts.shape[0]):
        if counts[j] > k:
            return lo + j
    return -1


@_jit
def frame_median(img):
    """np.median of an (H, W) uint8 frame, exactly, without its whole histogram: the median of
    a sparse sample (every 4th pixel of every 4th row) gives a window of 2 * _MEDIAN_WINDOW + 1
    values, one vectorised pass counts the frame's pixels at or below each of them (and below
    the window), and the two middle order statistics are read off those counts; where either
    is outside the window (a frame whose sample misleads) the whole frame's histogram decides.
    """
    H, W = img.shape
    n = H * W
    sample = np.zeros(256, np.int64)
    ns = 0
    for y in range(0, H, _SAMPLE_STEP):
        row = img[y]
        for x in range(0, W, _SAMPLE_STEP):
            sample[row[x]] += 1
            ns += 1
    c = 0
    ms = 255
    for v in range(256):
        c += sample[v]
        if c > ns // 2:
            ms = v
            break
    lo = min(max(ms - _MEDIAN_WINDOW, 0), 255 - 2 * _MEDIAN_WINDOW)
    thr = np.empty(2 * _MEDIAN_WINDOW + 2, np.uint8)  # lo - 1 (if any), lo .. lo + 2 w
    for j in range(thr.shape[0]):
        thr[j] = max(lo - 1 + j, 0)
    tot = _counts_at_most(img, thr)
    below = tot[0] if lo > 0 else 0
    counts = tot[1:]
    hi = _kth_in_window(lo, below, counts, n // 2)
    mid = _kth_in_window(lo, below, counts, n // 2 - 1) if n % 2 == 0 else hi
    if hi < 0 or mid < 0:
        hist = np.zeros(_MEDIAN_COPIES * 256, np.int32)
        for y in range(H):
            _count_row(hist, img[y], _MEDIAN_COPIES)
        return _median_of_copies(hist, _MEDIAN_COPIES)
    return (np.float64(mid) + np.float64(hi)) / 2.0
