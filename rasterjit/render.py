"""render(scene): the orchestrator.

It builds the host geometry and runs only the kernel stages the scene needs: no light, no
diffuse or shadow stage; no ground, no shadow fill; no lines, no line kernel; one sample a
pixel, no supersampling pass.  Kernels that are not run are never compiled (the shading
and shadow stages are modes of the one raster kernel, kernels.rasterize, which skips what a
scene does not need at run time).
"""
from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass

import numba
import numpy as np

from . import buffers, geometry, kernels
from .frame import Frame
from .scene import Scene, SceneError

SHADINGS = ("flat", "bilinear", "perspective", "exact")
PRECISIONS = {"float32": np.float32, "float64": np.float64}
SAMPLES = (1, 4, 16)
LINES = ("bresenham", "wu")
SHADOWS = ("polygon", "exact")
#: The most samples (pixels x samples a pixel) one frame may hold in memory.
MAX_SAMPLES = 1 << 27
#: Frames with fewer samples than this run their kernels on one thread unless `threads` is
#: given: waking a second thread costs more than it saves on an LCD-sized frame.
SMALL_FRAME = 1 << 16
#: Smallest camera-to-surface distance, relative to the scene's size, that float32 depth
#: buffers resolve (1/z_v must stay below float32's 3.4e38).
FLOAT32_CLEARANCE = 1e-34
#: Largest depth-plane coefficient handed to a float32 kernel.
FLOAT32_LIMIT = 1e36
#: The accuracy reference: every choice at its most accurate.
REFERENCE = dict(shading="exact", precision="float64", samples=16, lines="wu", shadows="exact")


#: kernels.rasterize's shading mode for each render() shading.
_MODES = {"flat": kernels.FLAT, "bilinear": kernels.BILINEAR, "perspective": kernels.PERSPECTIVE,
          "exact": kernels.EXACT}
_STAGE = {"flat": "raster_flat", "bilinear": "raster_gouraud", "perspective": "raster_gouraud",
          "exact": "raster_exact"}


@dataclass
class _Pass:
    """One rasterization pass: its per-sample buffers and what the kernels that read them
    need (the polygons, in the pass's precision, and the shading mode)."""

    face: np.ndarray        # (H, W) int16 (or int32) polygon index, -1 background
    shadow: np.ndarray      # (H, W) bool
    shade: np.ndarray       # (H, W) ft diffuse factor of surface pixels (0 in shadow)
    polygons: tuple         # (vx, vy, start, plane)
    poly_id: np.ndarray     # (n,) Frame id of each polygon
    refl: np.ndarray        # (n, 3) reflectivity of each polygon
    mode: int
    i_range: tuple[float, float]  # (I_min, I_max) over the pass's samples, normalised units
    threads: int            # the frame's thread count: the Frame's arrays are made with it too

    def ids(self) -> np.ndarray:
        ids = buffers.empty(self.face.shape, np.int32)
        _kernel(kernels.ids_of, self.threads)(self.face, self.poly_id, ids, _workers(self.threads))
        return ids


def _check(name: str, value, allowed) -> None:
    if value not in allowed:
        raise SceneError(f"{name} must be one of {', '.join(map(str, allowed))}, got {value!r}")


@contextlib.contextmanager
def _threads(threads: int | None):
    """Run with `threads` Numba threads (at most NUMBA_NUM_THREADS; None: as many as now),
    then restore; yields the count.  One thread runs the kernels' serial twins, which use
    no thread pool, so Numba's count is left as it is."""
    if threads is None:
        yield numba.get_num_threads()
        return
    top = numba.config.NUMBA_NUM_THREADS
    if isinstance(threads, bool) or not isinstance(threads, int) or not 1 <= threads <= top:
        raise SceneError(f"threads must be a whole number from 1 to {top} (NUMBA_NUM_THREADS), "
                         f"got {threads!r}")
    if threads == 1:
        yield 1
        return
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        yield threads
    finally:
        numba.set_num_threads(before)


def render(scene: Scene, shading: str = "bilinear", *, precision: str = "float64",
           samples: int = 1, lines: str = "bresenham", shadows: str = "polygon",
           threads: int | None = None) -> Frame:
    """Render `scene` into a :class:`Frame`.

    - shading: ``"flat"`` (one diffuse value per face, at its centre), ``"bilinear"`` (the
      seed's method: the values at the corners of every visible face interpolated across it
      on the screen), ``"perspective"`` (the corner values interpolated perspective-correctly)
      or ``"exact"`` (seed eq. 3 at the surface point under every pixel centre).
    - precision: ``"float32"`` or ``"float64"`` for everything the kernels compute.
    - samples: 1, 4 or 16 samples a pixel; more anti-alias the polygon edges of ``rgb``
      (``intensity``, ``ids``, ``depth`` and ``shadow`` stay the pixel-centre values).
    - lines: ``"bresenham"`` or ``"wu"`` (anti-aliased).
    - shadows: ``"polygon"`` (the seed's: the shadow polygon filled on the ground) or
      ``"exact"`` (a shadow ray from every lit pixel, so cubes also shadow each other).
    - threads: Numba threads for the parallel kernels (default: all of NUMBA_NUM_THREADS,
      one for frames under SMALL_FRAME samples).
    """
    if not isinstance(scene, Scene):
        raise SceneError(f"render() needs a Scene, got {type(scene).__name__}")
    _check("shading", shading, SHADINGS)
    _check("precision", precision, tuple(PRECISIONS))
    _check("samples", samples, SAMPLES)
    _check("lines", lines, LINES)
    _check("shadows", shadows, SHADOWS)
    W, H = scene.screen.width, scene.screen.height
    if W * H * samples > MAX_SAMPLES:
        raise SceneError(f"samples={samples} at {W} x {H} needs {W * H * samples:,} samples; "
                         f"at most {MAX_SAMPLES:,} fit in memory")
    ft = PRECISIONS[precision]
    if ft is np.float32:
        gap, what = scene.clearance()
        if gap < FLOAT32_CLEARANCE * scene.extent():
            raise SceneError(f"precision='float32' cannot resolve the camera {gap!r} from {what} in a "
                             f"scene of size {scene.extent()!r} (1/z_v exceeds float32's range); "
                             f"use precision='float64'")
    stages: list[str] = []
    if threads is None and W * H * samples < SMALL_FRAME:
        threads = 1
    with _threads(threads) as n_threads:
        polygon_shadows = shadows == "polygon"   # shadows="exact" casts rays instead
        g = geometry.build(scene, shading, with_shadows=polygon_shadows)
        if ft is np.float32 and max(abs(g.ray_u).max() * W, abs(g.ray_v).max() * H,
                                    abs(g.ray0).max()) > FLOAT32_LIMIT:
            raise SceneError("precision='float32' cannot resolve a field of view this close to 180 "
                             "degrees (the pixel rays leave float32's range); use precision='float64'")
        K = g.refl.astype(ft)   # reflectivity by Frame id
        centre = _rasterize(scene, g, shading, shadows, K, ft, n_threads, stages)
        rgb = buffers.empty((H, W, 3), np.uint8)   # _post or resolve writes every pixel
        if samples == 1 or not len(g.faces):  # nothing to anti-alias without surfaces
            i_range = _post(scene, g, centre, rgb, K, ft, n_threads, stages)
        else:
            n = math.isqrt(samples)
            gs = geometry.build(scene, shading, size=(n * W, n * H), scale=n * g.scale,
                                with_lines=False, with_shadows=polygon_shadows)
            fine = _rasterize(scene, gs, shading, shadows, K, ft, n_threads, stages)
            fine_rgb = buffers.empty((n * H, n * W, 3), np.uint8)
            i_range = _post(scene, gs, fine, fine_rgb, K, ft, n_threads, stages)
            _kernel(kernels.resolve, n_threads)(fine_rgb, n, rgb, _workers(n_threads))
            stages.append("resolve")
        if len(g.lines):
            ln = g.lines
            draw = _kernel(kernels.draw_lines_wu if lines == "wu" else kernels.draw_lines, n_threads)
            draw(rgb, ln.x0, ln.y0, ln.x1, ln.y1, ln.colors, _workers(n_threads))
            stages.append("draw_lines_wu" if lines == "wu" else "draw_lines")
    return Frame(rgb=rgb, shadow=centre.shadow, scale=g.scale, intensity_range=i_range,
                 shading=shading, stages=tuple(dict.fromkeys(stages)), make_ids=centre.ids,
                 make_arrays=lambda: _float_arrays(centre, K, g.unit))


def _kernel(kernel, threads: int | None = None):
    """A parallel kernel, or its serial twin when it runs on one thread (`threads`, or
    Numba's count now): no thread pool to wake; see kernels._config.parallel_kernel."""
    n = numba.get_num_threads() if threads is None else threads
    return kernel.serial if n == 1 else kernel


def _workers(threads: int) -> int:
    """How many row sets every parallel kernel deals the rows into: one a thread (worker t
    has rows t, t + workers, ... and its own row buffers; kernels._config.WORKERS)."""
    return threads


def _float_arrays(p: _Pass, K: np.ndarray, unit: float) -> tuple[np.ndarray, np.ndarray]:
    """The Frame's float64 intensity (world units) and depth from a pass's buffers."""
    H, W = p.face.shape
    intensity = buffers.empty((H, W, 3), np.float64)
    depth = buffers.empty((H, W), np.float64)
    _kernel(kernels.finish, p.threads)(p.face, p.shade, p.polygons[3], p.poly_id,
                                       p.mode != kernels.IDS, K, 1.0 / unit ** 2, unit, intensity,
                                       depth, K.dtype.type, _workers(p.threads))
    return intensity, depth


def _cast(ft, *arrays):
    return tuple(np.ascontiguousarray(a, dtype=ft) for a in arrays)


def _shading_arrays(g: geometry.FrameGeometry, f: geometry.Polygons, shading: str, ft) -> tuple:
    """kernels.rasterize's ``sp`` = (vI, pscale, value, n_dot_r, eye, light, ray0, ray_u, ray_v)
    for `shading`, in ft (the arrays a mode does not read are empty)."""
    none = np.empty(0)
    vI = {"bilinear": f.vI, "perspective": f.vIz}.get(shading, none)
    pscale = f.pscale if shading == "perspective" else none
    value = f.value if shading == "flat" else none
    light = g.light if g.light is not None else np.zeros(3)
    n_dot_r = np.sum(f.normal * (light - f.anchor), axis=1) if shading == "exact" else none
    return _cast(ft, vI, pscale, value, n_dot_r, g.eye, light, g.ray0, g.ray_u, g.ray_v)


def _shadow_arrays(scene: Scene, g: geometry.FrameGeometry, f: geometry.Polygons, shadows: str,
                   ft) -> tuple[int, tuple, tuple]:
    """(shadow_mode, spoly, boxes) for kernels.rasterize: the shadow polygons when the seed's
    method applies (ground visible, some cube casting), shadow rays for "exact" with cubes."""
    mode = kernels.NO_SHADOWS
    sh = g.shadows
    if scene.light is None:
        pass
    elif shadows == "exact":
        if len(scene.cubes):
            mode = kernels.SHADOW_RAYS
    elif sh is not None and len(sh) and (f.poly_id == 0).any():
        mode = kernels.SHADOW_POLYGONS
    if mode == kernels.SHADOW_POLYGONS:
        spoly = _cast(ft, sh.vx, sh.vy) + _cast(np.int64, sh.start, sh.r0, sh.r1)
    else:
        spoly = _cast(ft, np.empty(0), np.empty(0)) + _cast(np.int64, np.zeros(1), np.empty(0),
                                                           np.empty(0))
    eps = 1e-9 if ft is np.float64 else 1e-4
    boxes = _cast(ft, g.box_lo.reshape(-1, 3), g.box_hi.reshape(-1, 3), [eps])
    return mode, spoly, boxes


def _no_surfaces(H: int, W: int, ft, threads: int) -> _Pass:
    """A pass that rasterizes nothing: background everywhere."""
    none = np.empty(0, dtype=ft)
    return _Pass(face=buffers.full((H, W), -1, _index_type(0)), shadow=buffers.full((H, W), False, np.bool_),
                 shade=np.empty((0, 0), dtype=ft),
                 polygons=(none, none, np.zeros(1, np.int64), np.empty((0, 3), dtype=ft)),
                 poly_id=np.empty(0, np.int64), refl=np.empty((0, 3)), mode=kernels.IDS,
                 i_range=(math.inf, -math.inf), threads=threads)


def _index_type(n: int):
    """The narrowest type for polygon indices 0..n-1 and -1: the index buffer is read and
    written once a pixel each, so 2 bytes a pixel instead of 4 is memory not moved."""
    return np.int16 if n <= np.iinfo(np.int16).max else np.int32


def _rasterize(scene: Scene, g: geometry.FrameGeometry, shading: str, shadows: str,
               K: np.ndarray, ft, threads: int, stages: list[str]) -> _Pass:
    """Visibility, diffuse shading and shadows of every sample, and the intensity range, in
    one kernel on `threads` threads (K: reflectivity by Frame id, FrameGeometry.refl in ft)."""
    H, W = g.height, g.width
    f = g.faces
    if not len(f):
        return _no_surfaces(H, W, ft, threads)
    if ft is np.float32:
        # a face nearly edge-on to the eye (its plane within float32's reach of the camera)
        # has depth-plane coefficients beyond float32's range; its image is a sliver that
        # covers no pixel centre, so it is left out rather than handed over as inf
        fits = np.all(np.abs(f.plane) < FLOAT32_LIMIT, axis=1)
        if not fits.all():
            f = f.subset(fits)
            if not len(f):
                return _no_surfaces(H, W, ft, threads)
    lit = scene.light is not None
    mode = _MODES[shading] if lit else kernels.IDS
    sp = _shading_arrays(g, f, shading, ft)
    shadow_mode, spoly, boxes = _shadow_arrays(scene, g, f, shadows, ft)
    # the kernel writes every sample of face and shadow, and shade where it is read
    face = buffers.empty((H, W), _index_type(len(f)))
    shadow = buffers.empty((H, W), np.bool_)
    shade = buffers.empty((H, W), ft)
    vx, vy, plane = _cast(ft, f.vx, f.vy, f.plane)
    lo, hi = _kernel(kernels.rasterize, threads)(face, shadow, shade, vx, vy, f.start, f.r0, f.r1,
                                                 plane, f.poly_id, mode, sp, shadow_mode, spoly,
                                                 boxes, geometry.shadow_grid(scene, g.unit, shadow_mode == kernels.SHADOW_RAYS), K, ft, _workers(threads))
    stages.append(_STAGE[shading] if lit else "raster_ids")
    if shadow_mode != kernels.NO_SHADOWS:
        stages.append("fill_shadow" if shadow_mode == kernels.SHADOW_POLYGONS else "shadow_rays")
    return _Pass(face=face, shadow=shadow, shade=shade, polygons=(vx, vy, f.start, plane),
                 poly_id=f.poly_id, refl=f.refl, mode=mode, i_range=(float(lo), float(hi)),
                 threads=threads)


def _post(scene: Scene, g: geometry.FrameGeometry, p: _Pass, rgb: np.ndarray,
          K: np.ndarray, ft, threads: int, stages: list[str]) -> tuple[float, float]:
    """The seed's post-processing into every pixel of rgb (background black; the unshaded
    colours without a light); returns the raw (I_min, I_max) it mapped to (floor, 255)."""
    if not len(p.poly_id):
        rgb.fill(0)
        return (math.nan, math.nan)
    if p.mode == kernels.IDS:
        rgb.fill(0)
        surface = p.face >= 0
        colors = np.round(255.0 * p.refl).astype(np.uint8)
        rgb[surface] = colors[p.face[surface]]
        return (math.nan, math.nan)
    lo, hi = p.i_range
    if not lo <= hi:  # surfaces were set up but none covers a sample
        rgb.fill(0)
        return (math.nan, math.nan)
    _kernel(kernels.to_levels, threads)(p.face, p.shade, p.poly_id, K, lo, hi,
                                        float(scene.screen.floor), rgb, ft, _workers(threads))
    stages.append("post")
    return (lo / g.unit ** 2, hi / g.unit ** 2)
