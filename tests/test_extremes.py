"""Numerical stability at the extremes (issue 4): what a user sees in every degenerate case.

The expected picture of each case is written down in docs/extremes.md; the tests here check
exactly that.  Independent helpers (a world -> pixel projection and an ids-only ray caster,
both straight from CONVENTIONS) give the ground truth where geometry matters.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from helpers import rotation
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import rasterjit as rj
from rasterjit import geometry

OPTIONS = dict(shading=("flat", "bilinear", "perspective", "exact"), precision=("float32", "float64"),
               samples=(1, 4, 16), lines=("bresenham", "wu"), shadows=("polygon", "exact"))
SHADINGS = OPTIONS["shading"]
PRECISIONS = OPTIONS["precision"]
RED = (0.8, 0.0, 0.0)
CUBE = rj.Cube(corner=(0.0, 0.0, 10.0), size=100.0, reflectivity=RED)   # the seed's cube
FLOOR = 20


# ---------------------------------------------------------------------------
# helpers


def scene(eye=(200.0, 200.0, 200.0), light=(-20.0, 110.0, 200.0), cubes=(CUBE,), ground=1000.0,
          size=(160, 128), scale=None, focal=100.0, axes=None, rays=False, floor=20.0,
          ground_k=(0.6, 0.6, 0.6)) -> rj.Scene:
    return rj.Scene(camera=rj.Camera(eye=eye, focal=focal),
                    screen=rj.Screen(width=size[0], height=size[1], scale=scale, floor=floor),
                    light=None if light is None else rj.Light(light),
                    ground=None if ground is None else rj.Ground(size=ground, reflectivity=ground_k),
                    cubes=tuple(cubes), axes=None if axes is None else rj.Axes(axes),
                    rays=rj.Rays() if rays else None)


def scaled(s: rj.Scene, k: float, scale="keep") -> rj.Scene:
    """The whole world scaled by k (eye, light, cubes, ground, axes); focal D unchanged; the
    screen scale explicit (a number), fitted (None) or as in s ("keep")."""
    v = lambda p: tuple(k * x for x in p)  # noqa: E731
    screen = s.screen if scale == "keep" else dataclasses.replace(s.screen, scale=scale)
    return rj.Scene(
        camera=rj.Camera(eye=v(s.camera.eye), focal=s.camera.focal), screen=screen,
        light=None if s.light is None else rj.Light(v(s.light.position)),
        ground=None if s.ground is None else rj.Ground(size=k * s.ground.size, center=v(s.ground.center),
                                                       reflectivity=s.ground.reflectivity),
        cubes=tuple(rj.Cube(corner=v(c.corner), size=v(c.size), reflectivity=c.reflectivity)
                    for c in s.cubes),
        axes=None if s.axes is None else rj.Axes(k * s.axes.length), rays=s.rays)


def viewer(s: rj.Scene, pts) -> np.ndarray:
    R = rotation(s.camera.eye)
    return (np.atleast_2d(np.asarray(pts, float)) - np.asarray(s.camera.eye)) @ R.T


def to_pixels(s: rj.Scene, scale: float, pts) -> np.ndarray:
    """World points (in front of the camera) -> screen (u, v) in pixels."""
    pv = viewer(s, pts)
    assert (pv[:, 2] > 0).all()
    D, W, H = s.camera.focal, s.screen.width, s.screen.height
    return np.column_stack([W / 2 + scale * D * pv[:, 0] / pv[:, 2], H / 2 - scale * D * pv[:, 1] / pv[:, 2]])


def pixel_of(s: rj.Scene, scale: float, pts) -> list[tuple[int, int] | None]:
    """(row, col) of the pixel each world point falls in, None off screen."""
    out = []
    for u, v in to_pixels(s, scale, pts):
        c, r = math.floor(u), math.floor(v)
        out.append((r, c) if 0 <= c < s.screen.width and 0 <= r < s.screen.height else None)
    return out


def raycast_ids(s: rj.Scene, scale: float) -> np.ndarray:
    """Ground truth of Frame.ids: the nearest surface hit with z_v > 0 by the ray through each
    pixel centre (the ground one-sided, cubes closed boxes); no near plane, no clipping."""
    W, H, D = s.screen.width, s.screen.height, s.camera.focal
    xp = (np.arange(W) + 0.5 - W / 2) / scale
    yp = (H / 2 - (np.arange(H) + 0.5)) / scale
    dv = np.stack(np.broadcast_arrays(xp[None, :] / D, yp[:, None] / D, 1.0), axis=-1).reshape(-1, 3)
    d = dv @ rotation(s.camera.eye)          # world direction; eye + t d has z_v = t
    e = np.asarray(s.camera.eye, float)
    ids = np.full(len(d), -1)
    best = np.full(len(d), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        if s.ground is not None and e[2] > 0:
            t = -e[2] / d[:, 2]
            p = e + t[:, None] * d
            half, (cx, cy) = s.ground.size / 2, s.ground.center
            ok = (t > 0) & (np.abs(p[:, 0] - cx) <= half) & (np.abs(p[:, 1] - cy) <= half)
            hit = ok & (t < best)
            ids[hit], best[hit] = 0, t[hit]
        for k, c in enumerate(s.cubes, start=1):
            lo, hi = np.asarray(c.corner), np.asarray(c.far_corner)
            t1, t2 = (lo - e) / d, (hi - e) / d
            par = d == 0
            inside = (e >= lo) & (e <= hi)
            tn = np.where(par, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2)).max(axis=1)
            tf = np.where(par, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2)).min(axis=1)
            hit = (tn <= tf) & (tn > 0) & (tn < best)
            ids[hit], best[hit] = k, tn[hit]
    return ids.reshape(H, W)


def interior(ids: np.ndarray) -> np.ndarray:
    """Pixels whose 3 x 3 neighbourhood has one id (away from every edge and the border)."""
    p = np.pad(ids, 1, constant_values=-2)   # the frame border is never interior
    H, W = ids.shape
    same = np.ones_like(ids, dtype=bool)
    for dr in (0, 1, 2):
        for dc in (0, 1, 2):
            same &= p[dr:dr + H, dc:dc + W] == ids
    return same


def assert_sane(f: rj.Frame, s: rj.Scene) -> None:
    """The invariants of every frame: finite numbers on surfaces, NaN/inf exactly on the
    background, ids in range, shadow only on surfaces that get no direct light."""
    H, W = s.screen.height, s.screen.width
    assert f.rgb.shape == (H, W, 3) and f.rgb.dtype == np.uint8
    assert f.ids.shape == (H, W) and f.ids.min() >= -1 and f.ids.max() <= len(s.cubes)
    if s.ground is None or s.camera.eye[2] <= 0:
        assert not (f.ids == 0).any()
    surf = f.ids >= 0
    assert np.isfinite(f.intensity[surf]).all(), "inf/NaN intensity on a surface pixel"
    assert (f.intensity[surf] >= 0).all()
    assert np.isnan(f.intensity[~surf]).all(), "background must be NaN"
    assert np.isfinite(f.depth[surf]).all() and (f.depth[surf] > 0).all()
    assert np.isinf(f.depth[~surf]).all()
    assert not (f.shadow & ~surf).any()
    assert (f.intensity[f.shadow] == 0).all()
    if s.light is None:
        assert (f.intensity[surf] == 0).all()
    lo, hi = f.intensity_range
    # the raw range post-processing mapped onto [floor, 255]; (NaN, NaN) when it mapped
    # nothing (no light, or not one surface sample), never an infinite sentinel
    assert not (math.isinf(lo) or math.isinf(hi)), f"intensity_range {f.intensity_range}"
    assert (math.isnan(lo) and math.isnan(hi)) or 0 <= lo <= hi
    if s.light is None:
        assert math.isnan(lo) and math.isnan(hi)
    assert math.isfinite(f.scale) and f.scale > 0


def render_all(s: rj.Scene, **fixed):
    """Every shading x precision x shadow method (one sample, Bresenham lines)."""
    for shading in SHADINGS:
        for precision in PRECISIONS:
            for shadows in OPTIONS["shadows"]:
                opts = dict(shading=shading, precision=precision, shadows=shadows)
                opts.update(fixed)
                f = rj.render(s, **opts)
                assert_sane(f, s)
                yield opts, f


# ---------------------------------------------------------------------------
# scale invariance

EXPONENTS10 = list(range(-30, 31, 3)) + [-29, -1, 1, 29, 30]
EXPONENTS2 = [-100, -99, -64, -33, -1, 1, 7, 33, 64, 99, 100]   # 2^+-100 ~ 1e+-30
FACTORS = [10.0 ** e for e in EXPONENTS10] + [2.0 ** e for e in EXPONENTS2]

SCENES = {
    "demo": rj.demo_scene(),
    "low light, three cubes": scene(eye=(300.0, -150.0, 120.0), light=(-150.0, -40.0, 60.0), axes=80.0,
                                    rays=True, ground=700.0,
                                    cubes=(CUBE, rj.Cube(corner=(-120.0, -90.0, 0.0), size=(40.0, 70.0, 30.0),
                                                         reflectivity=(0.1, 0.7, 0.3)),
                                           rj.Cube(corner=(60.0, -200.0, 0.0), size=25.0,
                                                   reflectivity=(0.5, 0.5, 0.9)))),
}


@pytest.fixture(scope="module")
def references():
    cache = {}

    def get(name, scale, shading, precision):
        key = (name, scale, shading, precision)
        if key not in cache:
            cache[key] = rj.render(scaled(SCENES[name], 1.0, scale), shading, precision=precision)
        return cache[key]
    return get


@pytest.mark.parametrize("name", SCENES)
@pytest.mark.parametrize("scale", [None, 1.25], ids=["fitted", "explicit"])
@pytest.mark.parametrize("shading", ["bilinear", "exact"])
@pytest.mark.parametrize("precision", PRECISIONS)
def test_scaling_the_world_leaves_the_picture_unchanged(references, name, scale, shading, precision):
    ref = references(name, scale, shading, precision)
    assert ref.ids.min() == -1 and (ref.ids >= 0).sum() > 1000
    lit = ref.rgb[ref.ids >= 0].max()
    surf = ref.ids >= 0
    for k in FACTORS:
        s = scaled(SCENES[name], k, scale)
        f = rj.render(s, shading, precision=precision)
        assert_sane(f, s)
        np.testing.assert_array_equal(f.ids, ref.ids, err_msg=f"k={k:g}")
        diff = np.abs(f.rgb.astype(int) - ref.rgb)
        if precision == "float64":
            assert diff.max() == 0, f"k={k:g}: {int((diff > 0).any(axis=2).sum())} pixels differ"
            np.testing.assert_allclose(f.intensity[surf] * k * k, ref.intensity[surf], rtol=1e-9, atol=0)
        else:
            assert diff.max() <= 1, f"k={k:g}: up to {diff.max()} levels apart"
            np.testing.assert_allclose(f.intensity[surf] * k * k, ref.intensity[surf], rtol=1e-4, atol=0)
            # no overflow or underflow: a real picture, not a black or saturated frame
            assert f.rgb[surf].max() == lit and np.isfinite(f.intensity_range).all()
            assert f.intensity_range[1] > 0
        if scale is None:
            assert f.scale == pytest.approx(ref.scale, rel=1e-12)


@pytest.mark.parametrize("k", [1e-97, 2.0 ** -320, 1e97, 2.0 ** 320])
def test_scale_invariance_holds_up_to_the_coordinate_limit(k):
    for shading in ("bilinear", "exact"):
        ref = rj.render(SCENES["demo"], shading)
        s = scaled(SCENES["demo"], k)
        f = rj.render(s, shading)
        assert_sane(f, s)
        np.testing.assert_array_equal(f.rgb, ref.rgb)
        surf = ref.ids >= 0
        np.testing.assert_allclose(f.intensity[surf] * k * k, ref.intensity[surf], rtol=1e-9, atol=0)


@pytest.mark.parametrize("k", [1e-150, 1e-200, 1e-300])
def test_a_world_smaller_than_1e_minus_100_is_rejected(k):
    with pytest.raises(rj.SceneError, match="too small"):
        scaled(SCENES["demo"], k)


@pytest.mark.parametrize("eye", [(0.0, 0.0, 0.0), (50.0, 50.0, 60.0), (100.0, 50.0, 60.0)],
                         ids=["origin", "inside a cube", "on a cube's face"])
def test_a_camera_at_the_origin_or_inside_a_cube_is_a_scene_error(eye):
    with pytest.raises(rj.SceneError, match="camera.eye"):
        scene(eye=eye)


@st.composite
def generic_scene(draw):
    """A random scene of generic (non-round) coordinates, every pixel centre far from a tie."""
    def num(lo, hi):
        return draw(st.integers(0, 10 ** 6)) / 10 ** 6 * (hi - lo) + lo + 1e-3 * math.pi
    n = draw(st.integers(1, 3))
    cubes = tuple(rj.Cube(corner=(num(-150, 100), num(-150, 100), num(0, 60)),
                          size=(num(10, 90), num(10, 90), num(10, 90)),
                          reflectivity=(num(0.1, 0.9), num(0, 0.9), num(0, 0.9))) for _ in range(n))
    eye = (num(200, 400) * draw(st.sampled_from([1, -1])), num(200, 400) * draw(st.sampled_from([1, -1])),
           num(80, 400))
    light = (num(-300, 300), num(-300, 300), num(5, 300))
    return scene(eye=eye, light=light, cubes=cubes, ground=num(300, 900), axes=num(20, 200),
                 rays=draw(st.booleans()), size=(64, 48), scale=draw(st.sampled_from([None, 0.4])))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(s=generic_scene(), e10=st.integers(-30, 30), e2=st.integers(-100, 100),
       shading=st.sampled_from(SHADINGS), shadows=st.sampled_from(OPTIONS["shadows"]))
def test_random_scenes_are_scale_invariant_in_float64(s, e10, e2, shading, shadows):
    try:
        ref = rj.render(s, shading, shadows=shadows)
    except rj.SceneError:
        assume(False)
    surf = ref.ids >= 0
    for k in (10.0 ** e10, 2.0 ** e2):
        f = rj.render(scaled(s, k), shading, shadows=shadows)
        np.testing.assert_array_equal(f.ids, ref.ids)
        if k == 2.0 ** e2:   # division by a power of two is exact: the same picture bit for bit
            np.testing.assert_array_equal(f.rgb, ref.rgb)
        else:                # the same but where a level is a rounding tie, which may go either way
            assert_differs_only_at_ties(f, ref, s.screen.floor)
        np.testing.assert_allclose(f.intensity[surf] * k * k, ref.intensity[surf], rtol=1e-9, atol=0)


def assert_differs_only_at_ties(f: rj.Frame, ref: rj.Frame, floor: float) -> None:
    """rgb equal to ref's except by one level where ref's exact level (before rounding) is
    within rounding of a half: there the arithmetic of a scaled scene may round either way."""
    diff = np.abs(f.rgb.astype(int) - ref.rgb)
    assert diff.max() <= 1, f"up to {diff.max()} levels apart"
    lo, hi = ref.intensity_range
    where = np.nonzero(diff)
    ids = ref.ids[where[:2]]
    assert (ids >= 0).all(), "a background or line pixel differs"
    exact = floor + (255.0 - floor) * (ref.intensity[where] - lo) / (hi - lo)
    off = np.abs(exact - np.floor(exact) - 0.5)
    assert (off < 1e-6).all(), f"levels differ away from a tie: exact levels {exact[off >= 1e-6][:5]}"


# ---------------------------------------------------------------------------
# the light in degenerate places (cube [0,100] x [0,100] x [10,110], ground 1000 wide)


def ground_points(xs, y):
    return np.array([[x, y, 0.0] for x in xs])


def check_ground(f: rj.Frame, s: rj.Scene, pts, shadowed: bool, min_visible: int = 5) -> None:
    """At the pixels of the world ground points: the ground, in shadow (I = 0) or lit (I > 0)."""
    seen = 0
    for rc in pixel_of(s, f.scale, pts):
        if rc is None or f.ids[rc] != 0:
            continue
        seen += 1
        if shadowed:
            assert f.shadow[rc] and (f.intensity[rc] == 0).all(), f"ground pixel {rc} should be in shadow"
        else:
            assert not f.shadow[rc] and (f.intensity[rc] > 0).all(), f"ground pixel {rc} should be lit"
    assert seen >= min_visible


def far_side_scene(z_light):
    """The light at x = -200 on the cube's mid-line y = 50; the camera looks at the far side."""
    return scene(eye=(900.0, -300.0, 900.0), light=(-200.0, 50.0, z_light), scale=1.0)


TOP = 110.0


@pytest.mark.parametrize("z", [TOP, TOP * (1 + 1e-9), TOP * (1 - 1e-9), 60.0],
                         ids=["level with the top", "just above", "just below", "below the top"])
def test_light_level_with_or_below_the_top_casts_a_shadow_to_the_ground_edge(z):
    s = far_side_scene(z)
    f_ref = None
    for opts, f in render_all(s):
        # the shadow starts just behind the cube and runs to the ground's edge (x = 500)
        check_ground(f, s, ground_points(np.linspace(120.0, 499.0, 40), 50.0), shadowed=True)
        check_ground(f, s, ground_points(np.linspace(150.0, 499.0, 20), 20.0), shadowed=True)
        # beside the shadow (beyond the cube's side planes) and between the light and the cube: lit
        check_ground(f, s, ground_points(np.linspace(150.0, 450.0, 20), -150.0), shadowed=False)
        check_ground(f, s, ground_points(np.linspace(-450.0, -10.0, 20), 50.0), shadowed=False,
                     min_visible=1)
        if opts["shadows"] == "exact" and opts["precision"] == "float64" and opts["shading"] == "exact":
            f_ref = f
    # the polygon method agrees with the per-pixel shadow rays but for a pixel along the edges
    g = f_ref.ids == 0
    for shadows in ("polygon",):
        f = rj.render(s, "exact", shadows=shadows)
        differ = (f.shadow != f_ref.shadow) & g
        assert differ.sum() <= 0.01 * g.sum()


def test_lights_just_above_and_below_the_vertex_level_give_the_same_picture():
    pictures = [rj.render(far_side_scene(z), "exact").rgb.astype(int)
                for z in (TOP, TOP * (1 + 1e-9), TOP * (1 - 1e-9))]
    for p in pictures[1:]:
        assert np.abs(p - pictures[0]).max() <= 1


def test_a_light_below_the_cube_casts_no_shadow_on_the_ground():
    s = far_side_scene(5.0)    # below the cube's bottom face (z = 10): no ray from it meets the cube
    for opts, f in render_all(s):
        assert not f.shadow[f.ids == 0].any()
        assert (f.intensity[f.ids == 0] > 0).all()


def test_a_light_inside_a_cube_darkens_everything():
    s = scene(light=(50.0, 50.0, 60.0))
    for opts, f in render_all(s):
        ground = f.ids == 0
        assert ground.sum() > 1000
        assert f.shadow[ground].all()
        assert (f.intensity[f.ids >= 0] == 0).all()
        # a uniformly dark frame: every surface at the floor level
        assert (f.rgb[(f.ids >= 0) & ~_marker(f)] == FLOOR).all()


@pytest.mark.parametrize("light,in_shadow", [
    # on the top face's centre: every ray down from it enters the cube: the whole ground is dark
    ((50.0, 50.0, TOP), lambda x, y: True),
    # on a top vertex: the rays into the quadrant x < 100, y < 100 pass through the cube
    ((100.0, 100.0, TOP), lambda x, y: x < 100 and y < 100),
    # on the +x face: the rays into the half-plane x < 100 pass through the cube
    ((100.0, 50.0, 60.0), lambda x, y: x < 100),
], ids=["top face", "top vertex", "side face"])
def test_a_light_on_a_cube_surface(light, in_shadow):
    s = scene(light=light, eye=(260.0, 330.0, 420.0))
    pts_in, pts_out = [], []
    for x in np.linspace(-480, 480, 25):
        for y in np.linspace(-480, 480, 25):
            if abs(x - 100) < 15 or abs(y - 100) < 15 or (-15 < x < 115 and -15 < y < 115):
                continue  # near the shadow's boundary or under the cube
            (pts_in if in_shadow(x, y) else pts_out).append((x, y, 0.0))
    for opts, f in render_all(s):
        check_ground(f, s, np.array(pts_in), shadowed=True)
        if pts_out:
            check_ground(f, s, np.array(pts_out), shadowed=False)
        # the faces through the light are edge-on to it (cos(phi) = 0) and the others turn
        # away from it: the whole cube is unlit, drawn at the floor
        cube = f.ids == 1
        assert cube.sum() > 200
        lit = cube & (f.intensity > 0).any(axis=2)
        assert not lit.any(), f"{opts}: {int(lit.sum())} cube pixels lit by a light in their face's plane"
        assert (f.rgb[cube & ~_marker(f)] == FLOOR).all()


def _marker(f):
    return (f.rgb == [255, 255, 0]).all(axis=2)


@pytest.mark.parametrize("z", [0.0, -50.0], ids=["on the ground", "below the ground"])
def test_a_light_on_or_below_the_ground_leaves_the_ground_unlit(z):
    s = scene(light=(-300.0, -200.0, z))
    for opts, f in render_all(s):
        ground = f.ids == 0
        assert ground.sum() > 1000
        assert (f.intensity[ground] == 0).all() and not f.shadow.any()
        assert (f.rgb[ground & ~_marker(f)] == FLOOR).all()
        # the cube's -x face turns to the light, but the camera sees only +x, +y and the top
        assert (f.intensity[f.ids == 1] == 0).all()


@pytest.mark.parametrize("offset", [1e-20, 1e-12, 1e-300])
def test_a_light_a_hair_off_a_vertex_never_overflows(offset):
    """r -> 0 at a vertex: the corner values of bilinear/perspective/flat shading become huge;
    no inf or NaN may reach the frame, in float32 as well."""
    s = rj.Scene(camera=rj.Camera(eye=(200.0, 200.0, 200.0)), light=rj.Light((offset, offset, offset)),
                 cubes=(rj.Cube(corner=(-100.0, -100.0, -100.0), size=100.0, reflectivity=RED),))
    for opts, f in render_all(s):
        surf = f.ids >= 0
        assert surf.sum() > 1000
        lit = surf & (f.intensity[:, :, 0] > 0)
        assert (f.rgb[lit, 0] >= FLOOR).all()
        # the faces through the vertex are lit at a grazing cos(phi) ~ offset / r: float64
        # shows it; float32 may round values below its range (1e-38) to unlit
        if opts["precision"] == "float64" or offset >= 1e-20:
            assert lit.sum() == surf.sum()


@pytest.mark.parametrize("offset", [1e-22, 1e-14])
def test_a_light_a_hair_above_a_ground_corner_never_overflows(offset):
    s = rj.Scene(camera=rj.Camera(eye=(200.0, 200.0, 200.0)),
                 light=rj.Light((1e-3, 1e-3, offset)), ground=rj.Ground(size=2e-3))
    for opts, f in render_all(s):
        assert (f.ids == 0).sum() > 1000


# ---------------------------------------------------------------------------
# the camera


def assert_ids_match_raycast(f: rj.Frame, s: rj.Scene) -> None:
    truth = raycast_ids(s, f.scale)
    away = interior(truth)
    wrong = (f.ids != truth) & away
    assert not wrong.any(), (f"{int(wrong.sum())} of {int(away.sum())} pixels away from edges show the "
                             f"wrong surface (e.g. (row, col) {tuple(np.argwhere(wrong)[0])}: "
                             f"{f.ids[wrong][0]} instead of {truth[wrong][0]})")


def test_camera_on_the_z_axis():
    s = scene(eye=(0.0, 0.0, 300.0))
    for opts, f in render_all(s):
        assert_ids_match_raycast(f, s)
        assert (f.ids == 1).sum() > 500 and (f.ids == 0).sum() > 5000
    # theta = 0 is the limit from the +x side: x_w points down the screen, y_w to the right
    a, b = rj.render(scene(eye=(1e-12, 0.0, 300.0)), "exact"), rj.render(s, "exact")
    np.testing.assert_array_equal(a.ids, b.ids)
    assert np.abs(a.rgb.astype(int) - b.rgb).max() <= 1
    axes = rj.render(scene(eye=(0.0, 0.0, 300.0), light=None, cubes=(), ground=None, axes=50.0,
                           scale=2.0))
    red = np.argwhere((axes.rgb == [255, 0, 0]).all(axis=2))
    green = np.argwhere((axes.rgb == [0, 255, 0]).all(axis=2))
    assert len(red) > 5 and len(green) > 5
    assert (red[:, 0] >= 63).all() and np.ptp(red[:, 1]) <= 1      # x axis: straight down
    assert (green[:, 1] >= 79).all() and np.ptp(green[:, 0]) <= 1  # y axis: to the right


@pytest.mark.parametrize("eye", [(0.0, 0.0, -300.0), (300.0, 200.0, -100.0), (300.0, 200.0, 0.0)],
                         ids=["under the origin", "below", "level with the ground"])
def test_camera_below_the_ground_does_not_see_it(eye):
    s = scene(eye=eye, cubes=(CUBE, rj.Cube(corner=(-50.0, 150.0, -80.0), size=60.0)))
    for opts, f in render_all(s):
        assert not (f.ids == 0).any()
        assert (f.ids >= 1).sum() > 300
        assert "fill_shadow" not in f.stages
        assert_ids_match_raycast(f, s)


@pytest.mark.parametrize("eye", [(110.0, 50.0, 60.0), (101.0, 50.0, 60.0), (100.0 + 1e-4, 50.0, 60.0),
                                 (100.0 + 1e-6, 50.0, 60.0)],
                         ids=["10 from a face", "1 from a face", "1e-4 from a face", "1e-6 from a face"])
@pytest.mark.parametrize("scale", [None, 0.25], ids=["fitted", "explicit"])
def test_camera_very_close_to_a_cube(eye, scale):
    s = scene(eye=eye, scale=scale)
    for opts, f in render_all(s):
        assert_ids_match_raycast(f, s)


def _near_origin(z: float) -> rj.Scene:
    return rj.Scene(camera=rj.Camera(eye=(0.0, 0.0, z)), light=rj.Light((-20.0, 110.0, 200.0)),
                    ground=rj.Ground(size=10.0), cubes=(rj.Cube(corner=(1.0, 1.0, 0.0), size=1.0, reflectivity=RED),))


@pytest.mark.parametrize("z", [1e-9, 1e-30])
def test_camera_very_close_to_the_origin(z):
    """The camera a hair above the origin (the point it looks at) over a unit scene: straight
    down onto the ground and a cube beside it, exactly as the ray caster sees them."""
    s = _near_origin(z)
    for opts, f in render_all(s):
        assert (f.ids == 0).sum() > 10000 and (f.ids == 1).sum() > 1000
        assert_ids_match_raycast(f, s)


@pytest.mark.parametrize("z", [1e-40, 1e-100, 1e-140])
def test_camera_closer_than_float32_resolves_needs_float64(z):
    """Closer than 1e-34 of the scene's size, 1/z_v leaves float32's range: float64 still draws
    exactly the ray caster's pixels, float32 says so with a SceneError."""
    s = _near_origin(z)
    for shading in SHADINGS:
        f = rj.render(s, shading, precision="float64")
        assert_sane(f, s)
        assert (f.ids == 0).sum() > 10000 and (f.ids == 1).sum() > 1000
        assert_ids_match_raycast(f, s)
        with pytest.raises(rj.SceneError, match="precision='float32' cannot resolve the camera"):
            rj.render(s, shading, precision="float32")


@pytest.mark.parametrize("z", [3e-208, 1e-300])
def test_camera_closer_than_1e_minus_150_of_the_scene_is_rejected(z):
    with pytest.raises(rj.SceneError, match="from the ground, closer than 1e-150 of the scene's size"):
        _near_origin(z)


@pytest.mark.parametrize("eye", [(1e8, 1e8, 1e8), (0.0, 0.0, 1e8), (-3e8, 1e8, 2e7)])
def test_camera_far_away(eye):
    s = scene(eye=eye)            # fitted: the scene still fills the screen
    for opts, f in render_all(s):
        assert (f.ids == 1).sum() > 300
        assert_ids_match_raycast(f, s)
    s = scene(eye=eye, scale=1.5)  # the seed's scale: the whole scene is a speck
    f = rj.render(s, "exact")
    assert_sane(f, s)
    assert (f.ids >= 0).sum() <= 4


@pytest.mark.parametrize("samples", OPTIONS["samples"])
def test_a_scene_smaller_than_a_pixel_maps_nothing(samples):
    """Faces that cover no pixel centre (or no sample): a black frame, intensity all NaN and
    intensity_range (NaN, NaN), as for a frame without any surface."""
    s = scene(eye=(1e8, 1e8, 1e8), scale=1.5, ground=None)
    for opts, f in render_all(s, samples=samples):
        assert not (f.ids >= 0).any()
        assert np.isnan(f.intensity_range).all(), f"{opts}: intensity_range {f.intensity_range}"
        assert (f.rgb[~_marker(f)] == 0).all()


@pytest.mark.parametrize("D", [1e-6, 1e6, 1e-100, 1e100])
@pytest.mark.parametrize("shading", ["bilinear", "exact"])
@pytest.mark.parametrize("precision", PRECISIONS)
def test_focal_length_tiny_or_huge_with_a_fitted_scale(D, shading, precision):
    base = dataclasses.replace(rj.demo_scene(), screen=rj.Screen(160, 128))
    s = dataclasses.replace(base, camera=rj.Camera(eye=base.camera.eye, focal=D))
    ref, f = rj.render(base, shading, precision=precision), rj.render(s, shading, precision=precision)
    assert_sane(f, s)
    np.testing.assert_array_equal(f.rgb, ref.rgb)
    assert f.scale * D == pytest.approx(ref.scale * 100.0, rel=1e-12)


def test_focal_length_tiny_with_an_explicit_scale_shrinks_the_picture_to_a_point():
    s = dataclasses.replace(rj.demo_scene(), camera=rj.Camera(eye=(200.0, 200.0, 200.0), focal=1e-6),
                            screen=rj.Screen(160, 128, scale=1.5))
    f = rj.render(s)
    assert_sane(f, s)
    assert (f.ids >= 0).sum() <= 1


def test_a_tiny_cube_next_to_a_huge_one():
    big = rj.Cube(corner=(0.0, 0.0, 0.0), size=1e6, reflectivity=RED)
    tiny = rj.Cube(corner=(1e6 + 1.0, 0.0, 0.0), size=1e-9, reflectivity=(0.0, 0.8, 0.0))
    s = rj.Scene(camera=rj.Camera(eye=(3e6, 2e6, 2.5e6)), light=rj.Light((-1e6, 5e5, 3e6)),
                 ground=rj.Ground(size=1e7), cubes=(big, tiny))
    for opts, f in render_all(s):
        assert (f.ids == 1).sum() > 300 and (f.ids == 0).sum() > 1000
        assert (f.ids == 2).sum() <= 1          # far below a pixel
        assert_ids_match_raycast(f, s)


def test_close_to_a_tiny_cube_with_a_huge_one_behind_it():
    tiny = rj.Cube(corner=(0.0, 0.0, 0.0), size=1e-9, reflectivity=(0.0, 0.8, 0.0))
    big = rj.Cube(corner=(-2e6, -2e6, 0.0), size=1e6, reflectivity=RED)
    s = rj.Scene(camera=rj.Camera(eye=(3e-9, 2e-9, 2.5e-9)), light=rj.Light((0.0, 0.0, 1e-6)),
                 ground=rj.Ground(size=1e7), cubes=(tiny, big))
    for opts, f in render_all(s):
        assert (f.ids == 1).sum() > 30 and (f.ids == 2).sum() > 0
        assert_ids_match_raycast(f, s)


def test_cubes_behind_the_camera_are_not_drawn():
    front = scene(scale=1.5, ground=400.0)
    behind = dataclasses.replace(front, cubes=front.cubes + (rj.Cube(corner=(300.0, 300.0, 300.0), size=50.0),))
    assert (viewer(behind, geometry.pl.cube_vertices(behind.cubes[1].corner, behind.cubes[1].far_corner))[:, 2] < 0).all()
    for opts, f in render_all(behind):
        ref = rj.render(front, **opts)
        np.testing.assert_array_equal(f.ids, ref.ids)
        np.testing.assert_array_equal(f.rgb, ref.rgb)


def test_a_cube_straddling_the_camera_plane_is_cut_at_the_near_plane():
    # a beam passing beside the camera, one end in front of the camera, the other behind it
    s = scene(eye=(200.0, 200.0, 200.0), cubes=(CUBE, rj.Cube(corner=(-100.0, 190.0, 150.0), size=(400, 20, 20))),
              scale=0.3, ground=400.0)
    z = viewer(s, geometry.pl.cube_vertices(s.cubes[1].corner, s.cubes[1].far_corner))[:, 2]
    assert z.min() < 0 < z.max()
    for opts, f in render_all(s):
        assert (f.ids == 2).sum() > 100
        assert_ids_match_raycast(f, s)


@pytest.mark.parametrize("lines", OPTIONS["lines"])
def test_lines_crossing_the_camera_plane_are_clipped(lines):
    """Axes from the origin long enough to pass behind the camera: each is drawn from the
    origin's image to the screen's edge along its vanishing direction, never on the far side."""
    drawn = []
    for L in (60.0, 1e3, 1e6, 1e30):
        s = scene(eye=(100.0, 100.0, 100.0), light=None, cubes=(), ground=None, axes=L, scale=1.0)
        f = rj.render(s, lines=lines)
        assert_sane(f, s)
        assert f.stages == (("draw_lines_wu" if lines == "wu" else "draw_lines"),)
        if lines == "bresenham":
            for axis in range(3):
                color = [0, 0, 0]
                color[axis] = 255
                px = np.argwhere((f.rgb == color).all(axis=2))
                assert len(px) > 5
                end = np.eye(3)[axis] * min(L, 100.0)     # in front of the camera plane
                assert _near_segment(f, s, np.zeros(3), end, px, half_line=True).all()
        drawn.append(f.rgb.max(axis=2) > 0)
    assert drawn[1].sum() > drawn[0].sum()
    np.testing.assert_array_equal(drawn[1], drawn[2])
    np.testing.assert_array_equal(drawn[1], drawn[3])


def _near_segment(f, s, a, b, pixels, half_line=False):
    """Which of the pixels (row, col) lie within 1.5 px of the screen image of a -> b (the
    half-line from a's image towards b's when half_line)."""
    p0, p1 = to_pixels(s, f.scale, [a, b])
    length = np.linalg.norm(p1 - p0)
    d = (p1 - p0) / length
    c = pixels[:, ::-1] + 0.5 - p0
    along, across = c @ d, np.abs(c @ np.array([-d[1], d[0]]))
    return (across <= 1.5) & (along >= -1.5) & (half_line | (along <= length + 1.5))


def test_ray_casts_from_a_light_behind_the_camera_are_clipped():
    s = scene(eye=(200.0, 200.0, 200.0), light=(300.0, 300.0, 330.0), rays=True, ground=None, scale=1.5)
    Ps = np.asarray(s.light.position)
    assert viewer(s, Ps)[0, 2] < 0
    for lines in OPTIONS["lines"]:
        f = rj.render(s, "exact", lines=lines)
        assert_sane(f, s)
        assert not _marker(f).any(), "the marker of a light behind the camera is drawn"
        if lines == "wu":
            continue
        green = np.argwhere((f.rgb == [0, 255, 0]).all(axis=2))
        assert len(green) > 50
        ok = np.zeros(len(green), dtype=bool)
        for x, y in ((0, 0), (100, 0), (100, 100), (0, 100)):
            top = np.array([x, y, TOP])
            lam = -top[2] / (Ps[2] - top[2])          # CONVENTIONS: the top vertex's shadow point
            ok |= _near_segment(f, s, top, top + lam * (Ps - top), green)
            zs = viewer(s, [Ps, top])[:, 2]
            t = zs[1] / (zs[1] - zs[0])               # where top -> light crosses the camera plane
            ok |= _near_segment(f, s, top, top + 0.999 * t * (Ps - top), green, half_line=True)
        assert ok.all(), f"{int((~ok).sum())} ray-cast pixels off the clipped segments"


# ---------------------------------------------------------------------------
# screens


@pytest.mark.parametrize("samples", OPTIONS["samples"])
@pytest.mark.parametrize("shading", SHADINGS)
def test_a_one_pixel_screen(shading, samples):
    # the pixel looks straight down at a red cube's top: its raw values (I_r, 0, 0) span the
    # frame's range, so red maps to 255 and green and blue to the floor
    s = scene(eye=(0.0, 0.0, 300.0), cubes=(rj.Cube(corner=(-50.0, -50.0, 10.0), size=(100, 100, 50), reflectivity=RED),),
              size=(1, 1), scale=1.0)
    for precision in PRECISIONS:
        f = rj.render(s, shading, precision=precision, samples=samples)
        assert_sane(f, s)
        assert f.ids[0, 0] == 1
        if samples == 1 or shading == "flat":
            assert f.rgb[0, 0].tolist() == [255, FLOOR, FLOOR]
        else:  # the mean of the samples, mapped over the samples' range: just below 255
            assert f.rgb[0, 0, 0] >= 250 and f.rgb[0, 0, 1:].tolist() == [FLOOR, FLOOR]
    # the ground alone: one value in every channel, a uniform frame: 255 where lit
    f = rj.render(dataclasses.replace(s, cubes=()), shading, samples=samples)
    assert f.ids[0, 0] == 0
    if samples == 1 or shading == "flat":
        assert f.rgb[0, 0].tolist() == [255, 255, 255]
    # fitted, with every line drawn over the one pixel: no crash, a sane frame
    s = dataclasses.replace(rj.demo_scene(), screen=rj.Screen(1, 1))
    for lines in OPTIONS["lines"]:
        assert_sane(rj.render(s, shading, samples=samples, lines=lines), s)


def test_a_one_pixel_screen_of_background_is_black():
    s = scene(eye=(200.0, 200.0, 200.0), cubes=(rj.Cube(corner=(300.0, -300.0, 0.0), size=10.0),),
              ground=None, size=(1, 1), light=None)
    f = rj.render(s)
    assert f.ids[0, 0] == -1 and f.rgb.tolist() == [[[0, 0, 0]]]
    assert np.isnan(f.intensity).all() and np.isinf(f.depth).all()


def test_a_4096_square_screen():
    s = dataclasses.replace(rj.demo_scene(), screen=rj.Screen(4096, 4096))
    big = rj.render(s)
    small = rj.render(dataclasses.replace(s, screen=rj.Screen(256, 256)))
    assert big.rgb.shape == (4096, 4096, 3)
    for k in (-1, 0, 1):
        assert (big.ids == k).mean() == pytest.approx((small.ids == k).mean(), abs=2e-3)
    surf = big.ids >= 0
    assert np.isfinite(big.intensity[surf]).all() and np.isnan(big.intensity[~surf]).all()
    assert big.intensity_range[0] == 0.0
    assert big.intensity_range[1] == pytest.approx(small.intensity_range[1], rel=0.05)


# ---------------------------------------------------------------------------
# uniform frames (I_max = I_min)


def test_a_uniformly_lit_frame_is_255_where_lit():
    # flat shading of a single face-on square: one value for every pixel and channel
    s = scene(eye=(0.0, 0.0, 300.0), light=(0.0, 0.0, 100.0), cubes=(), ground=200.0, scale=1.0)
    for precision in PRECISIONS:
        for samples in OPTIONS["samples"]:
            f = rj.render(s, "flat", precision=precision, samples=samples)
            assert_sane(f, s)
            ground = interior(f.ids) & (f.ids == 0)     # resolved edges mix in the background
            assert ground.sum() > 3000
            lo, hi = f.intensity_range
            assert lo == hi > 0
            assert (f.rgb[ground & ~_marker(f)] == 255).all()


@pytest.mark.parametrize("floor", [0.0, 20.0, 200.0])
@pytest.mark.parametrize("why", ["light below the ground", "black reflectivity"])
def test_a_uniformly_dark_frame_is_at_the_floor(why, floor):
    below = why == "light below the ground"
    s = scene(eye=(0.0, 0.0, 300.0), light=(0.0, 0.0, -100.0) if below else (0.0, 0.0, 100.0),
              cubes=(), ground=200.0, scale=1.0, floor=floor, ground_k=(0.6, 0.6, 0.6) if below else (0, 0, 0))
    for opts, f in render_all(s):
        ground = f.ids == 0
        assert ground.sum() > 3000
        assert f.intensity_range == (0.0, 0.0)
        assert (f.rgb[ground & ~_marker(f)] == floor).all()


def test_a_frame_without_light_shows_the_reflectivities():
    s = scene(light=None, ground_k=(0.6, 0.4, 0.2))
    for opts, f in render_all(s):
        np.testing.assert_array_equal(f.rgb[f.ids == 0], np.broadcast_to([153, 102, 51], f.rgb[f.ids == 0].shape))
        np.testing.assert_array_equal(f.rgb[f.ids == 1], np.broadcast_to([204, 0, 0], f.rgb[f.ids == 1].shape))


# ---------------------------------------------------------------------------
# random scenes


@st.composite
def any_scene(draw):
    """0-4 cubes, a random camera, light, ground, axes, rays and screen, with degenerate
    positions (the z axis, a vertex's level, inside or on a cube) drawn often."""
    k = 10.0 ** draw(st.integers(-30, 30))
    coord = st.one_of(st.floats(-500, 500, allow_nan=False), st.sampled_from([0.0, 10.0, 100.0, 110.0, -1e-9]))
    cubes = []
    for _ in range(draw(st.integers(0, 4))):
        size = draw(st.one_of(st.floats(1e-6, 300), st.sampled_from([1e-9, 1.0, 100.0, 1e5])))
        cubes.append(((draw(coord), draw(coord), draw(st.floats(-50, 200))),
                      (size, draw(st.floats(1e-3, 300)), draw(st.floats(1e-3, 300)))))
    eye = draw(st.one_of(
        st.tuples(coord, coord, coord),
        st.tuples(st.just(0.0), st.just(0.0), st.floats(-1e4, 1e4)),            # on the z axis
        st.tuples(coord, coord, coord).map(lambda p: tuple(1e6 * x for x in p))))  # far away
    assume(any(eye))
    light = draw(st.one_of(st.none(), st.tuples(coord, coord, coord), st.sampled_from(["level", "inside", "vertex"])))
    if isinstance(light, str):
        if not cubes:
            light = (-100.0, 50.0, 80.0)
        else:
            (c, sz) = cubes[draw(st.integers(0, len(cubes) - 1))]
            top = c[2] + sz[2]
            light = {"level": (c[0] - 50.0, c[1] + sz[1] / 2, top),
                     "inside": tuple(a + b / 2 for a, b in zip(c, sz)),
                     "vertex": (c[0] + sz[0], c[1] + sz[1], top)}[light]
    ground = draw(st.one_of(st.none(), st.tuples(st.floats(1e-3, 2000), coord, coord)))
    refl = st.tuples(*[st.floats(0, 1)] * 3)
    return rj.Scene(
        camera=rj.Camera(eye=tuple(k * x for x in eye), focal=draw(st.floats(1e-6, 1e6))),
        screen=rj.Screen(width=draw(st.integers(1, 40)), height=draw(st.integers(1, 40)),
                         scale=draw(st.one_of(st.none(), st.floats(1e-3, 1e3).map(lambda s: s / 100))),
                         floor=draw(st.floats(0, 254))),
        light=None if light is None else rj.Light(tuple(k * x for x in light)),
        ground=None if ground is None else rj.Ground(size=k * ground[0], center=(k * ground[1], k * ground[2]),
                                                     reflectivity=draw(refl)),
        cubes=tuple(rj.Cube(corner=tuple(k * x for x in c), size=tuple(k * x for x in sz), reflectivity=draw(refl))
                    for c, sz in cubes),
        axes=draw(st.one_of(st.none(), st.floats(1e-3, 1e6).map(lambda L: rj.Axes(k * L)))),
        rays=draw(st.one_of(st.none(), st.just(rj.Rays()))))


@pytest.mark.filterwarnings("error::RuntimeWarning")   # no overflow or NaN warning escapes render()
@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(data=st.data(), shading=st.sampled_from(SHADINGS), precision=st.sampled_from(PRECISIONS),
       samples=st.sampled_from(OPTIONS["samples"]), lines=st.sampled_from(OPTIONS["lines"]),
       shadows=st.sampled_from(OPTIONS["shadows"]))
def test_random_scenes_render_sane_frames(data, shading, precision, samples, lines, shadows):
    try:
        s = data.draw(any_scene())
    except rj.SceneError:
        assume(False)  # the camera inside a cube: a validation error is the documented answer
    try:
        f = rj.render(s, shading, precision=precision, samples=samples, lines=lines, shadows=shadows)
    except rj.SceneError as e:  # the one validation error render() itself may give
        assert precision == "float32" and "use precision='float64'" in str(e)
        return
    assert_sane(f, s)
    assert f.stages == tuple(dict.fromkeys(f.stages))
