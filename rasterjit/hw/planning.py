"""Frame planning (PROTOCOL section 7.1): which pixels changed, and the RECT packets that carry them.

:func:`dirty_rects` covers the changed pixels with rectangles, :func:`plan_frame` turns a
frame into RECT payloads against the last frame the device acknowledged (the cheaper of
the changed rectangles and the whole frame), and :class:`FramePlan` hands those payloads
out one at a time, re-cutting what is left when the host changes its packet size in
the middle of a frame.  The pixel codings themselves are :mod:`rasterjit.hw.coding`'s.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from . import protocol as P
from .coding import code_blocks

__all__ = ["FramePlan", "dirty_rects", "plan_frame", "wire_size"]


@njit(cache=True)
def _changed_rects(a, b, band, gap, cols, out):
    """Numba core of :func:`dirty_rects` over ``a != b``; fills ``out[k] = (x, y, w, h)``
    and returns ``(k, changed pixels)``.  ``cols`` is scratch of ``a.shape[1]`` bools."""
    height, width = a.shape
    k = 0
    changed = 0
    for y0 in range(0, height, band):
        y1 = min(height, y0 + band)
        cols[:] = False
        for yy in range(y0, y1):
            for x in range(width):
                if a[yy, x] != b[yy, x]:
                    cols[x] = True
                    changed += 1
        band_start = k
        x = 0
        while x < width:
            while x < width and not cols[x]:     # next changed column of this band
                x += 1
            if x == width:
                break
            x0 = x
            last = x
            x += 1
            while x < width and x - last <= gap:
                if cols[x]:
                    last = x
                x += 1
            x1 = last + 1
            top, bottom = y1, y0
            for yy in range(y0, y1):
                for xx in range(x0, x1):
                    if a[yy, xx] != b[yy, xx]:
                        top = min(top, yy)
                        bottom = yy + 1
                        break
            merged = False
            for r in range(band_start):      # a rect above, ending where this one starts
                if out[r, 0] == x0 and out[r, 2] == x1 - x0 and out[r, 1] + out[r, 3] == top:
                    out[r, 3] = bottom - out[r, 1]
                    merged = True
                    break
            if not merged:
                out[k, 0], out[k, 1], out[k, 2], out[k, 3] = x0, top, x1 - x0, bottom - top
                k += 1
            x = x1
    return k, changed


@njit(cache=True)
def _changed_rect_array(a, b, band, gap):
    """``(rects, changed pixels)`` of ``a != b``: rects as an (n, 4) array of (x, y, w, h)."""
    height, width = a.shape
    out = np.empty(((height + band - 1) // band * (width // 2 + 1), 4), np.int64)
    k, changed = _changed_rects(a, b, band, gap, np.empty(width, np.bool_), out)
    return out[:k], changed


@njit(cache=True)
def _column_blocks(rects, col_max):
    """``rects`` cut into blocks at most ``col_max`` pixels wide (a raw row fits a packet)."""
    n = 0
    for i in range(rects.shape[0]):
        n += (rects[i, 2] + col_max - 1) // col_max
    blocks = np.empty((n, 4), np.int64)
    k = 0
    for i in range(rects.shape[0]):
        x, y, w, h = rects[i, 0], rects[i, 1], rects[i, 2], rects[i, 3]
        for cx in range(x, x + w, col_max):
            blocks[k, 0], blocks[k, 1], blocks[k, 2], blocks[k, 3] = cx, y, min(col_max, x + w - cx), h
            k += 1
    return blocks


@njit(cache=True)
def _delta_kernel(frame, reference, max_data, allow_qoi):
    """Changed rectangles of ``frame`` against ``reference``, coded, in one call:
    ``(rect count, changed pixels, code, strips)`` (see :func:`~rasterjit.hw.coding.code_blocks`)."""
    rects, changed = _changed_rect_array(frame, reference, 8, 12)
    code, strips = code_blocks(frame, _column_blocks(rects, max_data // 2), max_data, allow_qoi)
    return rects.shape[0], changed, code, strips


def dirty_rects(mask: np.ndarray, band: int = 8, gap: int = 12) -> list[tuple[int, int, int, int]]:
    """Rectangles ``(x, y, w, h)`` covering every True of ``mask`` (PROTOCOL section 7.1):
    column spans per band of rows (merged when less than ``gap`` columns apart), trimmed
    to their changed rows, joined with an equal-width rectangle right above."""
    mask = np.ascontiguousarray(mask, dtype=np.bool_)
    rects, _ = _changed_rect_array(mask, np.zeros_like(mask), band, gap)
    return [tuple(r) for r in rects.tolist()]


def plan_frame(frame: np.ndarray, reference: np.ndarray | None, max_payload: int,
               allow_qoi: bool = True) -> tuple[list[bytes], int, int]:
    """RECT payloads that turn ``reference`` (None: unknown panel) into ``frame``.

    Returns ``(payloads, rect count, changed pixels)``.  Each payload is at most
    ``max_payload`` bytes and the smaller of raw and qoi565; the update is the
    cheaper of the changed rectangles and the whole frame (PROTOCOL section 7)."""
    plan = FramePlan(frame, reference, max_payload, allow_qoi)
    return list(iter(plan.take, None)), plan.rects, plan.changed


class FramePlan:
    """The RECT payloads of one frame, made as they are taken (the first packet is on the
    wire while the rest are coded); :meth:`recut` re-codes what is left for another
    packet size, so the size can follow the line's error rate inside a frame."""

    def __init__(self, frame: np.ndarray, reference: np.ndarray | None, max_payload: int,
                 allow_qoi: bool) -> None:
        self.frame = frame
        self.allow_qoi = allow_qoi
        self.max_payload = max_payload
        max_data = max_payload - P.RECT_HEADER
        if reference is None:
            self.code, self.strips = _whole_frame(frame, max_data, allow_qoi)
            self.rects, self.changed, self.full = 1, frame.size, True
        else:
            nrects, changed, code, strips = _delta_kernel(frame, reference, max_data, allow_qoi)
            self.rects, self.changed, self.full = int(nrects), int(changed), False
            self.code, self.strips = code, strips
            if changed >= frame.size // 16:   # a large change: the whole frame may be cheaper
                full = _whole_frame(frame, max_data, allow_qoi)
                if _payload_cost(full[1]) < _payload_cost(strips):
                    self.code, self.strips, self.rects = full[0], full[1], 1
        self._next = 0

    def __len__(self) -> int:
        """Payloads not yet taken."""
        return self.strips.shape[0] - self._next

    def take(self) -> bytes | None:
        """The next RECT payload (None when all are taken)."""
        if self._next >= self.strips.shape[0]:
            return None
        x, y, w, h, coding, off, nbytes = self.strips[self._next].tolist()
        self._next += 1
        return P.rect_payload(x, y, w, h, coding, self.code[off:off + nbytes].tobytes())

    def recut(self, max_payload: int) -> None:
        """Re-code the payloads not yet taken into packets of at most ``max_payload`` bytes
        (strips one above the other in the same columns are joined first, so a larger size
        gives fewer packets, not only a smaller one more)."""
        if max_payload == self.max_payload or not len(self):
            self.max_payload = max_payload
            return
        self.max_payload = max_payload
        max_data = max_payload - P.RECT_HEADER
        left = _join_strips(np.ascontiguousarray(self.strips[self._next:, :4]))
        self.code, self.strips = code_blocks(self.frame, _column_blocks(left, max_data // 2),
                                             max_data, self.allow_qoi)
        self._next = 0


    def resplit(self, payload: bytes, max_payload: int) -> bytes:
        """A RECT ``payload`` already sent, re-coded for ``max_payload``: returns the payload
        of its first rows (to go again under the old sequence number); the rest go first
        among the payloads still to take.  Safe on the device: a RECT writes this frame's
        pixels, so a window written twice holds the same picture."""
        x, y, w, h, _ = P.parse_rect_header(payload)
        max_data = max_payload - P.RECT_HEADER
        blocks = _column_blocks(np.array([[x, y, w, h]], np.int64), max_data // 2)
        code, strips = code_blocks(self.frame, blocks, max_data, self.allow_qoi)
        first = strips[0].tolist()
        rest = strips[1:].copy()
        left = self.strips[self._next:].copy()
        left[:, 5] += code.shape[0]
        self.code = np.concatenate((code, self.code))
        self.strips = np.ascontiguousarray(np.concatenate((rest, left)))
        self._next = 0
        fx, fy, fw, fh, coding, off, nbytes = first
        return P.rect_payload(fx, fy, fw, fh, coding, code[off:off + nbytes].tobytes())


@njit(cache=True)
def _join_strips(blocks):
    """Blocks ``(x, y, w, h)`` with each one that continues the previous one downwards
    (same columns, next row) joined to it; order kept."""
    out = np.empty_like(blocks)
    k = 0
    for i in range(blocks.shape[0]):
        if (k and out[k - 1, 0] == blocks[i, 0] and out[k - 1, 2] == blocks[i, 2]
                and out[k - 1, 1] + out[k - 1, 3] == blocks[i, 1]):
            out[k - 1, 3] += blocks[i, 3]
        else:
            out[k] = blocks[i]
            k += 1
    return np.ascontiguousarray(out[:k])


def _whole_frame(frame: np.ndarray, max_data: int, allow_qoi: bool) -> tuple[np.ndarray, np.ndarray]:
    whole = np.array([[0, 0, frame.shape[1], frame.shape[0]]], np.int64)
    return code_blocks(frame, _column_blocks(whole, max_data // 2), max_data, allow_qoi)


def _payload_cost(strips: np.ndarray) -> int:
    """Approximate wire bytes: payload, header, CRC, COBS code bytes, delimiter."""
    n = strips[:, 6] + P.RECT_HEADER
    return int((n + 9 + n // 254).sum())


def wire_size(ptype: int, payload: bytes) -> int:
    """Bytes on the wire for one packet (COBS, delimiter, header, CRC)."""
    return len(P.frame(P.build_body(ptype, 0, payload)))
