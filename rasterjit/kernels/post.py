"""The seed's post-processing (April 20) as kernels: the frame's range of raw diffuse
values [I_min, I_max] mapped linearly onto [floor, 255] (8 bits a primary); and the
resolve of a supersampled picture (the mean of each pixel's samples)."""
import math

import numpy as np
from numba import njit, prange

from ._config import CACHE, PARALLEL, STRIPES


@njit(parallel=PARALLEL, cache=CACHE)
def intensity_range(shade, ids, K):
    """(I_min, I_max) of I_c = K[id, c] shade over every channel of every surface pixel
    (ids >= 0), the products in shade's precision; (inf, -inf) when the frame has no
    surface pixel."""
    H, W = ids.shape
    lo = np.full(H, np.inf)
    hi = np.full(H, -np.inf)
    for t in prange(STRIPES):
        for row in range(t, H, STRIPES):
            a = np.inf
            b = -np.inf
            for col in range(W):
                pid = ids[row, col]
                if pid >= 0:
                    g = shade[row, col]
                    for c in range(3):
                        v = K[pid, c] * g
                        if v < a:
                            a = v
                        if v > b:
                            b = v
            lo[row] = a
            hi[row] = b
    return lo.min(), hi.max()


@njit(parallel=PARALLEL, cache=CACHE)
def to_levels(shade, ids, K, i_min, i_max, floor, rgb, ft):
    """L = floor + (255 - floor)(I - I_min)/(I_max - I_min), rounded, with I_c = K[id, c] shade,
    on surface pixels, in precision ft; background pixels (ids < 0) black.  A uniform frame
    (I_max = I_min) is at 255 when lit and at the floor when dark."""
    H, W = ids.shape
    zero = ft(0.0)
    lo = ft(i_min)
    span = ft(i_max) - lo
    fl = ft(floor)
    gain = (ft(255.0) - fl) / span if span > zero else zero
    flat = ft(255.0) if i_max > 0.0 else fl
    for t in prange(STRIPES):
        for row in range(t, H, STRIPES):
            for col in range(W):
                pid = ids[row, col]
                if pid < 0:
                    rgb[row, col, 0] = 0
                    rgb[row, col, 1] = 0
                    rgb[row, col, 2] = 0
                    continue
                g = shade[row, col]
                for c in range(3):
                    if span > zero:
                        L = fl + gain * (K[pid, c] * g - lo)
                    else:
                        L = flat
                    L = math.floor(L + 0.5)
                    if L < 0.0:
                        L = 0.0
                    elif L > 255.0:
                        L = 255.0
                    rgb[row, col, c] = np.uint8(L)


@njit(parallel=PARALLEL, cache=CACHE)
def resolve(samples, n, rgb):
    """rgb (H, W, 3) = the rounded mean of each pixel's n x n block of samples (nH, nW, 3)."""
    H, W = rgb.shape[0], rgb.shape[1]
    inv = 1.0 / (n * n)
    for t in prange(STRIPES):
        for row in range(t, H, STRIPES):
            for col in range(W):
                for c in range(3):
                    s = 0
                    for i in range(n):
                        for j in range(n):
                            s += samples[row * n + i, col * n + j, c]
                    rgb[row, col, c] = np.uint8(math.floor(s * inv + 0.5))


@njit(parallel=PARALLEL, cache=CACHE)
def finish(shade, inv_z, ids, K, lit, inv_unit2, unit, out_intensity, out_depth):
    """The Frame's float64 arrays in world units, in one pass: the raw diffuse value
    I_c = K[id, c] shade (in shade's precision) / unit^2 (0 on surfaces without a light, NaN
    on background) and the depth z_v = unit / (1/z_v) (inf on background)."""
    H, W = ids.shape
    for t in prange(STRIPES):
        for row in range(t, H, STRIPES):
            for col in range(W):
                if ids[row, col] < 0:
                    out_depth[row, col] = np.inf
                    for c in range(3):
                        out_intensity[row, col, c] = np.nan
                else:
                    out_depth[row, col] = unit / np.float64(inv_z[row, col])
                    pid = ids[row, col]
                    for c in range(3):
                        out_intensity[row, col, c] = (np.float64(K[pid, c] * shade[row, col]) * inv_unit2
                                                      if lit else 0.0)
