"""Shared helpers of the core tests (imported as a module; tests/hw has a conftest of its own)."""
import dataclasses
import importlib
import subprocess
import sys

import math

import numpy as np

import rasterjit as rj


def rotation(eye) -> np.ndarray:
    """The 3 x 3 block of T (CONVENTIONS), theta = 0 on the z axis, written independently of
    rasterjit.pipeline for the tests."""
    xe, ye, ze = eye
    rho, h = math.hypot(xe, ye, ze), math.hypot(xe, ye)
    st_, ct = (ye / h, xe / h) if h > 0 else (0.0, 1.0)
    sp, cp = h / rho, ze / rho
    return np.array([[-st_, ct, 0.0], [-cp * ct, -cp * st_, sp], [-sp * ct, -sp * st_, -cp]])


def with_scale(scene: rj.Scene, scale: float) -> rj.Scene:
    """The scene with an explicit screen scale (pixels per projection-plane unit)."""
    return dataclasses.replace(scene, screen=dataclasses.replace(scene.screen, scale=scale))


#: The bounds-checked rerun of the kernel tests (checked_run) compiles uncached, at nice 19,
#: beside the rest of the suite: a process it starts can wait minutes for a core (the CLI's
#: first frame once took more than 300 s there on a slow hour of the VM), so its hang guards
#: are this many times longer; the rerun keeps its own guard (checked_run.TIMEOUT), and the
#: suite's own run of the same tests keeps the short one.
CHECKED_SLACK = 8


def hang_guard(seconds: float) -> float:
    """A subprocess's timeout: `seconds`, or CHECKED_SLACK times it in the checked build."""
    from rasterjit.kernels._config import BOUNDSCHECK
    return seconds * CHECKED_SLACK if BOUNDSCHECK else seconds


def run_cli(*args: str, timeout: float = 300, cwd=None) -> subprocess.CompletedProcess:
    """Run the real console entry point in a fresh interpreter (in `cwd`, default this
    one's), with `timeout` as its hang guard (hang_guard)."""
    return subprocess.run([sys.executable, "-m", "rasterjit", *args], capture_output=True,
                          text=True, timeout=hang_guard(timeout), cwd=cwd)


def no_runs(H: int, index_type) -> "rj.kernels.Runs":
    """A kernels.Runs with no row's runs kept (render's own: to_levels then finds them)."""
    return importlib.import_module("rasterjit.render")._no_runs(H, index_type)


def python_callable(helper):
    """A kernel helper's own code (kernels._config.helper: built without a Python wrapper,
    so only compiled code may call it) compiled again with one, for a test to call; the same
    source and flags, so the same numbers."""
    import numba
    opts = {k: v for k, v in helper.targetoptions.items()
            if k not in ("nopython", "no_cpython_wrapper", "no_cfunc_wrapper")}
    return numba.njit(**opts)(helper.py_func)
