"""Line drawing kernel (Numba only).

Bresenham's line, generalised to sub-pixel endpoints: along the major axis every pixel
centre from the first endpoint's pixel to the last's gets one pixel, at the minor
coordinate rounded from the exact line (the pixels integer Bresenham picks for integer
endpoints).  Each segment is first clipped analytically to the screen, so endpoints at
+-1e12 cost only the pixels on the screen, and no pixel outside is ever written.
"""
import math

from numba import njit

from ._config import CACHE


@njit(cache=CACHE, inline="always")
def _axis_range(a0, a1, b0, b1, n_major, n_minor):
    """Major-axis pixel range [lo, hi] of the segment whose minor coordinate stays on the
    screen; coordinates are in pixel-index space (pixel centres at integers)."""
    lo = math.floor(a0 + 0.5)
    hi = math.floor(a1 + 0.5)
    lo = max(lo, 0.0)
    hi = min(hi, n_major - 1.0)
    if a1 != a0:
        m = (b1 - b0) / (a1 - a0)
        if m != 0.0:
            ca = a0 + (-0.5 - b0) / m
            cb = a0 + (n_minor - 0.5 - b0) / m
            if ca > cb:
                ca, cb = cb, ca
            lo = max(lo, math.floor(ca))
            hi = min(hi, math.ceil(cb))
    return lo, hi


@njit(cache=CACHE, inline="always")
def _plot_major(rgb, a0, b0, a1, b1, n_major, n_minor, x_major, c0, c1, c2):
    if a1 < a0:
        a0, a1, b0, b1 = a1, a0, b1, b0
    lo, hi = _axis_range(a0, a1, b0, b1, n_major, n_minor)
    if lo > hi:
        return
    m = 0.0
    if a1 != a0:
        m = (b1 - b0) / (a1 - a0)
    for k in range(int(lo), int(hi) + 1):
        b = math.floor(b0 + (k - a0) * m + 0.5)
        if b < 0.0 or b > n_minor - 1.0:
            continue
        j = int(b)
        if x_major:
            rgb[j, k, 0] = c0
            rgb[j, k, 1] = c1
            rgb[j, k, 2] = c2
        else:
            rgb[k, j, 0] = c0
            rgb[k, j, 1] = c1
            rgb[k, j, 2] = c2


@njit(cache=CACHE)
def draw_lines(rgb, x0, y0, x1, y1, colors):
    """Draw segments (x0, y0) -> (x1, y1) (screen pixels, centres at +0.5) into the
    (H, W, 3) uint8 image with colours (n, 3) uint8; later segments over earlier ones.
    Non-finite endpoints are skipped."""
    H, W = rgb.shape[0], rgb.shape[1]
    for i in range(len(x0)):
        ax, ay, bx, by = x0[i] - 0.5, y0[i] - 0.5, x1[i] - 0.5, y1[i] - 0.5
        if not (math.isfinite(ax) and math.isfinite(ay) and math.isfinite(bx) and math.isfinite(by)):
            continue
        c0, c1, c2 = colors[i, 0], colors[i, 1], colors[i, 2]
        if abs(bx - ax) >= abs(by - ay):
            _plot_major(rgb, ax, ay, bx, by, float(W), float(H), True, c0, c1, c2)
        else:
            _plot_major(rgb, ay, ax, by, bx, float(H), float(W), False, c0, c1, c2)
