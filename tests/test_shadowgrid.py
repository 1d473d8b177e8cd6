"""Shadow rays through the cubes' grid (kernels.shadowgrid) give brute force's pixels."""
import dataclasses
import math

import numpy as np
import pytest
from numba import njit
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import rasterjit as rj
from rasterjit import geometry
from rasterjit.kernels import shadowgrid as sg

F32_ULP = float(np.finfo(np.float32).eps)
F64_ULP = float(np.finfo(np.float64).eps)


def _render_both(monkeypatch, scene, **kw):
    """The frame with the grid, and with the empty grid (every ray tests every box)."""
    fast = rj.render(scene, **kw)
    with monkeypatch.context() as m:
        m.setattr(geometry, "shadow_grid", lambda scene, unit, needed: geometry._NO_GRID)
        slow = rj.render(scene, **kw)
    return fast, slow


def _assert_same(fast, slow, what=""):
    for name in ("rgb", "shadow", "ids", "intensity", "depth"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name), err_msg=f"{name} {what}")


def _grid_of_cubes(n, light=(-20.0, 110.0, 200.0), size=(160, 120), layers=1):
    """n cubes in a square grid (in `layers` levels) over the demo ground."""
    base = rj.demo_scene()
    per = math.ceil(n / layers)
    m = math.ceil(math.sqrt(per))
    pitch = base.ground.size / m
    side = min(100.0, 0.5 * pitch)
    cubes = []
    for i in range(n):
        lvl, rest = divmod(i, per)
        r, c = divmod(rest, m)
        x = -base.ground.size / 2 + (c + 0.5) * pitch - side / 2
        y = -base.ground.size / 2 + (r + 0.5) * pitch - side / 2
        cubes.append(rj.Cube(corner=(x, y, 10.0 + 1.5 * side * lvl), size=side,
                             reflectivity=((0.8, 0.0, 0.0), (0.0, 0.7, 0.1), (0.1, 0.2, 0.8))[i % 3]))
    return dataclasses.replace(base, cubes=tuple(cubes), axes=None, rays=None,
                               light=rj.Light(light), screen=rj.Screen(width=size[0], height=size[1]))


def _stack(light):
    cubes = tuple(rj.Cube(corner=(-150 + 110 * i, -150 + 110 * j, 10 + 70 * k), size=40.0,
                          reflectivity=(0.2 + 0.2 * i, 0.5, 0.3 + 0.1 * k))
                  for i in range(3) for j in range(3) for k in range(3))
    return rj.Scene(camera=rj.Camera(eye=(400, 300, 350)), screen=rj.Screen(width=120, height=90),
                    light=rj.Light(light), ground=rj.Ground(size=600), cubes=cubes)


SCENES = {
    "demo": rj.demo_scene(),
    "stack": _stack((-100, 50, 260)),
    "level": _stack((-300, 20, 30)),          # the light level with the boxes
    "inside": _stack((-130, -130, 30)),       # the light inside a box
    "below": _stack((50, 60, -80)),           # the light below the ground
    "on_face": _stack((-150, -150, 30)),      # the light on a box's face
    "far": _stack((-3e6, 1e6, 5e6)),          # the light far away
    "low": _grid_of_cubes(30, light=(-400.0, -100.0, 40.0)),   # long shadows over the ground
    "tower": _grid_of_cubes(60, layers=4),    # cubes over cubes
}


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("name", sorted(SCENES))
def test_grid_gives_brute_forces_frame(monkeypatch, name, precision):
    fast, slow = _render_both(monkeypatch, SCENES[name], shading="exact", shadows="exact",
                              precision=precision)
    _assert_same(fast, slow, name)


@pytest.mark.parametrize("n", [1, 2, 10, 100, 1000])
def test_grids_of_cubes_give_brute_forces_frame(monkeypatch, n):
    s = _grid_of_cubes(n, layers=1 if n < 100 else 3)
    for precision in ("float64", "float32"):
        fast, slow = _render_both(monkeypatch, s, shading="exact", shadows="exact", precision=precision)
        _assert_same(fast, slow, f"{n} cubes {precision}")
        assert fast.shadow.any()


def test_benchmark_scenes_and_supersampling(monkeypatch):
    for scene in (SCENES["demo"], SCENES["low"]):
        for shading in ("flat", "bilinear"):
            fast, slow = _render_both(monkeypatch, scene, shading=shading, shadows="exact", samples=4)
            _assert_same(fast, slow, shading)


def test_cubes_shadow_cubes():
    """A cube right under the light shadows the top of a cube below it (exact shadows only)."""
    s = rj.Scene(camera=rj.Camera(eye=(300, 200, 400)), screen=rj.Screen(width=120, height=90),
                 light=rj.Light((0, 0, 300)), ground=rj.Ground(size=600),
                 cubes=(rj.Cube(corner=(-50, -50, 0), size=(100, 100, 40)),
                        rj.Cube(corner=(-20, -20, 150), size=40)))
    f = rj.render(s, "exact", shadows="exact")
    assert (f.shadow & (f.ids == 1)).any()
    assert not (rj.render(s, "exact").shadow & (f.ids == 1)).any()


# -- the kernel's ray test against testing every box, ray by ray


def _random_boxes(rng, n, below=False):
    lo = rng.uniform(-0.5, 0.4, size=(n, 3))
    lo[:, 2] = rng.uniform(-0.2 if below else 0.0, 0.3, size=n)
    hi = lo + rng.uniform(0.01, 0.2, size=(n, 3))
    return lo, hi


def _rays_at_boxes(rng, lo, hi, m):
    """Ray origins on the ground, on box faces, edges and corners, and in the open: the
    grazing cases where the slab test's rounding decides."""
    n = len(lo)
    k = rng.integers(0, n, size=m)
    t = rng.uniform(0.0, 1.0, size=(m, 3))
    p = lo[k] + t * (hi[k] - lo[k])
    snap = rng.integers(0, 3, size=(m, 3))            # 0 free, 1 lo face, 2 hi face
    p = np.where(snap == 1, lo[k], np.where(snap == 2, hi[k], p))
    ground = rng.random(m) < 0.3
    p[ground, 2] = 0.0
    p[ground, :2] = rng.uniform(-0.8, 0.8, size=(ground.sum(), 2))
    return p, ground


@pytest.mark.parametrize("ft", [np.float64, np.float32])
@pytest.mark.parametrize("seed", range(6))
def test_blocked_equals_testing_every_box(seed, ft):
    rng = np.random.default_rng(seed)
    n = [1, 3, 20, 60, 200, 500][seed]
    lo, hi = _random_boxes(rng, n, below=seed % 2 == 1)
    lights = [np.array([0.1, -0.2, 0.9]), np.array([-0.9, 0.3, 0.05]),   # high, low
              hi[0] * 0.5 + lo[0] * 0.5,                                 # inside a box
              np.array([lo[0, 0], lo[0, 1], hi[0, 2]])]                  # on a box's corner
    square = np.array([-0.9, -0.9, 0.9, 0.9])
    ulp = F32_ULP if ft is np.float32 else F64_ULP
    eps = 1e-9 if ft is np.float64 else 1e-4
    lo_f, hi_f = lo.astype(ft), hi.astype(ft)
    for L in lights:
        grid = sg.build(lo, hi, L, True, square, True)
        p, ground = _rays_at_boxes(rng, lo, hi, 400)
        p = p.astype(ft)
        Lf = L.astype(ft)
        hits = decided = 0
        for i in range(len(p)):
            px, py, pz = p[i]
            dx, dy, dz = Lf[0] - px, Lf[1] - py, Lf[2] - pz
            own = int(rng.integers(-1, n))
            args = (px, py, pz, dx, dy, dz, own)
            want = sg.test_all(*args, lo_f, hi_f, ft(eps), ft(1) - ft(eps))
            got = sg.blocked(*args, bool(ground[i]), lo_f, hi_f, ft(eps), ft(1) - ft(eps), grid, ulp)
            assert got == want, (seed, L, p[i], own)
            hits += want
        assert hits > 0


def test_ground_points_under_no_shadow_are_lit_and_decided_without_a_march():
    """The ground map's claim, point by point: a ground point outside every (grown) box's
    shadow rectangle is lit by testing every box; and the map does decide such points."""
    rng = np.random.default_rng(11)
    lo, hi = _random_boxes(rng, 40)
    L = np.array([0.2, -0.1, 0.8])
    grid = sg.build(lo, hi, L, True, np.array([-1.0, -1.0, 1.0, 1.0]), True)
    geo, dims, gcells, gitems = grid[0], grid[1], grid[4], grid[5]
    assert dims[sg._MAP] == sg.MAP_ON
    empty_cells = 0
    for _ in range(3000):
        x, y = rng.uniform(-1, 1, size=2)
        d = L - np.array([x, y, 0.0])
        shadowed = sg.test_all(x, y, 0.0, d[0], d[1], d[2], -1, lo, hi, 1e-9, 1 - 1e-9)
        in_union = geo[sg._MA] <= x <= geo[sg._MB] and geo[sg._MA + 1] <= y <= geo[sg._MB + 1]
        if not in_union:
            assert not shadowed
            empty_cells += 1
            continue
        mx, my = dims[sg._MX], dims[sg._MX + 1]
        i = min(max(int(math.floor((x - geo[sg._MO]) * geo[sg._MI])), 0), mx - 1)
        j = min(max(int(math.floor((y - geo[sg._MO + 1]) * geo[sg._MI + 1])), 0), my - 1)
        listed = set(gitems[gcells[j * mx + i]:gcells[j * mx + i + 1]].tolist())
        if not listed:
            empty_cells += 1
        # every box the ray passes through is listed in its cell
        for k in range(len(lo)):
            if sg._test_list(x, y, 0.0, d[0], d[1], d[2], -1, lo, hi, 1e-9, 1 - 1e-9,
                             np.array([k]), 0, 1):
                assert k in listed
    assert empty_cells > 300


def test_ground_map_is_off_when_a_box_reaches_the_light():
    lo = np.array([[0.0, 0.0, 0.0], [0.3, 0.3, 0.0]])
    hi = np.array([[0.1, 0.1, 0.1], [0.4, 0.4, 0.5]])
    square = np.array([-1.0, -1.0, 1.0, 1.0])
    assert sg.build(lo, hi, np.array([0.0, 0.0, 0.45]), True, square, True)[1][sg._MAP] == sg.MAP_OFF
    assert sg.build(lo, hi, np.array([0.0, 0.0, 0.9]), True, square, True)[1][sg._MAP] == sg.MAP_ON
    assert sg.build(lo, hi, np.array([0.0, 0.0, -0.9]), True, square, True)[1][sg._MAP] == sg.MAP_OFF
    assert sg.build(lo, hi, np.array([0.0, 0.0, 0.9]), True, square, False)[1][sg._MAP] == sg.MAP_OFF


def test_every_box_is_in_every_cell_its_grown_bounds_meet():
    rng = np.random.default_rng(5)
    lo, hi = _random_boxes(rng, 150, below=True)
    geo, dims, cells, items = sg.build(lo, hi, np.zeros(3), False, np.zeros(4), False)[:4]
    nx, ny, nz = dims[:3]
    assert nx * ny * nz > 1
    pad = geo[sg._PAD]
    for c in range(nx * ny * nz):
        i, j, k = c % nx, (c // nx) % ny, c // (nx * ny)
        c0 = geo[0:3] + np.array([i, j, k]) * geo[3:6]
        c1 = c0 + geo[3:6]
        meets = np.all((lo - pad <= c1) & (hi + pad >= c0), axis=1)
        assert set(items[cells[c]:cells[c + 1]].tolist()) == set(np.flatnonzero(meets).tolist())


def test_march_visits_few_cells_per_ray():
    """The grid's point: a ray through a 1000-box scene tests a few boxes, not 1000."""
    lo, hi = _grid_of_cubes_arrays(1000)
    grid = sg.build(lo, hi, np.zeros(3), False, np.zeros(4), False)
    dims, cells = grid[1], grid[2]
    assert dims[0] * dims[1] * dims[2] >= 1000
    counts = np.diff(cells)
    assert counts.max() <= 8


def _grid_of_cubes_arrays(n):
    m = math.ceil(n ** (1 / 3))
    idx = np.array([(i, j, k) for i in range(m) for j in range(m) for k in range(m)][:n], float)
    lo = -0.5 + idx / m
    return lo, lo + 0.5 / m


@st.composite
def random_scene(draw):
    n = draw(st.integers(sg.BRUTE_MAX + 1, 2 * sg.BRUTE_MAX + 10))   # enough to march
    cubes = []
    for i in range(n):
        corner = tuple(draw(st.floats(-200, 200, allow_nan=False)) for _ in range(2)) + \
            (draw(st.floats(-50, 150)),)
        size = tuple(draw(st.floats(2, 80)) for _ in range(3))
        cubes.append(rj.Cube(corner=corner, size=size, reflectivity=(0.7, 0.5, 0.3)))
    light = (draw(st.floats(-400, 400)), draw(st.floats(-400, 400)), draw(st.floats(-100, 400)))
    eye = (draw(st.floats(300, 600)), draw(st.floats(-600, 600)), draw(st.floats(150, 600)))
    return rj.Scene(camera=rj.Camera(eye=eye), screen=rj.Screen(width=64, height=48),
                    light=rj.Light(light), ground=rj.Ground(size=800.0), cubes=tuple(cubes))


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(s=random_scene(), precision=st.sampled_from(["float64", "float32"]))
def test_random_scenes_give_brute_forces_frame(monkeypatch, s, precision):
    try:
        fast, slow = _render_both(monkeypatch, s, shading="exact", shadows="exact", precision=precision)
    except rj.SceneError:   # a camera inside a cube
        return
    _assert_same(fast, slow)


def test_the_frame_tests_use_the_grid():
    """Scenes of up to BRUTE_MAX cubes test every cube; the scenes above have more."""
    assert sum(len(s.cubes) > sg.BRUTE_MAX for s in SCENES.values()) >= 6


def _slab_reference(p, d, lo, hi, t_min, t_max, ft):
    """The slab test without the division-free rejection (numpy scalars of type ft)."""
    t0, t1 = ft(t_min), ft(t_max)
    for a in range(3):
        if d[a] == 0:
            if p[a] <= lo[a] or p[a] >= hi[a]:
                return False
            continue
        ta, tb = (lo[a] - p[a]) / d[a], (hi[a] - p[a]) / d[a]
        ta, tb = min(ta, tb), max(ta, tb)
        t0, t1 = max(t0, ta), min(t1, tb)
        if t0 >= t1:
            return False
    return True


@pytest.mark.parametrize("ft", [np.float64, np.float32])
def test_segment_hits_box_rejection_agrees_with_the_slab_test(ft):
    """The bounding-box rejection before the slab test changes no answer, nor does the
    branchless form of the test that the ground's rays use (hits_box_lanes), also for
    segments that end on a slab's plane, lie in one, or run parallel to an axis."""
    rng = np.random.default_rng(5)
    lo = np.array([[0.0, 0.0, 0.0]], ft)
    hi = np.array([[0.5, 0.25, 1.0]], ft)
    grid_vals = np.array([-0.5, 0.0, 0.125, 0.25, 0.5, 1.0, 1.5], ft)
    t_min = ft(1e-9 if ft is np.float64 else 1e-4)
    t_max = ft(1) - t_min
    hits = 0
    with np.errstate(divide="ignore", invalid="ignore"):
        for i in range(4000):
            if i % 2:
                p = rng.choice(grid_vals, 3)
                q = rng.choice(grid_vals, 3)
            else:
                p = rng.uniform(-0.5, 1.5, 3).astype(ft)
                q = rng.uniform(-0.5, 1.5, 3).astype(ft)
            d = (q - p).astype(ft)
            want = _slab_reference(p, d, lo[0], hi[0], t_min, t_max, ft)
            got = sg.segment_hits_box(p[0], p[1], p[2], d[0], d[1], d[2], lo, hi, 0, t_min, t_max)
            assert got == want, (p, q)
            lanes = sg.hits_box_lanes(p[0], p[1], p[2], d[0], d[1], d[2], *lo[0], *hi[0], t_min,
                                      t_max)
            assert lanes == want, ("branchless", p, q)
            hits += want
    assert 200 < hits < 3800


@njit(error_model="numpy")
def under_no_shadow(px, py, pz, dx, dy, dz, geo, dims, ulp):
    """The map's outer test as the raster kernel's ground runs make it (kernels.raster
    _shadow_rays_row): the map on, and lit_by_map of the grid's bounds."""
    pad, ax, ay, bx, by = sg.map_bounds(geo)
    return sg.map_on(dims) and sg.lit_by_map(px, py, pz, dx, dy, dz, pad, ax, ay, bx, by, ulp)


@pytest.mark.parametrize("n", [1, 3, sg.BRUTE_MAX])
def test_under_no_shadow_only_for_lit_ground_points(n):
    """The map's outer test, which scenes of few boxes use before testing every box: a
    ground point it calls lit is lit by testing every box, and it does call many lit."""
    rng = np.random.default_rng(n)
    lo, hi = _random_boxes(rng, n)
    L = np.array([0.2, -0.1, 0.8])
    geo, dims = sg.build(lo, hi, L, True, np.array([-1.0, -1.0, 1.0, 1.0]), True)[:2]
    assert not sg.marches(dims)
    decided = 0
    for _ in range(2000):
        x, y = rng.uniform(-1, 1, size=2)
        z = rng.choice([0.0, 1e-7, -1e-7])
        d = L - np.array([x, y, z])
        if under_no_shadow(x, y, z, d[0], d[1], d[2], geo, dims, F64_ULP):
            decided += 1
            assert not sg.test_all(x, y, z, d[0], d[1], d[2], -1, lo, hi, 1e-9, 1 - 1e-9)
    assert decided > 200
    # the empty grid decides nothing
    e_geo, e_dims = sg.empty()[:2]
    assert not under_no_shadow(0.9, 0.9, 0.0, L[0] - 0.9, L[1] - 0.9, L[2], e_geo, e_dims, F64_ULP)


@njit(error_model="numpy")
def _under_no_shadow_branching(px, py, pz, dx, dy, dz, geo, dims, ulp):
    """The map's outer test as the raster kernel made it before its ground loop lost its
    branches: each test returns early."""
    if dims[sg._MAP] != sg.MAP_ON:
        return False
    m = max(abs(px), abs(py), abs(pz))
    if not 32.0 * ulp * (m + 2.0) <= geo[sg._PAD]:
        return False
    zpz = np.float64(pz)
    ez = np.float64(dz)
    if not (abs(zpz) <= 0.25 * geo[sg._PAD] and ez > 0.0):
        return False
    s = -zpz / ez
    gx = np.float64(px) + s * np.float64(dx)
    gy = np.float64(py) + s * np.float64(dy)
    return gx < geo[sg._MA] or gx > geo[sg._MB] or gy < geo[sg._MA + 1] or gy > geo[sg._MB + 1]


@njit(error_model="numpy")
def _decisions(p, d, geo, dims, ulp):
    out = np.empty((len(p), 2), np.bool_)
    for i in range(len(p)):
        out[i, 0] = under_no_shadow(p[i, 0], p[i, 1], p[i, 2], d[i, 0], d[i, 1], d[i, 2], geo, dims, ulp)
        out[i, 1] = _under_no_shadow_branching(p[i, 0], p[i, 1], p[i, 2], d[i, 0], d[i, 1], d[i, 2],
                                               geo, dims, ulp)
    return out


@pytest.mark.parametrize("ft", [np.float64, np.float32])
def test_the_branch_free_map_test_decides_as_the_branching_one(ft):
    """The ground's mark loop (kernels.raster) computes every term of the map's test, where
    the branching form stopped at the first false one: the same decision for every point,
    the light level with it (a division by zero), below it, at infinity or NaN included."""
    rng = np.random.default_rng(7)
    lo, hi = _random_boxes(rng, 5)
    L = np.array([0.2, -0.1, 0.8])
    geo, dims = sg.build(lo, hi, L, True, np.array([-1.0, -1.0, 1.0, 1.0]), True)[:2]
    pad = geo[sg._PAD]
    n = 20000
    p = rng.uniform(-1.2, 1.2, (n, 3))
    p[:, 2] = rng.choice([0.0, -0.0, 1e-7, -1e-7, 0.2 * pad, 0.3 * pad, 0.25 * pad, 1.0], n)
    d = L - p
    special = [0.0, -0.0, np.inf, -np.inf, np.nan, 1e300, -1e300, 5e-324]
    for col in range(6):                       # each coordinate made special in some points
        rows = rng.choice(n, 300, replace=False)
        target = p if col < 3 else d
        target[rows, col % 3] = rng.choice(special, 300)
    d[rng.choice(n, 500, replace=False), 2] = 0.0   # the light level with the point
    ulp = float(np.finfo(ft).eps)
    with np.errstate(all="ignore"):
        pf, df = p.astype(ft), d.astype(ft)
    got = _decisions(pf, df, geo, dims, ulp)
    assert (got[:, 0] == got[:, 1]).all()
    assert 1000 < got[:, 0].sum() < n - 1000    # both answers are common
    off = dims.copy()
    off[sg._MAP] = sg.MAP_OFF
    assert not _decisions(pf, df, geo, off, ulp).any()


@pytest.mark.parametrize("ft", [np.float64, np.float32])
@pytest.mark.parametrize("n, own", [(1, -1), (2, -1), (2, 0), (3, 1)])
def test_rays_box_by_box_shadow_the_pixels_ray_by_ray_does(ft, n, own):
    """The raster kernel's vectorised shadow rays of a run (_rays_lanes: every box in turn
    over the run's columns) shadow exactly the marked pixels whose ray, tested alone
    against every box but ``own`` (test_all), is blocked, and leave the others' shades."""
    from helpers import python_callable
    from rasterjit.kernels import raster
    lanes = python_callable(raster._rays_lanes)
    rng = np.random.default_rng(10 * n + own)
    x0 = rng.uniform(-0.8, 0.4, n)      # boxes across the rays from the row to the light
    lo = np.stack([x0, np.full(n, -0.05), rng.uniform(0.1, 0.3, n)], 1).astype(ft)
    hi = (lo + np.array([0.25, 0.09, 0.1])).astype(ft)
    W = 400
    # pixel rays over the ground x in [-1, 1] along a row, some a little off it
    cam = tuple(ft(v) for v in (0.0, 0.0, 1.0, -1.0, 0.05, -1.0, 2.0 / W, 0.0, 0.0, 0.0, 0.0, 0.0))
    izr = (1.0 + rng.choice([0.0, 1e-7, -1e-7], W)).astype(ft)
    L = np.array([0.2, -0.1, 0.8], ft)
    mark = (rng.uniform(size=W) < 0.8).astype(np.uint8)
    shr = rng.uniform(0.5, 1.0, W).astype(ft)
    sr = np.zeros(W, np.bool_)
    yc = ft(3.5)
    eps = ft(1e-9 if ft is np.float64 else 1e-4)
    t_min, t_max = eps, ft(1) - eps
    want_sr = np.zeros(W, np.bool_)
    for col in range(W):
        px, py, pz = raster.surface_point(col, izr[col], yc, cam, ft)
        if mark[col] and sg.test_all(px, py, pz, L[0] - px, L[1] - py, L[2] - pz, own, lo, hi,
                                     t_min, t_max):
            want_sr[col] = True
    want_shr = np.where(want_sr, ft(0), shr)
    lanes(5, W - 3, mark, own, izr, shr, sr, yc, cam, L[0], L[1], L[2], lo, hi, t_min, t_max, ft)
    want_sr[:5] = want_sr[W - 3:] = False
    want_shr[:5], want_shr[W - 3:] = shr[:5], shr[W - 3:]
    np.testing.assert_array_equal(sr, want_sr)
    np.testing.assert_array_equal(shr, want_shr)
    assert 10 < want_sr.sum() < W - 10
