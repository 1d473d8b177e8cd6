"""The reference ray caster against hand-computed values (seed worked numbers, CONVENTIONS).

Every expected value here is computed by hand in the test (explicit formulas of
the seed), never taken from the reference or the renderer.
"""
from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rasterjit.scene import Camera, Cube, Ground, Light, Scene, Screen, demo_scene
from reference import diffuse, plane_lambda, raycast, viewer_rotation

SEED_LIGHT = (-20.0, 110.0, 200.0)
SEED_CUBE = Cube(corner=(0.0, 0.0, 10.0), size=100.0, reflectivity=(0.8, 0.0, 0.0))
SEED_GROUND = Ground(size=600.0, reflectivity=(0.6, 0.6, 0.6))


def scene(eye, w, h, scale, *, cubes=(SEED_CUBE,), ground=SEED_GROUND, light=SEED_LIGHT,
          focal=100.0) -> Scene:
    """A scene with an explicit scale (the reference does no automatic fit)."""
    return Scene(camera=Camera(eye=eye, focal=focal), screen=Screen(width=w, height=h, scale=scale),
                 light=Light(position=light) if light is not None else None,
                 ground=ground, cubes=tuple(cubes))


def lambert(p, n, k, light) -> float:
    """Seed eq. 3 by hand for one point, one channel."""
    r = [ls - ps for ls, ps in zip(light, p)]
    r2 = sum(c * c for c in r)
    nr = sum(a * b for a, b in zip(n, r))
    return k * nr / (math.sqrt(sum(c * c for c in n)) * math.sqrt(r2)) / r2 if nr > 0 else 0.0


def demo_viewer(p) -> tuple[float, float, float]:
    """Seed T for E = (200, 200, 200) with the seed's worked cos/sin values."""
    ct = st = 1 / math.sqrt(2)
    cp, sp, rho = 1 / math.sqrt(3), math.sqrt(6) / 3, 200 * math.sqrt(3)
    x, y, z = p
    return (-st * x + ct * y, -cp * ct * x - cp * st * y + sp * z, -sp * ct * x - sp * st * y - cp * z + rho)


def pixel_of(viewer, sc: Scene) -> tuple[int, int]:
    """(col, row) of the pixel containing the projection of a viewer-space point."""
    xv, yv, zv = viewer
    d, s = sc.camera.focal, sc.screen.scale
    u = sc.screen.width / 2 + s * d * xv / zv
    v = sc.screen.height / 2 - s * d * yv / zv
    return math.floor(u), math.floor(v)


# ---------------------------------------------------------------------------
# seed worked numbers


def test_seed_diffuse_value():
    value = diffuse(np.array([100.0, 100.0, 110.0]), np.array([0.0, 0.0, 1.0]),
                    np.array([0.8, 0.0, 0.0]), np.array(SEED_LIGHT))
    assert value[0] == pytest.approx(0.8 * 90 / math.sqrt(22600) / 22600, rel=1e-12)
    assert value[0] == pytest.approx(2.119e-5, abs=5e-9)
    assert value[1] == value[2] == 0.0


def test_diffuse_is_zero_facing_away():
    value = diffuse(np.array([100.0, 100.0, 10.0]), np.array([0.0, 0.0, -1.0]),
                    np.array([0.8, 0.5, 0.2]), np.array(SEED_LIGHT))
    assert np.all(value == 0.0)


def test_seed_shadow_lambda_and_point():
    p_i, p_s = np.array([100.0, 100.0, 110.0]), np.array(SEED_LIGHT)
    lam = plane_lambda(p_i, p_s - p_i, np.array([0.0, 0.0, 1.0]), np.zeros(3))
    assert lam == pytest.approx(-11 / 9, rel=1e-12)
    shadow = p_i + lam * (p_s - p_i)
    assert shadow == pytest.approx([246.667, 87.778, 0.0], abs=1e-3)


def test_seed_top_corners_cast_the_seed_quad():
    p_s = np.array(SEED_LIGHT)
    corners = np.array([[0, 0, 110], [100, 0, 110], [100, 100, 110], [0, 100, 110]], dtype=float)
    lam = plane_lambda(corners, p_s - corners, np.array([0.0, 0.0, 1.0]), np.zeros(3))
    quad = corners + lam[:, None] * (p_s - corners)
    expected = [[24.444, -134.444], [246.667, -134.444], [246.667, 87.778], [24.444, 87.778]]
    assert quad[:, :2] == pytest.approx(np.array(expected), abs=1e-3)


def test_seed_rotation_values():
    rot, rho = viewer_rotation((200.0, 200.0, 200.0))
    assert rho == pytest.approx(200 * math.sqrt(3), rel=1e-15)
    for p in ([100.0, 100.0, 110.0], [0.0, 0.0, 10.0], [-300.0, 250.0, 0.0]):
        assert rot @ p + [0, 0, rho] == pytest.approx(demo_viewer(p), abs=1e-12)


def test_vertical_camera_takes_theta_zero():
    rot, rho = viewer_rotation((0.0, 0.0, 400.0))
    assert rho == 400.0
    assert rot == pytest.approx(np.array([[0, 1, 0], [-1, 0, 0], [0, 0, -1]]), abs=0)


# ---------------------------------------------------------------------------
# pixels against hand-computed rays


def test_world_origin_is_under_the_screen_centre():
    sc = scene((200.0, 200.0, 200.0), 161, 129, 1.0, cubes=())
    ref = raycast(sc)
    assert ref.ids[64, 80] == 0
    assert ref.depth[64, 80] == pytest.approx(200 * math.sqrt(3), rel=1e-12)
    expected = 0.6 * 200 / 52500 ** 1.5  # r = (-20, 110, 200), |r|^2 = 52500
    assert ref.intensity[64, 80] == pytest.approx([expected] * 3, rel=1e-12)
    assert ref.lit[64, 80] and not ref.shadow[64, 80]


def side_scene(**kw) -> Scene:
    """Camera on the x axis: x_v = y_w, y_v = z_w, z_v = 300 - x_w."""
    cube = Cube(corner=(-50.0, -50.0, -50.0), size=100.0, reflectivity=(0.2, 0.4, 0.6))
    opts = dict(cubes=(cube,), ground=None, light=(200.0, 0.0, 0.0))
    opts.update(kw)
    return scene((300.0, 0.0, 0.0), 161, 121, 1.0, **opts)


def test_ray_hits_the_face_facing_the_camera():
    ref = raycast(side_scene())
    k = np.array([0.2, 0.4, 0.6])
    # centre pixel: ray along -x_w hits (50, 0, 0) on the face x = 50
    assert ref.ids[60, 80] == 1
    assert ref.depth[60, 80] == pytest.approx(250.0, rel=1e-12)
    assert ref.intensity[60, 80] == pytest.approx(k / 150 ** 2, rel=1e-12)
    # pixel (90, 55): x_p = 10, y_p = 5, viewer ray t (0.1, 0.05, 1) meets z_v = 250 at (50, 25, 12.5)
    assert ref.ids[55, 90] == 1
    assert ref.depth[55, 90] == pytest.approx(250.0, rel=1e-12)
    expected = [lambert((50, 25, 12.5), (1, 0, 0), kc, (200, 0, 0)) for kc in k]
    assert ref.intensity[55, 90] == pytest.approx(expected, rel=1e-12)


def test_ground_just_under_a_low_wide_angle_camera():
    # E = (400, 0, 0.5), theta = 0, D = 10, s = 1: pixel (80, 127) has x_p = 0.5, y_p = -63.5,
    # viewer ray t (0.05, -6.35, 1); world z of its direction = -6.35 sin(phi) - cos(phi)
    sc = scene((400.0, 0.0, 0.5), 160, 128, 1.0, ground=Ground(size=1000.0), focal=10.0)
    rho = math.sqrt(400 ** 2 + 0.5 ** 2)
    sp, cp = 400 / rho, 0.5 / rho
    t = 0.5 / (6.35 * sp + cp)  # about 0.0787: in front of the camera, 0.5 from the eye
    x = 400 + t * (6.35 * cp - sp)
    ref = raycast(sc)
    assert ref.ids[127, 80] == 0 and ref.depth[127, 80] == pytest.approx(t, rel=1e-12)
    expected = lambert((x, 0.05 * t, 0.0), (0, 0, 1), 0.6, SEED_LIGHT)
    assert ref.intensity[127, 80] == pytest.approx([expected] * 3, rel=1e-9)


def test_background_where_no_ray_hits():
    ref = raycast(side_scene())
    # pixel (0, 0): ray t (-0.8, 0.6, 1) is at x_v = -200 when it reaches the cube's depth
    assert ref.ids[0, 0] == -1
    assert ref.depth[0, 0] == math.inf
    assert np.all(np.isnan(ref.intensity[0, 0]))
    assert not ref.lit[0, 0] and not ref.shadow[0, 0]
    # the cube spans 40..50 / 250..300 * 100 projection units: |x_p|, |y_p| <= 20 at the front face
    hit = ref.ids == 1
    assert hit[60 - 19:60 + 20, 80 - 19:80 + 20].all()
    assert not hit[:, :80 - 21].any() and not hit[:60 - 21].any()


def test_a_cube_behind_the_camera_is_not_drawn():
    behind = Cube(corner=(350.0, -50.0, -50.0), size=100.0)
    ref = raycast(side_scene(cubes=(behind,)))
    assert np.all(ref.ids == -1) and np.all(np.isinf(ref.depth))


def test_nearest_cube_wins_whatever_the_order():
    far = Cube(corner=(-50.0, -50.0, -50.0), size=100.0)
    near = Cube(corner=(100.0, -20.0, -20.0), size=(50.0, 40.0, 40.0))
    for cubes, near_id in (((far, near), 2), ((near, far), 1)):
        ref = raycast(side_scene(cubes=cubes))
        assert ref.ids[60, 80] == near_id
        assert ref.depth[60, 80] == pytest.approx(150.0, rel=1e-12)


def test_depth_and_intensity_of_the_top_face_centre():
    # Q = (50, 50, 110): x_v = 0, y_v = 120/sqrt(6), z_v = 390/sqrt(3) (seed T by hand)
    zv = 390 / math.sqrt(3)
    yp = 100 * (120 / math.sqrt(6)) / zv
    sc = scene((200.0, 200.0, 200.0), 161, 129, 20 / yp)  # Q lands on the centre of pixel (80, 44)
    ref = raycast(sc)
    assert ref.ids[44, 80] == 1
    assert ref.depth[44, 80] == pytest.approx(zv, rel=1e-12)
    expected = 0.8 * 90 / 16600 ** 1.5  # r = (-70, 60, 90)
    assert ref.intensity[44, 80] == pytest.approx([expected, 0, 0], rel=1e-9)
    assert ref.lit[44, 80]


def test_faces_turned_away_from_the_light_are_dark_not_shadowed():
    sc = scene((200.0, 200.0, 200.0), 160, 128, 2.0)
    ref = raycast(sc)
    col, row = pixel_of(demo_viewer((100.0, 50.0, 60.0)), sc)  # face x = 100, light at x = -20
    assert ref.ids[row, col] == 1
    assert np.all(ref.intensity[row, col] == 0) and not ref.lit[row, col] and not ref.shadow[row, col]
    col, row = pixel_of(demo_viewer((50.0, 100.0, 60.0)), sc)  # face y = 100, light at y = 110
    assert ref.ids[row, col] == 1
    assert ref.lit[row, col] and ref.intensity[row, col, 0] > 0


def top_down_scene(**kw) -> Scene:
    """Camera straight above: x_v = y_w, y_v = -x_w, z_v = 400 - z_w; with D = 100, s = 1
    the ground point (x, y) is at x_p = y/4, y_p = -x/4, pixel (80 + y/4, 80 + x/4)."""
    return scene((0.0, 0.0, 400.0), 161, 161, 1.0, **kw)


def ground_pixel(x: float, y: float) -> tuple[int, int]:
    """(row, col) of the top-down pixel centred on the ground point (x, y) (multiples of 4)."""
    return 80 + int(x) // 4, 80 + int(y) // 4


def test_seed_shadow_just_inside_and_outside_the_quad():
    ref = raycast(top_down_scene())
    # seed shadow corner (246.667, 87.778): (244, 84) is inside, (248, 88) outside
    inside, outside = ground_pixel(244, 84), ground_pixel(248, 88)
    assert ref.ids[inside] == 0 and ref.depth[inside] == pytest.approx(400.0, rel=1e-12)
    assert ref.shadow[inside] and not ref.lit[inside]
    assert np.all(ref.intensity[inside] == 0)
    assert ref.ids[outside] == 0 and ref.lit[outside] and not ref.shadow[outside]
    expected = 0.6 * 200 / 112308 ** 1.5  # r = (-268, 22, 200)
    assert ref.intensity[outside] == pytest.approx([expected] * 3, rel=1e-12)
    # seed corner (24.444, -134.444): (28, -128) inside, (20, -136) outside
    assert ref.shadow[ground_pixel(28, -128)]
    assert ref.lit[ground_pixel(20, -136)]


def test_pixel_near_the_seed_vertex_reproduces_the_seed_value():
    sc = dataclasses.replace(top_down_scene(), screen=Screen(width=301, height=301, scale=4.0))
    ref = raycast(sc)
    # top face at z_v = 290; (99.5, 99.5, 110) projects to x_p = 100 * 99.5 / 290 = -y_p
    xp = 100 * 99.5 / 290
    col, row = math.floor(150.5 + 4 * xp), math.floor(150.5 + 4 * xp)
    hit_y = 290 * ((col + 0.5 - 150.5) / 4) / 100  # world y = x_v
    hit_x = -290 * ((150.5 - row - 0.5) / 4) / 100  # world x = -y_v
    assert 99 < hit_x < 100 and 99 < hit_y < 100
    assert ref.ids[row, col] == 1 and ref.depth[row, col] == pytest.approx(290.0, rel=1e-12)
    expected = lambert((hit_x, hit_y, 110.0), (0, 0, 1), 0.8, SEED_LIGHT)
    assert ref.intensity[row, col, 0] == pytest.approx(expected, rel=1e-12)
    assert ref.intensity[row, col, 0] == pytest.approx(2.119e-5, rel=2e-2)


def test_a_cube_shadows_another_cube():
    big = Cube(corner=(-100.0, -100.0, -100.0), size=(200.0, 200.0, 100.0), reflectivity=(0.5, 0.5, 0.5))
    small = Cube(corner=(0.0, -10.0, 50.0), size=20.0)
    ref = raycast(top_down_scene(cubes=(big, small), ground=None, light=(400.0, 0.0, 300.0)))
    # (-88, 0, 0): its segment to the light crosses x = 0 at z = 300 * 88/488 = 54.1 (inside small)
    dark = ground_pixel(-88, 0)
    assert ref.ids[dark] == 1 and ref.shadow[dark] and not ref.lit[dark]
    # (-40, 0, 0): it reaches x = 0 at z = 300 * 40/440 = 27.3, below small
    light = ground_pixel(-40, 0)
    assert ref.ids[light] == 1 and ref.lit[light] and not ref.shadow[light]
    assert not raycast(top_down_scene(cubes=(big, small), ground=None, light=(400.0, 0.0, 300.0)),
                       shadows=False).shadow.any()


def test_only_the_segment_to_the_light_counts():
    cube = Cube(corner=(40.0, -20.0, 60.0), size=40.0)
    # the line from (-100, 0, 0) through (0, 0, 50) enters the cube at (40, 0, 70)
    beyond = raycast(top_down_scene(cubes=(cube,), light=(0.0, 0.0, 50.0)))
    # the same line with the light at (150, 0, 125), past the cube
    behind = raycast(top_down_scene(cubes=(cube,), light=(150.0, 0.0, 125.0)))
    p = ground_pixel(-100, 0)
    assert beyond.ids[p] == 0 and beyond.lit[p] and not beyond.shadow[p]
    assert behind.ids[p] == 0 and behind.shadow[p] and not behind.lit[p]


def test_ground_seen_from_below_is_not_drawn():
    below = raycast(scene((200.0, 200.0, -200.0), 161, 129, 1.0))
    above = raycast(scene((200.0, 200.0, 200.0), 161, 129, 1.0))
    assert (above.ids == 0).sum() > 5000  # control: the same ground is drawn from above
    assert not (below.ids == 0).any()
    assert below.ids[64, 80] == -1  # the ray to the origin meets nothing else
    assert (below.ids == 1).sum() > 500  # the cube is seen through the (one-sided) ground


def test_no_light_means_no_intensity():
    ref = raycast(scene((200.0, 200.0, 200.0), 160, 128, 1.0, light=None))
    surface = ref.ids >= 0
    assert surface.sum() > 5000
    assert np.all(ref.intensity[surface] == 0) and np.all(np.isnan(ref.intensity[~surface]))
    assert not ref.lit.any() and not ref.shadow.any()


def test_scale_is_required():
    with pytest.raises(ValueError, match="scale"):
        raycast(demo_scene())


def test_fast_enough_and_works_at_640x480():
    sc = scene((200.0, 200.0, 200.0), 160, 128, 1.0)
    start = time.perf_counter()
    raycast(sc)
    assert time.perf_counter() - start < 1.0
    big = raycast(scene((200.0, 200.0, 200.0), 640, 480, 4.0))
    assert big.ids.shape == (480, 640) and big.intensity.shape == (480, 640, 3)
    assert {-1, 0, 1} <= set(np.unique(big.ids).tolist())


# ---------------------------------------------------------------------------
# property: a box wholly in front of the camera covers exactly the convex hull
# of its projected vertices


def seed_viewer(eye, p) -> tuple[float, float, float]:
    """Seed T written out for a general eye (h > 0)."""
    xe, ye, ze = eye
    rho, h = math.sqrt(xe * xe + ye * ye + ze * ze), math.hypot(xe, ye)
    st_, ct, sp, cp = ye / h, xe / h, h / rho, ze / rho
    x, y, z = p
    return (-st_ * x + ct * y, -cp * ct * x - cp * st_ * y + sp * z,
            -sp * ct * x - sp * st_ * y - cp * z + rho)


def convex_hull(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Counter-clockwise hull (monotone chain)."""
    pts = sorted(set(points))

    def half(seq):
        out: list[tuple[float, float]] = []
        for p in seq:
            while len(out) >= 2 and ((out[-1][0] - out[-2][0]) * (p[1] - out[-2][1])
                                     - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0])) <= 0:
                out.pop()
            out.append(p)
        return out[:-1]

    return half(pts) + half(pts[::-1])


def signed_distances(hull, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Smallest signed distance (positive inside) of the points (u, v) to the hull's edges."""
    best = np.full(u.shape, np.inf)
    for (x0, y0), (x1, y1) in zip(hull, hull[1:] + hull[:1]):
        length = math.hypot(x1 - x0, y1 - y0)
        best = np.minimum(best, ((x1 - x0) * (v - y0) - (y1 - y0) * (u - x0)) / length)
    return best


@settings(max_examples=40, deadline=None)
@given(corner=st.tuples(*[st.floats(-80, 40)] * 3), size=st.tuples(*[st.floats(5, 40)] * 3),
       rho=st.floats(250, 600), theta=st.floats(-math.pi, math.pi), phi=st.floats(0.05, math.pi - 0.05))
def test_box_image_is_the_hull_of_its_projected_vertices(corner, size, rho, theta, phi):
    # every vertex is within 139 of the origin, so z_v > rho - 139 > 0: wholly in front
    eye = (rho * math.sin(phi) * math.cos(theta), rho * math.sin(phi) * math.sin(theta), rho * math.cos(phi))
    vertices = [tuple(c + s * b for c, s, b in zip(corner, size, bits)) for bits in np.ndindex(2, 2, 2)]
    w, h, s = 64, 48, 0.8
    sc = scene(eye, w, h, s, cubes=(Cube(corner=corner, size=size),), ground=None)
    projected = [(w / 2 + s * 100 * x / z, h / 2 - s * 100 * y / z)
                 for x, y, z in (seed_viewer(eye, p) for p in vertices)]
    cols, rows = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    dist = signed_distances(convex_hull(projected), cols, rows)
    ids = raycast(sc).ids
    assert np.all(ids[dist > 1e-6] == 1)
    assert np.all(ids[dist < -1e-6] == -1)
