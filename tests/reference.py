"""A slow but obviously-correct ray-casting reference renderer: the tests' oracle.

It shares no code with the renderer.  Everything is derived from CONVENTIONS:
every pixel centre gets a ray from the eye, the nearest surface hit with
``z_v > 0`` wins, the diffuse value (seed eq. 3, Lambert-clamped) is evaluated
at the hit point, and a point is in shadow when its segment to the light
crosses a cube (slab test).  Pixels are vectorised with NumPy; cubes and the
ground are looped over in Python.

Ray parameterisation: the viewer-space ray of a pixel is ``t * (x_p/D, y_p/D, 1)``,
so the ray parameter ``t`` *is* the viewer depth ``z_v`` of the hit point.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rasterjit.scene import Cube, Ground, Scene

__all__ = ["Reference", "raycast", "viewer_rotation", "pixel_directions", "plane_lambda",
           "box_interval", "diffuse", "segment_blocked", "BACKGROUND", "GROUND"]

BACKGROUND = -1
GROUND = 0
#: Shadow-ray origins are nudged this far (relative to the point's size) along the normal.
NUDGE = 1e-9

Array = np.ndarray


@dataclass(frozen=True)
class Reference:
    """Per-pixel ground truth of a scene.

    ids: (H, W) int64, -1 background, 0 ground, k the k-th cube (from 1).
    intensity: (H, W, 3) raw seed value I_c; 0 unlit, NaN on background.
    depth: (H, W) viewer z_v of the surface point, inf on background.
    lit: (H, W) surface receives direct light.
    shadow: (H, W) surface faces the light but its segment to the light is blocked.
    """

    ids: Array
    intensity: Array
    depth: Array
    lit: Array
    shadow: Array


# ---------------------------------------------------------------------------
# camera


def viewer_rotation(eye: tuple[float, float, float]) -> tuple[Array, float]:
    """The 3x3 block R of T and rho, so that ``v = R @ w + (0, 0, rho)``."""
    xe, ye, ze = eye
    rho = math.sqrt(xe * xe + ye * ye + ze * ze)
    h = math.sqrt(xe * xe + ye * ye)
    st, ct = (ye / h, xe / h) if h > 0 else (0.0, 1.0)
    sp, cp = h / rho, ze / rho
    rot = np.array([[-st, ct, 0.0],
                    [-cp * ct, -cp * st, sp],
                    [-sp * ct, -sp * st, -cp]])
    return rot, rho


def pixel_directions(scene: Scene) -> Array:
    """World directions (H, W, 3) of the pixel-centre rays from the eye.

    Direction = R^T (x_p/D, y_p/D, 1), so eye + t * direction has z_v = t."""
    scr, cam = scene.screen, scene.camera
    if scr.scale is None:
        raise ValueError("the reference needs an explicit screen.scale (no automatic fit)")
    w, h, s, focal = scr.width, scr.height, scr.scale, cam.focal
    xp = (np.arange(w) + 0.5 - w / 2) / s
    yp = (h / 2 - (np.arange(h) + 0.5)) / s
    dv = np.empty((h, w, 3))
    dv[..., 0] = xp[None, :] / focal
    dv[..., 1] = yp[:, None] / focal
    dv[..., 2] = 1.0
    rot, _ = viewer_rotation(cam.eye)
    return dv @ rot  # row-vector form of R^T dv


# ---------------------------------------------------------------------------
# intersections


def plane_lambda(origin: Array, direction: Array, normal: Array, a: Array) -> Array:
    """Seed eq. (5): lambda = n.(a - origin) / n.direction (inf/NaN when parallel)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return (np.sum(normal * (a - origin), axis=-1)
                / np.sum(normal * direction, axis=-1))


def box_interval(origin: Array, direction: Array, lo: Array, hi: Array) -> tuple[Array, Array, Array]:
    """Slab test of rays origin + t direction against the box [lo, hi].

    Returns (t_in, t_out, axis): the ray is inside the box for t_in <= t <= t_out
    (empty when t_in > t_out); axis is the slab whose plane the ray enters last."""
    origin, direction = np.broadcast_arrays(origin, direction)
    parallel = direction == 0
    inside = (origin >= lo) & (origin <= hi)
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo - origin) / direction
        t2 = (hi - origin) / direction
    near = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    far = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    return near.max(axis=-1), far.min(axis=-1), near.argmax(axis=-1)


def ground_hit(ground: Ground, eye: Array, d: Array) -> tuple[Array, Array, Array]:
    """(t, point, normal) of the rays' hit with the one-sided ground; t = inf on a miss."""
    n = d.shape[0]
    normal = np.broadcast_to(np.array([0.0, 0.0, 1.0]), (n, 3))
    t = np.full(n, np.inf)
    if eye[2] <= 0:  # seen from below (or edge-on): not drawn
        return t, np.zeros((n, 3)), normal
    lam = plane_lambda(eye, d, normal, np.zeros(3))
    with np.errstate(invalid="ignore"):
        point = eye + lam[:, None] * d
    point[:, 2] = 0.0
    half = ground.size / 2
    cx, cy = ground.center
    ok = (np.isfinite(lam) & (lam > 0)
          & (np.abs(point[:, 0] - cx) <= half) & (np.abs(point[:, 1] - cy) <= half))
    t[ok] = lam[ok]
    return t, point, normal


def cube_hit(cube: Cube, eye: Array, d: Array) -> tuple[Array, Array, Array]:
    """(t, point, outward normal) of the rays' entry into the cube; t = inf on a miss."""
    lo, hi = np.array(cube.corner), np.array(cube.far_corner)
    t_in, t_out, axis = box_interval(eye, d, lo, hi)
    ok = (t_in <= t_out) & (t_in > 0)
    rows = np.arange(d.shape[0])
    entering_low = d[rows, axis] > 0  # moving +axis: enters through the low face
    normal = np.zeros_like(d)
    normal[rows, axis] = np.where(entering_low, -1.0, 1.0)
    with np.errstate(invalid="ignore"):
        point = eye + np.where(ok, t_in, 0.0)[:, None] * d
    point[rows, axis] = np.where(entering_low, lo[axis], hi[axis])  # exactly on the face
    return np.where(ok, t_in, np.inf), point, normal


# ---------------------------------------------------------------------------
# light


def diffuse(points: Array, normals: Array, k: Array, light: Array) -> Array:
    """Seed eq. 3, Lambert-clamped: K (n.r)/(|n||r|) / |r|^2 with r = P_s - P, 0 if n.r <= 0."""
    r = light - points
    r2 = np.sum(r * r, axis=-1)
    nr = np.sum(normals * r, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        cos = nr / (np.linalg.norm(normals, axis=-1) * np.sqrt(r2))
        value = k * (cos / r2)[..., None]
    return np.where((nr > 0)[..., None], value, 0.0)


def segment_blocked(starts: Array, end: Array, cubes: tuple[Cube, ...]) -> Array:
    """True where the open segment start -> end crosses the interior of any cube."""
    direction = end - starts
    blocked = np.zeros(starts.shape[0], dtype=bool)
    for cube in cubes:
        t_in, t_out, _ = box_interval(starts, direction, np.array(cube.corner), np.array(cube.far_corner))
        blocked |= (t_in < t_out) & (t_out > 0) & (t_in < 1)
    return blocked


def nudged(points: Array, normals: Array) -> Array:
    """The points moved a tiny relative distance along their normals (no self-shadowing)."""
    size = 1.0 + np.max(np.abs(points), axis=-1, keepdims=True)
    return points + NUDGE * size * normals


# ---------------------------------------------------------------------------
# the renderer


def nearest_hits(scene: Scene, d: Array) -> tuple[Array, Array, Array, Array]:
    """(ids, t, point, normal) of the nearest surface along each ray (ground first, then cubes)."""
    eye = np.array(scene.camera.eye)
    n = d.shape[0]
    ids = np.full(n, BACKGROUND, dtype=np.int64)
    best = np.full(n, np.inf)
    point, normal = np.zeros((n, 3)), np.zeros((n, 3))
    candidates = []
    if scene.ground is not None:
        candidates.append((GROUND, ground_hit(scene.ground, eye, d)))
    candidates += [(k, cube_hit(c, eye, d)) for k, c in enumerate(scene.cubes, start=1)]
    for k, (t, p, nrm) in candidates:
        closer = t < best
        ids[closer], best[closer] = k, t[closer]
        point[closer], normal[closer] = p[closer], nrm[closer]
    return ids, best, point, normal


def reflectivities(scene: Scene, ids: Array) -> Array:
    """K (N, 3) of the surface of each id (0 on background)."""
    table = np.zeros((len(scene.cubes) + 2, 3))  # row -1 = background
    if scene.ground is not None:
        table[GROUND] = scene.ground.reflectivity
    for k, c in enumerate(scene.cubes, start=1):
        table[k] = c.reflectivity
    return table[ids]


def raycast(scene: Scene, *, shadows: bool = True) -> Reference:
    """Ray-cast every pixel centre of ``scene`` (needs ``screen.scale``)."""
    d = pixel_directions(scene)
    h, w = d.shape[:2]
    ids, depth, point, normal = nearest_hits(scene, d.reshape(-1, 3))
    surface = ids != BACKGROUND
    n = ids.shape[0]
    intensity = np.zeros((n, 3))
    lit = np.zeros(n, dtype=bool)
    shadow = np.zeros(n, dtype=bool)
    if scene.light is not None:
        light = np.array(scene.light.position)
        facing = surface & (np.sum(normal * (light - point), axis=-1) > 0)
        if shadows:
            idx = np.flatnonzero(facing)
            shadow[idx] = segment_blocked(nudged(point[idx], normal[idx]), light, scene.cubes)
        lit = facing & ~shadow
        value = diffuse(point, normal, reflectivities(scene, ids), light)
        intensity = np.where(lit[:, None], value, 0.0)
    intensity[~surface] = np.nan
    return Reference(ids=ids.reshape(h, w), intensity=intensity.reshape(h, w, 3),
                     depth=depth.reshape(h, w), lit=lit.reshape(h, w), shadow=shadow.reshape(h, w))
