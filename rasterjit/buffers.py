"""Frame-sized buffers that are reused once nothing uses them any more.

A 1920 x 1080 frame needs ~30 MB of fresh buffers (polygon index, shade, shadow mask, rgb,
and the Frame's arrays when read).  Fresh memory of that size comes from the operating
system as zeroed pages, and zeroing them cost more than the kernels that fill them (6 ms
of a 17 ms frame, when it was 50 MB).  :func:`empty` therefore lends out blocks of memory
and takes each back when the array it lent is gone.

Ownership is explicit: every lent array is built on a small owner object of its own
(:class:`_Lease`), which every view of the array, every buffer exported from it (a
memoryview, an image built on it) and the array itself keep alive.  A ``weakref.finalize``
on the owner gives the block back to the pool when the last of them goes, on any Python
(no reference counts are read).  Small arrays (below :data:`MIN_BYTES`) are not pooled: the
allocator serves those from memory it keeps anyway.
"""
from __future__ import annotations

import math
import threading
import weakref

import numpy as np

#: Arrays smaller than this are allocated normally (the allocator reuses such blocks
#: itself; larger ones it maps fresh, a page fault every 4 KiB, which at 640 x 480 cost
#: ~0.5 ms a frame when this was 1 MiB).
MIN_BYTES = 1 << 18
#: Bytes of free blocks the pool keeps at most (the least recently freed are let go first).
MAX_BYTES = 1 << 28

# reentrant: a block may come back (a finalizer run by the garbage collector) while this
# thread is inside empty()
_lock = threading.RLock()
_free: list[np.ndarray] = []    # free blocks (1-D uint8), the most recently freed last


class _Lease:
    """The owner of one lent array's memory: numpy builds the array on this object's
    ``__array_interface__``, so everything that uses the memory keeps it alive."""

    __slots__ = ("__array_interface__", "block", "__weakref__")

    def __init__(self, block: np.ndarray, shape: tuple[int, ...], dtype: np.dtype) -> None:
        self.block = block
        self.__array_interface__ = {"version": 3, "shape": shape, "typestr": dtype.str,
                                    "descr": dtype.descr, "strides": None,
                                    "data": (block.ctypes.data, False)}


def _give_back(block: np.ndarray) -> None:
    with _lock:
        _free.append(block)
        total = sum(b.nbytes for b in _free)
        while total > MAX_BYTES and _free:
            total -= _free.pop(0).nbytes


def empty(shape: tuple[int, ...], dtype) -> np.ndarray:
    """An uninitialised C-contiguous array, on a free pooled block when there is one."""
    dtype = np.dtype(dtype)
    shape = tuple(int(n) for n in shape)
    nbytes = math.prod(shape) * dtype.itemsize      # Python ints: no overflow
    if nbytes < MIN_BYTES or dtype.hasobject:
        return np.empty(shape, dtype)
    block = None
    with _lock:
        for i in range(len(_free) - 1, -1, -1):      # the most recently freed first
            if _free[i].nbytes == nbytes:
                block = _free.pop(i)
                break
    if block is None:
        block = np.empty(nbytes, np.uint8)
    lease = _Lease(block, shape, dtype)
    weakref.finalize(lease, _give_back, block).atexit = False
    return np.asarray(lease)


def full(shape: tuple[int, ...], value, dtype) -> np.ndarray:
    """:func:`empty` filled with ``value``."""
    a = empty(shape, dtype)
    a.fill(value)
    return a


def clear() -> None:
    """Let go of every free block (blocks still lent out come back when they are freed)."""
    with _lock:
        _free.clear()
