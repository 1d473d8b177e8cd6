"""What every benchmark records about the machine it runs on: the CPU model, and the share
of the CPUs that *other* processes use while it runs (from /proc/stat), so that a run
disturbed by another process shows in its report, and a runner can wait for a quiet
machine first."""
from __future__ import annotations

import os
import platform
import time
from pathlib import Path


def cpu_model() -> str:
    """The CPU's model name (/proc/cpuinfo), or what platform knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def _snapshot() -> tuple[int, int, float] | None:
    """(all CPU ticks, busy ticks, this process's and its children's ticks), or None
    without /proc/stat."""
    try:
        f = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except (OSError, ValueError):
        return None
    total = sum(f[:8])
    busy = total - f[3] - (f[4] if len(f) > 4 else 0)   # minus idle and iowait
    t = os.times()
    own = (t.user + t.system + t.children_user + t.children_system) * os.sysconf("SC_CLK_TCK")
    return total, busy, own


class CpuMeter:
    """The share of all CPUs that other processes used between start() and stop() (0: a
    quiet machine, 1: every CPU busy with others); None where /proc/stat does not exist."""

    def __init__(self) -> None:
        self._a: tuple[int, int, float] | None = None

    def start(self) -> "CpuMeter":
        self._a = _snapshot()
        return self

    def stop(self) -> float | None:
        b = _snapshot()
        if self._a is None or b is None or b[0] <= self._a[0]:
            return None
        other = (b[1] - self._a[1]) - (b[2] - self._a[2])
        return max(0.0, other / (b[0] - self._a[0]))


def wait_quiet(budget: list[float], threshold: float = 0.10, probe: float = 1.0) -> float | None:
    """Wait until other processes use less than `threshold` of the CPUs over `probe`
    seconds, for at most budget[0] seconds, which the wait uses up (pass the same list to
    every call for a budget shared by a whole run); returns the last share measured."""
    while True:
        meter = CpuMeter().start()
        time.sleep(probe)
        share = meter.stop()
        if share is None or share < threshold or budget[0] <= 0:
            return share
        budget[0] -= probe
