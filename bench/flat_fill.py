"""A flat-colour polygon fill into an RGB image: the job ``cv2.fillPoly`` does, for the
benchmark's flat-fill row and its correctness check (not part of the installed package).

rasterjit itself never fills a polygon with one colour into RGB (a frame goes through the
visibility buffer of ``kernels.rasterize``), so this kernel lives here.  It decides its
pixels with the product's fill rule, ``kernels.raster.row_crossings`` / ``crossing_cols``
(the functions the raster and shadow kernels use), so the row measures that fill rule, and
the fill-rule tests (tests/test_raster.py) hold it to watertightness."""
import numpy as np
from numba import njit, prange
from numba import uint64 as U

from rasterjit.kernels._config import CACHE, ERRORS, PARALLEL, borrow
from rasterjit.kernels.raster import col_range, copy_into, crossing_cols, row_crossings


@njit(parallel=PARALLEL, cache=CACHE, error_model=ERRORS)
def fill_flat(rgb, vx, vy, start, colors, workers):
    """Flat-colour fill of convex polygons into a C-contiguous (H, W, 3) uint8 image, later
    polygons over earlier ones; polygon ``f`` owns the vertices ``start[f]:start[f+1]`` of
    ``vx``, ``vy`` (screen pixels, any finite float64: spans are clipped to the screen) and
    has the colour ``colors[f]``.  The fill rule is the product's (kernels/raster.py).
    Rows are shared as the product's kernels share them (kernels._config.WORKERS): worker t
    of ``workers`` (one a thread) has rows t, t + workers, ....  A span is a byte copy
    from a row of its colour that each worker keeps (made as far as its spans need, again
    when the colour changes; a worker a thread, so it is made once a thread, not once a
    stripe of rows): a plain copy vectorises however the
    loop is built, whereas three byte stores a pixel (stores at a stride of 3) compiled to
    vector code in some builds and not in others (a build loaded from Numba's cache among
    them, on one machine: 5x slower)."""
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
    crossings = row_crossings(vx, vy, start, r0, r1, H, False, np.float64)
    nw = max(1, workers)
    pattern = np.empty((nw, 3 * W), np.uint8)
    for t in prange(nw):
        # borrowed (kernels._config.borrow): arrays that hold references cost an atomic
        # increment and decrement each at every call that takes them, ~60 ns a row
        r0_, r1_, crossings_ = borrow((r0, r1, crossings))
        row_colour = pattern[t]
        made = 0            # pixels of row_colour made, in the colour of polygon `of`
        of = -1
        for row in range(t, H, nw):
            for f in range(n):
                if row < r0_[f] or row >= r1_[f]:
                    continue
                c0, c1 = crossing_cols(crossings_, f, row, W)
                if c1 <= c0:
                    continue
                if of < 0 or (colors[f, 0] != colors[of, 0] or colors[f, 1] != colors[of, 1]
                              or colors[f, 2] != colors[of, 2]):
                    of = f
                    made = 0
                for o in range(U(3 * made), U(3 * (c1 - c0)), U(3)):
                    row_colour[o] = colors[f, 0]
                    row_colour[o + U(1)] = colors[f, 1]
                    row_colour[o + U(2)] = colors[f, 2]
                made = max(made, c1 - c0)
                copy_into(flat, 3 * (row * W + c0), row_colour, 0, 3 * (c1 - c0))
