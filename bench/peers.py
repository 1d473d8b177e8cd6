"""rasterjit against real peers, measured alternately in one process run (issues 5, 12, 13).

Every benchmark is a *case*: ours and each installed peer as plain zero-argument
functions.  After warm-up (JIT compile, caches) the runner calls them round-robin (an
untimed 5 ms gap between samples), the starting contender rotating each round, so slow drifts of the machine hit all of them
alike; a sample is the mean of ``number`` back-to-back calls (``number`` chosen so a sample
lasts >= 20 ms: the first call after the gap runs on a CPU that has just idled, ~25 %
slower at 160x128 here, and it must weigh as little for a 1 ms contender as for a 0.3 ms
one), and the reported time is the median of the samples.  Ratios are
ours / peer from the same run.  A peer that is not installed is reported as skipped with
the reason; nothing is ever substituted for it.

Run from the checkout's root: ``python3 -m bench.peers [--quick] [--sizes 160x128 640x480 ...]``
(or ``python3 bench/peers.py ...``); either measures the checkout's rasterjit.  Results:
``bench/results/peers.json`` (raw samples, machine, versions), ``bench/results/peers.md``
(the tables, the profile of the passes) and ``bench/results/growth.png`` (frame time
against pixels and against cubes).
"""
from __future__ import annotations

import argparse
import dataclasses
import importlib
import importlib.util
import json
import math
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
RESULTS = HERE / "results"

if __package__ in (None, ""):   # run as a file (python3 bench/peers.py): the checkout first
    sys.path.insert(0, str(ROOT))

import numpy as np

import rasterjit
from bench import llvmpipe
from bench.flat_fill import fill_flat
from bench.host import CpuMeter, cpu_model, wait_quiet

__all__ = ["Contender", "Case", "measure", "triangle", "segments", "fill_case", "lines_case",
           "base_scale", "scene_at", "grid_scene", "scene_case", "parallel_case", "floor_case",
           "stage_profile", "startup_times", "scene_toml", "machine_info", "report_markdown",
           "growth_plot", "main"]

FULL_SIZES = ((160, 128), (320, 240), (640, 480), (1280, 720), (1920, 1080), (3840, 2160))
QUICK_SIZES = ((160, 128), (640, 480))
FULL_CUBES = (1, 10, 100, 1000, 10_000)
QUICK_CUBES = (1, 10)
N_SEGMENTS = 10_000
SEED = 5

#: Targets (issues 5, 12 and 13): case key -> (peer the target is against, comparison, bound).
TARGETS: dict[str, tuple[str, str, float]] = {
    "fill_1080p": ("cv2.fillPoly", "<=", 1.0),
    "lines8_1080p": ("cv2.polylines LINE_8", "<=", 1.0),
    "linesaa_1080p": ("cv2.polylines LINE_AA", "<=", 0.5),
    "scene_1920x1080": ("llvmpipe", "<=", 0.5),
    "scene_1920x1080_rays": ("llvmpipe", "<=", 0.7),
    "scene_160x128": ("llvmpipe", "<=", 0.5),
    "cubes_10": ("llvmpipe", "<=", 0.5),
    "cubes_1000": ("llvmpipe", "<=", 0.5),
}
SPEEDUP_TARGET = 1.7
#: Ours' 1920x1080 exact frame against the fill of its RGB bytes (issue 13).
FLOOR_TARGET = 5.0
#: Share of the CPUs used by other processes above which a case counts as disturbed.
BUSY = 0.05
STARTUP_TARGETS = {"warm": 1.0, "cold": 15.0}
#: The timed llvmpipe peer (RGBA8 target) and the labelled extra one (float32 target).
LLVMPIPE = "llvmpipe"
LLVMPIPE_FLOAT = "llvmpipe float32 RGBA (16 B/pixel read-back)"
#: The second contender of the cube cases: ours with a shadow ray a pixel.
OURS_RAYS = "ours, shadows=exact"
EXACT = {"shading": "exact"}
#: The groups of cases, in the report's order.
GROUPS = ("ratio", "parallel", "floor", "pixels", "cubes")
#: One colour a contender in both panels of the growth plot.
COLORS = {"ours": "tab:blue", OURS_RAYS: "tab:orange", LLVMPIPE: "tab:green"}


# ---------------------------------------------------------------------------
# the runner


@dataclass
class Contender:
    """One thing to time: ``fn`` is called with no arguments; ``skip`` says why it cannot run."""

    name: str
    fn: Callable[[], Any] | None
    skip: str | None = None
    number: int = 1
    times: list[float] = field(default_factory=list)
    close: Callable[[], None] | None = field(default=None, repr=False)

    @property
    def median(self) -> float | None:
        """Median seconds per call, None when not measured."""
        return statistics.median(self.times) if self.times else None

    def to_json(self) -> dict[str, Any]:
        q = (statistics.quantiles(self.times, n=4) if len(self.times) >= 2 else None)
        return {"name": self.name, "skip": self.skip, "number": self.number,
                "median_s": self.median, "min_s": min(self.times) if self.times else None,
                "quartiles_s": [q[0], q[2]] if q else None, "samples_s": self.times}


@dataclass
class Case:
    """A benchmark: ours (first contender) against the peers, with a note for the table."""

    key: str
    title: str
    contenders: list[Contender]
    note: str = ""
    meta: dict[str, Any] = field(default_factory=dict)

    def get(self, name: str) -> Contender | None:
        return next((c for c in self.contenders if c.name == name), None)

    def close(self) -> None:
        """Free what the contenders hold (GL buffers); they cannot run afterwards."""
        for c in self.contenders:
            if c.close is not None:
                c.close()
                c.close = None
            c.fn = None

    def to_json(self) -> dict[str, Any]:
        return {"key": self.key, "title": self.title, "note": self.note, "meta": self.meta,
                "contenders": [c.to_json() for c in self.contenders]}


def _call_safely(c: Contender, n: int) -> float | None:
    """Seconds per call of ``n`` calls, or None (and ``c.skip`` set) if it raised."""
    try:
        t0 = time.perf_counter()
        for _ in range(n):
            c.fn()
        return (time.perf_counter() - t0) / n
    except Exception as e:  # noqa: BLE001 - a failing contender is reported, not fatal
        c.skip = f"error: {type(e).__name__}: {e}"
        c.fn = None
        return None


def measure(contenders: Sequence[Contender], repeats: int, warmup: int = 2,
            min_sample: float = 0.02, budget: float = 30.0, gap: float = 0.005,
            min_warm: float = 0.1) -> None:
    """Time the runnable contenders alternately (round-robin, rotating start).

    Untimed warm-up calls each first, at least ``warmup`` of them and for at least ``min_warm``
    seconds (a thread pool takes a few calls to wake); the fastest sets how many calls make a
    sample of at least ``min_sample`` seconds; ``repeats`` samples each, reduced (to >= 3) when one
    round would make the case exceed ``budget`` seconds.  Between two samples the runner
    sleeps ``gap`` seconds (untimed), so that threads still spinning after one contender
    (OpenMP workers spin-wait a while after a parallel region) do not steal a core from
    the next one."""
    live = [c for c in contenders if c.fn is not None]
    per_call: dict[str, float] = {}
    for c in live:
        ts: list[float] = []
        warm_until = time.perf_counter() + min_warm
        while len(ts) < max(1, warmup) or (time.perf_counter() < warm_until and len(ts) < 200):
            t = _call_safely(c, 1)
            if t is None:
                break
            ts.append(t)
        if c.fn is not None and ts:
            # calls per sample from the fastest warm-up call (as timeit's autorange does): a
            # slow first call (a thread pool waking) must not leave one contender timed one
            # cold call at a time while the others are timed in batches
            per_call[c.name] = min(ts)
            c.number = max(1, min(10_000, math.ceil(min_sample / max(min(ts), 1e-9))))
    live = [c for c in live if c.fn is not None]
    if not live:
        return
    round_time = sum(per_call[c.name] * c.number for c in live)
    repeats = max(3, min(repeats, int(budget / max(round_time, 1e-9))))
    for r in range(repeats):
        k = r % len(live)
        for c in live[k:] + live[:k]:
            if c.fn is None:
                continue
            if gap > 0:
                time.sleep(gap)
            t = _call_safely(c, c.number)
            if t is not None:
                c.times.append(t)


# ---------------------------------------------------------------------------
# availability of ours and of the peers


def _optional(module: str) -> Any | None:
    try:
        return importlib.import_module(module)
    except ImportError:
        return None


_INSTALL = "not installed (bash bench/install_peers.sh)"


def _kernel(name: str) -> Callable | None:
    kernels = _optional("rasterjit.kernels")
    return getattr(kernels, name, None) if kernels is not None else None


def _render() -> Callable | None:
    return getattr(rasterjit, "render", None)


# ---------------------------------------------------------------------------
# cases: flat fill and lines (kernels against OpenCV, Pillow, scikit-image)


def triangle(width: int, height: int) -> np.ndarray:
    """The large benchmark triangle (3x2 float64, integer-valued screen coordinates)."""
    return np.array([[0.05 * width, 0.05 * height], [0.95 * width, 0.25 * height],
                     [0.40 * width, 0.95 * height]]).round()


COLOR = (200, 120, 40)


def fill_case(width: int = 1920, height: int = 1080) -> Case:
    """One large flat triangle: ``bench.flat_fill.fill_flat`` (the product's fill rule) vs
    cv2.fillPoly, PIL, scikit-image."""
    tri = triangle(width, height)
    out: list[Contender] = []
    rgb = np.zeros((height, width, 3), np.uint8)
    vx, vy = np.ascontiguousarray(tri[:, 0]), np.ascontiguousarray(tri[:, 1])
    start = np.array([0, 3], np.int64)
    colors = np.array([COLOR], np.uint8)
    from numba import get_num_threads
    workers = get_num_threads()   # one worker a thread, as the product's kernels
    out.append(Contender("ours", lambda: fill_flat(rgb, vx, vy, start, colors, workers)))
    cv2 = _optional("cv2")
    if cv2 is not None:
        img = np.zeros((height, width, 3), np.uint8)
        pts = [tri.astype(np.int32).reshape(-1, 1, 2)]
        out.append(Contender("cv2.fillPoly", lambda: cv2.fillPoly(img, pts, COLOR)))
    else:
        out.append(Contender("cv2.fillPoly", None, "opencv-python-headless " + _INSTALL))
    from PIL import Image, ImageDraw
    pil_img = Image.new("RGB", (width, height))
    draw = ImageDraw.Draw(pil_img)
    pil_pts = [tuple(p) for p in tri.tolist()]
    out.append(Contender("PIL ImageDraw.polygon", lambda: draw.polygon(pil_pts, fill=COLOR)))
    skdraw = _optional("skimage.draw")
    if skdraw is not None:
        sk_img = np.zeros((height, width, 3), np.uint8)

        def sk_fill() -> None:
            rr, cc = skdraw.polygon(tri[:, 1], tri[:, 0], shape=(height, width))
            sk_img[rr, cc] = COLOR
        out.append(Contender("skimage.draw.polygon", sk_fill))
    else:
        out.append(Contender("skimage.draw.polygon", None, "scikit-image " + _INSTALL))
    return Case(f"fill_{height}p" if (width, height) == (1920, 1080) else f"fill_{width}x{height}",
                f"flat fill, one large triangle, {width}x{height}", out,
                note="integer vertices; PIL and scikit-image for coverage (no target)",
                meta={"triangle": tri.tolist()})


def segments(width: int, height: int, n: int = N_SEGMENTS, seed: int = SEED) -> np.ndarray:
    """``n`` random segments (n,2,2) float64 with integer-valued endpoints inside the screen."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0.0, 1.0, size=(n, 2, 2)) * [width - 1, height - 1]
    return xy.round()


def lines_case(aa: bool, width: int = 1920, height: int = 1080, n: int = N_SEGMENTS) -> Case:
    """``n`` random segments: ours ``draw_lines`` (or ``draw_lines_wu``) vs cv2.polylines."""
    seg = segments(width, height, n)
    kname = "draw_lines_wu" if aa else "draw_lines"
    out: list[Contender] = []
    kern = _kernel(kname)
    if kern is not None:
        rgb = np.zeros((height, width, 3), np.uint8)
        c = seg + 0.5  # cv2 puts pixel centres at integers, rasterjit at +0.5: the same pixels
        x0, y0 = np.ascontiguousarray(c[:, 0, 0]), np.ascontiguousarray(c[:, 0, 1])
        x1, y1 = np.ascontiguousarray(c[:, 1, 0]), np.ascontiguousarray(c[:, 1, 1])
        colors = np.tile(np.array(COLOR, np.uint8), (n, 1))
        out.append(Contender("ours", lambda: kern(rgb, x0, y0, x1, y1, colors)))
    else:
        out.append(Contender("ours", None, f"n/a (rasterjit.kernels.{kname} not provided)"))
    cv2 = _optional("cv2")
    label = "cv2.polylines " + ("LINE_AA" if aa else "LINE_8")
    if cv2 is not None:
        img = np.zeros((height, width, 3), np.uint8)
        pts = np.ascontiguousarray(seg.astype(np.int32))  # (n, 2, 2): n open polylines
        lt = cv2.LINE_AA if aa else cv2.LINE_8
        out.append(Contender(label, lambda: cv2.polylines(img, pts, False, COLOR, 1, lt)))
    else:
        out.append(Contender(label, None, "opencv-python-headless " + _INSTALL))
    key = ("linesaa" if aa else "lines8") + ("_1080p" if (width, height) == (1920, 1080) else f"_{width}x{height}")
    return Case(key, f"{n:,} random segments{' anti-aliased' if aa else ', 1 px'}, {width}x{height}",
                out, note=f"fixed seed {SEED}, integer endpoints (+0.5 for ours: same pixels), one colour")


# ---------------------------------------------------------------------------
# cases: whole frames (rasterjit.render vs Mesa llvmpipe)

_FIT: dict[str, float] = {}


def base_scale(scene: Any | None = None) -> tuple[float, str]:
    """Pixels per projection unit of the 160x128 fit of the demo scene, and where it came from
    (``frame.scale`` of rasterjit.render; without render, a fit of the cube(s) computed here)."""
    scene = scene if scene is not None else rasterjit.demo_scene()
    render = _render()
    if render is not None:
        if "render" not in _FIT:
            _FIT["render"] = float(render(scene.with_size(160, 128), shading="exact").scale)
        return _FIT["render"], "rasterjit.render(...).scale at 160x128"
    t = llvmpipe.view_matrix(scene.camera.eye)
    tris = llvmpipe.scene_triangles(scene)
    pts = tris[tris[:, 9] > 0, :3].astype(np.float64) if (tris[:, 9] > 0).any() else tris[:, :3]
    v = pts @ t[:3, :3].T + t[:3, 3]
    v = v[v[:, 2] > 0]
    xp = np.abs(scene.camera.focal * v[:, 0] / v[:, 2]).max()
    yp = np.abs(scene.camera.focal * v[:, 1] / v[:, 2]).max()
    return 0.5 * min(80 / xp, 64 / yp), "own fit of the cubes (rasterjit.render unavailable)"


def scene_at(scene: Any, width: int, height: int, s160: float) -> Any:
    """``scene`` at ``width`` x ``height`` with the explicit scale ``s160 * width / 160``."""
    s = scene.with_size(width, height)
    return dataclasses.replace(s, screen=dataclasses.replace(s.screen, scale=s160 * width / 160))


def grid_scene(n: int, base: Any | None = None, rj: Any | None = None) -> Any:
    """The demo scene with ``n`` cubes in a square grid over the ground (no axes, no rays);
    ``rj``: the rasterjit package to build it with (default the one imported here)."""
    rj = rj if rj is not None else rasterjit
    base = base if base is not None else rj.demo_scene()
    g = base.ground
    m = math.ceil(math.sqrt(n))
    pitch = g.size / m
    side = min(100.0, 0.5 * pitch)
    cubes = []
    for i in range(n):
        r, c = divmod(i, m)
        x = g.center[0] - g.size / 2 + (c + 0.5) * pitch - side / 2
        y = g.center[1] - g.size / 2 + (r + 0.5) * pitch - side / 2
        k = ((0.8, 0.0, 0.0), (0.0, 0.7, 0.1), (0.1, 0.2, 0.8))[i % 3]
        cubes.append(rj.Cube(corner=(x, y, 10.0), size=side, reflectivity=k))
    return dataclasses.replace(base, cubes=tuple(cubes), axes=None, rays=None)


def _llvmpipe_contender(scene: Any, lp_threads: int, target: str = "rgba8",
                        intensity_range: tuple[float, float] | None = None) -> Contender:
    """llvmpipe drawing ``scene``: the RGBA8 target as a user reads an 8-bit picture (our
    frame's intensity range mapped to levels), or the float target (labelled extra row)."""
    name = LLVMPIPE if target == "rgba8" else LLVMPIPE_FLOAT
    try:
        r = llvmpipe.LlvmpipeRenderer(scene, scale=scene.screen.scale, threads=lp_threads,
                                      target=target, intensity_range=intensity_range)
    except llvmpipe.LlvmpipeUnavailable as e:
        return Contender(name, None, str(e))
    return Contender(name, r.frame, close=r.release)


def _set_threads(k: int) -> None:
    numba = _optional("numba")
    if numba is not None:
        numba.set_num_threads(k)


def _ours(scene: Any, threads: int, options: dict[str, Any], name: str = "ours") -> Contender:
    """``rasterjit.render(scene, **options)`` on ``threads`` numba threads."""
    render = rasterjit.render

    def fn() -> Any:
        _set_threads(threads)
        return render(scene, **options)
    return Contender(name, fn)


def _describe(options: dict[str, Any]) -> str:
    return ", ".join(f"{k}={v}" for k, v in options.items()) or "default options"


def scene_case(scene: Any, key: str, title: str, threads: int, lp_threads: int,
               options: dict[str, Any] | None = None, float_peer: bool = False,
               rays: bool = False) -> Case:
    """A whole frame: ``rasterjit.render(scene, **options)`` (default exact shading) vs
    llvmpipe's RGBA8 frame; ``float_peer`` adds llvmpipe's float frame, ``rays`` ours with
    ``shadows="exact"`` (after llvmpipe, which stays the second contender)."""
    options = dict(EXACT if options is None else options)
    _set_threads(threads)
    first = rasterjit.render(scene, **options)   # compiles; its range sets llvmpipe's levels
    contenders = [_ours(scene, threads, options),
                  _llvmpipe_contender(scene, lp_threads, "rgba8", first.intensity_range)]
    if float_peer:
        contenders.append(_llvmpipe_contender(scene, lp_threads, "float"))
    if rays:
        contenders.append(_ours(scene, threads, {**options, "shadows": "exact"}, OURS_RAYS))
    return Case(key, title, contenders,
                note=f"ours: whole render({_describe(options)}) with shadows (host work included); "
                     "llvmpipe: clear+draw+finish+read_into a preallocated array, RGBA8 target "
                     "(float32 for the extra row), geometry uploaded once, back faces culled, no shadows",
                meta={"width": scene.screen.width, "height": scene.screen.height,
                      "scale": scene.screen.scale, "cubes": len(scene.cubes), "options": options,
                      "numba_threads": threads, "LP_NUM_THREADS": os.environ.get("LP_NUM_THREADS")})


def parallel_case(scene: Any, threads: int) -> Case:
    """Ours with 1 numba thread against ours with ``threads`` (alternately)."""
    out = [_ours(scene, k, EXACT, f"ours {k} thread(s)") for k in (threads, 1)]
    w, h = scene.screen.width, scene.screen.height
    return Case(f"parallel_{w}x{h}", f"parallel speed-up, {w}x{h} exact", out)


FILL_NAME = "fill of the frame's RGB bytes (ndarray.fill, 1 core)"


def floor_case(scene: Any, threads: int) -> Case:
    """The memory floor beside ours' frame: ``ndarray.fill`` (a memset on one core) of a
    preallocated (H, W, 3) uint8 array, the bytes of the frame's picture, in the same run."""
    w, h = scene.screen.width, scene.screen.height
    rgb = np.empty((h, w, 3), np.uint8)
    rgb.fill(1)   # the pages exist before timing

    def fill() -> None:
        rgb.fill(7)
    return Case(f"floor_{w}x{h}", f"seed scene {w}x{h}, exact, against the fill of its RGB bytes",
                [_ours(scene, threads, EXACT), Contender(FILL_NAME, fill)],
                meta={"width": w, "height": h, "bytes": rgb.nbytes, "numba_threads": threads})


def _array_bytes(args: Iterable[Any]) -> int:
    """Bytes of the numpy arrays among ``args`` (in tuples too), each array counted once."""
    seen: dict[int, int] = {}
    stack = list(args)
    while stack:
        a = stack.pop()
        if isinstance(a, np.ndarray):
            seen[id(a)] = a.nbytes
        elif isinstance(a, (tuple, list)):
            stack.extend(a)
    return sum(seen.values())


def stage_profile(scene: Any, threads: int, n: int = 30, warm: int = 5,
                  options: dict[str, Any] | None = None) -> dict[str, Any]:
    """Where ours' frame goes: median seconds per frame of each ``rasterjit.kernels``
    function (the passes) and of ``rasterjit.geometry.build`` inside ``render(scene,
    **options)`` (default exact shading); ``"rest"`` is the other host-side work
    (allocation, numpy passes, Python), ``"total"`` the whole call.  ``"bytes"``: for each
    kernel, the bytes of the arrays it is handed in a frame (what the pass reads or writes,
    each array at most once) and ``"pixels"`` the frame's, so bytes a pixel and GB/s follow."""
    options = dict(EXACT if options is None else options)
    kernels = _optional("rasterjit.kernels")
    geometry = _optional("rasterjit.geometry")
    if kernels is None:
        return {}
    acc: dict[str, list[float]] = {}
    nbytes: dict[str, int] = {}
    patched: list[tuple[Any, str, Any]] = []

    def wrap(mod: Any, name: str, count_bytes: bool) -> None:
        f = getattr(mod, name)
        if not callable(f) or isinstance(f, type):
            return

        def timer(g: Callable) -> Callable:
            def timed(*a: Any, **k: Any) -> Any:
                t0 = time.perf_counter()
                try:
                    return g(*a, **k)
                finally:
                    acc.setdefault(name, []).append(time.perf_counter() - t0)
                    if count_bytes:
                        nbytes[name] = nbytes.get(name, 0) + _array_bytes((a, tuple(k.values())))
            return timed
        timed = timer(f)
        if hasattr(f, "serial"):   # the kernel's one-thread build (kernels._config)
            timed.serial = timer(f.serial)  # type: ignore[attr-defined]
        patched.append((mod, name, f))
        setattr(mod, name, timed)

    for name in getattr(kernels, "__all__", []):
        wrap(kernels, name, True)
    if geometry is not None and hasattr(geometry, "build"):
        wrap(geometry, "build", False)
    frames: list[dict[str, float]] = []
    frame_bytes: list[dict[str, int]] = []
    try:
        _set_threads(threads)
        for _ in range(warm):
            rasterjit.render(scene, **options)
        for _ in range(n):
            acc.clear()
            nbytes.clear()
            t0 = time.perf_counter()
            rasterjit.render(scene, **options)
            total = time.perf_counter() - t0
            rec = {k: sum(v) for k, v in acc.items()}  # a kernel may run several times a frame
            rec["rest"] = total - sum(rec.values())
            rec["total"] = total
            frames.append(rec)
            frame_bytes.append(dict(nbytes))
    finally:
        for mod, name, f in patched:
            setattr(mod, name, f)
    keys = {k for r in frames for k in r}
    out: dict[str, Any] = {k: statistics.median(r.get(k, 0.0) for r in frames) for k in sorted(keys)}
    out["bytes"] = {k: int(statistics.median(b.get(k, 0) for b in frame_bytes))
                    for k in sorted({k for b in frame_bytes for k in b})}
    out["pixels"] = int(scene.screen.width) * int(scene.screen.height)
    out["options"] = options
    return out


# ---------------------------------------------------------------------------
# start-up: a fresh `rasterjit render` process


def scene_toml(data: dict[str, Any]) -> str:
    """A ``Scene.to_dict()``-shaped dict as TOML (tomli-w)."""
    import tomli_w

    return tomli_w.dumps(data)


def _cli_command() -> list[str]:
    exe = shutil.which("rasterjit")
    spec = importlib.util.find_spec("rasterjit")
    here = spec is not None and spec.origin is not None and Path(spec.origin).resolve().is_relative_to(ROOT)
    if exe and here:
        return [exe]
    return [sys.executable, "-m", "rasterjit.cli"]


def startup_times(n_warm: int, n_cold: int, workdir: Path) -> dict[str, Any]:
    """Wall seconds of fresh ``rasterjit render demo.toml -o out.png`` processes (160x128),
    with a filled numba cache (after one untimed priming run) and with empty caches."""
    if _optional("rasterjit.cli") is None:
        return {"skip": "rasterjit.cli not available"}
    toml = workdir / "demo.toml"
    toml.write_text(scene_toml(rasterjit.demo_scene().to_dict()), encoding="utf-8")
    cmd = _cli_command() + ["render", str(toml), "-o", str(workdir / "out.png")]
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + [p for p in [env.get("PYTHONPATH")] if p])

    def run(cache: Path) -> float:
        e = dict(env, NUMBA_CACHE_DIR=str(cache))
        t0 = time.perf_counter()
        p = subprocess.run(cmd, env=e, cwd=workdir, capture_output=True, text=True, timeout=600)
        dt = time.perf_counter() - t0
        if p.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} exited {p.returncode}: {p.stderr.strip()[-500:]}")
        return dt

    out: dict[str, Any] = {"command": " ".join(cmd[:-4] + ["render", "demo.toml", "-o", "out.png"])}
    try:
        warm_cache = workdir / "cache-warm"
        out["prime_s"] = run(warm_cache)
        out["warm_s"] = [run(warm_cache) for _ in range(n_warm)]
        out["cold_s"] = []
        for i in range(n_cold):
            out["cold_s"].append(run(workdir / f"cache-cold-{i}"))
    except (RuntimeError, subprocess.TimeoutExpired) as e:
        out["skip"] = f"error: {e}"
    return out


# ---------------------------------------------------------------------------
# machine, versions, load


def machine_info() -> dict[str, Any]:
    """CPU model, cores, memory, OS, and the versions of Python, ours and every peer."""
    info: dict[str, Any] = {"cpu": cpu_model(), "cores": os.cpu_count(),
                            "platform": platform.platform(), "python": platform.python_version()}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                have = set(line.split(":", 1)[1].split())
                info["cpu_simd"] = [f for f in ("sse4_2", "avx", "avx2", "fma", "avx512f") if f in have]
                break
    except OSError:
        pass
    try:
        head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                              capture_output=True, text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "rasterjit"],
                               capture_output=True, text=True, timeout=10).stdout.strip()
        if head:
            info["rasterjit_commit"] = head + (" + uncommitted changes" if dirty else "")
    except (OSError, subprocess.TimeoutExpired):
        pass
    try:
        mem = Path("/proc/meminfo").read_text().split()[1]
        info["memory_gib"] = round(int(mem) / 2**20, 1)
    except (OSError, IndexError, ValueError):
        pass
    versions: dict[str, str] = {}
    for label, mod in (("rasterjit", "rasterjit"), ("numpy", "numpy"), ("numba", "numba"),
                       ("opencv-python-headless", "cv2"), ("pillow", "PIL"),
                       ("scikit-image", "skimage"), ("moderngl", "moderngl")):
        m = _optional(mod)
        versions[label] = getattr(m, "__version__", "?") if m is not None else "not installed"
    info["versions"] = versions
    numba = _optional("numba")
    if numba is not None:
        info["NUMBA_NUM_THREADS"] = numba.config.NUMBA_NUM_THREADS
        try:
            info["numba_threading_layer"] = numba.threading_layer()
        except ValueError:
            info["numba_threading_layer"] = "not initialised"
    try:
        info["gl"] = llvmpipe.gl_info()
    except llvmpipe.LlvmpipeUnavailable as e:
        info["gl"] = {"skip": str(e)}
    return info


# ---------------------------------------------------------------------------
# report


def _fmt_t(t: float | None) -> str:
    if t is None:
        return "n/a"
    if t >= 1.0:
        return f"{t:.2f} s"
    if t >= 1e-3:
        return f"{t * 1e3:.2f} ms"
    return f"{t * 1e6:.1f} us"


def _fmt_load(case: Case) -> str:
    v = case.meta.get("other_cpu")
    return "?" if v is None else f"{v:.0%}"


def _fmt_ratio(r: float | None) -> str:
    if r is None:
        return "n/a"
    if r >= 10:
        return f"{r:.1f}x"
    return f"{r:.3f}x" if r >= 0.1 else f"{r:.2g}x"


def _met(value: float | None, op: str, bound: float) -> str:
    if value is None:
        return "n/a"
    ok = value <= bound if op == "<=" else value >= bound
    return "yes" if ok else "**no**"


def ratio_rows(cases: Iterable[Case]) -> list[list[str]]:
    """Rows ``benchmark | ours | peer | peer time | ours/peer | target | met`` of the table."""
    rows = []
    for case in cases:
        ours = case.contenders[0]
        for peer in case.contenders[1:]:
            target = TARGETS.get(case.key)
            tgt = f"{target[1]} {target[2]:g}x" if target and target[0] == peer.name else ""
            ratio = (ours.median / peer.median) if ours.median and peer.median else None
            peer_t = _fmt_t(peer.median) if peer.skip is None else f"skipped: {peer.skip}"
            ours_t = _fmt_t(ours.median) if ours.skip is None else f"ours: {ours.skip}"
            rows.append([case.title, ours_t, peer.name, peer_t,
                         _fmt_ratio(ratio), tgt or "-",
                         _met(ratio, target[1], target[2]) if tgt else "-", _fmt_load(case)])
    return rows


def speedup_rows(cases: Iterable[Case]) -> list[list[str]]:
    rows = []
    for case in cases:
        par, one = case.contenders
        sp = (one.median / par.median) if one.median and par.median else None
        rows.append([case.title, _fmt_t(par.median) if par.skip is None else par.skip,
                     _fmt_t(one.median) if one.skip is None else one.skip,
                     f"{sp:.2f}x" if sp else "n/a", f">= {SPEEDUP_TARGET}x",
                     _met(sp, ">=", SPEEDUP_TARGET), _fmt_load(case)])
    return rows


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _n(case: Case, by: str) -> int:
    return case.meta["width"] * case.meta["height"] if by == "pixels" else case.meta["cubes"]


def _time(c: Contender | None) -> str:
    if c is None:
        return "not run"
    return _fmt_t(c.median) if c.skip is None else f"skipped: {c.skip}"


def _ratio(a: Contender | None, b: Contender | None) -> float | None:
    return a.median / b.median if a is not None and b is not None and a.median and b.median else None


def growth_rows(cases: Iterable[Case], by: str) -> list[list[str]]:
    """Rows of a growth table: ours' time, its growth against the first point's, llvmpipe's
    time and the ratio (with its target where the issues set one), and for cube cases ours
    with shadow rays beside it."""
    rows = []
    base: float | None = None
    base_n: float | None = None
    for case in cases:
        ours, peer, rays = case.contenders[0], case.get(LLVMPIPE), case.get(OURS_RAYS)
        n = _n(case, by)
        if base is None and ours.median:
            base, base_n = ours.median, n
        rel = f"{ours.median / base:.1f}x / {n / base_n:.0f}x" if ours.median and base else "n/a"
        label = f"{case.meta['width']}x{case.meta['height']}" if by == "pixels" else f"{n:,}"
        target = TARGETS.get(case.key)
        ratio = _ratio(ours, peer)
        row = [label, f"{n:,}", _time(ours),
               f"{ours.median / n * (1e9 if by == 'pixels' else 1e6):.2f}" if ours.median else "n/a",
               rel, _time(peer), _fmt_ratio(ratio),
               f"{target[1]} {target[2]:g}x" if target else "-",
               _met(ratio, target[1], target[2]) if target else "-"]
        if by == "cubes":
            row += [_time(rays), _fmt_ratio(_ratio(rays, peer))]
        rows.append(row + [_fmt_load(case)])
    return rows


GROWTH_HEADER = {
    "pixels": ["size", "pixels", "ours", "ns/pixel", "time / pixels vs first", "llvmpipe",
               "ours/llvmpipe", "target", "met", "load"],
    "cubes": ["cubes", "n", "ours", "us/cube", "time / cubes vs first", "llvmpipe",
              "ours/llvmpipe", "target", "met", "ours, shadows=exact", "that/llvmpipe", "load"],
}


def floor_rows(cases: Iterable[Case]) -> list[list[str]]:
    """``frame | ours | fill | fill GB/s | ours/fill | target | met | load``."""
    rows = []
    for case in cases:
        ours, fill = case.contenders[0], case.get(FILL_NAME)
        r = _ratio(ours, fill)
        gbs = f"{case.meta['bytes'] / fill.median / 1e9:.1f} GB/s" if fill is not None and fill.median else "n/a"
        rows.append([case.title, _time(ours), f"{case.meta['bytes'] / 1e6:.1f} MB: {_time(fill)}", gbs,
                     _fmt_ratio(r), f"<= {FLOOR_TARGET:g}x", _met(r, "<=", FLOOR_TARGET), _fmt_load(case)])
    return rows


def profile_rows(profile: dict[str, dict[str, Any]]) -> list[list[str]]:
    """One row a pass of each profiled frame: time, share of the frame, array bytes a
    pixel and GB/s; then the host's rest and the total."""
    rows = []
    for frame, p in profile.items():
        if not p:
            continue
        total, px = p.get("total"), p.get("pixels")
        stages = sorted((k for k in p if k not in ("total", "rest", "load", "bytes", "pixels", "options")),
                        key=lambda k: -p[k])
        for k in stages + ["rest", "total"]:
            t = p.get(k)
            b = (p.get("bytes") or {}).get(k)
            what = {"build": "host geometry (geometry.build)", "rest": "rest (host numpy/Python)",
                    "total": "**whole render()**"}.get(k, f"kernels.{k}")
            rows.append([frame, what, _fmt_t(t), f"{t / total:.0%}" if t is not None and total else "-",
                         f"{b / px:.1f}" if b and px else "-",
                         f"{b / t / 1e9:.1f}" if b and t else "-",
                         "?" if p.get("load") is None else f"{p['load']:.0%}"])
    return rows


def _load_line(cases: dict[str, list[Case]], startup: dict[str, Any]) -> str:
    loads = [(c.meta.get("other_cpu"), c.title) for cs in cases.values() for c in cs]
    loads.append((startup.get("other_cpu"), "start-up"))
    loads = [(v, t) for v, t in loads if v is not None]
    if not loads:
        return "Load from other processes: not measured."
    worst, title = max(loads)
    line = f"Other processes used at most {worst:.0%} of the CPUs during a case ({title})."
    busy = [t for v, t in loads if v > BUSY]
    if busy:
        line += (" **Machine not quiet** (> 5 % in: " + "; ".join(busy) +
                 "): those numbers, the 2-thread ones above all, are not trustworthy.")
    return line


def _curve(cases: Sequence[Case], by: str, name: str) -> list[tuple[int, float]]:
    return [(_n(c, by), c.get(name).median) for c in cases if c.get(name) is not None and c.get(name).median]


def growth_exponent(cases: Sequence[Case], by: str, name: str = "ours") -> float | None:
    """Least-squares slope of log(time) against log(pixels or cubes) over the larger half of
    the points (at least 2) of contender ``name``: 1.0 is linear growth."""
    pts = _curve(cases, by, name)
    pts = pts[len(pts) // 2:] if len(pts) >= 4 else pts
    if len(pts) < 2:
        return None
    x = np.log([p[0] for p in pts])
    y = np.log([p[1] for p in pts])
    return float(np.polyfit(x, y, 1)[0])


def _exponent_line(cases: Sequence[Case], by: str) -> str:
    f = (lambda v: "n/a" if v is None else f"{v:.2f}")
    names = ["ours", LLVMPIPE] + ([OURS_RAYS] if by == "cubes" else [])
    return ("Growth exponent (log-log slope over the larger half of the points; 1 = linear): "
            + ", ".join(f"{n} {f(growth_exponent(cases, by, n))}" for n in names) + ".")


def report_markdown(res: dict[str, Any], cases: dict[str, list[Case]]) -> str:
    """The Markdown report: machine, ratio table, speed-up, floor, start-up, profile, growth."""
    m = res["machine"]
    gl = m.get("gl", {})
    v = m["versions"]
    group = (lambda g: cases.get(g, []))
    parts = [
        "# rasterjit vs peers (bench/peers.py)", "",
        f"Run {res['started']} ({'quick' if res['quick'] else 'full'} mode) on **{m['cpu']}**, "
        f"{m['cores']} cores, {m.get('memory_gib', '?')} GiB, {m['platform']}, Python {m['python']}.",
        f"CPU SIMD: {', '.join(m.get('cpu_simd', [])) or '?'}.",
        f"Versions: rasterjit {v['rasterjit']} ({m.get('rasterjit_commit', 'commit ?')}), numpy {v['numpy']}, numba {v['numba']} "
        f"(threading layer {m.get('numba_threading_layer', '?')}), OpenCV {v['opencv-python-headless']}, "
        f"Pillow {v['pillow']}, scikit-image {v['scikit-image']}, moderngl {v['moderngl']}.",
        f"GL: {gl.get('GL_RENDERER', gl.get('skip', '?'))}, {gl.get('GL_VERSION', '')}; "
        f"LP_NUM_THREADS={gl.get('LP_NUM_THREADS', os.environ.get('LP_NUM_THREADS', '?'))}, "
        f"numba threads {res['threads']}.",
        f"Medians of {res['repeats']} alternating samples per contender after warm-up "
        "(fewer for slow cases, at least 3); ratios are ours / peer from this run; "
        "*load* = share of the CPUs used by other processes during the case.", "",
        _load_line(cases, res.get("startup", {})), "",
        "## Ratios", "",
        _table(["benchmark", "ours", "peer", "peer time", "ours/peer", "target", "met", "load"],
               ratio_rows(group("ratio"))), "",
        (f"*{LLVMPIPE}* renders into an RGBA8 target (our frame's intensity range mapped to levels, "
         "as our post-processing does) read into a preallocated uint8 array, as a user of llvmpipe "
         f"gets an 8-bit picture; *{LLVMPIPE_FLOAT}* is the float32 target of the correctness check, "
         "an extra row only." if res.get("llvmpipe_target") == "rgba8" else
         f"In this run (before the RGBA8 peer) *{LLVMPIPE}* rendered into a float32 RGBA target and "
         "read 16 bytes a pixel back, which no user does for an 8-bit picture: its times are slower, "
         "and ours/llvmpipe lower, than against the RGBA8 peer of later runs."), "",
        "## Parallel speed-up", "",
        _table(["frame", f"{res['threads']} threads", "1 thread", "speed-up", "target", "met", "load"],
               speedup_rows(group("parallel"))), "",
        "## Against the memory floor", "",
        _table(["frame", "ours", "fill of its RGB bytes", "fill speed", "ours/fill", "target", "met", "load"],
               floor_rows(group("floor"))) if group("floor") else "Not measured in this run.", "",
        "The floor: `ndarray.fill` (a memset, one core) of a preallocated (H, W, 3) uint8 array, "
        "the bytes of the frame's picture, timed alternately with ours in the same run.", "",
        "## Start-up (fresh process, 160x128 demo scene)", "",
    ]
    st = res.get("startup", {})
    if "skip" in st or not st:
        parts.append(f"skipped: {st.get('skip', 'not run')}")
    else:
        parts.append(f"`{st['command']}`, wall time of the whole process.")
        parts.append("")
        rows = []
        for kind in ("warm", "cold"):
            ts = st.get(f"{kind}_s") or []
            med = statistics.median(ts) if ts else None
            rows.append([{"warm": "numba cache filled", "cold": "empty NUMBA_CACHE_DIR"}[kind],
                         str(len(ts)), _fmt_t(med) if ts else "not run",
                         f"<= {STARTUP_TARGETS[kind]:g} s", _met(med, "<=", STARTUP_TARGETS[kind])])
        parts.append(_table(["cache", "runs", "median", "target", "met"], rows))
    if st.get("other_cpu") is not None:
        parts += ["", f"Load from other processes during the start-up runs: {st['other_cpu']:.0%}."]
    prof = res.get("profile") or {}
    if prof:
        parts += ["", "## Where ours' frame goes (medians of the profiled frames after warm-up)", "",
                  _table(["frame", "pass", "time", "share", "array bytes/pixel", "GB/s", "load"],
                         profile_rows(prof)),
                  "", "Passes are the `rasterjit.kernels` calls and `geometry.build` (host geometry); "
                  "*rest* is everything else inside render(): frame allocation, numpy passes, Python. "
                  "*Array bytes/pixel*: the bytes of the arrays a pass is handed in a frame (what it "
                  "reads or writes, each array at most once) over the frame's pixels; *GB/s* those "
                  "bytes over the pass's time."]
    parts += ["", "## Growth: frame time against pixel count (exact shading, seed scene)", "",
              _table(GROWTH_HEADER["pixels"], growth_rows(group("pixels"), "pixels")), "",
              _exponent_line(group("pixels"), "pixels"), "",
              "## Growth: frame time against cube count (grid of cubes, 640x480, exact shading)", "",
              _table(GROWTH_HEADER["cubes"], growth_rows(group("cubes"), "cubes")), "",
              _exponent_line(group("cubes"), "cubes"), ""]
    if res.get("plot"):
        parts += [f"Plot: `{res['plot']}`.", ""]
    parts += ["Rows: *ours* is rasterjit (Numba kernels, or the whole `render()` call including "
              "its host-side Python work); *llvmpipe* is Mesa's JIT software rasterizer through "
              "moderngl/EGL drawing the same camera, ground and cubes with the same per-pixel diffuse "
              "term, without shadows, axes or rays (bench/llvmpipe.py).", ""]
    return "\n".join(parts)


def growth_plot(cases: dict[str, list[Case]], path: Path) -> str | None:
    """Log-log PNG of frame time against pixel count and against cube count (ours, ours with
    shadow rays, llvmpipe); None without matplotlib."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.ticker import NullFormatter
    except ImportError:
        return None
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, by, xlabel in ((axes[0], "pixels", "pixels (seed scene, 160x128 to 3840x2160)"),
                           (axes[1], "cubes", "cubes (grid over the ground, 640x480)")):
        for name, style in (("ours", "o-"), (OURS_RAYS, "s--"), (LLVMPIPE, "^-")):
            pts = _curve(cases.get(by, []), by, name)
            if not pts:
                continue
            ax.loglog(*zip(*pts), style, label=name, color=COLORS[name])
            if name == "ours" and len(pts) > 1:
                x1, y1 = pts[-1]
                xs = [pts[0][0], x1]
                ax.loglog(xs, [y1 * x / x1 for x in xs], "k:", lw=1, label="linear through ours' last point")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.yaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(xlabel)
        ax.set_ylabel("frame time (s, median)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize="small")
    fig.suptitle("rasterjit frame time against pixels and cubes, beside Mesa llvmpipe (RGBA8)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return str(path)


# ---------------------------------------------------------------------------
# main


class _Progress:
    """A tqdm bar on stderr (a dependency of rasterjit), one step a case."""

    def __init__(self, total: int) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=total, file=sys.stderr, unit="case")

    def step(self, label: str) -> None:
        self.bar.set_description(label[:40])
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


def _parse_sizes(values: list[str]) -> list[tuple[int, int]]:
    out = []
    for v in values:
        w, _, h = v.lower().partition("x")
        if not (w.isdigit() and h.isdigit()):
            raise argparse.ArgumentTypeError(f"size must look like WxH, got {v!r}")
        out.append((int(w), int(h)))
    return out


def cases_from_json(res: dict[str, Any]) -> dict[str, list[Case]]:
    """The cases of a ``peers.json`` (samples and all) as :class:`Case` objects."""
    out: dict[str, list[Case]] = {}
    for group, cs in res["cases"].items():
        out[group] = [Case(c["key"], c["title"],
                           [Contender(k["name"], None, k["skip"], k["number"], list(k["samples_s"]))
                            for k in c["contenders"]], c["note"], c["meta"]) for c in cs]
    return out


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python3 -m bench.peers", description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="CI smoke run (< 1 min): few repeats, small sizes")
    p.add_argument("--sizes", nargs="+", metavar="WxH", help="sizes of the pixel-growth curve")
    p.add_argument("--cubes", nargs="+", type=int, metavar="N", help="cube counts of the cube-growth curve")
    p.add_argument("--repeats", type=int, help="samples per contender (default 25, quick 5)")
    p.add_argument("--threads", type=int, default=2, help="numba threads for ours (default 2)")
    p.add_argument("--lp-threads", type=int, default=2,
                   help="LP_NUM_THREADS for llvmpipe unless already set in the environment (default 2)")
    p.add_argument("--no-startup", action="store_true", help="skip the start-up processes")
    p.add_argument("--only", nargs="+", choices=GROUPS, metavar="GROUP",
                   help=f"run only these groups of cases ({', '.join(GROUPS)}); the profile and "
                        "start-up are set by their own options")
    p.add_argument("--rays-max-cubes", type=int, default=1000, metavar="N",
                   help="time ours with shadows=exact beside the cube cases up to N cubes "
                        "(default 1000: a ray a pixel against every box is slow beyond)")
    p.add_argument("--profile", action=argparse.BooleanOptionalAction, default=None,
                   help="time ours' passes (kernels, geometry, rest; bytes a pixel) at 160x128 and "
                        "1920x1080, and at 1920x1080 with shadow rays (default: on, off with --quick)")
    p.add_argument("--wait-quiet", type=float, default=0.0, metavar="SECONDS",
                   help="before each case wait (in all at most SECONDS) until other processes use "
                        "< 10%% of the CPUs")
    p.add_argument("--retry-busy", type=int, default=0, metavar="K",
                   help="re-run a case up to K times while other processes used > 5%% of the CPUs "
                        "during it; the least disturbed run is kept")
    p.add_argument("--report", type=Path, metavar="PEERS_JSON",
                   help="measure nothing: print the tables of an earlier run's peers.json")
    p.add_argument("--out", type=Path, help="results folder (default bench/results; quick: none)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run every case, print the Markdown table, write peers.json/peers.md; returns 0."""
    args = build_parser().parse_args(argv)
    if args.report is not None:
        res = json.loads(args.report.read_text(encoding="utf-8"))
        print(report_markdown(res, cases_from_json(res)))
        return 0
    os.environ.setdefault("LP_NUM_THREADS", str(args.lp_threads))
    numba = _optional("numba")
    if numba is not None and args.threads > numba.config.NUMBA_NUM_THREADS:
        print(f"--threads {args.threads} > NUMBA_NUM_THREADS {numba.config.NUMBA_NUM_THREADS}",
              file=sys.stderr)
        return 2
    quick = args.quick
    if args.profile is None:
        args.profile = not quick
    repeats = args.repeats or (5 if quick else 25)
    budget = 4.0 if quick else 30.0
    sizes = _parse_sizes(args.sizes) if args.sizes else list(QUICK_SIZES if quick else FULL_SIZES)
    cube_counts = args.cubes or list(QUICK_CUBES if quick else FULL_CUBES)
    out_dir = args.out if args.out is not None else (None if quick else RESULTS)
    lp = int(os.environ["LP_NUM_THREADS"])
    _set_threads(args.threads)

    base = rasterjit.demo_scene()
    s160, scale_source = base_scale(base)
    hd = scene_at(base, 1920, 1080, s160)
    builders: list[tuple[str, str, Callable[[], Case]]] = [
        ("ratio", "fill", lambda: fill_case()),
        ("ratio", "LINE_8", lambda: lines_case(False)),
        ("ratio", "LINE_AA", lambda: lines_case(True)),
        ("ratio", "scene 1080p", lambda: scene_case(hd, "scene_1920x1080", "seed scene 1920x1080, exact",
                                                    args.threads, lp, float_peer=True)),
        ("ratio", "scene 1080p rays", lambda: scene_case(
            hd, "scene_1920x1080_rays", "seed scene 1920x1080, exact, shadow rays (shadows=exact)",
            args.threads, lp, options={"shading": "exact", "shadows": "exact"})),
        ("ratio", "scene 160x128", lambda: scene_case(
            scene_at(base, 160, 128, s160), "scene_160x128", "seed scene 160x128 (LCD), default options, hot",
            args.threads, lp, options={})),
        ("parallel", "threads", lambda: parallel_case(hd, args.threads)),
        ("floor", "floor", lambda: floor_case(hd, args.threads)),
    ]
    for w, h in sizes:
        builders.append(("pixels", f"{w}x{h}", lambda w=w, h=h: scene_case(
            scene_at(base, w, h, s160), f"pixels_{w}x{h}", f"seed scene {w}x{h}", args.threads, lp)))
    for n in cube_counts:
        builders.append(("cubes", f"{n} cubes", lambda n=n: scene_case(
            scene_at(grid_scene(n, base), 640, 480, s160), f"cubes_{n}", f"{n:,} cubes 640x480",
            args.threads, lp, rays=n <= args.rays_max_cubes)))
    if args.only:
        builders = [b for b in builders if b[0] in args.only]
    cases: dict[str, list[Case]] = {g: [] for g in GROUPS}
    started = time.strftime("%Y-%m-%d %H:%M:%S %Z")
    t_start = time.perf_counter()
    progress = _Progress(len(builders) + (0 if args.no_startup else 1) + int(args.profile))
    quiet = [args.wait_quiet]   # seconds of waiting for a quiet machine left, for the whole run
    for group, label, build in builders:
        progress.step(label)
        best: Case | None = None
        for attempt in range(1 + max(0, args.retry_busy)):
            if args.wait_quiet > 0:
                wait_quiet(quiet)
            case = build()
            meter = CpuMeter().start()
            measure(case.contenders, repeats, warmup=3, budget=budget)
            case.close()
            load = meter.stop()
            case.meta["other_cpu"] = load
            case.meta["attempts"] = attempt + 1
            _set_threads(args.threads)
            if best is None or (load is not None and load < (best.meta["other_cpu"] or 1.0)):
                best = case
            if load is None or load <= BUSY:
                break
        best.meta["attempts"] = case.meta["attempts"]
        cases[group].append(best)
    profile: dict[str, dict[str, Any]] = {}
    if args.profile:
        progress.step("profile")
        runs = [((w, h), k, EXACT) for w, h in ((160, 128), (1920, 1080)) for k in sorted({1, args.threads})]
        runs.append(((1920, 1080), args.threads, {"shading": "exact", "shadows": "exact"}))
        for (w, h), k, options in runs:
            if args.wait_quiet > 0:
                wait_quiet(quiet)
            meter = CpuMeter().start()
            p = stage_profile(scene_at(base, w, h, s160), k, n=5 if quick else 30, warm=2 if quick else 5,
                              options=options)
            if p:
                p["load"] = meter.stop()
            profile[f"{w}x{h} {k} thread(s){', shadows=exact' if 'shadows' in options else ''}"] = p
        _set_threads(args.threads)
    startup: dict[str, Any] = {"skip": "--no-startup"}
    if not args.no_startup:
        progress.step("start-up")
        if args.wait_quiet > 0:
            wait_quiet(quiet)
        meter = CpuMeter().start()
        with tempfile.TemporaryDirectory(prefix="rasterjit-startup-") as tmp:
            startup = startup_times(n_warm=2 if quick else 5, n_cold=0 if quick else 3, workdir=Path(tmp))
        startup["other_cpu"] = meter.stop()
    progress.close()

    res: dict[str, Any] = {
        "started": started, "quick": quick, "llvmpipe_target": "rgba8", "repeats": repeats, "threads": args.threads,
        "wall_s": time.perf_counter() - t_start, "machine": machine_info(),
        "scale_160x128": s160, "scale_source": scale_source, "startup": startup, "profile": profile,
        "cases": {g: [c.to_json() for c in cs] for g, cs in cases.items()},
        "growth_exponent": {by: {name: growth_exponent(cases[by], by, name)
                                 for name in ("ours", LLVMPIPE, OURS_RAYS)}
                            for by in ("pixels", "cubes")},
    }
    if out_dir is not None:
        res["plot"] = growth_plot(cases, out_dir / "growth.png")
        if res["plot"]:
            res["plot"] = os.path.relpath(res["plot"], out_dir)
    md = report_markdown(res, cases)
    print(md)
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "peers.json").write_text(json.dumps(res, indent=1) + "\n", encoding="utf-8")
        (out_dir / "peers.md").write_text(md + "\n", encoding="utf-8")
        print(f"wrote {out_dir / 'peers.json'} and {out_dir / 'peers.md'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
