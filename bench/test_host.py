"""bench/host.py: the CPU share other processes use, which every benchmark reports."""
from __future__ import annotations

import time
from pathlib import Path

import pytest

import host


def _spin(seconds: float) -> None:
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


LINUX = pytest.mark.skipif(not Path("/proc/stat").exists(), reason="no /proc/stat on this system")


@LINUX
def test_our_own_work_does_not_count_as_other_processes():
    meter = host.CpuMeter().start()
    _spin(0.3)   # this process keeps one CPU busy
    share = meter.stop()
    assert share is not None and 0.0 <= share <= 1.0
    assert share < 0.5   # ours is subtracted: only what other processes did remains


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
