"""Scene validation: every bad value gets a clear error naming the field and the value."""
import math

import numpy as np
import pytest

import rasterjit as rj
from rasterjit.scene import parse_size, scene_from_dict

from helpers import run_cli

GOOD = {
    "camera": {"eye": [200, 200, 200], "focal": 100},
    "screen": {"width": 160, "height": 128, "scale": 1.0, "floor": 20},
    "light": {"position": [-20, 110, 200]},
    "ground": {"size": 600, "center": [0, 0], "reflectivity": [0.6, 0.6, 0.6]},
    "cube": [{"corner": [0, 0, 10], "size": 100, "reflectivity": [0.8, 0.0, 0.0]}],
    "axes": {"length": 50},
    "rays": {},
}


def _with(path: str, value):
    import copy
    d = copy.deepcopy(GOOD)
    keys = path.split(".")
    node = d
    for k in keys[:-1]:
        node = node[int(k)] if k.isdigit() else node[k]
    last = keys[-1]
    if value is KeyError:
        del node[last]
    else:
        node[int(last) if last.isdigit() else last] = value
    return d


def test_good_scene_loads_every_part():
    s = scene_from_dict(GOOD)
    assert s.camera.eye == (200.0, 200.0, 200.0) and s.camera.focal == 100.0
    assert (s.screen.width, s.screen.height, s.screen.scale, s.screen.floor) == (160, 128, 1.0, 20.0)
    assert s.light.position == (-20.0, 110.0, 200.0)
    assert s.cubes[0].size == (100.0, 100.0, 100.0) and s.cubes[0].far_corner == (100.0, 100.0, 110.0)
    assert s.axes.length == 50.0 and s.rays is not None and s.ground.size == 600.0
    assert scene_from_dict(s.to_dict()) == s


def test_toml_file_round_trip(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('[camera]\neye = [1, 2, 3]\n[[cube]]\ncorner = [5, 5, 0]\nsize = [1, 2, 3]\n'
                 '[[cube]]\ncorner = [-500, -500, 0]\n')
    s = rj.load_scene(p)
    assert s.camera.eye == (1.0, 2.0, 3.0) and s.camera.focal == 100.0
    assert [c.size for c in s.cubes] == [(1.0, 2.0, 3.0), (100.0, 100.0, 100.0)]
    assert s.light is None and s.ground is None and s.axes is None and s.rays is None


@pytest.mark.parametrize("path,value,message", [
    ("cube.0.size", -5, "cube[1].size must be > 0, got -5"),
    ("cube.0.size", [1, 0, 1], "cube[1].size[1] must be > 0, got 0"),
    ("cube.0.size", "big", "cube[1].size must be a list of 3 numbers"),
    ("cube.0.corner", [0, 0, math.nan], "cube[1].corner[2] must be finite, got nan"),
    ("cube.0.corner", [0, 0], "cube[1].corner must be a list of 3 numbers, got 2 values"),
    ("cube.0.reflectivity", [-0.1, 0, 0], "cube[1].reflectivity[0] must be in [0, 1], got -0.1"),
    ("cube.0.reflectivity", [0, 1.5, 0], "cube[1].reflectivity[1] must be in [0, 1], got 1.5"),
    ("camera.eye", [0, 0, 0], "camera.eye must not be the world origin"),
    ("camera.eye", [math.inf, 0, 0], "camera.eye[0] must be finite, got inf"),
    ("camera.eye", [1e308, 1e308, 1e308], "camera.eye[0] must be within +-1e+100, got 1e+308"),
    ("cube.0.size", 1e101, "cube[1].size must be within +-1e+100"),
    ("camera.eye", [True, 0, 1], "camera.eye[0] must be a number, got True"),
    ("camera.eye", [50, 50, 50], "camera.eye [50.0, 50.0, 50.0] is inside cube[1]"),
    ("camera.focal", 0, "camera.focal must be > 0, got 0"),
    ("camera.focal", "100", "camera.focal must be a number, got '100'"),
    ("camera.zoom", 2, "unknown key 'zoom' in [camera]"),
    ("screen.width", 0, "screen.width must be between 1 and 16384, got 0"),
    ("screen.width", 10.5, "screen.width must be a whole number, got 10.5"),
    ("screen.scale", -1, "screen.scale must be > 0, got -1"),
    ("screen.floor", 255, "screen.floor must be in [0, 255), got 255"),
    ("light.position", [1, 2], "light.position must be a list of 3 numbers, got 2 values"),
    ("light.position", [math.nan, 0, 1], "light.position[0] must be finite, got nan"),
    ("ground.size", -600, "ground.size must be > 0, got -600"),
    ("ground.reflectivity", [0.6, 0.6, -0.6], "ground.reflectivity[2] must be in [0, 1], got -0.6"),
    ("axes.length", 0, "axes.length must be > 0, got 0"),
    ("rays.color", "green", "unknown key 'color' in [rays]"),
    ("lights", {}, "unknown table [lights]"),
    ("camera", [1, 2], "[camera] must be a table"),
])
def test_bad_values_name_field_and_value(path, value, message):
    with pytest.raises(rj.SceneError) as e:
        scene_from_dict(_with(path, value))
    assert message in str(e.value)


def test_a_scene_smaller_than_1e_100_is_rejected():
    with pytest.raises(rj.SceneError, match="the scene is too small: its largest coordinate is 1e-101"):
        scene_from_dict({"camera": {"eye": [1e-101, 0, 1e-120]}})
    # tiny coordinates inside a scene of ordinary size are fine
    s = scene_from_dict({"camera": {"eye": [1e-300, 200, 200]}, "light": {"position": [0, 0, 1e-300]}})
    assert s.light.position[2] == 1e-300


def test_second_cube_is_named_by_its_number():
    d = _with("cube", [{"corner": [0, 0, 10]}, {"corner": [300, 0, 0], "size": -5}])
    with pytest.raises(rj.SceneError, match=r"cube\[2\]\.size must be > 0, got -5"):
        scene_from_dict(d)


def test_dataclass_api_validates_too():
    with pytest.raises(rj.SceneError, match="size must be > 0, got -5"):
        rj.Cube(size=-5)
    with pytest.raises(rj.SceneError, match="inside cube"):
        rj.Scene(camera=rj.Camera(eye=(1, 1, 1)), cubes=(rj.Cube(corner=(0, 0, 0), size=2),))
    with pytest.raises(rj.SceneError, match="camera must be a Camera"):
        rj.Scene(camera=(1, 2, 3))
    with pytest.raises(rj.SceneError, match="shading must be one of"):
        rj.render(rj.demo_scene(), shading="phong")


def test_camera_on_a_cube_face_is_rejected_as_on_it():
    for eye, face in (((50, 50, 110), "z = 110"), ((100, 30, 20), "x = 100"), ((0, 0, 10), "x = 0")):
        with pytest.raises(rj.SceneError) as e:
            rj.Scene(camera=rj.Camera(eye=eye), cubes=(rj.Cube(),))
        assert f"is on the face {face} of cube[1]" in str(e.value) and "inside" not in str(e.value)
    with pytest.raises(rj.SceneError, match=r"is inside cube\[1\]"):
        rj.Scene(camera=rj.Camera(eye=(50, 50, 50)), cubes=(rj.Cube(),))


# Hypothesis found these: an eye a vanishing fraction of the scene's size from the origin
# made NumPy warn (invalid multiply, divide by zero) inside render().
@pytest.mark.parametrize("z", [4.43e-294, 5e-324])
def test_an_eye_a_vanishing_distance_from_the_origin_is_rejected(z):
    cubes = tuple(rj.Cube(corner=c, size=1.0) for c in ((1, 1, 0), (-2, -2, 0), (3, -1, 1)))
    with pytest.raises(rj.SceneError) as e:
        rj.Scene(camera=rj.Camera(eye=(0, 0, z), focal=4), screen=rj.Screen(1, 1), cubes=cubes)
    msg = str(e.value)
    assert msg.startswith(f"camera.eye [0.0, 0.0, {z!r}] is {z!r} from the world origin")
    assert "closer than 1e-150 of the scene's size (4.0)" in msg


@pytest.mark.filterwarnings("error::RuntimeWarning")
@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_an_eye_just_beyond_the_limit_renders_without_a_warning(precision):
    cubes = tuple(rj.Cube(corner=c, size=1.0) for c in ((1, 1, 0), (-2, -2, 0), (3, -1, 1)))
    for z in (4.0 * 1.01e-150, 4e-100, 4e-30):
        for w, h in ((1, 1), (7, 5)):
            s = rj.Scene(camera=rj.Camera(eye=(0, 0, z), focal=4), screen=rj.Screen(w, h), cubes=cubes,
                         light=rj.Light((1, 2, 3)), axes=rj.Axes(1.0), rays=rj.Rays())
            try:
                f = rj.render(s, "exact", precision=precision)
            except rj.SceneError as e:   # float32's documented limit on the field of view
                assert precision == "float32" and "use precision='float64'" in str(e)
                continue
            assert f.ids.min() >= -1 and np.isfinite(f.depth[f.ids >= 0]).all()


def test_parse_size():
    assert parse_size("640x480") == (640, 480)
    for bad in ("640", "x480", "0x10", "-3x4", "axb"):
        with pytest.raises(rj.SceneError):
            parse_size(bad)


def test_missing_and_invalid_files(tmp_path):
    with pytest.raises(rj.SceneError, match="not found"):
        rj.load_scene(tmp_path / "missing.toml")
    p = tmp_path / "bad.toml"
    p.write_text("[camera\neye = 1")
    with pytest.raises(rj.SceneError, match="not valid TOML"):
        rj.load_scene(p)


@pytest.mark.parametrize("text,message", [
    ("[[cube]]\nsize = -5\n", "cube[1].size must be > 0, got -5"),
    ("[camera]\neye = [0, 0, 0]\n", "camera.eye must not be the world origin"),
    ("[camera]\neye = [nan, 1, 1]\n", "camera.eye[0] must be finite"),
    ("[screen]\nwidth = 'wide'\n", "screen.width must be a whole number"),
])
def test_cli_reports_bad_scene_on_stderr_with_exit_2(tmp_path, text, message):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    for args in (["render", str(p), "-o", str(tmp_path / "x.png")], ["info", str(p), "--json"]):
        r = run_cli(*args)
        assert r.returncode == 2
        assert message in r.stderr and "Traceback" not in r.stderr
        assert r.stdout == ""
    assert not (tmp_path / "x.png").exists()


def test_cli_usage_errors_exit_2(tmp_path):
    r = run_cli("render")
    assert r.returncode == 2 and "usage" in r.stderr
    r = run_cli("demo", "--size", "12by3", "-o", str(tmp_path / "d.png"))
    assert r.returncode == 2 and "size must look like" in r.stderr
    r = run_cli("--help")
    assert r.returncode == 0 and "demo" in r.stdout and "render" in r.stdout
