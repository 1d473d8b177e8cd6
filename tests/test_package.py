"""The package as a user meets it: what importing loads, Frames that pickle and print on one
line, and the test run's own Hypothesis settings."""
import gc
import os
import pickle
import subprocess
import sys
import weakref

import numpy as np
import pytest
from hypothesis import settings

import rasterjit as rj


def _modules_after(code: str) -> set[str]:
    """The modules a fresh interpreter has loaded after running `code`."""
    r = subprocess.run([sys.executable, "-c", code + "\nimport sys; print(' '.join(sys.modules))"],
                       capture_output=True, text=True, timeout=120, env=os.environ)
    assert r.returncode == 0, r.stderr
    return set(r.stdout.splitlines()[-1].split())


@pytest.mark.parametrize("code", [
    "import rasterjit",
    "import rasterjit.scene as s; s.demo_scene().to_toml(); s.Scene(cubes=(s.Cube(),))",
    "import rasterjit; rasterjit.load_scene; rasterjit.SceneError; rasterjit.Frame",
    # the command line's parser, with the link's subcommands, and a command that renders nothing
    "from rasterjit.cli import build_parser; build_parser().parse_args(['flash', 'demo', '--port', 'x'])",
    "import tempfile, pathlib; from rasterjit.cli import main; "
    "main(['demo', '--scene-out', str(pathlib.Path(tempfile.mkdtemp()) / 'demo.toml')])",
])
def test_what_needs_no_kernel_loads_no_numba(code):
    loaded = _modules_after(code)
    assert "rasterjit" in loaded and "numba" not in loaded


def test_render_loads_the_kernels_and_stays_the_function():
    loaded = _modules_after("import rasterjit.render, rasterjit\nassert callable(rasterjit.render)")
    assert "numba" in loaded
    import rasterjit.render as module_or_function
    assert rj.render is module_or_function and callable(rj.render)
    assert sys.modules["rasterjit.render"].render is rj.render
    with pytest.raises(AttributeError, match="no attribute 'rendr'"):
        rj.rendr
    assert {"render", "Scene", "Frame", "save_scene"} <= set(dir(rj)) and set(rj.__all__) <= set(dir(rj))


@pytest.fixture(scope="module")
def frames():
    s = rj.demo_scene()
    return {opts: rj.render(s, opts[0], samples=opts[1]) for opts in (("exact", 1), ("bilinear", 4))}


@pytest.mark.parametrize("read_first", [False, True], ids=["arrays not made yet", "arrays made"])
def test_a_frame_pickles(frames, read_first):
    for f in frames.values():
        fresh = rj.render(rj.demo_scene(), f.shading, samples=f.options["samples"])
        if read_first:
            fresh.ids, fresh.intensity
        g = pickle.loads(pickle.dumps(fresh))
        assert repr(g) == repr(f) and g.stages == f.stages and g.intensity_range == f.intensity_range
        for name in ("rgb", "shadow", "ids", "intensity", "depth"):
            np.testing.assert_array_equal(getattr(g, name), getattr(f, name))


def test_a_frame_lets_go_of_its_pass_buffers_once_its_arrays_are_made():
    f = rj.render(rj.demo_scene().with_size(640, 480), "exact")
    render_pass = weakref.ref(f.arrays.ids.__self__)
    f.ids
    gc.collect()
    assert render_pass() is not None           # intensity and depth still to be made from it
    f.depth
    gc.collect()
    assert f.arrays is None and render_pass() is None


def test_a_frame_prints_on_one_line(frames):
    f = frames[("bilinear", 4)]
    text = repr(f)
    assert text == ("Frame(160 x 128, shading='bilinear', precision='float64', samples=4, "
                    "lines='bresenham', shadows='polygon')")
    assert str(f) == text


def test_the_default_hypothesis_profile_is_deterministic():
    # the README's test command: the same examples on every run and every clone
    if settings.get_current_profile_name() == "default":
        assert settings.default.derandomize and settings.default.database is None
    else:
        assert settings.get_current_profile_name() == "search" and not settings.default.derandomize
