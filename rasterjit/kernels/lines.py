"""Line drawing kernels (Numba only).

``draw_lines``: Bresenham's line, generalised to sub-pixel endpoints: along the major axis
every pixel centre from the first endpoint's pixel to the last's gets one pixel, at the
minor coordinate rounded from the exact line (the pixels integer Bresenham picks for integer
endpoints).  ``draw_lines_wu``: Xiaolin Wu's anti-aliased line: at every major-axis pixel
the two pixels straddling the exact line share its coverage, blended over the image.

The kernels run rows in parallel, in the one scheme of every kernel (kernels._config.WORKERS:
rows dealt to ``workers`` workers, the count passed explicitly), dealt in bands of
:data:`BAND` rows: band g (rows g BAND .. g BAND + BAND - 1) is worker g mod workers'.  A
worker draws its bands one after the other, in each every segment that reaches it and of
that segment only the run of major-axis pixels whose minor pixel can fall in the band
(computed from the line's equation, so a worker walks about its share of the pixels, not
all of them), and the band stays in cache while it is drawn.  A pixel's value is a closed
form of its major-axis coordinate (no error term carried from the segment's start), so
where the walk begins does not change it; every pixel sees its segments in the serial
order; the picture is the same for any number of workers.

Each segment is first clipped analytically to the screen (in floating point, before any
conversion to an index), so endpoints at +-1e12 cost only the pixels on the screen, and no
pixel outside is ever written.
"""
import math

import numpy as np
from numba import njit, prange
from numba import uint64 as U

from ._config import CACHE, ERRORS, WORKERS, parallel_kernel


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


@njit(cache=CACHE, error_model=ERRORS)
def _prepare_all(rgb, x0, y0, x1, y1, margin):
    """:func:`_prepare` of every segment: ``seg[i] = (a0, b0, a1, nm, lo, hi, m, 1 / m)``,
    ``kind[i]`` (0 off the screen, 1 x-major, 2 y-major) and ``rows[i] = (first, last)``,
    the screen rows segment i can touch (a superset; (0, -1), none, when off the screen)."""
    n = len(x0)
    kind = np.zeros(n, np.int8)
    seg = np.empty((n, 8))
    rows = np.empty((n, 2), np.int64)
    for i in range(n):
        ok, a0, b0, a1, b1, nm, x_major, lo, hi, m = _prepare(rgb, x0[i], y0[i], x1[i], y1[i], margin)
        rows[i, 0], rows[i, 1] = 0, -1
        if ok:
            kind[i] = 1 if x_major else 2
            seg[i, 0], seg[i, 1], seg[i, 2], seg[i, 3] = a0, b0, a1, nm
            seg[i, 4], seg[i, 5], seg[i, 6] = lo, hi, m
            seg[i, 7] = 1.0 / m if m != 0.0 else 0.0
            rows[i, 0], rows[i, 1] = _rows_of(a0, b0, m, lo, hi, nm) if x_major else (int(lo), int(hi))
    return kind, seg, rows


@njit(cache=CACHE, inline="always")
def _rows_of(a0, b0, m, lo, hi, nm):
    """Rows rmin..rmax (clamped to the screen) that an x-major segment's pixels lo..hi can
    touch: its minor coordinate b0 + (k - a0) m at both ends, with two rows to spare."""
    va = _clamp(b0 + (lo - a0) * m, -4.0, nm + 4.0)
    vb = _clamp(b0 + (hi - a0) * m, -4.0, nm + 4.0)
    rmin = max(int(math.floor(min(va, vb))) - 2, 0)
    rmax = min(int(math.floor(max(va, vb))) + 3, int(nm) - 1)
    return rmin, rmax


#: Rows a band.  The line kernels deal the rows to workers in bands of BAND rows (band g =
#: rows g BAND .. (g + 1) BAND - 1 goes to worker g mod workers): the rows-dealt-to-workers
#: scheme of every kernel (kernels._config.WORKERS) with runs of BAND rows, so that a worker
#: draws all the segments of one band while its 3 BAND W bytes stay in cache.
BAND = 32


@njit(cache=CACHE, inline="always")
def _band_window(kind, seg, i, r0, r1, d0, d1):
    """Segment i (see :func:`_prepare_all`) in the band of rows r0..r1 - 1: (a0, b0, a1, m,
    x_major, k0, k1, q0, q1), the major-axis pixels k0..k1 to walk and the range q0..q1 of
    minor pixels to keep (the band's rows for an x-major segment, the screen's columns for
    a y-major one).  For an x-major segment k0..k1 are the k whose minor coordinate
    b0 + (k - a0) m lies in [r0 + d0, r1 + d1], with a pixel to spare at both ends: a
    superset, as the caller tests each pixel's minor pixel."""
    a0, b0, a1, nm, lo, hi, m = seg[i, 0], seg[i, 1], seg[i, 2], seg[i, 3], seg[i, 4], seg[i, 5], seg[i, 6]
    if kind[i] == 2:   # the row is k
        return a0, b0, a1, m, False, max(lo, float(r0)), min(hi, float(r1 - 1)), 0.0, nm - 1.0
    q0, q1 = float(r0), float(r1 - 1)
    if m == 0.0:
        inside = r0 + d0 <= b0 <= r1 + d1
        return a0, b0, a1, m, True, (lo if inside else 1.0), (hi if inside else 0.0), q0, q1
    inv = seg[i, 7]
    ka = a0 + (r0 + d0 - b0) * inv
    kb = a0 + (r1 + d1 - b0) * inv
    if ka > kb:
        ka, kb = kb, ka
    k0 = max(lo, math.floor(_clamp(ka, lo - 2.0, hi + 2.0)) - 1.0)
    k1 = min(hi, math.ceil(_clamp(kb, lo - 2.0, hi + 2.0)) + 1.0)
    return a0, b0, a1, m, True, k0, k1, q0, q1


@parallel_kernel(error_model=ERRORS)
def draw_lines(rgb, x0, y0, x1, y1, colors, workers=WORKERS):
    """Draw segments (x0, y0) -> (x1, y1) (screen pixels, centres at +0.5) into the
    C-contiguous (H, W, 3) uint8 image with colours (n, 3) uint8; later segments over
    earlier ones.  Non-finite endpoints are skipped.  Worker t of ``workers`` draws the
    pixels of the bands of rows t, t + workers, ... (:data:`BAND`)."""
    H, W = rgb.shape[0], rgb.shape[1]
    flat = rgb.reshape(-1)
    kind, seg, rows = _prepare_all(rgb, x0, y0, x1, y1, 0.0)
    nw = max(1, workers)
    for t in prange(nw):
        for g in range(t, (H + BAND - 1) // BAND, nw):
            r0, r1 = g * BAND, min(H, (g + 1) * BAND)
            for i in range(len(x0)):
                if rows[i, 0] >= r1 or rows[i, 1] < r0:
                    continue
                a0, b0, a1, m, x_major, k0, k1, q0, q1 = _band_window(kind, seg, i, r0, r1, -0.5, -0.5)
                c0, c1, c2 = colors[i, 0], colors[i, 1], colors[i, 2]
                sk, sj = _strides(x_major, W)
                for k in range(int(k0), int(k1) + 1):
                    b = math.floor(b0 + (k - a0) * m + 0.5)
                    if b < q0 or b > q1:
                        continue
                    _put_at(flat, U(k) * sk + U(int(b)) * sj, c0, c1, c2)


@njit(cache=CACHE, inline="always")
def _wu_pixel(flat, o, sj, k, a0, a1, b0, m, f0, f1, f2, q0, q1):
    """Xiaolin Wu at major-axis pixel k: the minor pixel j = floor(b) under the exact line
    and j + 1 share its coverage (weights 1 - frac, frac), scaled by the part of pixel k the
    segment spans; those of j, j + 1 within q0..q1 are blended (o: the byte offset of minor
    pixel 0)."""
    span = min(a1, k + 0.5) - max(a0, k - 0.5)
    if a1 == a0:
        span = 1.0
    if span <= 0.0:
        return
    span = min(span, 1.0)
    b = b0 + (k - a0) * m
    j = math.floor(b)
    frac = b - j
    # unsigned and modular: for j = -1, o + sj is still pixel j + 1 = 0
    o = o + U(int(j)) * sj
    if q0 <= j <= q1:
        _blend_at(flat, o, f0, f1, f2, (1.0 - frac) * span)
    if q0 <= j + 1.0 <= q1:
        _blend_at(flat, o + sj, f0, f1, f2, frac * span)


@parallel_kernel(error_model=ERRORS)
def draw_lines_wu(rgb, x0, y0, x1, y1, colors, workers=WORKERS):
    """Anti-aliased segments (Xiaolin Wu) into a C-contiguous (H, W, 3) uint8 image: at
    every major-axis pixel k the exact line's minor coordinate b splits its coverage
    between pixels floor(b) and floor(b) + 1 (weights 1 - frac, frac), scaled at the two
    ends by the part of pixel k the segment spans; each pixel is blended towards the colour
    by its weight.  Worker t of ``workers`` draws the pixels of the bands of rows t,
    t + workers, ... (:data:`BAND`)."""
    H, W = rgb.shape[0], rgb.shape[1]
    flat = rgb.reshape(-1)
    kind, seg, rows = _prepare_all(rgb, x0, y0, x1, y1, 1.0)
    nw = max(1, workers)
    for t in prange(nw):
        for g in range(t, (H + BAND - 1) // BAND, nw):
            r0, r1 = g * BAND, min(H, (g + 1) * BAND)
            for i in range(len(x0)):
                if rows[i, 0] >= r1 or rows[i, 1] < r0:
                    continue
                a0, b0, a1, m, x_major, k0, k1, q0, q1 = _band_window(kind, seg, i, r0, r1, -1.0, 0.0)
                f0, f1, f2 = float(colors[i, 0]), float(colors[i, 1]), float(colors[i, 2])
                sk, sj = _strides(x_major, W)
                for k in range(int(k0), int(k1) + 1):
                    _wu_pixel(flat, U(k) * sk, sj, k, a0, a1, b0, m, f0, f1, f2, q0, q1)
