"""Shadow rays before and after the cubes' grid: a quick timing script (not a test).

    PYTHONPATH=. python bench/shadow_rays.py [--repeat 3] [--size 640x480] [--threads 1]

For 1, 10, 100 and 1000 cubes in a grid over the demo ground (bench.peers.grid_scene's
layout) it renders shading="exact" with shadows="polygon" (no rays), shadows="exact" through
the grid (now) and shadows="exact" testing every cube (before: the grid swapped for the
empty one), checks that the two exact frames are equal, and prints the median ms a frame,
the shadow rays' share (exact minus polygon) and the rays cast (lit surface pixels).  A
second table times the ray test alone (kernels.shadowgrid.blocked against testing every
cube) on rays from random ground points and cube tops to the light: ns a ray, thread CPU
time, the least of the repeats, so it is steadier than the frame times on a busy machine.
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from numba import njit

import rasterjit as rj
from rasterjit import geometry, pipeline
from rasterjit.kernels import shadowgrid as sg


@njit(cache=True)
def _rays(p, own, ground, light, lo, hi, grid, use_grid):
    """How many of the rays from p (n, 3) to the light are blocked (float64, as rasterize)."""
    n_hit = 0
    geo, dims, cells, items, gcells, gitems = grid
    march = use_grid and sg.marches(dims)   # decided once, as rasterize does a row
    for i in range(p.shape[0]):
        dx, dy, dz = light[0] - p[i, 0], light[1] - p[i, 1], light[2] - p[i, 2]
        if march:
            hit = sg.blocked_in(p[i, 0], p[i, 1], p[i, 2], dx, dy, dz, own[i], ground[i], lo, hi,
                                1e-9, 1.0 - 1e-9, geo, dims, cells, items, gcells, gitems,
                                2.220446049250313e-16)
        else:
            hit = sg.test_all(p[i, 0], p[i, 1], p[i, 2], dx, dy, dz, own[i], lo, hi, 1e-9,
                              1.0 - 1e-9)
        n_hit += hit
    return n_hit


def ray_table(cubes: list[int], repeat: int, n_rays: int = 20000) -> None:
    """ns a ray of the ray test alone, grid against every cube."""
    print(f"\nthe ray test alone ({n_rays} rays: 3/4 from the ground, 1/4 from cube tops; "
          f"least thread time of {repeat})")
    print(f"{'cubes':>6} {'blocked':>8} {'ns/ray grid':>12} {'ns/ray brute':>13}")
    rng = np.random.default_rng(1)
    for n in cubes:
        s = grid_scene(n, 64, 48)
        w = geometry.world(s, pipeline.length_unit(s))
        grid = w.shadow_grid
        m = n_rays // 4
        half = s.ground.size / 2 / w.unit
        p = np.zeros((n_rays, 3))
        p[m:, :2] = rng.uniform(-half, half, (n_rays - m, 2))
        k = rng.integers(0, n, m)
        p[:m] = w.lo[k] + rng.uniform(0, 1, (m, 3)) * (w.hi[k] - w.lo[k])
        p[:m, 2] = w.hi[k, 2]
        own = np.concatenate([k, np.full(n_rays - m, -1)])
        ground = np.arange(n_rays) >= m
        lo, hi = w.lo.copy(), w.hi.copy()
        res = []
        for use in (True, False):
            hits = _rays(p, own, ground, w.Ps, lo, hi, grid, use)
            ts = []
            for _ in range(repeat):
                t = time.thread_time()
                _rays(p, own, ground, w.Ps, lo, hi, grid, use)
                ts.append(time.thread_time() - t)
            res.append((hits, 1e9 * min(ts) / n_rays))
        assert res[0][0] == res[1][0]
        print(f"{n:>6} {res[0][0]:>8} {res[0][1]:>12.1f} {res[1][1]:>13.1f}")


def grid_scene(n: int, width: int, height: int) -> rj.Scene:
    """The demo scene with n cubes in a square grid over its ground (bench.peers.grid_scene)
    on a width x height screen."""
    import dataclasses

    from bench.peers import grid_scene as peers_grid_scene
    s = peers_grid_scene(n, rj=rj)
    return dataclasses.replace(s, screen=dataclasses.replace(s.screen, width=width, height=height))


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
    ray_table(a.cubes, a.repeat)


if __name__ == "__main__":
    main()
