"""Start-up of `rasterjit render`: Numba's registries are loaded without importing
scipy.linalg (rasterjit/_startup.py), and nothing else changes (no timing asserted)."""
import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

import rasterjit
from rasterjit import _startup

ROOT = Path(__file__).resolve().parents[1]
HAVE_SCIPY = importlib.util.find_spec("scipy") is not None


def _run(code: str, tmp_path: Path) -> list[str]:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT)] + [p for p in [os.environ.get("PYTHONPATH")] if p]))
    p = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    return p.stdout.split()


def test_render_command_does_not_import_scipy_linalg_and_leaves_it_importable(tmp_path):
    code = """
import sys
from rasterjit.cli import main
assert main(["demo", "-o", "demo.png"]) == 0
print("scipy.linalg" in sys.modules)
import numba.np.arraymath as am
print(am._HAVE_BLAS)
try:
    import scipy.linalg
except ImportError:
    print("no-scipy")
else:
    import numpy as np
    from numba import njit
    f = njit(lambda a, b: np.dot(a, b))   # BLAS through scipy.linalg.cython_blas
    print(f(np.arange(3.0), np.arange(3.0)))
"""
    out = _run(code, tmp_path)
    assert out[-3:-1] == ["False", "False"], out   # scipy.linalg not imported, the probe found no BLAS
    assert out[-1] == ("5.0" if HAVE_SCIPY else "no-scipy")


def test_the_picture_is_the_one_render_gives_without_it(tmp_path):
    code = """
import sys
import rasterjit
rasterjit.render(rasterjit.demo_scene()).save("lib.png")
print("numba.np.arraymath" in sys.modules)
"""
    assert _run(code, tmp_path)[-1] == "True"
    _run("from rasterjit.cli import main; main(['demo', '-o', 'cli.png'])", tmp_path)
    assert (tmp_path / "cli.png").read_bytes() == (tmp_path / "lib.png").read_bytes()


def test_nothing_is_done_once_numba_has_loaded_its_registries():
    rasterjit.render(rasterjit.demo_scene().with_size(32, 24))   # this process has loaded kernels
    before = sys.modules.get("scipy.linalg")
    assert _startup.load_numba_registries_without_scipy_linalg() is False
    assert sys.modules.get("scipy.linalg") is before


@pytest.mark.skipif(not HAVE_SCIPY, reason="SciPy not installed: there is no import to skip")
def test_a_process_that_imported_scipy_linalg_keeps_it(tmp_path):
    code = """
import sys
import scipy.linalg
from rasterjit import _startup
print(_startup.load_numba_registries_without_scipy_linalg(), sys.modules["scipy.linalg"] is scipy.linalg)
"""
    assert _run(code, tmp_path)[-2:] == ["False", "True"]


def test_commands_have_numba_write_plain_messages_unless_the_user_chose(tmp_path, monkeypatch):
    """The command line sets NUMBA_DISABLE_ERROR_MESSAGE_HIGHLIGHTING before Numba is
    imported (so Numba colours no rejected candidate while compiling), not when the user
    set it, and a library import of rasterjit leaves Numba's colours alone."""
    code = """
import os, sys
from rasterjit.cli import main
assert main(["demo", "-o", "demo.png"]) == 0
print(repr(os.environ.get("NUMBA_DISABLE_ERROR_MESSAGE_HIGHLIGHTING")))
"""
    monkeypatch.delenv("NUMBA_DISABLE_ERROR_MESSAGE_HIGHLIGHTING", raising=False)
    assert _run(code, tmp_path)[-1] == "'1'"
    assert _run("import os, rasterjit; rasterjit.render(rasterjit.demo_scene());"
                "print(repr(os.environ.get('NUMBA_DISABLE_ERROR_MESSAGE_HIGHLIGHTING')))",
                tmp_path)[-1] == "None"
    monkeypatch.setenv("NUMBA_DISABLE_ERROR_MESSAGE_HIGHLIGHTING", "")   # the user's: colours
    assert _run(code, tmp_path)[-1] == "''"


def test_commands_import_with_the_collector_paused_and_leave_it_running(tmp_path):
    """The collector is paused while a rendering command imports Numba and the renderer
    (_startup.pause_collection), and runs again after every command: one that rendered,
    one that failed, a --help; a caller's paused collector stays paused."""
    code = """
import gc, sys
seen = {}
def hook(event, args):
    if event == "import" and args[0] in ("numba", "rasterjit.render") and args[0] not in seen:
        seen[args[0]] = gc.isenabled()
sys.addaudithook(hook)
from rasterjit.cli import main
assert main(["demo", "-o", "demo.png"]) == 0
states = [seen["numba"], seen["rasterjit.render"], gc.isenabled()]
assert main(["render", "missing.toml", "-o", "x.png"]) != 0
states.append(gc.isenabled())
try:
    main(["--help"])
except SystemExit:
    pass
states.append(gc.isenabled())
gc.disable()
assert main(["demo", "-o", "demo2.png"]) == 0
print(*states, gc.isenabled())
"""
    assert _run(code, tmp_path)[-6:] == ["False", "False", "True", "True", "True", "False"]
    assert (tmp_path / "demo2.png").read_bytes() == (tmp_path / "demo.png").read_bytes()
