"""Line drawing kernels (Numba only).

``draw_lines``: Bresenham's line, generalised to sub-pixel endpoints: along the major axis
every pixel centre from the first endpoint's pixel to the last's gets one pixel, at the
minor coordinate rounded from the exact line (the pixels integer Bresenham picks for integer
endpoints).  ``draw_lines_wu``: Xiaolin Wu's anti-aliased line: at every major-axis pixel
the two pixels straddling the exact line share its coverage, blended over the image.

The kernels run rows in parallel: the rows are dealt to workers as in every kernel
(kernels._config.WORKERS: worker t has rows t, t + workers, ...), a worker draws only the
pixels of its rows, and every pixel sees its segments in the serial order, so the picture
is the same for any number of workers.

Each segment is first clipped analytically to the screen (in floating point, before any
conversion to an index), so endpoints at +-1e12 cost only the pixels on the screen, and no
pixel outside is ever written.
"""
import math

import numpy as np
from numba import njit, prange
from numba import uint64 as U

from ._config import CACHE, WORKERS, first_row, parallel_kernel


@njit(cache=CACHE, inline="always")
def _clamp(x, lo, hi):
    return min(max(x, lo), hi)


@njit(cache=CACHE, inline="always")
def _axis_range(a0, a1, b0, b1, n_major, n_minor, margin):
    """Major-axis pixel range [lo, hi] of the segment a0 <= a1 whose minor coordinate is
    within `margin` pixels of the screen; pixel-index space (pixel centres at integers)."""
    lo = math.floor(_clamp(a0, -2.0, n_major + 1.0) + 0.5)
    hi = math.floor(_clamp(a1, -2.0, n_major + 1.0) + 0.5)
    lo = max(lo, 0.0)
    hi = min(hi, n_major - 1.0)
    if a1 != a0:
        m = (b1 - b0) / (a1 - a0)
        if m != 0.0:
            ca = a0 + (-0.5 - margin - b0) / m
            cb = a0 + (n_minor - 0.5 + margin - b0) / m
            if ca > cb:
                ca, cb = cb, ca
            lo = max(lo, math.floor(_clamp(ca, -2.0, n_major + 1.0)))
            hi = min(hi, math.ceil(_clamp(cb, -2.0, n_major + 1.0)))
    return lo, hi


@njit(cache=CACHE, inline="always")
def _strides(x_major, W):
    """Byte strides in a C-contiguous (H, W, 3) image of one step along a segment's major
    axis and along its minor axis, unsigned (no negative-index test on any access)."""
    row, col = U(3 * W), U(3)
    return (col, row) if x_major else (row, col)


@njit(cache=CACHE, inline="always")
def _put_at(flat, o, c0, c1, c2):
    flat[o] = c0
    flat[o + U(1)] = c1
    flat[o + U(2)] = c2


@njit(cache=CACHE, inline="always")
def _blend_at(flat, o, f0, f1, f2, w):
    """Blend the pixel at byte offset o towards the colour (f0, f1, f2) by weight w."""
    v = float(flat[o])
    flat[o] = int(v + w * (f0 - v) + 0.5)
    v = float(flat[o + U(1)])
    flat[o + U(1)] = int(v + w * (f1 - v) + 0.5)
    v = float(flat[o + U(2)])
    flat[o + U(2)] = int(v + w * (f2 - v) + 0.5)


@njit(cache=CACHE, inline="always")
def _segment(rgb, ax, ay, bx, by):
    """Endpoints in pixel-index space, the major axis first: (a0, b0, a1, b1, n_major,
    n_minor, x_major), with a0 <= a1."""
    H, W = rgb.shape[0], rgb.shape[1]
    x_major = abs(bx - ax) >= abs(by - ay)
    if x_major:
        a0, b0, a1, b1, nM, nm = ax, ay, bx, by, float(W), float(H)
    else:
        a0, b0, a1, b1, nM, nm = ay, ax, by, bx, float(H), float(W)
    if a1 < a0:
        a0, a1, b0, b1 = a1, a0, b1, b0
    return a0, b0, a1, b1, nM, nm, x_major


@njit(cache=CACHE, inline="always")
def _prepare(rgb, x0, y0, x1, y1, margin):
    """A segment in screen pixels -> (ok, a0, b0, a1, b1, n_minor, x_major, lo, hi, slope):
    its endpoints in pixel-index space along the major axis (a0 <= a1), the clipped range
    [lo, hi] of major-axis pixels within `margin` of the screen, and the slope; ok is False
    for a non-finite endpoint or a segment off the screen."""
    ax, ay, bx, by = x0 - 0.5, y0 - 0.5, x1 - 0.5, y1 - 0.5
    a0, b0, a1, b1, nM, nm, x_major = _segment(rgb, ax, ay, bx, by)
    finite = math.isfinite(ax) and math.isfinite(ay) and math.isfinite(bx) and math.isfinite(by)
    lo, hi = _axis_range(a0, a1, b0, b1, nM, nm, margin) if finite else (1.0, 0.0)
    m = (b1 - b0) / (a1 - a0) if a1 != a0 else 0.0
    return finite and lo <= hi, a0, b0, a1, b1, nm, x_major, lo, hi, m


@njit(cache=CACHE)
def _prepare_all(rgb, x0, y0, x1, y1, margin):
    """:func:`_prepare` of every segment: ``kind[i]`` (0 off the screen, 1 x-major,
    2 y-major) and ``seg[i] = (a0, b0, a1, nm, lo, hi, m)``."""
    n = len(x0)
    kind = np.zeros(n, np.int8)
    seg = np.empty((n, 7))
    for i in range(n):
        ok, a0, b0, a1, b1, nm, x_major, lo, hi, m = _prepare(rgb, x0[i], y0[i], x1[i], y1[i], margin)
        if ok:
            kind[i] = 1 if x_major else 2
            seg[i, 0], seg[i, 1], seg[i, 2], seg[i, 3] = a0, b0, a1, nm
            seg[i, 4], seg[i, 5], seg[i, 6] = lo, hi, m
    return kind, seg


@njit(cache=CACHE, inline="always")
def _unpack(kind, seg, i):
    """Prepared segment i (see :func:`_prepare_all`): (a0, b0, a1, nm, lo, hi, m, x_major)."""
    return seg[i, 0], seg[i, 1], seg[i, 2], seg[i, 3], seg[i, 4], seg[i, 5], seg[i, 6], kind[i] == 1


@njit(cache=CACHE, inline="always")
def _rows_of(a0, b0, m, lo, hi, nm):
    """Rows rmin..rmax (clamped to the screen) that an x-major segment's pixels lo..hi can
    touch: its minor coordinate b0 + (k - a0) m at both ends, with two rows to spare."""
    va = _clamp(b0 + (lo - a0) * m, -4.0, nm + 4.0)
    vb = _clamp(b0 + (hi - a0) * m, -4.0, nm + 4.0)
    rmin = max(int(math.floor(min(va, vb))) - 2, 0)
    rmax = min(int(math.floor(max(va, vb))) + 3, int(nm) - 1)
    return rmin, rmax


@njit(cache=CACHE, inline="always")
def _row_window(r, a0, b0, m, d_lo, d_hi, lo, hi):
    """Major-axis pixels k0..k1 (within lo..hi) of an x-major segment whose minor coordinate
    b0 + (k - a0) m lies in [r + d_lo, r + d_hi), with a pixel to spare at both ends (the
    caller tests each pixel's row exactly); all of lo..hi for a horizontal segment near r."""
    if m == 0.0:
        if r + d_lo - 1.0 <= b0 <= r + d_hi + 1.0:
            return int(lo), int(hi)
        return 1, 0
    ka = a0 + (r + d_lo - b0) / m
    kb = a0 + (r + d_hi - b0) / m
    if ka > kb:
        ka, kb = kb, ka
    k0 = max(lo, math.floor(_clamp(ka, lo - 2.0, hi + 2.0)) - 1.0)
    k1 = min(hi, math.ceil(_clamp(kb, lo - 2.0, hi + 2.0)) + 1.0)
    return int(k0), int(k1)


@parallel_kernel()
def draw_lines(rgb, x0, y0, x1, y1, colors, workers=WORKERS):
    """Draw segments (x0, y0) -> (x1, y1) (screen pixels, centres at +0.5) into the
    C-contiguous (H, W, 3) uint8 image with colours (n, 3) uint8; later segments over
    earlier ones.  Non-finite endpoints are skipped.  Worker t of ``workers`` draws the
    pixels of rows t, t + workers, ...."""
    W = rgb.shape[1]
    flat = rgb.reshape(-1)
    kind, seg = _prepare_all(rgb, x0, y0, x1, y1, 0.0)
    nw = max(1, workers)
    for t in prange(nw):
        for i in range(len(x0)):
            if kind[i] == 0:
                continue
            a0, b0, a1, nm, lo, hi, m, x_major = _unpack(kind, seg, i)
            c0, c1, c2 = colors[i, 0], colors[i, 1], colors[i, 2]
            sk, sj = _strides(x_major, W)
            if x_major:   # the row is the minor coordinate: this worker's rows, each the
                # pixels k whose rounded minor coordinate is that row
                rmin, rmax = _rows_of(a0, b0, m, lo, hi, nm)
                for r in range(first_row(rmin, t, nw), rmax + 1, nw):
                    k0, k1 = _row_window(r, a0, b0, m, -0.5, 0.5, lo, hi)
                    for k in range(k0, k1 + 1):
                        b = math.floor(b0 + (k - a0) * m + 0.5)
                        if b != r:
                            continue
                        _put_at(flat, U(k) * sk + U(r) * sj, c0, c1, c2)
            else:         # the row is k: this worker's rows
                for k in range(first_row(int(lo), t, nw), int(hi) + 1, nw):
                    b = math.floor(b0 + (k - a0) * m + 0.5)
                    if b < 0.0 or b > nm - 1.0:
                        continue
                    _put_at(flat, U(k) * sk + U(int(b)) * sj, c0, c1, c2)


@njit(cache=CACHE, inline="always")
def _wu_weights(k, a0, a1, b0, m):
    """Xiaolin Wu at major-axis pixel k: (ok, j, w0, w1), the minor pixel j = floor(b) under
    the exact line and the weights of pixels j and j + 1 (ok False: k is past an end)."""
    span = min(a1, k + 0.5) - max(a0, k - 0.5)
    if a1 == a0:
        span = 1.0
    if span <= 0.0:
        return False, 0.0, 0.0, 0.0
    span = min(span, 1.0)
    b = b0 + (k - a0) * m
    j = math.floor(b)
    frac = b - j
    return True, j, (1.0 - frac) * span, frac * span


@njit(cache=CACHE, inline="always")
def _wu_pixel(flat, o, sj, k, a0, a1, b0, m, f0, f1, f2, lo_j, hi_j):
    """Wu's two pixels j, j + 1 at major-axis pixel k, those within lo_j..hi_j (o: the byte
    offset of minor pixel 0)."""
    ok, j, w0, w1 = _wu_weights(k, a0, a1, b0, m)
    if not ok:
        return
    # unsigned and modular: for j = -1, o + sj is still pixel j + 1 = 0
    o = o + U(int(j)) * sj
    if lo_j <= j <= hi_j:
        _blend_at(flat, o, f0, f1, f2, w0)
    if lo_j <= j + 1.0 <= hi_j:
        _blend_at(flat, o + sj, f0, f1, f2, w1)


@njit(cache=CACHE, inline="always")
def _wu_row_pixel(flat, o, k, a0, a1, b0, m, f0, f1, f2, r):
    """Wu's pixel in row r at major-axis pixel k (byte offset o), if the line covers it."""
    ok, j, w0, w1 = _wu_weights(k, a0, a1, b0, m)
    if not ok:
        return
    if j == r:
        _blend_at(flat, o, f0, f1, f2, w0)
    elif j + 1.0 == r:
        _blend_at(flat, o, f0, f1, f2, w1)


@parallel_kernel()
def draw_lines_wu(rgb, x0, y0, x1, y1, colors, workers=WORKERS):
    """Anti-aliased segments (Xiaolin Wu) into a C-contiguous (H, W, 3) uint8 image: at
    every major-axis pixel k the exact line's minor coordinate b splits its coverage
    between pixels floor(b) and floor(b) + 1 (weights 1 - frac, frac), scaled at the two
    ends by the part of pixel k the segment spans; each pixel is blended towards the colour
    by its weight.  Worker t of ``workers`` draws the pixels of rows t, t + workers, ...."""
    W = rgb.shape[1]
    flat = rgb.reshape(-1)
    kind, seg = _prepare_all(rgb, x0, y0, x1, y1, 1.0)
    nw = max(1, workers)
    for t in prange(nw):
        for i in range(len(x0)):
            if kind[i] == 0:
                continue
            a0, b0, a1, nm, lo, hi, m, x_major = _unpack(kind, seg, i)
            f0, f1, f2 = float(colors[i, 0]), float(colors[i, 1]), float(colors[i, 2])
            sk, sj = _strides(x_major, W)
            if x_major:   # rows are minor pixels: this worker's rows, each the pixels k
                # whose pair of rows floor(b), floor(b) + 1 holds it
                rmin, rmax = _rows_of(a0, b0, m, lo, hi, nm)
                for r in range(first_row(rmin, t, nw), rmax + 1, nw):
                    k0, k1 = _row_window(r, a0, b0, m, -1.0, 1.0, lo, hi)
                    for k in range(k0, k1 + 1):
                        _wu_row_pixel(flat, U(k) * sk + U(r) * sj, k, a0, a1, b0, m, f0, f1, f2, r)
            else:         # the row is k: this worker's rows
                for k in range(first_row(int(lo), t, nw), int(hi) + 1, nw):
                    _wu_pixel(flat, U(k) * sk, sj, k, a0, a1, b0, m, f0, f1, f2, 0.0, nm - 1.0)
