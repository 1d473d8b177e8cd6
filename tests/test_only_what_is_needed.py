"""Model only what a scene requires (issue 4): render() runs, and compiles, only the kernel
stages a scene needs, and rasterizes only faces that face the camera on the screen."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from helpers import rotation
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from setup_reference import reference

import rasterjit as rj
from rasterjit import geometry

ROOT = Path(__file__).resolve().parent.parent

#: Stage names (Frame.stages) of the shading and shadow work, and the post-processing kernels.
SHADING_STAGES = {"raster_flat", "raster_gouraud", "raster_exact"}
SHADOW_STAGES = {"fill_shadow", "shadow_rays"}
POST_KERNELS = {"to_levels", "resolve"}
#: The compiled set-up's stages (rasterjit.kernels.setup): faces, shadow outlines, segments,
#: the ray casts of a scene's [rays] (the kernels and the stage helpers they call).
SETUP_KERNELS = {"faces_plain", "faces_in_view", "project_plain", "pack_faces", "outlines_plain",
                 "outlines_in_view", "setup_segments", "ray_casts"}
#: The set-up's stage kernels that are not in rasterjit.kernels' namespace, which the probe
#: reports too: the face and outline stages, the projection with and without clipping, the
#: shadow hulls' kernels, the ray casts.
SETUP_STAGES = ("faces_plain", "faces_clipped", "faces_in_view", "screen_bounds", "project_plain",
                "project_clipped", "pack_faces", "outlines_plain", "outlines_clipped",
                "outlines_in_view", "_hulls_below", "_hulls_general", "_pack_hulls", "ray_casts")
#: What a scene compiles only when it needs it: clipping at the near plane or the guard band,
#: the shadow of a cube reaching the light's height.
COLD_PATHS = {"faces_clipped", "project_clipped", "_hulls_general"}

#: Runs in a fresh interpreter: renders the scene given as JSON (a scene dict of the TOML
#: schema plus render() options) and prints the compiled signatures of every kernel.
PROBE = r"""
import json, sys
import numba
import rasterjit as rj
import rasterjit.kernels as K
job = json.loads(sys.argv[1])
frame = rj.render(rj.scene_from_dict(job["scene"]), **job["options"])
if job["read"]:
    frame.ids, frame.intensity
kernels = {name: obj for name, obj in vars(K).items() if isinstance(obj, numba.core.dispatcher.Dispatcher)}
kernels.update({name: getattr(K.setup, name) for name in job["stages"]})
twins = {name: k.serial for name, k in kernels.items() if hasattr(k, "serial")}
print(json.dumps({"signatures": {name: len(k.signatures) + (len(twins[name].signatures) if name in twins else 0)
                                 for name, k in sorted(kernels.items())},
                  "parallel": {name: len(k.signatures) for name, k in twins.items() if len(kernels[name].signatures)},
                  "serial": {name: len(k.signatures) for name, k in twins.items() if len(k.signatures)},
                  "stages": list(frame.stages)}))
"""


def probe(cache: Path, scene: dict, read: bool = False, **options) -> dict:
    """Render in a fresh subprocess with the empty NUMBA_CACHE_DIR ``cache``; the probe's
    report: signatures (both builds of a kernel together), parallel and serial (the
    compiled builds of the parallel kernels), stages."""
    cache.mkdir(parents=True, exist_ok=True)
    assert not any(cache.iterdir())
    # two threads whatever the machine, so that threads=2 exists
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), NUMBA_NUM_THREADS="2")
    r = subprocess.run([sys.executable, "-c", PROBE, json.dumps({"scene": scene, "options": options, "read": read,
                                                         "stages": SETUP_STAGES})],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=1200)
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def used(signatures: dict[str, int]) -> set[str]:
    return {name for name, n in signatures.items() if n}


LINES_ONLY = {"camera": {"eye": [200, 200, 200]}, "screen": {"width": 160, "height": 128},
              "axes": {"length": 50}}
NO_LIGHT = {"camera": {"eye": [200, 200, 200]}, "screen": {"width": 160, "height": 128},
            "ground": {"size": 400}, "cube": [{"corner": [0, 0, 10], "size": 100}]}
FULL = dict(NO_LIGHT, light={"position": [-20, 110, 200]}, axes={"length": 50}, rays={})
#: A camera just above a cube (the ground runs behind it, through the near plane) and a
#: light level with the cube's top.
CLIPPED = {"camera": {"eye": [50, 50, 110.001]}, "screen": {"width": 65, "height": 49, "scale": 0.5},
           "light": {"position": [-50, 50, 110]}, "ground": {"size": 400},
           "cube": [{"corner": [0, 0, 10], "size": 100}]}

#: Every empty-cache render the tests below read: name -> (scene, read the Frame's arrays,
#: render() options).
PROBES = {
    "full": (FULL, False, {}),
    "full_read": (FULL, True, {}),
    "full_640_one_thread": (dict(FULL, screen={"width": 640, "height": 480}), False, {"threads": 1}),
    "full_two_threads": (FULL, False, {"threads": 2}),
    "lines_only": (LINES_ONLY, False, {}),
    "lines_only_wu": (LINES_ONLY, False, {"lines": "wu", "shading": "exact", "precision": "float32",
                                          "shadows": "exact"}),
    "no_light_bilinear": (NO_LIGHT, False, {"shading": "bilinear", "shadows": "exact"}),
    "no_light_exact": (NO_LIGHT, False, {"shading": "exact", "shadows": "exact"}),
    "clipped": (CLIPPED, False, {}),
}


@pytest.fixture(scope="module")
def probes(tmp_path_factory) -> dict:
    """Every probe of PROBES, two at a time (each is one core's compile of what its scene
    needs, seconds to tens of seconds): name -> the probe's report, or the exception it
    raised (so that only the tests reading a failed probe fail)."""
    root = tmp_path_factory.mktemp("probes")

    def run(name):
        scene, read, options = PROBES[name]
        try:
            return probe(root / name, scene, read, **options)
        except Exception as e:   # handed to the test that reads it
            return e

    with ThreadPoolExecutor(max_workers=2) as pool:
        return dict(zip(PROBES, pool.map(run, PROBES)))


@pytest.fixture
def report(probes):
    """report(name): the probe's report; a probe that failed fails the test reading it."""
    def get(name: str) -> dict:
        out = probes[name]
        if isinstance(out, Exception):
            raise out
        return out
    return get


def test_every_kernel_is_a_numba_dispatcher_the_probe_sees(report):
    sig = report("full")["signatures"]
    assert set(rj.kernels.__all__) <= set(sig)
    assert {"draw_lines", "draw_lines_wu", "rasterize", "to_levels", "finish", "ids_of"} <= set(sig)
    assert SETUP_KERNELS <= set(sig)


def test_a_lines_only_scene_compiles_only_the_line_kernel(report):
    sig, stages = report("lines_only")["signatures"], report("lines_only")["stages"]
    assert used(sig) == {"draw_lines", "setup_segments"}, sig
    assert sig["draw_lines"] == 1 and sig["setup_segments"] == 1
    assert stages == ["draw_lines"]


def test_a_lines_only_scene_with_wu_lines_compiles_only_wu(report):
    sig, stages = report("lines_only_wu")["signatures"], report("lines_only_wu")["stages"]
    assert used(sig) == {"draw_lines_wu", "setup_segments"}, sig
    assert stages == ["draw_lines_wu"]


@pytest.mark.parametrize("shading", ["bilinear", "exact"])
def test_a_scene_without_light_runs_no_shading_shadow_or_post_kernel(report, shading):
    out = report(f"no_light_{shading}")
    sig, stages = out["signatures"], out["stages"]
    got = used(sig)
    assert "rasterize" in got and sig["rasterize"] == 1
    assert not got & POST_KERNELS, sig
    assert not set(stages) & (SHADING_STAGES | SHADOW_STAGES)
    assert "draw_lines" not in got and "draw_lines_wu" not in got
    # only the faces' set-up, the visibility pass and at most the frame's arrays
    assert {"faces_plain", "faces_in_view", "pack_faces"} <= got, sig
    assert not got & {"outlines_plain", "outlines_in_view", "setup_segments", "_hulls_below"}, sig
    # (fitted without the light, the scene is drawn larger: the ground reaches past the
    # guard band and is clipped)
    assert got <= {"faces_plain", "faces_clipped", "faces_in_view", "screen_bounds",
                   "project_plain", "project_clipped", "pack_faces", "rasterize", "finish",
                   "ids_of"}, sig
    assert stages == ["raster_ids"]


def test_the_full_scene_compiles_what_it_uses_once(report):
    """The positive control: the demo compiles its raster, post and line kernels, one
    signature each, and nothing it does not run (the Frame's arrays are not read)."""
    sig, stages = report("full")["signatures"], report("full")["stages"]
    assert {"rasterize", "to_levels", "draw_lines"} | SETUP_KERNELS <= used(sig)
    assert not used(sig) & {"draw_lines_wu", "resolve", "finish", "ids_of", "fill_flat"}
    assert not used(sig) & COLD_PATHS, sig   # nothing of it is clipped; the light is high
    assert all(n <= 1 for n in sig.values()), sig
    assert stages[:2] == ["raster_gouraud", "fill_shadow"]


def test_clipping_and_a_light_level_with_a_cube_compile_their_paths(report):
    """The negative control of the cold paths: CLIPPED compiles the clipping projection
    and the general shadow hull, each once."""
    sig, stages = report("clipped")["signatures"], report("clipped")["stages"]
    assert COLD_PATHS <= used(sig) and sig["project_clipped"] == 1 and sig["_hulls_general"] == 1, sig
    assert sig["project_plain"] == 1, sig   # the plain and clipped set-ups share their stages' builds
    assert "fill_shadow" in stages


def test_a_frame_on_one_thread_compiles_only_the_serial_kernels(report):
    """An LCD-sized frame runs on one thread: the serial twins, no parallel build (the
    first frame with an empty cache is seconds sooner; no thread pool is started)."""
    out = report("full")
    assert out["parallel"] == {}, out
    assert set(out["serial"]) == {"rasterize", "to_levels", "draw_lines"}, out
    out = report("full_640_one_thread")
    assert out["parallel"] == {} and "rasterize" in out["serial"], out
    # the Frame's arrays, read later, are made on the frame's one thread too
    out = report("full_read")
    assert out["parallel"] == {} and {"ids_of", "finish"} <= set(out["serial"]), out


def test_a_frame_on_two_threads_compiles_only_the_parallel_kernels(report):
    out = report("full_two_threads")
    assert out["serial"] == {}, out
    assert set(out["parallel"]) == {"rasterize", "to_levels", "draw_lines"}, out


# ---------------------------------------------------------------------------
# stages (in process)


def _scene(**kw) -> rj.Scene:
    base = dict(camera=rj.Camera(eye=(200.0, 200.0, 200.0)), screen=rj.Screen(160, 128),
                light=rj.Light((-20.0, 110.0, 200.0)), ground=rj.Ground(size=400.0),
                cubes=(rj.Cube(corner=(0.0, 0.0, 10.0), size=100.0),), axes=None, rays=None)
    base.update(kw)
    return rj.Scene(**base)


@pytest.mark.parametrize("shading", ["flat", "bilinear", "perspective", "exact"])
@pytest.mark.parametrize("shadows", ["polygon", "exact"])
def test_a_scene_without_ground_never_fills_a_shadow(shading, shadows):
    f = rj.render(_scene(ground=None), shading, shadows=shadows)
    assert "fill_shadow" not in f.stages
    assert not (f.ids == 0).any()
    with_ground = rj.render(_scene(), shading, shadows=shadows)
    assert ("fill_shadow" if shadows == "polygon" else "shadow_rays") in with_ground.stages


@pytest.mark.parametrize("shadows", ["polygon", "exact"])
def test_a_scene_without_cubes_casts_no_shadow(shadows):
    f = rj.render(_scene(cubes=()), shadows=shadows)
    assert not set(f.stages) & SHADOW_STAGES
    assert not f.shadow.any()


def test_a_ground_seen_from_below_needs_no_shadow_fill():
    f = rj.render(_scene(camera=rj.Camera(eye=(200.0, 200.0, -200.0))))
    assert "fill_shadow" not in f.stages and not (f.ids == 0).any()


def test_a_scene_without_light_has_no_shading_stage():
    f = rj.render(_scene(light=None))
    assert f.stages == ("raster_ids",)
    assert np.isnan(f.intensity_range).all()


@pytest.mark.parametrize("samples", [1, 4])
def test_shadow_rays_need_no_shadow_polygons(monkeypatch, samples):
    """shadows="exact" casts a ray a pixel: the shadow polygons on the ground are not
    projected for it (the seed's method builds them; its fill reads only their outlines)."""
    projected = []
    real = geometry._shadows
    monkeypatch.setattr(geometry, "_shadows", lambda *a: projected.append(1) or real(*a))
    f = rj.render(_scene(), "exact", shadows="exact", samples=samples)
    assert "shadow_rays" in f.stages and f.shadow.any()
    assert projected == []
    f = rj.render(_scene(), "exact", shadows="polygon", samples=samples)
    assert "fill_shadow" in f.stages and len(projected) == (1 if samples == 1 else 2)
    g = geometry.build(_scene())
    assert type(g.shadows) is geometry.Outlines and len(g.shadows.r0) == 1
    assert g.shadow_mode == rj.kernels.SHADOW_POLYGONS
    g = geometry.build(_scene(), shadows="exact")
    assert len(g.shadows.r0) == 0 and g.shadow_mode == rj.kernels.SHADOW_RAYS


def test_one_sample_a_pixel_needs_no_resolve():
    assert "resolve" not in rj.render(_scene()).stages
    assert "resolve" in rj.render(_scene(), samples=4).stages


# ---------------------------------------------------------------------------
# faces: only front-facing polygons on the screen are rasterized


def _face_of(f, i: int, scene: rj.Scene):
    """(axis, sign) of polygon i's outward normal and the world plane value it lies on (f:
    the NumPy set-up's polygons, setup_reference, which carry their normals; test_setup
    holds the plan's polygons to them bit for bit)."""
    n = f.normal[i]
    axis = int(np.argmax(np.abs(n)))
    sign = 1 if n[axis] > 0 else -1
    k = int(f.poly_id[i])
    if k == 0:
        return axis, sign, 0.0
    c = scene.cubes[k - 1]
    return axis, sign, (c.far_corner if sign > 0 else c.corner)[axis]


def assert_only_visible_faces(scene: rj.Scene, shading: str = "bilinear") -> geometry.FramePlan:
    g = geometry.build(scene, shading)
    f, ref = g.polygons, reference(scene, shading)[0]
    np.testing.assert_array_equal(f.poly_id, ref.poly_id)
    eye = scene.camera.eye
    W, H = scene.screen.width, scene.screen.height
    seen = set()
    for i in range(g.n_polygons):
        axis, sign, level = _face_of(ref, i, scene)
        # front-facing: the eye on the outer side of the face's plane
        assert sign * (eye[axis] - level) > 0, f"polygon {i} (id {f.poly_id[i]}) faces away"
        # on the screen: its screen bounding box overlaps the frame
        vx, vy = f.vx[f.start[i]:f.start[i + 1]], f.vy[f.start[i]:f.start[i + 1]]
        assert vx.max() > 0 and vx.min() < W and vy.max() > 0 and vy.min() < H, f"polygon {i} is off screen"
        key = (int(f.poly_id[i]), axis, sign)
        assert key not in seen, "a face rasterized twice"
        seen.add(key)
    return g


def test_the_demo_rasterizes_three_cube_faces_and_the_ground():
    s = rj.demo_scene()
    g = assert_only_visible_faces(s)
    assert sorted(g.polygons.poly_id.tolist()) == [0, 1, 1, 1]
    # the faces seen from (200, 200, 200): top, +x, +y
    ref = reference(s)[0]
    faces = {_face_of(ref, i, s)[:2] for i in range(g.n_polygons) if g.polygons.poly_id[i] == 1}
    assert faces == {(2, 1), (0, 1), (1, 1)}


def test_cubes_off_screen_or_behind_the_camera_are_not_rasterized():
    s = _scene(screen=rj.Screen(160, 128, scale=1.5),
               cubes=(rj.Cube(corner=(0.0, 0.0, 10.0), size=100.0),
                      rj.Cube(corner=(5000.0, -5000.0, 0.0), size=10.0),     # far off to the side
                      rj.Cube(corner=(300.0, 300.0, 300.0), size=50.0)))     # behind the camera
    g = assert_only_visible_faces(s)
    assert set(g.polygons.poly_id.tolist()) == {0, 1}
    # and the frame is the one without those cubes
    ref = rj.render(_scene(screen=rj.Screen(160, 128, scale=1.5)))
    np.testing.assert_array_equal(rj.render(s).rgb, ref.rgb)


def test_a_ground_seen_from_below_is_not_rasterized():
    g = assert_only_visible_faces(_scene(camera=rj.Camera(eye=(100.0, -300.0, -50.0))))
    assert 0 not in g.polygons.poly_id.tolist()


def test_a_ground_clipped_off_the_screen_is_not_rasterized():
    """A camera a hair (1e-49) above the ground: the near-clipped ground's bounds meet the
    screen, but once clipped to the guard band it lies wholly above the frame."""
    e = 7.104499948083898e-50
    g = assert_only_visible_faces(_scene(camera=rj.Camera(eye=(e, e, e)), screen=rj.Screen(64, 48)),
                                  "flat")
    assert g.n_polygons == 0


coord = st.floats(-400, 400, allow_nan=False)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(eye=st.tuples(coord, coord, coord), n=st.integers(0, 4), data=st.data(),
       scale=st.one_of(st.none(), st.floats(0.05, 5.0)), shading=st.sampled_from(["flat", "bilinear", "exact"]))
def test_random_scenes_rasterize_only_front_facing_on_screen_faces(eye, n, data, scale, shading):
    cubes = tuple(rj.Cube(corner=data.draw(st.tuples(coord, coord, st.floats(-50, 200))),
                          size=data.draw(st.tuples(*[st.floats(1.0, 200.0)] * 3))) for _ in range(n))
    try:
        s = _scene(camera=rj.Camera(eye=eye), cubes=cubes, screen=rj.Screen(64, 48, scale=scale))
    except rj.SceneError:
        return  # the eye at the origin or inside a cube
    g = assert_only_visible_faces(s, shading)
    # every face known to be fully in front and wholly on the screen is there
    ref = reference(s, shading)[0]
    present = {(int(g.polygons.poly_id[i]),) + _face_of(ref, i, s)[:2] for i in range(g.n_polygons)}
    R = rotation(eye)
    for k, c in enumerate(cubes, start=1):
        lo, hi = np.asarray(c.corner), np.asarray(c.far_corner)
        # a face whose plane passes within rounding of the eye is edge-on: a line, no face
        edge_on = 1e-9 * float(np.abs(np.r_[eye, lo, hi]).max())
        for axis in range(3):
            for sign in (1, -1):
                level = hi[axis] if sign > 0 else lo[axis]
                if sign * (eye[axis] - level) <= edge_on:
                    continue
                others = [a for a in range(3) if a != axis]
                corners = []
                for u in (lo[others[0]], hi[others[0]]):
                    for v in (lo[others[1]], hi[others[1]]):
                        p = np.empty(3)
                        p[axis], p[others[0]], p[others[1]] = level, u, v
                        corners.append(p)
                pv = (np.array(corners) - np.asarray(eye)) @ R.T
                if (pv[:, 2] <= 1e-6 * math.hypot(*eye)).any():
                    continue
                u = 32 + g.scale * s.camera.focal * pv[:, 0] / pv[:, 2]
                v = 24 - g.scale * s.camera.focal * pv[:, 1] / pv[:, 2]
                if u.min() > 1 and u.max() < 63 and v.min() > 1 and v.max() < 47:
                    assert (k, axis, sign) in present, f"visible face {(k, axis, sign)} missing"
