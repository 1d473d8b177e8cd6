"""The kernel tests once more with NUMBA_BOUNDSCHECK=1: any out-of-bounds index the host
layer let through raises IndexError there (production kernels have no bounds checks)."""
import os
import subprocess
import sys

import checked_run

import rasterjit.kernels._config as kconfig


def test_the_checked_files_are_the_kernel_tests_each_once():
    files = [f for group in checked_run.GROUPS for f in group]
    assert len(files) == len(set(files))
    missing = [f for f in files if not (checked_run.HERE / f).is_file()]
    assert not missing


def test_kernel_tests_pass_with_bounds_checks():
    """The kernel test files pass in the checked build (run in the background since the
    link tests ended, see checked_run; conftest runs this test last)."""
    for group, returncode, out in checked_run.results():
        assert returncode == 0, f"{group}:\n{out[-5000:]}"
        assert " passed" in out


def test_checked_build_is_serial_and_uncached():
    code = "import rasterjit.kernels._config as c; print(c.BOUNDSCHECK, c.PARALLEL, c.CACHE)"
    r = subprocess.run([sys.executable, "-c", code], env=dict(os.environ, NUMBA_BOUNDSCHECK="1"),
                       capture_output=True, text=True, timeout=120)
    assert r.stdout.split() == ["True", "False", "False"]
    assert (kconfig.PARALLEL, kconfig.CACHE) == (not kconfig.BOUNDSCHECK,) * 2


def test_subprocess_hang_guards_are_longer_in_the_checked_build():
    """The checked rerun runs starved (nice 19, beside the suite), so the processes its
    tests start get CHECKED_SLACK times their timeout there (helpers.hang_guard)."""
    import helpers
    code = "import helpers; print(helpers.hang_guard(300))"
    r = subprocess.run([sys.executable, "-c", code], env=dict(os.environ, NUMBA_BOUNDSCHECK="1"),
                       cwd=checked_run.HERE, capture_output=True, text=True, timeout=120)
    assert float(r.stdout) == 300 * helpers.CHECKED_SLACK, r.stderr
    assert helpers.hang_guard(300) == (300 * helpers.CHECKED_SLACK if kconfig.BOUNDSCHECK else 300)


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
