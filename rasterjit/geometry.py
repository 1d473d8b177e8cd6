"""Set-up: a scene's frame plan, the typed records the kernels take.

The host half of the renderer in the spirit of llvmpipe's set-up stage: it validates, makes
the camera (T, seed Step 1; the screen scale; the near plane) and chooses the stages a
frame needs; the per-primitive work (transforming by T, culling, clipping, projecting,
packing; rasterjit.kernels.setup) is compiled.  The camera-independent part of a scene (its
boxes, shadow points and shadow polygons on the ground) is shared between frames
(:func:`world`).  Everything is in world units divided by a power of two
(:func:`rasterjit.pipeline.length_unit`), so the arrays are finite and of moderate size
whatever the scene's scale, and the records come in the kernels' precision.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from . import buffers
from . import pipeline as pl
from .constants import (BILINEAR, EXACT, FLAT, IDS, LIGHT_MARKER, NO_SHADOWS, PERSPECTIVE,
                        SHADOW_POLYGONS, SHADOW_RAYS)
from .kernels import setup as ks
from .kernels import shadowgrid
from .scene import Cube, Ground, Light, Scene, SceneError

AXIS_COLORS = np.array([[255, 0, 0], [0, 255, 0], [0, 0, 255]], dtype=np.uint8)
RAY_COLOR = (0, 255, 0)
LIGHT_COLOR = (255, 255, 0)
#: Fraction of the screen half-size that the fitted scene fills.
FIT_MARGIN = 0.9
#: Largest depth-plane coefficient handed to a float32 kernel.
FLOAT32_LIMIT = 1e36
#: The raster kernel's shading mode for each render() shading.
MODES = {"flat": FLAT, "bilinear": BILINEAR, "perspective": PERSPECTIVE, "exact": EXACT}


class Polygons(NamedTuple):
    """Convex screen polygons as the raster kernel reads them (rasterjit.kernels.raster)."""

    vx: np.ndarray          # (nv,) screen u of every vertex
    vy: np.ndarray          # (nv,) screen v
    start: np.ndarray       # (n + 1,) polygon f owns vertices start[f]:start[f+1]
    r0: np.ndarray          # (n,) first row it may cover
    r1: np.ndarray          # (n,) one past the last row
    plane: np.ndarray       # (n, 3) 1/z_v = A u + B v + C (normalised units)
    poly_id: np.ndarray     # (n,) value for Frame.ids: 0 ground, k cube


class Outlines(NamedTuple):
    """Convex screen polygons, their outlines only: the shadow polygons the fill reads."""

    vx: np.ndarray
    vy: np.ndarray
    start: np.ndarray
    r0: np.ndarray
    r1: np.ndarray


class Shading(NamedTuple):
    """What the shading modes read (kernels.raster.shade_row); the arrays a frame's mode does
    not read are None, so that Numba prunes the other modes' code from the build."""

    vI: np.ndarray | None       # (nv,) bilinear: cos(phi)/|r|^2 at each vertex; perspective: / z_v, x pscale
    pscale: np.ndarray | None   # (n,) perspective: z_v of the polygon's nearest vertex
    value: np.ndarray | None    # (n,) flat: the factor at the face's centre
    n_dot_r: np.ndarray | None  # (n,) exact: n . (P_s - corner), the same on the whole plane
    eye: np.ndarray         # (3,) E, normalised
    light: np.ndarray       # (3,) P_s, normalised (0 without a light)
    ray0: np.ndarray        # (3,) the point at viewer depth z under pixel point (u, v) is
    ray_u: np.ndarray       # (3,)   E + z (ray0 + ray_u u + ray_v v)
    ray_v: np.ndarray       # (3,)


class Boxes(NamedTuple):
    """The cubes, for the shadow rays."""

    lo: np.ndarray          # (n_cubes, 3) minimum corners, normalised
    hi: np.ndarray          # (n_cubes, 3) maximum corners
    eps: np.ndarray         # (1,) the ray's parameter range is (eps, 1 - eps)


class Grid(NamedTuple):
    """The cubes' uniform grid and ground shadow map for the shadow rays
    (kernels.shadowgrid.build); read-only."""

    geo: np.ndarray         # float64 grid geometry (origin, cell size, ...)
    dims: np.ndarray        # int64 grid dimensions and flags
    cells: np.ndarray       # int64 start of each cell's boxes in items
    items: np.ndarray       # int64 box indices, cell by cell
    gcells: np.ndarray      # int64 start of each ground-map cell's boxes in gitems
    gitems: np.ndarray      # int64 box indices whose shadow covers a ground-map cell


#: What the shadow rays read: the fields of Boxes (the cubes) then Grid's (their grid), in
#: one flat record (a parallel kernel's loop takes no tuple of tuples).
Rays = NamedTuple("Rays", [*Boxes.__annotations__.items(), *Grid.__annotations__.items()])


class View(NamedTuple):
    """The camera as the compiled set-up takes it (normalised units)."""

    R: np.ndarray           # (3, 3) T's rotation (seed Step 1)
    t: np.ndarray           # (3,) T's translation
    eye: np.ndarray         # (3,) E
    near: float             # the near plane z_v = near
    D: float                # focal distance (seed Step 2)
    scale: float            # pixels per projection-plane unit
    W: int                  # screen size in pixels
    H: int


class Segments(NamedTuple):
    """Screen-space line segments with their colours (float64, as the line kernels take)."""

    x0: np.ndarray
    y0: np.ndarray
    x1: np.ndarray
    y1: np.ndarray
    colors: np.ndarray      # (n, 3) uint8


@dataclass
class FramePlan:
    """Everything the kernels need for one frame, in their precision ``ft``, and which of
    them run: ``mode`` (IDS without a light, else the shading's) and ``shadow_mode``."""

    width: int
    height: int
    scale: float            # pixels per projection-plane unit
    unit: float             # world length unit of the arrays (a power of two)
    near: float             # near plane, normalised units
    T: np.ndarray           # world-to-viewer matrix in world units
    ft: type
    mode: int
    shadow_mode: int
    polygons: Polygons
    refl: np.ndarray        # (n, 3) float64 reflectivity K of each polygon
    shading: Shading
    shadows: Outlines       # empty unless shadow_mode is SHADOW_POLYGONS
    boxes: Boxes
    grid: Grid              # the empty grid unless shadow_mode is SHADOW_RAYS
    K: np.ndarray           # (n_cubes + 1, 3) reflectivity by Frame id (0 the ground), in ft
    lines: Segments

    @property
    def n_polygons(self) -> int:
        return len(self.polygons.r0)

    def rays(self) -> Rays | None:
        """The raster kernel's ``rays``: the cubes and their grid when shadow rays are cast,
        else None (the kernel's build for None has no shadow rays compiled in)."""
        return Rays(*self.boxes, *self.grid) if self.shadow_mode == SHADOW_RAYS else None


class Camera:
    """The seed's camera in normalised units: T, the screen and its scale (and, as
    setup_camera makes it, ``rays``: its pixel_rays())."""

    def __init__(self, scene: Scene, unit: float):
        self.D = scene.camera.focal
        self.W = scene.screen.width
        self.H = scene.screen.height
        self.eye = np.asarray(scene.camera.eye) / unit
        T = pl.world_to_viewer(scene.camera.eye)
        self.T_world = T
        self.R = np.ascontiguousarray(T[:3, :3])
        self.t = T[:3, 3] / unit
        self.scale = float("nan")
        self._in_ft: dict = {}

    def in_precision(self, ft) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(E, ray0, ray_u, ray_v) in precision ft for the shading kernels (geometry.Shading),
        made once a camera (setup_camera shares cameras between frames; nothing writes
        them)."""
        got = self._in_ft.get(ft)
        if got is None:
            got = self._in_ft[ft] = tuple(np.array(a, dtype=ft) for a in (self.eye, *self.rays))
        return got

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
    d_min = ks.nearest_box(w.lo, w.hi, cam.eye) if scene.cubes else math.inf
    if scene.ground is not None and cam.eye[2] > 0:
        d_min = min(d_min, float(cam.eye[2]))
    if d_min == math.inf:
        d_min = rho
    return min(max(0.5 * d_min, 1e-12 * rho), 1e-3 * rho)


def frustum_near(near: float, cam: Camera) -> float:
    """The near plane narrowed so that no surface point that can show on the screen is cut
    off: a point seen at pixel offset (x_p, y_p) from the centre has depth z_v >= distance /
    sqrt(1 + (x_p/D)^2 + (y_p/D)^2), and the screen's corners bound x_p and y_p."""
    a = cam.W / (2.0 * cam.scale * cam.D)
    b = cam.H / (2.0 * cam.scale * cam.D)
    return max(near / math.hypot(1.0, a, b), 1e-12 * math.hypot(*cam.eye))


def fit_scale(scene: Scene, cam: Camera, w: World, near: float) -> float:
    """Pixels per projection-plane unit so that the scene's points in front of the camera
    (_fit_points) fit the screen (centred on the origin's projection) with a margin; 1 when
    nothing projects."""
    found, ext_x, ext_y = ks.fit_extent(w.lo, w.hi, _fit_points(scene, w), cam.R, cam.t,
                                        float(cam.D), near)
    if not found:
        return 1.0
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
    """The world points (normalised) besides the cube vertices that the automatic scale
    keeps on the screen: the origin, axis ends, the light and its rays' shadow points; the
    ground only in a scene with nothing else.  Camera-independent: kept on the World for
    the scene's axes and rays."""
    key = (scene.axes, scene.rays)
    pts = w._fits.get(key)
    if pts is None:
        pts = w._fits[key] = _frozen(_fit_points_of(scene, w))
    return pts


def _fit_points_of(scene: Scene, w: World) -> np.ndarray:
    pts = [np.zeros((1, 3))]
    if scene.axes is not None:
        pts.append(np.eye(3) * scene.axes.length / w.unit)
    if scene.light is not None:
        pts.append(w.Ps[None])
        if scene.rays is not None and scene.cubes:
            pts.append(w.ray_casts[1][4 * len(scene.cubes):])   # the shadow points
    if len(pts) == 1 and not scene.cubes and scene.ground is not None:
        pts.append(pl.ground_corners(scene.ground) / w.unit)
    return np.concatenate(pts) if len(pts) > 1 else pts[0]



class World:
    """The camera-independent part of a scene's set-up, in normalised units: the cubes as
    arrays, the ray casts through their top vertices (eq. 1, 5) and their shadow polygons on
    the ground (pipeline.ground_shadow_hulls).  Each part is computed when first needed; the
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
        self._fits: dict = {}           # _fit_points by (axes, rays)
        self._in_ft: dict = {}          # in_precision by precision

    @functools.cached_property
    def ground_quad(self) -> np.ndarray:
        """The ground square as one world quad (1, 4, 3), normalised; (0, 4, 3) without one."""
        if self.ground is None:
            return _NO_GROUND
        return _frozen((pl.ground_corners(self.ground) / self.unit)[None])

    def in_precision(self, ft) -> tuple[Boxes, np.ndarray, np.ndarray]:
        """The boxes (for shadow rays), K and the light (P_s; 0 without a light) in the
        kernels' precision ft, made once.  The light is writable, as the shading kernels are
        compiled for the arrays a set-up makes; nothing writes it."""
        got = self._in_ft.get(ft)
        if got is None:
            eps = 1e-9 if ft is np.float64 else 1e-4
            boxes = Boxes(*(_frozen(np.array(a, dtype=ft)) for a in (self.lo, self.hi, [eps])))
            light = np.array(np.zeros(3) if self.Ps is None else self.Ps, dtype=ft)
            got = self._in_ft[ft] = (boxes, _frozen(np.array(self.K, dtype=ft)), light)
        return got

    @functools.cached_property
    def ray_casts(self) -> tuple[np.ndarray, np.ndarray]:
        """The ray casts `rays` draws, as world segments (from (m, 3), to (m, 3)): light ->
        every top vertex (4n), then vertex -> its shadow point for the vertices that cast
        one (kernels.setup.ray_casts: pipeline.shadow_lambda, shadow_point); needs a light."""
        a, b = ks.ray_casts(self.lo, self.hi, self.Ps)
        return _frozen(a), _frozen(b)

    @functools.cached_property
    def shadow_polygons(self) -> tuple[np.ndarray, np.ndarray]:
        """Each cube's shadow polygon on the ground square (pipeline.ground_shadow_hulls,
        compiled: kernels.setup.shadow_hulls), as world polygons: (pw (m, k, 3), counts (m,)),
        polygon i pw[i, :counts[i]], in order of vertex count (then of cube); needs a light
        and a ground."""
        square = np.ascontiguousarray(pl.ground_corners(self.ground)[:, :2] / self.unit)
        pw, counts = ks.shadow_hulls(self.lo, self.hi, self.Ps, square)
        return _frozen(pw), _frozen(counts)

    @functools.cached_property
    def shadow_grid(self) -> Grid:
        """The cubes' uniform grid and ground shadow map for shadow rays
        (kernels.shadowgrid.build), built once a scene."""
        lit, grounded = self.Ps is not None, self.ground is not None
        square = (pl.ground_corners(self.ground)[:, :2] / self.unit if grounded else np.zeros((1, 2)))
        box = np.array([*square.min(axis=0), *square.max(axis=0)])
        grid = shadowgrid.build(self.lo, self.hi, self.Ps if lit else np.zeros(3), lit, box, grounded)
        return Grid(*(_frozen(a) for a in grid))


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


class _Worlds:
    """The last few scenes' worlds, by value (a scene's parts are frozen, hashable
    dataclasses), the latest one also by identity: hashing a thousand cubes costs more than
    the rest of a frame's set-up, and a scene re-rendered, or with a new camera, keeps its
    cubes tuple."""

    def __init__(self, size: int):
        self._lru = functools.lru_cache(maxsize=size)(World)
        self._last: tuple | None = None

    def __call__(self, cubes: tuple[Cube, ...], light: Light | None, ground: Ground | None,
                 unit: float) -> World:
        last = self._last
        if (last is not None and last[0] is cubes and last[1] is light and last[2] is ground
                and last[3] == unit):
            return last[4]
        w = self._lru(cubes, light, ground, unit)
        self._last = (cubes, light, ground, unit, w)
        return w

    def cache_clear(self) -> None:
        self._lru.cache_clear()
        self._last = None


_world = _Worlds(8)


def world(scene: Scene, unit: float) -> World:
    """The :class:`World` of `scene`, shared by every frame of scenes with the same cubes,
    light and ground (an orbiting camera, a re-rendered frame): the shadow polygons on
    the ground are not recomputed while only the camera or the screen changes."""
    return _world(scene.cubes, scene.light, scene.ground, unit)


def _in(ft, *arrays: np.ndarray | None) -> tuple[np.ndarray | None, ...]:
    """The set-up's float64 arrays (fresh, contiguous and writable) in precision ft: as they
    are for float64, copies for float32; None stays None."""
    if ft is np.float64:
        return arrays
    return tuple(None if a is None else a.astype(ft) for a in arrays)


def shadow_grid(scene: Scene, unit: float, needed: bool) -> Grid:
    """The plan's ``grid``: the scene's :attr:`World.shadow_grid` when shadow rays are cast
    (`needed`), else the empty grid (nothing is built; every ray would test every box)."""
    return world(scene, unit).shadow_grid if needed else _NO_GRID


_NO_GRID = Grid(*shadowgrid.empty())


_NONE = np.empty(0)
_NO_GROUND = _frozen(np.empty((0, 4, 3)))   # read-only like World.ground_quad: one build
#: Stand-ins for a missing light, read-only like World.Ps (so the set-up compiles once).
_NO_LIGHT = _frozen(np.zeros(3))
_NO_LIGHTS = _frozen(np.empty((0, 3)))


class Workspace:
    """The memory a frame's set-up carves its arrays from (kernels.setup.take).  A scene of
    many cubes asks for megabytes a frame, which the C allocator gives back to the system
    when they are freed and maps fresh for the next frame (a page fault every 4 KiB); such a
    frame gets one pooled block (buffers.empty), the same pages every frame, its size the
    last set-up's need rounded up to a power of two (so the pool's blocks fit again; a frame
    that needs more gets the excess from the allocator, the next a larger block).  A set-up
    that needed less than the pool's MIN_BYTES (the allocator serves those from memory it
    keeps) gets :attr:`NONE`, a workspace without room: every array its own, which saves
    such a frame the lease and the copies a Frame would keep (~3 us at 160 x 128)."""

    #: The workspace without room (only its fill level, shared: a fill level is only a hint).
    NONE = np.zeros(ks.WS_HEAD, np.uint8)
    _none_level = NONE.view(np.int64)
    #: Bytes the last set-up asked for.
    need = 0

    @classmethod
    def lend(cls) -> np.ndarray:
        if cls.need < buffers.MIN_BYTES:
            cls._none_level[0] = ks.WS_HEAD
            return cls.NONE
        ws = buffers.empty((1 << (cls.need - 1).bit_length(),), np.uint8)
        ws.view(np.int64)[0] = ks.WS_HEAD
        return ws

    @classmethod
    def fit(cls, ws: np.ndarray) -> None:
        """Note what ws was asked for (its fill level), for the next frame's workspace."""
        cls.need = int((cls._none_level if ws is cls.NONE else ws.view(np.int64))[0])


def _faces(scene: Scene, view: View, w: World, shading: str, limit: float,
           ws: np.ndarray) -> tuple:
    """The visible cube faces (nearest cube first) and the ground, packed for the raster
    kernel with the diffuse values `shading` needs (kernels.setup.setup_faces)."""
    ground = w.ground_quad if view.eye[2] > 0 else _NO_GROUND
    if not scene.cubes and not len(ground):   # nothing to set up (and compile)
        return _NO_FACES
    Ps = w.Ps
    code = 0 if Ps is None else {"bilinear": 1, "perspective": 1, "flat": 2}.get(shading, 0)
    return ks.setup_faces(ws, w.lo, w.hi, w.K, ground, _NO_LIGHT if Ps is None else Ps, code, limit,
                          view)


#: setup_faces's answer for no faces.
_NO_FACES = (_NONE, _NONE, np.zeros(1, np.int64), np.empty(0, np.int64), np.empty(0, np.int64),
             np.empty((0, 3)), np.empty(0, np.int64), np.empty((0, 3)), _NONE, _NONE, _NONE, _NONE, _NONE)
_EMPTY_OUTLINES = Outlines(_NONE, _NONE, np.zeros(1, np.int64), np.empty(0, np.int64), np.empty(0, np.int64))
#: The plan's shadows when no shadow polygon is filled, by precision.
_NO_OUTLINES = {ft: Outlines(np.empty(0, ft), np.empty(0, ft), *_EMPTY_OUTLINES[2:])
                for ft in (np.float32, np.float64)}


def _shadows(scene: Scene, view: View, w: World, ws: np.ndarray) -> Outlines | None:
    """Each cube's shadow polygon on the ground (pipeline.ground_shadow_polygon), projected:
    the outlines the shadow fill needs; None when there are none."""
    g, light = scene.ground, scene.light
    if g is None or light is None or not scene.cubes or view.eye[2] <= 0 or light.position[2] <= 0:
        return None
    pw, counts = w.shadow_polygons
    if not len(counts):
        return None
    out = Outlines(*ks.setup_outlines(ws, pw, counts, counts, view))
    return out if len(out.r0) else None


#: The light marker: a "+" LIGHT_MARKER long and an "x" one less around the light's pixel
#: centre, as (du0, dv0, du1, dv1) in pixels.
_MARKER = (np.array([[-1, 0, 1, 0], [0, -1, 0, 1], [-1, -1, 1, 1], [-1, 1, 1, -1]], dtype=np.float64)
           * np.repeat([LIGHT_MARKER, LIGHT_MARKER - 1], 2)[:, None])
_MARKER_COLOR = np.array(LIGHT_COLOR, dtype=np.uint8)
_RAY_COLOR = np.array(RAY_COLOR, dtype=np.uint8)
_NO_SEGMENTS = Segments(_NONE, _NONE, _NONE, _NONE, np.empty((0, 3), np.uint8))


def _segments(scene: Scene, view: View, w: World) -> Segments:
    """Axes (x red, y green, z blue), ray casts light -> top vertex -> shadow point (green)
    and the light marker, clipped to the near plane and projected
    (kernels.setup.setup_segments)."""
    Ps = w.Ps
    rays = scene.rays is not None and Ps is not None and bool(scene.cubes)
    if scene.axes is None and Ps is None:
        return _NO_SEGMENTS
    axis_end = 0.0 if scene.axes is None else 1.0 * scene.axes.length / w.unit
    ra, rb = w.ray_casts if rays else (_NO_LIGHTS, _NO_LIGHTS)
    return Segments(*ks.setup_segments(scene.axes is not None, axis_end, AXIS_COLORS, ra, rb, _RAY_COLOR,
                                       _NO_LIGHTS if Ps is None else Ps[None], _MARKER, _MARKER_COLOR,
                                       view))


def setup_camera(scene: Scene, size: tuple[int, int] | None = None,
                 scale: float | None = None) -> tuple[Camera, World, float]:
    """The camera of `scene` with its screen scale (given, or fitted), the scene's
    :class:`World` (its ``unit`` the length unit) and the near plane (normalised units);
    size and scale override the scene's screen.  The camera and its near plane are shared
    by the frames of scenes that agree in all they depend on (:func:`_camera_key`: a light
    orbit at a fixed screen scale, a scene re-rendered with other options; the last CAMERAS
    of them): read them, do not change them."""
    unit = pl.length_unit(scene)
    w = world(scene, unit)
    key = _camera_key(scene, w, size, scale)
    got = _cameras.pop(key, None)
    if got is None or got[2] is not scene.cubes:
        got = (*_new_camera(scene, w, size, scale), scene.cubes)
        if len(_cameras) >= CAMERAS:
            del _cameras[next(iter(_cameras))]   # the least recently used
    _cameras[key] = got
    return got[0], w, got[1]


#: How many cameras setup_camera keeps (with their near planes), most recently used last.
CAMERAS = 8
_cameras: dict[tuple, tuple[Camera, float, tuple[Cube, ...]]] = {}


def _camera_key(scene: Scene, w: World, size: tuple[int, int] | None, scale: float | None) -> tuple:
    """What a camera depends on: the camera (and the signs of its eye's coordinates: 0.0 ==
    -0.0, but T's signed zeros differ), the screen, size and scale, the unit, whether there
    is a ground, the cubes (by identity, which setup_camera checks: hashing a thousand cubes
    costs more than making the camera) for the near plane, and when the scale is fitted, what
    the fit reads (the world, for the light, its rays, the axes)."""
    eye = scene.camera.eye
    fitted = scale is None and scene.screen.scale is None
    return (scene.camera, math.copysign(1.0, eye[0]), math.copysign(1.0, eye[1]),
            math.copysign(1.0, eye[2]), scene.screen, size, scale, w.unit,
            scene.ground is None, id(scene.cubes),
            (w, scene.axes, scene.rays) if fitted else None)


def _new_camera(scene: Scene, w: World, size: tuple[int, int] | None,
                scale: float | None) -> tuple[Camera, float]:
    """setup_camera's camera, with its pixel rays, and near plane, made anew."""
    unit = w.unit
    cam = Camera(scene, unit)
    if size is not None:
        cam.W, cam.H = size
    near = near_plane(scene, cam, w)
    if scale is not None:
        cam.scale = scale
    elif scene.screen.scale is not None:
        cam.scale = scene.screen.scale
    else:
        cam.scale = fit_scale(scene, cam, w, near)
    cam.rays = cam.pixel_rays()
    return cam, frustum_near(near, cam)


def build(scene: Scene, shading: str = "bilinear", precision=np.float64, shadows: str = "polygon",
          size: tuple[int, int] | None = None, scale: float | None = None,
          with_lines: bool = True) -> FramePlan:
    """The frame plan of `scene`: its primitives in screen space in precision (np.float32 or
    np.float64) with the diffuse values `shading` needs, the shadow stage `shadows` asks for
    ("polygon": the shadow polygons on the ground, "exact": shadow rays) and, with_lines,
    the line segments; size and scale override the screen (supersampling renders the same
    view on a finer grid)."""
    ft = precision
    cam, w, near = setup_camera(scene, size, scale)
    W, H = cam.W, cam.H
    r0w, ruw, rvw = cam.rays   # float64, for the check; the kernels get them in ft below
    if ft is np.float32 and max(abs(ruw).max() * W, abs(rvw).max() * H, abs(r0w).max()) > FLOAT32_LIMIT:
        raise SceneError("precision='float32' cannot resolve a field of view this close to 180 "
                         "degrees (the pixel rays leave float32's range); use precision='float64'")
    # a face nearly edge-on to the eye (its plane within float32's reach of the camera) has
    # depth-plane coefficients beyond float32's range; its image is a sliver that covers no
    # pixel centre, so it is left out rather than handed over as inf (float64: non-finite)
    limit = FLOAT32_LIMIT if ft is np.float32 else math.inf
    eye, ray0, ray_u, ray_v = cam.in_precision(ft)
    view = View(cam.R, cam.t, cam.eye, near, float(cam.D), float(cam.scale), int(W), int(H))
    ws = Workspace.lend()
    (vx, vy, start, r0, r1, plane, poly_id, refl, vI, vIz, pscale, value,
     n_dot_r) = _faces(scene, view, w, shading, limit, ws)
    lit = w.Ps is not None
    mode = MODES[shading] if lit else IDS
    polygon_shadows = shadows == "polygon"
    sh = _shadows(scene, view, w, ws) if polygon_shadows and lit and len(r0) else None
    Workspace.fit(ws)
    if ws is not Workspace.NONE:   # what a Frame keeps, copied: the block goes back with the plan
        plane, poly_id, refl = plane.copy(), poly_id.copy(), refl.copy()
    shadow_mode = NO_SHADOWS
    if not lit or not len(r0):
        pass
    elif shadows == "exact":
        if len(scene.cubes):
            shadow_mode = SHADOW_RAYS
    elif sh is not None and (poly_id == 0).any():
        shadow_mode = SHADOW_POLYGONS
    if shadow_mode == SHADOW_POLYGONS:
        outlines = Outlines(*_in(ft, sh.vx, sh.vy), sh.start, sh.r0, sh.r1)
    else:
        outlines = _NO_OUTLINES[ft]
    m = shading if lit else None
    boxes, K, light = w.in_precision(ft)
    shade = Shading(*_in(ft, vI if m == "bilinear" else vIz if m == "perspective" else None,
                         pscale if m == "perspective" else None, value if m == "flat" else None,
                         n_dot_r if m == "exact" else None),
                    eye, light, ray0, ray_u, ray_v)
    lines = _segments(scene, view, w) if with_lines else _NO_SEGMENTS
    vxf, vyf, planef = _in(ft, vx, vy, plane)
    return FramePlan(
        width=W, height=H, scale=cam.scale, unit=w.unit, near=near, T=cam.T_world, ft=ft,
        mode=mode, shadow_mode=shadow_mode,
        polygons=Polygons(vxf, vyf, start, r0, r1, planef, poly_id), refl=refl, shading=shade,
        shadows=outlines, boxes=boxes,
        grid=shadow_grid(scene, w.unit, shadow_mode == SHADOW_RAYS), K=K, lines=lines)
