"""render(scene): the orchestrator.  It builds the host geometry and runs only the kernel
stages the scene needs: no light, no diffuse or shadow stage; no ground, no shadow fill; no
lines, no line kernel."""
from __future__ import annotations

import numpy as np

from . import geometry, kernels
from .frame import Frame
from .scene import Scene, SceneError

SHADINGS = ("bilinear", "exact")


def render(scene: Scene, shading: str = "bilinear") -> Frame:
    """Render `scene` into a :class:`Frame`.

    shading: ``"bilinear"`` (the seed's method: the diffuse value at the corners of every
    visible face, interpolated across it on the screen) or ``"exact"`` (the diffuse value
    evaluated at the surface point under every pixel centre)."""
    if not isinstance(scene, Scene):
        raise SceneError(f"render() needs a Scene, got {type(scene).__name__}")
    if shading not in SHADINGS:
        raise SceneError(f"shading must be one of {', '.join(SHADINGS)}, got {shading!r}")
    lit = scene.light is not None
    g = geometry.build(scene, corner_light=lit and shading == "bilinear")
    H, W = g.height, g.width
    ids = np.full((H, W), -1, dtype=np.int64)
    inv_z = np.zeros((H, W), dtype=np.float64)
    intensity = np.full((H, W, 3), np.nan, dtype=np.float64)
    shadow = np.zeros((H, W), dtype=np.bool_)
    stages: list[str] = []
    f = g.faces
    if len(f):
        if not lit:
            kernels.raster_ids(ids, inv_z, f.vx, f.vy, f.start, f.r0, f.r1, f.plane, f.poly_id)
            intensity[ids >= 0] = 0.0
            stages.append("raster_ids")
        elif shading == "bilinear":
            kernels.raster_gouraud(ids, inv_z, intensity, f.vx, f.vy, f.vI, f.start, f.r0, f.r1,
                                   f.plane, f.poly_id)
            stages.append("raster_gouraud")
        else:
            kernels.raster_exact(ids, inv_z, intensity, f.vx, f.vy, f.start, f.r0, f.r1, f.plane,
                                 f.poly_id, f.normal, f.refl, g.eye, g.light, g.ray0, g.ray_u, g.ray_v)
            stages.append("raster_exact")
    s = g.shadows
    if s is not None and len(s) and (ids == 0).any():
        kernels.fill_shadow(ids, intensity, shadow, s.vx, s.vy, s.start, s.r0, s.r1)
        stages.append("fill_shadow")
    rgb = np.zeros((H, W, 3), dtype=np.uint8)
    i_range = (np.nan, np.nan)
    surface = ids >= 0
    if lit and len(f):
        lo, hi = kernels.intensity_range(intensity, ids)
        i_range = (float(lo) / g.unit**2, float(hi) / g.unit**2)
        kernels.to_levels(intensity, ids, lo, hi, float(scene.screen.floor), rgb)
        stages.append("post")
    elif len(f):
        colors = np.round(255.0 * np.vstack([f.refl, [[0, 0, 0]]])).astype(np.uint8)
        idx = _poly_index_per_id(f.poly_id, len(scene.cubes))
        rgb[surface] = colors[idx[ids[surface]]]
    if len(g.lines):
        l = g.lines
        kernels.draw_lines(rgb, l.x0, l.y0, l.x1, l.y1, l.colors)
        stages.append("draw_lines")
    if lit:
        intensity *= 1.0 / g.unit**2
    depth = np.full((H, W), np.inf)
    np.divide(g.unit, inv_z, out=depth, where=surface)
    return Frame(rgb=rgb, intensity=intensity, ids=ids, depth=depth, shadow=shadow, scale=g.scale,
                 intensity_range=i_range, shading=shading, stages=tuple(stages))


def _poly_index_per_id(poly_id: np.ndarray, n_cubes: int) -> np.ndarray:
    """For unshaded frames: a polygon index for each id value (any face of it)."""
    idx = np.full(n_cubes + 1, len(poly_id), dtype=np.int64)
    idx[poly_id] = np.arange(len(poly_id))
    return idx
