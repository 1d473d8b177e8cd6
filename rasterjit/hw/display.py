"""The host driver: :class:`Display` sends frames to a board over any pyserial URL.

``Display(url)`` opens the link with :func:`serial.serial_for_url`
(``/dev/ttyUSB0``, ``/dev/ttyACM0``, ``socket://host:port``, ``rfc2217://...``),
handshakes (PROTOCOL section 4.1), and :meth:`Display.show` sends only what
changed since the last frame the device acknowledged, as RECT packets in a
credit window with selective retransmission (PROTOCOL section 5), then blocks
until the device reports the end-of-frame.  Every wait has a deadline; a link
that makes no progress for ``timeout`` seconds raises :class:`LinkTimeout`.
"""
from __future__ import annotations

import os
import struct
import time
from collections import deque
from dataclasses import asdict, dataclass
from typing import Any, Iterator

import numpy as np

from . import protocol as P
from numba import njit

from .coding import code_blocks
from ..color import rgb888_to_rgb565

__all__ = ["Display", "FrameStats", "LinkError", "LinkTimeout", "DeviceRejected", "FrameError",
           "to_rgb565", "dirty_rects", "plan_frame", "wire_size"]


class LinkError(RuntimeError):
    """The link failed (device gone, protocol mismatch, too many resets)."""


class LinkTimeout(LinkError):
    """The device did not answer within the timeout."""


class DeviceRejected(LinkError):
    """The device refused a packet whose CRC was good (a host/device mismatch)."""


class FrameError(ValueError):
    """The frame handed to :meth:`Display.show` is not a picture for this panel."""


@dataclass
class FrameStats:
    """What one :meth:`Display.show` cost (all counts include retransmissions)."""

    frame: int = 0
    wire_bytes: int = 0
    packets: int = 0
    retransmits: int = 0
    naks: int = 0
    timeouts: int = 0
    resets: int = 0
    rects: int = 0
    changed_pixels: int = 0
    raw_bytes: int = 0
    full: bool = False
    seconds: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        """The statistics as a plain dict (for JSON)."""
        return asdict(self)


def to_rgb565(frame: Any) -> np.ndarray:
    """A frame (``rgb565()`` object, (H, W) uint16 or (H, W, 3) uint8 array) as (H, W) uint16."""
    if hasattr(frame, "rgb565") and callable(frame.rgb565):
        frame = frame.rgb565()
    a = np.asarray(frame)
    if a.ndim == 2 and a.dtype == np.uint16:
        return np.ascontiguousarray(a)
    if a.ndim == 3 and a.shape[2] == 3 and a.dtype == np.uint8:
        return rgb888_to_rgb565(a)
    raise FrameError(f"a frame must be an (H, W) uint16 RGB565 array, an (H, W, 3) uint8 RGB array "
                     f"or have rgb565(); got {a.dtype} array of shape {a.shape}")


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
    payloads, rects, changed = _plan_lazily(frame, reference, max_payload, allow_qoi)
    return list(payloads), rects, changed


def _plan_lazily(frame: np.ndarray, reference: np.ndarray | None, max_payload: int,
                 allow_qoi: bool) -> tuple[Iterator[bytes], int, int]:
    """:func:`plan_frame` with the payloads made as they are taken, so the first packet
    can be on the wire while the rest are made."""
    max_data = max_payload - P.RECT_HEADER
    if reference is None:
        return _payloads_of(*_whole_frame(frame, max_data, allow_qoi)), 1, frame.size
    nrects, changed, *delta = _delta_kernel(frame, reference, max_data, allow_qoi)
    if changed >= frame.size // 16:   # a large change: the whole frame may be cheaper
        full = _whole_frame(frame, max_data, allow_qoi)
        if _payload_cost(full[1]) < _payload_cost(delta[1]):
            return _payloads_of(*full), 1, int(changed)
    return _payloads_of(*delta), int(nrects), int(changed)


def _whole_frame(frame: np.ndarray, max_data: int, allow_qoi: bool) -> tuple[np.ndarray, np.ndarray]:
    whole = np.array([[0, 0, frame.shape[1], frame.shape[0]]], np.int64)
    return code_blocks(frame, _column_blocks(whole, max_data // 2), max_data, allow_qoi)


def _payload_cost(strips: np.ndarray) -> int:
    """Approximate wire bytes: payload, header, CRC, COBS code bytes, delimiter."""
    n = strips[:, 6] + P.RECT_HEADER
    return int((n + 9 + n // 254).sum())


def _payloads_of(code: np.ndarray, strips: np.ndarray) -> Iterator[bytes]:
    for x, y, w, h, coding, off, nbytes in strips.tolist():
        yield P.rect_payload(x, y, w, h, coding, code[off:off + nbytes].tobytes())


def wire_size(ptype: int, payload: bytes) -> int:
    """Bytes on the wire for one packet (COBS, delimiter, header, CRC)."""
    return len(P.frame(P.build_body(ptype, 0, payload)))


_POLL = 0.01   # serial read timeout; _receive loops until its own deadline


class _Queue:
    """The packets of one frame still to send: RECTs coded when taken, then the EOF."""

    def __init__(self, payloads: Iterator[bytes], eof: bytes) -> None:
        self._payloads = payloads
        self._eof: bytes | None = eof

    def __bool__(self) -> bool:
        return self._eof is not None

    def popleft(self) -> tuple[int, bytes]:
        payload = next(self._payloads, None)
        if payload is not None:
            return P.T_RECT, payload
        if self._eof is None:
            raise IndexError("no packets left")
        eof, self._eof = self._eof, None
        return P.T_EOF, eof


class _Reset(Exception):
    """Internal: the device rebooted (HELLO or a new boot id)."""


@dataclass
class _Inflight:
    ptype: int
    payload: bytes
    wire: bytes
    order: int
    sent_at: float
    tries: int = 1


class Display:
    """A board with an ST7735 panel on the other end of a serial link (PROTOCOL 4-7)."""

    def __init__(self, url: str, *, baudrate: int = 921600, timeout: float = 5.0,
                 packet_size: int | None = None, codings: str = "auto", serial: Any = None) -> None:
        if timeout <= 0:
            raise ValueError(f"timeout must be > 0 s, got {timeout}")
        if codings not in ("auto", "raw"):
            raise ValueError(f"codings must be 'auto' or 'raw', got {codings!r}")
        if packet_size is not None and not 64 <= packet_size <= 65000:
            raise ValueError(f"packet size must be 64..65000 bytes, got {packet_size}")
        self.url = url
        self.timeout = timeout
        self.allow_qoi = codings == "auto"
        self._fixed_packet = packet_size
        self.ser = serial if serial is not None else _open(url, baudrate, timeout)
        self._splitter = P.FrameSplitter()
        self._next_seq = 0
        self._order = 0
        self._frame_id = 0
        self._frames_done = 0
        self._outstanding: deque[tuple[int, int]] = deque()   # (seq, order) not yet answered
        self._srtt: float | None = None
        self._rttvar = 0.0
        self._rto = 1.0
        self.reference: np.ndarray | None = None
        self.totals = FrameStats()
        self.frames = 0
        try:
            self._handshake()
        except BaseException:
            self.ser.close()
            raise
        self.packet_size = self._initial_packet_size()
        _plan_lazily(np.zeros((1, 1), np.uint16), np.ones((1, 1), np.uint16), 64, True)   # load the JIT code

    # -- public -------------------------------------------------------------
    @property
    def width(self) -> int:
        """Panel width in pixels, as the device reported it."""
        return self.hello.width

    @property
    def height(self) -> int:
        """Panel height in pixels, as the device reported it."""
        return self.hello.height

    def show(self, frame: Any) -> FrameStats:
        """Put ``frame`` on the panel; returns when the device reports it complete."""
        px = to_rgb565(frame)
        if px.shape != (self.height, self.width):
            raise FrameError(f"frame is {px.shape[1]}x{px.shape[0]} but the panel is {self.width}x{self.height}")
        stats = FrameStats(raw_bytes=px.size * 2)
        t0 = time.monotonic()
        try:
            self._show(px, stats)
        except BaseException:
            self.reference = None   # the panel holds an unknown mix now
            raise
        finally:
            stats.seconds = time.monotonic() - t0
            self._accumulate(stats)
        self.reference = px.copy()
        self._adapt_packet_size(stats)
        return stats

    def close(self) -> None:
        """Close the serial port."""
        self.ser.close()

    def __enter__(self) -> "Display":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- handshake ------------------------------------------------------------
    def _handshake(self) -> None:
        """SYNC until a HELLO carries our nonce (PROTOCOL section 4.1)."""
        nonce = int.from_bytes(os.urandom(4), "little")
        deadline = time.monotonic() + self.timeout
        self.ser.reset_input_buffer()
        while time.monotonic() < deadline:
            self._write(P.frame(P.build_body(P.T_SYNC, 0, P.sync_payload(nonce, self._next_seq))))
            answer_by = min(deadline, time.monotonic() + 0.25)
            while time.monotonic() < answer_by:
                for ptype, _, payload in self._receive(answer_by):
                    hello = _hello_or_none(ptype, payload)
                    if hello is not None and hello.nonce == nonce and not hello.booted:
                        return self._accept(hello)
        raise LinkTimeout(f"no handshake from the device at {self.url} within {self.timeout:g} s "
                          f"(is the board or the emulator running, and the baud rate right?)")

    def _accept(self, hello: P.Hello) -> None:
        if hello.version != P.VERSION:
            raise LinkError(f"device at {self.url} speaks protocol version {hello.version}, "
                            f"this host speaks {P.VERSION}")
        if hello.pixel_format != P.PIXFMT_RGB565:
            raise LinkError(f"device pixel format 0x{hello.pixel_format:02x} is not RGB565 (0x05)")
        self.hello = hello
        self.window = min(hello.credits, P.MAX_WINDOW)
        if not hello.codings & 2:
            self.allow_qoi = False

    def _initial_packet_size(self) -> int:
        """The device's maximum, or the caller's fixed size if that is smaller."""
        top = self.hello.max_payload
        return top if self._fixed_packet is None else min(self._fixed_packet, top)

    def _adapt_packet_size(self, s: FrameStats) -> None:
        """Shorter packets on a lossy link, back up to the device's maximum on a clean one."""
        if self._fixed_packet is not None or not s.packets:
            return
        lossy = s.retransmits / s.packets
        if lossy > 0.2:
            self.packet_size = max(96, self.packet_size // 2)
        elif lossy == 0:
            self.packet_size = min(self.hello.max_payload, self.packet_size * 2)

    # -- one frame --------------------------------------------------------------
    def _show(self, px: np.ndarray, stats: FrameStats) -> None:
        resets_left = 8
        while True:
            self._frame_id = (self._frame_id + 1) & 0xFFFFFFFF or 1
            payloads, stats.rects, stats.changed_pixels = _plan_lazily(
                px, self.reference, self.packet_size, self.allow_qoi)
            stats.full = self.reference is None
            stats.frame = self._frame_id
            packets = _Queue(payloads, struct.pack("<I", self._frame_id))
            try:
                return self._transfer(packets, stats)
            except _Reset:
                stats.resets += 1
                resets_left -= 1
                if not resets_left:
                    raise LinkError(f"device at {self.url} keeps resetting (8 resets during one frame)")
                self.reference = None
                self._handshake()
                self._outstanding.clear()

    def _transfer(self, packets: list[tuple[int, bytes]], stats: FrameStats) -> None:
        """Selective repeat in a credit window until the device reports the frame done."""
        queue = packets
        inflight: dict[int, _Inflight] = {}
        retx: deque[int] = deque()
        last_progress = time.monotonic()
        done = False
        while not done:
            self._send_ready(queue, inflight, retx, stats)
            deadline = self._wait_deadline(inflight)
            responses = self._receive(deadline)
            now = time.monotonic()
            if not responses:
                if now - last_progress > self.timeout:
                    raise LinkTimeout(f"device at {self.url} acknowledged nothing for {self.timeout:g} s "
                                      f"({len(inflight)} packets unacknowledged, {stats.retransmits} retransmits)")
                self._on_timeout(inflight, retx, stats, now)
                continue
            for ptype, _, payload in responses:
                if self._on_response(ptype, payload, inflight, retx, stats):
                    last_progress = time.monotonic()
            done = not queue and not inflight and self._frames_done == self._frame_id

    def _send_ready(self, queue, inflight, retx, stats: FrameStats) -> None:
        """Resend what was lost (one write), then fill the credit window, writing each new
        packet as soon as it is coded, so the link is busy while the next one is made."""
        out: list[bytes] = []
        while retx:
            seq = retx.popleft()
            if seq in inflight:
                out.append(self._send(seq, inflight[seq], stats, again=True))
        if out:
            self._write(b"".join(out))
        while queue and len(inflight) < self.window and self._in_window(inflight):
            ptype, payload = queue.popleft()
            seq = self._next_seq
            self._next_seq = (seq + 1) & 0xFFFF
            item = _Inflight(ptype, payload, P.frame(P.build_body(ptype, seq, payload)), 0, 0.0, 0)
            inflight[seq] = item
            self._write(self._send(seq, item, stats, again=False))

    def _in_window(self, inflight: dict[int, _Inflight]) -> bool:
        if not inflight:
            return True
        oldest = min(inflight, key=lambda s: (s - self._next_seq) & 0xFFFF)
        return (self._next_seq - oldest) & 0xFFFF < self.window

    def _send(self, seq: int, item: _Inflight, stats: FrameStats, again: bool) -> bytes:
        """Account for one (re)transmission; returns its wire bytes."""
        self._order += 1
        item.order = self._order
        self._outstanding.append((seq, self._order))
        item.sent_at = time.monotonic()
        item.tries += 1
        if item.tries > 64:
            raise LinkError(f"packet {seq} to {self.url} was lost 64 times; giving up")
        stats.wire_bytes += len(item.wire)
        stats.packets += 1
        stats.retransmits += again
        return item.wire

    def _wait_deadline(self, inflight: dict[int, _Inflight]) -> float:
        if not inflight:
            return time.monotonic() + self._rto
        return min(i.sent_at for i in inflight.values()) + self._rto

    def _on_timeout(self, inflight, retx, stats: FrameStats, now: float) -> None:
        """RTO expired: resend what is overdue (oldest first) and back off."""
        stats.timeouts += 1
        self._outstanding.clear()   # what is still out is lost or answered: match afresh
        overdue = sorted((i.order, s) for s, i in inflight.items()
                         if now - i.sent_at >= self._rto * 0.99 and s not in retx)
        retx.extend(s for _, s in overdue)
        self._rto = min(2.0, self._rto * 2)

    def _on_response(self, ptype: int, payload: bytes, inflight, retx, stats: FrameStats) -> bool:
        """Handle one packet from the device; True if it acknowledged something new."""
        if ptype == P.T_HELLO:
            hello = _hello_or_none(ptype, payload)
            if hello is not None and (hello.booted or hello.boot_id != self.hello.boot_id):
                raise _Reset()
            return False
        if ptype not in (P.T_ACK, P.T_NAK):
            return False
        try:
            ack = P.parse_ack(payload)
        except P.PacketError:
            return False   # a good CRC around a bad length: not from a device of this version
        if ack.boot_id != self.hello.boot_id:
            raise _Reset()
        if ptype == P.T_NAK:
            stats.naks += 1
            self._check_rejection(ack, inflight)
        self._frames_done = ack.frames_done
        progress = self._drop_acked(ack, inflight)
        if ptype == P.T_ACK or ack.extra > 3:
            self._answered(ack.seq, inflight, retx)
        else:                                   # reasons 1-3: the oldest transmission was damaged
            self._answered(None, inflight, retx)
        return progress

    def _check_rejection(self, ack: P.Ack, inflight) -> None:
        if ack.seq != P.NO_SEQ and ack.extra in (4, 5, 6, 8) and ack.seq in inflight:
            raise DeviceRejected(f"device at {self.url} rejected packet {ack.seq}: "
                                 f"{P.REASONS.get(ack.extra, 'reason %d' % ack.extra)}")

    def _drop_acked(self, ack: P.Ack, inflight) -> bool:
        now = time.monotonic()
        done = [s for s in inflight if ack.received(s)]
        for s in done:
            item = inflight.pop(s)
            if item.tries == 1:
                self._rtt_sample(now - item.sent_at)
        if done:
            self._rto = self._base_rto()   # progress ends any backoff
        return bool(done)

    def _base_rto(self) -> float:
        if self._srtt is None:
            return 1.0
        return min(2.0, max(0.03, self._srtt + 4 * self._rttvar))

    def _answered(self, seq: int | None, inflight, retx) -> None:
        """Match an answer to the transmission it answers (the link is FIFO, one answer per
        frame; PROTOCOL 7.3): transmissions before it drew no answer and were lost, a
        NAK for damage (``seq`` None) answers the oldest one.  Resend those now."""
        out = self._outstanding
        if seq is not None and not any(s == seq for s, _ in out):
            return   # an answer to a transmission already written off
        while out:
            s, order = out.popleft()
            if seq is not None and s == seq:
                return
            item = inflight.get(s)
            if item is not None and item.order == order and s not in retx:
                retx.append(s)   # its latest transmission is lost or damaged
            if seq is None:
                return

    def _rtt_sample(self, rtt: float) -> None:
        if self._srtt is None:
            self._srtt, self._rttvar = rtt, rtt / 2
        else:
            self._rttvar = 0.75 * self._rttvar + 0.25 * abs(self._srtt - rtt)
            self._srtt = 0.875 * self._srtt + 0.125 * rtt
        self._rto = self._base_rto()

    # -- I/O --------------------------------------------------------------------
    def _write(self, data: bytes) -> None:
        import serial
        try:
            self.ser.write(data)
        except serial.SerialTimeoutException:
            raise LinkTimeout(f"writing to {self.url} blocked for more than {self.timeout:g} s") from None
        except (OSError, serial.SerialException) as e:
            raise LinkError(f"writing to {self.url} failed: {e}") from None

    def _receive(self, deadline: float) -> list[tuple[int, int, bytes]]:
        """Valid packets from the device that arrive before ``deadline`` (returns as soon as
        there is at least one)."""
        import serial
        got: list[tuple[int, int, bytes]] = []
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return got
            try:
                if self.ser.timeout != _POLL:
                    self.ser.timeout = _POLL   # fixed: re-setting it costs a tcsetattr a call
                data = self.ser.read(max(1, self.ser.in_waiting))
            except (OSError, serial.SerialException) as e:
                raise LinkError(f"reading from {self.url} failed: {e}") from None
            for raw in self._splitter.feed(data):
                try:
                    got.append(P.parse_body(P.cobs_decode(raw)))
                except P.PacketError:
                    pass  # a damaged answer: the ACKs that follow carry the same state
            if got:
                return got

    def _accumulate(self, s: FrameStats) -> None:
        t = self.totals
        self.frames += 1
        for k in ("wire_bytes", "packets", "retransmits", "naks", "timeouts", "resets", "rects",
                  "changed_pixels", "raw_bytes"):
            setattr(t, k, getattr(t, k) + getattr(s, k))
        t.seconds += s.seconds
        t.frame = s.frame


def _hello_or_none(ptype: int, payload: bytes) -> P.Hello | None:
    """The HELLO in a packet, or None if it is not a well-formed one."""
    if ptype != P.T_HELLO:
        return None
    try:
        return P.parse_hello(payload)
    except P.PacketError:
        return None


def _open(url: str, baudrate: int, timeout: float):
    """serial_for_url with read and write timeouts (rfc2217:// has no write timeout:
    there TCP's own buffering bounds a write)."""
    import serial
    extra = {} if url.lower().startswith("rfc2217://") else {"write_timeout": timeout}
    try:
        return serial.serial_for_url(url, baudrate=baudrate, timeout=_POLL, **extra)
    except ValueError as e:
        raise ValueError(f"bad port URL {url!r}: {e}") from None
    except serial.SerialException as e:
        raise LinkError(f"cannot open {url}: {e}") from None
