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
larger is nearer, the buffer starts at 0 (infinitely far).  Rows are independent, so the
kernels run rows in parallel (prange) without races.
"""
import math

import numpy as np
from numba import njit, prange

from ._config import CACHE, PARALLEL


@njit(cache=CACHE, inline="always")
def row_span(vx, vy, s, e, yc):
    """Left and right crossings of the row y = yc with the convex polygon s:e.

    Returns (ok, xl, al, bl, tl, xr, ar, br, tr): the crossing x, the edge's top and bottom
    vertex indices and the fraction t along the edge from its top, for the left and right
    crossing; ok is False when the row misses the polygon."""
    xl = np.inf
    xr = -np.inf
    al = bl = ar = br = s
    tl = tr = 0.0
    for i in range(s, e):
        j = i + 1
        if j == e:
            j = s
        a, b = i, j
        if vy[b] < vy[a] or (vy[b] == vy[a] and vx[b] < vx[a]):
            a, b = b, a
        ay = vy[a]
        by = vy[b]
        if ay <= yc and yc < by:
            t = (yc - ay) / (by - ay)
            x = vx[a] + t * (vx[b] - vx[a])
            if x < xl:
                xl, al, bl, tl = x, a, b, t
            if x > xr:
                xr, ar, br, tr = x, a, b, t
    return xl < xr, xl, al, bl, tl, xr, ar, br, tr


@njit(cache=CACHE, inline="always")
def col_range(xl, xr, width):
    """Columns c0:c1 whose centres c + 0.5 lie in [xl, xr), clipped to the screen."""
    c0 = math.ceil(xl - 0.5)
    c1 = math.ceil(xr - 0.5)
    if c0 < 0.0:
        c0 = 0.0
    if c1 > width:
        c1 = float(width)
    return int(c0), int(c1)


@njit(parallel=PARALLEL, cache=CACHE)
def raster_ids(ids, inv_z, vx, vy, start, r0, r1, plane, poly_id):
    """Visibility only: nearest polygon id and 1/z per pixel (scenes without a light)."""
    H, W = ids.shape
    n = len(poly_id)
    for row in prange(H):
        yc = row + 0.5
        for f in range(n):
            if row < r0[f] or row >= r1[f]:
                continue
            ok, xl, al, bl, tl, xr, ar, br, tr = row_span(vx, vy, start[f], start[f + 1], yc)
            if not ok:
                continue
            c0, c1 = col_range(xl, xr, W)
            A = plane[f, 0]
            B = plane[f, 1] * yc + plane[f, 2]
            pid = poly_id[f]
            for col in range(c0, c1):
                iz = A * (col + 0.5) + B
                if iz > inv_z[row, col]:
                    inv_z[row, col] = iz
                    ids[row, col] = pid


@njit(parallel=PARALLEL, cache=CACHE)
def raster_gouraud(ids, inv_z, intensity, vx, vy, vI, start, r0, r1, plane, poly_id):
    """Seed "Phase I" bilinear shading: the diffuse values vI (per vertex, 3 channels) are
    interpolated along the edges to the row, then along the span (vertex -> edges -> spans)."""
    H, W = ids.shape
    n = len(poly_id)
    for row in prange(H):
        yc = row + 0.5
        for f in range(n):
            if row < r0[f] or row >= r1[f]:
                continue
            ok, xl, al, bl, tl, xr, ar, br, tr = row_span(vx, vy, start[f], start[f + 1], yc)
            if not ok:
                continue
            c0, c1 = col_range(xl, xr, W)
            if c0 >= c1:
                continue
            l0 = vI[al, 0] + tl * (vI[bl, 0] - vI[al, 0])
            l1 = vI[al, 1] + tl * (vI[bl, 1] - vI[al, 1])
            l2 = vI[al, 2] + tl * (vI[bl, 2] - vI[al, 2])
            d0 = vI[ar, 0] + tr * (vI[br, 0] - vI[ar, 0]) - l0
            d1 = vI[ar, 1] + tr * (vI[br, 1] - vI[ar, 1]) - l1
            d2 = vI[ar, 2] + tr * (vI[br, 2] - vI[ar, 2]) - l2
            inv_w = 1.0 / (xr - xl)
            A = plane[f, 0]
            B = plane[f, 1] * yc + plane[f, 2]
            pid = poly_id[f]
            for col in range(c0, c1):
                xc = col + 0.5
                iz = A * xc + B
                if iz > inv_z[row, col]:
                    inv_z[row, col] = iz
                    ids[row, col] = pid
                    t = (xc - xl) * inv_w
                    intensity[row, col, 0] = l0 + t * d0
                    intensity[row, col, 1] = l1 + t * d1
                    intensity[row, col, 2] = l2 + t * d2


@njit(parallel=PARALLEL, cache=CACHE)
def raster_exact(ids, inv_z, intensity, vx, vy, start, r0, r1, plane, poly_id,
                 normal, refl, eye, light, ray0, ray_u, ray_v):
    """Exact diffuse shading: at the surface point under every pixel centre,
    I_c = K_c cos(phi) / |r|^2 with r = P_s - P (seed eq. 3), 0 where the face turns away.
    The surface point is P = E + z_v (ray0 + ray_u u + ray_v v): the pixel's ray in world
    coordinates scaled by the depth from the polygon's plane."""
    H, W = ids.shape
    n = len(poly_id)
    for row in prange(H):
        yc = row + 0.5
        for f in range(n):
            if row < r0[f] or row >= r1[f]:
                continue
            ok, xl, al, bl, tl, xr, ar, br, tr = row_span(vx, vy, start[f], start[f + 1], yc)
            if not ok:
                continue
            c0, c1 = col_range(xl, xr, W)
            A = plane[f, 0]
            B = plane[f, 1] * yc + plane[f, 2]
            nx, ny, nz = normal[f, 0], normal[f, 1], normal[f, 2]
            k0, k1, k2 = refl[f, 0], refl[f, 1], refl[f, 2]
            rx0 = ray0[0] + ray_v[0] * yc
            ry0 = ray0[1] + ray_v[1] * yc
            rz0 = ray0[2] + ray_v[2] * yc
            pid = poly_id[f]
            for col in range(c0, c1):
                xc = col + 0.5
                iz = A * xc + B
                if iz > inv_z[row, col]:
                    inv_z[row, col] = iz
                    ids[row, col] = pid
                    z = 1.0 / iz
                    lx = light[0] - (eye[0] + z * (rx0 + ray_u[0] * xc))
                    ly = light[1] - (eye[1] + z * (ry0 + ray_u[1] * xc))
                    lz = light[2] - (eye[2] + z * (rz0 + ray_u[2] * xc))
                    nr = nx * lx + ny * ly + nz * lz
                    g = 0.0
                    if nr > 0.0:
                        d2 = lx * lx + ly * ly + lz * lz
                        g = nr / (math.sqrt(d2) * d2)
                        if not g < 1e300:
                            g = 1e300
                    intensity[row, col, 0] = k0 * g
                    intensity[row, col, 1] = k1 * g
                    intensity[row, col, 2] = k2 * g


@njit(parallel=PARALLEL, cache=CACHE)
def fill_shadow(ids, intensity, shadow, vx, vy, start, r0, r1):
    """Shadow polygons on the ground: visible ground pixels (id 0) inside a polygon receive
    no direct light (intensity 0) and are marked in the shadow mask."""
    H, W = ids.shape
    n = len(r0)
    for row in prange(H):
        yc = row + 0.5
        for f in range(n):
            if row < r0[f] or row >= r1[f]:
                continue
            ok, xl, al, bl, tl, xr, ar, br, tr = row_span(vx, vy, start[f], start[f + 1], yc)
            if not ok:
                continue
            c0, c1 = col_range(xl, xr, W)
            for col in range(c0, c1):
                if ids[row, col] == 0:
                    shadow[row, col] = True
                    intensity[row, col, 0] = 0.0
                    intensity[row, col, 1] = 0.0
                    intensity[row, col, 2] = 0.0


@njit(parallel=PARALLEL, cache=CACHE)
def fill_flat(rgb, vx, vy, start, colors):
    """Flat-colour fill of convex polygons into an (H, W, 3) uint8 image, later polygons
    over earlier ones; the same fill rule as every kernel here.  Coordinates may be any
    finite values: spans are clipped to the screen."""
    H, W = rgb.shape[0], rgb.shape[1]
    n = len(start) - 1
    r0 = np.empty(n, np.int64)
    r1 = np.empty(n, np.int64)
    for f in range(n):
        lo = np.inf
        hi = -np.inf
        for i in range(start[f], start[f + 1]):
            lo = min(lo, vy[i])
            hi = max(hi, vy[i])
        a = max(math.ceil(lo - 0.5), 0.0) if lo < np.inf else 0.0
        b = min(math.ceil(hi - 0.5), float(H)) if hi > -np.inf else 0.0
        r0[f] = int(min(a, float(H)))
        r1[f] = int(max(b, 0.0))
    for row in prange(H):
        yc = row + 0.5
        for f in range(n):
            if row < r0[f] or row >= r1[f]:
                continue
            ok, xl, al, bl, tl, xr, ar, br, tr = row_span(vx, vy, start[f], start[f + 1], yc)
            if not ok:
                continue
            c0, c1 = col_range(xl, xr, W)
            c_r, c_g, c_b = colors[f, 0], colors[f, 1], colors[f, 2]
            for col in range(c0, c1):
                rgb[row, col, 0] = c_r
                rgb[row, col, 1] = c_g
                rgb[row, col, 2] = c_b
