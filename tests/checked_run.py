"""The bounds-checked rerun of the kernel tests, run beside the rest of the suite.

The checked build (NUMBA_BOUNDSCHECK=1) is serial and uncached: it compiles every kernel
again, minutes of one core's work.  So it runs as two pytest processes in the background,
each on a group of the kernel test files, started by conftest once the link tests (which
time their serial lines) are done, and test_boundscheck waits for them and reads their
output.  When test_boundscheck runs alone, it starts them itself."""
from __future__ import annotations

import ctypes
import os
import shutil
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).parent
#: The node id of the test that reads the checked run.
TEST = "test_boundscheck.py::test_kernel_tests_pass_with_bounds_checks"
#: The kernel test files, in two groups of about the same time (4.5-5 min each here).
GROUPS = [
    # the frame's kernels at extreme scenes and options, the raster kernel, the compiled
    # set-up; the link's packet planning and the ST7735 model
    ["test_extremes.py", "test_raster.py", "test_setup.py",
     "hw/test_hw_planning.py", "hw/test_hw_st7735.py"],
    # the Frame and the demo, the exact shading against its reference, lines, the set-up
    # workspace, the shadow rays' grid, every kernel's row scheme; the device (qoi565 coding)
    ["test_demo_and_frame.py", "test_exact_vs_reference.py", "test_lines.py",
     "test_workspace.py", "test_shadowgrid.py", "test_rows.py", "hw/test_hw_device.py"],
]
#: The groups' niceness: the suite's own process keeps a core's worth of time (its compiles
#: are the run's longest path) and the groups take what it leaves.
NICE = 19
#: A hang guard for the whole run: ~5 min alone, ~10 beside the rest of the suite.
TIMEOUT = 2400

_runs: list[tuple[list[str], subprocess.Popen, Path]] = []
_root: list[Path] = []   # the run's temporary directory (caches and logs)


def start() -> None:
    """Start the checked groups (once a session)."""
    if _runs:
        return
    root = Path(tempfile.mkdtemp(prefix="rasterjit-checked-"))
    _root.append(root)
    for i, group in enumerate(GROUPS):
        env = dict(os.environ, NUMBA_BOUNDSCHECK="1", NUMBA_CACHE_DIR=str(root / f"numba-cache-{i}"))
        log = root / f"group-{i}.log"
        with open(log, "w") as out:
            proc = subprocess.Popen(
                [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider",
                 *[str(HERE / f) for f in group]],
                cwd=HERE.parent, env=env, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                preexec_fn=_in_the_child)
        _runs.append((group, proc, log))


def _in_the_child() -> None:
    """Lower the group's priority; on Linux, have it killed when the suite's process dies
    (a session killed outright never reaches stop())."""
    os.nice(NICE)
    prctl = getattr(ctypes.CDLL(None), "prctl", None)
    if prctl is not None:
        prctl(1, signal.SIGKILL)   # PR_SET_PDEATHSIG


def results() -> list[tuple[list[str], int, str]]:
    """(group, return code, output) of each group, after waiting for it (starts them first
    if nothing did)."""
    start()
    try:
        for _, proc, _ in _runs:
            proc.wait(timeout=TIMEOUT)
        return [(group, proc.returncode, log.read_text(errors="replace")) for group, proc, log in _runs]
    finally:
        stop()


def stop() -> None:
    """Kill any group still running (the session ends early, or a hang) and remove the
    run's directory; a later start() runs the groups anew."""
    for _, proc, _ in _runs:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    _runs.clear()
    while _root:
        shutil.rmtree(_root.pop(), ignore_errors=True)
