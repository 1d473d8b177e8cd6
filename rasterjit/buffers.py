"""Frame-sized buffers that are reused once nothing references them any more.

A 1920 x 1080 frame needs ~30 MB of fresh buffers (polygon index, shade, shadow mask, rgb,
and the Frame's arrays when read).  Fresh memory of that size comes from the operating
system as zeroed pages, and zeroing them cost more than the kernels that fill them (6 ms
of a 17 ms frame, when it was 50 MB).  :func:`empty`
hands out an array that an earlier frame used when that array is referenced by nothing but
the pool: no Frame, no view, no memoryview, no image built on it (every numpy view and
buffer export holds a reference to the array that owns the memory, so CPython's reference
count tells).  Small arrays (below :data:`MIN_BYTES`) are not pooled: the allocator serves
those from memory it keeps anyway.
"""
from __future__ import annotations

import math
import sys
import threading

import numpy as np

#: Arrays smaller than this are allocated normally.
MIN_BYTES = 1 << 20
#: Bytes of arrays the pool keeps at most (the least recently used are let go first).
MAX_BYTES = 1 << 28

_lock = threading.Lock()
_kept: list[np.ndarray] = []
# references to a pooled array that is free: the list slot, the loop variable, the argument
_FREE = 3


def empty(shape: tuple[int, ...], dtype) -> np.ndarray:
    """An uninitialised C-contiguous array, reusing a free pooled one when there is one."""
    dtype = np.dtype(dtype)
    shape = tuple(int(n) for n in shape)
    if math.prod(shape) * dtype.itemsize < MIN_BYTES:   # Python ints: no overflow
        return np.empty(shape, dtype)
    with _lock:
        for i in range(len(_kept)):
            a = _kept[i]
            if a.shape == shape and a.dtype == dtype and sys.getrefcount(a) == _FREE:
                _kept.append(_kept.pop(i))   # most recently used last
                return a
            del a
        fresh = np.empty(shape, dtype)
        _kept.append(fresh)
        total = sum(a.nbytes for a in _kept)
        while total > MAX_BYTES and len(_kept) > 1:
            total -= _kept.pop(0).nbytes
        return fresh


def full(shape: tuple[int, ...], value, dtype) -> np.ndarray:
    """:func:`empty` filled with ``value``."""
    a = empty(shape, dtype)
    a.fill(value)
    return a


def clear() -> None:
    """Let go of every pooled array (they live on where something still uses them)."""
    with _lock:
        _kept.clear()
