"""Polygon rasterization kernels (Numba only: arrays and scalars in, arrays written).

Fill rule (stated once, used by every kernel here): a pixel (col, row) is sampled at its
centre (col + 0.5, row + 0.5).  A polygon covers the centre when the centre's row lies in a
half-open edge range ``y_top <= y < y_bottom`` and its x lies in the half-open span
``x_left <= x < x_right`` between the polygon's crossings with that row.  Edge crossings are
computed from the edge's endpoints in a canonical order (by y, then x), so two polygons that
share an edge compute the bit-identical crossing and each pixel centre on the edge belongs to
exactly one of them (the one for which it is a left edge): a mesh is watertight.

Polygons are convex and given as structure-of-arrays: vertex coordinates ``vx``, ``vy``
(screen pixels) concatenated, polygon ``f`` owning vertices ``start[f]:start[f+1]``, and the
row range ``r0[f]:r1[f]`` it may cover (precomputed by the host and clipped to the screen).
Depth is 1/z_v, affine on the screen: ``plane[f] = (A, B, C)`` with 1/z = A u + B v + C;
larger is nearer.

Row by row, in cache: :func:`rasterize` keeps each row's depth and shade in row buffers and
writes out only the index of the visible polygon (``face``, 2 bytes a pixel, 4 when the
polygons need int32), the shadow mask and the shades of the surface pixels; it shades the row's visible pixels once, after
the depth test, fills the row's shadows and widens the frame's intensity range, so no pass
reads the frame back for them.  Every row is written from its row buffer whole (byte
stores straight to memory that is not in cache wait on every cache line), so the buffers
may come uninitialised.  Rows are independent, so the kernels run rows in parallel
(prange) without races; the per-row work is in plain functions of their own.

Shading: ``shade`` = cos(phi)/|r|^2 of seed eq. 3 (normalised units), one value a pixel; the
colour channels I_c = K_c shade come from the reflectivity of the pixel's object
(``K[id]``), so a pixel costs one float instead of three.

Precision: the shading kernels take ``ft`` (``np.float32`` or ``np.float64``), the type all
their arithmetic is done in; the float arrays they get are of that type.
"""
import math
from typing import NamedTuple

import numpy as np
from numba import njit, prange
from numba import uint64 as U
from numba.cpython.unsafe.numbers import trailing_zeros

from ..constants import (BILINEAR, EXACT, FLAT, I_LIMIT, IDS, NO_SHADOWS, PERSPECTIVE,  # noqa: F401
                         ROW_RUNS, SHADOW_POLYGONS, SHADOW_RAYS)
from ._config import CACHE, ERRORS, borrow, float_of_ordered, helper, ordered_bits, parallel_kernel
from .shadowgrid import (blocked_in, hits_box_lanes, lit_by_map, map_bounds, map_on, marches,
                         test_all)


@helper()
def row_crossings(vx, vy, start, r0, r1, H, edges, ft):
    """The left and right crossings of every polygon with the centre line y = row + 0.5 of
    each of its rows (r0[f]:r1[f], clipped to 0:H), computed edge by edge (llvmpipe's
    set-up of edge equations, here the crossings themselves): for each edge a loop over its
    rows without a branch, which vectorises, where a row-by-row walk of a polygon's edges
    cost ~40 ns a row.

    Returns (base, xs, es): polygon f's crossings with row ``row`` are at ``j = base[f] +
    row``: ``xs[0, j]``, ``xs[2, j]`` the left and right crossing x and ``xs[1, j]``,
    ``xs[3, j]`` the fraction t along the crossed edge from its top vertex, and, when
    ``edges``, ``es[:, j]`` the left edge's top and bottom vertex indices and the right
    edge's (es has no columns otherwise); the row misses the polygon unless xl < xr.

    An edge crosses the rows whose centre yc satisfies y_top <= yc < y_bottom, its
    endpoints taken in the canonical order (by y, then x), at t = (yc - y_top) / (y_bottom
    - y_top), x = x_top + t (x_bottom - x_top): two polygons sharing an edge get the
    bit-identical crossing (the fill rule, see the module's docstring).  Of edges crossing
    a row at the same x, the first in the polygon's order is kept."""
    n = len(r0)
    base = np.empty(n, np.int64)
    total = 0
    for f in range(n):
        a = min(max(r0[f], 0), H)
        b = max(min(max(r1[f], 0), H), a)
        base[f] = total - a
        total += b - a
    xs = np.empty((4, total), ft)
    es = np.empty((4, total if edges else 0), np.int64)
    half = ft(0.5)
    inf = ft(np.inf)
    zero = ft(0.0)
    for j in range(U(total)):   # every row misses the polygon until an edge crosses it
        xs[0, j] = inf
        xs[1, j] = zero
        xs[2, j] = -inf
        xs[3, j] = zero
    for f in range(n):
        a = min(max(r0[f], 0), H)
        b = max(min(max(r1[f], 0), H), a)
        s, e = start[f], start[f + 1]
        for i in range(s, e):
            k = i + 1 if i + 1 < e else s
            ta, tb = i, k
            if vy[tb] < vy[ta] or (vy[tb] == vy[ta] and vx[tb] < vx[ta]):
                ta, tb = tb, ta
            ay = vy[ta]
            by = vy[tb]
            ax = vx[ta]
            dx = vx[tb] - ax
            dy = by - ay
            # the rows the edge may cross, with a margin the loop's exact test trims: two
            # rows each side, more where float32 rounds the row centres (rows beyond
            # 2^24); in float64, clamped before conversion, as col_range does
            ay64 = np.float64(ay)
            by64 = np.float64(by)
            lo = min(max(ay64 - 2.0 - abs(ay64) * 1e-6, -1.0), H + 1.0)
            hi = min(max(by64 + 2.0 + abs(by64) * 1e-6, -1.0), H + 1.0)
            ra = max(a, math.ceil(lo))
            rb = min(b, math.ceil(hi))
            if rb <= ra:
                continue
            j0 = U(base[f] + ra)
            for q in range(U(rb - ra)):
                yc = ft(np.int32(ra + np.int64(q))) + half
                t = (yc - ay) / dy
                x = ax + t * dx
                inside = (ay <= yc) & (yc < by)
                j = j0 + q
                left = inside & (x < xs[0, j])
                right = inside & (x > xs[2, j])
                xs[0, j] = x if left else xs[0, j]
                xs[1, j] = t if left else xs[1, j]
                xs[2, j] = x if right else xs[2, j]
                xs[3, j] = t if right else xs[3, j]
                if edges:
                    es[0, j] = ta if left else es[0, j]
                    es[1, j] = tb if left else es[1, j]
                    es[2, j] = ta if right else es[2, j]
                    es[3, j] = tb if right else es[3, j]
    return base, xs, es


@njit(cache=CACHE, inline="always", error_model=ERRORS)
def col_range(xl, xr, width):
    """Columns c0:c1 whose centres c + 0.5 lie in [xl, xr), clipped to the screen (clamped
    in floating point first, so coordinates of any size convert safely)."""
    a = xl - 0.5
    b = xr - 0.5
    a = min(max(a, -1.0), width + 1.0)
    b = min(max(b, -1.0), width + 1.0)
    c0 = max(math.ceil(a), 0)           # Numba's math.ceil of a float is an int64
    c1 = min(math.ceil(b), width)
    return c0, c1


# Pixel loops index with unsigned integers (U): Numba turns a negative signed index into one
# from the end, a test and an add on every access that also keeps the loops from vectorising.
# A column becomes a float through 32 bits (ft(np.int32(c)), exact for any column): x86
# converts 64-bit integers to floats several at a time only with AVX-512, so on AVX2 a
# conversion from 64 bits kept every pixel loop that computes a pixel centre scalar.

# Shading modes (IDS, FLAT, BILINEAR, PERSPECTIVE, EXACT) and shadow modes (NO_SHADOWS,
# SHADOW_POLYGONS, SHADOW_RAYS) of :func:`rasterize`: see rasterjit.constants.


@njit(cache=CACHE, inline="always", error_model=ERRORS)
def crossing_cols(crossings, f, row, width):
    """Columns c0:c1 of row `row` whose centres polygon f covers, from its crossings
    (row_crossings: the row must be in the polygon's rows), clipped to the screen; c0 >= c1
    if none."""
    base, xs, es = crossings
    j = base[f] + row
    xl = xs[0, j]
    xr = xs[2, j]
    if not xl < xr:
        return 0, 0
    return col_range(xl, xr, width)


@njit(cache=CACHE, inline="always", error_model=ERRORS)
def depth_row(plane, f, yc):
    """(A, B) with 1/z_v = A xc + B along the row y = yc of polygon f's plane: every kernel
    computes a pixel's 1/z_v as ``A * xc + B`` from these, so it is the same bit for bit
    wherever it is computed."""
    return plane[f, 0], plane[f, 1] * yc + plane[f, 2]


@njit(cache=CACHE, inline="always")
def marks_len(W):
    """The length of row_runs' mark buffer for a row of W columns: W rounded up to a
    multiple of 8, so the marks are read as whole 64-bit words."""
    return 8 * ((W + 7) // 8)


@helper()
def row_runs(fr, rs, rf, mask):
    """The row's runs of one polygon (``fr``: the visible polygon of every column, -1
    background): run k covers columns rs[k]:rs[k + 1] and shows polygon rf[k].  Returns the
    number of runs.  Every per-pixel pass over a row walks these runs, so it does its
    per-polygon work once a run (a row has a handful) and its pixel loops are plain.

    ``mask``: a uint8 row buffer of marks_len(len(fr)) bytes, 8-byte aligned.
    A loop that vectorises marks the columns where the polygon changes, and the marks are
    read eight at a time (as one 64-bit word; a word without a mark is skipped whole)."""
    W = len(fr)
    n8 = marks_len(W) // 8
    mask[0] = 0
    for col in range(U(1), U(W)):
        mask[col] = np.uint8(fr[col] != fr[col - U(1)])
    for col in range(W, 8 * n8):
        mask[col] = 0
    words = mask.view(np.uint64)
    rs[0] = 0
    rf[0] = fr[0]
    n = 0
    for w in range(n8):
        x = words[w]
        while x != 0:
            col = 8 * w + (trailing_zeros(x) >> 3)   # little-endian: byte i is column 8w + i
            n += 1
            rs[n] = col
            rf[n] = fr[col]
            x &= x - np.uint64(1)
    n += 1
    rs[n] = W
    return n


@helper()
def shade_row(mode, rs, rf, n_runs, out, row, yc, plane, vI, pscale, value, n_dot_r, sp,
              crossings, ft):
    """The diffuse factor ``shade`` = cos(phi)/|r|^2 (seed eq. 3 without K) of every pixel of
    one row, from the polygon that is visible there (the runs of :func:`row_runs`; ``out``
    is left as it was on background and in mode IDS).

    ``sp`` (geometry.Shading) has vI, pscale, value, n_dot_r, eye, light, ray0, ray_u, ray_v:
    - FLAT: value[f], the factor at the face's centre;
    - BILINEAR, the seed's "Phase I": the per-vertex factors vI interpolated along the edges
      to the row, then along the span (vertex -> edges -> spans); PERSPECTIVE: vI holds
      shade/z_v times pscale[f] (the polygon's nearest z_v, so it stays in float32's range)
      and the interpolated value is divided by the pixel's 1/z_v times pscale[f]: the corner
      values interpolated linearly on the surface, not on the screen;
    - EXACT: at the surface point under the pixel centre, P = E + z_v (ray0 + ray_u u +
      ray_v v), cos(phi)/|r|^2 = n.r / |r|^3 with r = P_s - P; n.r is the same on a whole
      plane, so it comes per polygon (n_dot_r[f]): a face edge-on to the light is unlit
      exactly, not by the rounding of each pixel; 0 where the face turns away.
    The per-polygon set-up is paid once a run; BILINEAR and PERSPECTIVE read the polygon's
    crossings with the row (y = yc, row ``row``) from ``crossings`` (row_crossings, with
    the crossed edges).  vI, pscale, value and n_dot_r are sp's
    arrays, as arguments: the ones a mode does not read are None (geometry.Shading), and
    Numba prunes the branches that test them before typing, so a build holds one mode."""
    eye, light, ray0, ray_u, ray_v = sp.eye, sp.light, sp.ray0, sp.ray_u, sp.ray_v
    half = ft(0.5)
    one = ft(1.0)
    zero = ft(0.0)
    limit = ft(I_LIMIT)
    rx0 = ray0[0] + ray_v[0] * yc
    ry0 = ray0[1] + ray_v[1] * yc
    rz0 = ray0[2] + ray_v[2] * yc
    ex, ey, ez = eye[0], eye[1], eye[2]
    Lx, Ly, Lz = light[0], light[1], light[2]
    ux, uy, uz = ray_u[0], ray_u[1], ray_u[2]
    for k in range(n_runs):
        f = rf[k]
        col = rs[k]
        end = rs[k + 1]
        if f < 0 or mode == IDS:
            pass
        elif value is not None:                 # FLAT
            v = value[f]
            for c in range(U(col), U(end)):
                out[c] = v
        elif n_dot_r is not None:               # EXACT
            nr = n_dot_r[f]
            if not nr > zero:
                for c in range(U(col), U(end)):
                    out[c] = zero
            else:
                A, B = depth_row(plane, f, yc)
                for c in range(U(col), U(end)):
                    xc = ft(np.int32(c)) + half
                    z = one / (A * xc + B)
                    lx = Lx - (ex + z * (rx0 + ux * xc))
                    ly = Ly - (ey + z * (ry0 + uy * xc))
                    lz = Lz - (ez + z * (rz0 + uz * xc))
                    d2 = lx * lx + ly * ly + lz * lz
                    g = nr / (math.sqrt(d2) * d2)
                    out[c] = g if g < limit else limit
        elif vI is not None:                    # BILINEAR, PERSPECTIVE
            base, xs, es = crossings
            j = base[f] + row
            xl, tl, xr, tr = xs[0, j], xs[1, j], xs[2, j], xs[3, j]
            al, bl, ar, br = es[0, j], es[1, j], es[2, j], es[3, j]
            l0 = vI[al] + tl * (vI[bl] - vI[al])
            d0 = vI[ar] + tr * (vI[br] - vI[ar]) - l0
            inv_w = one / (xr - xl)
            A, B = depth_row(plane, f, yc)
            ps = pscale[f] if pscale is not None else one
            for c in range(U(col), U(end)):
                xc = ft(np.int32(c)) + half
                t = (xc - xl) * inv_w
                t = min(max(t, zero), one)
                s = one / ((A * xc + B) * ps) if pscale is not None else one
                out[c] = (l0 + t * d0) * s


@helper()
def bin_rows(r0, r1, H):
    """The polygons of every row, binned (the set-up/rasterize split of llvmpipe's binning, by
    rows): row ``row`` may be covered by polygons ``items[first[row]:first[row + 1]]``, the
    polygons f whose row range r0[f]:r1[f] (clipped to 0:H) holds it, in increasing f, so a
    row visits only its own polygons and in drawing order (the depth test's tie rule)."""
    n = len(r0)
    first = np.empty(H + 1, np.int64)
    for row in range(H + 1):
        first[row] = 0
    for f in range(n):
        a = min(max(r0[f], 0), H)
        b = min(max(r1[f], 0), H)
        for row in range(a, b):
            first[row + 1] += 1
    for row in range(H):
        first[row + 1] += first[row]
    items = np.empty(first[H], np.int32)   # polygon indices fit the int32 index buffer
    fill = first[:H].copy()
    for f in range(n):
        a = min(max(r0[f], 0), H)
        b = min(max(r1[f], 0), H)
        for row in range(a, b):
            items[fill[row]] = f
            fill[row] += 1
    return first, items


@helper()
def _nearest_polygons(fr, izr, row, yc, plane, first, items, crossings, ft):
    """The depth test of one row: fr[col] = the polygon nearest the eye at the pixel centre
    (largest 1/z_v; the first one drawn on a tie), -1 where none; izr its 1/z_v (0: none).
    It visits the row's bin (items[first[row]:first[row + 1]], bin_rows), in drawing order,
    each polygon's span from its crossings with the row (row_crossings)."""
    W = len(fr)
    half = ft(0.5)
    for col in range(U(W)):
        fr[col] = -1
        izr[col] = 0.0
    for k in range(first[row], first[row + 1]):
        f = items[k]
        c0, c1 = crossing_cols(crossings, f, row, W)
        if c0 >= c1:
            continue
        A, B = depth_row(plane, f, yc)
        for col in range(U(c0), U(c1)):
            iz = A * (ft(np.int32(col)) + half) + B
            if iz > izr[col]:
                izr[col] = iz
                fr[col] = f


@helper()
def _shadow_polygons_row(rs, rf, n_runs, shr, sr, row, poly_id, first, items, crossings):
    """Shadow polygons on the ground: visible ground pixels (polygon id 0) of the row inside
    one receive no direct light (shade 0) and are marked in the shadow mask; the row visits
    its bin of shadow polygons (items[first[row]:first[row + 1]], bin_rows; their crossings
    with the row from row_crossings), and each shadow span the row's ground runs
    (row_runs) it overlaps, so the pixel loops are plain fills."""
    W = rs[n_runs]
    for k in range(first[row], first[row + 1]):
        s = items[k]
        c0, c1 = crossing_cols(crossings, s, row, W)
        if c0 >= c1:
            continue
        for r in range(n_runs):
            a = max(rs[r], c0)
            b = min(rs[r + 1], c1)
            if a >= b:
                if rs[r] >= c1:
                    break
                continue
            f = rf[r]
            if f >= 0 and poly_id[f] == 0:
                for col in range(U(a), U(b)):
                    sr[col] = True
                    shr[col] = 0.0


@njit(cache=CACHE, inline="always", error_model=ERRORS)
def surface_point(col, iz, yc, cam, ft):
    """The surface point P = E + z_v (ray0 + ray_u u + ray_v v) under the centre (u, v) =
    (col + 0.5, yc) of a pixel whose surface has 1/z_v = iz (geometry.Camera.pixel_rays),
    in ft; ``cam``: (E, ray0, ray_u, ray_v) as twelve scalars."""
    ex, ey, ez, r0x, r0y, r0z, ux, uy, uz, vx, vy, vz = cam
    xc = ft(np.int32(col)) + ft(0.5)
    z = ft(1.0) / iz
    return (ex + z * (r0x + ux * xc + vx * yc), ey + z * (r0y + uy * xc + vy * yc),
            ez + z * (r0z + uz * xc + vz * yc))


@helper()
def _shadow_rays_row(rs, rf, n_runs, izr, shr, sr, mark, yc, poly_id, K, sp, rays, ft):
    """Exact shadows: a shadow ray from the surface point under every lit pixel of the row
    (K_c shade > 0 in some channel) to the light; a pixel whose ray passes through any cube's
    interior (other than its own, which is convex) gets no direct light.  Cubes shadow the
    ground and each other.  Which cubes a ray is tested against comes from the scene's
    grid (kernels.shadowgrid.build): those it can hit, so the same pixels as testing every
    cube; a lit ground pixel under no cube's shadow casts no ray.  The row is walked run by
    run (row_runs): background runs, and a lone cube's own runs (no other box to meet), are
    passed over whole; where a run's rays have one or two boxes to test (LANES_MAX) they are
    tested box by box in vectorised loops (_rays_lanes).  ``mark``: a uint8 row buffer (a run's pixels
    left to test).  ``rays``: geometry.Rays, the cubes and their grid."""
    eye, light, ray0, ray_u, ray_v = sp.eye, sp.light, sp.ray0, sp.ray_u, sp.ray_v
    lo, hi, eps = rays.lo, rays.hi, rays.eps
    geo, dims, cells, items, gcells, gitems = rays.geo, rays.dims, rays.cells, rays.items, \
        rays.gcells, rays.gitems
    one = ft(1.0)
    zero = ft(0.0)
    t_min = eps[0]
    t_max = one - t_min
    # machine epsilon of ft (float32's 1 + 1e-10 rounds to 1)
    ulp = 1.1920928955078125e-07 if one + ft(1e-10) == one else 2.220446049250313e-16
    nb = lo.shape[0]
    march = marches(dims)
    ground_map = map_on(dims)
    # the loops read scalars only (an array read in the ground's mark loop keeps it scalar)
    pad, ax, ay, bx, by = map_bounds(geo)
    cam = (eye[0], eye[1], eye[2], ray0[0], ray0[1], ray0[2], ray_u[0], ray_u[1], ray_u[2],
           ray_v[0], ray_v[1], ray_v[2])
    Lx, Ly, Lz = light[0], light[1], light[2]
    for r in range(n_runs):
        f = rf[r]
        if f < 0:
            continue
        pid = poly_id[f]
        if nb == 0 or (nb == 1 and pid > 0):
            continue                  # no box but the pixel's own cube: nothing to test
        k0, k1, k2 = K[pid, 0], K[pid, 1], K[pid, 2]
        # two copies of the loop, not one with a branch a ray: the march inlined into the
        # loop of few boxes slowed its every ray (register pressure)
        if march:
            for col in range(rs[r], rs[r + 1]):
                g = shr[col]
                if not (k0 * g > zero or k1 * g > zero or k2 * g > zero):
                    continue
                px, py, pz = surface_point(col, izr[col], yc, cam, ft)
                if blocked_in(px, py, pz, Lx - px, Ly - py, Lz - pz, pid - 1, pid == 0, lo, hi,
                              t_min, t_max, geo, dims, cells, items, gcells, gitems, ulp):
                    sr[col] = True
                    shr[col] = zero
        elif pid == 0 and ground_map:
            # the ground: first which lit pixels the map leaves undecided (mark: a loop
            # without a branch, of scalars, which vectorises), then a ray from each of them
            a, b = rs[r], rs[r + 1]
            for col in range(U(a), U(b)):
                g = shr[col]
                px, py, pz = surface_point(col, izr[col], yc, cam, ft)
                lit = (k0 * g > zero) | (k1 * g > zero) | (k2 * g > zero)
                free = lit_by_map(px, py, pz, Lx - px, Ly - py, Lz - pz, pad, ax, ay, bx, by, ulp)
                mark[col] = np.uint8(lit & (not free))
            _rays_of_marked(a, b, mark, -1, izr, shr, sr, yc, cam, Lx, Ly, Lz, lo, hi, t_min,
                            t_max, ft)
        else:
            # few boxes (no march): every lit pixel's ray against every box but its own
            a, b = rs[r], rs[r + 1]
            for col in range(U(a), U(b)):
                g = shr[col]
                mark[col] = np.uint8((k0 * g > zero) | (k1 * g > zero) | (k2 * g > zero))
            _rays_of_marked(a, b, mark, pid - 1, izr, shr, sr, yc, cam, Lx, Ly, Lz, lo, hi,
                            t_min, t_max, ft)


#: Up to this many boxes to test, a run's shadow rays are tested box by box in vectorised
#: loops (_rays_lanes); beyond, ray by ray.
LANES_MAX = 2


@njit(cache=CACHE, inline="always", error_model=ERRORS)
def _marked_span(mark, a, b):
    """The columns c0:c1 of a..b from the first marked one to the last (c0 = c1: none)."""
    c0, c1 = a, b
    while c0 < c1 and mark[c0] == 0:
        c0 += 1
    while c1 > c0 and mark[c1 - 1] == 0:
        c1 -= 1
    return c0, c1


@helper()
def _rays_of_marked(a, b, mark, own, izr, shr, sr, yc, cam, Lx, Ly, Lz, lo, hi, t_min, t_max,
                    ft):
    """The shadow rays of the marked pixels of columns a:b (one run) against every box but
    box ``own`` (-1: none): box by box in vectorised loops (_rays_lanes) when the boxes are
    at most LANES_MAX, else ray by ray (test_all: its early exits win over many boxes, most
    of them missed at the first bounding test).  sr[a:b] is False on entry."""
    c0, c1 = _marked_span(mark, a, b)
    if c0 >= c1:
        return
    if lo.shape[0] - (own >= 0) <= LANES_MAX:
        _rays_lanes(c0, c1, mark, own, izr, shr, sr, yc, cam, Lx, Ly, Lz, lo, hi, t_min, t_max,
                    ft)
        return
    zero = ft(0.0)
    for col in range(c0, c1):
        if mark[col] == 0:
            continue
        px, py, pz = surface_point(col, izr[col], yc, cam, ft)
        if test_all(px, py, pz, Lx - px, Ly - py, Lz - pz, own, lo, hi, t_min, t_max):
            sr[col] = True
            shr[col] = zero


@helper()
def _rays_lanes(c0, c1, mark, own, izr, shr, sr, yc, cam, Lx, Ly, Lz, lo, hi, t_min, t_max, ft):
    """The shadow rays of the marked pixels of columns c0:c1 (one run; a scene of few
    boxes) against every box but box ``own`` (-1: none), box by box: for each box a loop
    over the columns of the branchless slab test (shadowgrid.hits_box_lanes), which
    vectorises, where rays tested one by one cost a few divisions and branches each.  The
    same pixels as testing each marked pixel's ray against those boxes (test_all): the
    same test of the same segment; a pixel is in shadow when it is marked and some box is
    hit.  sr[c0:c1] is False on entry."""
    zero = ft(0.0)
    for k in range(lo.shape[0]):
        if k == own:
            continue
        x0, y0, z0 = lo[k, 0], lo[k, 1], lo[k, 2]
        x1, y1, z1 = hi[k, 0], hi[k, 1], hi[k, 2]
        for col in range(U(c0), U(c1)):
            px, py, pz = surface_point(col, izr[col], yc, cam, ft)
            h = hits_box_lanes(px, py, pz, Lx - px, Ly - py, Lz - pz, x0, y0, z0, x1, y1, z1,
                               t_min, t_max)
            sr[col] = sr[col] | h
    for col in range(U(c0), U(c1)):
        s = sr[col] & (mark[col] != 0)
        sr[col] = s
        shr[col] = zero if s else shr[col]


@helper()
def _min_max_out(x, out, c0, c1):
    """(min, max) of x[c0:c1] (c0 < c1, no NaN), and x[c0:c1] copied to out[c0:c1] in the
    same pass.  The extremes are taken of the floats' ordered bits (_config.ordered_bits),
    integer min and max, which vectorise: the same values as comparing the floats (a -0.0
    and a +0.0 in one run give -0.0 as the min, +0.0 as the max)."""
    lo = hi = ordered_bits(x[c0])
    for c in range(U(c0), U(c1)):
        g = x[c]
        out[c] = g
        k = ordered_bits(g)
        lo = min(lo, k)
        hi = max(hi, k)
    return float_of_ordered(lo, x[c0]), float_of_ordered(hi, x[c0])


@helper()
def _store_row_range(out, rs, rf, n_runs, shr, poly_id, K, a, b):
    """Copy the shades of the row's surface pixels from the row buffer shr to out (background
    runs are never read back) and return (a, b) widened to the smallest and largest I_c =
    K[id, c] shade of them, in one pass over them.  A run of one polygon has one K, and
    K_c >= 0 (validated), so the products' extremes over the run are K_c times the run's
    extreme shades (rounding is monotone): the same values as multiplying every pixel out
    (shades are never NaN: shade_row clamps a light on the surface to I_LIMIT).
    Neighbouring runs of one object (a cube's faces) share K, so they are taken as one
    stretch: min and max do not depend on grouping."""
    k = 0
    while k < n_runs:
        f = rf[k]
        if f < 0:
            k += 1
            continue
        pid = poly_id[f]
        e = k + 1
        while e < n_runs and rf[e] >= 0 and poly_id[rf[e]] == pid:
            e += 1
        g_lo, g_hi = _min_max_out(shr, out, rs[k], rs[e])   # in shade's precision, as K_c shade
        for c in range(3):
            v = K[pid, c] * g_lo
            if v < a:
                a = v
            v = K[pid, c] * g_hi
            if v > b:
                b = v
        k = e
    return a, b


@njit(cache=CACHE, inline="always", error_model=ERRORS)
def copy_into(dst, d0, src, s0, n):
    """dst[d0:d0 + n] = src[s0:s0 + n] as a loop: a slice-to-slice assignment compiles Numba's
    shape-mismatch error path (string formatting, ~2 s of a cold start), and the loop is as
    fast (unsigned indices: see above).  Inlined: a build of its own for each of its four
    element types cost more than typing the three lines at each call."""
    d = U(d0)
    s = U(s0)
    for i in range(U(n)):
        dst[d + i] = src[s + i]


class Runs(NamedTuple):
    """Each row's runs (row_runs) as rasterize found them, for the post-processing: row r
    has count[r] runs, starting at columns start[r, :count[r] + 1] and showing polygons
    poly[r, :count[r]]; count 0 where they were not kept (more than fit, or not found)."""

    count: np.ndarray       # (H,) int64
    start: np.ndarray       # (H, ROW_RUNS + 1) int64
    poly: np.ndarray        # (H, ROW_RUNS), the face buffer's type


class RowBuffers(NamedTuple):
    """Each worker's row buffers (row t of each is worker t's): depth, shade, visible
    polygon, shadow mask and the row's runs (starts, polygons, change marks; row_runs)."""

    izr: np.ndarray
    shr: np.ndarray
    fr: np.ndarray
    sr: np.ndarray
    rs: np.ndarray
    rf: np.ndarray
    mk: np.ndarray


@helper()
def _worker_rows(t, nw, face, shadow, shade, runs, polys, mode, sp, vI, shadow_mode, rays, K, ft,
                 first, items, crossings, sfirst, sitems, scrossings, bufs):
    """Rows t, t + nw, ... of :func:`rasterize`; returns their (I_min, I_max).  Every array
    it is handed is borrowed (kernels._config.borrow: the caller holds them), so the
    per-row helpers pay no reference counts."""
    (face, shadow, shade, K, runs, polys, sp, rays_, first, items, crossings, sfirst, sitems,
     scrossings, bufs) = borrow((face, shadow, shade, K, runs, polys, sp, rays, first, items,
                                 crossings, sfirst, sitems, scrossings, bufs))
    plane, poly_id = polys.plane, polys.poly_id
    H, W = face.shape
    half = ft(0.5)
    izr, shr, fr, sr, rs, rf, mk = (bufs.izr[t], bufs.shr[t], bufs.fr[t], bufs.sr[t], bufs.rs[t],
                                    bufs.rf[t], bufs.mk[t])
    a = np.inf
    b = -np.inf
    for row in range(t, H, nw):
        yc = ft(row) + half
        _nearest_polygons(fr, izr, row, yc, plane, first, items, crossings, ft)
        for col in range(W):
            sr[col] = False
        runs.count[row] = 0
        if mode != IDS:
            n_runs = row_runs(fr, rs, rf, mk)
            if n_runs <= ROW_RUNS:
                runs.count[row] = n_runs
                copy_into(runs.start[row], 0, rs, 0, n_runs + 1)
                copy_into(runs.poly[row], 0, rf, 0, n_runs)
            shade_row(mode, rs, rf, n_runs, shr, row, yc, plane, vI, sp.pscale, sp.value,
                      sp.n_dot_r, sp, crossings, ft)
            if shadow_mode == SHADOW_POLYGONS:
                _shadow_polygons_row(rs, rf, n_runs, shr, sr, row, poly_id, sfirst, sitems,
                                     scrossings)
            elif rays is not None:
                _shadow_rays_row(rs, rf, n_runs, izr, shr, sr, mk, yc, poly_id, K, sp, rays_, ft)
            a, b = _store_row_range(shade[row], rs, rf, n_runs, shr, poly_id, K, a, b)
        copy_into(face[row], 0, fr, 0, W)
        copy_into(shadow[row], 0, sr, 0, W)
    return a, b


@parallel_kernel(error_model=ERRORS)
def rasterize(face, shadow, shade, runs, polys, mode, sp, shadow_mode, spoly, rays, K, workers):
    """Visibility, diffuse shading, shadows and the frame's intensity range in one pass over
    the rows (each row's depth and shade stay in a row buffer, in cache, and never go to
    memory).

    Writes ``face`` (H, W): the index of the polygon visible at each pixel centre (-1:
    background), ``shadow`` (H, W): pixels in a cube's shadow, and ``shade`` (H, W): the
    diffuse factor of every surface pixel, 0 in shadow (background pixels, and every pixel
    in mode IDS, are not written), and ``runs`` (:class:`Runs`: each row's runs, for
    to_levels), from the polygons ``polys`` (geometry.Polygons: vx, vy,
    start, r0, r1, plane, poly_id).  mode is IDS (visibility only) or a shading mode of
    :func:`shade_row` (``sp`` its arrays, geometry.Shading); shadow_mode SHADOW_POLYGONS
    fills the shadow polygons ``spoly`` (geometry.Outlines: vx, vy, start, r0, r1) on the
    ground; ``rays`` (geometry.Rays: the cubes and their grid, kernels.shadowgrid.build),
    when it is not None, casts a ray a lit pixel against the cubes, and shadow_mode is
    SHADOW_RAYS.  ``rays`` is None for every other frame, and Numba
    then prunes the shadow rays' branch before typing it: the shadow rays are compiled
    only into the build for frames that cast them (~40 % of the kernel's compile time).
    Returns (I_min, I_max) of I_c = K[id, c] shade over every channel of every surface pixel
    (``K`` the reflectivity by id; products in shade's precision ft, the polygons' and K's
    too); (inf, -inf) in mode IDS or when no surface covers a pixel centre.  Worker t of
    ``workers`` (one a thread) does rows t, t + workers, ..., so threads share the sky and
    the ground alike."""
    H, W = face.shape
    ft = shade.dtype.type   # the precision: a type passed from Python costs ~4 us a call
    nw = max(1, workers)
    lo = np.empty(nw)   # filled by every worker
    hi = np.empty(nw)
    # set-up: each polygon's (and shadow polygon's) crossings with its rows; binning: each
    # row visits only the polygons whose rows hold it
    first, items = bin_rows(polys.r0, polys.r1, H)
    crossings = row_crossings(polys.vx, polys.vy, polys.start, polys.r0, polys.r1, H,
                              sp.vI is not None, ft)
    m = len(spoly.r0) if shadow_mode == SHADOW_POLYGONS else 0
    sfirst, sitems = bin_rows(spoly.r0[:m], spoly.r1[:m], H)
    scrossings = row_crossings(spoly.vx, spoly.vy, spoly.start[:m + 1], spoly.r0[:m],
                               spoly.r1[:m], H, False, ft)
    # each worker's row buffers (a few rows' worth: they stay in cache and never reach
    # malloc's mmap threshold, whose fresh pages cost a fault each), allocated once a call;
    # face and shadow rows are copied out whole
    bufs = RowBuffers(np.empty((nw, W), ft), np.empty((nw, W), ft), np.empty((nw, W), face.dtype),
                      np.empty((nw, W), np.bool_), np.empty((nw, W + 1), np.int64),
                      np.empty((nw, W), face.dtype), np.empty((nw, marks_len(W)), np.uint8))
    for t in prange(nw):
        lo[t], hi[t] = _worker_rows(t, nw, face, shadow, shade, runs, polys, mode, sp, sp.vI,
                                    shadow_mode, rays, K, ft, first, items, crossings, sfirst,
                                    sitems, scrossings, bufs)
    a = np.inf
    b = -np.inf
    for t in range(nw):   # a loop: np.min would compile its own kernel (~0.4 s cold)
        a = min(a, lo[t])
        b = max(b, hi[t])
    return a, b


