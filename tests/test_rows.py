"""Every parallel kernel shares rows the one way (kernels._config.WORKERS): worker t of
`workers` has rows t, t + workers, ...; any worker count gives the same pixels."""
import importlib

import numpy as np
import pytest

import rasterjit as rj
from rasterjit import kernels
from rasterjit.kernels import _config

COUNTS = (1, 2, 3, 7, 40, 200)


def test_first_row_is_the_workers_first_row_at_or_after_r0():
    for workers in (1, 2, 3, 7):
        for t in range(workers):
            for r0 in range(0, 20):
                want = next(r for r in range(r0, r0 + workers) if r % workers == t)
                assert _config.first_row(r0, t, workers) == want


def test_resolve_ids_and_finish_give_the_same_arrays_for_any_worker_count():
    rng = np.random.default_rng(3)
    H, W, n = 37, 23, 4
    samples = rng.integers(0, 256, (n * H, n * W, 3)).astype(np.uint8)
    face = rng.integers(-1, 5, (H, W)).astype(np.int16)
    poly_id = np.array([0, 1, 2, 2, 3])
    shade = rng.uniform(0, 2, (H, W))
    plane = rng.uniform(0.5, 1.0, (5, 3))
    K = rng.uniform(0, 1, (4, 3))
    out = {}
    for workers in COUNTS:
        for build in (kernels.resolve, kernels.resolve.serial):
            rgb = np.empty((H, W, 3), np.uint8)
            build(samples, n, rgb, workers)
            ids = np.empty((H, W), np.int32)
            kernels.ids_of(face, poly_id, ids, workers)
            inten = np.empty((H, W, 3))
            depth = np.empty((H, W))
            kernels.finish(face, shade, plane, poly_id, True, K, 1.0, 1.0, inten, depth, workers)
            out.setdefault("rgb", []).append(rgb)
            out.setdefault("ids", []).append(ids)
            out.setdefault("intensity", []).append(inten)
            out.setdefault("depth", []).append(depth)
    want_rgb = np.floor(samples.reshape(H, n, W, n, 3).mean(axis=(1, 3)) + 0.5).astype(np.uint8)
    np.testing.assert_array_equal(out["rgb"][0], want_rgb)
    np.testing.assert_array_equal(out["ids"][0], np.where(face >= 0, poly_id[face], -1))
    for name, arrays in out.items():
        for a in arrays[1:]:
            np.testing.assert_array_equal(a, arrays[0], err_msg=name)


@pytest.mark.parametrize("lines", ["bresenham", "wu"])
def test_supersampled_frames_with_lines_are_the_same_for_any_worker_count(monkeypatch, lines):
    render_mod = importlib.import_module("rasterjit.render")
    s = rj.demo_scene().with_size(43, 29)
    frames = {}
    for workers in COUNTS:
        monkeypatch.setattr(render_mod, "_workers", lambda threads, w=workers: w)
        f = rj.render(s, "exact", samples=4, lines=lines, shadows="exact")
        frames[workers] = {n: getattr(f, n) for n in ("rgb", "ids", "shadow", "intensity", "depth")}
    for workers, f in frames.items():
        for name, a in f.items():
            np.testing.assert_array_equal(a, frames[1][name], err_msg=f"{name}, {workers} workers")
