"""Frame-sized buffers that are reused once nothing uses them any more.

A 1920 x 1080 frame needs ~30 MB of fresh buffers (polygon index, shade, shadow mask, rgb,
and the Frame's arrays when read).  Fresh memory of that size comes from the operating
system as zeroed pages, and zeroing them cost more than the kernels that fill them (6 ms
of a 17 ms frame, when it was 50 MB).  :func:`empty` therefore lends out blocks of memory
and takes each back when the array it lent is gone.

Ownership is explicit: every lent array is built on a small owner object of its own
(:class:`_Lease`), which every view of the array, every buffer exported from it (a
memoryview, an image built on it) and the array itself keep alive.  The owner's
``__del__`` gives the block back to the pool when the last of them goes, on any Python
(no reference counts are read).  Small arrays (below :data:`MIN_BYTES`) are not pooled: the
allocator serves those from memory it keeps anyway.
"""
from __future__ import annotations

import math
import threading

import numpy as np

#: Arrays smaller than this are allocated normally (the allocator reuses such blocks
#: itself; larger ones it maps fresh, a page fault every 4 KiB, which at 640 x 480 cost
#: ~0.5 ms a frame when this was 1 MiB).
MIN_BYTES = 1 << 18
#: Bytes of free blocks the pool keeps at most (the least recently freed are let go first).
MAX_BYTES = 1 << 28

# reentrant: a block may come back (a lease freed by the garbage collector) while this
# thread is inside empty()
_lock = threading.RLock()
_free: list[_Block] = []    # free blocks, the most recently freed last
_free_bytes = 0              # their bytes


class _Block:
    """A pooled block of memory: the 1-D uint8 array that owns it, and its address."""

    __slots__ = ("array", "address", "nbytes")

    def __init__(self, nbytes: int) -> None:
        self.array = np.empty(nbytes, np.uint8)
        self.address = self.array.ctypes.data
        self.nbytes = nbytes


class _Lease:
    """The owner of one lent array's memory: numpy builds the array on this object's
    ``__array_interface__``, so everything that uses the memory keeps it alive, and the
    block goes back to the pool when the lease itself goes (``__del__`` runs when the last
    holder lets go, or when the garbage collector frees a cycle that held it)."""

    __slots__ = ("__array_interface__", "block")

    def __init__(self, block: _Block, shape: tuple[int, ...], typestr: str) -> None:
        self.block = block
        self.__array_interface__ = {"version": 3, "shape": shape, "typestr": typestr,
                                    "data": (block.address, False)}

    def __del__(self) -> None:
        try:
            _give_back(self.block)
        except Exception:   # at interpreter exit the module may be gone; nothing to keep
            pass


def _give_back(block: _Block) -> None:
    global _free_bytes
    with _lock:
        _free.append(block)
        _free_bytes += block.nbytes
        while _free_bytes > MAX_BYTES:
            _free_bytes -= _free.pop(0).nbytes


def empty(shape: tuple[int, ...], dtype) -> np.ndarray:
    """An uninitialised C-contiguous array, on a free pooled block when there is one
    (arrays of a plain dtype from MIN_BYTES; others as ``np.empty`` makes them)."""
    global _free_bytes
    dtype = np.dtype(dtype)
    if math.prod(shape) * dtype.itemsize < MIN_BYTES:   # (a size beyond int64: np.empty refuses it)
        return np.empty(shape, dtype)
    shape = tuple(map(int, shape))
    nbytes = math.prod(shape) * dtype.itemsize      # Python ints: no overflow
    if dtype.hasobject or dtype.fields is not None or dtype.subdtype is not None:
        return np.empty(shape, dtype)
    block = None
    with _lock:
        for i in range(len(_free) - 1, -1, -1):      # the most recently freed first
            if _free[i].nbytes == nbytes:
                block = _free.pop(i)
                _free_bytes -= nbytes
                break
    if block is None:
        block = _Block(nbytes)
    return np.asarray(_Lease(block, shape, dtype.str))


def full(shape: tuple[int, ...], value, dtype) -> np.ndarray:
    """:func:`empty` filled with ``value``."""
    a = empty(shape, dtype)
    a.fill(value)
    return a


def clear() -> None:
    """Let go of every free block (blocks still lent out come back when they are freed)."""
    global _free_bytes
    with _lock:
        _free.clear()
        _free_bytes = 0
