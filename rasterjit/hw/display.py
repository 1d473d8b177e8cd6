"""The host driver: :class:`Display` sends frames to a board over any pyserial URL.

``Display(url)`` opens the link with :func:`serial.serial_for_url`
(``/dev/ttyUSB0``, ``/dev/ttyACM0``, ``socket://host:port``, ``rfc2217://...``),
handshakes (PROTOCOL section 4.1), and :meth:`Display.show` sends only what
changed since the last frame the device acknowledged (:mod:`rasterjit.hw.planning`),
as RECT packets in a credit window with selective retransmission (PROTOCOL
section 7), then blocks until the device reports the end of the frame.

The bound on every wait (PROTOCOL section 7.3): ``show()`` and the constructor
return or raise within ``timeout`` seconds of the last progress (the start of the
call, a packet newly acknowledged, a completed handshake).  After any failure the
next ``show()`` handshakes again, so the device's receive window starts afresh, and
sends the whole frame: a loop that catches :class:`LinkError` never needs a new
``Display``.
"""
from __future__ import annotations

import math
import os
import struct
import time
from collections import deque
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from . import protocol as P
from ..color import rgb888_to_rgb565
from .planning import FramePlan, dirty_rects, plan_frame, wire_size

__all__ = ["Display", "FrameStats", "LinkError", "LinkTimeout", "DeviceRejected", "FrameError",
           "to_rgb565", "dirty_rects", "plan_frame", "wire_size", "check_hello", "best_packet_size"]

FRAMING = 18         # bytes a RECT packet costs besides its pixel data: COBS code and delimiter,
                     # type and seq, the RECT header, the CRC (the h of PROTOCOL section 7.4)
ANSWER = 26          # wire bytes of an ACK or NAK (17-byte payload, 7 bytes of body, COBS, delimiter)
MIN_PACKET = 24      # the smallest RECT payload the packet size adapts down to (15 data bytes)
RTO_MIN, RTO_MAX, RTO_FIRST = 0.02, 1.0, 0.25   # retransmission timeout bounds, s (PROTOCOL 7.3)
PTO_MIN = 0.002      # shortest wait for an answer on a lossy line, s
SYNC_RETRY = 0.25    # longest wait for a HELLO before SYNC is sent again, s
MAX_RESETS = 8       # device resets in a row, with no packet acknowledged between, before giving up
MAX_SIDE = 4096      # the largest panel side this host renders for
_POLL = 0.003        # serial read timeout; _receive loops until its own deadline
_NAP = 0.0005        # sleep while polling for an answer less than _POLL before a deadline, s
MAX_PENDING = 3      # on a lossy line, copies stop at this many transmissions of a packet awaiting answers
NOISY = 1e-4         # a measured byte error rate above this makes the line lossy (PROTOCOL 7.3, 7.4)
COPY_SHARE = 0.15    # idle-line copies when at least this share of transmissions draws no answer


class LinkError(RuntimeError):
    """The link failed (device gone, protocol mismatch, a HELLO this host cannot use)."""


class LinkTimeout(LinkError):
    """The device made no progress within the timeout."""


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
    data_bytes: int = 0          # pixel-data bytes of the RECTs the device acknowledged, once each
    packet_size: int = 0         # the RECT payload limit when the frame was done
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


def check_hello(h: P.Hello, url: str = "the device") -> None:
    """Every HELLO field against PROTOCOL section 4.2 and what this host can use;
    raises :class:`LinkError` naming the field and its value."""
    def bad(field: str, value: str, why: str) -> None:
        raise LinkError(f"{url} sent a HELLO with {field} = {value}: {why}")
    if h.version != P.VERSION:
        bad("version", str(h.version), f"this host speaks protocol version {P.VERSION}")
    if h.flags & ~0x03:
        bad("flags", f"0x{h.flags:02x}", "only bits 0 (answer to SYNC) and 1 (BOOTED) are defined")
    for field, side, offset in (("width", h.width, h.x_offset), ("height", h.height, h.y_offset)):
        if not 1 <= side <= MAX_SIDE:
            bad(field, str(side), f"this host drives panels of 1..{MAX_SIDE} pixels a side")
        if side + offset > 0x10000:
            name = "x_offset" if field == "width" else "y_offset"
            bad(name, str(offset), f"with {field} {side} the panel's addresses pass 65535")
    if h.pixel_format != P.PIXFMT_RGB565:
        bad("pixel_format", f"0x{h.pixel_format:02x}", "this host sends RGB565 (0x05) only")
    if h.max_payload < P.RECT_HEADER + 2:
        bad("max_payload", str(h.max_payload), f"a RECT needs at least {P.RECT_HEADER + 2} bytes "
            f"(its {P.RECT_HEADER}-byte header and one pixel)")
    if not 1 <= h.credits <= P.MAX_WINDOW:
        bad("credits", str(h.credits), f"the protocol allows 1..{P.MAX_WINDOW}")
    if h.codings & ~0x03:
        bad("codings", f"0x{h.codings:02x}", "only bits 0 (raw) and 1 (qoi565) are defined")
    if not h.codings & 0x01:
        bad("codings", f"0x{h.codings:02x}", "every device must take raw (bit 0)")


def best_packet_size(p: float, largest: int) -> int:
    """The RECT payload (header included) that maximises the goodput bound
    ``n / (n + h) * (1 - p) ** (n + h)`` over ``n`` data bytes, ``h = FRAMING``
    (PROTOCOL section 7.4), within ``MIN_PACKET .. largest``."""
    smallest = min(MIN_PACKET, largest)
    if p <= 0:
        return largest
    q = -math.log1p(-min(p, 0.5))
    n = (-FRAMING + math.sqrt(FRAMING * FRAMING + 4 * FRAMING / q)) / 2   # d/dn of the log = 0
    n = max((int(n), int(n) + 1), key=lambda k: math.log(k / (k + FRAMING)) - q * (k + FRAMING)) if n >= 1 else 1
    return max(smallest, min(largest, n + P.RECT_HEADER))


class _ErrorRate:
    """The line's byte error rate as the host sees it, from which transmissions drew no
    answer, each weighted by its bytes there and back; older outcomes fade (factor
    ``keep`` a transmission), so the estimate follows the line."""

    def __init__(self, keep: float = 0.97) -> None:
        self.keep = keep
        self.count = 4.0          # a prior of four clean 1 KB transmissions
        self.lost = 0.0
        self.bytes = 4.0 * 1024

    def record(self, nbytes: int, lost: bool) -> None:
        k = self.keep
        self.count = self.count * k + 1
        self.lost = self.lost * k + lost
        self.bytes = self.bytes * k + nbytes + ANSWER

    def share(self) -> float:
        """The share of transmissions that drew no answer."""
        return self.lost / self.count

    def rate(self) -> float:
        """Per-byte error rate: the loss fraction ``f`` of transmissions of mean length ``L``
        gives ``p = -ln(1 - f) / L``."""
        f = min(0.95, self.lost / self.count)
        return -math.log1p(-f) * self.count / self.bytes if f > 1e-6 else 0.0


class _Rtt:
    """Round-trip estimate and retransmission timeout (RFC 6298: SRTT + 4 RTTVAR, Karn's
    rule, doubling on each expiry until something new is acknowledged), at most ``cap``
    so that several tries fit in the progress timeout."""

    def __init__(self, cap: float = RTO_MAX) -> None:
        self.cap = cap
        self.srtt: float | None = None
        self.rttvar = 0.0
        self.backoff = 1

    def sample(self, rtt: float) -> None:
        if self.srtt is None:
            self.srtt, self.rttvar = rtt, rtt / 2
        else:
            self.rttvar = 0.75 * self.rttvar + 0.25 * abs(self.srtt - rtt)
            self.srtt = 0.875 * self.srtt + 0.125 * rtt

    @property
    def rto(self) -> float:
        base = RTO_FIRST if self.srtt is None else self.srtt + max(0.002, 4 * self.rttvar)
        return min(self.cap, max(RTO_MIN, base) * self.backoff)

    def expired(self) -> None:
        if self.rto < self.cap:
            self.backoff *= 2

    def progressed(self) -> None:
        self.backoff = 1


class _Reset(Exception):
    """Internal: the device rebooted (HELLO or a new boot id)."""


@dataclass
class _Inflight:
    ptype: int
    payload: bytes
    wire: bytes
    order: int = 0            # the number of its latest transmission
    sent_at: float = 0.0      # when that transmission was written
    tries: int = 0
    probe: bool = False       # an EOF sent to learn whether the frame is done
    pending: int = 0          # its transmissions still expecting an answer


@dataclass
class _Out:
    """One transmission still expecting its answer (PROTOCOL 7.3: the link is FIFO)."""

    seq: int
    order: int
    nbytes: int
    sent_at: float
    first: bool               # the packet's first transmission (Karn: only these time the RTT)
    item: _Inflight | None = None
    overdue: bool = False     # a timer expired over it: it no longer holds back copies


class Display:
    """A board with an ST7735 panel on the other end of a serial link (PROTOCOL 4-7)."""

    def __init__(self, url: str, *, baudrate: int = 921600, timeout: float = 5.0,
                 packet_size: int | None = None, codings: str = "auto", serial: Any = None) -> None:
        if not timeout > 0 or not math.isfinite(timeout):
            raise ValueError(f"timeout must be a finite number > 0 s, got {timeout}")
        if codings not in ("auto", "raw"):
            raise ValueError(f"codings must be 'auto' or 'raw', got {codings!r}")
        if packet_size is not None and not MIN_PACKET <= packet_size <= 65535:
            raise ValueError(f"packet size must be {MIN_PACKET}..65535 bytes, got {packet_size}")
        self.url = url
        self.timeout = timeout
        self._want_qoi = codings == "auto"
        self.allow_qoi = self._want_qoi
        self._fixed_packet = packet_size
        self._progress_at = time.monotonic()
        self.ser = serial if serial is not None else _open(url, baudrate, timeout)
        self._splitter = P.FrameSplitter()
        self._next_seq = 0
        self._order = 0
        self._frame_id = int.from_bytes(os.urandom(4), "little") or 1   # not a frames_done of another host
        self._last_done: int | None = None
        self._done = False
        self._outstanding: deque[_Out] = deque()
        self._rate = baudrate / 10.0   # bytes a second the line carries (8N1)
        self._line_free = 0.0          # when the bytes written so far have left, by that rate
        self._rtt = _Rtt(cap=min(RTO_MAX, max(RTO_MIN, timeout / 8)))
        self._errors = _ErrorRate()
        self._synced = False
        self._acked_since_reset = True
        self.hello: P.Hello | None = None
        self.reference: np.ndarray | None = None
        self.totals = FrameStats()
        self.frames = 0
        try:
            self._handshake()
        except BaseException:
            self.ser.close()
            raise
        self.packet_size = self._largest_packet()
        plan = FramePlan(np.zeros((2, 2), np.uint16), np.ones((2, 2), np.uint16), 64, True)  # load the JIT code
        plan.recut(32)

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
        """Put ``frame`` on the panel; returns when the device reports it complete.

        Raises :class:`LinkTimeout` when nothing progresses for ``timeout`` seconds,
        :class:`LinkError` for other link failures (the next call recovers)."""
        px = to_rgb565(frame)
        if px.shape != (self.height, self.width):
            raise FrameError(f"frame is {px.shape[1]}x{px.shape[0]} but the panel is {self.width}x{self.height}")
        stats = FrameStats(raw_bytes=px.size * 2)
        t0 = time.monotonic()
        self._progress_at = t0
        try:
            self._show(px, stats)
        except BaseException:
            self.reference = None   # the panel holds an unknown mix now
            self._synced = False    # and the device's window an unknown state: handshake first
            raise
        finally:
            stats.seconds = time.monotonic() - t0
            stats.packet_size = self.packet_size
            self._accumulate(stats)
        self.reference = px.copy()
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
        """SYNC until a HELLO carries our nonce (PROTOCOL section 4.1), by the deadline
        ``timeout`` after the last progress; the window restarts at our next sequence number."""
        import serial
        nonce = int.from_bytes(os.urandom(4), "little")
        deadline = self._progress_at + self.timeout
        try:
            self.ser.reset_input_buffer()
        except (OSError, serial.SerialException) as e:
            raise LinkError(f"cannot use {self.url}: {e}") from None
        self._splitter = P.FrameSplitter()
        sync = P.frame(P.build_body(P.T_SYNC, 0, P.sync_payload(nonce, self._next_seq)))
        wait = min(SYNC_RETRY, self._rtt.rto * 2)
        while time.monotonic() < deadline:
            sent = time.monotonic()
            self._write(sync, deadline)
            answer_by = min(deadline, sent + wait)
            while time.monotonic() < answer_by:
                for ptype, _, payload in self._receive(answer_by):
                    hello = _hello_or_none(ptype, payload)
                    if hello is None or hello.nonce != nonce or not hello.flags & 0x01:
                        continue   # stale answers, unsolicited HELLOs, noise
                    return self._accept(hello)
            wait = min(SYNC_RETRY, wait * 2)
        raise LinkTimeout(f"no handshake from the device at {self.url} within {self.timeout:g} s "
                          f"(is the board or the emulator running, and the baud rate right?)")

    def _accept(self, hello: P.Hello) -> None:
        check_hello(hello, f"the device at {self.url}")
        if hello.booted:
            raise LinkError(f"the device at {self.url} answered SYNC with a HELLO whose flags = "
                            f"0x{hello.flags:02x} say BOOTED (not synchronised)")
        old = self.hello
        if old is not None and (old.width, old.height) != (hello.width, hello.height):
            raise LinkError(f"the device at {self.url} is now {hello.width}x{hello.height}, "
                            f"was {old.width}x{old.height} (another board?)")
        self.hello = hello
        self.window = min(hello.credits, P.MAX_WINDOW)
        self.allow_qoi = self._want_qoi and bool(hello.codings & 0x02)
        if old is not None:
            self.packet_size = min(self.packet_size, self._largest_packet())
        self._synced = True
        self.reference = None
        self._outstanding.clear()
        self._progress_at = time.monotonic()

    def _largest_packet(self) -> int:
        """The device's maximum, or the caller's fixed size if that is smaller."""
        top = self.hello.max_payload
        return top if self._fixed_packet is None else min(self._fixed_packet, top)

    def _adapt_packet_size(self) -> None:
        """The packet size that the measured error rate makes best (PROTOCOL 7.4)."""
        if self._fixed_packet is None:
            self.packet_size = best_packet_size(self._errors.rate(), self._largest_packet())

    # -- one frame --------------------------------------------------------------
    def _show(self, px: np.ndarray, stats: FrameStats) -> None:
        resets = 0
        while True:
            if not self._synced:
                self._handshake()
            self._adapt_packet_size()
            plan = FramePlan(px, self.reference, self.packet_size, self.allow_qoi)
            self._frame_id = self._new_frame_id()
            stats.rects, stats.changed_pixels, stats.full = plan.rects, plan.changed, plan.full
            stats.frame = self._frame_id
            self._acked_since_reset = False
            try:
                return self._transfer(plan, stats)
            except _Reset:
                stats.resets += 1
                resets = 1 if self._acked_since_reset else resets + 1
                self._synced = False
                self.reference = None
                if resets >= MAX_RESETS:
                    raise LinkError(f"device at {self.url} keeps resetting ({MAX_RESETS} resets in a row "
                                    f"with no packet acknowledged between them)") from None

    def _new_frame_id(self) -> int:
        """The next frame id: never 0, never the frames_done the device last reported."""
        fid = self._frame_id
        while True:
            fid = (fid + 1) & 0xFFFFFFFF
            if fid and fid != self._last_done:
                return fid

    def _transfer(self, plan: FramePlan, stats: FrameStats) -> None:
        """Selective repeat in a credit window until the device reports the frame done."""
        inflight: dict[int, _Inflight] = {}
        retx: list[int] = []
        eof: list[bytes] = [struct.pack("<I", self._frame_id)]   # emptied once it is sent
        self._done = False
        self._probing = False
        self._timer_from = time.monotonic()
        while True:
            if not inflight and (eof or len(plan)):
                self._timer_from = time.monotonic()   # the timer runs from the first packet out
            wake = self._send_ready(plan, eof, inflight, retx, stats)
            if self._done and not eof and not len(plan):
                return
            now = time.monotonic()
            give_up = self._progress_at + self.timeout
            if now >= give_up:
                raise LinkTimeout(self._stuck(inflight, stats))
            timer = self._timer_from + self._wait()
            for ptype, _, payload in self._receive(min(timer, give_up, wake)):
                self._on_response(ptype, payload, inflight, retx, stats)
            if self._done and not eof and not len(plan):
                return
            now = time.monotonic()
            if now >= self._timer_from + self._wait():   # RFC 6298 5.4-5.6
                stats.timeouts += 1
                if inflight:
                    self._expired(inflight, retx, now)
                else:                   # all acknowledged, no end-of-frame yet: a fresh EOF
                    self._new_eof(eof, stats, probe=True)
                self._rtt.expired()
                self._timer_from = now

    def _stuck(self, inflight: dict[int, _Inflight], stats: FrameStats) -> str:
        unacked = sum(not i.probe for i in inflight.values())   # a probe EOF asks, it carries nothing
        what = (f"{unacked} packets unacknowledged" if unacked
                else "every packet acknowledged but the frame never reported done")
        return (f"device at {self.url} made no progress for {self.timeout:g} s ({what}, "
                f"{stats.retransmits} retransmits, {stats.resets} resets)")

    def _send_ready(self, plan: FramePlan, eof: list[bytes], inflight, retx, stats: FrameStats) -> float:
        """Resend what was lost and fits the window (one write), then fill the credit window,
        writing each new packet as soon as it is coded, so the link is busy while the next is made.

        At most ``window`` transmissions of packets still in flight await answers on the line
        (one stops counting when an answer settles it, or when the timer writes it off):
        resends, new packets and copies wait for room like the packets themselves.  Without
        this, a device slower than the line (the firmware on QEMU on a slow machine, 1 %
        of the bytes damaged) had resends queued ahead of it by the thousand, answered
        none of them in time, and the link stopped making progress.

        When at least ``COPY_SHARE`` of the transmissions draw no answer, a line that would
        idle (the window full or the frame all sent)
        carries copies of the packets still unanswered, the longest unanswered first, one at
        a time, up to ``MAX_PENDING`` transmissions of a packet awaiting answers (PROTOCOL
        7.3): a lost packet or answer at the window's low edge or at the frame's end is then
        made good without waiting for a timer.  Returns when to call again for the next copy
        (``inf``: only when an answer comes)."""
        lossy = self._errors.rate() > NOISY
        out: list[bytes] = []
        live = sum(not o.overdue and o.item is not None and inflight.get(o.seq) is o.item
                   for o in self._outstanding)
        for seq in list(retx):
            item = inflight.get(seq)
            if item is None:
                retx.remove(seq)
            elif live >= self.window:
                break
            elif self._fits(seq, inflight):
                live += 1
                retx.remove(seq)
                if self._too_long(item):
                    # too long for the line as it is now: resend its first rows, the rest as new packets
                    item.payload = plan.resplit(item.payload, self.packet_size)
                    item.wire = P.frame(P.build_body(P.T_RECT, seq, item.payload))
                    if not eof:         # the EOF is out: a new one, after the new packets
                        self._new_eof(eof, stats)
                out.append(self._send(seq, item, stats))
        if out:
            self._write(b"".join(out))
        while ((len(plan) or eof) and len(inflight) < self.window and live < self.window
               and self._fits(self._next_seq, inflight)):
            live += 1
            if len(plan):
                if abs(plan.max_payload - self.packet_size) * 8 > plan.max_payload:
                    plan.recut(self.packet_size)   # the error rate moved: re-cut what is left
                ptype, payload = P.T_RECT, plan.take()
            elif any(self._too_long(i) for i in inflight.values()):
                break   # the EOF waits: a packet in flight may still be cut up into new ones
            else:
                ptype, payload = P.T_EOF, eof.pop()
            seq = self._next_seq
            self._next_seq = (seq + 1) & 0xFFFF
            item = _Inflight(ptype, payload, P.frame(P.build_body(ptype, seq, payload)),
                             probe=ptype == P.T_EOF and self._probing)
            inflight[seq] = item
            self._write(self._send(seq, item, stats))
        if not lossy or not inflight or self._errors.share() < COPY_SHARE:
            return math.inf
        if self._line_free > time.monotonic():
            return self._line_free                # a copy, if one is due, when the line is idle
        spare = [s for s, i in inflight.items()
                 if i.pending < MAX_PENDING and s not in retx and not self._too_long(i)]
        if spare and live < self.window:
            seq = min(spare, key=lambda q: inflight[q].order)   # the longest unanswered first
            self._write(self._send(seq, inflight[seq], stats))
            return self._line_free
        return math.inf

    def _too_long(self, item: _Inflight) -> bool:
        """A RECT in flight that the line's error rate now makes too long to send again as
        it is (re-cut before the EOF goes: every packet of a frame precedes its EOF)."""
        return item.ptype == P.T_RECT and len(item.payload) * 4 > self.packet_size * 5

    def _fits(self, seq: int, inflight: dict[int, _Inflight]) -> bool:
        """Whether ``seq`` is less than ``window`` ahead of the oldest unacknowledged packet."""
        if not inflight:
            return True
        oldest = min(inflight, key=lambda s: (s - self._next_seq) & 0xFFFF)
        return (seq - oldest) & 0xFFFF < self.window

    def _send(self, seq: int, item: _Inflight, stats: FrameStats) -> bytes:
        """Account for one (re)transmission; returns its wire bytes."""
        self._order += 1
        item.order = self._order
        item.sent_at = time.monotonic()
        self._outstanding.append(_Out(seq, self._order, len(item.wire), item.sent_at, item.tries == 0, item))
        stats.retransmits += item.tries > 0
        item.tries += 1
        item.pending += 1
        stats.wire_bytes += len(item.wire)
        stats.packets += 1
        return item.wire

    def _new_eof(self, eof: list[bytes], stats: FrameStats, probe: bool = False) -> None:
        """Queue an EOF under a new frame id and sequence number.  It supersedes the one
        already sent (a device keeps one pending EOF, PROTOCOL 5.2) when packets were
        re-cut after it, or probes a device that acknowledged everything but never said
        the frame is done; a probe's acknowledgement is no progress."""
        self._frame_id = stats.frame = self._new_frame_id()
        self._done = False
        eof[:] = [struct.pack("<I", self._frame_id)]
        self._probing = probe
        stats.retransmits += probe

    def _wait(self) -> float:
        """How long to wait for an answer before resending: the RTO; on a line that is
        losing packets (the measured error rate is not ~0), the round trip with margin
        (2 SRTT, as TCP's tail-loss probe), since waiting out an RTO in silence there
        leaves the line idle while an answer was most likely lost."""
        rtt = self._rtt
        if rtt.srtt is not None and self._errors.rate() > 1e-4:
            return min(rtt.rto, max(PTO_MIN, 2 * rtt.srtt) * rtt.backoff)
        return rtt.rto

    def _expired(self, inflight: dict[int, _Inflight], retx: list[int], now: float) -> None:
        """The timer expired with no answer: resend the unacknowledged packet whose latest
        transmission is the oldest (RFC 6298 5.4).  Its answer settles, by the FIFO rule
        (PROTOCOL 7.3), every transmission before it, and those still unacknowledged go
        again then; nothing counts as lost until an answer proves it, so a late answer
        (a busy device, a loaded host) does not shrink the packets.  Transmissions older
        than the wait no longer count against ``MAX_PENDING``: on a very noisy line, where
        most answers are lost, the idle line then carries their packets again."""
        waiting = [q for q in inflight if q not in retx]
        if waiting:
            retx.insert(0, min(waiting, key=lambda q: inflight[q].order))
        wait = self._wait()
        for o in self._outstanding:   # overdue: an idle line may copy their packets again
            if not o.overdue and now - o.sent_at >= wait * 0.99 and o.item is not None:
                o.overdue = True
                o.item.pending -= 1

    def _on_response(self, ptype: int, payload: bytes, inflight, retx, stats: FrameStats) -> None:
        """Handle one packet from the device."""
        if ptype == P.T_HELLO:
            hello = _hello_or_none(ptype, payload)
            if hello is not None and (hello.booted or hello.boot_id != self.hello.boot_id):
                raise _Reset()
            return   # an extra answer to one of our SYNCs
        if ptype not in (P.T_ACK, P.T_NAK):
            return
        try:
            ack = P.parse_ack(payload)
        except P.PacketError:
            return   # a good CRC around a bad length: not from a device of this version
        if ack.boot_id != self.hello.boot_id:
            raise _Reset()
        now = time.monotonic()
        self._rtt.progressed()      # the device answers: losses are noise, not a dead line; no backoff
        if ptype == P.T_NAK:
            stats.naks += 1
            self._check_rejection(ack, inflight)
            if ack.extra == 7:      # beyond the device's window: it holds fewer than it said
                d = (ack.seq - ack.base) & 0xFFFF
                if d < 0x8000:
                    self.window = max(1, min(self.window, d))
        if ack.frames_done == self._frame_id:
            self._done = True       # latched: a stale ACK after this one does not undo it
        self._last_done = ack.frames_done
        if self._drop_acked(ack, inflight, stats):
            self._progress_at = self._timer_from = now   # progress restarts the timer (RFC 6298 5.3)
            self._acked_since_reset = True
        damaged = ptype == P.T_NAK and ack.extra <= 3
        self._answered(None if damaged else ack.seq, inflight, retx, now)

    def _check_rejection(self, ack: P.Ack, inflight) -> None:
        if ack.seq != P.NO_SEQ and ack.extra in (4, 5, 6, 8) and ack.seq in inflight:
            raise DeviceRejected(f"device at {self.url} rejected packet {ack.seq}: "
                                 f"{P.REASONS.get(ack.extra, 'reason %d' % ack.extra)}")

    def _drop_acked(self, ack: P.Ack, inflight, stats: FrameStats) -> bool:
        done = [s for s in inflight if ack.received(s)]
        progress = False
        for s in done:
            item = inflight.pop(s)
            progress |= not item.probe
            if item.ptype == P.T_RECT:
                stats.data_bytes += len(item.payload) - P.RECT_HEADER
        return progress

    def _answered(self, seq: int | None, inflight, retx: list[int], now: float) -> None:
        """Match an answer to the transmission it answers (the link is FIFO, one answer per
        frame; PROTOCOL 7.3): transmissions before it drew no answer and were lost, a
        NAK for damage (``seq`` None) answers the oldest one.  Resend those now."""
        out = self._outstanding
        if seq is not None and not any(o.seq == seq for o in out):
            return   # an answer to a transmission already written off
        while out:
            o = out.popleft()
            if o.item is not None and not o.overdue:
                o.item.pending -= 1
            item = inflight.get(o.seq)
            latest = item is not None and item.order == o.order
            if seq is not None and o.seq == seq:
                self._errors.record(o.nbytes, False)   # it got through
                if o.first and o.item is not None and o.item.tries == 1:
                    self._rtt.sample(now - o.sent_at)  # Karn: never a packet sent twice
                break
            self._errors.record(o.nbytes, True)
            if latest and o.seq not in retx:
                retx.append(o.seq)   # its latest transmission is lost or damaged
            if seq is None:
                break
        self._adapt_packet_size()   # shrinks after losses, grows back over clean answers

    # -- I/O --------------------------------------------------------------------
    def _write(self, data: bytes, deadline: float | None = None) -> None:
        """Write; a write the port blocks is lost (retransmission covers it) unless the
        deadline has passed by then."""
        import serial
        try:
            self.ser.write(data)
            self._line_free = max(self._line_free, time.monotonic()) + len(data) / self._rate
        except serial.SerialTimeoutException:
            if time.monotonic() >= (self._progress_at + self.timeout if deadline is None else deadline):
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
                waiting = self.ser.in_waiting
                if not waiting and remaining < _POLL:
                    time.sleep(min(remaining, _NAP))   # a read would block past the deadline
                    continue
                if self.ser.timeout != _POLL:
                    self.ser.timeout = _POLL   # fixed: re-setting it costs a tcsetattr a call
                data = self.ser.read(max(1, waiting))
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
                  "changed_pixels", "raw_bytes", "data_bytes"):
            setattr(t, k, getattr(t, k) + getattr(s, k))
        t.seconds += s.seconds
        t.frame = s.frame
        t.packet_size = s.packet_size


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
    there TCP's own buffering bounds a write).  A blocked write gives up after at most
    0.25 s, so a stalled port does not stretch the progress bound much."""
    import serial
    extra = {} if url.lower().startswith("rfc2217://") else {"write_timeout": min(timeout, 0.25)}
    try:
        return serial.serial_for_url(url, baudrate=baudrate, timeout=_POLL, **extra)
    except ValueError as e:
        raise ValueError(f"bad port URL {url!r}: {e}") from None
    except serial.SerialException as e:
        raise LinkError(f"cannot open {url}: {e}") from None
