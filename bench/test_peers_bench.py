"""pytest-benchmark suites: each kernel and whole frames, ours next to every installed peer.

Run ``pytest bench/ --benchmark-only`` (add ``--benchmark-group-by=group`` is the default
grouping here: one group per workload).  Each contender is a separate benchmark, so these
numbers are for tracking over time (``--benchmark-autosave`` / ``--benchmark-compare``);
the ours/peer ratios of issue 5 come from ``python bench/peers.py``, which alternates the
contenders in one run.  Peers that are not installed are skipped with the reason.
"""
from __future__ import annotations

import functools
from typing import Callable

import pytest

import peers

FRAME_SIZES = ((160, 128), (640, 480), (1920, 1080))


@functools.lru_cache(maxsize=None)
def _case(key: str) -> peers.Case:
    if key == "fill":
        return peers.fill_case()
    if key == "lines8":
        return peers.lines_case(False)
    if key == "linesaa":
        return peers.lines_case(True)
    if key == "parallel":
        s160, _ = peers.base_scale()
        return peers.parallel_case(peers.scene_at(peers.rasterjit.demo_scene(), 1920, 1080, s160), 2)
    w, h = (int(v) for v in key.split("_")[1].split("x"))
    s160, _ = peers.base_scale()
    scene = peers.scene_at(peers.rasterjit.demo_scene(), w, h, s160)
    return peers.scene_case(scene, key, f"frame {w}x{h}", threads=2, lp_threads=2)


PARAMS = [("fill", n) for n in ("ours", "cv2.fillPoly", "PIL ImageDraw.polygon", "skimage.draw.polygon")]
PARAMS += [("lines8", n) for n in ("ours", "cv2.polylines LINE_8")]
PARAMS += [("linesaa", n) for n in ("ours", "cv2.polylines LINE_AA")]
PARAMS += [(f"frame_{w}x{h}", n) for w, h in FRAME_SIZES for n in ("ours", "llvmpipe")]
PARAMS += [("parallel", n) for n in ("ours 2 thread(s)", "ours 1 thread(s)")]


@pytest.fixture(autouse=True)
def _two_threads():
    """Every benchmark starts (and ends) with 2 numba threads."""
    peers._set_threads(2)
    yield
    peers._set_threads(2)


def _fn(key: str, name: str) -> Callable[[], object]:
    c = _case(key).get(name)
    assert c is not None, f"no contender {name!r} in {key}"
    if c.fn is None:
        pytest.skip(f"{name}: {c.skip}")
    c.fn()  # warm-up: JIT compilation, GL shader compilation, caches
    return c.fn


@pytest.mark.parametrize(("key", "name"), PARAMS, ids=[f"{k}-{n}" for k, n in PARAMS])
def test_bench(benchmark, key: str, name: str) -> None:
    fn = _fn(key, name)
    benchmark.group = key
    benchmark.extra_info["contender"] = name
    benchmark(fn)


@pytest.mark.parametrize("size, threads", [((160, 128), 1), ((640, 480), 2)])
def test_stage_profile_times_every_stage_of_both_kernel_builds(size, threads) -> None:
    """The profile table of `rasterjit bench peers` times each kernel inside render():
    the serial builds a one-thread frame runs as well as the parallel ones."""
    s160, _ = peers.base_scale()
    scene = peers.scene_at(peers.rasterjit.demo_scene(), *size, s160)
    prof = peers.stage_profile(scene, threads, n=3, warm=1)
    stages = {"build", "rasterize", "to_levels", "draw_lines"}
    assert stages | {"rest", "total"} <= set(prof), prof
    assert all(prof[k] > 0 for k in stages)
    assert sum(prof[k] for k in stages) < prof["total"]
