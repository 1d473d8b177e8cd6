"""The host set-up as it was in plain NumPy (pipeline.py's functions, one polygon or segment
at a time where they clip), kept for the tests: the compiled set-up (rasterjit.kernels.setup)
must give its numbers bit for bit."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rasterjit import geometry
from rasterjit import pipeline as pl
from rasterjit.constants import GUARD_BAND, I_LIMIT, LIGHT_MARKER
from rasterjit.geometry import AXIS_COLORS, LIGHT_COLOR, RAY_COLOR
from rasterjit.scene import Scene


@dataclass
class Outlines:
    """Convex screen polygons as structure-of-arrays (see rasterjit.kernels.raster), their
    outlines only: what the shadow fill reads."""

    vx: np.ndarray          # (nv,) screen u of every vertex
    vy: np.ndarray          # (nv,) screen v
    start: np.ndarray       # (n + 1,) polygon f owns vertices start[f]:start[f+1]
    r0: np.ndarray          # (n,) first row it may cover
    r1: np.ndarray          # (n,) one past the last row

    def __len__(self) -> int:
        return len(self.r0)


@dataclass
class Polygons(Outlines):
    """Convex screen polygons with what the raster kernel needs to shade them."""

    plane: np.ndarray       # (n, 3) 1/z_v = A u + B v + C (normalised units)
    poly_id: np.ndarray     # (n,) value for Frame.ids: 0 ground, k cube
    vI: np.ndarray          # (nv,) diffuse factor cos(phi)/|r|^2 at each vertex (normalised)
    vIz: np.ndarray         # (nv,) the same divided by z_v, times pscale (perspective)
    pscale: np.ndarray      # (n,) z_v of the polygon's nearest vertex: keeps vIz in range
    viz: np.ndarray         # (nv,) 1/z_v at each vertex
    value: np.ndarray       # (n,) diffuse factor at the face's centre (flat shading)
    normal: np.ndarray      # (n, 3) outward world normal
    refl: np.ndarray        # (n, 3) reflectivity K
    anchor: np.ndarray      # (n, 3) a world point of the face's plane (its first corner)

    def subset(self, keep: np.ndarray) -> "Polygons":
        """The polygons where keep (n,) is True."""
        counts = np.diff(self.start)[keep]
        start = np.zeros(len(counts) + 1, dtype=np.int64)
        np.cumsum(counts, out=start[1:])
        vkeep = np.repeat(keep, np.diff(self.start))
        per_poly = {k: getattr(self, k)[keep] for k in
                    ("r0", "r1", "plane", "poly_id", "pscale", "value", "normal", "refl", "anchor")}
        per_vertex = {k: getattr(self, k)[vkeep] for k in ("vx", "vy", "vI", "vIz", "viz")}
        return Polygons(start=start, **per_poly, **per_vertex)


@dataclass
class Segments:
    x0: np.ndarray
    y0: np.ndarray
    x1: np.ndarray
    y1: np.ndarray
    colors: np.ndarray

    def __len__(self) -> int:
        return len(self.x0)


class Camera:
    """The product's camera with the NumPy set-up's transforms (T's block as a view of T)."""

    def __init__(self, cam: geometry.Camera):
        self.D, self.W, self.H, self.scale, self.eye = cam.D, cam.W, cam.H, cam.scale, cam.eye
        self.R = cam.T_world[:3, :3]
        self.t = cam.t

    def viewer(self, pw: np.ndarray) -> np.ndarray:
        """World (normalised) -> viewer coordinates (seed eq. 1-b)."""
        return pw @ self.R.T + self.t

    def screen(self, pv: np.ndarray) -> np.ndarray:
        """Viewer (z_v > 0) -> pixel coordinates (u, v): pipeline.to_screen(perspective(pv,
        D)) with the same roundings (x_p = (D x_v) / z_v, u = W/2 + s x_p, v = H/2 + (-s) y_p,
        negation being exact) in fewer array operations.  A point at z_v ~ 1e-310 overflows
        to +-inf (see build)."""
        pp = self.D * pv[..., :2] / pv[..., 2:3]
        return pp * np.array([self.scale, -self.scale]) + np.array([self.W / 2.0, self.H / 2.0])

    def depth_plane(self, n_world: np.ndarray, p_world: np.ndarray) -> np.ndarray:
        """(A, B, C) with 1/z_v = A u + B v + C on the plane through p with normal n (rows)."""
        n_v = n_world @ self.R.T
        d_v = np.sum(n_v * self.viewer(p_world), axis=-1)
        sD = self.scale * self.D
        sDd = sD * d_v
        plane = np.empty(d_v.shape + (3,))
        plane[..., 0] = n_v[..., 0] / sDd
        plane[..., 1] = -n_v[..., 1] / sDd
        plane[..., 2] = (n_v[..., 2] - n_v[..., 0] * self.W / (2 * sD) + n_v[..., 1] * self.H / (2 * sD)) / d_v
        return plane


def _meets_screen(lo, hi, W: int, H: int):
    """Whether screen bounds [lo, hi] ((u, v) pairs, or arrays of them) overlap the frame."""
    return (hi[0] > 0) & (lo[0] < W) & (hi[1] > 0) & (lo[1] < H)


class _PolygonBuilder:
    """Collects clipped, projected polygons in blocks and packs them for the kernels: with
    their attributes (:class:`Polygons`) or, when ``outline``, as :class:`Outlines` (no
    per-vertex attributes, depth planes or per-polygon arrays are computed)."""

    def __init__(self, cam: Camera, near: float, outline: bool = False):
        self.cam, self.near, self.outline = cam, near, outline
        self.blocks: list[tuple] = []

    def add_batch(self, pw: np.ndarray, normal: np.ndarray | None = None,
                  refl: np.ndarray | None = None, ids: np.ndarray | None = None,
                  vI: np.ndarray | None = None, value: np.ndarray | None = None) -> None:
        """Add m polygons of k vertices each: pw (m, k, 3); unless outline, normal and refl
        (m, 3), ids (m,), vI (m, k) or None, value (m,) or None.  Polygons crossing the near
        plane are clipped one by one; the rest are projected together."""
        m, k = pw.shape[:2]
        if m == 0:
            return
        if self.outline:
            va, rest = np.empty((m, k, 0)), ()
        else:
            va = (np.zeros((m, k)) if vI is None else vI)[:, :, None]
            rest = (normal, refl, pw[:, 0], ids, np.zeros(m) if value is None else value)
        pv = self.cam.viewer(pw)
        zmin = pv[:, :, 2].min(axis=1)
        for i in np.flatnonzero(zmin < self.near):
            cpv, cva = pl.clip_polygon_near(pv[i], va[i], self.near)
            if len(cpv) >= 3:
                self._keep(cpv[None], cva[None], [r[i:i + 1] for r in rest])
        ok = zmin >= self.near
        if ok.all():
            self._keep(pv, va, list(rest))
        elif ok.any():
            self._keep(pv[ok], va[ok], [r[ok] for r in rest])

    def _keep(self, pv: np.ndarray, va: np.ndarray, rest: list[np.ndarray]) -> None:
        """Project polygons (m, k, 3) that are in front of the near plane; keep those on
        screen, clipped to the guard band (see pipeline.clip_polygon_rect)."""
        uv = self.cam.screen(pv)
        W, H = self.cam.W, self.cam.H
        lo, hi = uv.min(axis=1), uv.max(axis=1)                                  # (m, 2)
        on = _meets_screen(lo.T, hi.T, W, H)
        if not on.any():
            return
        if not on.all():
            uv, va, lo, hi, pv = uv[on], va[on], lo[on], hi[on], pv[on]
            rest = [r[on] for r in rest]
        if self.outline:
            attrs = va
        else:
            # per vertex: I (screen-linear, bilinear), I/z and 1/z (screen-linear, perspective)
            vI = va[:, :, 0]
            viz = 1.0 / pv[:, :, 2]
            attrs = np.stack([vI, vI * viz, viz], axis=2)
        g = GUARD_BAND * max(W, H)
        box = (-g, -g, W + g, H + g)
        wide = (lo[:, 0] < box[0]) | (lo[:, 1] < box[1]) | (hi[:, 0] > box[2]) | (hi[:, 1] > box[3])
        for i in np.flatnonzero(wide):
            cuv, cat = pl.clip_polygon_rect(uv[i], attrs[i], box)
            # the clipped polygon's bounds can leave the screen that the unclipped ones met
            if len(cuv) >= 3 and _meets_screen(cuv.min(axis=0), cuv.max(axis=0), W, H):
                self._block(cuv[None], cat[None], [r[i:i + 1] for r in rest])
        if not wide.any():
            self._block(uv, attrs, rest)
        elif not wide.all():
            narrow = ~wide
            self._block(uv[narrow], attrs[narrow], [r[narrow] for r in rest])

    def _block(self, uv: np.ndarray, attrs: np.ndarray, rest: list[np.ndarray]) -> None:
        m, k = uv.shape[:2]
        self.blocks.append((uv.reshape(m * k, 2), np.full(m, k, dtype=np.int64),
                            uv[:, :, 1].min(axis=1), uv[:, :, 1].max(axis=1),
                            attrs.reshape(m * k, attrs.shape[2]), *rest))

    def __len__(self) -> int:
        return sum(len(b[1]) for b in self.blocks)

    def pack(self) -> Polygons | Outlines:
        cat = (lambda i, shape: np.concatenate([b[i] for b in self.blocks])  # noqa: E731
               if self.blocks else np.empty(shape))
        uv, counts = cat(0, (0, 2)), cat(1, (0,)).astype(np.int64)
        ylo, yhi = cat(2, (0,)), cat(3, (0,))
        n = len(counts)
        start = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(counts, out=start[1:])
        H = self.cam.H
        r0 = np.clip(np.ceil(ylo - 0.5), 0, H).astype(np.int64)
        r1 = np.clip(np.ceil(yhi - 0.5), 0, H).astype(np.int64)
        vx, vy = np.ascontiguousarray(uv[:, 0]), np.ascontiguousarray(uv[:, 1])
        if self.outline:
            return Outlines(vx=vx, vy=vy, start=start, r0=r0, r1=r1)
        attrs = cat(4, (0, 3))
        vI, vIz, viz = (np.ascontiguousarray(attrs[:, j]) for j in range(3))
        normal, refl, anchor = cat(5, (0, 3)), cat(6, (0, 3)), cat(7, (0, 3))
        ids, value = cat(8, (0,)).astype(np.int64), cat(9, (0,))
        pscale = 1.0 / np.maximum.reduceat(viz, start[:-1]) if n else np.empty(0)
        vIz = vIz * np.repeat(pscale, counts)
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            plane = self.cam.depth_plane(normal, anchor) if n else np.empty((0, 3))
        polys = Polygons(
            vx=vx, vy=vy, start=start, r0=r0, r1=r1, plane=np.ascontiguousarray(plane),
            poly_id=ids, vI=vI, vIz=vIz, pscale=pscale, viz=viz, value=value, normal=normal,
            refl=refl, anchor=anchor)
        # a face whose plane passes (all but) through the eye is edge-on: its depth plane is
        # not finite and its image a line that covers no pixel centre
        finite = np.all(np.isfinite(plane), axis=1)
        return polys if finite.all() else polys.subset(finite)


def _box_vertices(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return pl.box_vertices(lo, hi)


def _ray_casts(lo: np.ndarray, hi: np.ndarray, Ps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Light -> every top vertex, then vertex -> shadow point where one is cast (seed eqs. 5, 1)."""
    top = pl.box_vertices(lo, hi)[:, 4:].reshape(-1, 3)
    R, casts = pl.shadow_point(top, Ps, pl.shadow_lambda(top, Ps))
    return (np.concatenate([np.broadcast_to(Ps, top.shape), top[casts]]),
            np.concatenate([top, R[casts]]))


class _World:
    """geometry.World's parts with the shadow polygons from pipeline.ground_shadow_hulls."""

    def __init__(self, w: geometry.World):
        self.lo, self.hi, self.K, self.Ps, self.unit, self.ground = w.lo, w.hi, w.K, w.Ps, w.unit, w.ground
        self.ray_casts = _ray_casts(w.lo, w.hi, w.Ps) if w.Ps is not None else None

    @property
    def shadow_polygons(self) -> list[np.ndarray]:
        square = pl.ground_corners(self.ground)[:, :2] / self.unit
        pts, counts = pl.ground_shadow_hulls(self.lo, self.hi, self.Ps, square)
        groups = []
        for k in np.unique(counts[counts >= 3]).tolist():
            same = pts[counts == k, :k]
            groups.append(np.concatenate([same, np.zeros(same.shape[:2] + (1,))], axis=2))
        return groups


def _faces(scene: Scene, cam: Camera, near: float, w: World, shading: str) -> Polygons:
    """Visible cube faces (nearest cube first) and the ground, with the diffuse values the
    shading needs: at the corners (bilinear, perspective) or at the centre (flat)."""
    b = _PolygonBuilder(cam, near)
    Ps = w.Ps
    corners = Ps is not None and shading in ("bilinear", "perspective")
    centre = Ps is not None and shading == "flat"

    parts = []   # (pw (m, 4, 3), normal, refl, ids): the cubes' front faces, the ground
    if scene.cubes:
        lo, hi = w.lo, w.hi
        gap = np.maximum(np.maximum(lo - cam.eye, 0.0), cam.eye - hi)
        order = np.argsort(np.sum(gap * gap, axis=1), kind="stable")
        verts = _box_vertices(lo[order], hi[order])                             # (n, 8, 3)
        quads = verts[:, pl.FACE_CORNERS]                                        # (n, 6, 4, 3)
        front = np.einsum("nfd,fd->nf", cam.eye - quads[:, :, 0], pl.FACE_NORMALS) > 0.0
        ci, fi = np.nonzero(front)
        ids = order[ci] + 1
        parts.append((quads[ci, fi], pl.FACE_NORMALS[fi], w.K[ids], ids))
    g = scene.ground
    if g is not None and cam.eye[2] > 0:
        parts.append(((pl.ground_corners(g) / w.unit)[None], pl.GROUND_NORMAL[None],
                      w.K[:1], np.array([0])))
    if parts:   # one batch: the ground is a quad like the faces
        pw, n, K, ids = (np.concatenate(a) for a in zip(*parts)) if len(parts) > 1 else parts[0]
        m, k = pw.shape[:2]
        vI = value = None
        if corners:
            vI = np.minimum(pl.diffuse(pw.reshape(m * k, 3), np.repeat(n, k, axis=0), 1.0, Ps)[:, 0],
                            I_LIMIT).reshape(m, k)
        if centre:
            value = np.minimum(pl.diffuse(pw.mean(axis=1), n, 1.0, Ps)[:, 0], I_LIMIT)
        b.add_batch(pw, n, K, ids, vI, value)
    return b.pack()


def _shadows(scene: Scene, cam: Camera, near: float, w: World) -> Outlines | None:
    """Each cube's shadow polygon on the ground (pipeline.ground_shadow_polygon), projected:
    the outlines the shadow fill needs."""
    g, light = scene.ground, scene.light
    if g is None or light is None or not scene.cubes or cam.eye[2] <= 0 or light.position[2] <= 0:
        return None
    b = _PolygonBuilder(cam, near, outline=True)
    for pw in w.shadow_polygons:
        b.add_batch(pw)
    return b.pack() if len(b) else None


#: The light marker: a "+" and an "x" around the light's pixel, as (du0, dv0, du1, dv1).
_MARKER = np.array([[-1, 0, 1, 0], [0, -1, 0, 1], [-1, -1, 1, 1], [-1, 1, 1, -1]], dtype=np.float64)
#: Its segments' ends, in pixels from the light's pixel centre: the "+" LIGHT_MARKER long, the
#: "x" one less; starts at rows 0::2, ends at 1::2.
_MARKER_ENDS = _MARKER.reshape(-1, 2) * np.repeat([LIGHT_MARKER, LIGHT_MARKER - 1], 4)[:, None]
_MARKER_COLORS = np.tile(np.array(LIGHT_COLOR, dtype=np.uint8), (4, 1))


def _segments(scene: Scene, cam: Camera, near: float, w: World) -> Segments:
    """Axes (x red, y green, z blue), ray casts light -> top vertex -> shadow point (green)
    and the light marker, clipped to the near plane and projected."""
    A, B, cols = [], [], []
    if scene.axes is not None:
        A.append(np.zeros((3, 3)))
        B.append(np.eye(3) * scene.axes.length / w.unit)
        cols.append(AXIS_COLORS)
    Ps = w.Ps
    if scene.rays is not None and Ps is not None and scene.cubes:
        ra, rb = w.ray_casts
        A.append(ra)
        B.append(rb)
        cols.append(np.broadcast_to(np.array(RAY_COLOR, dtype=np.uint8), (len(ra), 3)))
    if A:
        a, b = cam.viewer(np.concatenate(A)), cam.viewer(np.concatenate(B))
        colors = np.concatenate(cols).astype(np.uint8)
        keep = (a[:, 2] >= near) & (b[:, 2] >= near)
        if not keep.all():
            for i in np.flatnonzero(~keep):  # crossing the near plane (or wholly behind it)
                clipped = pl.clip_segment_near(a[i], b[i], near)
                if clipped is not None:
                    a[i], b[i] = clipped
                    keep[i] = True
            a, b, colors = a[keep], b[keep], colors[keep]
        uv0, uv1 = cam.screen(a), cam.screen(b)
    else:
        uv0 = uv1 = np.empty((0, 2))
        colors = np.empty((0, 3), dtype=np.uint8)
    pv_light = None if Ps is None else cam.viewer(Ps[None])
    if pv_light is not None and pv_light[0, 2] > near:
        centre = np.floor(cam.screen(pv_light)[0]) + 0.5  # a pixel centre: exact diagonals
        ends = centre + _MARKER_ENDS
        uv0 = np.concatenate([uv0, ends[0::2]])
        uv1 = np.concatenate([uv1, ends[1::2]])
        colors = np.concatenate([colors, _MARKER_COLORS])
    c = np.ascontiguousarray
    return Segments(c(uv0[:, 0]), c(uv0[:, 1]), c(uv1[:, 0]), c(uv1[:, 1]), c(colors))


def reference(scene: Scene, shading: str = "bilinear", size=None, scale=None):
    """(faces, shadows, segments) of the NumPy set-up for the product's camera."""
    cam, w, near = geometry.setup_camera(scene, size, scale)
    c, rw = Camera(cam), _World(w)
    with np.errstate(over="ignore"):
        return (_faces(scene, c, near, rw, shading), _shadows(scene, c, near, rw),
                _segments(scene, c, near, rw))
