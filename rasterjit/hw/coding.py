"""Pixel codings of a RECT packet (PROTOCOL section 6) and the host's packetiser.

* raw: RGB565 big-endian, two bytes a pixel, exactly ``w*h`` pixels.
* qoi565: a QOI-like byte code over RGB565 (index, small diff, luma diff, runs,
  literal) that a Cortex-M decodes on the fly with 131 bytes of state (a
  64-entry table of previous pixels and the last pixel); the state is reset at
  the start of every packet so each packet stands alone.

:func:`code_blocks` cuts rectangles into packets of at most ``max_data`` bytes of
pixel data, each a self-contained window, and keeps per packet the smaller of
the two codings.
"""
from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["qoi_encode", "qoi_decode", "code_blocks",
           "QOI_OK", "QOI_OVERRUN", "QOI_UNDERRUN", "QOI_TRUNCATED"]

QOI_OK, QOI_OVERRUN, QOI_UNDERRUN, QOI_TRUNCATED = 0, 1, 2, 3
_MAX_RUN_SHORT = 62
_MAX_RUN_LONG = 318


@njit(cache=True, inline="always")
def _hash(px):
    return (((px >> 11) & 31) * 3 + ((px >> 5) & 63) * 5 + (px & 31) * 7) & 63


@njit(cache=True)
def _run_bytes(run):
    """Bytes that flushing a pending run of ``run`` pixels costs."""
    n = 0
    while run > 0:
        if run > _MAX_RUN_SHORT:
            k = min(run, _MAX_RUN_LONG)
            n += 2
        else:
            k = run
            n += 1
        run -= k
    return n


@njit(cache=True)
def _flush_run(run, out, o):
    while run > 0:
        if run > _MAX_RUN_SHORT:
            k = min(run, _MAX_RUN_LONG)
            out[o] = 0xFF
            out[o + 1] = k - 63
            o += 2
        else:
            k = run
            out[o] = 0xC0 | (k - 1)
            o += 1
        run -= k
    return o


@njit(cache=True)
def _encode_pixel(px, prev, table, out, o):
    """Append the op for one pixel that differs from ``prev``; return the new offset."""
    h = _hash(px)
    if table[h] == px:
        out[o] = h
        return o + 1
    table[h] = px
    r, g, b = (px >> 11) & 31, (px >> 5) & 63, px & 31
    pr, pg, pb = (prev >> 11) & 31, (prev >> 5) & 63, prev & 31
    dr = ((r - pr + 16) & 31) - 16
    dg = ((g - pg + 32) & 63) - 32
    db = ((b - pb + 16) & 31) - 16
    if -2 <= dr <= 1 and -2 <= dg <= 1 and -2 <= db <= 1:
        out[o] = 0x40 | ((dr + 2) << 4) | ((dg + 2) << 2) | (db + 2)
        return o + 1
    half = (dg + 32) // 2 - 16
    ddr = dr - half
    ddb = db - half
    if -8 <= ddr <= 7 and -8 <= ddb <= 7:
        out[o] = 0x80 | (dg + 32)
        out[o + 1] = ((ddr + 8) << 4) | (ddb + 8)
        return o + 2
    out[o] = 0xFE
    out[o + 1] = px >> 8
    out[o + 2] = px & 0xFF
    return o + 3


@njit(cache=True)
def _encode_run_of(pix, start, stop, prev, run, table, out, o):
    """Encode ``pix[start:stop]`` continuing the state; returns ``(o, prev, run)``."""
    for i in range(start, stop):
        px = np.int64(pix[i])
        if px == prev:
            run += 1
            continue
        if run:
            o = _flush_run(run, out, o)
            run = 0
        o = _encode_pixel(px, prev, table, out, o)
        prev = px
    return o, prev, run


@njit(cache=True)
def _qoi_encode(pix, out):
    table = np.zeros(64, np.int64)
    o, prev, run = _encode_run_of(pix, 0, pix.size, np.int64(0), 0, table, out, 0)
    return _flush_run(run, out, o)


def qoi_encode(pixels: np.ndarray) -> bytes:
    """qoi565 code of a run of RGB565 pixels (PROTOCOL section 6.2)."""
    pix = np.ascontiguousarray(pixels, dtype=np.uint16).ravel()
    out = np.empty(pix.size * 3 + 2, np.uint8)
    return out[:_qoi_encode(pix, out)].tobytes()


@njit(cache=True)
def _qoi_decode(data, out):
    """Decode into ``out``; returns ``(status, pixels written)``; never writes past ``out``."""
    table = np.zeros(64, np.int64)
    prev = 0
    n = out.size
    j = 0
    i = 0
    m = data.size
    while i < m:
        op = np.int64(data[i])
        i += 1
        run = 1
        if op < 0x40:
            px = table[op]
        elif op < 0x80:
            r = ((prev >> 11) + ((op >> 4) & 3) - 2) & 31
            g = (((prev >> 5) & 63) + ((op >> 2) & 3) - 2) & 63
            b = ((prev & 31) + (op & 3) - 2) & 31
            px = (r << 11) | (g << 5) | b
        elif op < 0xC0:
            if i >= m:
                return QOI_TRUNCATED, j
            nb = np.int64(data[i])
            i += 1
            dg = (op & 63) - 32
            half = (dg + 32) // 2 - 16
            r = ((prev >> 11) + half + (nb >> 4) - 8) & 31
            g = (((prev >> 5) & 63) + dg) & 63
            b = ((prev & 31) + half + (nb & 15) - 8) & 31
            px = (r << 11) | (g << 5) | b
        elif op < 0xFE:
            px = prev
            run = (op & 63) + 1
        elif op == 0xFE:
            if i + 1 >= m:
                return QOI_TRUNCATED, j
            px = (np.int64(data[i]) << 8) | np.int64(data[i + 1])
            i += 2
        else:
            if i >= m:
                return QOI_TRUNCATED, j
            px = prev
            run = np.int64(data[i]) + 63
            i += 1
        if j + run > n:
            return QOI_OVERRUN, j
        for _ in range(run):
            out[j] = px
            j += 1
        table[_hash(px)] = px
        prev = px
    if j < n:
        return QOI_UNDERRUN, j
    return QOI_OK, j


def qoi_decode(data: bytes, npixels: int) -> tuple[np.ndarray, int]:
    """Decode exactly ``npixels``; returns ``(pixels, status)`` (status QOI_OK or the error)."""
    out = np.zeros(npixels, np.uint16)
    status, _ = _qoi_decode(np.frombuffer(data, np.uint8), out)
    return out, int(status)


@njit(cache=True)
def _split_rows(img, max_data, allow_qoi, out, strips):
    """Greedy strips of whole rows whose qoi565 code (raw only: raw code) fits ``max_data``;
    a strip keeps the smaller coding.

    ``strips[k] = (row0, nrows, coding, offset, nbytes)``; returns the count."""
    h, w = img.shape
    flat = img.ravel()
    table = np.zeros(64, np.int64)
    saved = np.zeros(64, np.int64)
    k = 0
    o = 0
    row = 0
    while row < h:
        table[:] = 0
        start = o
        prev = np.int64(0)
        run = 0
        rows = 0
        while allow_qoi and row + rows < h:
            saved[:] = table
            o2, prev2, run2 = _encode_run_of(flat, (row + rows) * w, (row + rows + 1) * w,
                                             prev, run, table, out, o)
            if o2 - start + _run_bytes(run2) > max_data:
                table[:] = saved
                break
            o, prev, run, rows = o2, prev2, run2, rows + 1
        if rows == 0:   # raw: as many whole rows as fit (at least one: the caller sees to it)
            rows = min(h - row, max(1, max_data // (2 * w)))
            coding = 0
            o = start
        else:
            o = _flush_run(run, out, o)
            coding = 1 if o - start < rows * w * 2 else 0
        if coding == 0:
            o = start
            for i in range(row * w, (row + rows) * w):
                out[o] = flat[i] >> 8
                out[o + 1] = flat[i] & 0xFF
                o += 2
        strips[k, 0] = row
        strips[k, 1] = rows
        strips[k, 2] = coding
        strips[k, 3] = start
        strips[k, 4] = o - start
        k += 1
        row += rows
    return k


@njit(cache=True)
def code_blocks(frame, blocks, max_data, allow_qoi):
    """Cut blocks ``(x, y, w, h)`` of a (H, W) RGB565 frame into packets of whole rows
    whose code fits ``max_data`` bytes, each the smaller of qoi565 and raw (raw only
    when not ``allow_qoi``).

    Returns ``(code, strips)``: ``strips[k] = (x, y, w, nrows, coding, offset, nbytes)``
    and the packet's pixel data is ``code[offset:offset + nbytes]``.  The caller keeps
    every block inside the frame with ``w * 2 <= max_data`` (a raw row always fits;
    PROTOCOL section 7)."""
    size = 8
    nrows = 0
    for i in range(blocks.shape[0]):
        size += blocks[i, 2] * blocks[i, 3] * 3 + 8 * blocks[i, 3] + 8
        nrows += blocks[i, 3]
    out = np.empty(size, np.uint8)
    strips = np.empty((nrows, 7), np.int64)
    rows = np.empty((frame.shape[0], 5), np.int64)
    k = 0
    o = 0
    for i in range(blocks.shape[0]):
        x, y, w, h = blocks[i, 0], blocks[i, 1], blocks[i, 2], blocks[i, 3]
        img = np.ascontiguousarray(frame[y:y + h, x:x + w])
        n = _split_rows(img, max_data, allow_qoi, out[o:], rows)
        end = o
        for j in range(n):
            strips[k, 0] = x
            strips[k, 1] = y + rows[j, 0]
            strips[k, 2] = w
            strips[k, 3] = rows[j, 1]
            strips[k, 4] = rows[j, 2]
            strips[k, 5] = o + rows[j, 3]
            strips[k, 6] = rows[j, 4]
            end = max(end, strips[k, 5] + strips[k, 6])
            k += 1
        o = end
    return out, strips[:k]
