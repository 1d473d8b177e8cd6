"""Frame buffers are reused between renders, but never while anything still uses them."""
import gc

import numpy as np

import rasterjit
from rasterjit import buffers


def _address(a: np.ndarray) -> int:
    return a.__array_interface__["data"][0]


def _big_scene():
    """A frame whose rgb and ids are above buffers.MIN_BYTES (pooled, not left to malloc)."""
    return rasterjit.demo_scene().with_size(1280, 720)


def test_a_kept_frame_is_never_overwritten_by_later_renders():
    scene = _big_scene()
    first = rasterjit.render(scene, "exact")
    rgb, ids, shadow = first.rgb.copy(), first.ids.copy(), first.shadow.copy()
    intensity, depth = first.intensity.copy(), first.depth.copy()
    view = first.ids[100:200]                      # a view alone keeps its array
    ids_only = rasterjit.render(scene, "exact").ids
    for shading in ("flat", "bilinear", "exact"):
        for _ in range(3):
            other = rasterjit.render(scene, shading)
            other.intensity   # the lazy arrays too
            del other
            gc.collect()
    assert np.array_equal(first.rgb, rgb) and np.array_equal(first.ids, ids)
    assert np.array_equal(first.shadow, shadow)
    np.testing.assert_array_equal(first.intensity, intensity)
    np.testing.assert_array_equal(first.depth, depth)
    assert np.array_equal(view, ids[100:200]) and np.array_equal(ids_only, ids)


def test_a_dropped_frame_gives_its_buffers_to_the_next_render():
    buffers.clear()
    scene = _big_scene()
    frame = rasterjit.render(scene, "exact")
    before = {_address(frame.rgb), _address(frame.ids)}
    del frame
    gc.collect()
    again = rasterjit.render(scene, "exact")
    assert {_address(again.rgb), _address(again.ids)} == before
    assert np.array_equal(again.rgb, rasterjit.render(scene, "exact").rgb)


def test_small_arrays_and_held_arrays_are_not_pooled():
    small = buffers.empty((10, 10), np.float64)
    assert buffers.empty((10, 10), np.float64) is not small
    big = buffers.empty((1024, 1024), np.float64)
    mv = memoryview(big)
    addr = _address(big)
    del big
    assert _address(buffers.empty((1024, 1024), np.float64)) != addr   # the memoryview holds it
    del mv


def _lent(shape=(1024, 1024), dtype=np.float64) -> np.ndarray:
    buffers.clear()
    return buffers.empty(shape, dtype)


def test_whatever_is_built_on_a_lent_array_keeps_its_memory():
    from PIL import Image
    for keep in (lambda a: a[3:, ::2], lambda a: a.reshape(-1), lambda a: a.T, lambda a: np.asarray(a),
                 lambda a: a.view(np.uint8), memoryview, lambda a: Image.frombuffer("L", (8192, 1024), a)):
        a = _lent()
        addr = _address(a)
        kept = keep(a)
        del a
        gc.collect()
        again = buffers.empty((1024, 1024), np.float64)
        assert _address(again) != addr, keep
        del kept
        gc.collect()
        # once everything built on it has gone, its memory is lent again
        assert _address(buffers.empty((1024, 1024), np.float64)) == addr, keep
        del again


def test_an_array_in_a_reference_cycle_comes_back_when_the_cycle_is_collected():
    a = _lent()
    addr = _address(a)
    cycle = [a]
    cycle.append(cycle)
    del a, cycle
    gc.collect()
    b = buffers.empty((1024, 1024), np.float64)
    assert _address(b) == addr and b.flags.c_contiguous and b.flags.writeable and b.flags.aligned


def test_blocks_are_lent_by_size_and_the_pool_is_bounded():
    a = _lent((1024, 1024), np.float64)
    addr = _address(a)
    del a
    b = buffers.empty((2048, 4096), np.uint8)      # the same 8 MiB, another shape and type
    assert _address(b) == addr and b.shape == (2048, 4096) and b.dtype == np.uint8
    del b
    many = [buffers.empty((1 << 20,), np.uint8) for _ in range(buffers.MAX_BYTES // (1 << 20) + 8)]
    del many
    gc.collect()
    assert sum(blk.nbytes for blk in buffers._free) <= buffers.MAX_BYTES
    buffers.clear()
    assert buffers._free == []


def test_any_dtype_comes_back_as_asked():
    for dtype in (np.dtype([("a", "f8"), ("b", "i4")]), np.dtype((np.float64, 3)), np.dtype(">f8"),
                  np.dtype(np.int16), np.dtype(np.bool_)):
        a = buffers.empty((512, 512), dtype)
        assert a.dtype == np.empty((512, 512), dtype).dtype and a.shape == np.empty((512, 512), dtype).shape
        a[...] = np.zeros((), a.dtype) if a.dtype.fields else 0
        assert a.flags.c_contiguous and a.flags.writeable
