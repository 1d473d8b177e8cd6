"""The demo picture shows every element; Frame's outputs (PNG, RGB565) and post-processing."""
import dataclasses
import tomllib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import rasterjit as rj
from rasterjit.color import rgb888_to_rgb565
from rasterjit.kernels import to_levels

from helpers import no_runs, run_cli

ROOT = Path(__file__).resolve().parents[1]


def _count(rgb, color):
    return int((rgb == np.array(color, dtype=np.uint8)).all(axis=2).sum())


@pytest.fixture(scope="module")
def demo_png(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo") / "demo.png"
    r = run_cli("demo", "-o", str(out))
    assert r.returncode == 0, r.stderr
    assert out.exists() and "wrote" in r.stdout
    return np.asarray(Image.open(out).convert("RGB"))


def test_readme_scene_example_is_the_demo_scene():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text[text.index("### Scene files"):]
    block = section[section.index("```toml\n") + 8:]
    block = block[:block.index("```")]
    assert rj.scene_from_dict(tomllib.loads(block)) == rj.demo_scene()


def test_demo_scene_out_writes_the_demo_scene_to_edit(tmp_path, demo_png):
    toml = tmp_path / "demo.toml"
    r = run_cli("demo", "--scene-out", str(toml), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert f"wrote {toml}" in r.stdout and list(tmp_path.iterdir()) == [toml]   # no PNG unasked
    assert toml.read_text(encoding="utf-8") == rj.demo_scene().to_toml()
    assert "eye = [200, 200, 200]" in toml.read_text(encoding="utf-8")
    assert rj.load_scene(toml) == rj.demo_scene()
    out = tmp_path / "out.png"
    r = run_cli("render", str(toml), "-o", str(out))
    assert r.returncode == 0, r.stderr
    np.testing.assert_array_equal(np.asarray(Image.open(out).convert("RGB")), demo_png)
    # both: the scene and the picture, of the size asked for
    r = run_cli("demo", "--scene-out", str(toml), "-o", str(out), "--size", "64x48")
    assert r.returncode == 0, r.stderr
    assert rj.load_scene(toml) == rj.demo_scene().with_size(64, 48)
    assert np.asarray(Image.open(out)).shape == (48, 64, 3)
    r = run_cli("demo", "--scene-out", str(tmp_path / "no" / "dir.toml"))
    assert r.returncode == 1 and "cannot write" in r.stderr and "Traceback" not in r.stderr


def test_scenes_write_toml_that_reads_back_equal(tmp_path):
    s = rj.Scene(camera=rj.Camera(eye=(1e-30, 2.5, 1e90), focal=0.125), screen=rj.Screen(7, 5, scale=3.0),
                 cubes=(rj.Cube(corner=(-1.5e-7, 3, 4), size=(1, 2, 3e17)), rj.Cube(corner=(9, 9, 9))),
                 light=rj.Light((1 / 3, 2, 3)), ground=rj.Ground(size=2.0 ** 60), rays=rj.Rays())
    assert rj.scene_from_dict(tomllib.loads(s.to_toml())) == s
    rj.save_scene(s, tmp_path / "s.toml")
    assert rj.load_scene(tmp_path / "s.toml") == s


def test_demo_png_is_the_lcd_size(demo_png):
    assert demo_png.shape == (128, 160, 3)


def test_demo_shows_axes_rays_and_light(demo_png):
    assert _count(demo_png, (255, 0, 0)) >= 3      # x axis, red
    assert _count(demo_png, (0, 0, 255)) >= 3      # z axis, blue
    assert _count(demo_png, (0, 255, 0)) >= 150    # y axis and the eight ray segments, green
    assert _count(demo_png, (255, 255, 0)) >= 5    # the light marker


def test_demo_shows_a_shaded_red_cube_and_a_shadow():
    scene = dataclasses.replace(rj.demo_scene(), axes=None, rays=None)
    for shading in ("bilinear", "exact"):
        f = rj.render(scene, shading)
        cube = f.ids == 1
        top = cube & (f.intensity[:, :, 0] > 0)
        assert top.sum() > 100
        red = f.rgb[top]
        assert red[:, 0].max() > 200 and (red[:, 1] == red[:, 2]).all()
        assert (red[:, 0] > red[:, 1]).all()
        ground, shadow = f.ids == 0, f.shadow
        lit_ground = ground & ~shadow
        assert shadow.sum() > 100 and lit_ground.sum() > 1000
        # shadow (and unlit) pixels are darker than every lit pixel of the same surface
        assert f.rgb[shadow].max() < f.rgb[lit_ground].min()
        assert (f.intensity[shadow] == 0).all() and (f.intensity[lit_ground] > 0).all()
        marker = (f.rgb == [255, 255, 0]).all(axis=2)
        assert marker.sum() >= 5 and (f.rgb[(f.ids == -1) & ~marker] == 0).all()


def test_demo_uses_the_seed_post_processing():
    clean = dataclasses.replace(rj.demo_scene(), axes=None, rays=None, light=None)
    clean = dataclasses.replace(clean, light=rj.demo_scene().light)  # keep the light, no lines
    f = rj.render(clean)
    assert "draw_lines" in f.stages  # the light marker is still drawn
    lo, hi = f.intensity_range
    surface = (f.ids >= 0) & ~(f.rgb == [255, 255, 0]).all(axis=2)
    assert lo == 0.0 and hi == pytest.approx(np.nanmax(f.intensity))
    L = 20 + 235 * (f.intensity[surface] - lo) / (hi - lo)
    np.testing.assert_array_equal(f.rgb[surface], np.floor(L + 0.5).astype(np.uint8))


def test_frame_fields(demo):
    f = rj.render(demo)
    H, W = 128, 160
    assert f.rgb.shape == (H, W, 3) and f.rgb.dtype == np.uint8
    assert f.intensity.shape == (H, W, 3) and f.intensity.dtype == np.float64
    assert f.ids.shape == (H, W) and set(np.unique(f.ids)) == {-1, 0, 1}
    assert f.depth.shape == (H, W)
    bg = f.ids == -1
    assert np.isnan(f.intensity[bg]).all() and np.isinf(f.depth[bg]).all()
    assert np.isfinite(f.intensity[~bg]).all() and (f.depth[~bg] > 0).all()


def test_save_png_and_repr(tmp_path, demo):
    f = rj.render(demo)
    p = tmp_path / "f.png"
    f.save(p)
    np.testing.assert_array_equal(np.asarray(Image.open(p)), f.rgb)
    assert f._repr_png_()[:8] == b"\x89PNG\r\n\x1a\n"


def test_rgb565_packs_5_6_5_bits():
    rgb = np.array([[[255, 255, 255], [255, 0, 0], [0, 255, 0], [0, 0, 255], [8, 4, 8], [7, 3, 7]]],
                   dtype=np.uint8)
    np.testing.assert_array_equal(rgb888_to_rgb565(rgb),
                                  [[0xFFFF, 0xF800, 0x07E0, 0x001F, 0x0821, 0x0000]])
    f = rj.render(rj.demo_scene())
    v = f.rgb565()
    assert v.dtype == np.uint16 and v.shape == (128, 160)
    np.testing.assert_array_equal(v >> 11, f.rgb[:, :, 0] >> 3)


def _uniform_levels(value: float, ft) -> np.ndarray:
    """to_levels of a 4 x 5 frame covered by one polygon (K = 1) of diffuse factor `value`
    whose range is that single value."""
    face = np.zeros((4, 5), dtype=np.int32)
    rgb = np.zeros((4, 5, 3), dtype=np.uint8)
    to_levels(face, np.full((4, 5), value, ft), no_runs(4, face.dtype), np.array([0]), np.ones((1, 3), ft),
              value, value, 20.0, rgb, 2)
    return rgb


def test_uniform_frame_does_not_divide_by_zero():
    assert (_uniform_levels(3e-5, np.float64) == 255).all()
    assert (_uniform_levels(0.0, np.float32) == 20).all()


def test_ground_lit_from_below_is_dark_at_the_floor():
    s = rj.Scene(camera=rj.Camera(eye=(200, 200, 200)), screen=rj.Screen(64, 48, scale=1.0),
                 light=rj.Light((1000, -1000, -50)), ground=rj.Ground(size=100))
    f = rj.render(s)
    g = f.ids == 0
    assert g.sum() > 100 and (f.intensity[g] == 0).all() and (f.rgb[g] == 20).all()
    assert "fill_shadow" not in f.stages


def test_scene_without_light_is_drawn_unshaded_in_its_colours():
    s = dataclasses.replace(rj.demo_scene(), light=None, rays=None, axes=None)
    f = rj.render(s)
    assert (f.rgb[f.ids == 1] == [204, 0, 0]).all()
    assert (f.rgb[f.ids == 0] == [153, 153, 153]).all()
    assert (f.intensity[f.ids >= 0] == 0).all()
    assert f.stages == ("raster_ids",)


def test_render_cli_with_size_and_shading(tmp_path, demo):
    scene = tmp_path / "s.toml"
    rj.save_scene(demo, scene)
    out = tmp_path / "o.png"
    r = run_cli("render", str(scene), "-o", str(out), "--shading", "exact", "--size", "64x48")
    assert r.returncode == 0, r.stderr
    assert np.asarray(Image.open(out)).shape == (48, 64, 3)
    r = run_cli("render", str(scene), "-o", str(tmp_path / "no" / "dir.png"))
    assert r.returncode == 1 and "cannot write" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize("K", [(0.6, 0.6, 0.6), (0.8, 0.0, 0.0), (0.0, 0.7, 0.0), (0.0, 0.0, 0.9),
                               (0.0, 0.7, 0.1), (0.0, 0.0, 0.0), (1.0, 1.0, 1.0)])
@pytest.mark.parametrize("ft", [np.float32, np.float64])
def test_levels_follow_the_seed_formula_for_every_reflectivity(K, ft):
    """to_levels' grey and single-primary fast paths give the levels of the seed's formula
    L = floor + (255 - floor)(K_c shade - I_min)/(I_max - I_min), rounded half up."""
    rng = np.random.default_rng(7)
    H, W = 6, 37
    face = np.where(rng.random((H, W)) < 0.2, -1, 0).astype(np.int16)
    shade = rng.random((H, W)).astype(ft) * ft(3e-5)
    shade[rng.random((H, W)) < 0.1] = 0.0
    Kf = np.array([K, (0.3, 0.2, 0.1)], ft)
    lo, hi = 0.0, 3.1e-5
    rgb = np.full((H, W, 3), 7, np.uint8)
    to_levels(face, shade, no_runs(H, face.dtype), np.array([0]), Kf, lo, hi, 20.0, rgb, 4)
    gain = (ft(255.0) - ft(20.0)) / (ft(hi) - ft(lo))
    expect = np.floor(ft(20.0) + gain * (Kf[0][None, None, :] * shade[..., None] - ft(lo)) + ft(0.5))
    expect = np.clip(expect, 0, 255).astype(np.uint8)
    expect[face < 0] = 0
    np.testing.assert_array_equal(rgb, expect)


def test_render_threads_are_checked_and_numba_s_count_is_restored(monkeypatch):
    import numba

    from rasterjit import geometry

    s = rj.demo_scene()
    top = numba.config.NUMBA_NUM_THREADS
    for bad in (0, top + 1, -1, True, 1.5, "2"):
        with pytest.raises(rj.SceneError, match="threads must be a whole number"):
            rj.render(s, threads=bad)
    before = numba.get_num_threads()
    pictures = [rj.render(s, threads=k).rgb for k in sorted({1, top})]
    pictures.append(rj.render(s).rgb)
    assert numba.get_num_threads() == before
    for rgb in pictures[1:]:
        np.testing.assert_array_equal(rgb, pictures[0])
    if top > 1:   # a count other than Numba's is set for the frame only, also when it fails
        numba.set_num_threads(1)
        try:
            rj.render(s, threads=top)
            assert numba.get_num_threads() == 1
            def fails(*args, **kwargs):
                raise MemoryError("no room")
            monkeypatch.setattr(geometry, "build", fails)
            with pytest.raises(MemoryError):
                rj.render(s, threads=top)
            assert numba.get_num_threads() == 1
        finally:
            numba.set_num_threads(before)
