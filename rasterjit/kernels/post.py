"""The seed's post-processing (April 20) as kernels: the frame's range of raw diffuse
values [I_min, I_max] (found by rasterize) mapped linearly onto [floor, 255] (8 bits a
primary); the resolve of a supersampled picture (the mean of each pixel's samples); and the
Frame's ids, intensity and depth arrays, made from a pass's polygon-index buffer when read."""
import math

import numpy as np
from numba import njit, prange
from numba import uint64 as U

from ._config import CACHE, ERRORS, WORKERS, borrow, helper, parallel_kernel
from .raster import copy_into, depth_row, marks_len, row_runs


@parallel_kernel(error_model=ERRORS)
def to_levels(face, shade, runs, poly_id, K, i_min, i_max, floor, rgb, workers):
    """L = floor + (255 - floor)(I - I_min)/(I_max - I_min), rounded, with I_c = K[id, c] shade
    on surface pixels, in the precision of shade and K; background pixels (face < 0) black.
    ``face``, ``shade`` and ``runs`` are rasterize's: the visible polygon and the diffuse
    factor (0 in shadow) of every pixel, and the rows' runs (raster.Runs; a row without them
    kept is walked again).  A uniform frame (I_max = I_min) is at 255 when lit and at the floor when
    dark.  Worker t of ``workers`` (one a thread) does rows t, t + workers, ...."""
    H, W = face.shape
    ft = shade.dtype.type   # not an argument: a type passed from Python costs ~4 us a call
    zero = ft(0.0)
    lo = ft(i_min)
    span = ft(i_max) - lo
    fl = ft(floor)
    gain = (ft(255.0) - fl) / span if span > zero else zero
    flat = _level(ft(255.0) if i_max > 0.0 else fl)
    graded = span > zero
    out = rgb.reshape(-1)
    nw = max(1, workers)   # each worker has its rows and its row buffers
    rs_t = np.empty((nw, W + 1), np.int64)
    rf_t = np.empty((nw, W), face.dtype)
    lv_t = np.empty((nw, 3 * W), np.uint8)   # a row's levels, in cache until copied out
    mk_t = np.empty((nw, marks_len(W)), np.uint8)   # row_runs' change marks
    for t in prange(nw):
        # borrowed (kernels._config.borrow): the per-row helpers pay no reference counts
        face_, shade_, runs_, poly_id_, K_, out_, rs_w, rf_w, lv, mk = borrow(
            (face, shade, runs, poly_id, K, out, rs_t[t], rf_t[t], lv_t[t], mk_t[t]))
        for row in range(t, H, nw):
            n_runs = runs_.count[row]
            if n_runs > 0:
                rs, rf = runs_.start[row], runs_.poly[row]
            else:
                rs, rf = rs_w, rf_w
                n_runs = row_runs(face_[row], rs, rf, mk)
            _levels_row(lv, rs, rf, n_runs, shade_[row], poly_id_, K_, graded, fl, gain, lo, flat)
            copy_into(out_, 3 * W * row, lv, 0, 3 * W)


@helper()
def _levels_row(lv, rs, rf, n_runs, shr, poly_id, K, graded, fl, gain, lo, flat):
    """One row's levels into lv (3 bytes a pixel), run by run: black on background, flat
    where the frame is uniform (not graded), else fl + gain (K_c shade - lo) rounded."""
    for k in range(n_runs):
        f = rf[k]
        c0 = rs[k]
        c1 = rs[k + 1]
        if f < 0:
            lv[3 * c0:3 * c1] = 0
        elif graded:
            pid = poly_id[f]
            _levels_run(lv, shr, c0, c1, K[pid, 0], K[pid, 1], K[pid, 2], fl, gain, lo)
        else:
            lv[3 * c0:3 * c1] = flat


@helper()
def _levels_run(lv, shr, c0, c1, k0, k1, k2, fl, gain, lo):
    """The levels of columns c0:c1 of a row (one polygon, reflectivity (k0, k1, k2)) into the
    row buffer lv (3 bytes a pixel).  A grey surface (k0 = k1 = k2) has one level a pixel for
    all three primaries, and a primary that reflects nothing (k = 0: K_c shade = 0, shades
    being finite) one level for the whole run, so most surfaces compute one level a pixel."""
    zero = fl - fl   # 0 in the precision of the arithmetic
    if k0 == k1 and k1 == k2:
        for c in range(U(c0), U(c1)):   # unsigned: no negative-index test (see raster)
            L = _level(fl + gain * (k0 * shr[c] - lo))
            o = U(3) * c
            lv[o] = L
            lv[o + U(1)] = L
            lv[o + U(2)] = L
        return
    dark = _level(fl + gain * (zero - lo))
    if k1 == 0.0 and k2 == 0.0:
        _one_primary(lv, shr, c0, c1, k0, U(0), dark, fl, gain, lo)
    elif k0 == 0.0 and k2 == 0.0:
        _one_primary(lv, shr, c0, c1, k1, U(1), dark, fl, gain, lo)
    elif k0 == 0.0 and k1 == 0.0:
        _one_primary(lv, shr, c0, c1, k2, U(2), dark, fl, gain, lo)
    else:
        for c in range(U(c0), U(c1)):
            g = shr[c]
            o = U(3) * c
            lv[o] = _level(fl + gain * (k0 * g - lo))
            lv[o + U(1)] = _level(fl + gain * (k1 * g - lo))
            lv[o + U(2)] = _level(fl + gain * (k2 * g - lo))


@helper()
def _one_primary(lv, shr, c0, c1, k, p, dark, fl, gain, lo):
    """Levels of a run whose reflectivity is k in primary p and 0 in the others (at `dark`)."""
    lv[3 * c0:3 * c1] = dark
    for c in range(U(c0), U(c1)):
        lv[U(3) * c + p] = _level(fl + gain * (k * shr[c] - lo))


@njit(cache=CACHE, inline="always", error_model=ERRORS)
def _level(L):
    """A level rounded half up and clamped to 0..255."""
    L = math.floor(L + 0.5)
    if L < 0.0:
        L = 0.0
    elif L > 255.0:
        L = 255.0
    return np.uint8(L)


@parallel_kernel(error_model=ERRORS)
def resolve(samples, n, rgb, workers=WORKERS):
    """rgb (H, W, 3) = the rounded mean of each pixel's n x n block of samples (nH, nW, 3);
    worker t of ``workers`` does rows t, t + workers, ... (kernels._config.WORKERS)."""
    H, W = rgb.shape[0], rgb.shape[1]
    inv = 1.0 / (n * n)
    nw = max(1, workers)
    for t in prange(nw):
        for row in range(t, H, nw):
            for col in range(W):
                for c in range(3):
                    s = 0
                    for i in range(n):
                        for j in range(n):
                            s += samples[row * n + i, col * n + j, c]
                    rgb[row, col, c] = np.uint8(math.floor(s * inv + 0.5))


@parallel_kernel(error_model=ERRORS)
def finish(face, shade, plane, poly_id, lit, K, inv_unit2, unit, out_intensity, out_depth,
           workers=WORKERS):
    """The Frame's float arrays from a pass's buffers, in one pass: the raw diffuse value
    I_c = K[id, c] shade (in the pass's precision ft, the planes') / unit^2 in float64 world
    units (0 on surfaces without a light, NaN on background) and the depth z_v = unit / (1/z_v), 1/z_v from the visible
    polygon's plane as rasterize computed it (inf on background).  Worker t of ``workers``
    does rows t, t + workers, ...."""
    H, W = face.shape
    ft = plane.dtype.type
    half = ft(0.5)
    nw = max(1, workers)
    for t in prange(nw):
        for row in range(t, H, nw):
            yc = ft(row) + half
            for col in range(W):
                f = face[row, col]
                if f < 0:
                    out_depth[row, col] = np.inf
                    for c in range(3):
                        out_intensity[row, col, c] = np.nan
                    continue
                pid = poly_id[f]
                A, B = depth_row(plane, f, yc)
                out_depth[row, col] = unit / np.float64(A * (ft(np.int32(col)) + half) + B)
                for c in range(3):
                    out_intensity[row, col, c] = (np.float64(K[pid, c] * shade[row, col]) * inv_unit2
                                                  if lit else 0.0)


@parallel_kernel(error_model=ERRORS)
def ids_of(face, poly_id, out_ids, workers=WORKERS):
    """Frame.ids from a pass's ``face`` buffer: poly_id of the visible polygon, -1 on
    background.  Worker t of ``workers`` does rows t, t + workers, ...."""
    H, W = face.shape
    nw = max(1, workers)
    for t in prange(nw):
        for row in range(t, H, nw):
            for col in range(W):
                f = face[row, col]
                out_ids[row, col] = poly_id[f] if f >= 0 else -1
