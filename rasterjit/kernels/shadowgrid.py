"""Shadow rays that scale: a uniform grid over the cubes, built once a scene, that a shadow
ray marches through cell by cell (Amanatides & Woo's 3D-DDA), and a map of the cubes'
shadows on the ground that decides most ground pixels without marching at all.

Only *which* boxes a ray is tested against changes, never the test itself: every box is
still tested with :func:`segment_hits_box` (the slab test, in the kernel's precision), and
a pixel is in shadow when some tested box is hit.  The result is the brute-force loop's
bit for bit because the boxes that are skipped provably cannot pass that test:

- The slab test in floating point accepts a segment P + t d only when the exact segment
  passes within ``delta = 8 ulp (|P| + |box| + |light|)`` of the box (every step of the
  test rounds by at most an ulp of those magnitudes; coordinates are normalised to <= 1).
- Each box is registered in every cell its bounds grown by ``pad`` meet, and the grid's
  bounds are the union of those grown boxes.  A ray is marched only when ``4 delta <= pad``
  (:func:`ray_delta`); any other ray tests every box, as before.  So a point where the
  test can accept lies at least ``pad / 2`` inside the cells of its box, far beyond the
  float64 rounding of the march, and the march visits one of them.
- Ground map: a ground point's segment to a light above every (grown) box can only pass
  through a box inside the box's shadow from that light (the perspective projection of
  the grown box from the light onto z = 0 is the convex hull of its corners' projections,
  so inside their bounding rectangle).  The map lists, for each cell of a 2D grid on the
  ground, the boxes whose rectangle meets it; a ground pixel in an empty cell is lit and
  casts no ray.  The projection is taken from the exact line of the ray (P to P + d), so
  a point a little off the ground, or a light rounded to float32, moves it by less than
  ``pad``.  A box reaching the light's height (its shadow unbounded) turns the map off.
  A ground pixel whose map cell lists a few boxes tests those; more, it marches.  In a
  scene of up to BRUTE_MAX boxes the map's outer test (:func:`lit_by_map`) still
  spares the ground pixels outside every shadow rectangle their test of every box.

Scenes of up to BRUTE_MAX boxes test every box (fewer slab tests than a march's steps).
The grid is a tuple of arrays (see :func:`build`), so kernels take it as one argument.
"""
import math

import numpy as np
from numba import njit

from ._config import CACHE, ERRORS, helper

#: Boxes are grown by this fraction of the scene's box extent (and at least PAD_MIN, in
#: normalised units) before they are put in cells: the margin that absorbs rounding.
PAD_REL = 1e-4
PAD_MIN = 1e-4
#: Grid cells per box (the usual uniform-grid density; at least MIN_CELLS), ground map
#: cells per box (a 2D lookup, so cheap to make fine; at least MIN_MAP_CELLS), and the most
#: cells per axis / in all.
CELLS_PER_BOX = 4.0
MIN_CELLS = 64.0
MAP_CELLS_PER_BOX = 64.0
MIN_MAP_CELLS = 4096.0
MAX_RES = 256
MAX_CELLS = 1 << 21
#: Up to this many boxes a ray tests them all: fewer slab tests than a march's steps.
BRUTE_MAX = 24

# geo (float64) fields
_O, _S, _I, _U = 0, 3, 6, 9          # origin, cell size, 1 / cell size, upper corner (3 each)
_PAD, _ZS = 12, 13                   # pad; light height
_MO, _MI, _MU, _MA, _MB = 14, 16, 18, 20, 22   # map origin, 1/cell, upper, union lo, union hi
GEO_LEN = 24
# dims (int64) fields
_NX, _MX, _MAP, _NB = 0, 3, 5, 6      # nx, ny, nz; mx, my; map state; boxes
DIMS_LEN = 8
#: Map states: off (ground pixels march like the rest), on.
MAP_OFF, MAP_ON = 0, 1


@njit(cache=CACHE, inline="always", error_model=ERRORS)
def segment_hits_box(px, py, pz, dx, dy, dz, lo, hi, k, t_min, t_max):
    """Slab test: does P + t d, t_min < t < t_max (0 <= t_min, t_max <= 1), pass through
    box k?

    First, without a division, the segment's bounding box against box k: on an axis where
    ``lo - P >= max(d, 0)`` (P and P + d both on the low side of the slab) or
    ``hi - P <= min(d, 0)`` (both on the high side), the slab test below gives up on that
    axis: for d > 0, ``lo - P >= d`` makes both t >= 1 >= t_max (rounding is monotone),
    ``hi - P <= 0`` both t <= 0 <= t_min; for d < 0 the same mirrored; for d = 0 it is the
    test's own check.  So the answer is the slab test's, bit for bit, and most rays that
    miss a box cost no division."""
    for a in range(3):
        p = px if a == 0 else (py if a == 1 else pz)
        d = dx if a == 0 else (dy if a == 1 else dz)
        if lo[k, a] - p >= max(d, 0.0) or hi[k, a] - p <= min(d, 0.0):
            return False
    t0 = t_min
    t1 = t_max
    for a in range(3):
        p = px if a == 0 else (py if a == 1 else pz)
        d = dx if a == 0 else (dy if a == 1 else dz)
        if d == 0.0:
            if p <= lo[k, a] or p >= hi[k, a]:
                return False
        else:
            ta = (lo[k, a] - p) / d
            tb = (hi[k, a] - p) / d
            if ta > tb:
                ta, tb = tb, ta
            if ta > t0:
                t0 = ta
            if tb < t1:
                t1 = tb
            if t0 >= t1:
                return False
    return True


@njit(cache=CACHE, inline="always", error_model=ERRORS)
def hits_box_lanes(px, py, pz, dx, dy, dz, x0, y0, z0, x1, y1, z1, t_min, t_max):
    """:func:`segment_hits_box` of the box [x0, x1] x [y0, y1] x [z0, z1] written without a
    branch, so a loop of it over a row's pixels vectorises: every axis's terms are computed
    and joined by ``&`` and selects.  The same answer bit for bit: the same roundings in the
    same order, and the early returns of the branching form only cut short what cannot
    change it (t0 only grows and t1 only shrinks axis by axis, so t0 >= t1 after some axis
    is t0 >= t1 at the end; an axis with d = 0 takes its own test, its quotients unused)."""
    miss = ((x0 - px >= max(dx, 0.0)) | (x1 - px <= min(dx, 0.0))
            | (y0 - py >= max(dy, 0.0)) | (y1 - py <= min(dy, 0.0))
            | (z0 - pz >= max(dz, 0.0)) | (z1 - pz <= min(dz, 0.0)))
    t0, t1, ok_x = _slab_lanes(px, dx, x0, x1, t_min, t_max)
    t0, t1, ok_y = _slab_lanes(py, dy, y0, y1, t0, t1)
    t0, t1, ok_z = _slab_lanes(pz, dz, z0, z1, t0, t1)
    return (not miss) & ok_x & ok_y & ok_z & (t0 < t1)


@njit(cache=CACHE, inline="always", error_model=ERRORS)
def _slab_lanes(p, d, lo, hi, t0, t1):
    """One axis of :func:`hits_box_lanes`: [t0, t1] narrowed to the slab lo..hi, and whether
    the axis passes (d = 0: p strictly inside; else always, the interval deciding)."""
    flat = d == 0.0
    ta = (lo - p) / d          # unused where d = 0 (then inf or NaN: error_model numpy)
    tb = (hi - p) / d
    swap = ta > tb
    a = tb if swap else ta
    b = ta if swap else tb
    t0 = t0 if flat else (a if a > t0 else t0)
    t1 = t1 if flat else (b if b < t1 else t1)
    return t0, t1, (not flat) | ((p > lo) & (p < hi))


def empty() -> tuple:
    """The grid of no boxes (every ray tests every box: there are none), read-only like
    the grids :func:`build` returns once frozen."""
    parts = (np.zeros(GEO_LEN), np.zeros(DIMS_LEN, np.int64), np.zeros(1, np.int64),
             np.zeros(0, np.int64), np.zeros(1, np.int64), np.zeros(0, np.int64))
    for a in parts:
        a.setflags(write=False)
    return parts


@helper()
def _cell_range(a, b, o, inv, n):
    """Cells i0..i1 (inclusive, clamped to 0..n-1) that the interval [a, b] meets."""
    i0 = int(math.floor((a - o) * inv))
    i1 = int(math.floor((b - o) * inv))
    return min(max(i0, 0), n - 1), min(max(i1, 0), n - 1)


@helper()
def _resolution(ext, dims, target):
    """Cells per axis for extents ext (len(dims)), about `target` cells of similar shape."""
    d = len(ext)
    vol = 1.0
    for a in range(d):
        vol *= ext[a]
    k = (target / vol) ** (1.0 / d)
    for a in range(d):
        dims[a] = min(max(int(ext[a] * k + 0.5), 1), MAX_RES)


@helper()
def _csr(rng, nx, ny, nz):
    """Cell lists (cells, items) of boxes covering the cell ranges rng (n, 6): counted, then
    filled, each cell's boxes in increasing order."""
    n = rng.shape[0]
    cells = np.zeros(nx * ny * nz + 1, np.int64)
    for k in range(n):
        for l in range(rng[k, 4], rng[k, 5] + 1):
            for j in range(rng[k, 2], rng[k, 3] + 1):
                for i in range(rng[k, 0], rng[k, 1] + 1):
                    cells[(l * ny + j) * nx + i + 1] += 1
    for c in range(nx * ny * nz):
        cells[c + 1] += cells[c]
    items = np.empty(cells[nx * ny * nz], np.int64)
    fill = cells[:-1].copy()
    for k in range(n):
        for l in range(rng[k, 4], rng[k, 5] + 1):
            for j in range(rng[k, 2], rng[k, 3] + 1):
                for i in range(rng[k, 0], rng[k, 1] + 1):
                    c = (l * ny + j) * nx + i
                    items[fill[c]] = k
                    fill[c] += 1
    return cells, items


@njit(cache=CACHE, error_model=ERRORS)
def build(lo, hi, light, has_light, square, has_ground):
    """The grid over the boxes lo (n, 3), hi (n, 3) (normalised units, float64), with the
    ground map for the light ``light`` (3,) over the ground ``square`` = (x0, y0, x1, y1)
    when there are both.  Returns (geo, dims, cells, items, gcells, gitems): box ids of
    cell (i, j, k) are ``items[cells[c]:cells[c + 1]]`` with c = (k ny + j) nx + i; of map
    cell (i, j) ``gitems[gcells[c]:gcells[c + 1]]``, c = j mx + i."""
    n = lo.shape[0]
    geo = np.zeros(GEO_LEN)
    dims = np.zeros(DIMS_LEN, np.int64)
    dims[_NB] = n
    if n == 0:
        return geo, dims, np.zeros(1, np.int64), np.zeros(0, np.int64), \
            np.zeros(1, np.int64), np.zeros(0, np.int64)
    blo = np.empty(3)
    bhi = np.empty(3)
    for a in range(3):
        blo[a] = lo[0, a]
        bhi[a] = hi[0, a]
        for k in range(n):
            blo[a] = min(blo[a], lo[k, a])
            bhi[a] = max(bhi[a], hi[k, a])
    ext_max = max(bhi[0] - blo[0], bhi[1] - blo[1], bhi[2] - blo[2])
    pad = max(PAD_REL * ext_max, PAD_MIN)
    geo[_PAD] = pad
    ext = np.empty(3)
    for a in range(3):
        geo[_O + a] = blo[a] - 2.0 * pad
        geo[_U + a] = bhi[a] + 2.0 * pad
        ext[a] = geo[_U + a] - geo[_O + a]
    res = np.empty(3, np.int64)
    _resolution(ext, res, min(max(CELLS_PER_BOX * n, MIN_CELLS), float(MAX_CELLS)))
    for a in range(3):
        dims[_NX + a] = res[a]
        geo[_S + a] = ext[a] / res[a]
        geo[_I + a] = res[a] / ext[a]
    nx, ny, nz = res[0], res[1], res[2]
    rng = np.empty((n, 6), np.int64)   # each box's cells i0, i1, j0, j1, l0, l1 (inclusive)
    for k in range(n):
        for a in range(3):
            rng[k, 2 * a], rng[k, 2 * a + 1] = _cell_range(lo[k, a] - pad, hi[k, a] + pad,
                                                           geo[_O + a], geo[_I + a], res[a])
    cells, items = _csr(rng, nx, ny, nz)
    gcells, gitems = _ground_map(lo, hi, light, has_light, square, has_ground, pad, geo, dims)
    return geo, dims, cells, items, gcells, gitems


@helper()
def _ground_map(lo, hi, light, has_light, square, has_ground, pad, geo, dims):
    """The ground map of :func:`build` (see the module docstring): off without a light
    above every grown box or without a ground."""
    n = lo.shape[0]
    none = (np.zeros(1, np.int64), np.zeros(0, np.int64))
    if not (has_light and has_ground):
        return none
    zs = light[2]
    geo[_ZS] = zs
    if not zs > 4.0 * pad:
        return none
    rect = np.empty((n, 4))
    use = np.zeros(n, np.bool_)
    ua = np.array([np.inf, np.inf])
    ub = np.array([-np.inf, -np.inf])
    for k in range(n):
        if hi[k, 2] + pad <= -pad:
            continue                  # wholly below what a ray from the ground reaches
        top = hi[k, 2] + pad
        if not top < zs - pad:
            return none               # reaches the light's height: its shadow is unbounded
        bottom = max(lo[k, 2] - pad, -pad)
        x0 = y0 = np.inf
        x1 = y1 = -np.inf
        for c in range(8):
            vx = lo[k, 0] - pad if c & 1 == 0 else hi[k, 0] + pad
            vy = lo[k, 1] - pad if c & 2 == 0 else hi[k, 1] + pad
            vz = bottom if c & 4 == 0 else top
            s = zs / (zs - vz)
            gx = light[0] + (vx - light[0]) * s
            gy = light[1] + (vy - light[1]) * s
            x0, x1 = min(x0, gx), max(x1, gx)
            y0, y1 = min(y0, gy), max(y1, gy)
        m = pad + 1e-12 * (abs(x0) + abs(x1) + abs(y0) + abs(y1))
        rect[k, 0], rect[k, 1], rect[k, 2], rect[k, 3] = x0 - m, y0 - m, x1 + m, y1 + m
        use[k] = True
        ua[0], ua[1] = min(ua[0], rect[k, 0]), min(ua[1], rect[k, 1])
        ub[0], ub[1] = max(ub[0], rect[k, 2]), max(ub[1], rect[k, 3])
    dims[_MAP] = MAP_ON
    geo[_MA], geo[_MA + 1], geo[_MB], geo[_MB + 1] = ua[0], ua[1], ub[0], ub[1]
    # the map covers the shadows' union clipped to the ground (grown by pad)
    d0 = np.array([max(ua[0], square[0] - pad), max(ua[1], square[1] - pad)])
    d1 = np.array([min(ub[0], square[2] + pad), min(ub[1], square[3] + pad)])
    if not (d0[0] < d1[0] and d0[1] < d1[1]):
        d0[0], d0[1], d1[0], d1[1] = square[0] - pad, square[1] - pad, square[2] + pad, square[3] + pad
    ext = d1 - d0
    res = np.empty(2, np.int64)
    _resolution(ext, res, min(max(MAP_CELLS_PER_BOX * n, MIN_MAP_CELLS), float(MAX_CELLS)))
    mx, my = res[0], res[1]
    dims[_MX], dims[_MX + 1] = mx, my
    for a in range(2):
        geo[_MO + a] = d0[a]
        geo[_MI + a] = res[a] / ext[a]
        geo[_MU + a] = d1[a]
    rng = np.zeros((n, 6), np.int64)
    rng[:, 1] = -1                    # boxes that meet no map cell: an empty range
    for k in range(n):
        if not use[k] or rect[k, 2] < d0[0] or rect[k, 0] > d1[0] \
                or rect[k, 3] < d0[1] or rect[k, 1] > d1[1]:
            continue
        rng[k, 0], rng[k, 1] = _cell_range(rect[k, 0], rect[k, 2], d0[0], geo[_MI], mx)
        rng[k, 2], rng[k, 3] = _cell_range(rect[k, 1], rect[k, 3], d0[1], geo[_MI + 1], my)
    gcells, gitems = _csr(rng, mx, my, 1)
    return gcells, gitems


@njit(cache=CACHE, inline="always", error_model=ERRORS)
def ray_delta(px, py, pz, geo, ulp):
    """Whether a ray from (px, py, pz) may be marched: 4 delta <= pad, delta the slab
    test's reach (module docstring) with |box|, |light| <= 1 (normalised units)."""
    return delta_within(px, py, pz, geo[_PAD], ulp)


@njit(cache=CACHE, inline="always", error_model=ERRORS)
def delta_within(px, py, pz, pad, ulp):
    """:func:`ray_delta` with the grid's pad as a scalar (no branch: a loop of it vectorises)."""
    m = max(abs(px), abs(py), abs(pz))
    return 32.0 * ulp * (m + 2.0) <= pad


@njit(cache=CACHE, inline="always", error_model=ERRORS)
def lit_by_map(px, py, pz, dx, dy, dz, pad, ax, ay, bx, by, ulp):
    """Whether the ground map (when it is on: :func:`map_on`) proves the ray from a ground
    pixel's point P lit without a test: ray_delta true, P within pad / 4 of the ground, the
    light above it, and the ray's line meeting z = 0 outside every box's (grown) shadow
    rectangle, the union [ax, bx] x [ay, by] (pad and the union: :func:`map_bounds`; the
    same decision :func:`blocked_in` makes first; module docstring), for any number of
    boxes.  Written without a branch (every term is computed, the tests joined by ``&`` and
    ``|``) and of scalars only, so a loop of it vectorises; where a term is undefined (the
    light level with P: a division by zero) a test it feeds is false, as it is not reached
    in a branching form."""
    near = delta_within(px, py, pz, pad, ulp)
    zpz = np.float64(pz)
    ez = np.float64(dz)
    s = -zpz / ez
    gx = np.float64(px) + s * np.float64(dx)
    gy = np.float64(py) + s * np.float64(dy)
    outside = (gx < ax) | (gx > bx) | (gy < ay) | (gy > by)
    return near & (abs(zpz) <= 0.25 * pad) & (ez > 0.0) & outside


@njit(cache=CACHE, inline="always", error_model=ERRORS)
def map_bounds(geo):
    """(pad, ax, ay, bx, by): the arguments of :func:`lit_by_map` from a grid's geo."""
    return geo[_PAD], geo[_MA], geo[_MA + 1], geo[_MB], geo[_MB + 1]


@njit(cache=CACHE, inline="always", error_model=ERRORS)
def map_on(dims):
    """Whether the scene's ground map is on (:func:`build`)."""
    return dims[_MAP] == MAP_ON


@njit(cache=CACHE, inline="always", error_model=ERRORS)
def test_all(px, py, pz, dx, dy, dz, own, lo, hi, t_min, t_max):
    """Brute force: whether the segment passes through any box but box ``own``."""
    for k in range(lo.shape[0]):
        if k == own:
            continue
        if segment_hits_box(px, py, pz, dx, dy, dz, lo, hi, k, t_min, t_max):
            return True
    return False


@njit(cache=CACHE, inline="always", error_model=ERRORS)
def _test_list(px, py, pz, dx, dy, dz, own, lo, hi, t_min, t_max, ids, a, b):
    for q in range(a, b):
        k = ids[q]
        if k == own:
            continue
        if segment_hits_box(px, py, pz, dx, dy, dz, lo, hi, k, t_min, t_max):
            return True
    return False


@njit(cache=CACHE, inline="always", error_model=ERRORS)
def _dda_axis(p, d, o, size, inv, n, t0):
    """One axis of the march's set-up: the cell of the entry point P + t0 d (clamped to
    0..n-1), the step, the t of the next cell boundary and the t across a cell."""
    i = int(math.floor((p + t0 * d - o) * inv))
    i = min(max(i, 0), n - 1)
    if d > 0.0:
        return i, 1, (o + (i + 1) * size - p) / d, size / d
    if d < 0.0:
        return i, -1, (o + i * size - p) / d, -size / d
    return i, 0, np.inf, np.inf


@njit(cache=CACHE, inline="always", error_model=ERRORS)
def _clip_axis(p, d, o, u, t0, t1):
    """[t0, t1] narrowed to the t where P + t d is within [o, u] on one axis."""
    if d == 0.0:
        if p < o or p > u:
            return 1.0, 0.0
        return t0, t1
    ta = (o - p) / d
    tb = (u - p) / d
    if ta > tb:
        ta, tb = tb, ta
    return max(t0, ta), min(t1, tb)


@njit(cache=CACHE, inline="always", error_model=ERRORS)
def _march(px, py, pz, dx, dy, dz, own, lo, hi, t_min, t_max, geo, dims, cells, items):
    """3D-DDA (Amanatides & Woo) of P + t d, 0 <= t <= 1, through the grid (float64), testing
    the boxes of every cell it visits until one is hit."""
    qx, qy, qz = np.float64(px), np.float64(py), np.float64(pz)
    ex, ey, ez = np.float64(dx), np.float64(dy), np.float64(dz)
    t0, t1 = _clip_axis(qx, ex, geo[_O], geo[_U], 0.0, 1.0)
    t0, t1 = _clip_axis(qy, ey, geo[_O + 1], geo[_U + 1], t0, t1)
    t0, t1 = _clip_axis(qz, ez, geo[_O + 2], geo[_U + 2], t0, t1)
    if t0 > t1:
        return False
    nx, ny, nz = dims[0], dims[1], dims[2]
    ix, sx, tx, hx = _dda_axis(qx, ex, geo[_O], geo[_S], geo[_I], nx, t0)
    iy, sy, ty, hy = _dda_axis(qy, ey, geo[_O + 1], geo[_S + 1], geo[_I + 1], ny, t0)
    iz, sz, tz, hz = _dda_axis(qz, ez, geo[_O + 2], geo[_S + 2], geo[_I + 2], nz, t0)
    for _ in range(nx + ny + nz + 3):
        c = (iz * ny + iy) * nx + ix
        if _test_list(px, py, pz, dx, dy, dz, own, lo, hi, t_min, t_max, items, cells[c], cells[c + 1]):
            return True
        if tx <= ty and tx <= tz:
            if tx > t1:
                return False
            ix += sx
            if ix < 0 or ix >= nx:
                return False
            tx += hx
        elif ty <= tz:
            if ty > t1:
                return False
            iy += sy
            if iy < 0 or iy >= ny:
                return False
            ty += hy
        else:
            if tz > t1:
                return False
            iz += sz
            if iz < 0 or iz >= nz:
                return False
            tz += hz
    return False


@njit(cache=CACHE, inline="always", error_model=ERRORS)
def marches(dims):
    """Whether rays march through the grid with these dims (more than BRUTE_MAX boxes)."""
    return dims[_NB] > BRUTE_MAX


@njit(cache=CACHE, error_model=ERRORS)
def blocked(px, py, pz, dx, dy, dz, own, ground, lo, hi, t_min, t_max, grid, ulp):
    """Whether the shadow ray P + t d, t_min < t < t_max, passes through a box other than
    box ``own`` (-1: none), by the slab test in the precision of the arguments: the result
    of testing every box, testing only those the grid leaves possible.  ``ground``: P is
    a ground pixel's point (the ground map may decide it); ``ulp``: the unit roundoff of
    the arguments' precision.  (A kernel that casts many rays unpacks the grid once and
    calls :func:`blocked_in`.)"""
    geo, dims, cells, items, gcells, gitems = grid
    if not marches(dims):
        return test_all(px, py, pz, dx, dy, dz, own, lo, hi, t_min, t_max)
    return blocked_in(px, py, pz, dx, dy, dz, own, ground, lo, hi, t_min, t_max, geo, dims,
                      cells, items, gcells, gitems, ulp)


@njit(cache=CACHE, inline="always", error_model=ERRORS)
def blocked_in(px, py, pz, dx, dy, dz, own, ground, lo, hi, t_min, t_max, geo, dims, cells,
               items, gcells, gitems, ulp):
    """:func:`blocked` with the grid's arrays (geo, dims, cells, items, gcells, gitems) as
    arguments, for a grid of more than BRUTE_MAX boxes."""
    if not ray_delta(px, py, pz, geo, ulp):
        return test_all(px, py, pz, dx, dy, dz, own, lo, hi, t_min, t_max)
    if ground and map_on(dims):
        zpz = np.float64(pz)
        if abs(zpz) <= 0.25 * geo[_PAD] and np.float64(dz) > 0.0:
            # where the ray's line meets z = 0
            s = -zpz / np.float64(dz)
            gx = np.float64(px) + s * np.float64(dx)
            gy = np.float64(py) + s * np.float64(dy)
            if gx < geo[_MA] or gx > geo[_MB] or gy < geo[_MA + 1] or gy > geo[_MB + 1]:
                return False          # under no box's shadow
            if geo[_MO] <= gx <= geo[_MU] and geo[_MO + 1] <= gy <= geo[_MU + 1]:
                mx, my = dims[_MX], dims[_MX + 1]
                i = min(max(int(math.floor((gx - geo[_MO]) * geo[_MI])), 0), mx - 1)
                j = min(max(int(math.floor((gy - geo[_MO + 1]) * geo[_MI + 1])), 0), my - 1)
                c = j * mx + i
                a, b = gcells[c], gcells[c + 1]
                if a == b:
                    return False
                if b - a <= 8:
                    return _test_list(px, py, pz, dx, dy, dz, own, lo, hi, t_min, t_max,
                                      gitems, a, b)
    return _march(px, py, pz, dx, dy, dz, own, lo, hi, t_min, t_max, geo, dims, cells, items)
