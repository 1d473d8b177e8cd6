"""pytest-benchmark suites: each kernel and whole frames, ours next to every installed peer.

Run ``pytest bench/ --benchmark-only`` (add ``--benchmark-group-by=group`` is the default
grouping here: one group per workload).  Each contender is a separate benchmark, so these
numbers are for tracking over time (``--benchmark-autosave`` / ``--benchmark-compare``);
the ours/peer ratios come from ``python3 -m bench.peers``, which alternates the contenders
in one run.  Peers that are not installed are skipped with the reason.  The tests after
``test_bench`` run the runner itself on tiny frames, one sample each (nothing is timed
against a bound).
"""
from __future__ import annotations

import functools
import os
import subprocess
import sys
from pathlib import Path
from typing import Callable

import pytest

import rasterjit
from bench import peers

ROOT = Path(__file__).resolve().parents[1]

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
PARAMS += [(f"frame_{w}x{h}", n) for w, h in FRAME_SIZES for n in ("ours", peers.LLVMPIPE)]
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
def test_stage_profile_times_every_pass_of_both_kernel_builds(size, threads) -> None:
    """The profile of `python3 -m bench.peers` times each kernel inside render(), the serial
    builds a one-thread frame runs as well as the parallel ones, and counts the bytes of the
    arrays each is handed."""
    s160, _ = peers.base_scale()
    scene = peers.scene_at(rasterjit.demo_scene(), *size, s160)
    prof = peers.stage_profile(scene, threads, n=2, warm=1)
    kernels = {k for k in rasterjit.kernels.__all__ if k in prof}
    assert "build" in prof and len(kernels) >= 2, prof
    assert {"rest", "total"} <= set(prof)
    assert all(prof[k] > 0 for k in kernels | {"build"})
    assert sum(prof[k] for k in kernels | {"build"}) < prof["total"]
    assert set(prof["bytes"]) == kernels   # the host geometry is timed, its bytes are not counted
    px = size[0] * size[1]
    assert prof["pixels"] == px
    # every pass touches at least a byte a pixel; the whole frame's arrays bound them
    assert all(px <= prof["bytes"][k] < 200 * px for k in kernels), prof["bytes"]


def _tiny_run() -> dict[str, list[peers.Case]]:
    """Every group of the report, on 64x48 frames, one sample each."""
    s160, _ = peers.base_scale()
    base = rasterjit.demo_scene()
    small = peers.scene_at(base, 64, 48, s160)
    cases = {
        "ratio": [peers.scene_case(small, "scene_1920x1080", "tiny exact", 2, 2, float_peer=True),
                  peers.scene_case(small, "scene_1920x1080_rays", "tiny rays", 2, 2,
                                   options={"shading": "exact", "shadows": "exact"})],
        "parallel": [peers.parallel_case(small, 2)],
        "floor": [peers.floor_case(small, 2)],
        "pixels": [peers.scene_case(peers.scene_at(base, w, h, s160), f"pixels_{w}x{h}", f"{w}x{h}", 2, 2)
                   for w, h in ((32, 24), (64, 48))],
        "cubes": [peers.scene_case(peers.scene_at(peers.grid_scene(n, base), 64, 48, s160), f"cubes_{n}",
                                   f"{n} cubes", 2, 2, rays=True) for n in (1, 10)],
    }
    for group in cases.values():
        for case in group:
            peers.measure(case.contenders, repeats=1, warmup=1, min_sample=0.0, budget=1.0, gap=0.0,
                          min_warm=0.0)
            case.close()
            case.meta["other_cpu"] = None
    return cases


def test_a_tiny_run_reports_every_row_and_plots_both_curves(tmp_path) -> None:
    cases = _tiny_run()
    ratio = cases["ratio"][0]
    assert [c.name for c in ratio.contenders][:1] == ["ours"]
    lp = ratio.get(peers.LLVMPIPE)
    if lp.skip is not None:
        pytest.skip(f"llvmpipe: {lp.skip}")
    assert ratio.get(peers.LLVMPIPE_FLOAT).median > 0
    assert all(c.get(peers.OURS_RAYS).median > 0 for c in cases["cubes"])
    res = {"started": "now", "quick": True, "llvmpipe_target": "rgba8", "repeats": 1, "threads": 2, "machine": peers.machine_info(),
           "startup": {"skip": "not run"}, "profile": {}}
    md = peers.report_markdown(res, cases)
    rows = md.splitlines()
    assert any(r.startswith("| tiny exact |") and f"| {peers.LLVMPIPE} |" in r for r in rows)
    assert any(r.startswith("| tiny exact |") and f"| {peers.LLVMPIPE_FLOAT} |" in r for r in rows)
    assert any(r.startswith("| tiny rays |") and "<= 0.7x" in r for r in rows)
    floor = next(r for r in rows if r.startswith("| seed scene 64x48, exact, against the fill"))
    assert "GB/s" in floor and "<= 5x" in floor
    cube_rows = [r for r in rows if r.startswith("| 1 |") or r.startswith("| 10 |")]
    assert len(cube_rows) == 2 and all("n/a" not in r for r in cube_rows), cube_rows
    assert "<= 0.5x" in cube_rows[1]   # 10 cubes: issue 12's target
    assert "renders into an RGBA8 target" in md
    old = peers.report_markdown({k: v for k, v in res.items() if k != "llvmpipe_target"}, cases)
    assert "rendered into a float32 RGBA target" in old   # a run from before the RGBA8 peer
    pytest.importorskip("matplotlib")
    png = peers.growth_plot(cases, tmp_path / "growth.png")
    assert png and Path(png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_floor_fills_the_frames_rgb_bytes() -> None:
    s160, _ = peers.base_scale()
    case = peers.floor_case(peers.scene_at(rasterjit.demo_scene(), 64, 48, s160), 1)
    assert case.meta["bytes"] == 64 * 48 * 3
    fill = case.get(peers.FILL_NAME)
    fill.fn()
    frame = case.contenders[0].fn()
    assert isinstance(frame, rasterjit.Frame) and frame.rgb.shape == (48, 64, 3)


@pytest.mark.parametrize("how", [["-m", "bench.peers"], ["bench/peers.py"], ["-m", "bench.ab"],
                                 ["bench/tradeoff.py"]])
def test_benchmarks_run_from_the_checkout_root(how) -> None:
    """``python3 -m bench.X`` and ``python3 bench/X.py`` work from the root with nothing on
    PYTHONPATH, and import the checkout's rasterjit."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    p = subprocess.run([sys.executable, *how, "--help"], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "usage:" in p.stdout
    code = ("import runpy, sys; sys.argv = ['x', '--help']\n"
            "try:\n"
            f"    runpy.run_{'module' if how[0] == '-m' else 'path'}({how[-1]!r}, run_name='__main__')\n"
            "except SystemExit:\n    pass\n"
            "import rasterjit; print(rasterjit.__file__)")
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    assert Path(p.stdout.strip().splitlines()[-1]).resolve().is_relative_to(ROOT), p.stdout


def test_the_cli_says_where_the_benchmarks_are(capsys) -> None:
    from rasterjit.cli import main

    assert main(["bench", "peers", "--quick"]) == 2
    err = capsys.readouterr().err
    assert "python3 -m bench.peers --quick" in err and "bench/README.md" in err
