"""render(scene): the orchestrator.

It validates the options, has geometry.build make the frame plan (its records in the
kernels' precision, and the stages the scene needs) and runs those stages: no light, no
diffuse or shadow stage; no ground, no shadow fill; no lines, no line kernel; one sample a
pixel, no supersampling pass.  Kernels that are not run are never compiled (the shading
and shadow stages are modes of the one raster kernel, kernels.rasterize, which skips what a
scene does not need at run time; the shadow rays are compiled into it only for frames that
cast them, see geometry.FramePlan.rays).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numba
import numpy as np

from . import buffers, geometry, kernels
from .constants import ROW_RUNS
from .frame import Frame, LazyArrays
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
#: The accuracy reference: every choice at its most accurate.
REFERENCE = dict(shading="exact", precision="float64", samples=16, lines="wu", shadows="exact")


#: The stage name (Frame.stages) of each raster kernel mode.
_STAGE = {kernels.IDS: "raster_ids", kernels.FLAT: "raster_flat", kernels.BILINEAR: "raster_gouraud",
          kernels.PERSPECTIVE: "raster_gouraud", kernels.EXACT: "raster_exact"}


@dataclass
class _Pass:
    """One rasterization pass: its per-sample buffers and what the kernels that read them
    need (the polygons, in the pass's precision, and the shading mode)."""

    face: np.ndarray        # (H, W) int16 (or int32) polygon index, -1 background
    shadow: np.ndarray      # (H, W) bool
    runs: kernels.Runs      # each row's runs of one polygon, as rasterize found them
    shade: np.ndarray       # (H, W) ft diffuse factor of surface pixels (0 in shadow)
    plane: np.ndarray       # (n, 3) the polygons' depth planes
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


def _thread_count(threads: int | None, samples: int) -> int:
    """The frame's thread count: `threads` (1 .. NUMBA_NUM_THREADS), or when None one for
    frames under SMALL_FRAME samples and as many as Numba runs now for the others."""
    if threads is None:
        return 1 if samples < SMALL_FRAME else numba.get_num_threads()
    top = numba.config.NUMBA_NUM_THREADS
    if isinstance(threads, bool) or not isinstance(threads, int) or not 1 <= threads <= top:
        raise SceneError(f"threads must be a whole number from 1 to {top} (NUMBA_NUM_THREADS), "
                         f"got {threads!r}")
    return threads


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
    n_threads = _thread_count(threads, W * H * samples)
    # one thread runs the kernels' serial twins, which use no thread pool, so Numba's count
    # is left as it is then; another count is set for the frame and restored
    before = n_threads if n_threads == 1 else numba.get_num_threads()
    if before == n_threads:
        return _frame(scene, shading, precision, samples, lines, shadows, n_threads)
    numba.set_num_threads(n_threads)
    try:
        return _frame(scene, shading, precision, samples, lines, shadows, n_threads)
    finally:
        numba.set_num_threads(before)


def _frame(scene: Scene, shading: str, precision: str, samples: int, lines: str, shadows: str,
           n_threads: int) -> Frame:
    """render() with its options checked, on n_threads threads."""
    W, H = scene.screen.width, scene.screen.height
    ft = PRECISIONS[precision]
    stages: list[str] = []
    g = geometry.build(scene, shading, ft, shadows)
    K = g.K   # reflectivity by Frame id
    centre = _rasterize(g, n_threads, stages)
    rgb = buffers.empty((H, W, 3), np.uint8)   # _post or resolve writes every pixel
    if samples == 1 or not g.n_polygons:  # nothing to anti-alias without surfaces
        i_range = _post(scene, g, centre, rgb, n_threads, stages)
    else:
        n = math.isqrt(samples)
        gs = geometry.build(scene, shading, ft, shadows, size=(n * W, n * H), scale=n * g.scale,
                            with_lines=False)
        fine = _rasterize(gs, n_threads, stages)
        fine_rgb = buffers.empty((n * H, n * W, 3), np.uint8)
        i_range = _post(scene, gs, fine, fine_rgb, n_threads, stages)
        _kernel(kernels.resolve, n_threads)(fine_rgb, n, rgb, _workers(n_threads))
        stages.append("resolve")
    if len(g.lines.x0):
        ln = g.lines
        draw = _kernel(kernels.draw_lines_wu if lines == "wu" else kernels.draw_lines, n_threads)
        draw(rgb, ln.x0, ln.y0, ln.x1, ln.y1, ln.colors, _workers(n_threads))
        stages.append("draw_lines_wu" if lines == "wu" else "draw_lines")
    return Frame(rgb=rgb, shadow=centre.shadow, scale=g.scale, intensity_range=i_range,
                 shading=shading, stages=tuple(dict.fromkeys(stages)),
                 options=dict(precision=precision, samples=samples, lines=lines, shadows=shadows),
                 arrays=LazyArrays(ids=centre.ids,
                                   floats=functools.partial(_float_arrays, centre, K, g.unit)))


def _kernel(kernel, threads: int):
    """A parallel kernel, or its serial twin when it runs on one thread: no thread pool to
    wake; see kernels._config.parallel_kernel."""
    return kernel.serial if threads == 1 else kernel


def _workers(threads: int) -> int:
    """How many row sets every parallel kernel deals the rows into: one a thread (worker t
    has rows t, t + workers, ... and its own row buffers; kernels._config.WORKERS)."""
    return threads


def _float_arrays(p: _Pass, K: np.ndarray, unit: float) -> tuple[np.ndarray, np.ndarray]:
    """The Frame's float64 intensity (world units) and depth from a pass's buffers."""
    H, W = p.face.shape
    intensity = buffers.empty((H, W, 3), np.float64)
    depth = buffers.empty((H, W), np.float64)
    _kernel(kernels.finish, p.threads)(p.face, p.shade, p.plane, p.poly_id,
                                       p.mode != kernels.IDS, K, 1.0 / unit ** 2, unit, intensity,
                                       depth, _workers(p.threads))
    return intensity, depth


def _no_surfaces(H: int, W: int, ft, threads: int) -> _Pass:
    """A pass that rasterizes nothing: background everywhere."""
    none = np.empty(0, dtype=ft)
    return _Pass(face=buffers.full((H, W), -1, _index_type(0)), shadow=buffers.full((H, W), False, np.bool_),
                 runs=_no_runs(H, _index_type(0)),
                 shade=np.empty((0, 0), dtype=ft),
                 plane=np.empty((0, 3), dtype=ft),
                 poly_id=np.empty(0, np.int64), refl=np.empty((0, 3)), mode=kernels.IDS,
                 i_range=(math.inf, -math.inf), threads=threads)


def _no_runs(H: int, index_type) -> kernels.Runs:
    """Room for each row's runs (kernels.Runs), none kept yet."""
    return kernels.Runs(np.zeros(H, np.int64), buffers.empty((H, ROW_RUNS + 1), np.int64),
                        buffers.empty((H, ROW_RUNS), index_type))


def _index_type(n: int):
    """The narrowest type for polygon indices 0..n-1 and -1: the index buffer is read and
    written once a pixel each, so 2 bytes a pixel instead of 4 is memory not moved."""
    return np.int16 if n <= _INT16_MAX else np.int32


_INT16_MAX = int(np.iinfo(np.int16).max)


def _rasterize(g: geometry.FramePlan, threads: int, stages: list[str]) -> _Pass:
    """Visibility, diffuse shading and shadows of every sample, and the intensity range, in
    one kernel on `threads` threads: the plan's raster stage."""
    H, W = g.height, g.width
    f = g.polygons
    if not g.n_polygons:
        return _no_surfaces(H, W, g.ft, threads)
    # the kernel writes every sample of face and shadow, and shade where it is read
    face = buffers.empty((H, W), _index_type(g.n_polygons))
    shadow = buffers.empty((H, W), np.bool_)
    shade = buffers.empty((H, W), g.ft)
    runs = _no_runs(H, face.dtype)
    lo, hi = _kernel(kernels.rasterize, threads)(face, shadow, shade, runs, f, g.mode, g.shading,
                                                 g.shadow_mode, g.shadows, g.rays(), g.K,
                                                 _workers(threads))
    stages.append(_STAGE[g.mode])
    if g.shadow_mode != kernels.NO_SHADOWS:
        stages.append("fill_shadow" if g.shadow_mode == kernels.SHADOW_POLYGONS else "shadow_rays")
    return _Pass(face=face, shadow=shadow, runs=runs, shade=shade, plane=f.plane, poly_id=f.poly_id,
                 refl=g.refl, mode=g.mode, i_range=(float(lo), float(hi)), threads=threads)


def _post(scene: Scene, g: geometry.FramePlan, p: _Pass, rgb: np.ndarray, threads: int,
          stages: list[str]) -> tuple[float, float]:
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
    _kernel(kernels.to_levels, threads)(p.face, p.shade, p.runs, p.poly_id, g.K, lo, hi,
                                        float(scene.screen.floor), rgb, _workers(threads))
    stages.append("post")
    return (lo / g.unit ** 2, hi / g.unit ** 2)
