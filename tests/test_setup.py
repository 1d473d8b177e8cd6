"""The compiled set-up (rasterjit.kernels.setup) against the NumPy statement of the same
mathematics (rasterjit.pipeline, and the set-up as it was in NumPy: setup_reference): the
same viewer coordinates, crossings, hulls, depth planes and diffuse values, bit for bit, on
the test scenes and on random ones."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from helpers import python_callable
from setup_reference import _ray_casts, reference
from test_extremes import SCENES, any_scene, scene

import rasterjit as rj
from rasterjit import geometry
from rasterjit import pipeline as pl
from rasterjit.kernels import setup as ks

SHADINGS = ("flat", "bilinear", "perspective", "exact")


def test_the_transform_by_T_is_numpys_bit_for_bit():
    """kernels.setup.viewer rounds as pipeline.to_viewer does, for blocks and single points."""
    viewer, viewer_point = python_callable(ks.viewer), python_callable(ks.viewer_point)
    rng = np.random.default_rng(7)
    for eye in [(200.0, 200.0, 200.0), (-3.0, 170.0, 0.5), (0.0, 0.0, 9.0), (1e6, -2e5, 3e4)]:
        T = pl.world_to_viewer(eye)
        R, t = np.ascontiguousarray(T[:3, :3]), T[:3, 3]
        for n in (1, 2, 3, 4, 9, 500):
            p = rng.standard_normal((n, 3)) * 10.0 ** rng.uniform(-3, 3, (n, 1))
            expect = pl.to_viewer(T, p)
            fn = viewer_point if n == 1 else viewer
            got = np.array([fn(R, t, x, y, z) for x, y, z in p])
            assert np.array_equal(got, expect), (eye, n)


def _boxes(rng, n):
    lo = rng.uniform(-200, 200, (n, 3))
    lo[:, 2] = rng.uniform(-20, 80, n)
    return lo, lo + rng.uniform(1, 100, (n, 3))


def _same_hulls(lo, hi, light, square):
    pts, counts = pl.ground_shadow_hulls(lo, hi, light, square)
    pw, got_counts = ks.shadow_hulls(lo, hi, light, np.ascontiguousarray(square))
    keep = np.flatnonzero(counts >= 3)
    keep = keep[np.argsort(counts[keep], kind="stable")]
    np.testing.assert_array_equal(got_counts, counts[keep])
    for o, b in enumerate(keep):
        np.testing.assert_array_equal(pw[o, :got_counts[o], :2], pts[b, :counts[b]])
        assert (pw[o, :, 2] == 0).all()


def test_the_shadow_hulls_are_pipelines_bit_for_bit():
    """Lights above, level with and below the tops, inside a box, hulls past the ground's
    edge: kernels.setup.shadow_hulls is pipeline.ground_shadow_hulls."""
    rng = np.random.default_rng(11)
    for _ in range(60):
        lo, hi = _boxes(rng, 12)
        level = [hi[0, 2], lo[1, 2], (lo[2] + hi[2])[2] / 2]
        z = rng.choice([rng.uniform(1, 400), *level])
        light = np.array([rng.uniform(-300, 300), rng.uniform(-300, 300), z])
        if rng.random() < 0.2:
            light = (lo[3] + hi[3]) / 2          # inside a box: the whole ground is dark
        square = np.array([[-150.0, -150.0], [150.0, -150.0], [150.0, 150.0], [-150.0, 150.0]])
        _same_hulls(lo, hi, light, square * rng.uniform(0.3, 3.0))


@settings(max_examples=80, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 32 - 1), z=st.floats(-50, 500), n=st.integers(0, 6))
def test_random_shadow_hulls_are_pipelines(seed, z, n):
    rng = np.random.default_rng(seed)
    lo, hi = _boxes(rng, n)
    light = np.array([rng.uniform(-300, 300), rng.uniform(-300, 300), z])
    square = np.array([[-100.0, -120.0], [180.0, -120.0], [180.0, 90.0], [-100.0, 90.0]])
    _same_hulls(lo, hi, light, square)


def assert_plan_is_the_numpy_set_up(s: rj.Scene, shading: str, size=None, scale=None) -> None:
    """Every array of geometry.build's plan (float64) is the NumPy set-up's."""
    try:
        g = geometry.build(s, shading, size=size, scale=scale)
    except rj.SceneError:
        return
    faces, shadows, lines = reference(s, shading, size, scale)
    p = g.polygons
    for name in ("vx", "vy", "start", "r0", "r1", "plane", "poly_id"):
        np.testing.assert_array_equal(getattr(p, name), getattr(faces, name), err_msg=name)
    np.testing.assert_array_equal(g.refl, faces.refl)
    if s.light is not None:
        sh = g.shading
        if shading == "bilinear":
            np.testing.assert_array_equal(sh.vI, faces.vI)
        elif shading == "perspective":
            np.testing.assert_array_equal(sh.vI, faces.vIz)
            np.testing.assert_array_equal(sh.pscale, faces.pscale)
        elif shading == "flat":
            np.testing.assert_array_equal(sh.value, faces.value)
        else:
            n_dot_r = np.sum(faces.normal * (g.shading.light - faces.anchor), axis=1)
            np.testing.assert_array_equal(sh.n_dot_r, n_dot_r)
    if g.shadow_mode == rj.kernels.SHADOW_POLYGONS:
        for name in ("vx", "vy", "start", "r0", "r1"):
            np.testing.assert_array_equal(getattr(g.shadows, name), getattr(shadows, name), err_msg=name)
    else:
        assert shadows is None or not (p.poly_id == 0).any() or s.light is None
    for name in ("x0", "y0", "x1", "y1", "colors"):
        np.testing.assert_array_equal(getattr(g.lines, name), getattr(lines, name), err_msg=name)


CASES = {
    **SCENES,
    "camera in the ground's plane": scene(eye=(300.0, 300.0, 0.0)),
    "ground crossing the camera plane": dataclasses.replace(rj.demo_scene(), ground=rj.Ground(size=6000)),
    "cube straddling the camera plane": scene(cubes=(
        rj.Cube(corner=(0.0, 0.0, 10.0), size=100.0), rj.Cube(corner=(-100.0, 190.0, 150.0), size=(400, 20, 20))),
        scale=0.3, ground=400.0, axes=500.0, rays=True),
    "light level with the top": scene(light=(-20.0, 110.0, 110.0), rays=True, axes=50.0),
    "light below the top": scene(light=(300.0, 40.0, 60.0), rays=True),
    "light inside the cube": scene(light=(50.0, 50.0, 60.0)),
    "light behind the camera": scene(eye=(160.0, 20.0, 60.0), light=(320.0, 40.0, 120.0), rays=True),
    "a grid of cubes": scene(cubes=tuple(rj.Cube(corner=(-300.0 + 60 * i, -300.0 + 70 * j, 5.0 * i), size=30.0)
                                         for i in range(10) for j in range(9)), size=(320, 240), rays=True),
}


@pytest.mark.parametrize("shading", SHADINGS)
@pytest.mark.parametrize("name", CASES)
def test_the_plan_is_the_numpy_set_up_on_the_test_scenes(name, shading):
    s = CASES[name]
    assert_plan_is_the_numpy_set_up(s, shading)
    assert_plan_is_the_numpy_set_up(s, shading, size=(4 * s.screen.width, 4 * s.screen.height),
                                    scale=4 * geometry.build(s, shading).scale)


@settings(max_examples=150, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(data=st.data(), shading=st.sampled_from(SHADINGS))
def test_the_plan_is_the_numpy_set_up_on_random_scenes(data, shading):
    try:
        s = data.draw(any_scene())
    except rj.SceneError:
        assume(False)
    assert_plan_is_the_numpy_set_up(s, shading)


def test_the_plan_is_typed_and_in_the_kernels_precision():
    """Named records, each array in the precision asked for (indices int64, colours uint8)."""
    s = dataclasses.replace(rj.demo_scene(), rays=rj.Rays())
    for ft in (np.float32, np.float64):
        for shadows in ("polygon", "exact"):
            g = geometry.build(s, "bilinear", ft, shadows)
            assert g.ft is ft and g.n_polygons == 4
            # the shading record holds only what bilinear shading reads; the rest is None
            assert [n for n, a in g.shading._asdict().items() if a is None] == ["pscale", "value", "n_dot_r"]
            for rec in (g.polygons, g.shading, g.shadows, g.boxes):
                for name, a in rec._asdict().items():
                    if a is None:
                        continue
                    want = np.int64 if name in ("start", "r0", "r1", "poly_id") else ft
                    # the frame's own arrays are writable; the boxes are the scene's, made
                    # once a precision and shared by its frames, so read-only
                    shared = rec is g.boxes
                    assert a.dtype == want and a.flags.c_contiguous, (type(rec).__name__, name)
                    assert a.flags.writeable != shared, (type(rec).__name__, name)
            assert g.K.dtype == ft and not g.K.flags.writeable
            assert g.lines.colors.dtype == np.uint8 and g.lines.x0.dtype == np.float64
            assert g.shadow_mode == (rj.kernels.SHADOW_POLYGONS if shadows == "polygon" else rj.kernels.SHADOW_RAYS)
            assert (len(g.shadows.r0) > 0) == (shadows == "polygon")


@pytest.mark.parametrize("Ps", [(0.1, -0.2, 0.9), (0.3, 0.3, 0.25), (0.0, 0.0, 0.1), (0.2, 0.1, -0.5)],
                         ids=["above", "level_with_a_top", "between", "below_the_ground"])
def test_ray_casts_are_pipelines_segments(Ps):
    """The compiled ray casts (light -> top vertices, vertex -> shadow point where one is
    cast) are pipeline.shadow_lambda's and shadow_point's, bit for bit, also with the light
    level with a box's top (lambda undefined), between the boxes' tops, or below the ground."""
    lo = np.array([[-0.5, -0.4, 0.0], [0.1, 0.2, 0.05], [0.3, -0.3, 0.1]])
    hi = np.array([[-0.2, -0.1, 0.25], [0.4, 0.5, 0.3], [0.45, -0.1, 0.2]])
    Ps = np.array(Ps)
    got, want = ks.ray_casts(lo, hi, Ps), _ray_casts(lo, hi, Ps)
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g, w)
    assert len(got[0]) >= 12
