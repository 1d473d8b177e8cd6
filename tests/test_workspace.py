"""The set-up's workspace (geometry.Workspace, kernels.setup.take): a scene of many cubes gets
its set-up arrays from one pooled block a frame, the same picture whether the block holds
all of them, some of them or none, and a kept Frame does not hold the block."""
import dataclasses

import numpy as np
import pytest

import rasterjit as rj
from rasterjit import buffers, geometry

ARRAYS = ("rgb", "ids", "shadow", "intensity", "depth")


def grid(n: int, eye=(200.0, 200.0, 200.0), size=(320, 240)) -> rj.Scene:
    """n cubes in a square grid over the demo's ground, seen from `eye`."""
    base = rj.demo_scene()
    m = int(np.ceil(np.sqrt(n)))
    pitch = base.ground.size / m
    side = 0.5 * pitch
    cubes = tuple(rj.Cube(corner=(-base.ground.size / 2 + (i % m + 0.25) * pitch,
                                  -base.ground.size / 2 + (i // m + 0.25) * pitch, 10.0),
                          size=side, reflectivity=((0.8, 0.0, 0.0), (0.1, 0.2, 0.8))[i % 2])
                  for i in range(n))
    s = dataclasses.replace(base, cubes=cubes, camera=dataclasses.replace(base.camera, eye=eye))
    return s.with_size(*size)


@pytest.fixture
def need():
    """Set the workspace the next frame gets (what the last set-up 'needed'); restored after."""
    before = geometry.Workspace.need
    yield lambda n: setattr(geometry.Workspace, "need", n)
    geometry.Workspace.need = before


def _render(s: rj.Scene, **options) -> dict[str, np.ndarray]:
    f = rj.render(s, **options)
    return {a: np.array(getattr(f, a)) for a in ARRAYS}


SCENES = {
    "400 cubes": (grid(400), {}),
    # the camera among the cubes: faces cut by the near plane and past the guard band
    # (kernels.setup.project_clipped), and shadow outlines clipped too
    "400 cubes, camera among them": (grid(400, eye=(150.0, 130.0, 60.0)), {}),
    "100 cubes, float32, flat, 4 samples": (grid(100), dict(shading="flat", precision="float32",
                                                           samples=4)),
}


@pytest.mark.parametrize("name", SCENES)
def test_the_picture_is_the_same_whatever_the_workspace_holds(name, need):
    s, options = SCENES[name]
    options = {"shading": "exact", **options}
    need(0)
    none = _render(s, **options)                 # every array from the allocator
    full_need = geometry.Workspace.need
    assert full_need >= 64 * len(s.cubes)        # the set-up counted what it asked for
    for n in (full_need, buffers.MIN_BYTES, 10 * full_need):   # all, some, all with room
        need(n)
        got = _render(s, **options)
        for a in ARRAYS:
            np.testing.assert_array_equal(got[a], none[a], err_msg=f"{a}, workspace for {n} bytes")


def _blocks(monkeypatch) -> list:
    """The pool's blocks made from now on (the pool emptied first)."""
    buffers.clear()
    made = []
    block = buffers._Block

    def counted(nbytes):
        made.append(block(nbytes))
        return made[-1]
    monkeypatch.setattr(buffers, "_Block", counted)
    return made


def _inside(a: np.ndarray, blocks: list) -> list:
    """The blocks whose memory holds all of a."""
    lo = a.__array_interface__["data"][0]
    return [b for b in blocks if b.address <= lo and lo + a.nbytes <= b.address + b.nbytes]


def test_the_plan_lives_in_the_workspace_and_later_frames_reuse_it(need, monkeypatch):
    s = grid(1000)
    rj.render(s, shading="exact")                 # learns the need
    assert geometry.Workspace.need > buffers.MIN_BYTES
    ws_bytes = 1 << (geometry.Workspace.need - 1).bit_length()
    made = _blocks(monkeypatch)
    plan = geometry.build(s, "exact")
    poly = plan.polygons
    for a in (poly.vx, poly.vy, poly.start, poly.r0, poly.r1, plan.shading.n_dot_r, *plan.shadows):
        assert [b.nbytes for b in _inside(a, made)] == [ws_bytes]
    for a in (poly.plane, poly.poly_id, plan.refl):   # what a Frame keeps: copies
        assert not _inside(a, made)
    del plan, poly, a
    kept = [rj.render(s, shading="exact") for _ in range(5)]   # frames the caller keeps
    assert sum(b.nbytes == ws_bytes for b in made) == 1, "a kept Frame held the workspace"
    assert all(not _inside(k.arrays.floats.args[0].plane, made) for k in kept)


def test_a_kept_frame_reads_its_planes_after_later_frames_reused_the_workspace(need):
    s = grid(1000)
    rj.render(s, shading="exact")
    ref = rj.render(s, shading="exact")
    intensity, depth = ref.intensity.copy(), ref.depth.copy()
    lazy = rj.render(s, shading="exact")          # its float arrays not made yet
    other = dataclasses.replace(s, cubes=s.cubes[::-1][:700], light=rj.Light(position=(300.0, -50.0, 250.0)))
    for _ in range(3):
        rj.render(other, shading="exact").intensity
    np.testing.assert_array_equal(lazy.intensity, intensity)
    np.testing.assert_array_equal(lazy.depth, depth)


def test_take_carves_aligned_arrays_and_counts_every_request():
    from numba import njit
    from numba.core.errors import TypingError

    from rasterjit.kernels.setup import WS_HEAD, take

    @njit
    def three(ws, n):
        a = take(ws, (n,), np.float64)
        b = take(ws, (n, 3), np.int64)
        c = take(ws, (n,), np.bool_)
        a[:] = 1.5
        b[:] = 7
        c[:] = True
        return a, b, c

    ws = np.zeros(1024, np.uint8)
    ws.view(np.int64)[0] = WS_HEAD
    a, b, c = three(ws, 10)
    base = ws.ctypes.data
    offsets = [x.ctypes.data - base for x in (a, b)]
    assert offsets == [64, 192]                            # 64-byte boundaries after the head
    assert c.ctypes.data - base == 448 and ws.view(np.int64)[0] == 458   # b ends at 432
    assert np.shares_memory(c, ws) and (a == 1.5).all() and (b == 7).all() and c.all()
    del ws                                                 # the views keep the workspace
    assert (a == 1.5).all() and (b == 7).all()
    small = np.zeros(256, np.uint8)
    small.view(np.int64)[0] = WS_HEAD
    a, b, c = three(small, 10)                             # b and c do not fit: their own
    assert np.shares_memory(a, small) and not np.shares_memory(b, small)
    assert not np.shares_memory(c, small) and small.view(np.int64)[0] == 458
    with pytest.raises(TypingError, match="1-D C-contiguous uint8"):
        three(np.zeros(128), 1)
