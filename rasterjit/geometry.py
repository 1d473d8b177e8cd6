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

import math
from dataclasses import dataclass

import numpy as np

from . import pipeline as pl
from .scene import Scene

AXIS_COLORS = np.array([[255, 0, 0], [0, 255, 0], [0, 0, 255]], dtype=np.uint8)
RAY_COLOR = (0, 255, 0)
LIGHT_COLOR = (255, 255, 0)
#: Half-size of the light marker (a "+" and an "x"), in pixels.
LIGHT_MARKER = 3.0
#: Fraction of the screen half-size that the fitted scene fills.
FIT_MARGIN = 0.9


@dataclass
class Polygons:
    """Convex screen polygons as structure-of-arrays (see rasterjit.kernels.raster)."""

    vx: np.ndarray          # (nv,) screen u of every vertex
    vy: np.ndarray          # (nv,) screen v
    start: np.ndarray       # (n + 1,) polygon f owns vertices start[f]:start[f+1]
    r0: np.ndarray          # (n,) first row it may cover
    r1: np.ndarray          # (n,) one past the last row
    plane: np.ndarray       # (n, 3) 1/z_v = A u + B v + C (normalised units)
    poly_id: np.ndarray     # (n,) value for Frame.ids: 0 ground, k cube
    vI: np.ndarray          # (nv, 3) diffuse value at each vertex (normalised units)
    viz: np.ndarray         # (nv,) 1/z_v at each vertex
    value: np.ndarray       # (n, 3) diffuse value at the face's centre (flat shading)
    normal: np.ndarray      # (n, 3) outward world normal
    refl: np.ndarray        # (n, 3) reflectivity K

    def __len__(self) -> int:
        return len(self.poly_id)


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
    shadows: Polygons | None
    lines: Segments
    eye: np.ndarray     # normalised
    light: np.ndarray | None  # normalised
    box_lo: np.ndarray  # (n_cubes, 3) cube minimum corners, normalised
    box_hi: np.ndarray  # (n_cubes, 3) cube maximum corners, normalised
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
        """Viewer (z_v > 0) -> pixel coordinates (u, v)."""
        return pl.to_screen(pl.perspective(pv, self.D), self.W, self.H, self.scale)

    def depth_plane(self, n_world: np.ndarray, p_world: np.ndarray) -> np.ndarray:
        """(A, B, C) with 1/z_v = A u + B v + C on the plane through p with normal n (rows)."""
        n_v = n_world @ self.R.T
        d_v = np.sum(n_v * self.viewer(p_world), axis=-1)
        sD = self.scale * self.D
        A = n_v[..., 0] / (sD * d_v)
        B = -n_v[..., 1] / (sD * d_v)
        C = (n_v[..., 2] - n_v[..., 0] * self.W / (2 * sD) + n_v[..., 1] * self.H / (2 * sD)) / d_v
        return np.stack([A, B, C], axis=-1)

    def pixel_rays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World direction of the ray through pixel point (u, v), as ray0 + ray_u u + ray_v v,
        scaled so that the point at viewer depth z is E + z (ray0 + ray_u u + ray_v v)."""
        sD = self.scale * self.D
        ray_u = self.R[0] / sD
        ray_v = -self.R[1] / sD
        ray0 = -self.W / (2 * sD) * self.R[0] + self.H / (2 * sD) * self.R[1] + self.R[2]
        return ray0, ray_u, ray_v


def near_plane(scene: Scene, cam: Camera, unit: float) -> float:
    """The near plane (normalised units): half the distance from the camera to the nearest
    surface, kept within [1e-12, 1e-3] rho so the projected coordinates stay finite."""
    rho = float(np.linalg.norm(cam.eye))
    d = [pl.box_distance(*pl.cube_box(c, unit), cam.eye) for c in scene.cubes]
    if scene.ground is not None and cam.eye[2] > 0:
        d.append(float(cam.eye[2]))
    d_min = min(d) if d else rho
    return min(max(0.5 * d_min, 1e-12 * rho), 1e-3 * rho)


def fit_scale(points_v: np.ndarray, cam: Camera, near: float) -> float:
    """Pixels per projection-plane unit so that the points in front of the camera fit the
    screen (centred on the origin's projection) with a margin; 1 when nothing projects."""
    pv = points_v[points_v[:, 2] > near]
    if len(pv) == 0:
        return 1.0
    pp = np.abs(pl.perspective(pv, cam.D))
    ext_x, ext_y = float(pp[:, 0].max()), float(pp[:, 1].max())
    cand = []
    if ext_x > 0:
        cand.append(cam.W / 2 / ext_x)
    if ext_y > 0:
        cand.append(cam.H / 2 / ext_y)
    if not cand:
        return 1.0
    s = FIT_MARGIN * min(cand)
    return s if math.isfinite(s) and s > 0 else 1.0


def _fit_points(scene: Scene, unit: float) -> np.ndarray:
    """The world points (normalised) the automatic scale keeps on the screen: cube vertices,
    axis ends, the light and its rays' shadow points; the ground only in an empty scene."""
    pts = [np.zeros((1, 3))]
    for c in scene.cubes:
        pts.append(pl.cube_vertices(*pl.cube_box(c, unit)))
    if scene.axes is not None:
        pts.append(np.eye(3) * scene.axes.length / unit)
    if scene.light is not None:
        Ps = np.asarray(scene.light.position) / unit
        pts.append(Ps[None])
        if scene.rays is not None:
            for c in scene.cubes:
                top = pl.cube_vertices(*pl.cube_box(c, unit))[4:]
                R, casts = pl.shadow_point(top, Ps, pl.shadow_lambda(top, Ps))
                pts.append(R[casts])
    if len(pts) == 1 and scene.ground is not None:
        pts.append(pl.ground_corners(scene.ground) / unit)
    return np.concatenate(pts)


def _row_range(vy_list: list[np.ndarray], height: int) -> tuple[np.ndarray, np.ndarray]:
    lo = np.array([v.min() for v in vy_list]) if vy_list else np.empty(0)
    hi = np.array([v.max() for v in vy_list]) if vy_list else np.empty(0)
    r0 = np.clip(np.ceil(lo - 0.5), 0, height).astype(np.int64)
    r1 = np.clip(np.ceil(hi - 0.5), 0, height).astype(np.int64)
    return r0, r1


def _on_screen(uv: np.ndarray, W: int, H: int) -> bool:
    return bool(uv[:, 0].max() > 0 and uv[:, 0].min() < W and uv[:, 1].max() > 0 and uv[:, 1].min() < H)


class _PolygonBuilder:
    """Collects clipped, projected polygons and packs them for the kernels."""

    def __init__(self, cam: Camera, near: float):
        self.cam, self.near = cam, near
        self.uv: list[np.ndarray] = []
        self.vI: list[np.ndarray] = []
        self.normal: list[np.ndarray] = []
        self.refl: list[np.ndarray] = []
        self.anchor: list[np.ndarray] = []
        self.ids: list[int] = []
        self.viz: list[np.ndarray] = []
        self.value: list[np.ndarray] = []

    def add(self, pw: np.ndarray, normal, refl, poly_id: int, vI: np.ndarray | None = None,
            value=None) -> None:
        """Add the world polygon pw (n, 3) (already known to face the camera), with optional
        diffuse values at its vertices (vI) or one for the whole face (value)."""
        pv = self.cam.viewer(pw)
        attrs = vI if vI is not None else np.zeros((len(pw), 3))
        if pv[:, 2].min() < self.near:
            pv, attrs = pl.clip_polygon_near(pv, attrs, self.near)
            if len(pv) < 3:
                return
        uv = self.cam.screen(pv)
        if not _on_screen(uv, self.cam.W, self.cam.H):
            return
        self.uv.append(uv)
        self.vI.append(attrs)
        self.normal.append(np.asarray(normal, dtype=np.float64))
        self.refl.append(np.asarray(refl, dtype=np.float64))
        self.anchor.append(pw[0])
        self.ids.append(poly_id)
        self.viz.append(1.0 / pv[:, 2])
        self.value.append(np.zeros(3) if value is None else np.asarray(value, dtype=np.float64))

    def pack(self) -> Polygons:
        n = len(self.ids)
        counts = np.array([len(u) for u in self.uv], dtype=np.int64)
        start = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(counts, out=start[1:])
        uv = np.concatenate(self.uv) if n else np.empty((0, 2))
        r0, r1 = _row_range([u[:, 1] for u in self.uv], self.cam.H)
        normal = np.array(self.normal).reshape(n, 3)
        plane = (self.cam.depth_plane(normal, np.array(self.anchor).reshape(n, 3))
                 if n else np.empty((0, 3)))
        return Polygons(
            vx=np.ascontiguousarray(uv[:, 0]), vy=np.ascontiguousarray(uv[:, 1]), start=start,
            r0=r0, r1=r1, plane=np.ascontiguousarray(plane),
            poly_id=np.array(self.ids, dtype=np.int64),
            vI=np.concatenate(self.vI) if n else np.empty((0, 3)),
            viz=np.concatenate(self.viz) if n else np.empty(0),
            value=np.array(self.value).reshape(n, 3),
            normal=normal, refl=np.array(self.refl).reshape(n, 3))


def _faces(scene: Scene, cam: Camera, near: float, unit: float, shading: str) -> Polygons:
    """Visible cube faces (nearest cube first) and the ground, with the diffuse values the
    shading needs: at the corners (bilinear, perspective) or at the centre (flat)."""
    b = _PolygonBuilder(cam, near)
    Ps = None if scene.light is None else np.asarray(scene.light.position) / unit
    corners = Ps is not None and shading in ("bilinear", "perspective")
    centre = Ps is not None and shading == "flat"

    def values(pw, n, K):
        vI = pl.diffuse(pw, n, K, Ps) if corners else None
        value = pl.diffuse(pw.mean(axis=0)[None], n, K, Ps)[0] if centre else None
        return vI, value

    boxes = [pl.cube_box(c, unit) for c in scene.cubes]
    order = np.argsort([pl.box_distance(lo, hi, cam.eye) for lo, hi in boxes], kind="stable")
    for k in order:
        lo, hi = boxes[k]
        verts = pl.cube_vertices(lo, hi)
        K = scene.cubes[k].reflectivity
        for f in range(6):
            pw = verts[pl.FACE_CORNERS[f]]
            n = pl.FACE_NORMALS[f]
            if float(n @ (cam.eye - pw[0])) <= 0.0:
                continue  # back face
            b.add(pw, n, K, int(k) + 1, *values(pw, n, K))
    g = scene.ground
    if g is not None and cam.eye[2] > 0:
        pw = pl.ground_corners(g) / unit
        b.add(pw, pl.GROUND_NORMAL, g.reflectivity, 0, *values(pw, pl.GROUND_NORMAL, g.reflectivity))
    return b.pack()


def _shadows(scene: Scene, cam: Camera, near: float, unit: float) -> Polygons | None:
    """Each cube's shadow polygon on the ground (pipeline.ground_shadow_polygon), projected."""
    g, light = scene.ground, scene.light
    if g is None or light is None or not scene.cubes or cam.eye[2] <= 0 or light.position[2] <= 0:
        return None
    Ps = np.asarray(light.position) / unit
    square = pl.ground_corners(g)[:, :2] / unit
    b = _PolygonBuilder(cam, near)
    for c in scene.cubes:
        poly = pl.ground_shadow_polygon(*pl.cube_box(c, unit), Ps, square)
        if len(poly) >= 3:
            pw = np.column_stack([poly, np.zeros(len(poly))])
            b.add(pw, pl.GROUND_NORMAL, g.reflectivity, 0)
    return b.pack() if len(b.ids) else None


def _segments(scene: Scene, cam: Camera, near: float, unit: float) -> Segments:
    """Axes (x red, y green, z blue), ray casts light -> top vertex -> shadow point (green)
    and the light marker, clipped to the near plane and projected."""
    seg_w: list[tuple[np.ndarray, np.ndarray, tuple[int, int, int]]] = []
    if scene.axes is not None:
        L = scene.axes.length / unit
        for i in range(3):
            seg_w.append((np.zeros(3), np.eye(3)[i] * L, tuple(AXIS_COLORS[i])))
    Ps = None if scene.light is None else np.asarray(scene.light.position) / unit
    if scene.rays is not None and Ps is not None:
        for c in scene.cubes:
            top = pl.cube_vertices(*pl.cube_box(c, unit))[4:]
            R, casts = pl.shadow_point(top, Ps, pl.shadow_lambda(top, Ps))
            for i in range(4):
                seg_w.append((Ps, top[i], RAY_COLOR))
                if casts[i]:
                    seg_w.append((top[i], R[i], RAY_COLOR))
    xs0, ys0, xs1, ys1, cols = [], [], [], [], []
    for a, b_, col in seg_w:
        clipped = pl.clip_segment_near(cam.viewer(a), cam.viewer(b_), near)
        if clipped is None:
            continue
        uv = cam.screen(np.array(clipped))
        xs0.append(uv[0, 0]); ys0.append(uv[0, 1]); xs1.append(uv[1, 0]); ys1.append(uv[1, 1])
        cols.append(col)
    if Ps is not None:
        pv = cam.viewer(Ps)
        if pv[2] > near:
            u, v = cam.screen(pv[None])[0]
            m = LIGHT_MARKER
            for du0, dv0, du1, dv1 in ((-m, 0, m, 0), (0, -m, 0, m), (-m + 1, -m + 1, m - 1, m - 1),
                                       (-m + 1, m - 1, m - 1, -m + 1)):
                xs0.append(u + du0); ys0.append(v + dv0); xs1.append(u + du1); ys1.append(v + dv1)
                cols.append(LIGHT_COLOR)
    f = lambda a: np.array(a, dtype=np.float64)  # noqa: E731
    return Segments(f(xs0), f(ys0), f(xs1), f(ys1), np.array(cols, dtype=np.uint8).reshape(-1, 3))


def setup_camera(scene: Scene, size: tuple[int, int] | None = None,
                 scale: float | None = None) -> tuple[Camera, float, float]:
    """The camera of `scene` with its screen scale (given, or fitted), the length unit and
    the near plane (normalised units); size and scale override the scene's screen."""
    unit = pl.length_unit(scene)
    cam = Camera(scene, unit)
    if size is not None:
        cam.W, cam.H = size
    near = near_plane(scene, cam, unit)
    if scale is not None:
        cam.scale = scale
    elif scene.screen.scale is not None:
        cam.scale = scene.screen.scale
    else:
        cam.scale = fit_scale(cam.viewer(_fit_points(scene, unit)), cam, near)
    return cam, unit, near


def build(scene: Scene, shading: str = "bilinear", size: tuple[int, int] | None = None,
          scale: float | None = None, with_lines: bool = True) -> FrameGeometry:
    """All screen-space primitives of `scene`, with the diffuse values `shading` needs
    (see _faces); size and scale override the screen (supersampling renders the same view
    on a finer grid)."""
    cam, unit, near = setup_camera(scene, size, scale)
    ray0, ray_u, ray_v = cam.pixel_rays()
    boxes = [pl.cube_box(c, unit) for c in scene.cubes]
    empty = Segments(*(np.empty(0),) * 4, np.empty((0, 3), np.uint8))
    return FrameGeometry(
        width=cam.W, height=cam.H, scale=cam.scale, unit=unit, near=near, T=cam.T_world,
        faces=_faces(scene, cam, near, unit, shading),
        shadows=_shadows(scene, cam, near, unit),
        lines=_segments(scene, cam, near, unit) if with_lines else empty,
        eye=cam.eye, light=None if scene.light is None else np.asarray(scene.light.position) / unit,
        box_lo=np.array([b[0] for b in boxes]).reshape(-1, 3),
        box_hi=np.array([b[1] for b in boxes]).reshape(-1, 3),
        ray0=ray0, ray_u=ray_u, ray_v=ray_v)
