"""The kernel tests once more with NUMBA_BOUNDSCHECK=1: any out-of-bounds index the host
layer let through raises IndexError there (production kernels have no bounds checks)."""
import os
import subprocess
import sys
from pathlib import Path

import rasterjit.kernels._config as kconfig

HERE = Path(__file__).parent
#: The kernel test files, in two groups of about the same time (each ~4-5 min here) that run
#: side by side in two processes: the checked build is serial and uncached, so one process
#: would leave a core idle while it compiles every kernel again.
CHECKED = [
    # the frame's kernels at extreme scenes and options, the raster kernel, the compiled
    # set-up; the link's packet planning and the ST7735 model
    ["test_extremes.py", "test_raster.py", "test_setup.py",
     "hw/test_hw_planning.py", "hw/test_hw_st7735.py"],
    # the Frame and the demo, the exact shading against its reference, lines, the set-up
    # workspace, the shadow rays' grid, every kernel's row scheme; the device (qoi565 coding)
    ["test_demo_and_frame.py", "test_exact_vs_reference.py", "test_lines.py",
     "test_workspace.py", "test_shadowgrid.py", "test_rows.py", "hw/test_hw_device.py"],
]


def test_the_checked_files_are_the_kernel_tests_each_once():
    files = [f for group in CHECKED for f in group]
    assert len(files) == len(set(files))
    assert all((HERE / f).is_file() for f in files), [f for f in files if not (HERE / f).is_file()]


def test_kernel_tests_pass_with_bounds_checks(tmp_path):
    runs = []
    for i, group in enumerate(CHECKED):
        env = dict(os.environ, NUMBA_BOUNDSCHECK="1", NUMBA_CACHE_DIR=str(tmp_path / f"numba-cache-{i}"))
        log = open(tmp_path / f"group-{i}.log", "w+")
        runs.append((subprocess.Popen(
            [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", *[str(HERE / f) for f in group]],
            cwd=HERE.parent, env=env, stdout=log, stderr=subprocess.STDOUT, text=True), log))
    try:
        for proc, _ in runs:
            proc.wait(timeout=1800)   # a hang guard: ~5 min alone, 12 under load
    finally:
        for proc, _ in runs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    for (proc, log), group in zip(runs, CHECKED):
        log.seek(0)
        out = log.read()
        log.close()
        assert proc.returncode == 0, f"{group}:\n{out[-5000:]}"
        assert " passed" in out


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
