"""The kernel tests once more with NUMBA_BOUNDSCHECK=1: any out-of-bounds index the host
layer let through raises IndexError there (production kernels have no bounds checks)."""
import os
import subprocess
import sys
from pathlib import Path

import rasterjit.kernels._config as kconfig

HERE = Path(__file__).parent
CHECKED = ["test_raster.py", "test_lines.py", "test_demo_and_frame.py", "test_exact_vs_reference.py",
           "test_extremes.py",
           # the compiled set-up, the shadow rays' grid and the row scheme of every kernel
           "test_setup.py", "test_workspace.py", "test_shadowgrid.py", "test_rows.py",
           # the link's Numba code: dirty rectangles and packet planning, qoi565 coding, the
           # device and the ST7735 model
           "hw/test_hw_planning.py", "hw/test_hw_device.py", "hw/test_hw_st7735.py"]


def test_kernel_tests_pass_with_bounds_checks(tmp_path):
    env = dict(os.environ, NUMBA_BOUNDSCHECK="1", NUMBA_CACHE_DIR=str(tmp_path / "numba-cache"))
    files = [str(HERE / f) for f in CHECKED if (HERE / f).exists()]
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", *files],
                       cwd=HERE.parent, env=env, capture_output=True, text=True, timeout=1800)   # a hang guard: ~5 min alone, 12 under load
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]
    assert " passed" in r.stdout


def test_checked_build_is_serial_and_uncached():
    code = "import rasterjit.kernels._config as c; print(c.BOUNDSCHECK, c.PARALLEL, c.CACHE)"
    r = subprocess.run([sys.executable, "-c", code], env=dict(os.environ, NUMBA_BOUNDSCHECK="1"),
                       capture_output=True, text=True, timeout=120)
    assert r.stdout.split() == ["True", "False", "False"]
    assert (kconfig.PARALLEL, kconfig.CACHE) == (not kconfig.BOUNDSCHECK,) * 2


def test_an_out_of_bounds_write_is_caught_in_the_checked_build():
    # proves the checked run can fail: the same serial prange pattern the kernels use
    code = """
import numpy as np
from numba import njit, prange
from rasterjit.kernels._config import PARALLEL
@njit(parallel=PARALLEL)
def k(a):
    for i in prange(a.shape[0]):
        a[i + 1] = 1.0
try:
    k(np.zeros(4)); print("unchecked")
except IndexError:
    print("caught")
"""
    r = subprocess.run([sys.executable, "-c", code], env=dict(os.environ, NUMBA_BOUNDSCHECK="1"),
                       capture_output=True, text=True, timeout=120)
    assert r.stdout.strip() == "caught", r.stderr
