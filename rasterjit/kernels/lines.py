"""Line drawing kernels (Numba only).

``draw_lines``: Bresenham's line, generalised to sub-pixel endpoints: along the major axis
every pixel centre from the first endpoint's pixel to the last's gets one pixel, at the
minor coordinate rounded from the exact line (the pixels integer Bresenham picks for integer
endpoints).  ``draw_lines_wu``: Xiaolin Wu's anti-aliased line: at every major-axis pixel
the two pixels straddling the exact line share its coverage, blended over the image.

The kernels share rows between threads in the one scheme of every kernel: the rows are
dealt to ``workers`` workers (kernels._config.WORKERS; render passes the thread count), here
in bands, runs of up to :data:`BAND` rows (:func:`_band_rows`), band g going to worker
g mod workers (rasterize and to_levels deal runs of one row; :func:`_bands_of` spreads
fewer bands than workers).  A worker draws its bands one after the other, each while it
is in cache: every segment that reaches the band, in the
serial order, and of it only the run of major-axis pixels whose minor pixel falls in the
band.  A pixel is a closed form of its major-axis coordinate k (no error term carried
from the segment's start): Bresenham's minor pixel floor(b + 1/2), Wu's pair floor(b),
floor(b) + 1, of the exact line's b = b0 + (k - a0) m.  That floor is monotone in k, so a
band's pixels are one run, found from the line's crossings of the band's edges and made
exact at both ends by evaluating the closed form (:func:`_band_window`); the pixel loops
need no test a pixel, and the picture is the same for any number of workers.  Wu's kernel
computes a run's minor pixels and weights in one vectorised loop, then blends them;
Bresenham's computes and stores each pixel in one loop.

Each segment is first clipped analytically to the screen (in floating point, before any
conversion to an index), so endpoints at +-1e12 cost only the pixels on the screen, and no
pixel outside is ever written.
"""
import math

import numpy as np
from numba import njit, prange
from numba import uint64 as U

from ._config import CACHE, ERRORS, WORKERS, borrow, helper, parallel_kernel


@njit(cache=CACHE, inline="always")
def _clamp(x, lo, hi):
    return min(max(x, lo), hi)


@njit(cache=CACHE, inline="always")
def _axis_range(a0, a1, b0, b1, n_major, n_minor, margin):
    """Major-axis pixel range [lo, hi] of the segment a0 <= a1 whose minor coordinate is
    within `margin` pixels of the screen; pixel-index space (pixel centres at integers)."""
    lo = np.floor(_clamp(a0, -2.0, n_major + 1.0) + 0.5)
    hi = np.floor(_clamp(a1, -2.0, n_major + 1.0) + 0.5)
    lo = max(lo, 0.0)
    hi = min(hi, n_major - 1.0)
    if a1 != a0:
        m = (b1 - b0) / (a1 - a0)
        if m != 0.0:
            ca = a0 + (-0.5 - margin - b0) / m
            cb = a0 + (n_minor - 0.5 + margin - b0) / m
            if ca > cb:
                ca, cb = cb, ca
            lo = max(lo, np.floor(_clamp(ca, -2.0, n_major + 1.0)))
            hi = min(hi, np.ceil(_clamp(cb, -2.0, n_major + 1.0)))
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


@njit(cache=CACHE, inline="always")
def _minor(k, a0, b0, m, off):
    """The minor pixel floor(b + off) of major-axis pixel k, b = b0 + (k - a0) m the exact
    line's minor coordinate: Bresenham's pixel for off = 0.5, the first of Wu's two for
    off = 0.  Monotone in k (every rounding step is), so the k whose minor pixel lies in a
    range are a run."""
    return np.floor(b0 + (k - a0) * m + off)


@njit(cache=CACHE, inline="always")
def _in(q, q0, q1):
    return q0 <= q <= q1


#: A kernel's minor pixels (see :func:`_minor`): Bresenham's pixel floor(b + 1/2), or the
#: first of Wu's two, floor(b), reaching one pixel further (floor(b) + 1).  Floats, not
#: booleans, so that both kernels share one compiled :func:`_prepare_all` and
#: :func:`_band_window` (Numba specialises a callee on a literal boolean).
BRESENHAM = (0.5, 0.0)
WU = (0.0, 1.0)


@helper()
def _prepare_all(rgb, x0, y0, x1, y1, off, reach):
    """:func:`_prepare` of every segment, its range lo..hi cut to exactly the major-axis
    pixels that draw on the screen (minor pixel floor(b + off), or for Wu (reach 1) that
    pixel + 1, on it): ``seg[i] = (a0, b0, a1, nm, lo, hi, m, 1 / m)``, ``kind[i]`` (0 draws
    nothing, 1 x-major, 2 y-major) and ``rows[i] = (first, last)``, the rows segment i
    draws on ((0, -1) for none)."""
    n = len(x0)
    q0 = -reach
    kind = np.zeros(n, np.int8)
    seg = np.empty((n, 8))
    rows = np.empty((n, 2), np.int64)
    for i in range(n):
        ok, a0, b0, a1, b1, nm, x_major, lo, hi, m = _prepare(rgb, x0[i], y0[i], x1[i], y1[i], reach)
        rows[i, 0], rows[i, 1] = 0, -1
        if not ok:
            continue
        while lo <= hi and not _in(_minor(lo, a0, b0, m, off), q0, nm - 1.0):
            lo += 1.0
        while hi >= lo and not _in(_minor(hi, a0, b0, m, off), q0, nm - 1.0):
            hi -= 1.0
        if lo > hi:
            continue
        kind[i] = 1 if x_major else 2
        seg[i, 0], seg[i, 1], seg[i, 2], seg[i, 3] = a0, b0, a1, nm
        seg[i, 4], seg[i, 5], seg[i, 6] = lo, hi, m
        seg[i, 7] = 1.0 / m if m != 0.0 else 0.0
        if x_major:
            ra, rb = _minor(lo, a0, b0, m, off), _minor(hi, a0, b0, m, off)
            rows[i, 0] = int(max(min(ra, rb), 0.0))
            rows[i, 1] = int(min(max(ra, rb) + reach, nm - 1.0))
        else:
            rows[i, 0], rows[i, 1] = int(lo), int(hi)
    return kind, seg, rows


#: Rows a band (at most): the line kernels deal the rows to workers in bands
#: (:func:`_band_rows`, :func:`_bands_of`).
BAND = 64


@njit(cache=CACHE, inline="always")
def _band_rows(H, workers):
    """Rows a band: H // workers when that is BAND / 2 to BAND rows (every worker has a
    band), else BAND (fewer, long bands rather than many short ones: a band costs a run
    window a segment)."""
    h = H // workers
    return h if BAND // 2 <= h <= BAND else BAND


@njit(cache=CACHE, inline="always")
def _bands_of(t, n_bands, workers):
    """Worker t's bands, as range(first, n_bands, step): bands t, t + workers, ... (band g to
    worker g mod workers); with fewer bands than workers, the one band g with
    g workers // n_bands = t, if any, so that the bands spread over all the workers (and
    over the threads that share them)."""
    if n_bands >= workers:
        return t, workers
    g = (t * n_bands + workers - 1) // workers
    return (g, n_bands) if g < n_bands and g * workers // n_bands == t else (n_bands, 1)


@helper()
def _band_window(kind, seg, i, r0, r1, off, reach):
    """Segment i (see :func:`_prepare_all`) in the band of rows r0..r1 - 1: (a0, b0, a1, m,
    x_major, k0, k1), the run k0..k1 of its major-axis pixels that draw in the band
    (k0 > k1: none).  For an x-major segment: those whose minor pixel floor(b + off) is in
    the band or `reach` rows above it, from the line's crossings of the band's edges, made
    exact at both ends with :func:`_minor`."""
    a0, b0, a1, lo, hi, m = seg[i, 0], seg[i, 1], seg[i, 2], seg[i, 4], seg[i, 5], seg[i, 6]
    if kind[i] == 2:   # the row is k
        return a0, b0, a1, m, False, max(lo, float(r0)), min(hi, float(r1 - 1))
    q0, q1 = r0 - reach, r1 - 1.0
    if m == 0.0:
        inside = _in(_minor(lo, a0, b0, m, off), q0, q1)
        return a0, b0, a1, m, True, (lo if inside else 1.0), (hi if inside else 0.0)
    ka = a0 + (q0 - off - b0) * seg[i, 7]          # where b + off crosses q0 and q1 + 1
    kb = a0 + (q1 + 1.0 - off - b0) * seg[i, 7]
    if m > 0.0:
        k0 = max(lo, np.ceil(_clamp(ka, lo - 1.0, hi + 1.0)))
        k1 = min(hi, np.ceil(_clamp(kb, lo - 1.0, hi + 1.0)) - 1.0)
    else:
        k0 = max(lo, np.floor(_clamp(kb, lo - 1.0, hi + 1.0)) + 1.0)
        k1 = min(hi, np.floor(_clamp(ka, lo - 1.0, hi + 1.0)))
    while k0 > lo and _in(_minor(k0 - 1.0, a0, b0, m, off), q0, q1):
        k0 -= 1.0
    while k0 <= hi and not _in(_minor(k0, a0, b0, m, off), q0, q1):
        k0 += 1.0
    while k1 < hi and _in(_minor(k1 + 1.0, a0, b0, m, off), q0, q1):
        k1 += 1.0
    while k1 >= lo and not _in(_minor(k1, a0, b0, m, off), q0, q1):
        k1 -= 1.0
    return a0, b0, a1, m, True, k0, k1


@parallel_kernel(error_model=ERRORS)
def draw_lines(rgb, x0, y0, x1, y1, colors, workers=WORKERS):
    """Draw segments (x0, y0) -> (x1, y1) (screen pixels, centres at +0.5) into the
    C-contiguous (H, W, 3) uint8 image with colours (n, 3) uint8; later segments over
    earlier ones.  Non-finite endpoints are skipped.  Worker t of ``workers`` draws the
    pixels of its bands (:func:`_bands_of`)."""
    H, W = rgb.shape[0], rgb.shape[1]
    flat = rgb.reshape(-1)
    kind, seg, rows = _prepare_all(rgb, x0, y0, x1, y1, *BRESENHAM)
    nw = max(1, workers)
    h = _band_rows(H, nw)
    nb = (H + h - 1) // h
    for t in prange(nw):
        kind_t, seg_t = borrow((kind, seg))   # no reference counts a segment (see borrow)
        g0, step = _bands_of(t, nb, nw)
        for g in range(g0, nb, step):
            r0, r1 = g * h, min(H, (g + 1) * h)
            for i in range(len(x0)):
                if rows[i, 0] >= r1 or rows[i, 1] < r0:
                    continue
                a0, b0, a1, m, x_major, k0, k1 = _band_window(kind_t, seg_t, i, r0, r1, *BRESENHAM)
                sk, sj = _strides(x_major, W)
                # offset and store in one loop: a separate loop of offsets vectorises only
                # with AVX-512's float-to-int64 conversions and 64-bit multiplies (without
                # them, on AVX2, it was the slower way)
                ka, n = int(k0), int(k1 - k0) + 1
                c0, c1, c2 = colors[i, 0], colors[i, 1], colors[i, 2]
                for q in range(n):
                    _put_at(flat, U(ka + q) * sk + U(int(_minor(ka + q, a0, b0, m, 0.5))) * sj,
                            c0, c1, c2)


@njit(cache=CACHE, inline="always")
def _wu_run(jb, wb, k0, n, a0, a1, b0, m):
    """Xiaolin Wu at major-axis pixels k0 .. k0 + n - 1: jb[q] = j = floor(b), the minor pixel
    under the exact line, and wb[q, 0], wb[q, 1], the coverage of pixels j and j + 1
    (1 - frac, frac), scaled by the part of pixel k the segment spans (0 past an end: blending
    by 0 leaves a pixel as it is); branch-free, so the loop vectorises."""
    point = a1 == a0
    for q in range(n):
        k = k0 + q
        span = min(a1, k + 0.5) - max(a0, k - 0.5)
        span = 1.0 if point else min(max(span, 0.0), 1.0)
        b = b0 + (k - a0) * m
        j = np.floor(b)
        frac = b - j
        jb[q] = j
        wb[q, 0] = (1.0 - frac) * span
        wb[q, 1] = frac * span


@parallel_kernel(error_model=ERRORS)
def draw_lines_wu(rgb, x0, y0, x1, y1, colors, workers=WORKERS):
    """Anti-aliased segments (Xiaolin Wu) into a C-contiguous (H, W, 3) uint8 image: at
    every major-axis pixel k the exact line's minor coordinate b splits its coverage
    between pixels floor(b) and floor(b) + 1 (weights 1 - frac, frac), scaled at the two
    ends by the part of pixel k the segment spans; each pixel is blended towards the colour
    by its weight.  Worker t of ``workers`` draws the pixels of its bands (:func:`_bands_of`)."""
    H, W = rgb.shape[0], rgb.shape[1]
    flat = rgb.reshape(-1)
    kind, seg, rows = _prepare_all(rgb, x0, y0, x1, y1, *WU)
    nw = max(1, workers)
    h = _band_rows(H, nw)
    nb = (H + h - 1) // h
    for t in prange(nw):
        jb = np.empty(max(H, W))
        wb = np.empty((max(H, W), 2))
        kind_t, seg_t = borrow((kind, seg))
        g0, step = _bands_of(t, nb, nw)
        for g in range(g0, nb, step):
            r0, r1 = g * h, min(H, (g + 1) * h)
            for i in range(len(x0)):
                if rows[i, 0] >= r1 or rows[i, 1] < r0:
                    continue
                a0, b0, a1, m, x_major, k0, k1 = _band_window(kind_t, seg_t, i, r0, r1, *WU)
                ka, n = int(k0), int(k1 - k0) + 1
                _wu_run(jb, wb, ka, n, a0, a1, b0, m)
                # the run has j in q0 - 1 .. q1, the band's rows or the screen's columns:
                # of the pair j, j + 1 only j can fall below them, only j + 1 above
                q0, q1 = (float(r0), r1 - 1.0) if x_major else (0.0, seg[i, 3] - 1.0)
                f0, f1, f2 = float(colors[i, 0]), float(colors[i, 1]), float(colors[i, 2])
                sk, sj = _strides(x_major, W)
                for q in range(n):
                    j = jb[q]
                    # unsigned and modular: for j = -1, o + sj is still pixel j + 1 = 0
                    o = U(ka + q) * sk + U(int(j)) * sj
                    if j >= q0:
                        _blend_at(flat, o, f0, f1, f2, wb[q, 0])
                    if j + 1.0 <= q1:
                        _blend_at(flat, o + sj, f0, f1, f2, wb[q, 1])
