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
larger is nearer.  The rasterization kernels (``raster_*``) start every row they own by
clearing it (id -1, 1/z = 0: infinitely far), so their buffers may come uninitialised and
are first touched by the thread that uses them.  Rows are independent, so the
kernels run rows in parallel (prange) without races.

Shading: the kernels store per pixel the diffuse factor ``shade`` = cos(phi)/|r|^2 of seed
eq. 3 (normalised units), one value a pixel; the colour channels I_c = K_c shade come from
the reflectivity of the pixel's object (``K[ids]``) when the frame is post-processed, so a
pixel costs one float instead of three.

Precision: the shading kernels take ``ft`` (``np.float32`` or ``np.float64``), the type all
their arithmetic is done in; the float arrays they get are of that type.
"""
import math

import numpy as np
from numba import njit, prange

from ._config import CACHE, PARALLEL, STRIPES

#: Largest diffuse value a kernel writes (normalised units): a light on the surface itself.
I_LIMIT = 1e30


@njit(cache=CACHE, inline="always")
def row_span(vx, vy, s, e, yc):
    """Left and right crossings of the row y = yc with the convex polygon s:e.

    Returns (ok, xl, al, bl, tl, xr, ar, br, tr): the crossing x, the edge's top and bottom
    vertex indices and the fraction t along the edge from its top, for the left and right
    crossing; ok is False when the row misses the polygon."""
    xl = xr = vx[s]
    found = False
    al = bl = ar = br = s
    tl = tr = yc - yc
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
            if not found or x < xl:
                xl, al, bl, tl = x, a, b, t
            if not found or x > xr:
                xr, ar, br, tr = x, a, b, t
            found = True
    return found and xl < xr, xl, al, bl, tl, xr, ar, br, tr


@njit(cache=CACHE, inline="always")
def col_range(xl, xr, width):
    """Columns c0:c1 whose centres c + 0.5 lie in [xl, xr), clipped to the screen (clamped
    in floating point first, so coordinates of any size convert safely)."""
    a = xl - 0.5
    b = xr - 0.5
    a = min(max(a, -1.0), width + 1.0)
    b = min(max(b, -1.0), width + 1.0)
    c0 = max(int(math.ceil(a)), 0)
    c1 = min(int(math.ceil(b)), width)
    return c0, c1


@njit(cache=CACHE, inline="always")
def _clear_row(ids, inv_z, row):
    """Start a row of the depth test: no polygon (-1), infinitely far (1/z = 0)."""
    for col in range(ids.shape[1]):
        ids[row, col] = -1
        inv_z[row, col] = 0.0


@njit(parallel=PARALLEL, cache=CACHE)
def raster_ids(ids, inv_z, vx, vy, start, r0, r1, plane, poly_id, ft):
    """Visibility only: nearest polygon id and 1/z per pixel (scenes without a light)."""
    H, W = ids.shape
    n = len(poly_id)
    half = ft(0.5)
    for t in prange(STRIPES):
        for row in range(t, H, STRIPES):
            _clear_row(ids, inv_z, row)
            yc = ft(row) + half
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
                    iz = A * (ft(col) + half) + B
                    if iz > inv_z[row, col]:
                        inv_z[row, col] = iz
                        ids[row, col] = pid


@njit(parallel=PARALLEL, cache=CACHE)
def raster_flat(ids, inv_z, shade, vx, vy, start, r0, r1, plane, poly_id, value, ft):
    """Flat shading: one diffuse factor per polygon (value[f], computed at the face's centre)."""
    H, W = ids.shape
    n = len(poly_id)
    half = ft(0.5)
    for t in prange(STRIPES):
        for row in range(t, H, STRIPES):
            _clear_row(ids, inv_z, row)
            yc = ft(row) + half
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
                v = value[f]
                for col in range(c0, c1):
                    iz = A * (ft(col) + half) + B
                    if iz > inv_z[row, col]:
                        inv_z[row, col] = iz
                        ids[row, col] = pid
                        shade[row, col] = v


@njit(parallel=PARALLEL, cache=CACHE)
def raster_gouraud(ids, inv_z, shade, vx, vy, vI, start, r0, r1, plane, poly_id,
                   perspective, pscale, ft):
    """Seed "Phase I" bilinear shading: the diffuse factors vI (per vertex) are interpolated
    along the edges to the row, then along the span (vertex -> edges -> spans); K_c is the
    same on the whole face, so this is the seed's interpolation of I_c = K_c shade.

    perspective: vI holds shade/z_v at the vertices instead (times pscale[f], the polygon's nearest
    z_v, so it stays in float32's range), and the interpolated value is divided by the pixel's
    1/z_v (times pscale[f]): the corner values interpolated perspective-correctly (linearly on
    the surface, not on the screen)."""
    H, W = ids.shape
    n = len(poly_id)
    half = ft(0.5)
    one = ft(1.0)
    for t in prange(STRIPES):
        for row in range(t, H, STRIPES):
            _clear_row(ids, inv_z, row)
            yc = ft(row) + half
            for f in range(n):
                if row < r0[f] or row >= r1[f]:
                    continue
                ok, xl, al, bl, tl, xr, ar, br, tr = row_span(vx, vy, start[f], start[f + 1], yc)
                if not ok:
                    continue
                c0, c1 = col_range(xl, xr, W)
                if c0 >= c1:
                    continue
                l0 = vI[al] + tl * (vI[bl] - vI[al])
                d0 = vI[ar] + tr * (vI[br] - vI[ar]) - l0
                inv_w = one / (xr - xl)
                A = plane[f, 0]
                B = plane[f, 1] * yc + plane[f, 2]
                pid = poly_id[f]
                for col in range(c0, c1):
                    xc = ft(col) + half
                    iz = A * xc + B
                    if iz > inv_z[row, col]:
                        inv_z[row, col] = iz
                        ids[row, col] = pid
                        t = (xc - xl) * inv_w
                        t = min(max(t, ft(0.0)), one)
                        s = one / (iz * pscale[f]) if perspective else one
                        shade[row, col] = (l0 + t * d0) * s


@njit(parallel=PARALLEL, cache=CACHE)
def raster_exact(ids, inv_z, shade, vx, vy, start, r0, r1, plane, poly_id,
                 n_dot_r, eye, light, ray0, ray_u, ray_v, ft):
    """Exact diffuse shading: at the surface point under every pixel centre,
    shade = cos(phi) / |r|^2 with r = P_s - P (seed eq. 3 without K), 0 where the face turns away.
    The surface point is P = E + z_v (ray0 + ray_u u + ray_v v): the pixel's ray in world
    coordinates scaled by the depth from the polygon's plane.  n . r is the same at every
    point of a plane, so it comes per polygon (n_dot_r[f] = n . (P_s - P_0), unit n): a face
    edge-on to the light is unlit exactly, not by the rounding of each pixel."""
    H, W = ids.shape
    n = len(poly_id)
    half = ft(0.5)
    one = ft(1.0)
    zero = ft(0.0)
    limit = ft(I_LIMIT)
    for t in prange(STRIPES):
        for row in range(t, H, STRIPES):
            _clear_row(ids, inv_z, row)
            yc = ft(row) + half
            for f in range(n):
                if row < r0[f] or row >= r1[f]:
                    continue
                ok, xl, al, bl, tl, xr, ar, br, tr = row_span(vx, vy, start[f], start[f + 1], yc)
                if not ok:
                    continue
                c0, c1 = col_range(xl, xr, W)
                A = plane[f, 0]
                B = plane[f, 1] * yc + plane[f, 2]
                nr = n_dot_r[f]
                rx0 = ray0[0] + ray_v[0] * yc
                ry0 = ray0[1] + ray_v[1] * yc
                rz0 = ray0[2] + ray_v[2] * yc
                pid = poly_id[f]
                for col in range(c0, c1):
                    xc = ft(col) + half
                    iz = A * xc + B
                    if iz > inv_z[row, col]:
                        inv_z[row, col] = iz
                        ids[row, col] = pid
                        z = one / iz
                        lx = light[0] - (eye[0] + z * (rx0 + ray_u[0] * xc))
                        ly = light[1] - (eye[1] + z * (ry0 + ray_u[1] * xc))
                        lz = light[2] - (eye[2] + z * (rz0 + ray_u[2] * xc))
                        g = zero
                        if nr > zero:
                            d2 = lx * lx + ly * ly + lz * lz
                            g = nr / (math.sqrt(d2) * d2)
                            if not g < limit:
                                g = limit
                        shade[row, col] = g


@njit(parallel=PARALLEL, cache=CACHE)
def fill_shadow(ids, shade, shadow, vx, vy, start, r0, r1, ft):
    """Shadow polygons on the ground: visible ground pixels (id 0) inside a polygon receive
    no direct light (shade 0) and are marked in the shadow mask."""
    H, W = ids.shape
    n = len(r0)
    half = ft(0.5)
    zero = ft(0.0)
    for t in prange(STRIPES):
        for row in range(t, H, STRIPES):
            yc = ft(row) + half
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
                        shade[row, col] = zero


@njit(cache=CACHE, inline="always")
def _segment_hits_box(px, py, pz, dx, dy, dz, lo, hi, k, t_min, t_max):
    """Slab test: does P + t d, t_min < t < t_max, pass through box k?"""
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


@njit(parallel=PARALLEL, cache=CACHE)
def shadow_rays(ids, inv_z, shade, shadow, K, eye, light, ray0, ray_u, ray_v, lo, hi, eps, ft):
    """Exact shadows: a shadow ray from the surface point under every lit pixel (K_c shade > 0
    in some channel, ``K`` the reflectivity by id) to the light;
    a pixel whose ray passes through any cube's interior (other than its own, which is convex)
    gets no direct light.  Cubes shadow the ground and each other."""
    H, W = ids.shape
    nb = lo.shape[0]
    half = ft(0.5)
    one = ft(1.0)
    zero = ft(0.0)
    t_max = one - eps
    for t in prange(STRIPES):
        for row in range(t, H, STRIPES):
            yc = ft(row) + half
            for col in range(W):
                pid = ids[row, col]
                if pid < 0:
                    continue
                g = shade[row, col]
                if not (K[pid, 0] * g > zero or K[pid, 1] * g > zero or K[pid, 2] * g > zero):
                    continue
                xc = ft(col) + half
                z = one / inv_z[row, col]
                px = eye[0] + z * (ray0[0] + ray_u[0] * xc + ray_v[0] * yc)
                py = eye[1] + z * (ray0[1] + ray_u[1] * xc + ray_v[1] * yc)
                pz = eye[2] + z * (ray0[2] + ray_u[2] * xc + ray_v[2] * yc)
                dx, dy, dz = light[0] - px, light[1] - py, light[2] - pz
                for k in range(nb):
                    if k + 1 == pid:
                        continue
                    if _segment_hits_box(px, py, pz, dx, dy, dz, lo, hi, k, eps, t_max):
                        shadow[row, col] = True
                        shade[row, col] = zero
                        break


#: Pixels of the colour pattern :func:`fill_flat` copies a span from (a span is a few memcpys).
PATTERN = 64


@njit(parallel=PARALLEL, cache=CACHE)
def fill_flat(rgb, vx, vy, start, colors):
    """Flat-colour fill of convex polygons into a C-contiguous (H, W, 3) uint8 image, later
    polygons over earlier ones; the same fill rule as every kernel here.  Coordinates may be
    any finite float64 values: spans are clipped to the screen.  A span is copied from a
    :data:`PATTERN`-pixel run of its colour, so it is filled at memcpy speed."""
    H, W = rgb.shape[0], rgb.shape[1]
    flat = rgb.reshape(-1)
    n = len(start) - 1
    r0 = np.empty(n, np.int64)
    r1 = np.empty(n, np.int64)
    pattern = np.empty((n, 3 * PATTERN), np.uint8)
    for f in range(n):
        lo = np.inf
        hi = -np.inf
        for i in range(start[f], start[f + 1]):
            lo = min(lo, vy[i])
            hi = max(hi, vy[i])
        r0[f], r1[f] = col_range(lo, hi, H)
        for c in range(PATTERN):
            pattern[f, 3 * c] = colors[f, 0]
            pattern[f, 3 * c + 1] = colors[f, 1]
            pattern[f, 3 * c + 2] = colors[f, 2]
    chunk = 3 * PATTERN
    for t in prange(STRIPES):
        for row in range(t, H, STRIPES):
            yc = row + 0.5
            for f in range(n):
                if row < r0[f] or row >= r1[f]:
                    continue
                ok, xl, al, bl, tl, xr, ar, br, tr = row_span(vx, vy, start[f], start[f + 1], yc)
                if not ok:
                    continue
                c0, c1 = col_range(xl, xr, W)
                if c1 <= c0:
                    continue
                o = (row * W + c0) * 3
                end = (row * W + c1) * 3
                pf = pattern[f]
                while o + chunk <= end:
                    flat[o:o + chunk] = pf
                    o += chunk
                flat[o:end] = pf[:end - o]
