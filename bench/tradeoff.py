"""Speed against accuracy of every rendering choice of rasterjit.render() (issue 4).

A fixed set of scenes (the seed demo, several cubes under a low light, a close-up, a wide
ground) is rendered at 160x128, 640x480 and 1920x1080 with each configuration:

- ``baseline``: render()'s defaults (bilinear, float64, 1 sample, bresenham, polygon);
- every single-factor change from the baseline (each other value of each choice);
- ``fastest`` (flat, float32, 1, bresenham, polygon) and ``reference`` (render.REFERENCE:
  exact, float64, 16, wu, exact);
- the full product of the choices (96 configurations) at 160x128 only (``--no-product``
  skips it).

Timing: every configuration is called once untimed (JIT compile or cache load), then
``--repeats`` timed samples per scene, each a batch of consecutive renders of about BATCH_MS
after an untimed one (a few renders from 640x480 up, one at 1080p; LCD frames dozens, as a
loop or an animation renders them), round-robin over the configurations with the starting
one rotating each round, so drifts of the machine hit all of them alike; on ``--threads``
Numba threads (default 2), render() called as a user calls it, without ``threads``, so it
picks its own count under them (one thread for frames below render.SMALL_FRAME samples).
Reported: the median per scene; "ms/frame" is the mean over the four scenes of those
medians.  Compile time is measured apart (``--compile``): ``fresh`` runs each configuration
in a fresh subprocess with an empty ``NUMBA_CACHE_DIR`` and reports its first call minus
the median of its next calls (seed demo, 160x128); ``first-call`` is that difference inside
this process (kernels other configurations compiled, or the disk cache, make it smaller).

Errors are against the reference configuration rendered at the same size, pooled over the
four scenes: max and mean absolute difference of ``rgb`` in 8-bit levels, PSNR, the share of
pixels where any channel differs, and the IoU of ``Frame.shadow`` with the reference's,
counted only on pixels where both frames see the ground (``ids == 0``): the shadow mask is
meaningful there for both methods (exact shadows also mark shadowed cube faces, the polygon
method cannot), and an empty union counts as IoU 1.

A lines-only scene (the seed camera, the axes only: no cubes, ground or light) is timed with
the baseline, fastest and reference configurations to show that render() does only the work
a scene needs.

Run from the checkout's root: ``python3 -m bench.tradeoff [--quick] [--sizes 160x128 ...]
[--repeats N] [--out DIR]`` (or ``python3 bench/tradeoff.py ...``).  Writes ``tradeoff.json`` (raw numbers, machine),
``tradeoff.md`` (the tables) and ``tradeoff.png`` (Pareto plot; needs matplotlib) to
``--out`` (default ``bench/results``; a ``--quick`` run writes only with ``--out``).
"""
from __future__ import annotations

import argparse
import datetime as _dt
import inspect
import itertools
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
RESULTS = HERE / "results"

if __package__ in (None, ""):   # run as a file (python3 bench/tradeoff.py): the checkout first
    sys.path.insert(0, str(ROOT))

import numba
import numpy as np

import rasterjit  # noqa: F401
from bench.host import CpuMeter, cpu_model, wait_quiet
from rasterjit.render import (LINES, PRECISIONS, REFERENCE, SAMPLES, SHADINGS, SHADOWS,
                              SMALL_FRAME, render)
from rasterjit.scene import (Axes, Camera, Cube, Ground, Light, Scene, SceneError, Screen,
                             demo_scene, parse_size)

__all__ = ["CHOICES", "BASELINE", "FASTEST", "scenes", "main_configs", "product_configs",
           "compare", "main"]

FULL_SIZES = ((160, 128), (640, 480), (1920, 1080))
QUICK_SIZES = ((160, 128),)
PRODUCT_SIZE = (160, 128)
#: The choices in the order of render()'s signature.
CHOICES: dict[str, tuple] = {
    "shading": SHADINGS,
    "precision": tuple(PRECISIONS),
    "samples": SAMPLES,
    "lines": LINES,
    "shadows": SHADOWS,
}
_params = inspect.signature(render).parameters
#: render()'s defaults.
BASELINE: dict[str, Any] = {k: _params[k].default for k in CHOICES}
FASTEST: dict[str, Any] = dict(shading="flat", precision="float32", samples=1, lines="bresenham",
                               shadows="polygon")
SCENES = ("seed", "low_light", "close_up", "wide_ground")
LINES_ONLY = "lines_only"
LINES_ONLY_CONFIGS = ("baseline", "fastest", "reference")


# ---------------------------------------------------------------------------
# scenes and configurations


def scenes() -> dict[str, Scene]:
    """The benchmark's scenes at 160x128 (render other sizes with ``with_size``)."""
    seed = demo_scene()
    screen = Screen(width=160, height=128)
    low_light = Scene(  # five cubes, a light just above the tallest: long shadows, cubes shadow cubes
        camera=Camera(eye=(260.0, 220.0, 200.0), focal=100.0), screen=screen,
        light=Light(position=(-260.0, -40.0, 95.0)),
        ground=Ground(size=600.0, reflectivity=(0.6, 0.6, 0.6)),
        cubes=(Cube(corner=(-120.0, -60.0, 0.0), size=(50.0, 50.0, 80.0), reflectivity=(0.8, 0.1, 0.1)),
               Cube(corner=(-30.0, -50.0, 0.0), size=40.0, reflectivity=(0.1, 0.7, 0.2)),
               Cube(corner=(40.0, -40.0, 0.0), size=(40.0, 60.0, 60.0), reflectivity=(0.2, 0.3, 0.9)),
               Cube(corner=(-60.0, 60.0, 0.0), size=(40.0, 40.0, 70.0), reflectivity=(0.9, 0.8, 0.2)),
               Cube(corner=(60.0, 80.0, 20.0), size=30.0, reflectivity=(0.7, 0.2, 0.8))))
    close_up = Scene(  # the camera 50 units from the seed cube's side: strong perspective
        camera=Camera(eye=(150.0, 70.0, 90.0), focal=100.0), screen=screen,
        light=Light(position=(220.0, -120.0, 180.0)),
        ground=Ground(size=400.0, reflectivity=(0.6, 0.6, 0.6)),
        cubes=(Cube(corner=(0.0, 0.0, 10.0), size=100.0, reflectivity=(0.8, 0.0, 0.0)),))
    spots = [(-700, -600), (-200, -500), (300, -650), (-600, 100), (0, 0), (500, 200),
             (-300, 600), (400, 700)]
    wide_ground = Scene(  # a 4000-wide ground, eight cubes, the light far away
        camera=Camera(eye=(900.0, 700.0, 450.0), focal=100.0), screen=screen,
        light=Light(position=(-1500.0, 900.0, 2500.0)),
        ground=Ground(size=4000.0, reflectivity=(0.6, 0.6, 0.6)),
        cubes=tuple(Cube(corner=(float(x), float(y), 0.0), size=120.0,
                         reflectivity=(0.3 + 0.5 * ((i * 3) % 7) / 7, 0.45, 0.7 - 0.4 * (i % 5) / 5))
                    for i, (x, y) in enumerate(spots)),
        axes=Axes(length=300.0))
    lines_only = Scene(camera=seed.camera, screen=screen, axes=Axes(length=50.0))
    return {"seed": seed, "low_light": low_light, "close_up": close_up,
            "wide_ground": wide_ground, LINES_ONLY: lines_only}


def _short(cfg: dict[str, Any]) -> str:
    return ", ".join(str(cfg[k]) for k in CHOICES)


def main_configs() -> dict[str, dict[str, Any]]:
    """baseline, every single-factor change from it, fastest, reference (name -> options)."""
    out: dict[str, dict[str, Any]] = {"baseline": dict(BASELINE)}
    for key, values in CHOICES.items():
        for v in values:
            if v != BASELINE[key]:
                out[f"{key}={v}"] = {**BASELINE, key: v}
    out["fastest"] = dict(FASTEST)
    out["reference"] = dict(REFERENCE)
    return out


def product_configs() -> dict[str, dict[str, Any]]:
    """Every combination of the choices (name: the values joined by '/')."""
    out = {}
    for values in itertools.product(*CHOICES.values()):
        cfg = dict(zip(CHOICES, values))
        out["/".join(map(str, values))] = cfg
    return out


def _label(name: str, cfg: dict[str, Any]) -> str:
    if name in ("baseline", "fastest", "reference"):
        return f"{name} ({_short(cfg)})"
    return name


# ---------------------------------------------------------------------------
# errors against the reference


def compare(frame, ref) -> dict[str, float]:
    """Raw sums of one frame against the reference frame (see :func:`_finish_errors`)."""
    a = frame.rgb.astype(np.int16)
    b = ref.rgb.astype(np.int16)
    d = np.abs(a - b)
    ground = (frame.ids == 0) & (ref.ids == 0)
    inter = int(np.count_nonzero(frame.shadow & ref.shadow & ground))
    union = int(np.count_nonzero((frame.shadow | ref.shadow) & ground))
    return {"values": int(d.size), "pixels": int(d.shape[0] * d.shape[1]),
            "abs_sum": float(d.sum(dtype=np.int64)), "sq_sum": float((d.astype(np.int64) ** 2).sum()),
            "max_abs": int(d.max()) if d.size else 0,
            "differ": int(np.count_nonzero(d.max(axis=2))), "shadow_inter": inter,
            "shadow_union": union, "ground_both": int(np.count_nonzero(ground))}


def _finish_errors(parts: list[dict[str, float]]) -> dict[str, Any]:
    """Pool the raw sums of several scenes into the reported errors."""
    n = sum(p["values"] for p in parts)
    px = sum(p["pixels"] for p in parts)
    mse = sum(p["sq_sum"] for p in parts) / n
    inter = sum(p["shadow_inter"] for p in parts)
    union = sum(p["shadow_union"] for p in parts)
    return {
        "max_abs": max(p["max_abs"] for p in parts),
        "mean_abs": sum(p["abs_sum"] for p in parts) / n,
        "mse": mse,
        # identical pictures: PSNR is infinite, stored as null (JSON has no inf)
        "psnr_db": 10 * math.log10(255.0 ** 2 / mse) if mse > 0 else None,
        "differ_share": sum(p["differ"] for p in parts) / px,
        "shadow_iou": inter / union if union else 1.0,
        "shadow_inter": inter, "shadow_union": union,
        "ground_both": sum(p["ground_both"] for p in parts),
    }


# ---------------------------------------------------------------------------
# the machine


def source_fingerprint() -> dict[str, Any]:
    """Where the imported rasterjit lives and a hash of its sources (a tree edited while the
    benchmark runs shows up as a changed hash)."""
    import hashlib

    pkg = Path(rasterjit.__file__).resolve().parent
    h = hashlib.sha256()
    for f in sorted(pkg.rglob("*.py")):
        h.update(str(f.relative_to(pkg)).encode())
        h.update(f.read_bytes())
    return {"path": str(pkg), "sha256": h.hexdigest()[:16]}


def _git_state(pkg: Path) -> dict[str, Any]:
    """The checkout's commit, and whether the package's files differ from it."""
    out: dict[str, Any] = {"git_commit": None, "git_dirty": None}
    try:
        if not pkg.is_relative_to(ROOT):
            return out
        run = lambda *a: subprocess.run(["git", *a], cwd=ROOT, capture_output=True, text=True,  # noqa: E731
                                        timeout=10)
        out["git_commit"] = run("rev-parse", "--short", "HEAD").stdout.strip() or None
        out["git_dirty"] = bool(run("status", "--porcelain", "--", str(pkg)).stdout.strip())
    except (OSError, subprocess.SubprocessError, ValueError):
        pass
    return out


def machine_info(threads: int) -> dict[str, Any]:
    try:
        layer = numba.threading_layer()
    except ValueError:
        layer = None
    return {
        "cpu": cpu_model(), "cores": os.cpu_count(), "threads": threads,
        "numba_num_threads": numba.config.NUMBA_NUM_THREADS, "threading_layer": layer,
        "python": platform.python_version(), "numba": numba.__version__, "numpy": np.__version__,
        "rasterjit": rasterjit.__version__, "platform": platform.platform(),
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }


# ---------------------------------------------------------------------------
# progress


class Progress:
    """A tqdm bar on stderr (a dependency of rasterjit); nothing shown when not enabled."""

    def __init__(self, total: int, enabled: bool = True):
        from tqdm import tqdm

        self._bar = tqdm(total=total, unit="render", file=sys.stderr, dynamic_ncols=True,
                         disable=not enabled)

    def update(self, k: int = 1, what: str = "") -> None:
        if what:
            self._bar.set_description_str(what, refresh=False)
        self._bar.update(k)

    def close(self) -> None:
        self._bar.close()


# ---------------------------------------------------------------------------
# measuring


def _time_call(fn: Callable[[], Any]) -> tuple[float, Any]:
    t0 = time.perf_counter()
    out = fn()
    return (time.perf_counter() - t0) * 1e3, out


#: A timed sample of a configuration is a batch of consecutive renders of it lasting about
#: this long (at most BATCH_MAX renders), after one untimed render: an LCD frame lasts
#: ~0.1 ms, and its first renders just after other configurations ran read their code and
#: data cold (a batch of 5 read 2-3x slower than a user's loop or animation of the same
#: frame).
BATCH_MS = 10.0
BATCH_MAX = 200


def _time_batch(fn: Callable[[], Any], n: int) -> float:
    """ms per call of `n` consecutive calls of fn after one untimed call (each call's result
    dropped before the next)."""
    fn()
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) * 1e3 / n


def _batch_size(ms: float) -> int:
    return max(1, min(BATCH_MAX, math.ceil(BATCH_MS / max(ms, 1e-6))))


def run_block(scene: Scene, scene_name: str, size: tuple[int, int], configs: dict[str, dict],
              repeats: int, ref_frame, progress: Progress,
              budget: list[float] | None = None, busy: float = 0.25) -> dict[str, dict]:
    """Warm-up + `repeats` round-robin timed samples (batches of renders, _time_batch) of
    every config on one scene at one size, on the Numba threads run() set.

    A round during which other processes used more than `busy` of the CPU is thrown away and
    run again after waiting for a quiet machine, while the shared wait `budget` (seconds)
    lasts.  Returns per config: first-call ms, the batch size, timed samples (ms a render),
    raw error sums against
    `ref_frame` (rendered by the caller with the reference config); and under the key
    ``None`` the block's round statistics."""
    sc = scene.with_size(*size)
    names = list(configs)
    out: dict[str, dict] = {}
    tag = f"{size[0]}x{size[1]} {scene_name}"
    batch: dict[str, int] = {}
    for name in names:
        first, frame = _time_call(lambda: render(sc, **configs[name]))
        out[name] = {"first_call_ms": first, "samples_ms": [], "errors_raw": compare(frame, ref_frame),
                     "stages": list(frame.stages)}
        del frame
        batch[name] = _batch_size(statistics.median(
            _time_call(lambda: render(sc, **configs[name]))[0] for _ in range(3)))
        out[name]["batch"] = batch[name]
        progress.update(1, f"{tag} warm-up")
    meter = CpuMeter()
    r = dropped = 0
    shares = []
    while r < repeats:
        k = r % len(names)
        meter.start()
        got = {}
        for name in names[k:] + names[:k]:
            ms = _time_batch(lambda: render(sc, **configs[name]), batch[name])
            got[name] = ms
        share = meter.stop()
        if (share is not None and share > busy and budget is not None and budget[0] > 0
                and dropped < 3 * repeats):
            dropped += 1
            wait_quiet(budget)
            continue
        shares.append(share)
        for name, ms in got.items():
            out[name]["samples_ms"].append(ms)
        progress.update(len(names), f"{tag} round {r + 1}/{repeats}")
        r += 1
    for rec in out.values():
        s = sorted(rec["samples_ms"])
        rec["median_ms"] = statistics.median(s)
        rec["min_ms"] = s[0]
        rec["q1_ms"], rec["q3_ms"] = (float(np.percentile(s, 25)), float(np.percentile(s, 75)))
    out[None] = {"dropped_rounds": dropped, "other_cpu_rounds": shares}
    return out


_COMPILE_SNIPPET = r"""
import json, statistics, sys, time
t0 = time.perf_counter()
import rasterjit
from rasterjit.render import render
t1 = time.perf_counter()
import numba
cfg = json.loads(sys.argv[1]); numba.set_num_threads(int(sys.argv[2]))
scene = rasterjit.demo_scene()
t2 = time.perf_counter(); render(scene, **cfg); t3 = time.perf_counter()
warm = []
for _ in range(3):
    a = time.perf_counter(); render(scene, **cfg); warm.append(time.perf_counter() - a)
print(json.dumps({"import_s": t1 - t0, "first_call_s": t3 - t2, "warm_median_s": statistics.median(warm),
                  "package": rasterjit.__file__}))
"""


def compile_fresh(cfg: dict[str, Any], threads: int) -> dict[str, Any]:
    """First call in a fresh process with an empty NUMBA_CACHE_DIR (compile), then again in
    a fresh process with that cache filled (cache load), seed demo at 160x128."""
    out: dict[str, Any] = {"method": "fresh"}
    with tempfile.TemporaryDirectory(prefix="rasterjit-numba-cache-") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        # the rasterjit this process imported, not whatever the checkout holds now
        pkg_parent = str(Path(rasterjit.__file__).resolve().parent.parent)
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [pkg_parent, env.get("PYTHONPATH")]))
        for key in ("cold", "cached"):
            # cwd: not the checkout, whose rasterjit/ `python -c` would import first
            p = subprocess.run([sys.executable, "-c", _COMPILE_SNIPPET, json.dumps(cfg), str(threads)],
                               env=env, cwd=cache, capture_output=True, text=True, timeout=600)
            if p.returncode != 0:
                tail = p.stderr.strip().splitlines()[-1:] or ["(no output)"]
                print(f"\ntradeoff: warning: compile measurement failed for {_short(cfg)}: "
                      f"{tail[0]}", file=sys.stderr)
                out.update(error=p.stderr[-3000:], compile_s=None, cache_load_s=None)
                return out
            out[key] = json.loads(p.stdout.strip().splitlines()[-1])
            if Path(out[key]["package"]).resolve() != Path(rasterjit.__file__).resolve():
                raise RuntimeError(f"the compile subprocess imported {out[key]['package']}, "
                                   f"not {rasterjit.__file__}")
    cold, cached = out["cold"], out["cached"]
    out["compile_s"] = cold["first_call_s"] - cold["warm_median_s"]
    out["cache_load_s"] = cached["first_call_s"] - cached["warm_median_s"]
    out["import_s"] = cold["import_s"]
    return out


# ---------------------------------------------------------------------------
# the run


def _summarise(per_scene: dict[str, dict], scene_names) -> dict[str, Any]:
    """One config at one size: the timing and the pooled errors over the scenes."""
    med = {s: per_scene[s]["median_ms"] for s in scene_names}
    return {
        "ms": sum(med.values()) / len(med),
        "scene_median_ms": med,
        "errors": _finish_errors([per_scene[s]["errors_raw"] for s in scene_names]),
    }


def _key(cfg: dict[str, Any]) -> str:
    return "/".join(str(cfg[k]) for k in CHOICES)


def run(sizes, repeats: dict[tuple[int, int], int], threads: int, product: bool,
        compile_method: str, wait_quiet_s: float, progress_on: bool = True,
        busy: float = 0.10) -> dict[str, Any]:
    """The whole measurement; `repeats` maps each size to its timed samples per config and
    scene.  At PRODUCT_SIZE with `product`, every combination is measured in one block and
    the main configurations' rows are taken from it (one consistent measurement)."""
    numba.set_num_threads(threads)   # render() picks its count under these, as for a user
    sc = scenes()
    mains = main_configs()
    prods = product_configs() if product and PRODUCT_SIZE in sizes else {}
    n_total = len(mains) if compile_method == "fresh" else 0
    for size in sizes:
        n_cfg = len(prods) if prods and size == PRODUCT_SIZE else len(mains)
        n_total += (n_cfg * len(SCENES) + len(LINES_ONLY_CONFIGS)) * (1 + repeats[size])
        n_total += len(SCENES) + 1  # the reference frames
    progress = Progress(n_total, progress_on)
    budget = [wait_quiet_s]
    meter = CpuMeter()
    result: dict[str, Any] = {
        "sizes": [f"{w}x{h}" for w, h in sizes],
        "repeats": {f"{w}x{h}": repeats[(w, h)] for w, h in sizes}, "threads": threads,
        "small_frame": SMALL_FRAME,
        "busy_threshold": busy, "scenes": {k: v.to_dict() for k, v in sc.items()},
        "configs": {k: v for k, v in mains.items()},
        "baseline": BASELINE, "fastest": FASTEST, "reference": dict(REFERENCE),
        "compile_method": compile_method, "main": {}, "lines_only": {}, "product": {},
        "compile": {}, "other_cpu": {}, "rounds": {}, "raw": {},
    }

    def block(size, names_cfgs, scene_names, key):
        per: dict[str, dict[str, dict]] = {n: {} for n in names_cfgs}
        for sname in scene_names:
            if wait_quiet_s > 0:
                wait_quiet(budget)
            meter.start()
            ref = render(sc[sname].with_size(*size), **REFERENCE)
            progress.update(1, f"{size[0]}x{size[1]} {sname} reference frame")
            rec = run_block(sc[sname], sname, size, names_cfgs, repeats[size], ref,
                            progress, budget if wait_quiet_s > 0 else None, busy)
            del ref
            bkey = f"{key} {size[0]}x{size[1]} {sname}"
            result["other_cpu"][bkey] = meter.stop()
            result["rounds"][bkey] = rec.pop(None)
            for n in names_cfgs:
                per[n][sname] = rec[n]
        return per

    t_start = time.perf_counter()
    result["source_start"] = source_fingerprint()
    if compile_method == "fresh":  # first: the subprocesses then load the same sources
        for n, cfg in mains.items():
            result["compile"][n] = compile_fresh(cfg, threads)
            progress.update(1, f"compile {n}")
    for size in sizes:
        skey = f"{size[0]}x{size[1]}"
        if prods and size == PRODUCT_SIZE:
            per_p = block(size, prods, SCENES, "product")
            result["product"][skey] = {
                n: {**_summarise(per_p[n], SCENES), "config": prods[n]} for n in prods}
            per = {n: per_p[_key(cfg)] for n, cfg in mains.items()}
        else:
            per = block(size, mains, SCENES, "main")
        result["raw"][skey] = per
        result["main"][skey] = {n: _summarise(per[n], SCENES) for n in mains}
        lo_cfgs = {n: mains[n] for n in LINES_ONLY_CONFIGS}
        per_l = block(size, lo_cfgs, (LINES_ONLY,), "lines_only")
        result["lines_only"][skey] = {
            n: {**_summarise(per_l[n], (LINES_ONLY,)), "stages": per_l[n][LINES_ONLY]["stages"],
                "samples_ms": per_l[n][LINES_ONLY]["samples_ms"]} for n in lo_cfgs}
        for n in lo_cfgs:
            result["lines_only"][skey][n]["seed_ms"] = result["main"][skey][n]["scene_median_ms"]["seed"]
            result["lines_only"][skey][n]["seed_stages"] = per[n]["seed"]["stages"]
    if compile_method == "first-call":
        skey = result["sizes"][0]
        for n in mains:
            r = result["raw"][skey][n]["seed"]
            result["compile"][n] = {"method": "first-call", "size": skey,
                                    "compile_s": max(0.0, (r["first_call_ms"] - r["median_ms"]) / 1e3)}
    progress.close()
    result["elapsed_s"] = time.perf_counter() - t_start
    result["source_end"] = source_fingerprint()
    result["source_changed"] = result["source_end"]["sha256"] != result["source_start"]["sha256"]
    if result["source_changed"]:
        print("tradeoff: warning: rasterjit's sources changed during the run "
              f"({result['source_start']['path']}); the numbers may mix two versions",
              file=sys.stderr)
    return result


# ---------------------------------------------------------------------------
# reporting


def _f(x, nd=1) -> str:
    if x is None:
        return "∞"
    if isinstance(x, float) and not math.isfinite(x):
        return "∞" if x > 0 else "-∞"
    return f"{x:.{nd}f}"


def _ms(x: float) -> str:
    return f"{x:.0f}" if x >= 100 else (f"{x:.1f}" if x >= 10 else f"{x:.2f}")


def _err_cells(e: dict[str, Any]) -> list[str]:
    iou = e["shadow_iou"]
    return [str(e["max_abs"]), _f(e["mean_abs"], 2), _f(e["psnr_db"], 1),
            _f(100 * e["differ_share"], 2), "n/a" if iou is None else _f(iou, 3)]


def _source_note(res: dict[str, Any]) -> str:
    m, src = res["machine"], res["source_start"]
    if m.get("exported_commit"):
        return f"commit {m['exported_commit']}"
    if m.get("git_commit"):
        return f"commit {m['git_commit']}" + (", with uncommitted changes" if m.get("git_dirty") else "")
    return f"sources {src['sha256']} from {src['path']}"


def _compile_cell(c: dict[str, Any], key: str, nd: int) -> str:
    if not c:
        return "–"
    if c.get("error"):
        return "failed"
    return _f(c.get(key), nd)


def markdown(res: dict[str, Any]) -> str:
    m = res["machine"]
    comp = res["compile"]
    method = {"fresh": "first call in a fresh process with an empty NUMBA_CACHE_DIR minus the "
                       "median of its next 3 calls (seed demo, 160x128); cached: the same with "
                       "that cache filled (cache load)",
              "first-call": "first call in this process minus the median (kernels other "
                            "configurations compiled before, and the disk cache, make it smaller)",
              "none": "not measured"}[res["compile_method"]]
    lines = [
        "# rasterjit: speed against accuracy",
        "",
        f"Machine: {m['cpu']}, {m['cores']} cores, {res['threads']} numba threads "
        f"({m['threading_layer']} layer); Python {m['python']}, numba {m['numba']}, "
        f"numpy {m['numpy']}; rasterjit {m['rasterjit']} ({_source_note(res)}); {m['date']}.",
        "",
        f"Scenes: {', '.join(SCENES)} (see bench/tradeoff.py). ms/frame: the mean over the "
        f"{len(SCENES)} scenes of each scene's median of "
        + ", ".join(f"{n} ({k})" for k, n in res["repeats"].items()) + " timed samples (each "
        f"a batch of consecutive renders lasting about {BATCH_MS:g} ms after an untimed one, "
        f"as a loop or animation renders them) after one warm-up render (round-robin over "
        f"the configurations, on {res['threads']} Numba threads: render() called without "
        f"`threads`, so frames below {res['small_frame']:,} samples run on one, as a user's "
        f"call does; "
        f"a round during which other processes used more than "
        f"{100 * res['busy_threshold']:.0f} % of the CPU was run again). "
        f"Errors against the reference configuration at the same size, pooled over the scenes: "
        f"|Δ| of rgb in 8-bit levels, PSNR (∞: identical), the share of pixels with any channel "
        f"different, and the IoU of the shadow mask with the reference's on the pixels where both "
        f"see the ground. Compile: {method}.",
        "",
    ]
    if res.get("source_changed"):
        lines += ["**rasterjit's sources changed during the run**: the numbers may mix two "
                  "versions of the renderer.", ""]
    quiet = [v for b in res["rounds"].values() for v in b["other_cpu_rounds"] if v is not None]
    dropped = sum(b["dropped_rounds"] for b in res["rounds"].values())
    if quiet and statistics.median(quiet) > 0.05:
        lines += [f"**Machine not quiet:** other processes used a median {100 * statistics.median(quiet):.0f} % "
                  f"(up to {100 * max(quiet):.0f} %) of the CPU during the timed rounds; times are "
                  "inflated and noisier than on an idle machine.", ""]
    elif quiet:
        lines += [f"Other processes used a median {100 * statistics.median(quiet):.1f} % (up to "
                  f"{100 * max(quiet):.0f} %) of the CPU during the timed rounds"
                  + (f"; {dropped} busier rounds were thrown away and run again." if dropped else ".")
                  , ""]
    has_cached = any("cache_load_s" in c for c in comp.values())
    head = ["size", "configuration", "ms/frame", "× baseline", "compile s"]
    if has_cached:
        head.append("cached s")
    head += ["max |Δ|", "mean |Δ|", "PSNR dB", "differ %", "shadow IoU"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for skey, rows in res["main"].items():
        base = rows["baseline"]["ms"]
        for n, r in rows.items():
            c = comp.get(n, {})
            cells = [skey, _label(n, res["configs"][n]), _ms(r["ms"]), f"{r['ms'] / base:.2f}",
                     _compile_cell(c, "compile_s", 1)]
            if has_cached:
                cells.append(_compile_cell(c, "cache_load_s", 2))
            lines.append("| " + " | ".join(cells + _err_cells(r["errors"])) + " |")
        lo = res["lines_only"].get(skey, {}).get("baseline")
        if lo:
            e = dict(lo["errors"], shadow_iou=None)
            cells = [skey, "baseline, **lines-only scene** (axes only)", _ms(lo["ms"]),
                     f"{lo['ms'] / base:.2f}", "–"] + (["–"] if has_cached else [])
            lines.append("| " + " | ".join(cells + _err_cells(e)) + " |")
    lines += ["", "## Lines-only scene against the full seed demo", "",
              "The seed camera with only the axes (no cubes, ground or light) against the seed "
              "demo with the same configuration: render() runs only the stages a scene needs.", "",
              "| size | configuration | seed demo ms | lines-only ms | ratio | lines-only stages |",
              "|---|---|---|---|---|---|"]
    for skey, rows in res["lines_only"].items():
        for n, r in rows.items():
            lines.append(f"| {skey} | {n} | {_ms(r['seed_ms'])} | {_ms(r['ms'])} | "
                         f"{r['ms'] / r['seed_ms']:.3f} | {', '.join(r['stages']) or '(none)'} |")
    lines += ["", "## Milliseconds per scene (median)", "",
              "| size | configuration | " + " | ".join(SCENES) + " |",
              "|---|---|" + "---|" * len(SCENES)]
    for skey, rows in res["main"].items():
        for n, r in rows.items():
            lines.append(f"| {skey} | {n} | "
                         + " | ".join(_ms(r["scene_median_ms"][s]) for s in SCENES) + " |")
    for skey, rows in res["product"].items():
        ref_ms = rows[_key(REFERENCE)]["ms"]
        order = sorted(rows, key=lambda n: rows[n]["ms"])
        front = set(pareto([(rows[n]["ms"], rows[n]["errors"]["mean_abs"]) for n in order]))
        lines += ["", f"## Every combination at {skey} ({len(rows)} configurations, fastest first)",
                  "", "Values: " + " / ".join(CHOICES) + ". ★ on the Pareto front of time "
                  "against mean |Δ|.", "",
                  "| configuration | ms/frame | × reference | max |Δ| | mean |Δ| | PSNR dB | "
                  "differ % | shadow IoU |", "|---|---|---|---|---|---|---|---|"]
        for i, n in enumerate(order):
            r = rows[n]
            star = " ★" if i in front else ""
            lines.append(f"| {n}{star} | {_ms(r['ms'])} | {r['ms'] / ref_ms:.2f} | "
                         + " | ".join(_err_cells(r["errors"])) + " |")
    lines.append("")
    return "\n".join(lines)


def pareto(points: list[tuple[float, float]]) -> list[int]:
    """Indices of the points no other point beats in both time and error (ties kept), by time."""
    order = sorted(range(len(points)), key=lambda i: (points[i][0], points[i][1]))
    front, best = [], math.inf
    for i in order:
        if points[i][1] < best:
            front.append(i)
            best = points[i][1]
    return front


def plot(res: dict[str, Any], path: Path) -> bool:
    """The Pareto plot; False (with a note on stderr) when matplotlib is not installed."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.ticker import FixedLocator, FuncFormatter, LogLocator, NullFormatter
    except ImportError:
        print("note: matplotlib is not installed, skipping the plot (pip install matplotlib); "
              "the tables are written.", file=sys.stderr)
        return False
    sizes = list(res["main"])
    names = list(res["configs"])
    fig, axes = plt.subplots(1, len(sizes), figsize=(5.2 * len(sizes) + 1.0, 4.8), squeeze=False)
    axes = axes[0]
    cmap = plt.get_cmap("tab20")
    markers = "osD^v<>PXh*p"
    style = {n: (cmap(i % 20), markers[i % len(markers)]) for i, n in enumerate(names)}
    for ax, skey in zip(axes, sizes):
        rows = res["main"][skey]
        prod = res["product"].get(skey, {})
        if prod:
            pts = [(r["ms"], r["errors"]["mean_abs"]) for r in prod.values()]
            ax.scatter(*zip(*pts), s=10, color="0.75", zorder=1, label="every combination")
            front_pts = [pts[i] for i in pareto(pts)]
        else:
            pts = [(rows[n]["ms"], rows[n]["errors"]["mean_abs"]) for n in names]
            front_pts = [pts[i] for i in pareto(pts)]
        fx, fy = zip(*front_pts)
        ax.plot(fx, fy, "-", color="0.35", lw=1.2, zorder=2, label="Pareto front")
        for n in names:
            c, mk = style[n]
            ax.scatter(rows[n]["ms"], rows[n]["errors"]["mean_abs"], color=c, marker=mk, s=55,
                       edgecolor="black", linewidth=0.5, zorder=3, label=n)
        lo = res["lines_only"].get(skey, {}).get("baseline")
        if lo:  # off the axis on the left: named, not plotted
            ax.text(0.98, 0.97, f"lines-only scene (baseline): {_ms(lo['ms'])} ms\n"
                    f"full seed demo (baseline): {_ms(lo['seed_ms'])} ms",
                    transform=ax.transAxes, ha="right", va="top", fontsize=7.5, color="0.25")
        ax.set_xscale("log")
        ax.xaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 3.0, 5.0)))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:g}"))
        ax.xaxis.set_minor_formatter(NullFormatter())
        # symlog: 0 (the reference) on the axis, and the small errors of exact shading apart
        ax.set_yscale("symlog", linthresh=0.1, linscale=0.6)
        ax.yaxis.set_major_locator(FixedLocator([0, 0.1, 0.3, 1, 3, 10, 30]))
        ax.yaxis.set_major_formatter(FuncFormatter(lambda y, _: f"{y:g}"))
        ax.yaxis.set_minor_formatter(NullFormatter())
        top = max(r["errors"]["mean_abs"] for r in rows.values())
        ax.set_ylim(-0.01, max(1.0, top) * 1.6)
        ax.set_title(f"{skey}")
        ax.set_xlabel("ms per frame (mean of the scene medians, log scale)")
        ax.grid(True, which="major", alpha=0.3)
    axes[0].set_ylabel("mean |Δ| against the reference (8-bit levels, symlog)")
    handles, labels = axes[-1].get_legend_handles_labels()
    for ax in axes[:-1]:
        for h, l in zip(*ax.get_legend_handles_labels()):
            if l not in labels:
                handles.append(h)
                labels.append(l)
    fig.legend(handles, labels, loc="center right", fontsize=8, frameon=False)
    m = res["machine"]
    fig.suptitle(f"rasterjit speed against accuracy ({m['cpu']}, {res['threads']} threads)",
                 fontsize=11)
    fig.tight_layout(rect=(0, 0, 1 - 2.3 / fig.get_figwidth(), 0.95))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


# ---------------------------------------------------------------------------
# command line


def _json_default(x):
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return float(x)
    raise TypeError(f"not JSON: {type(x).__name__}")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python3 -m bench.tradeoff",
        description="Speed against accuracy of every rendering choice of rasterjit.render(): "
                    "ms per frame, compile time, and the error against the reference "
                    "configuration, for a fixed set of scenes.",
        epilog="Writes tradeoff.json, tradeoff.md and tradeoff.png (the plot needs matplotlib).")
    p.add_argument("--quick", action="store_true",
                   help="a fast smoke run (< 1 min): 160x128 only, 3 repeats, no full product, "
                        "compile as first call minus median; writes only with --out")
    p.add_argument("--sizes", nargs="+", metavar="WxH",
                   help="screen sizes (default 160x128 640x480 1920x1080; quick: 160x128)")
    p.add_argument("--repeats", type=int, help="timed renders per config and scene (default 15 up "
                   "to 640x480 and 5 above; quick: 3)")
    p.add_argument("--threads", type=int, default=2, help="numba threads for the timing (default 2)")
    p.add_argument("--no-product", action="store_true",
                   help="skip the full product of the choices at 160x128")
    p.add_argument("--compile", choices=("fresh", "first-call", "none"),
                   help="how to measure compile time (default fresh; quick: first-call)")
    p.add_argument("--wait-quiet", type=float, default=0.0, metavar="SECONDS",
                   help="before each scene, wait until other processes use < 10%% of the CPU "
                        "(at most SECONDS in all; default 0: do not wait)")
    p.add_argument("--out", type=Path, help="output folder (default bench/results; a --quick "
                   "run writes only when --out is given)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--rev", metavar="GIT_REV",
                   help="measure rasterjit as committed at GIT_REV (git archive into a temporary "
                        "folder), not the working tree: for a tree that is being edited")
    return p


def _run_at_rev(rev: str, argv: list[str]) -> int:
    """Re-run this script with rasterjit exported from `rev` first on PYTHONPATH."""
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", rev], cwd=ROOT, capture_output=True,
                                text=True, timeout=30, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError) as e:
        print(f"tradeoff: error: cannot resolve git revision {rev!r}: {e}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix=f"rasterjit-{commit}-") as tmp:
        archive = subprocess.run(["git", "archive", commit, "rasterjit"], cwd=ROOT,
                                 capture_output=True, timeout=60)
        if archive.returncode != 0:
            print(f"tradeoff: error: git archive {commit} failed: {archive.stderr.decode()[-500:]}",
                  file=sys.stderr)
            return 1
        subprocess.run(["tar", "-x", "-C", tmp], input=archive.stdout, check=True)
        env = dict(os.environ, RASTERJIT_BENCH_REV=commit)
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [tmp, env.get("PYTHONPATH")]))
        rest = [a for i, a in enumerate(argv) if a != "--rev" and not a.startswith("--rev=")
                and not (i > 0 and argv[i - 1] == "--rev")]
        return subprocess.run([sys.executable, str(Path(__file__).resolve()), *rest], env=env).returncode


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    if args.rev:
        return _run_at_rev(args.rev, argv)
    try:
        sizes = tuple(parse_size(s) for s in args.sizes) if args.sizes else (
            QUICK_SIZES if args.quick else FULL_SIZES)
    except SceneError as e:
        print(f"tradeoff: error: {e}", file=sys.stderr)
        return 2
    if args.repeats is not None and args.repeats < 1:
        print("tradeoff: error: --repeats must be >= 1", file=sys.stderr)
        return 2
    repeats = {size: args.repeats if args.repeats is not None else
               (3 if args.quick else (15 if size[0] * size[1] <= 640 * 480 else 5))
               for size in sizes}
    top = numba.config.NUMBA_NUM_THREADS
    threads = args.threads
    if not 1 <= threads <= top:
        print(f"tradeoff: note: --threads {threads} is not possible here (NUMBA_NUM_THREADS={top}); "
              f"using {min(max(threads, 1), top)}", file=sys.stderr)
        threads = min(max(threads, 1), top)
    compile_method = args.compile or ("first-call" if args.quick else "fresh")
    product = not args.no_product and not args.quick
    out = args.out if args.out is not None else (None if args.quick else RESULTS)

    res = run(sizes, repeats, threads, product, compile_method, args.wait_quiet,
              progress_on=not args.no_progress)
    res["machine"] = machine_info(threads)
    res["machine"].update(_git_state(Path(res["source_start"]["path"])))
    if os.environ.get("RASTERJIT_BENCH_REV"):  # --rev: rasterjit exported from that commit
        res["machine"]["exported_commit"] = os.environ["RASTERJIT_BENCH_REV"]
    res["quick"] = bool(args.quick)
    md = markdown(res)
    print(md)
    if out is None:
        print("(quick run: nothing written; pass --out DIR to write the results)", file=sys.stderr)
        return 0
    out.mkdir(parents=True, exist_ok=True)
    (out / "tradeoff.json").write_text(json.dumps(res, indent=1, default=_json_default) + "\n")
    (out / "tradeoff.md").write_text(md)
    wrote = ["tradeoff.json", "tradeoff.md"]
    if plot(res, out / "tradeoff.png"):
        wrote.append("tradeoff.png")
    print(f"wrote {', '.join(str(out / w) for w in wrote)} in {res['elapsed_s']:.0f} s",
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
