"""Set-up: a scene's primitives in screen space, as the arrays the kernels take.

This is the host half of the renderer (plain NumPy, float64), in the spirit of llvmpipe's
set-up stage: for every surface it culls back faces and faces off the screen, clips against
the near plane, projects (seed Steps 1-2), maps to pixels and computes the depth plane; it
builds the shadow polygons on the ground (seed eqs. 1-5) and the line segments (axes, ray
casts, the light marker).  Everything is in world units divided by a power of two
(:func:`rasterjit.pipeline.length_unit`), so the arrays are finite and of moderate size
whatever the scene's scale.  Only the parts a scene has are built.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from . import pipeline as pl
from .kernels import shadowgrid
from .kernels.raster import I_LIMIT
from .scene import Cube, Ground, Light, Scene

AXIS_COLORS = np.array([[255, 0, 0], [0, 255, 0], [0, 0, 255]], dtype=np.uint8)
RAY_COLOR = (0, 255, 0)
LIGHT_COLOR = (255, 255, 0)
#: Half-size of the light marker (a "+" and an "x"), in pixels.
LIGHT_MARKER = 3.0
#: Polygons are clipped to the screen grown by this many screen sizes on every side, so
#: the coordinates a kernel sees stay small enough for float32 (the near plane lets them
#: reach 1e12 and more).
GUARD_BAND = 1.0
#: Fraction of the screen half-size that the fitted scene fills.
FIT_MARGIN = 0.9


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
    """Screen-space line segments with their colours."""

    x0: np.ndarray
    y0: np.ndarray
    x1: np.ndarray
    y1: np.ndarray
    colors: np.ndarray  # (n, 3) uint8

    def __len__(self) -> int:
        return len(self.x0)


@dataclass
class FrameGeometry:
    """Everything the kernels need for one frame."""

    width: int
    height: int
    scale: float        # pixels per projection-plane unit
    unit: float         # world length unit of the arrays (a power of two)
    near: float         # near plane, normalised units
    T: np.ndarray       # world-to-viewer matrix in world units
    faces: Polygons
    shadows: Outlines | None  # the cubes' shadow polygons on the ground (when asked for)
    lines: Segments
    eye: np.ndarray     # normalised
    light: np.ndarray | None  # normalised
    box_lo: np.ndarray  # (n_cubes, 3) cube minimum corners, normalised
    box_hi: np.ndarray  # (n_cubes, 3) cube maximum corners, normalised
    refl: np.ndarray    # (n_cubes + 1, 3) reflectivity K by Frame id (0 the ground)
    ray0: np.ndarray    # world direction of the ray through (u, v): ray0 + ray_u u + ray_v v
    ray_u: np.ndarray
    ray_v: np.ndarray


class Camera:
    """The seed's camera in normalised units: T, projection and the screen mapping."""

    def __init__(self, scene: Scene, unit: float):
        self.D = scene.camera.focal
        self.W = scene.screen.width
        self.H = scene.screen.height
        self.eye = np.asarray(scene.camera.eye) / unit
        T = pl.world_to_viewer(scene.camera.eye)
        self.T_world = T
        self.R = T[:3, :3]
        self.t = T[:3, 3] / unit
        self.scale = float("nan")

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

    def pixel_rays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World direction of the ray through pixel point (u, v), as ray0 + ray_u u + ray_v v,
        scaled so that the point at viewer depth z is E + z (ray0 + ray_u u + ray_v v)."""
        sD = self.scale * self.D
        ray_u = self.R[0] / sD
        ray_v = -self.R[1] / sD
        ray0 = -self.W / (2 * sD) * self.R[0] + self.H / (2 * sD) * self.R[1] + self.R[2]
        return ray0, ray_u, ray_v


def near_plane(scene: Scene, cam: Camera, w: World) -> float:
    """A first near plane (normalised units): half the distance from the camera to the
    nearest surface, kept within [1e-12, 1e-3] rho so the projected coordinates stay finite
    (frustum_near narrows it once the screen scale is known)."""
    rho = math.hypot(*cam.eye)
    d = []
    if scene.cubes:
        gap = np.maximum(np.maximum(w.lo - cam.eye, 0.0), cam.eye - w.hi)
        d.append(float(pl.safe_norm(gap, axis=1).min()))
    if scene.ground is not None and cam.eye[2] > 0:
        d.append(float(cam.eye[2]))
    d_min = min(d) if d else rho
    return min(max(0.5 * d_min, 1e-12 * rho), 1e-3 * rho)


def frustum_near(near: float, cam: Camera) -> float:
    """The near plane narrowed so that no surface point that can show on the screen is cut
    off: a point seen at pixel offset (x_p, y_p) from the centre has depth z_v >= distance /
    sqrt(1 + (x_p/D)^2 + (y_p/D)^2), and the screen's corners bound x_p and y_p."""
    a = cam.W / (2.0 * cam.scale * cam.D)
    b = cam.H / (2.0 * cam.scale * cam.D)
    return max(near / math.hypot(1.0, a, b), 1e-12 * math.hypot(*cam.eye))


def fit_scale(points_v: np.ndarray, cam: Camera, near: float) -> float:
    """Pixels per projection-plane unit so that the points in front of the camera fit the
    screen (centred on the origin's projection) with a margin; 1 when nothing projects."""
    pv = points_v[points_v[:, 2] > near]
    if len(pv) == 0:
        return 1.0
    with np.errstate(over="ignore"):   # a point at z_v ~ 1e-300 projects to inf: no fit
        pp = np.abs(pl.perspective(pv, cam.D))
    ext_x, ext_y = float(pp[:, 0].max()), float(pp[:, 1].max())
    cand = []
    if ext_x > 0:
        cand.append(_fit_half(cam.W) / ext_x)
    if ext_y > 0:
        cand.append(_fit_half(cam.H) / ext_y)
    if not cand:
        return 1.0
    s = min(cand)
    return s if math.isfinite(s) and s > 0 else 1.0


def _fit_half(n: int) -> float:
    """Pixels from the screen centre to where the fitted scene's extreme point lands: about
    FIT_MARGIN of the half-size, on a pixel centre rather than a pixel boundary, so the
    extreme point (often a line's end) is not at a rounding tie."""
    margin = math.floor((1.0 - FIT_MARGIN) * n / 2.0) + 0.5
    half = n / 2.0 - margin
    return half if half > 0 else FIT_MARGIN * n / 2.0


def _fit_points(scene: Scene, w: World) -> np.ndarray:
    """The world points (normalised) the automatic scale keeps on the screen: cube vertices,
    axis ends, the light and its rays' shadow points; the ground only in an empty scene."""
    pts = [np.zeros((1, 3))]
    unit = w.unit
    if scene.cubes:
        pts.append(_box_vertices(w.lo, w.hi).reshape(-1, 3))
    if scene.axes is not None:
        pts.append(np.eye(3) * scene.axes.length / unit)
    if scene.light is not None:
        pts.append(w.Ps[None])
        if scene.rays is not None and scene.cubes:
            _, R, casts = w.top_shadow_points
            pts.append(R[casts])
    if len(pts) == 1 and scene.ground is not None:
        pts.append(pl.ground_corners(scene.ground) / unit)
    return np.concatenate(pts)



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


#: Unit-cube corner offsets in the order of pipeline.cube_vertices.
_BITS = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                  [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], dtype=np.float64)


def _box_vertices(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The 8 vertices (n, 8, 3) of n boxes, in the order of pipeline.cube_vertices."""
    return lo[:, None, :] + _BITS[None] * (hi - lo)[:, None, :]


class World:
    """The camera-independent part of a scene's set-up, in normalised units: the cubes as
    arrays, their top vertices' shadow points (eq. 1, 5) and their shadow polygons on the
    ground (pipeline.ground_shadow_hulls).  Each part is computed when first needed; the
    arrays are read-only, as :func:`world` shares them between frames."""

    def __init__(self, cubes: tuple[Cube, ...], light: Light | None, ground: Ground | None,
                 unit: float):
        self.ground, self.unit = ground, unit
        n = len(cubes)
        self.lo = _frozen(np.array([c.corner for c in cubes], dtype=np.float64).reshape(n, 3) / unit)
        self.hi = _frozen(np.array([c.far_corner for c in cubes], dtype=np.float64).reshape(n, 3) / unit)
        # reflectivity by Frame id: 0 the ground (black without one), k the k-th cube
        K = np.zeros((n + 1, 3))
        if ground is not None:
            K[0] = ground.reflectivity
        K[1:] = np.array([c.reflectivity for c in cubes], dtype=np.float64).reshape(n, 3)
        self.K = _frozen(K)
        self.Ps = None if light is None else _frozen(np.asarray(light.position) / unit)

    @functools.cached_property
    def top_shadow_points(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every cube's four top vertices (4n, 3), their shadow points on the ground and which
        of them cast one (the ray casts that `rays` draws); needs a light."""
        top = _box_vertices(self.lo, self.hi)[:, 4:].reshape(-1, 3)
        R, casts = pl.shadow_point(top, self.Ps, pl.shadow_lambda(top, self.Ps))
        return _frozen(top), _frozen(R), _frozen(casts)

    @functools.cached_property
    def ray_casts(self) -> tuple[np.ndarray, np.ndarray]:
        """The ray casts `rays` draws, as world segments (from (n, 3), to (n, 3)): light ->
        every top vertex, then vertex -> its shadow point for the vertices that cast one;
        needs a light."""
        top, R, casts = self.top_shadow_points
        a = np.concatenate([np.broadcast_to(self.Ps, top.shape), top[casts]])
        b = np.concatenate([top, R[casts]])
        return _frozen(a), _frozen(b)

    @functools.cached_property
    def shadow_polygons(self) -> list[np.ndarray]:
        """Each cube's shadow polygon on the ground square (pipeline.ground_shadow_hulls), as
        world polygons (m, k, 3) grouped by vertex count k; needs a light and a ground."""
        square = pl.ground_corners(self.ground)[:, :2] / self.unit
        pts, counts = pl.ground_shadow_hulls(self.lo, self.hi, self.Ps, square)
        groups = []
        for k in np.unique(counts[counts >= 3]).tolist():
            same = pts[counts == k, :k]                                         # (m, k, 2)
            pw = np.concatenate([same, np.zeros(same.shape[:2] + (1,))], axis=2)
            groups.append(_frozen(pw))
        return groups

    @functools.cached_property
    def shadow_grid(self) -> tuple:
        """The cubes' uniform grid and ground shadow map for shadow rays
        (kernels.shadowgrid.build), built once a scene."""
        lit, grounded = self.Ps is not None, self.ground is not None
        square = (pl.ground_corners(self.ground)[:, :2] / self.unit if grounded else np.zeros((1, 2)))
        box = np.array([*square.min(axis=0), *square.max(axis=0)])
        grid = shadowgrid.build(self.lo, self.hi, self.Ps if lit else np.zeros(3), lit, box, grounded)
        return tuple(_frozen(a) for a in grid)


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


#: The last few scenes' worlds (a scene's parts are frozen, hashable dataclasses).
_world = functools.lru_cache(maxsize=8)(World)


def world(scene: Scene, unit: float) -> World:
    """The :class:`World` of `scene`, shared by every frame of scenes with the same cubes,
    light and ground (an orbiting camera, a re-rendered frame): the shadow polygons on
    the ground are not recomputed while only the camera or the screen changes."""
    return _world(scene.cubes, scene.light, scene.ground, unit)


def shadow_grid(scene: Scene, unit: float, needed: bool) -> tuple:
    """kernels.rasterize's ``grid``: the scene's :attr:`World.shadow_grid` when shadow rays
    are cast (`needed`), else the empty grid (nothing is built)."""
    return world(scene, unit).shadow_grid if needed else _NO_GRID


_NO_GRID = shadowgrid.empty()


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


def setup_camera(scene: Scene, size: tuple[int, int] | None = None,
                 scale: float | None = None) -> tuple[Camera, World, float]:
    """The camera of `scene` with its screen scale (given, or fitted), the scene's
    :class:`World` (its ``unit`` the length unit) and the near plane (normalised units);
    size and scale override the scene's screen."""
    unit = pl.length_unit(scene)
    w = world(scene, unit)
    cam = Camera(scene, unit)
    if size is not None:
        cam.W, cam.H = size
    near = near_plane(scene, cam, w)
    if scale is not None:
        cam.scale = scale
    elif scene.screen.scale is not None:
        cam.scale = scene.screen.scale
    else:
        cam.scale = fit_scale(cam.viewer(_fit_points(scene, w)), cam, near)
    return cam, w, frustum_near(near, cam)


def build(scene: Scene, shading: str = "bilinear", size: tuple[int, int] | None = None,
          scale: float | None = None, with_lines: bool = True,
          with_shadows: bool = True) -> FrameGeometry:
    """All screen-space primitives of `scene`, with the diffuse values `shading` needs
    (see _faces); size and scale override the screen (supersampling renders the same view
    on a finer grid); with_lines and with_shadows (the shadow polygons on the ground) say
    whether those are needed."""
    cam, w, near = setup_camera(scene, size, scale)
    ray0, ray_u, ray_v = cam.pixel_rays()
    empty = Segments(*(np.empty(0),) * 4, np.empty((0, 3), np.uint8))
    # a point at z_v ~ 1e-310 in front of the camera (an eye a subnormal distance from the
    # origin, where the axes start, or beside the light) projects to +-inf: segments with
    # such an end are skipped by the line kernels (scene validation keeps every surface far
    # enough from the eye that no polygon vertex gets there)
    with np.errstate(over="ignore"):
        faces = _faces(scene, cam, near, w, shading)
        shadows = _shadows(scene, cam, near, w) if with_shadows else None
        lines = _segments(scene, cam, near, w) if with_lines else empty
    return FrameGeometry(
        width=cam.W, height=cam.H, scale=cam.scale, unit=w.unit, near=near, T=cam.T_world,
        faces=faces, shadows=shadows, lines=lines,
        eye=cam.eye, light=None if w.Ps is None else w.Ps.copy(),
        # the frame's own copies: the kernels take writable arrays
        box_lo=w.lo.copy(), box_hi=w.hi.copy(), refl=w.K.copy(),
        ray0=ray0, ray_u=ray_u, ray_v=ray_v)
