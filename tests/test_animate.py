"""Orbits written to files (rasterjit render --animate): GIF, APNG and numbered PNGs, with
the orbits of flash, a progress bar and the rendering options; and the messages around them."""
import numpy as np
import pytest
from PIL import Image, ImageSequence

import rasterjit as rj
from rasterjit.animate import animation_kind, orbit_scenes, write_animation

from helpers import run_cli


@pytest.fixture(scope="module")
def demo_toml(tmp_path_factory):
    p = tmp_path_factory.mktemp("scene") / "demo.toml"
    rj.save_scene(rj.demo_scene(), p)
    return p


def _frames(path):
    return [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(Image.open(path))]


def test_orbits_turn_about_the_z_axis_and_start_at_the_scene():
    s = rj.demo_scene()
    lights = [sc.light.position for sc in orbit_scenes(s, "light", 4)]
    np.testing.assert_allclose(lights, [(-20, 110, 200), (-110, -20, 200), (20, -110, 200), (110, 20, 200)],
                               atol=1e-12)
    eyes = [sc.camera.eye for sc in orbit_scenes(s, "camera", 2)]
    np.testing.assert_allclose(eyes, [(200, 200, 200), (-200, -200, 200)], atol=1e-12)
    assert all(sc.cubes == s.cubes and sc.screen == s.screen for sc in orbit_scenes(s, "camera", 3))
    from rasterjit.hw import cli as hw_cli
    assert hw_cli.orbit_scenes is orbit_scenes          # flash shows the same orbits


def test_orbits_check_their_arguments_before_the_first_frame():
    no_light = rj.Scene(cubes=(rj.Cube(),))
    with pytest.raises(rj.SceneError, match=r"--animate light needs a scene with a \[light\]"):
        orbit_scenes(no_light, "light", 3)             # not only when the first frame is drawn
    with pytest.raises(rj.SceneError, match="light or the camera"):
        orbit_scenes(rj.demo_scene(), "cube", 3)
    with pytest.raises(rj.SceneError, match="frames >= 1"):
        orbit_scenes(rj.demo_scene(), "light", 0)


@pytest.mark.parametrize("name, kind", [("orbit.gif", "gif"), ("o.GIF", "gif"), ("orbit.png", "apng"),
                                        ("frame_%03d.png", "sequence"), ("f%d.png", "sequence")])
def test_the_output_name_chooses_the_format(name, kind):
    assert animation_kind(name) == kind


@pytest.mark.parametrize("name, message", [("orbit.jpg", "as .gif, .png (APNG) or numbered PNGs"),
                                           ("frame_%03d.gif", "in a .png name"),
                                           ("f_%d_%d.png", "one frame number"),
                                           ("f_%s.png", "must be %d or %0Nd")])
def test_a_name_that_is_no_animation_is_refused(name, message):
    with pytest.raises(rj.SceneError) as e:
        animation_kind(name)
    assert message in str(e.value)


def test_write_animation_writes_every_frame(tmp_path):
    rng = np.random.default_rng(3)
    frames = [rng.integers(0, 256, (5, 7, 3), dtype=np.uint8) for _ in range(3)]
    write_animation(iter(frames), tmp_path / "a.png", fps=10)
    got = _frames(tmp_path / "a.png")
    assert len(got) == 3 and all(np.array_equal(g, f) for g, f in zip(got, frames))
    assert Image.open(tmp_path / "a.png").info["duration"] == 100
    paths = write_animation(iter(frames), tmp_path / "s_%02d.png")
    assert [p.name for p in paths] == ["s_00.png", "s_01.png", "s_02.png"]
    assert all(np.array_equal(np.asarray(Image.open(p)), f) for p, f in zip(paths, frames))
    with pytest.raises(rj.SceneError, match="at least one frame"):
        write_animation(iter([]), tmp_path / "none.gif")


def test_render_animate_writes_an_apng_of_the_orbit_with_the_options(tmp_path, demo_toml):
    out = tmp_path / "orbit.png"
    r = run_cli("render", str(demo_toml), "--animate", "light", "--frames", "4", "-o", str(out),
                "--shading", "exact", "--size", "64x48", "--lines", "wu")
    assert r.returncode == 0, r.stderr
    assert "4/4" in r.stderr                              # the progress bar, on stderr
    assert f"wrote {out} (4 frames, light orbit, 64 x 48, exact shading)" in r.stdout
    scene = rj.demo_scene().with_size(64, 48)
    first = rj.render(scene, "exact", lines="wu")
    want = [rj.render(sc, "exact", lines="wu") for sc in orbit_scenes(_at_scale(scene, first.scale), "light", 4)]
    got = _frames(out)
    assert len(got) == 4 and all(np.array_equal(g, w.rgb) for g, w in zip(got, want))
    assert np.array_equal(got[0], first.rgb) and not np.array_equal(got[0], got[1])
    # the first frame's fitted scale holds: the camera stands still, so the cube does too
    assert all(np.array_equal(w.ids == 1, first.ids == 1) for w in want)
    assert {round(rj.render(sc).scale, 3) for sc in orbit_scenes(scene, "light", 4)} != {round(first.scale, 3)}


def _at_scale(scene, scale):
    import dataclasses
    return dataclasses.replace(scene, screen=dataclasses.replace(scene.screen, scale=scale))


def test_render_animate_writes_a_gif_and_a_numbered_sequence(tmp_path, demo_toml):
    fitted = rj.render(rj.demo_scene()).scale
    want = [rj.render(sc).rgb for sc in orbit_scenes(_at_scale(rj.demo_scene(), fitted), "camera", 3)]
    gif = tmp_path / "orbit.gif"
    r = run_cli("render", str(demo_toml), "--animate", "camera", "--frames", "3", "--fps", "20",
                "--no-progress", "-o", str(gif))
    assert r.returncode == 0, r.stderr
    assert r.stderr == ""                                 # --no-progress
    im = Image.open(gif)
    assert im.n_frames == 3 and im.size == (160, 128) and im.info["duration"] == 50
    for g, w in zip(_frames(gif), want):                  # 256 colours a frame
        assert np.abs(g.astype(int) - w).mean() < 2.0
    r = run_cli("demo", "--animate", "camera", "--frames", "3", "-o", str(tmp_path / "f_%03d.png"))
    assert r.returncode == 0, r.stderr
    for i, w in enumerate(want):
        assert np.array_equal(np.asarray(Image.open(tmp_path / f"f_{i:03d}.png")), w)


@pytest.mark.parametrize("args, message", [
    (["--animate", "light", "-o", "orbit.jpg"], "as .gif, .png (APNG) or numbered PNGs"),
    (["--frames", "3", "-o", "x.png"], "--frames needs --animate light|camera"),
    (["--animate", "light", "--frames", "0", "-o", "o.gif"], "argument --frames: must be > 0"),
    (["--animate", "light", "--fps", "inf", "-o", "o.gif"], "argument --fps: must be a finite number"),
    (["--animate", "sun", "-o", "o.gif"], "argument --animate: invalid choice"),
])
def test_bad_animation_arguments_exit_2_naming_them(tmp_path, demo_toml, args, message):
    r = run_cli("render", str(demo_toml), *args, cwd=tmp_path)
    assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr
    assert list(tmp_path.iterdir()) == [] and "%|" not in r.stderr


def test_animating_the_light_of_a_scene_without_one_fails_before_any_progress_bar(tmp_path):
    p = tmp_path / "dark.toml"
    rj.save_scene(rj.Scene(cubes=(rj.Cube(),)), p)
    for cmd in (["render", str(p), "-o", str(tmp_path / "o.gif")],
                ["flash", str(p), "--port", "socket://127.0.0.1:9"]):   # no board is asked
        r = run_cli(*cmd, "--animate", "light", "--frames", "5")
        assert r.returncode == 2, r.stderr
        assert "--animate light needs a scene with a [light]" in r.stderr
        assert "%|" not in r.stderr and "0/5" not in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize("size, message", [("0x10", "--size width must be between 1 and 16384, got 0"),
                                           ("10x99999", "--size height must be between 1 and 16384"),
                                           ("12by3", "--size must look like WIDTHxHEIGHT")])
def test_a_bad_size_names_the_option(tmp_path, demo_toml, size, message):
    for cmd in (["demo", "-o", "x.png"], ["render", str(demo_toml), "-o", "x.png"], ["info", str(demo_toml)]):
        r = run_cli(*cmd, "--size", size, cwd=tmp_path)
        assert r.returncode == 2 and message in r.stderr, (cmd, r.stderr)
    assert list(tmp_path.iterdir()) == []
