"""render(scene): the orchestrator.

It builds the host geometry and runs only the kernel stages the scene needs: no light, no
diffuse or shadow stage; no ground, no shadow fill; no lines, no line kernel; one sample a
pixel, no supersampling pass.  Kernels that are not run are never compiled.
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


@dataclass
class _Surfaces:
    """The per-sample buffers of one rasterization pass."""

    ids: np.ndarray
    inv_z: np.ndarray
    shade: np.ndarray
    shadow: np.ndarray


def _check(name: str, value, allowed) -> None:
    if value not in allowed:
        raise SceneError(f"{name} must be one of {', '.join(map(str, allowed))}, got {value!r}")


@contextlib.contextmanager
def _threads(threads: int | None):
    """Run with `threads` Numba threads (at most NUMBA_NUM_THREADS), then restore."""
    if threads is None:
        yield
        return
    top = numba.config.NUMBA_NUM_THREADS
    if isinstance(threads, bool) or not isinstance(threads, int) or not 1 <= threads <= top:
        raise SceneError(f"threads must be a whole number from 1 to {top} (NUMBA_NUM_THREADS), "
                         f"got {threads!r}")
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        yield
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
    with _threads(threads):
        g = geometry.build(scene, shading)
        if ft is np.float32 and max(abs(g.ray_u).max() * W, abs(g.ray_v).max() * H,
                                    abs(g.ray0).max()) > FLOAT32_LIMIT:
            raise SceneError("precision='float32' cannot resolve a field of view this close to 180 "
                             "degrees (the pixel rays leave float32's range); use precision='float64'")
        K = _reflectivity(scene, ft)
        centre = _rasterize(scene, g, shading, shadows, K, ft, stages)
        rgb = buffers.empty((H, W, 3), np.uint8)   # _post or resolve writes every pixel
        if samples == 1 or not len(g.faces):  # nothing to anti-alias without surfaces
            i_range = _post(scene, g, centre, rgb, K, ft, stages)
        else:
            n = math.isqrt(samples)
            gs = geometry.build(scene, shading, size=(n * W, n * H), scale=n * g.scale,
                                with_lines=False)
            fine = _rasterize(scene, gs, shading, shadows, K, ft, stages)
            fine_rgb = buffers.empty((n * H, n * W, 3), np.uint8)
            i_range = _post(scene, gs, fine, fine_rgb, K, ft, stages)
            kernels.resolve(fine_rgb, n, rgb)
            stages.append("resolve")
        if len(g.lines):
            ln = g.lines
            draw = kernels.draw_lines_wu if lines == "wu" else kernels.draw_lines
            draw(rgb, ln.x0, ln.y0, ln.x1, ln.y1, ln.colors)
            stages.append("draw_lines_wu" if lines == "wu" else "draw_lines")
    lit = scene.light is not None
    return Frame(rgb=rgb, ids=centre.ids, shadow=centre.shadow, scale=g.scale,
                 intensity_range=i_range, shading=shading, stages=tuple(dict.fromkeys(stages)),
                 make_arrays=lambda: _float_arrays(centre, K, lit, g.unit))


def _reflectivity(scene: Scene, ft) -> np.ndarray:
    """K by Frame id (ids + 0: the ground, k: the k-th cube), in precision ft."""
    K = np.zeros((len(scene.cubes) + 1, 3), dtype=ft)
    if scene.ground is not None:
        K[0] = scene.ground.reflectivity
    if scene.cubes:
        K[1:] = [cube.reflectivity for cube in scene.cubes]
    return K


def _float_arrays(s: _Surfaces, K: np.ndarray, lit: bool, unit: float) -> tuple[np.ndarray, np.ndarray]:
    """The Frame's float64 intensity (world units) and depth from a pass's buffers."""
    H, W = s.ids.shape
    if s.inv_z.size == 0:  # nothing but lines (or nothing at all): no surface kernel ran
        return np.full((H, W, 3), np.nan), np.full((H, W), np.inf)
    intensity = buffers.empty((H, W, 3), np.float64)
    depth = buffers.empty((H, W), np.float64)
    kernels.finish(s.shade, s.inv_z, s.ids, K, lit, 1.0 / unit ** 2, unit, intensity, depth)
    return intensity, depth


def _cast(ft, *arrays):
    return tuple(np.ascontiguousarray(a, dtype=ft) for a in arrays)


def _no_surfaces(H: int, W: int, ft) -> _Surfaces:
    """The buffers of a pass that rasterizes nothing: background everywhere."""
    return _Surfaces(ids=buffers.full((H, W), -1, np.int32), inv_z=np.zeros((0, 0), dtype=ft),
                     shade=np.empty((0, 0), dtype=ft), shadow=buffers.full((H, W), False, np.bool_))


def _rasterize(scene: Scene, g: geometry.FrameGeometry, shading: str, shadows: str,
               K: np.ndarray, ft, stages: list[str]) -> _Surfaces:
    """Visibility and diffuse shading of every surface, then the shadows (K: reflectivity by
    id, from _reflectivity)."""
    H, W = g.height, g.width
    f = g.faces
    if not len(f):
        return _no_surfaces(H, W, ft)
    if ft is np.float32:
        # a face nearly edge-on to the eye (its plane within float32's reach of the camera)
        # has depth-plane coefficients beyond float32's range; its image is a sliver that
        # covers no pixel centre, so it is left out rather than handed over as inf
        fits = np.all(np.abs(f.plane) < FLOAT32_LIMIT, axis=1)
        if not fits.all():
            f = f.subset(fits)
            if not len(f):
                return _no_surfaces(H, W, ft)
    # the raster kernel clears ids and inv_z row by row (see rasterjit.kernels.raster)
    s = _Surfaces(ids=buffers.empty((H, W), np.int32), inv_z=buffers.empty((H, W), ft),
                  shade=buffers.empty((H, W), ft), shadow=buffers.full((H, W), False, np.bool_))
    vx, vy, plane = _cast(ft, f.vx, f.vy, f.plane)
    common = (vx, vy, f.start, f.r0, f.r1, plane, f.poly_id)
    if scene.light is None:
        kernels.raster_ids(s.ids, s.inv_z, *common, ft)
        stages.append("raster_ids")
        return s
    if shading == "flat":
        kernels.raster_flat(s.ids, s.inv_z, s.shade, *common, *_cast(ft, f.value), ft)
    elif shading in ("bilinear", "perspective"):
        persp = shading == "perspective"
        vI = f.vIz if persp else f.vI
        kernels.raster_gouraud(s.ids, s.inv_z, s.shade, vx, vy, *_cast(ft, vI), f.start, f.r0,
                               f.r1, plane, f.poly_id, persp, *_cast(ft, f.pscale), ft)
    else:
        n_dot_r = np.sum(f.normal * (g.light - f.anchor), axis=1)
        kernels.raster_exact(s.ids, s.inv_z, s.shade, *common,
                             *_cast(ft, n_dot_r, g.eye, g.light, g.ray0, g.ray_u, g.ray_v), ft)
    stages.append({"flat": "raster_flat", "exact": "raster_exact"}.get(shading, "raster_gouraud"))
    if shadows == "exact":
        if len(scene.cubes):
            eps = ft(1e-9 if ft is np.float64 else 1e-4)
            kernels.shadow_rays(s.ids, s.inv_z, s.shade, s.shadow, K,
                                *_cast(ft, g.eye, g.light, g.ray0, g.ray_u, g.ray_v, g.box_lo, g.box_hi),
                                eps, ft)
            stages.append("shadow_rays")
    elif g.shadows is not None and len(g.shadows) and (f.poly_id == 0).any():
        sh = g.shadows
        kernels.fill_shadow(s.ids, s.shade, s.shadow, *_cast(ft, sh.vx, sh.vy), sh.start, sh.r0,
                            sh.r1, ft)
        stages.append("fill_shadow")
    return s


def _post(scene: Scene, g: geometry.FrameGeometry, s: _Surfaces, rgb: np.ndarray,
          K: np.ndarray, ft, stages: list[str]) -> tuple[float, float]:
    """The seed's post-processing into every pixel of rgb (background black; the unshaded
    colours without a light); returns the raw (I_min, I_max) it mapped to (floor, 255)."""
    f = g.faces
    if not len(f):
        rgb.fill(0)
        return (math.nan, math.nan)
    if scene.light is None:
        rgb.fill(0)
        surface = s.ids >= 0
        colors = np.round(255.0 * np.vstack([f.refl, [[0, 0, 0]]])).astype(np.uint8)
        idx = np.full(len(scene.cubes) + 1, len(f.poly_id), dtype=np.int64)
        idx[f.poly_id] = np.arange(len(f.poly_id))
        rgb[surface] = colors[idx[s.ids[surface]]]
        return (math.nan, math.nan)
    lo, hi = kernels.intensity_range(s.shade, s.ids, K)
    if not lo <= hi:  # surfaces were set up but none covers a sample
        rgb.fill(0)
        return (math.nan, math.nan)
    kernels.to_levels(s.shade, s.ids, K, lo, hi, float(scene.screen.floor), rgb, ft)
    stages.append("post")
    return (float(lo) / g.unit ** 2, float(hi) / g.unit ** 2)
