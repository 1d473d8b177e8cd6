"""``render(scene, shading="exact")`` against the independent ray-casting reference.

Each scene has an explicit ``screen.scale`` (the reference does no automatic fit).
Failures name the scene and the first disagreeing pixels with both values.
"""
from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

import rasterjit
from rasterjit.scene import Camera, Cube, Ground, Light, Scene, Screen, demo_scene
from reference import Reference, raycast

RTOL = 1e-9


def with_scale(sc: Scene, scale: float, width: int | None = None, height: int | None = None) -> Scene:
    """``sc`` with an explicit scale (and optionally another screen size)."""
    screen = dataclasses.replace(sc.screen, scale=scale, width=width or sc.screen.width,
                                 height=height or sc.screen.height)
    return dataclasses.replace(sc, screen=screen)


def cube(corner, size, k=(0.8, 0.0, 0.0)) -> Cube:
    """A cube with reflectivity ``k`` (default the seed's red)."""
    return Cube(corner=corner, size=size, reflectivity=k)


def make(eye, scale, cubes, light, ground=Ground(size=600.0, reflectivity=(0.6, 0.6, 0.6))) -> Scene:
    """A 160 x 128 scene with D = 100 and an explicit scale."""
    return Scene(camera=Camera(eye=eye, focal=100.0), screen=Screen(width=160, height=128, scale=scale),
                 light=Light(position=light), ground=ground, cubes=tuple(cubes))


SEED_CUBE = cube((0.0, 0.0, 10.0), 100.0)

SCENES: dict[str, Scene] = {
    "demo": with_scale(demo_scene(), 1.0),
    "demo-640x480": with_scale(demo_scene(), 4.0, 640, 480),
    # cube 2 (floating) hides part of cube 1 and casts shadows on the ground and on cube 1
    "two-cubes": make((300.0, 80.0, 150.0), 1.0,
                      [cube((-50.0, -50.0, 0.0), (100.0, 100.0, 150.0)),
                       cube((120.0, -20.0, 40.0), (40.0, 60.0, 50.0), (0.1, 0.7, 0.3))],
                      (350.0, -100.0, 160.0)),
    # nearest cube vertex at z_v = 77 < D; the ground reaches behind the camera
    "close": make((160.0, 130.0, 140.0), 1.0, [cube((0.0, 0.0, 0.0), 100.0)], (-50.0, 200.0, 250.0)),
    "high": make((30.0, 20.0, 500.0), 1.2, [SEED_CUBE], (-20.0, 110.0, 200.0)),
    "vertical": make((0.0, 0.0, 450.0), 1.2, [SEED_CUBE], (-20.0, 110.0, 200.0)),  # h = 0: theta = 0
    # light below the cube's top: unbounded shadow, clipped by the ground's edge
    "wide-low-light": make((600.0, 400.0, 300.0), 1.0, [SEED_CUBE], (300.0, -200.0, 60.0),
                           Ground(size=4000.0, reflectivity=(0.3, 0.5, 0.7))),
}

#: Extremes of CONVENTIONS (no guard on their content; compared like the scenes above).
EDGE_SCENES: dict[str, Scene] = {
    # light level with the top vertices: their shadow points are at infinity
    "light-level-with-top": make((200.0, 200.0, 200.0), 1.0, [SEED_CUBE], (300.0, -200.0, 110.0)),
    "light-inside-cube": make((200.0, 200.0, 200.0), 1.0, [SEED_CUBE], (50.0, 50.0, 60.0)),
    "light-just-above-cube": make((200.0, 200.0, 200.0), 1.0, [SEED_CUBE], (50.0, 50.0, 112.0)),
    "light-below-ground": make((200.0, 200.0, 200.0), 1.0, [SEED_CUBE], (50.0, 50.0, -100.0)),
    "light-between-cubes": make((250.0, 180.0, 220.0), 1.0,
                                [cube((0.0, 0.0, 0.0), 60.0), cube((100.0, -20.0, 0.0), (40.0, 100.0, 80.0), (0.2, 0.9, 0.1))],
                                (80.0, 30.0, 40.0)),
    "camera-below-ground": make((200.0, 200.0, -150.0), 1.0, [SEED_CUBE], (-20.0, 110.0, 200.0)),
    "grazing-camera": make((400.0, 300.0, 5.0), 1.5, [SEED_CUBE], (-20.0, 110.0, 200.0)),
    # a long cube reaching behind the camera (near-plane clipping)
    "cube-behind-camera": make((150.0, 150.0, 60.0), 1.0, [cube((0.0, 120.0, 0.0), (400.0, 60.0, 50.0))],
                               (-20.0, 110.0, 200.0)),
    "cube-through-ground": make((200.0, 150.0, 180.0), 1.0, [cube((-50.0, -50.0, -40.0), (100.0, 100.0, 80.0))],
                                (-100.0, 80.0, 200.0)),
    "stacked-cubes": make((250.0, 180.0, 220.0), 1.0,
                          [cube((0.0, 0.0, 0.0), 100.0), cube((25.0, 25.0, 100.0), 50.0, (0.2, 0.9, 0.1))],
                          (-60.0, 40.0, 300.0)),
    "offset-ground": make((200.0, 200.0, 200.0), 1.0, [SEED_CUBE], (-20.0, 110.0, 200.0),
                          Ground(size=300.0, center=(100.0, -50.0), reflectivity=(0.6, 0.6, 0.6))),
    "odd-screen-fractional-scale": with_scale(
        make((220.0, -130.0, 170.0), 1.0,
             [cube((10.0, 5.0, 10.0), 100.0), cube((-120.0, -40.0, 0.0), (30.0, 80.0, 60.0), (0.0, 0.0, 0.9))],
             (-20.0, 110.0, 200.0)), 0.777, 161, 121),
    "no-light": dataclasses.replace(with_scale(demo_scene(), 1.0), light=None),
    # the light lies in the plane of a surface (n . r = 0): that surface gets no light
    "light-in-plane-of-face-x100": make((200.0, 200.0, 200.0), 1.0, [SEED_CUBE], (100.0, 300.0, 150.0)),
    "light-in-ground-plane": make((300.0, 80.0, 150.0), 1.0, [SEED_CUBE], (-20.0, 110.0, 0.0)),
    # camera 0.5 above the ground with a wide field of view: the bottom rows see ground at
    # 0 < z_v < 0.25 (test_reference: pixel (80, 127) hits the ground at z_v = 0.0787)
    "low-wide-angle-camera": dataclasses.replace(
        make((400.0, 0.0, 0.5), 1.0, [SEED_CUBE], (-20.0, 110.0, 200.0), Ground(size=1000.0)),
        camera=Camera(eye=(400.0, 0.0, 0.5), focal=10.0)),
}
ALL_SCENES = {**SCENES, **EDGE_SCENES}


@functools.cache
def frame(name: str):
    """The renderer's exact-shading frame of a named scene (rendered once)."""
    return rasterjit.render(ALL_SCENES[name], shading="exact")


@functools.cache
def reference(name: str) -> Reference:
    """The ray-cast reference of a named scene (computed once)."""
    return raycast(ALL_SCENES[name])


def reflectivity_table(sc: Scene) -> np.ndarray:
    """Rows: background (-1, last row), ground (0), cubes (1..n)."""
    table = np.zeros((len(sc.cubes) + 2, 3))
    if sc.ground is not None:
        table[0] = sc.ground.reflectivity
    for k, c in enumerate(sc.cubes, start=1):
        table[k] = c.reflectivity
    return table


def renderer_lit(name: str) -> np.ndarray:
    """The frame's pixels with intensity > 0 in a channel whose reflectivity is > 0."""
    f = frame(name)
    k = reflectivity_table(ALL_SCENES[name])[np.asarray(f.ids)]
    with np.errstate(invalid="ignore"):
        return np.any((np.asarray(f.intensity) > 0) & (k > 0), axis=-1)


def describe(mask: np.ndarray, limit: int = 5, **arrays: np.ndarray) -> str:
    """The first pixels of ``mask`` as 'row,col: name=value ...'."""
    rows, cols = np.nonzero(mask)
    lines = [f"{int(mask.sum())} pixels"]
    for r, c in list(zip(rows, cols))[:limit]:
        lines.append(f"  (row {r}, col {c}): " + " ".join(f"{k}={v[r, c]!r}" for k, v in arrays.items()))
    return "\n".join(lines)


def test_every_scene_has_all_kinds_of_pixels():
    """Guard on the scenes themselves: each comparison below has something to compare."""
    for name in SCENES:
        ref = reference(name)
        assert (ref.ids == 0).sum() > 1000 and (ref.ids >= 1).sum() > 300, name
        assert ref.shadow[ref.ids == 0].sum() > 500 and ref.lit[ref.ids >= 1].sum() > 100, name
    two = reference("two-cubes")
    assert two.shadow[two.ids == 1].sum() > 100  # cube 2 shadows cube 1 (ray cast only)
    hidden = raycast(dataclasses.replace(SCENES["two-cubes"], cubes=SCENES["two-cubes"].cubes[:1]))
    assert ((hidden.ids == 1) & (two.ids == 2)).sum() > 300  # cube 2 is in front of cube 1


@pytest.mark.parametrize("name", ALL_SCENES)
def test_ids_agree(name):
    f, ref = frame(name), reference(name)
    ids = np.asarray(f.ids)
    assert ids.shape == ref.ids.shape
    differ = ids != ref.ids
    assert differ.mean() <= 1e-3, f"{name}: ids differ on " + describe(differ, renderer=ids, reference=ref.ids)


@pytest.mark.parametrize("name", ALL_SCENES)
def test_depth_agrees_where_ids_agree(name):
    f, ref = frame(name), reference(name)
    ids, depth = np.asarray(f.ids), np.asarray(f.depth, dtype=float)
    surface = (ids == ref.ids) & (ref.ids >= 0)
    with np.errstate(invalid="ignore"):  # inf - inf on the background
        bad = surface & ~(np.abs(depth - ref.depth) <= RTOL * ref.depth)
    assert not bad.any(), f"{name}: depth differs on " + describe(bad, renderer=depth, reference=ref.depth)


@pytest.mark.parametrize("name", ALL_SCENES)
def test_background_has_no_depth_and_no_intensity(name):
    f, ref = frame(name), reference(name)
    ids, depth, inten = np.asarray(f.ids), np.asarray(f.depth, dtype=float), np.asarray(f.intensity)
    background = (ids == -1) & (ref.ids == -1)
    bad = background & ~(np.isinf(depth) & np.all(np.isnan(inten), axis=-1))
    assert not bad.any(), f"{name}: background " + describe(bad, depth=depth, intensity=inten)


@pytest.mark.parametrize("name", ALL_SCENES)
def test_intensity_agrees_where_both_are_lit(name):
    f, ref = frame(name), reference(name)
    ids, inten = np.asarray(f.ids), np.asarray(f.intensity, dtype=float)
    both = (ids == ref.ids) & ref.lit & renderer_lit(name)
    assert both.sum() >= 0.99 * ref.lit.sum(), f"{name}: only {both.sum()} of {ref.lit.sum()} lit pixels lit in both"
    with np.errstate(invalid="ignore"):  # NaN on the background
        close = np.all(np.abs(inten - ref.intensity) <= RTOL * np.abs(ref.intensity), axis=-1)
    bad = both & ~close
    assert not bad.any(), f"{name}: intensity differs on " + describe(bad, renderer=inten, reference=ref.intensity)


@pytest.mark.parametrize("name", ALL_SCENES)
def test_cube_faces_are_lit_exactly_when_they_face_the_light(name):
    """The polygon method casts no shadows onto cubes, so compare with 'faces the light'."""
    f, ref = frame(name), reference(name)
    ids = np.asarray(f.ids)
    coloured = reflectivity_table(ALL_SCENES[name])[ref.ids].max(axis=-1) > 0
    cubes = (ids == ref.ids) & (ref.ids >= 1) & coloured
    facing = ref.lit | ref.shadow
    differ = cubes & (renderer_lit(name) != facing)
    assert differ.sum() <= 1e-3 * cubes.sum(), (
        f"{name}: cube lighting differs on " + describe(differ, renderer=np.asarray(f.intensity), facing=facing))


@pytest.mark.parametrize("name", ALL_SCENES)
def test_ground_light_and_shadow_agree(name):
    f, ref = frame(name), reference(name)
    ground = (np.asarray(f.ids) == 0) & (ref.ids == 0)
    lit = renderer_lit(name)
    differ = ground & (lit != ref.lit)
    assert differ.sum() <= 5e-3 * ground.sum(), (
        f"{name}: ground shadow differs on " + describe(differ, renderer=np.asarray(f.intensity),
                                                        reference=ref.intensity, reference_shadow=ref.shadow))


@pytest.mark.parametrize("name", ALL_SCENES)
def test_ground_shadow_overlaps(name):
    """Stricter than the per-pixel share: the two shadow regions nearly coincide (IoU)."""
    f, ref = frame(name), reference(name)
    ground = (np.asarray(f.ids) == 0) & (ref.ids == 0)
    facing = ground & (ref.lit | ref.shadow)
    theirs, ours = facing & ~renderer_lit(name), facing & ref.shadow
    union = (theirs | ours).sum()
    iou = (theirs & ours).sum() / union if union else 1.0  # no shadow on either side: agreement
    assert iou >= 0.98, f"{name}: shadow IoU {iou:.4f}; differ on " + describe(theirs != ours, renderer=theirs, reference=ours)
