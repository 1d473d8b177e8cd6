"""The seed's post-processing (April 20) as kernels: the frame's range of raw diffuse
values [I_min, I_max] mapped linearly onto [floor, 255] (8 bits a primary)."""
import math

import numpy as np
from numba import njit, prange

from ._config import CACHE, PARALLEL


@njit(parallel=PARALLEL, cache=CACHE)
def intensity_range(intensity, ids):
    """(I_min, I_max) over every channel of every surface pixel (ids >= 0); (inf, -inf)
    when the frame has no surface pixel."""
    H, W = ids.shape
    lo = np.full(H, np.inf)
    hi = np.full(H, -np.inf)
    for row in prange(H):
        a = np.inf
        b = -np.inf
        for col in range(W):
            if ids[row, col] >= 0:
                for c in range(3):
                    v = intensity[row, col, c]
                    if v < a:
                        a = v
                    if v > b:
                        b = v
        lo[row] = a
        hi[row] = b
    return lo.min(), hi.max()


@njit(parallel=PARALLEL, cache=CACHE)
def to_levels(intensity, ids, i_min, i_max, floor, rgb):
    """L = floor + (255 - floor)(I - I_min)/(I_max - I_min), rounded, on surface pixels.
    A uniform frame (I_max = I_min) is at 255 when lit and at the floor when dark."""
    H, W = ids.shape
    span = i_max - i_min
    gain = (255.0 - floor) / span if span > 0.0 else 0.0
    flat = 255.0 if i_max > 0.0 else floor
    for row in prange(H):
        for col in range(W):
            if ids[row, col] < 0:
                continue
            for c in range(3):
                if span > 0.0:
                    L = floor + gain * (intensity[row, col, c] - i_min)
                else:
                    L = flat
                L = math.floor(L + 0.5)
                if L < 0.0:
                    L = 0.0
                elif L > 255.0:
                    L = 255.0
                rgb[row, col, c] = np.uint8(L)
