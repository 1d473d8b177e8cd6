"""The seed's transformation pipeline, stated in plain NumPy (float64).

World -> viewer (T, seed Step 1), perspective projection (Step 2), the
virtual-to-physical screen mapping, back-face culling, near-plane clipping,
the ray-cast shadow geometry (seed eqs. 1-5) and the diffuse value (seed
eq. 3).  ``rasterjit info`` prints from these functions and the camera (T) is
made with them; the per-frame set-up runs the same mathematics compiled
(rasterjit.kernels.setup), and the tests hold it to these functions bit for bit.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .constants import BOX_CORNERS, FACE_CORNERS, FACE_NAMES, FACE_NORMALS, GROUND_NORMAL
from .scene import Ground, Scene

__all__ = [
    "CameraAngles", "camera_angles", "world_to_viewer", "to_viewer", "perspective", "to_screen",
    "cube_vertices", "box_vertices", "ground_corners", "FACE_NAMES", "FACE_CORNERS", "FACE_NORMALS",
    "shadow_lambda", "shadow_point", "diffuse", "clip_polygon_near", "clip_segment_near",
    "ground_shadow_polygon", "ground_shadow_polygons", "ground_shadow_hulls", "length_unit",
]

class CameraAngles(NamedTuple):
    """rho = |E| and the sines/cosines of theta and phi (CONVENTIONS, seed eq. 2)."""

    rho: float
    sin_theta: float
    cos_theta: float
    sin_phi: float
    cos_phi: float


def camera_angles(eye) -> CameraAngles:
    """Angles of the camera E: sin(theta) = y_e/h, cos(theta) = x_e/h, sin(phi) = h/rho,
    cos(phi) = z_e/rho with h = sqrt(x_e^2 + y_e^2); h = 0 takes theta = 0."""
    xe, ye, ze = (float(c) for c in eye)
    rho = math.hypot(xe, ye, ze)
    if rho == 0.0:
        raise ValueError("camera eye at the world origin: rho = 0")
    h = math.hypot(xe, ye)
    if h == 0.0:
        sin_t, cos_t = 0.0, 1.0
    else:
        sin_t, cos_t = ye / h, xe / h
    return CameraAngles(rho, sin_t, cos_t, h / rho, ze / rho)


def world_to_viewer(eye) -> np.ndarray:
    """The 4 x 4 world-to-viewer matrix T of seed Step 1 (eq. 1); viewer coordinates are
    left-handed (x right, y up, z depth), the camera maps to the origin."""
    rho, st, ct, sp, cp = camera_angles(eye)
    return np.array([[-st, ct, 0.0, 0.0],
                     [-cp * ct, -cp * st, sp, 0.0],
                     [-sp * ct, -sp * st, -cp, rho],
                     [0.0, 0.0, 0.0, 1.0]])


def to_viewer(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply T (eq. 1-b) to world points of shape (..., 3)."""
    p = np.asarray(points, dtype=np.float64)
    return p @ T[:3, :3].T + T[:3, 3]


def perspective(pv: np.ndarray, D: float) -> np.ndarray:
    """Perspective projection (seed Step 2, eq. 3): x_p = D x_v / z_v, y_p = D y_v / z_v.
    The caller guarantees z_v > 0 (points are clipped against the near plane first)."""
    pv = np.asarray(pv, dtype=np.float64)
    return D * pv[..., :2] / pv[..., 2:3]


def to_screen(pp: np.ndarray, width: int, height: int, scale: float) -> np.ndarray:
    """Virtual-to-physical mapping: u = W/2 + s x_p, v = H/2 - s y_p (row 0 at the top)."""
    pp = np.asarray(pp, dtype=np.float64)
    u = width / 2.0 + scale * pp[..., 0]
    v = height / 2.0 - scale * pp[..., 1]
    return np.stack([u, v], axis=-1)


def cube_vertices(lo, hi) -> np.ndarray:
    """The 8 vertices of the box [lo, hi]: bottom four counter-clockwise from lo, then the
    top four above them (the seed's P_1..P_8): corner i takes hi where BOX_CORNERS[i] is 1."""
    return np.where(BOX_CORNERS > 0, np.asarray(hi, dtype=np.float64), np.asarray(lo, dtype=np.float64))


def box_vertices(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The 8 vertices (n, 8, 3) of n boxes [lo, hi] (each (n, 3)) in the order of cube_vertices,
    as lo + BOX_CORNERS (hi - lo): what the set-up and the shadow hulls use."""
    return lo[:, None, :] + BOX_CORNERS[None] * (hi - lo)[:, None, :]


def ground_corners(ground: Ground) -> np.ndarray:
    """The ground square's corners on z = 0, counter-clockwise seen from above."""
    cx, cy = ground.center
    r = ground.size / 2.0
    return np.array([[cx - r, cy - r, 0.0], [cx + r, cy - r, 0.0],
                     [cx + r, cy + r, 0.0], [cx - r, cy + r, 0.0]])


def shadow_lambda(P: np.ndarray, Ps, n=GROUND_NORMAL, a=(0.0, 0.0, 0.0)) -> np.ndarray:
    """lambda = n.(a - P_i) / n.(P_s - P_i) (seed eq. 5) for each point P_i; NaN where the
    denominator is 0 (the light level with the vertex: the shadow point is at infinity)."""
    P = np.atleast_2d(np.asarray(P, dtype=np.float64))
    n = np.asarray(n, dtype=np.float64)
    num = (np.asarray(a, dtype=np.float64) - P) @ n
    den = (np.asarray(Ps, dtype=np.float64) - P) @ n
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = np.where(den != 0.0, num / np.where(den != 0.0, den, 1.0), np.nan)
    return lam


def shadow_point(P: np.ndarray, Ps, lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The ray equation R = P_i + lambda (P_s - P_i) (seed eq. 1) at each lambda, and a mask of
    the vertices that really cast a shadow point onto the ground: the light strictly above the
    vertex and the vertex not below the ground (lambda <= 0, finite)."""
    P = np.atleast_2d(np.asarray(P, dtype=np.float64))
    Ps = np.asarray(Ps, dtype=np.float64)
    casts = np.isfinite(lam) & (lam <= 0.0) & (Ps[2] > P[:, 2])
    lam0 = np.where(casts, lam, 0.0)
    R = P + lam0[:, None] * (Ps - P)
    R[casts, 2] = 0.0
    return R, casts


def diffuse(P: np.ndarray, n, K, Ps) -> np.ndarray:
    """Diffuse reflection I_c = K_c cos(phi) / |r|^2 with r = P_s - P and
    cos(phi) = n.r / (|n| |r|) (seed eq. 3), Lambert-clamped: 0 where n.r <= 0 or r = 0;
    inf where the value overflows (the light within ~1e-154 of the point).
    P (N, 3), n (3,) or (N, 3), K (3,) or (N, 3); returns (N, 3)."""
    P = np.atleast_2d(np.asarray(P, dtype=np.float64))
    r = np.asarray(Ps, dtype=np.float64) - P
    n = np.broadcast_to(np.asarray(n, dtype=np.float64), P.shape)
    # r is scaled by its largest component first, so a light a hair (1e-300) off the point
    # still gives a value (huge, or inf when it overflows) instead of 0 from an underflow
    m = np.max(np.abs(r), axis=1)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        rs = r / np.where(m > 0.0, m, 1.0)[:, None]
        nr = np.sum(n * rs, axis=1)
        d = np.sqrt(np.sum(rs * rs, axis=1))
        nn = np.sqrt(np.sum(n * n, axis=1))
        g = np.where((nr > 0.0) & (m > 0.0), nr / (nn * d * d * d) / m / m, 0.0)
    g = np.where(np.isnan(g), 0.0, g)
    K = np.broadcast_to(np.asarray(K, dtype=np.float64), P.shape)
    with np.errstate(invalid="ignore"):
        return np.where(K > 0.0, g[:, None] * K, 0.0)  # K = 0 is black even where g is inf


# ---------------------------------------------------------------------------
# clipping against the near plane z_v = near (no division by z_v <= 0, ever)


def _lerp_canonical(a: np.ndarray, b: np.ndarray, fa: np.ndarray, fb: np.ndarray,
                    da: float, db: float) -> tuple[np.ndarray, np.ndarray]:
    """Point where an edge crosses the plane, computed from the endpoints in a canonical
    order so two faces that share the edge get the bit-identical point."""
    if tuple(b) < tuple(a):
        a, b, fa, fb, da, db = b, a, fb, fa, db, da
    t = da / (da - db)
    return a + t * (b - a), fa + t * (fb - fa)


def clip_by_distance(pts: np.ndarray, attrs: np.ndarray, d: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One Sutherland-Hodgman step: keep the part of a convex polygon (n, k) with per-vertex
    attributes (n, m) where the signed distance d (n,) is >= 0.  New vertices are the edge
    crossings, linear in the points and attributes and computed in a canonical order
    (_lerp_canonical).  Returns the points, the attributes and a mask of the new vertices."""
    out_p, out_a, new = [], [], []
    n = len(pts)
    for i in range(n):
        j = (i + 1) % n
        if d[i] >= 0.0:
            out_p.append(pts[i])
            out_a.append(attrs[i])
            new.append(False)
        if (d[i] >= 0.0) != (d[j] >= 0.0):
            p, a = _lerp_canonical(pts[i], pts[j], attrs[i], attrs[j], d[i], d[j])
            out_p.append(p)
            out_a.append(a)
            new.append(True)
    return (np.array(out_p).reshape(len(out_p), pts.shape[1]),
            np.array(out_a).reshape(len(out_a), attrs.shape[1]), np.array(new, dtype=bool))


def clip_polygon_near(pv: np.ndarray, attrs: np.ndarray, near: float) -> tuple[np.ndarray, np.ndarray]:
    """Clip a convex polygon (viewer coordinates (n, 3), per-vertex attributes (n, k)) to the
    half-space z_v >= near; attributes are interpolated linearly along the clipped edges.
    Returns possibly empty arrays."""
    pv, attrs, new = clip_by_distance(pv, attrs, pv[:, 2] - near)
    pv[new, 2] = np.maximum(pv[new, 2], near)
    return pv, attrs


def clip_segment_near(a: np.ndarray, b: np.ndarray, near: float) -> tuple[np.ndarray, np.ndarray] | None:
    """Clip a viewer-space segment to z_v >= near; None when it lies wholly behind."""
    da, db = a[2] - near, b[2] - near
    if da < 0.0 and db < 0.0:
        return None
    if da >= 0.0 and db >= 0.0:
        return a, b
    t = da / (da - db)
    c = a + t * (b - a)
    c[2] = max(c[2], near)
    return (a, c) if da >= 0.0 else (c, b)


def clip_polygon_halfplane(poly: np.ndarray, nrm: np.ndarray, c: float) -> np.ndarray:
    """Clip a convex 2D polygon (n, 2) to the half-plane nrm . x + c >= 0."""
    if len(poly) == 0:
        return poly
    return clip_by_distance(poly, np.empty((len(poly), 0)), poly @ nrm + c)[0]


def clip_polygons_rect(pts: np.ndarray, counts: np.ndarray, box) -> tuple[np.ndarray, np.ndarray]:
    """:func:`clip_polygon_rect` for m convex 2D polygons at once: ``pts`` (m, k, 2) holds
    polygon i in ``pts[i, :counts[i]]``; returns the clipped polygons in the same padded
    form.  Every Sutherland-Hodgman step is done for all polygons together, with the
    crossings in the canonical order of :func:`_lerp_canonical`."""
    u0, v0, u1, v1 = box
    for axis, bound, keep_below in ((0, u0, False), (1, v0, False), (0, u1, True), (1, v1, True)):
        m, k = pts.shape[:2]
        if m == 0 or k == 0:
            break
        i = np.arange(k)[None, :]
        valid = i < counts[:, None]
        nxt = np.where(i + 1 < counts[:, None], i + 1, 0)
        q = np.take_along_axis(pts, nxt[..., None], axis=1)
        d = (bound - pts[..., axis]) if keep_below else (pts[..., axis] - bound)
        if np.all((d >= 0.0) | ~valid):   # every vertex inside this bound: nothing to cut
            continue
        dq = np.take_along_axis(d, nxt, axis=1)
        keep, cross = valid & (d >= 0.0), valid & ((d >= 0.0) != (dq >= 0.0))
        # the crossing from the endpoints in canonical (x, then y) order
        swap = (q[..., 0] < pts[..., 0]) | ((q[..., 0] == pts[..., 0]) & (q[..., 1] < pts[..., 1]))
        a, b = np.where(swap[..., None], q, pts), np.where(swap[..., None], pts, q)
        da, db = np.where(swap, dq, d), np.where(swap, d, dq)
        with np.errstate(divide="ignore", invalid="ignore"):
            x = a + (da / np.where(cross, da - db, 1.0))[..., None] * (b - a)
        x[..., axis] = bound
        # per polygon: vertex i (if kept), then the crossing of edge i (if any), in order
        emit = np.stack([keep, cross], axis=2).reshape(m, 2 * k)
        cand = np.stack([pts, x], axis=2).reshape(m, 2 * k, 2)
        order = np.argsort(~emit, axis=1, kind="stable")
        counts = emit.sum(axis=1)
        pts = np.take_along_axis(cand, order[..., None], axis=1)[:, :max(int(counts.max()), 1)]
    return pts, counts


def clip_polygon_rect(uv: np.ndarray, attrs: np.ndarray, box) -> tuple[np.ndarray, np.ndarray]:
    """Clip a convex screen polygon (n, 2) with per-vertex attributes (n, k) that are linear
    on the screen to the rectangle box = (u0, v0, u1, v1).  Crossings are computed from the
    endpoints in a canonical order, so polygons sharing an edge share the clipped vertex."""
    u0, v0, u1, v1 = box
    for axis, bound, keep_below in ((0, u0, False), (1, v0, False), (0, u1, True), (1, v1, True)):
        if len(uv) == 0:
            break
        d = (bound - uv[:, axis]) if keep_below else (uv[:, axis] - bound)
        uv, attrs, new = clip_by_distance(uv, attrs, d)
        uv[new, axis] = bound
    return uv, attrs


# ---------------------------------------------------------------------------
# shadows on the ground


def ground_shadow_polygon(lo, hi, Ps, square: np.ndarray) -> np.ndarray:
    """The shadow that the box [lo, hi] casts from the point light P_s on the ground,
    clipped to the ground square (4, 2): a convex polygon (k, 2) in x_w-y_w, possibly empty.

    A ground point G is in shadow when the ray from P_s towards G meets the box (seed eq. 1).
    The directions from P_s that meet the box form the convex cone spanned by the vertices
    P_i - P_s; when the light is above every vertex its slice by z = 0 is the convex hull of
    the shadow points P_i + lambda (P_s - P_i) (eq. 5).  Clipping the ground square by the
    cone's facets also covers the lights level with or below vertices (an unbounded shadow,
    clipped to the ground, no infinite point ever formed) and a light inside the box (the
    whole ground is dark)."""
    Ps = np.asarray(Ps, dtype=np.float64)
    zs = Ps[2]
    if zs <= 0.0 or hi[2] <= 0.0:
        return np.empty((0, 2))
    lo = (lo[0], lo[1], max(lo[2], 0.0))
    poly = np.asarray(square, dtype=np.float64)
    for nrm in cone_facets(cube_vertices(lo, hi) - Ps):
        # facet half-space nrm . d >= 0 with d = (G_x - x_s, G_y - y_s, -z_s)
        c = -nrm[0] * Ps[0] - nrm[1] * Ps[1] - nrm[2] * zs
        poly = clip_polygon_halfplane(poly, nrm[:2], c)
        if len(poly) < 3:
            return np.empty((0, 2))
    return poly


_PAIR_I, _PAIR_J = np.triu_indices(8, k=1)
#: (28, 8): pair p of box vertices (_PAIR_I[p], _PAIR_J[p]) marks its two vertices.
_PAIR_INCIDENCE = np.zeros((28, 8), dtype=np.int64)
_PAIR_INCIDENCE[np.arange(28), _PAIR_I] = 1
_PAIR_INCIDENCE[np.arange(28), _PAIR_J] = 1


def ground_shadow_polygons(lo: np.ndarray, hi: np.ndarray, Ps, square: np.ndarray) -> list[np.ndarray]:
    """ground_shadow_polygon for n boxes at once (lo, hi of shape (n, 3)), as a list."""
    pts, counts = ground_shadow_hulls(lo, hi, Ps, square)
    return [pts[i, :counts[i]] if counts[i] >= 3 else np.empty((0, 2)) for i in range(len(lo))]


def ground_shadow_hulls(lo: np.ndarray, hi: np.ndarray, Ps, square: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray]:
    """ground_shadow_polygon for n boxes at once, padded: box i's polygon is
    ``pts[i, :counts[i]]`` (counts < 3: no shadow).

    The common case is vectorised: a light strictly above a box casts the convex hull of its
    vertices' shadow points (eq. 5), whose corners are the vertices on the cone's facets,
    taken in angular order; those hulls are clipped to the ground square together.  A box
    with a vertex level with or above the light takes the general path."""
    Ps = np.asarray(Ps, dtype=np.float64)
    zs = Ps[2]
    n = len(lo)
    pts, counts = np.zeros((n, 8, 2)), np.zeros(n, dtype=np.int64)
    if zs <= 0.0 or n == 0:
        return pts, counts
    lo = lo.copy()
    lo[:, 2] = np.maximum(lo[:, 2], 0.0)
    cand = np.flatnonzero(hi[:, 2] > 0.0)
    fast = cand[hi[cand, 2] < zs]
    if len(fast):
        v = box_vertices(lo[fast], hi[fast]) - Ps   # (m, 8, 3)
        a, b = v[:, _PAIR_I], v[:, _PAIR_J]                                       # (m, 28, 3)
        nrm = np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                        a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                        a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)
        vlen = np.sqrt(np.sum(v * v, axis=-1))                                   # (m, 8)
        nl = np.sqrt(np.sum(nrm * nrm, axis=-1))                                 # (m, 28)
        ok = nl > 1e-12 * vlen[:, _PAIR_I] * vlen[:, _PAIR_J]
        sgn = np.einsum("mkd,mpd->mkp", v, nrm)                                  # (m, 8, 28)
        tol = 1e-12 * nl[:, None, :] * vlen[:, :, None]
        facet = ok & (np.all(sgn >= -tol, axis=1) | np.all(sgn <= tol, axis=1))  # (m, 28)
        member = (facet.astype(np.int64) @ _PAIR_INCIDENCE) > 0   # vertices on some facet
        G = Ps[:2] + zs * v[..., :2] / (-v[..., 2:3])                             # (m, 8, 2)
        cnt = member.sum(axis=1)
        centre = np.sum(G * member[..., None], axis=1) / np.maximum(cnt, 1)[:, None]
        ang = np.arctan2(G[..., 1] - centre[:, 1:2], G[..., 0] - centre[:, 0:1])
        order = np.argsort(np.where(member, ang, np.inf), axis=1)
        Gs = np.take_along_axis(G, order[..., None], axis=1)
        xlo, ylo = square.min(axis=0)
        xhi, yhi = square.max(axis=0)
        inside = np.all(~member | ((G[..., 0] >= xlo) & (G[..., 0] <= xhi)
                                   & (G[..., 1] >= ylo) & (G[..., 1] <= yhi)), axis=1)
        cnt = np.where(cnt >= 3, cnt, 0)
        out = ~inside & (cnt >= 3)
        if out.any():   # a hull past the ground's edge: clipped (a rectangle adds <= 4 corners)
            cg, cc = clip_polygons_rect(Gs[out], cnt[out], (xlo, ylo, xhi, yhi))
            Gs = np.concatenate([Gs, np.zeros((len(fast), 4, 2))], axis=1)
            pts = np.zeros((n, 12, 2))
            Gs[out] = 0.0
            Gs[out, :cg.shape[1]] = cg
            cnt[out] = cc
        pts[fast], counts[fast] = Gs, cnt
    for box in cand[hi[cand, 2] >= zs]:
        poly = ground_shadow_polygon(lo[box], hi[box], Ps, square)
        if len(poly) > pts.shape[1]:
            pts = np.concatenate([pts, np.zeros((n, len(poly) - pts.shape[1], 2))], axis=1)
        pts[box, :len(poly)], counts[box] = poly, len(poly)
    return pts, counts


def cone_facets(v: np.ndarray) -> np.ndarray:
    """Inward normals (k, 3) of the facets of the convex cone spanned by the vectors v (8, 3):
    the planes through two of them with all the others on one side; an empty (0, 3) array
    for a cone that is all of space (the apex inside the box)."""
    vlen = np.sqrt(np.sum(v * v, axis=1))
    nrm = np.cross(v[_PAIR_I], v[_PAIR_J])
    nl = np.sqrt(np.sum(nrm * nrm, axis=1))
    ok = nl > 1e-12 * vlen[_PAIR_I] * vlen[_PAIR_J]
    s = v @ nrm.T
    tol = 1e-12 * nl[None, :] * vlen[:, None]
    pos = ok & np.all(s >= -tol, axis=0)
    neg = ok & ~pos & np.all(s <= tol, axis=0)
    facets = np.concatenate([nrm[pos], -nrm[neg]])
    if len(facets) < 2:
        return facets
    unit = facets / np.sqrt(np.sum(facets * facets, axis=1))[:, None]
    _, first = np.unique(np.round(unit, 9), axis=0, return_index=True)
    return facets[np.sort(first)]


# ---------------------------------------------------------------------------
# scale handling


def length_unit(scene: Scene) -> float:
    """A power of two at or above the scene's largest coordinate (camera, light, cubes,
    ground).  The kernels work in world units divided by it, so scenes of any size
    (1e-30 .. 1e30) stay inside float32's range, and the division is exact in binary floating
    point (the picture is scale-invariant bit for bit for powers of 2)."""
    return math.ldexp(1.0, math.frexp(scene.extent())[1])


def safe_norm(v: np.ndarray, axis: int = -1) -> np.ndarray:
    """Euclidean norm along `axis`, scaled first so tiny (1e-200) or huge vectors neither
    underflow nor overflow when squared."""
    v = np.asarray(v, dtype=np.float64)
    m = np.max(np.abs(v), axis=axis, keepdims=True)
    safe = np.where(m > 0.0, m, 1.0)
    return (np.sqrt(np.sum((v / safe) ** 2, axis=axis, keepdims=True)) * m).squeeze(axis)
