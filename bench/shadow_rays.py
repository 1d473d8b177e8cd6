"""Shadow rays before and after the cubes' grid: a quick timing script (not a test).

    PYTHONPATH=. python bench/shadow_rays.py [--repeat 3] [--size 640x480] [--threads 1]

For 1, 10, 100 and 1000 cubes in a grid over the demo ground (bench.peers.grid_scene's
layout) it renders shading="exact" with shadows="polygon" (no rays), shadows="exact" through
the grid (now) and shadows="exact" testing every cube (before: the grid swapped for the
empty one), checks that the two exact frames are equal, and prints the median ms a frame,
the shadow rays' share (exact minus polygon) and the rays cast (lit surface pixels).
"""
from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

import rasterjit as rj
from rasterjit import geometry


def grid_scene(n: int, width: int, height: int) -> rj.Scene:
    """The demo scene with n cubes in a square grid over its ground."""
    import dataclasses
    base = rj.demo_scene()
    g = base.ground
    m = math.ceil(math.sqrt(n))
    pitch = g.size / m
    side = min(100.0, 0.5 * pitch)
    cubes = []
    for i in range(n):
        r, c = divmod(i, m)
        x = g.center[0] - g.size / 2 + (c + 0.5) * pitch - side / 2
        y = g.center[1] - g.size / 2 + (r + 0.5) * pitch - side / 2
        k = ((0.8, 0.0, 0.0), (0.0, 0.7, 0.1), (0.1, 0.2, 0.8))[i % 3]
        cubes.append(rj.Cube(corner=(x, y, 10.0), size=side, reflectivity=k))
    return dataclasses.replace(base, cubes=tuple(cubes), axes=None, rays=None,
                               screen=dataclasses.replace(base.screen, width=width, height=height))


def _time(fn, repeat: int) -> tuple[float, object]:
    out = fn()   # warm: compiles, builds the scene's world and grid
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return 1e3 * statistics.median(ts), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--size", default="640x480")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--cubes", type=int, nargs="+", default=[1, 10, 100, 1000])
    a = ap.parse_args()
    W, H = (int(v) for v in a.size.split("x"))
    print(f"{W}x{H}, shading=exact, threads={a.threads or 'default'}, median of {a.repeat}")
    print(f"{'cubes':>6} {'rays':>8} {'polygon ms':>11} {'grid ms':>9} {'brute ms':>9} "
          f"{'rays: grid':>11} {'rays: brute':>12} {'ns/ray grid':>12} {'ns/ray brute':>13}")
    real = geometry.shadow_grid
    for n in a.cubes:
        s = grid_scene(n, W, H)
        kw = dict(shading="exact", threads=a.threads)
        t_poly, _ = _time(lambda: rj.render(s, shadows="polygon", **kw), a.repeat)
        t_grid, f_grid = _time(lambda: rj.render(s, shadows="exact", **kw), a.repeat)
        geometry.shadow_grid = lambda scene, unit, needed: geometry._NO_GRID
        try:
            t_brute, f_brute = _time(lambda: rj.render(s, shadows="exact", **kw), a.repeat)
        finally:
            geometry.shadow_grid = real
        assert np.array_equal(f_grid.rgb, f_brute.rgb) and np.array_equal(f_grid.shadow, f_brute.shadow)
        lit = f_grid.intensity.max(axis=2)
        rays = int(np.sum((f_grid.ids >= 0) & ((lit > 0) | f_grid.shadow)))
        g_rays, b_rays = t_grid - t_poly, t_brute - t_poly
        print(f"{n:>6} {rays:>8} {t_poly:>11.2f} {t_grid:>9.2f} {t_brute:>9.2f} {g_rays:>11.2f} "
              f"{b_rays:>12.2f} {1e6 * g_rays / max(rays, 1):>12.1f} {1e6 * b_rays / max(rays, 1):>13.1f}")


if __name__ == "__main__":
    main()
