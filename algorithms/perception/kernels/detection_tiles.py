"""The detectors' passes over the frame's 8 x 8 px tiles and the windows around them: tile
maxima and flags, windows, the contour mosaic, the contour and blob sums, the blob table."""
from __future__ import annotations

import numpy as np

from ._jit import _jit, njit

__all__ = ["band_max", "flags_from_bands", "tile_flags", "merge_boxes", "tile_windows",
           "threshold_mosaic", "contour_stats", "blob_sums", "blob_table"]


@njit(cache=True, nogil=True, inline="always")
def _copy_row(buf, row):
    for i in range(buf.shape[0]):
        buf[i] = row[i]


@njit(cache=True, nogil=True, inline="always")
def _max_row(buf, row):
    for i in range(buf.shape[0]):
        a, b = buf[i], row[i]
        buf[i] = a if a > b else b


@njit(cache=True, nogil=True, inline="always")
def _max_of(buf):
    """The largest of ``buf`` (1-D) and 0."""
    m = 0
    for i in range(buf.shape[0]):
        m = max(m, buf[i])
    return m


@_jit
def band_max(x):
    """(ceil(H / 8), W) column maxima of ``x`` (H, W) over bands of 8 rows (the last may be
    shorter): vectorised loops, no allocation per band."""
    H, W = x.shape
    out = np.empty(((H + 7) // 8, W), x.dtype)
    for y in range(H):
        if y & 7 == 0:
            _copy_row(out[y >> 3], x[y])
        else:
            _max_row(out[y >> 3], x[y])
    return out


#: Interleaved copies of the signal histograms (:func:`_band_and_histogram`): consecutive samples
#: of a smooth signal fall in the same bin, and separate copies keep their increments from
#: waiting on each other (a store-to-load stall per sample).
_HIST_COPIES = 8


_HIST_BINS = 512  # one copy: values -255..255 at bin value + 255, one spare


@njit(cache=True, nogil=True, inline="always")
def _band_and_histogram(bands, hist, y, sig):
    """Fold row y of a signal ``sig`` (W,) int16 into the column maxima of its band of 8 rows
    and, at even rows, its even columns into ``hist`` (_HIST_COPIES * 512,) int32 (bin value +
    255 of copy j mod _HIST_COPIES for the j-th sample of the row)."""
    W = sig.shape[0]
    if y & 7 == 0:
        _copy_row(bands[y >> 3], sig)
    else:
        _max_row(bands[y >> 3], sig)
    if y & 1 == 0:
        step = 2 * _HIST_COPIES
        full = W - W % step
        for j in range(0, full, step):
            for c in range(_HIST_COPIES):
                hist[np.uintp(np.int32(sig[j + 2 * c]) + np.int32(255 + c * _HIST_BINS))] += 1
        for j in range(full, W, 2):
            hist[np.uintp(np.int32(sig[j]) + np.int32(255))] += 1


@njit(cache=True, nogil=True, inline="always")
def _new_histogram():
    return np.zeros(_HIST_COPIES * _HIST_BINS, np.int32)


@njit(cache=True, nogil=True, inline="always")
def _histogram_total(hist):
    """The interleaved histograms of :func:`_band_and_histogram` summed: (511,) int64 counts of
    the values -255..255."""
    out = np.zeros(511, np.int64)
    for c in range(_HIST_COPIES):
        for b in range(511):
            out[b] += hist[c * _HIST_BINS + b]
    return out


@_jit
def flags_from_bands(bands, seed_level, low_level):
    """:func:`tile_flags` from the column maxima of each band of 8 rows (``bands`` (th, W), an
    integer type of at most 32 bits): 8 columns compared with each level and read as one
    64-bit word. For an integer b and a real level L, b > L exactly when b > floor(L): the
    comparisons run on int32 lanes."""
    th, W = bands.shape
    tw = (W + 7) // 8
    out = np.zeros((th, tw), np.uint8)
    c0 = np.zeros(8 * tw, np.uint8)
    c1 = np.zeros(8 * tw, np.uint8)
    w0, w1 = c0.view(np.uint64), c1.view(np.uint64)
    l0 = np.int32(min(max(np.floor(seed_level), -2.0 ** 31), 2.0 ** 31 - 1))
    l1 = np.int32(min(max(np.floor(low_level), -2.0 ** 31), 2.0 ** 31 - 1))
    for ty in range(th):
        b = bands[ty]
        for i in range(W):
            v = np.int32(b[i])
            c0[i] = v > l0
            c1[i] = v > l1
        for j in range(tw):
            out[ty, j] = (w0[j] != 0) | ((w1[j] != 0) << 1)
    return out


@_jit
def tile_flags(x, seed_level, low_level):
    """(ceil(H / 8), ceil(W / 8)) uint8 flags of the 8 x 8 px tiles of ``x`` (H, W): bit 0 set
    where the tile holds a value above ``seed_level``, bit 1 where one above ``low_level`` (the
    last row and column of tiles may be partial). One pass over ``x`` (:func:`band_max`)."""
    return flags_from_bands(band_max(x), seed_level, low_level)


@_jit
def _boxes_overlap(a, b):
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


@_jit
def merge_boxes(boxes):
    """Union of overlapping boxes (k, 4) [x0, y0, x1, y1) until no two overlap (a new array)."""
    out = boxes.copy()
    k = out.shape[0]
    merged = True
    while merged:
        merged = False
        i = 0
        while i < k:
            j = i + 1
            while j < k:
                if _boxes_overlap(out[i], out[j]):
                    out[i, 0] = min(out[i, 0], out[j, 0])
                    out[i, 1] = min(out[i, 1], out[j, 1])
                    out[i, 2] = max(out[i, 2], out[j, 2])
                    out[i, 3] = max(out[i, 3], out[j, 3])
                    for c in range(4):  # element by element: an array-to-slice copy
                        out[j, c] = out[k - 1, c]  # compiles numba's shape-error message (s)
                    k -= 1
                    merged = True
                else:
                    j += 1
            i += 1
    return out[:k].copy()


@_jit
def tile_windows(flags, tile, H, W, max_windows, max_share):
    """Windows (k, 4) [x0, y0, x1, y1) px holding every blob of pixels above the low level that
    has a pixel above the seed level (``flags``: :func:`tile_flags`), and True; an empty (0, 4)
    array and False when there would be more than ``max_windows`` groups or the windows would
    cover more than ``max_share`` of the H x W frame (a flooded frame: label it whole).

    The tiles holding a value above either level are grouped
    8-connected on the tile grid: a blob's pixels are 8-connected, so its tiles are too and it
    lies in one group; pixels just outside a group's tiles are at or below the level. The groups
    that hold a tile above ``seed_level`` give their bounding boxes (clipped to the H x W frame),
    merged where they overlap so that no window cuts a blob of another group, and so that a
    blob in the hole of another lies in the same window as it.
    """
    th, tw = flags.shape
    seen = np.zeros((th, tw), np.uint8)
    stack = np.empty(th * tw, np.int64)
    boxes = np.empty((min(max_windows, 64), 4), np.int64)
    k = 0
    for ty in range(th):
        for tx in range(tw):
            if seen[ty, tx] or not flags[ty, tx] & 1:
                continue
            if k == max_windows:
                return boxes[:0], False
            if k == boxes.shape[0]:
                grown = np.empty((2 * k, 4), np.int64)
                for a in range(k):
                    for c in range(4):
                        grown[a, c] = boxes[a, c]
                boxes = grown
            seen[ty, tx] = 1
            stack[0] = ty * tw + tx
            n = 1
            x0, y0, x1, y1 = tx, ty, tx, ty
            while n:
                n -= 1
                cy, cx = divmod(stack[n], tw)
                x0, x1 = min(x0, cx), max(x1, cx)
                y0, y1 = min(y0, cy), max(y1, cy)
                for ny in range(max(cy - 1, 0), min(cy + 2, th)):
                    for nx in range(max(cx - 1, 0), min(cx + 2, tw)):
                        if not seen[ny, nx] and flags[ny, nx]:
                            seen[ny, nx] = 1
                            stack[n] = ny * tw + nx
                            n += 1
            boxes[k, 0] = x0 * tile
            boxes[k, 1] = y0 * tile
            boxes[k, 2] = min((x1 + 1) * tile, W)
            boxes[k, 3] = min((y1 + 1) * tile, H)
            k += 1
    out = merge_boxes(boxes[:k])
    cover = 0
    for i in range(out.shape[0]):
        cover += (out[i, 2] - out[i, 0]) * (out[i, 3] - out[i, 1])
    if cover > max_share * H * W:
        return boxes[:0], False
    return out, True


@_jit
def threshold_mosaic(image, level, boxes):
    """The binary image ``255 * (image > level)`` of each window laid side by side, a column of
    zeros after each (8-connected blobs of two windows never touch): (mosaic (h, w) uint8, dx
    (w,), dy (w,)) with frame x = mosaic x + dx[mosaic x], frame y = mosaic y + dy[mosaic x]."""
    k = boxes.shape[0]
    h, w = 0, 0
    for i in range(k):
        h = max(h, boxes[i, 3] - boxes[i, 1])
        w += boxes[i, 2] - boxes[i, 0] + 1
    mosaic = np.zeros((h, w), np.uint8)
    dx = np.empty(w, np.int64)
    dy = np.empty(w, np.int64)
    o = 0
    for i in range(k):
        x0, y0, x1, y1 = boxes[i, 0], boxes[i, 1], boxes[i, 2], boxes[i, 3]
        for y in range(y0, y1):
            src = image[y]
            dst = mosaic[y - y0]
            for x in range(x0, x1):
                dst[o + x - x0] = 255 if src[x] > level else 0
        dx[o:o + x1 - x0 + 1] = x0 - o
        dy[o:o + x1 - x0 + 1] = y0
        o += x1 - x0 + 1
    return mosaic, dx, dy


@_jit
def contour_stats(image, level, pts, lengths, dx, dy):
    """Per contour (points ``pts`` (m, 2) int32 (x, y) of all contours one after the other,
    ``lengths`` (k,)), mapped to the frame by ``dx``, ``dy`` (:func:`threshold_mosaic`; ranges
    0 for a contour of the frame itself):

    uv (k, 2): the centroid of the closed contour polygon, what cv2.moments gives (Green's
    theorem, summed exactly in integers): with a_i = x_i y_{i+1} - x_{i+1} y_i the centroid is
    (sum (x_i + x_{i+1}) a_i, sum (y_i + y_{i+1}) a_i) / (3 sum a_i); a contour of zero area (one
    pixel, a line one pixel wide) takes the mean of its points.
    area (k,): pixels of ``image`` above ``level`` in the contour's bounding box (what
    cv2.countNonZero of the binary image there gives); peak (k,): the box's brightest pixel.
    key (k,): y * W + x of the contour's first point (its raster-first pixel), by which
    cv2.findContours lists the external contours of a whole frame (descending).
    """
    k = lengths.shape[0]
    W = image.shape[1]
    uv = np.empty((k, 2))
    area = np.empty(k, np.int64)
    peak = np.empty(k)
    key = np.empty(k, np.int64)
    s = 0
    for c in range(k):
        n = lengths[c]
        a = 0
        a10 = 0
        a01 = 0
        sx = 0
        sy = 0
        bx0, by0, bx1, by1 = W, image.shape[0], -1, -1
        mx = pts[s + n - 1, 0]
        xp, yp = mx + dx[mx], pts[s + n - 1, 1] + dy[mx]
        for i in range(s, s + n):
            mx = pts[i, 0]
            x, y = np.int64(mx + dx[mx]), np.int64(pts[i, 1] + dy[mx])
            d = xp * y - x * yp
            a += d
            a10 += (xp + x) * d
            a01 += (yp + y) * d
            sx += x
            sy += y
            bx0, bx1 = min(bx0, x), max(bx1, x)
            by0, by1 = min(by0, y), max(by1, y)
            xp, yp = x, y
        if a == 0:
            uv[c, 0], uv[c, 1] = sx / n, sy / n
        else:
            uv[c, 0], uv[c, 1] = a10 / (3 * a), a01 / (3 * a)
        mx = pts[s, 0]
        key[c] = (pts[s, 1] + dy[mx]) * W + mx + dx[mx]
        cnt = 0
        m = image[by0, bx0]
        for y in range(by0, by1 + 1):
            row = image[y]
            for x in range(bx0, bx1 + 1):
                v = row[x]
                cnt += v > level
                if v > m:
                    m = v
        area[c] = cnt
        peak[c] = m
        s += n
    return uv, area, peak, key


@_jit
def blob_sums(low_img, low_level, seed_img, seed_level, signal, raw, boxes, saturation,
              block_stride):
    """Sums of every seeded blob in the windows ``boxes`` (k, 4) [x0, y0, x1, y1) px.

    A blob is an 8-connected set of member pixels (``low_img > low_level`` or ``seed_img >
    seed_level``) with at least one seed (``seed_img > seed_level``); each window must hold its
    blobs whole and the windows must not overlap (:func:`tile_windows`, or one window: the
    frame). Returns (stats (n, 12) float64, key (n,) int64), per blob: area, m00, m10, m01
    (weights max(signal, 0)), sx, sy, sxx, syy, sxy (pixel coordinates), saturated pixels
    (``raw >= saturation``), peak raw value, peak signal; key: the smallest 2 x 2 block index
    (y >> 1) * block_stride + (x >> 1) of its pixels, the order in which
    cv2.connectedComponents numbers the blobs of a whole frame. Integer sums: exact.
    """
    cap = 64
    stats = np.empty((cap, 12))
    keys = np.empty(cap, np.int64)
    nb = 0
    for b in range(boxes.shape[0]):
        x0, y0, x1, y1 = boxes[b, 0], boxes[b, 1], boxes[b, 2], boxes[b, 3]
        w = x1 - x0
        h = y1 - y0
        seen = np.zeros((h, w), np.uint8)
        stack_y = np.empty(h * w, np.int64)  # window coordinates of the pixels to visit
        stack_x = np.empty(h * w, np.int64)
        for y in range(y0, y1):
            for x in range(x0, x1):
                if seen[y - y0, x - x0] or not seed_img[y, x] > seed_level:
                    continue
                seen[y - y0, x - x0] = 1
                stack_y[0], stack_x[0] = y - y0, x - x0
                n = 1
                area = 0
                m00 = m10 = m01 = 0
                sx = sy = sxx = syy = sxy = 0
                nsat = 0
                praw = raw[y, x]
                psig = signal[y, x]
                key = (y >> 1) * block_stride + (x >> 1)
                while n:
                    n -= 1
                    cy, cx = stack_y[n], stack_x[n]
                    py, px = cy + y0, cx + x0
                    s = np.int64(signal[py, px])
                    r = raw[py, px]
                    area += 1
                    if s > 0:
                        m00 += s
                        m10 += s * px
                        m01 += s * py
                    sx += px
                    sy += py
                    sxx += px * px
                    syy += py * py
                    sxy += px * py
                    nsat += r >= saturation
                    praw = max(praw, r)
                    psig = max(psig, signal[py, px])
                    key = min(key, (py >> 1) * block_stride + (px >> 1))
                    for ny in range(max(cy - 1, 0), min(cy + 2, h)):
                        srow, lrow, qrow = seen[ny], low_img[ny + y0], seed_img[ny + y0]
                        for nx in range(max(cx - 1, 0), min(cx + 2, w)):
                            if not srow[nx] and (lrow[nx + x0] > low_level
                                                 or qrow[nx + x0] > seed_level):
                                srow[nx] = 1
                                stack_y[n], stack_x[n] = ny, nx
                                n += 1
                if nb == cap:
                    cap *= 2
                    grown = np.empty((cap, 12))
                    kg = np.empty(cap, np.int64)
                    for a in range(nb):
                        kg[a] = keys[a]
                        for c in range(12):
                            grown[a, c] = stats[a, c]
                    stats, keys = grown, kg
                row = stats[nb]
                row[0], row[1], row[2], row[3] = area, m00, m10, m01
                row[4], row[5], row[6], row[7], row[8] = sx, sy, sxx, syy, sxy
                row[9], row[10], row[11] = nsat, praw, psig
                keys[nb] = key
                nb += 1
    return stats[:nb].copy(), keys[:nb].copy()


@_jit
def blob_table(stats, keys, min_area, max_area, max_elongation, min_peak):
    """Gate and order the blobs of :func:`blob_sums`: rows sorted by ``keys`` (stable), then
    (uv (k, 2), area (k,), peak raw (k,), signal m00 (k,), saturated (k,), elongation (k,),
    number of blobs before gating) of those with min_area <= area <= max_area, elongation <=
    max_elongation, peak signal >= min_peak and m00 > 0. The elongation is sqrt(lambda_max /
    lambda_min) of the blob's pixel covariance, pixels as unit squares (variance 1/12 per axis)."""
    order = np.argsort(keys, kind="mergesort")
    nb = order.shape[0]
    uv = np.empty((nb, 2))
    area = np.empty(nb, np.int64)
    peak = np.empty(nb)
    signal = np.empty(nb)
    sat = np.empty(nb, np.bool_)
    elong = np.empty(nb)
    k = 0
    for j in range(nb):
        r = stats[order[j]]
        a, m00, m10, m01 = r[0], r[1], r[2], r[3]
        n = max(a, 1.0)
        mx, my = r[4] / n, r[5] / n
        cxx = r[6] / n - mx * mx + 1.0 / 12.0
        cyy = r[7] / n - my * my + 1.0 / 12.0
        cxy = r[8] / n - mx * my
        tr, det = cxx + cyy, cxx * cyy - cxy * cxy
        disc = np.sqrt(max(tr * tr / 4.0 - det, 0.0))
        lmax, lmin = tr / 2.0 + disc, max(tr / 2.0 - disc, 1e-12)
        e = np.sqrt(lmax / lmin)
        if (a >= min_area and a <= max_area and e <= max_elongation and r[11] >= min_peak
                and m00 > 0):
            uv[k, 0], uv[k, 1] = m10 / m00, m01 / m00
            area[k], peak[k], signal[k], sat[k], elong[k] = np.int64(a), r[10], m00, r[9] > 0, e
            k += 1
    return uv[:k].copy(), area[:k].copy(), peak[:k].copy(), signal[:k].copy(), sat[:k].copy(), \
        elong[:k].copy(), nb
