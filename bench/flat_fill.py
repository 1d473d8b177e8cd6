"""A flat-colour polygon fill into an RGB image: the job ``cv2.fillPoly`` does, for the
benchmark's flat-fill row and its correctness check (not part of the installed package).

rasterjit itself never fills a polygon with one colour into RGB (a frame goes through the
visibility buffer of ``kernels.rasterize``), so this kernel lives here.  It decides its
pixels with the product's fill rule, ``kernels.raster.span_cols`` / ``col_range`` (the
functions the raster and shadow kernels use), so the row measures that fill rule, and the
fill-rule tests (tests/test_raster.py) hold it to watertightness."""
import numpy as np
from numba import njit, prange
from numba import uint64 as U

from rasterjit.kernels._config import CACHE, ERRORS, PARALLEL
from rasterjit.kernels.raster import col_range, span_cols

#: Rows are dealt to the threads in this many interleaved stripes (stripe t has rows
#: t, t + STRIPES, ...), so a triangle's rows are shared evenly whatever its shape.
STRIPES = 64


@njit(parallel=PARALLEL, cache=CACHE, error_model=ERRORS)
def fill_flat(rgb, vx, vy, start, colors):
    """Flat-colour fill of convex polygons into a C-contiguous (H, W, 3) uint8 image, later
    polygons over earlier ones; polygon ``f`` owns the vertices ``start[f]:start[f+1]`` of
    ``vx``, ``vy`` (screen pixels, any finite float64: spans are clipped to the screen) and
    has the colour ``colors[f]``.  The fill rule is the product's (kernels/raster.py).  A
    span is a loop of three byte stores a pixel at unsigned offsets (no negative-index
    test): copying it from a pattern in slices was slower, and far slower where Numba
    compiles the slices serially."""
    H, W = rgb.shape[0], rgb.shape[1]
    flat = rgb.reshape(-1)
    n = len(start) - 1
    r0 = np.empty(n, np.int64)
    r1 = np.empty(n, np.int64)
    for f in range(n):
        lo = np.inf
        hi = -np.inf
        for i in range(start[f], start[f + 1]):
            lo = min(lo, vy[i])
            hi = max(hi, vy[i])
        r0[f], r1[f] = col_range(lo, hi, H)
    for t in prange(STRIPES):
        for row in range(t, H, STRIPES):
            yc = row + 0.5
            for f in range(n):
                c0, c1 = span_cols(vx, vy, start, r0, r1, f, row, yc, W)
                if c1 <= c0:
                    continue
                a, b, c = colors[f, 0], colors[f, 1], colors[f, 2]
                for o in range(U(3 * (row * W + c0)), U(3 * (row * W + c1)), U(3)):
                    flat[o] = a
                    flat[o + U(1)] = b
                    flat[o + U(2)] = c
