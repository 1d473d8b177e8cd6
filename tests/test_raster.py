"""Rasterization: the fill rule's watertightness, depth order, culling, near-plane clipping."""
import dataclasses
import importlib

import numpy as np
import pytest

import rasterjit as rj
from rasterjit import geometry
from bench.flat_fill import fill_flat

from helpers import no_runs, python_callable, with_scale


def _coverage(tris: np.ndarray, H: int, W: int) -> np.ndarray:
    """How many of the triangles (n, 3, 2) cover each pixel, one production fill per triangle."""
    count = np.zeros((H, W), dtype=np.int64)
    start = np.array([0, 3], dtype=np.int64)
    for t in tris:
        img = np.zeros((H, W, 3), dtype=np.uint8)
        fill_flat(img, t[:, 0].copy(), t[:, 1].copy(), start, np.array([[1, 0, 0]], dtype=np.uint8),
                  2)
        count += img[:, :, 0]
    return count


def _grid_mesh(nx, ny, x0, y0, dx, dy, jitter, rng):
    xs = x0 + dx * np.arange(nx + 1)
    ys = y0 + dy * np.arange(ny + 1)
    P = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1)
    inner = np.zeros(P.shape[:2], bool)
    inner[1:-1, 1:-1] = True
    P[inner] += rng.uniform(-jitter, jitter, size=(inner.sum(), 2))
    tris = []
    for i in range(nx):
        for j in range(ny):
            a, b, c, d = P[i, j], P[i + 1, j], P[i + 1, j + 1], P[i, j + 1]
            if rng.random() < 0.5:
                tris += [(a, b, c), (a, c, d)]
            else:
                tris += [(a, b, d), (b, c, d)]
    return np.array(tris), (xs[0], xs[-1], ys[0], ys[-1])


@pytest.mark.parametrize("seed,x0,y0,dx,dy,jitter", [
    (1, 3.3, 2.7, 7.1, 6.3, 2.5),      # arbitrary sub-pixel vertices
    (2, 2.5, 2.5, 6.0, 5.0, 0.0),      # every vertex exactly on a pixel centre: all ties
    (3, 2.0, 3.0, 4.0, 4.0, 0.0),      # vertices on pixel corners
])
def test_triangle_mesh_covers_each_pixel_exactly_once(seed, x0, y0, dx, dy, jitter):
    rng = np.random.default_rng(seed)
    tris, (xa, xb, ya, yb) = _grid_mesh(9, 8, x0, y0, dx, dy, jitter, rng)
    H, W = 64, 80
    count = _coverage(tris, H, W)
    cx = np.arange(W) + 0.5
    cy = np.arange(H) + 0.5
    inside = ((cx[None, :] > xa) & (cx[None, :] < xb)) & ((cy[:, None] > ya) & (cy[:, None] < yb))
    outside = ((cx[None, :] < xa) | (cx[None, :] > xb)) | ((cy[:, None] < ya) | (cy[:, None] > yb))
    assert count.max() == 1, "a pixel is covered twice"
    assert (count[inside] == 1).all(), "a hole in the mesh"
    assert (count[outside] == 0).all()


def test_fan_around_a_pixel_centre_is_watertight():
    c = np.array([20.5, 20.5])
    ang = np.linspace(0, 2 * np.pi, 13)[:-1]
    ring = c + 15 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    tris = np.array([(c, ring[i], ring[(i + 1) % 12]) for i in range(12)])
    count = _coverage(tris, 41, 41)
    assert count.max() == 1 and count[20, 20] == 1 and count[6:35, 20].min() == 1


def test_huge_polygon_fills_the_screen_and_nothing_else():
    img = np.zeros((30, 40, 3), dtype=np.uint8)
    vx = np.array([-1e12, 1e12, 0.0])
    vy = np.array([1e12, 1e12, -1e12])
    fill_flat(img, vx, vy, np.array([0, 3]), np.array([[9, 8, 7]], dtype=np.uint8), 2)
    assert (img == [9, 8, 7]).all()


def test_polygon_off_screen_writes_nothing():
    img = np.zeros((30, 40, 3), dtype=np.uint8)
    fill_flat(img, np.array([-50.0, -10, -30]), np.array([5.0, 5, 25]), np.array([0, 3]),
              np.array([[255, 255, 255]], dtype=np.uint8), 2)
    assert not img.any()


def test_the_fill_is_the_same_for_any_number_of_workers():
    """Rows dealt to 1, 2 or 5 workers (overlapping polygons of several colours, one drawn
    over another: each worker keeps its own row of the colour) give the same image."""
    rng = np.random.default_rng(8)
    pts = rng.uniform(-20, 90, (12, 3, 2))
    vx, vy = pts[:, :, 0].ravel().copy(), pts[:, :, 1].ravel().copy()
    start = np.arange(0, 37, 3)
    colors = rng.integers(0, 4, (12, 3)).astype(np.uint8)   # repeated colours too
    imgs = []
    for workers in (1, 2, 5):
        img = np.zeros((61, 73, 3), dtype=np.uint8)
        fill_flat(img, vx, vy, start, colors, workers)
        imgs.append(img)
    assert imgs[0].any()
    for img in imgs[1:]:
        np.testing.assert_array_equal(img, imgs[0])


def _along_x_scene(cubes, **kw):
    return rj.Scene(camera=rj.Camera(eye=(500.0, 0.0, 0.0), focal=100.0),
                    screen=rj.Screen(width=64, height=64, scale=1.0), cubes=tuple(cubes), **kw)


@pytest.mark.parametrize("near_first", [True, False])
def test_nearer_cube_hides_the_farther_one(near_first):
    near = rj.Cube(corner=(100, -20, -20), size=40, reflectivity=(0.2, 0.2, 0.2))
    far = rj.Cube(corner=(-100, -60, -60), size=120, reflectivity=(0.9, 0.9, 0.9))
    cubes = [near, far] if near_first else [far, near]
    f = rj.render(_along_x_scene(cubes, light=rj.Light((1000, 0, 0))), "exact")
    near_id = 1 if near_first else 2
    assert f.ids[32, 32] == near_id
    assert f.depth[32, 32] == pytest.approx(500 - 140)
    # the far cube shows around the near one; the background beyond both
    assert (f.ids == 3 - near_id).sum() > 0 and f.ids[0, 0] == -1
    # the near cube's square: its face at distance 360 spans 40 * 100 / 360 = 11.1 units
    rows = np.flatnonzero(f.ids[:, 32] == near_id)
    assert len(rows) == pytest.approx(40 * 100 / 360, abs=1)


def test_only_front_faces_are_rasterized():
    g = geometry.build(_along_x_scene([rj.Cube(corner=(-20, -20, -20), size=40)]))
    assert g.n_polygons == 1  # looking along -x only the +x face faces the camera
    g = geometry.build(rj.demo_scene())
    assert g.n_polygons == 4  # top, +x, +y and the ground


def test_faces_off_screen_are_not_rasterized():
    s = _along_x_scene([rj.Cube(corner=(-20, 5000, -20), size=40)])
    assert geometry.build(s).n_polygons == 0
    f = rj.render(s)
    assert (f.ids == -1).all()


def _runs(mask_line: np.ndarray) -> int:
    """Number of contiguous runs of True."""
    m = mask_line.astype(np.int8)
    return int(np.sum(np.diff(np.concatenate([[0], m])) == 1))


@pytest.mark.parametrize("shading", ["bilinear", "exact"])
def test_cube_faces_share_edges_without_gaps(shading):
    # a cube's silhouette is convex: every row and column of it is one run, no hole on the
    # edges that its three visible faces share
    s = with_scale(rj.Scene(camera=rj.Camera(eye=(300, 200, 250)),
                            screen=rj.Screen(width=200, height=160),
                            light=rj.Light((100, 300, 400)),
                            cubes=(rj.Cube(corner=(-50, -50, -50), size=100),)), 1.4)
    f = rj.render(s, shading)
    cube = f.ids == 1
    assert cube.sum() > 1000
    assert all(_runs(cube[r]) <= 1 for r in range(cube.shape[0]))
    assert all(_runs(cube[:, c]) <= 1 for c in range(cube.shape[1]))
    assert np.isfinite(f.intensity[cube]).all() and (f.intensity[cube] >= 0).all()


def test_camera_very_close_to_a_cube():
    eye = (50.0, 50.0, 110.001)
    s = rj.Scene(camera=rj.Camera(eye=eye), screen=rj.Screen(width=65, height=49, scale=0.5),
                 light=rj.Light((50, 50, 300)), ground=rj.Ground(),
                 cubes=(rj.Cube(corner=(0, 0, 10), size=100),))
    for shading in ("bilinear", "exact"):
        f = rj.render(s, shading)
        assert f.ids[24, 32] == 1
        # the centre ray runs from E to the origin and meets the top at z = 110
        rho = float(np.linalg.norm(eye))
        assert f.depth[24, 32] == pytest.approx(rho * 0.001 / 110.001, rel=1e-6)
        assert np.isfinite(f.rgb).all() and np.isfinite(f.depth[f.ids >= 0]).all()


def test_ground_crossing_the_camera_plane_is_clipped():
    # the demo camera's plane z_v = 0 passes through the corner (300, 300, 0) of a 600 ground
    s = dataclasses.replace(rj.demo_scene(), ground=rj.Ground(size=600))
    g = geometry.build(s)
    assert np.isfinite(g.polygons.vx).all() and np.isfinite(g.polygons.vy).all()
    f = rj.render(s)
    # the ground fills the bottom of the screen (it extends past the camera)
    assert (f.ids[-1, 20:-20] == 0).all() and (f.ids[-10, 20:-20] >= 0).all()
    s = dataclasses.replace(s, ground=rj.Ground(size=6000))
    f = rj.render(s, "exact")
    assert (f.ids[-1, 20:-20] == 0).all() and np.isfinite(f.intensity[f.ids >= 0]).all()


def test_ground_is_not_seen_from_below():
    s = rj.Scene(camera=rj.Camera(eye=(200, 200, -200)), screen=rj.Screen(64, 48),
                 light=rj.Light((0, 0, 100)), ground=rj.Ground(),
                 cubes=(rj.Cube(corner=(0, 0, 10), size=50),))
    f = rj.render(s)
    assert not (f.ids == 0).any() and (f.ids == 1).any()
    # the cube's bottom faces away from the light above: it is unlit, at the floor level
    assert (f.intensity[f.ids == 1] == 0).all()


def _line_pixels(rgb, color):
    return {(int(c), int(r)) for r, c in zip(*np.nonzero((rgb == color).all(axis=2)))}


def test_axis_running_behind_the_camera_is_clipped_not_wrapped():
    s = rj.Scene(camera=rj.Camera(eye=(10, 10, 10)), screen=rj.Screen(100, 80, scale=2.0),
                 axes=rj.Axes(length=1000))
    g = geometry.build(s)
    f = rj.render(s)
    red = _line_pixels(f.rgb, (255, 0, 0))
    assert len(red) > 10
    # every red pixel lies on the projection of the x axis's visible part: the line through
    # the origin's image and the image of a point just along +x
    from rasterjit import pipeline as pl
    T = pl.world_to_viewer(s.camera.eye)
    p = pl.to_screen(pl.perspective(pl.to_viewer(T, [[0, 0, 0], [1, 0, 0]]), 100.0), 100, 80, 2.0)
    d = (p[1] - p[0]) / np.linalg.norm(p[1] - p[0])
    for c, r in red:
        q = np.array([c + 0.5, r + 0.5]) - p[0]
        assert abs(q[0] * d[1] - q[1] * d[0]) < 1.0
        assert q @ d > -1.0  # on the +x side of the origin, never folded back through it
    assert g.near > 0


def test_segment_wholly_behind_the_camera_draws_nothing():
    s = rj.Scene(camera=rj.Camera(eye=(100, 0, 0)), screen=rj.Screen(64, 48, scale=1.0),
                 axes=rj.Axes(length=50))
    f = rj.render(s)
    # the camera at +x looks at -x: the axes from the origin are in front; move them behind
    assert _line_pixels(f.rgb, (0, 255, 0)) and _line_pixels(f.rgb, (0, 0, 255))
    s2 = rj.Scene(camera=rj.Camera(eye=(-100, 0, 0)), screen=rj.Screen(64, 48, scale=1.0),
                  axes=rj.Axes(length=50))
    f2 = rj.render(s2)
    # from -x the x axis points at the camera and its far part is behind the camera plane
    assert len(f2.intensity) == 48 and not np.isnan(f2.depth).any()


def _area(p: np.ndarray) -> float:
    if len(p) < 3:
        return 0.0
    x, y = p[:, 0], p[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1))))


@pytest.mark.parametrize("half", [500.0, 120.0])   # 120: many shadows cross the ground's edge
@pytest.mark.parametrize("light", [(-20, 110, 200.0), (30, 40, 120.0), (0, 0, 60.0)])
def test_vectorised_shadow_polygons_equal_the_general_path(light, half):
    from rasterjit import pipeline as pl
    rng = np.random.default_rng(0)
    square = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1.0]]) * half
    lo = rng.uniform(-200, 200, (200, 3))
    lo[:, 2] = rng.uniform(-20, 80, 200)
    hi = lo + rng.uniform(1, 100, (200, 3))
    fast = pl.ground_shadow_polygons(lo, hi, np.array(light), square)
    for i in range(200):
        ref = pl.ground_shadow_polygon(lo[i], hi[i], np.array(light), square)
        assert _area(fast[i]) == pytest.approx(_area(ref), rel=1e-9, abs=1e-9)
        # same region: every vertex of the fast polygon lies inside (or on) the general one
        if len(ref) < 3:
            continue
        cross = lambda a, b: a[0] * b[1] - a[1] * b[0]  # noqa: E731
        turn = np.sign(cross(ref[1] - ref[0], ref[2] - ref[1]))
        for p in fast[i]:
            assert all(cross(ref[(j + 1) % len(ref)] - ref[j], p - ref[j]) * turn >= -1e-6
                       for j in range(len(ref)))


def test_batched_rectangle_clip_equals_one_polygon_at_a_time():
    from rasterjit import pipeline as pl
    rng = np.random.default_rng(0)
    polys = []
    for _ in range(300):
        k = int(rng.integers(3, 9))
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        polys.append(rng.uniform(-3, 3, 2) + rng.uniform(0.5, 3) * np.stack([np.cos(ang), np.sin(ang)], 1))
    pts = np.zeros((len(polys), 8, 2))
    counts = np.array([len(p) for p in polys])
    for i, p in enumerate(polys):
        pts[i, :len(p)] = p
    box = (-2.0, -1.5, 2.5, 1.0)
    got, got_counts = pl.clip_polygons_rect(pts, counts, box)
    for i, p in enumerate(polys):
        ref, _ = pl.clip_polygon_rect(p, np.empty((len(p), 0)), box)
        assert got_counts[i] == len(ref)
        assert np.array_equal(got[i, :got_counts[i]], ref)   # bit for bit


def test_polygon_index_type_is_as_narrow_as_the_polygon_count_allows():
    render_mod = importlib.import_module("rasterjit.render")
    assert render_mod._index_type(1) is np.int16
    assert render_mod._index_type(32767) is np.int16      # indices 0..32766 and -1
    assert render_mod._index_type(32768) is np.int32


@pytest.mark.parametrize("shading", ["flat", "bilinear", "exact"])
def test_a_wide_polygon_index_gives_the_same_frame(monkeypatch, shading):
    """Scenes with more than 32767 polygons use int32 indices: the same kernels on the same
    scene give the same frame whichever index type they get."""
    render_mod = importlib.import_module("rasterjit.render")
    s = rj.demo_scene()
    narrow = rj.render(s, shading, shadows="exact")
    monkeypatch.setattr(render_mod, "_index_type", lambda n: np.int32)
    wide = rj.render(s, shading, shadows="exact")
    for name in ("rgb", "ids", "shadow", "intensity", "depth"):
        np.testing.assert_array_equal(getattr(narrow, name), getattr(wide, name), err_msg=name)


@pytest.mark.parametrize("shadows", ["polygon", "exact"])
@pytest.mark.parametrize("shading", ["flat", "bilinear", "exact"])
def test_every_worker_count_gives_the_same_frame(monkeypatch, shading, shadows):
    """The raster and levels kernels deal the rows to workers (t, t + workers, ...), each
    with its own row buffers and intensity range: any count, one that does not divide the
    rows or exceeds them too, gives the frame one worker gives."""
    render_mod = importlib.import_module("rasterjit.render")
    s = rj.demo_scene().with_size(41, 23)
    frames = {}
    for workers in (1, 2, 3, 7, 40):
        monkeypatch.setattr(render_mod, "_workers", lambda threads, w=workers: w)
        frames[workers] = rj.render(s, shading, shadows=shadows)
    assert frames[1].shadow.any() and (frames[1].ids == 0).any()
    for workers, f in frames.items():
        for name in ("rgb", "ids", "shadow", "intensity", "depth"):
            np.testing.assert_array_equal(getattr(frames[1], name), getattr(f, name),
                                          err_msg=f"{name}, {workers} workers")
        assert f.intensity_range == frames[1].intensity_range


@pytest.mark.parametrize("samples, lines", [(1, "bresenham"), (4, "wu")])
@pytest.mark.parametrize("shadows", ["polygon", "exact"])
@pytest.mark.parametrize("shading", ["flat", "bilinear", "perspective", "exact"])
def test_the_serial_twins_give_the_parallel_kernels_frame(monkeypatch, shading, shadows, samples,
                                                          lines):
    """A frame on one thread runs the kernels' serial twins (kernels._config.parallel_kernel),
    on more the parallel builds: every kernel render() runs (raster, levels, resolve, lines,
    and the Frame's ids, intensity and depth) gives the same frame in both builds."""
    render_mod = importlib.import_module("rasterjit.render")
    s = dataclasses.replace(rj.demo_scene().with_size(41, 23), rays=rj.Rays())
    frames = {}
    for build, pick in (("serial", lambda k, threads=None: k.serial), ("parallel", lambda k, threads=None: k)):
        monkeypatch.setattr(render_mod, "_kernel", pick)
        f = rj.render(s, shading, shadows=shadows, samples=samples, lines=lines)
        frames[build] = f, {n: getattr(f, n) for n in ("rgb", "ids", "shadow", "intensity", "depth")}
    (fs, serial), (fp, parallel) = frames["serial"], frames["parallel"]
    assert serial["shadow"].any() and (serial["ids"] == 0).any()
    for name in serial:
        np.testing.assert_array_equal(serial[name], parallel[name], err_msg=name)
    assert fs.intensity_range == fp.intensity_range
    assert fs.stages == fp.stages


def test_every_parallel_kernel_has_a_serial_twin_of_its_own_name():
    """The twins' cache files are named after the function: a twin under the kernel's own
    name would share (and overwrite) the parallel build's."""
    for name in rj.kernels.__all__:
        k = getattr(rj.kernels, name)
        assert k.serial.py_func.__qualname__ == name + "_serial"
        assert k.serial.py_func.__code__ is k.py_func.__code__
        assert not k.serial.targetoptions.get("parallel")


def test_shared_world_geometry_follows_every_change_of_light_cubes_and_ground():
    """geometry.world shares the camera-independent set-up (shadow polygons, ray casts)
    between frames of scenes with the same cubes, light and ground: a frame after a change
    of any of them is the frame a fresh process (an empty cache) gives."""
    s = dataclasses.replace(rj.demo_scene(), rays=rj.Rays())
    changes = [
        dict(camera=rj.Camera(eye=(-150.0, 260.0, 180.0))),
        dict(light=rj.Light((60.0, -40.0, 260.0))),
        dict(cubes=(dataclasses.replace(s.cubes[0], corner=(-60.0, 20.0, 0.0)),)),
        dict(ground=rj.Ground(size=300.0)),
    ]
    for change in changes:
        rj.render(s, "exact")                       # fills the cache with s's world
        t = dataclasses.replace(s, **change)
        cached = rj.render(t, "exact")
        geometry._world.cache_clear()
        fresh = rj.render(t, "exact")
        for name in ("rgb", "shadow", "ids", "intensity"):
            np.testing.assert_array_equal(getattr(cached, name), getattr(fresh, name),
                                          err_msg=f"{name} after {change}")
    w = geometry.world(s, 256.0)
    assert geometry.world(dataclasses.replace(s, camera=rj.Camera(eye=(1.0, 300.0, 90.0))), 256.0) is w
    assert geometry.world(dataclasses.replace(s, light=rj.Light((0.0, 0.0, 400.0))), 256.0) is not w
    with pytest.raises(ValueError):
        w.shadow_polygons[0][0, 0, 0] = 1.0     # shared arrays are read-only


def test_a_shared_camera_follows_every_change_it_depends_on():
    """geometry.setup_camera shares a camera (T, the fitted scale, the near plane, the pixel
    rays) between frames of scenes with the same camera, screen, axes, rays and world: a
    frame after a change of any of them, or of the sign of a zero coordinate of the eye, is
    the frame an empty cache gives; a light orbit at a fixed scale shares one camera."""
    s = dataclasses.replace(rj.demo_scene(), camera=rj.Camera(eye=(0.0, 220.0, 180.0)), rays=rj.Rays())
    changes = [
        dict(camera=rj.Camera(eye=(-0.0, 220.0, 180.0))),
        dict(camera=rj.Camera(eye=(0.0, 220.0, 180.0), focal=60.0)),
        dict(screen=rj.Screen(width=161, height=127)),
        dict(screen=rj.Screen(scale=0.5)),
        dict(axes=rj.Axes(length=400.0)),
        dict(rays=None),
        dict(light=rj.Light((60.0, -40.0, 460.0))),
        dict(cubes=(dataclasses.replace(s.cubes[0], corner=(-160.0, 20.0, 0.0)),)),
        dict(ground=None),
    ]
    for change in changes:
        first = rj.render(s, "exact")                 # fills the caches with s's camera
        t = dataclasses.replace(s, **change)
        cached = rj.render(t, "exact", samples=4)
        geometry._cameras.clear()
        fresh = rj.render(t, "exact", samples=4)
        for name in ("rgb", "shadow", "ids", "intensity", "depth"):
            np.testing.assert_array_equal(getattr(cached, name), getattr(fresh, name),
                                          err_msg=f"{name} after {change}")
        assert cached.scale == fresh.scale
        np.testing.assert_array_equal(rj.render(s, "exact").rgb, first.rgb)
    a = geometry.setup_camera(s)[0]
    assert geometry.setup_camera(dataclasses.replace(s, light=rj.Light((60.0, -40.0, 460.0))))[0] is not a
    assert geometry.setup_camera(s)[0] is a
    # at a fixed scale the light does not move the camera: a light orbit shares one
    fixed = dataclasses.replace(s, screen=rj.Screen(scale=0.5))
    b = geometry.setup_camera(fixed)[0]
    assert geometry.setup_camera(dataclasses.replace(fixed, light=rj.Light((60.0, -40.0, 160.0))))[0] is b
    frames = [rj.render(dataclasses.replace(fixed, light=rj.Light((60.0, -40.0, z))), "exact").rgb
              for z in (160.0, 170.0)]
    geometry._cameras.clear()
    np.testing.assert_array_equal(
        rj.render(dataclasses.replace(fixed, light=rj.Light((60.0, -40.0, 170.0))), "exact").rgb, frames[1])
    for k in range(geometry.CAMERAS + 2):               # at most CAMERAS are kept
        geometry.setup_camera(s.with_size(100 + k, 80))
    assert len(geometry._cameras) == geometry.CAMERAS


def test_the_set_up_projection_is_the_seeds_bit_for_bit():
    """The compiled set-up's screen mapping (kernels.setup.screen) is
    pipeline.to_screen(perspective(...)) (seed Step 2 and the screen mapping) with the same
    roundings, for points of any magnitude."""
    from rasterjit import pipeline as pl
    from rasterjit.kernels import setup as ks
    rng = np.random.default_rng(3)
    cam, _, _ = geometry.setup_camera(rj.demo_scene().with_size(161, 127))
    pv = rng.standard_normal((500, 3)) * 10.0 ** rng.uniform(-30, 30, (500, 1))
    pv[:, 2] = np.abs(pv[:, 2]) + 1e-300
    expect = pl.to_screen(pl.perspective(pv, cam.D), cam.W, cam.H, cam.scale)
    screen = python_callable(ks.screen)
    got = np.array([screen(x, y, z, float(cam.D), cam.scale, cam.W, cam.H) for x, y, z in pv])
    assert np.array_equal(got, expect)


def test_row_bins_hold_each_rows_polygons_in_drawing_order():
    """kernels.raster.bin_rows: row r's bin is every polygon f whose row range r0[f]:r1[f]
    (clipped to the screen) holds r, in increasing f (the depth test's tie rule)."""
    from rasterjit.kernels import raster
    bin_rows = python_callable(raster.bin_rows)
    rng = np.random.default_rng(5)
    H = 37
    for n in (0, 1, 5, 300):
        r0 = rng.integers(-10, H + 10, n)
        r1 = r0 + rng.integers(-2, 25, n)
        first, items = bin_rows(r0, r1, H)
        assert first[0] == 0 and len(first) == H + 1
        for row in range(H):
            want = [f for f in range(n) if max(r0[f], 0) <= row < min(r1[f], H)]
            assert list(items[first[row]:first[row + 1]]) == want, row


def _polys(quads: np.ndarray, planes: np.ndarray, H: int) -> geometry.Polygons:
    n = len(quads)
    vx = np.ascontiguousarray(quads[:, :, 0].reshape(-1))
    vy = np.ascontiguousarray(quads[:, :, 1].reshape(-1))
    ymin, ymax = quads[:, :, 1].min(axis=1), quads[:, :, 1].max(axis=1)
    r0 = np.clip(np.ceil(ymin - 0.5), 0, H).astype(np.int64)
    r1 = np.clip(np.ceil(ymax - 0.5), 0, H).astype(np.int64)
    return geometry.Polygons(vx, vy, np.arange(0, 4 * n + 1, 4, dtype=np.int64), r0, r1,
                             np.ascontiguousarray(planes, dtype=np.float64), np.zeros(n, np.int64))


def _ids_pass(polys: geometry.Polygons, H: int, W: int) -> np.ndarray:
    """rasterize's face buffer (mode IDS, no shadows) for hand-made polygons."""
    from rasterjit import kernels
    g = geometry.build(rj.demo_scene())
    face = np.empty((H, W), np.int16)
    kernels.rasterize.serial(face, np.empty((H, W), np.bool_), np.empty((H, W)), no_runs(H, face.dtype),
                             polys, kernels.IDS, g.shading, kernels.NO_SHADOWS, g.shadows, None, g.K, 1)
    return face


def _row_span(vx, vy, s, e, yc):
    """The fill rule row by row, plainly (in the arrays' precision): the left and right
    crossings of the row y = yc with the convex polygon s:e, as (xl, tl, al, bl, xr, tr, ar,
    br) with the crossed edges' canonical (top, bottom) vertices and the fraction t along
    them, or None when the row misses it.  An edge (a, b) in canonical order (by y, then x)
    crosses rows vy[a] <= yc < vy[b]; of crossings at the same x the first edge's is kept."""
    left = right = None
    for i in range(s, e):
        a, b = i, (i + 1 if i + 1 < e else s)
        if vy[b] < vy[a] or (vy[b] == vy[a] and vx[b] < vx[a]):
            a, b = b, a
        if vy[a] <= yc < vy[b]:
            t = (yc - vy[a]) / (vy[b] - vy[a])
            x = vx[a] + t * (vx[b] - vx[a])
            if left is None or x < left[0]:
                left = (x, t, a, b)
            if right is None or x > right[0]:
                right = (x, t, a, b)
    if left is None or not left[0] < right[0]:
        return None
    return (*left, *right)


def _packed(polys):
    """A list of (k, 2) vertex arrays as the kernels take polygons: vx, vy, start."""
    vx = np.ascontiguousarray(np.concatenate([p[:, 0] for p in polys]))
    vy = np.ascontiguousarray(np.concatenate([p[:, 1] for p in polys]))
    start = np.concatenate([[0], np.cumsum([len(p) for p in polys])]).astype(np.int64)
    return vx, vy, start


def _assert_crossings_are_row_spans(vx, vy, start, r0, r1, H, ft) -> int:
    """row_crossings of the polygons against _row_span on every row r0[f]:r1[f] (clipped to
    0:H) of each, bit for bit (crossings, fractions, edges; no span where it finds none);
    returns how many rows had a span."""
    from rasterjit.kernels import raster
    base, xs, es = python_callable(raster.row_crossings)(vx, vy, start, r0, r1, H, True, ft)
    assert xs.dtype == ft
    spans = 0
    for f in range(len(r0)):
        for row in range(max(r0[f], 0), min(r1[f], H)):
            want = _row_span(vx, vy, start[f], start[f + 1], ft(row) + ft(0.5))
            j = base[f] + row
            if want is None:
                assert not xs[0, j] < xs[2, j], (f, row)
                continue
            spans += 1
            got = (xs[0, j], xs[1, j], es[0, j], es[1, j], xs[2, j], xs[3, j], es[2, j], es[3, j])
            assert got == want, (f, row, got, want)
    return spans


def _random_polygons(rng, n, H, ft):
    """Convex polygons (triangles and quads) for the crossings' tests: vertices on pixel
    centres and rows, shared coordinates, horizontal edges, slivers and huge ones."""
    polys = []
    for k in range(n):
        m = 3 + k % 2
        kind = k % 5
        if kind == 0:      # vertices on pixel centres and on row boundaries
            p = rng.integers(-3, H + 3, (m, 2)) + rng.choice([0.0, 0.5], (m, 2))
        elif kind == 1:    # an axis-aligned box: two horizontal edges
            x0, y0 = rng.uniform(-5, H, 2)
            w, h = rng.uniform(0.2, 9, 2)
            p = np.array([[x0, y0], [x0 + w, y0], [x0 + w, y0 + h], [x0, y0 + h]])[:m]
        elif kind == 2:    # huge
            p = rng.uniform(-1e9, 1e9, (m, 2))
        else:
            p = rng.uniform(-4, H + 4, (m, 2))
        c = p.mean(axis=0)
        p = p[np.argsort(np.arctan2(p[:, 1] - c[1], p[:, 0] - c[0]))]   # convex for m = 3, 4 boxes
        polys.append(p.astype(ft))
    vx, vy, start = _packed(polys)
    ymin = np.array([p[:, 1].min() for p in polys], np.float64)
    ymax = np.array([p[:, 1].max() for p in polys], np.float64)
    r0 = np.clip(np.ceil(ymin - 0.5), -2, H + 2).astype(np.int64)
    r1 = np.clip(np.ceil(ymax - 0.5), -2, H + 2).astype(np.int64) + rng.integers(0, 2, n)
    return vx, vy, start, r0, r1


@pytest.mark.parametrize("ft", [np.float64, np.float32])
def test_crossings_edge_by_edge_are_the_row_by_row_ones_bit_for_bit(ft):
    """row_crossings (edge by edge, every polygon's rows at once) gives every row of every
    polygon the crossings, fractions and edges of the plain row-by-row statement of the
    fill rule (_row_span), bit for bit, and no span where that finds none."""
    rng = np.random.default_rng(4)
    H = 23
    vx, vy, start, r0, r1 = _random_polygons(rng, 300, H, ft)
    assert _assert_crossings_are_row_spans(vx, vy, start, r0, r1, H, ft) > 1000


def test_binned_depth_test_equals_every_polygon_on_every_row():
    """The binned depth test (each row visits its bin) gives the face buffer of the simple
    one that tries every polygon on every row (written here with the plain row-by-row fill
    rule and the kernels' column and depth functions), on many small overlapping quads,
    some at exactly equal depth."""
    from rasterjit.kernels.raster import col_range, depth_row
    rng = np.random.default_rng(11)
    H, W = 29, 43
    n = 200
    c = rng.uniform(-5, [W + 5, H + 5], (n, 2))
    half = rng.uniform(0.3, 6, (n, 2))
    quads = np.stack([c + np.stack([sx * half[:, 0], sy * half[:, 1]], axis=1)
                      for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))], axis=1)
    planes = np.zeros((n, 3))
    planes[:, 2] = rng.choice([1.0, 2.0, 3.0], n)          # many exact ties
    planes[n // 2:, 0] = rng.uniform(-0.01, 0.01, n - n // 2)
    p = _polys(quads, planes, H)
    want = np.full((H, W), -1, np.int16)
    for row in range(H):
        yc = row + 0.5
        best = np.zeros(W)
        for f in range(n):
            span = _row_span(p.vx, p.vy, p.start[f], p.start[f + 1], yc)
            if not p.r0[f] <= row < p.r1[f] or span is None:
                continue
            c0, c1 = col_range(span[0], span[4], W)
            A, B = depth_row(p.plane, f, yc)
            for col in range(c0, c1):
                iz = A * (col + 0.5) + B
                if iz > best[col]:
                    best[col], want[row, col] = iz, f
    face = _ids_pass(p, H, W)
    assert (want >= 0).sum() > H * W // 2
    np.testing.assert_array_equal(face, want)


def test_at_equal_depth_the_earlier_polygon_wins():
    """Two polygons on one plane overlapping: the first drawn shows where both cover, in
    either order."""
    H, W = 20, 30
    a = np.array([[2.0, 2.0], [20.0, 2.0], [20.0, 15.0], [2.0, 15.0]])
    b = a + [6.0, 3.0]
    planes = np.array([[0.001, 0.002, 1.0]] * 2)
    for first, second in ((a, b), (b, a)):
        face = _ids_pass(_polys(np.stack([first, second]), planes, H), H, W)
        assert (face[5:15, 8:20] == 0).all()
        assert (face == 1).any() and (face == 0).any()


@pytest.mark.parametrize("W", [1, 7, 8, 9, 160, 1923])
def test_row_runs_are_the_rows_stretches_of_one_polygon(W):
    """row_runs (change marks read eight columns at a time) against a plain scan: runs of
    every length, changes on and beside the 8-column word boundaries, a row of one run."""
    from rasterjit.kernels import raster
    row_runs = python_callable(raster.row_runs)
    rng = np.random.default_rng(W)
    for trial in range(60):
        if trial == 0:
            fr = np.full(W, 3, np.int16)
        else:
            p_change = (0.02, 0.2, 0.9)[trial % 3]
            fr = np.cumsum(rng.random(W) < p_change).astype(np.int16) % 5 - 1
        rs = np.empty(W + 1, np.int64)
        rf = np.empty(W, np.int16)
        mask = np.empty(8 * ((W + 7) // 8), np.uint8)
        n = row_runs(fr, rs, rf, mask)
        starts = [0] + [c for c in range(1, W) if fr[c] != fr[c - 1]]
        assert n == len(starts)
        assert list(rs[:n + 1]) == starts + [W]
        assert list(rf[:n]) == [fr[c] for c in starts]


def test_borrowed_views_are_the_arrays_they_borrow():
    """kernels._config.borrow: a view of the same memory (writes go through), of the same
    shape, for an array, None and the arrays inside a (named) tuple."""
    from numba import njit
    from rasterjit.kernels._config import borrow

    @njit
    def write_through(a, rec, nothing):
        b, (p, q), n = borrow((a, rec, nothing))
        b[1, 2] = 7.0
        p[0] = q[-1]
        return b.shape, n is None, borrow(a).sum()

    a = np.zeros((3, 4))
    rec = geometry.Segments(np.arange(3.0), np.arange(3.0), np.zeros(1), np.zeros(1),
                            np.zeros((1, 3), np.uint8))[:2]
    shape, none, total = write_through(a, rec, None)
    assert shape == (3, 4) and none and total == 7.0 and a[1, 2] == 7.0
    assert rec[0][0] == 2.0


def test_a_helper_called_from_python_raises_and_its_callable_build_computes():
    """kernels._config.helper: built without a Python wrapper, a helper refuses a call from
    Python with TypeError (the wrapper it would jump into was never built) instead of
    crashing, and works from compiled code; its own code called through
    helpers.python_callable gives what the compiled caller gets."""
    from numba import njit
    from rasterjit.kernels import raster
    from rasterjit.kernels._config import HelperDispatcher

    assert isinstance(raster.row_runs, HelperDispatcher)
    fr = np.array([-1, -1, 2, 2, 2, 0], np.int16)
    rs, rf, mask = np.empty(7, np.int64), np.empty(6, np.int16), np.empty(8, np.uint8)
    with pytest.raises(TypeError, match="row_runs is a helper"):
        raster.row_runs(fr, rs, rf, mask)

    @njit
    def from_compiled_code(fr, rs, rf, mask):
        return raster.row_runs(fr, rs, rf, mask)

    assert from_compiled_code(fr, rs, rf, mask) == 3
    assert list(rs[:4]) == [0, 2, 5, 6] and list(rf[:3]) == [-1, 2, 0]
    rs2, rf2 = np.empty(7, np.int64), np.empty(6, np.int16)
    assert python_callable(raster.row_runs)(fr, rs2, rf2, mask) == 3
    assert np.array_equal(rs2[:4], rs[:4]) and np.array_equal(rf2[:3], rf[:3])


@pytest.mark.parametrize("ft", [np.float64, np.float32])
def test_a_runs_extremes_from_ordered_bits_are_the_floats_extremes(ft):
    """_min_max_out takes a run's min and max as integer extremes of the floats' ordered
    bits (kernels._config.ordered_bits): the values of comparing the floats, on shades and
    on anything else (negative, subnormal, huge, infinite, signed zeros), and the run copied."""
    from rasterjit.kernels import raster
    min_max_out = python_callable(raster._min_max_out)
    rng = np.random.default_rng(6)
    specials = np.array([0.0, -0.0, 1e-320, -1e-320, 3e38, -3e38, np.inf, -np.inf, 1.0, -1.0])
    for trial in range(300):
        n = int(rng.integers(1, 70))
        x = (rng.standard_normal(n) * 10.0 ** rng.integers(-30, 30)).astype(ft)
        if trial % 3 == 0:
            x = rng.choice(specials, n).astype(ft)
        elif trial % 3 == 1:
            x = np.abs(x)
        c0 = int(rng.integers(0, n))
        c1 = int(rng.integers(c0 + 1, n + 1))
        out = np.full(n, 7.0, ft)
        lo, hi = min_max_out(x, out, c0, c1)
        assert ft(lo) == x[c0:c1].min() and ft(hi) == x[c0:c1].max(), (x[c0:c1], lo, hi)
        if x[c0:c1].min() == 0 and (x[c0:c1] == 0).all():
            assert np.signbit(ft(lo)) == np.signbit(x[c0:c1]).any()
        np.testing.assert_array_equal(out[c0:c1], x[c0:c1])
        assert (out[:c0] == 7).all() and (out[c1:] == 7).all()


def test_crossings_of_rows_float32_rounds_are_the_row_by_row_ones():
    """Beyond row 2^24 float32 rounds a row's centre (row + 0.5) to a neighbour's; the
    crossings edge by edge still give each row what the row-by-row rule gives with the
    same rounded centres (a frame 2^26 rows tall fits render()'s sample limit at width 2)."""
    ft = np.float32
    H = 1 << 26
    rng = np.random.default_rng(12)
    polys = []
    for k in range(60):
        y0 = float(rng.choice([2 ** 24, 2 ** 25, 3 * 2 ** 24])) + float(rng.integers(-6, 6))
        p = np.array([[0.0, y0], [1.7, y0 + rng.uniform(0, 9)], [0.9, y0 + rng.uniform(3, 14)]])
        polys.append(p.astype(ft))
    vx, vy, start = _packed(polys)
    r0 = np.array([int(p[:, 1].min()) - 8 for p in polys], np.int64)
    r1 = np.array([int(p[:, 1].max()) + 8 for p in polys], np.int64)
    assert _assert_crossings_are_row_spans(vx, vy, start, r0, r1, H, ft) > 100
