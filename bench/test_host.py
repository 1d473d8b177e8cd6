"""bench/host.py: the CPU share other processes use, which every benchmark reports."""
from __future__ import annotations

import time
from pathlib import Path

import pytest

from bench import host


def _spin(seconds: float) -> None:
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


LINUX = pytest.mark.skipif(not Path("/proc/stat").exists(), reason="no /proc/stat on this system")


def test_our_own_ticks_are_subtracted_from_the_busy_ones(monkeypatch):
    snaps = iter([(1000, 400, 50.0), (1200, 550, 150.0)])   # (all, busy, ours) ticks
    monkeypatch.setattr(host, "_snapshot", lambda: next(snaps))
    meter = host.CpuMeter().start()
    assert meter.stop() == (150 - 100) / 200   # 150 busy ticks, 100 of them ours


@LINUX
def test_a_spinning_process_is_not_counted_among_the_others():
    a = host._snapshot()
    meter = host.CpuMeter().start()
    _spin(0.3)   # this process keeps a CPU busy (as far as the others let it)
    share = meter.stop()
    b = host._snapshot()
    ours = (b[2] - a[2]) / (b[0] - a[0])   # our share of all the CPU ticks
    assert ours > 0 and share is not None and 0.0 <= share <= 1.0
    assert share + ours <= 1.05   # others and ours together fill at most every CPU (tick rounding)


@LINUX
def test_wait_quiet_spends_at_most_its_budget_shared_across_calls():
    budget = [0.2]
    t0 = time.perf_counter()
    share = host.wait_quiet(budget, threshold=-1.0, probe=0.1)   # never quiet enough
    assert share is not None and budget[0] <= 0.0
    assert time.perf_counter() - t0 < 1.0
    t0 = time.perf_counter()
    host.wait_quiet(budget, threshold=-1.0, probe=0.1)   # the budget is spent: one probe
    assert time.perf_counter() - t0 < 0.5


def test_cpu_model_names_the_processor():
    assert isinstance(host.cpu_model(), str) and host.cpu_model()
