"""A simulated serial line in virtual time, for the host driver's tests.

:class:`SimLine` is a pyserial-like port whose far end is an in-process device (the
real Python core, or a hostile one) behind a UART of ``rate`` bytes a second in each
direction.  Time is a :class:`Clock` that the line advances: a read that finds
nothing moves it on by the read timeout or to the next arrival, a write occupies the
line for its bytes.  With ``Display``'s clock patched to the same :class:`Clock`, a
test runs in milliseconds, is exactly repeatable for a seed, and can check the
driver's time bounds without a wall clock.
"""
from __future__ import annotations

import struct
from collections import deque
from typing import Callable

import numpy as np

from rasterjit.hw import protocol as P
from rasterjit.hw.device import Device, DeviceConfig
from rasterjit.hw.emulator import FaultConfig, Faults
from rasterjit.hw.st7735 import ST7735


class Clock:
    """Virtual time; stands in for the ``time`` module in :mod:`rasterjit.hw.display`."""

    def __init__(self) -> None:
        self.t = 1000.0

    def monotonic(self) -> float:
        return self.t

    def advance_to(self, t: float) -> None:
        self.t = max(self.t, t)

    def sleep(self, seconds: float) -> None:
        self.t += max(1e-6, seconds)   # a real sleep always takes a while (and t + tiny may equal t)


class SimLine:
    """A serial port to ``device`` (anything with ``feed(bytes)`` that answers through the
    ``tx`` callback it was built with; see :meth:`attach`) over a simulated UART.

    Host-to-device bytes pass ``faults.mangle`` and arrive frame by frame when their last
    byte is in; the device's answers pass ``faults.mangle_answer`` and come back over the
    return line.  Resets and stalls are drawn per received frame, as in the emulator."""

    def __init__(self, clock: Clock, rate: float = 92160.0, faults: FaultConfig | None = None,
                 latency: float = 0.0002) -> None:
        self.clock = clock
        self.rate = rate
        self.latency = latency
        self.faults = Faults(faults or FaultConfig())
        self.timeout = 0.01
        self.buffer = 8192          # bytes the device side buffers while it does not read
        self.device = None
        self.on_reset: Callable[[], None] | None = None
        self.blackout: Callable[[float], bool] = lambda t: False   # host-to-device bytes lost while True
        self._to_dev: deque[tuple[float, bytes]] = deque()
        self._to_host: deque[tuple[float, bytes]] = deque()
        self._line_free = 0.0       # when the host-to-device line is next idle
        self._back_free = 0.0
        self._busy_until = 0.0      # the device is stalled until then
        self._frames_seen = 0
        self.written = 0

    def attach(self, device) -> None:
        self.device = device

    def tx(self, data: bytes) -> None:
        """The device's transmit callback."""
        data = self.faults.mangle_answer(bytes(data))
        if data:
            start = max(self._back_free, self._now_device)
            self._back_free = start + len(data) / self.rate
            self._to_host.append((self._back_free + self.latency, data))

    # -- pyserial's surface ---------------------------------------------------
    def write(self, data: bytes) -> int:
        self.written += len(data)
        t = self.clock.t
        if self.blackout(t):
            return len(data)
        data = self.faults.mangle(bytes(data))
        room = self.buffer - sum(len(d) for _, d in self._to_dev)
        data = data[:max(0, room)]   # a full receive buffer (a stalled device) loses the rest
        pos = 0
        while pos < len(data):   # each frame arrives when its last byte is in
            z = data.find(b"\x00", pos)
            end = len(data) if z < 0 else z + 1
            self._line_free = max(self._line_free, t) + (end - pos) / self.rate
            self._to_dev.append((self._line_free + self.latency, data[pos:end]))
            pos = end
        self._run()
        return len(data)

    def read(self, n: int = 1) -> bytes:
        self._run()
        if not self._ready():
            nxt = [q[0][0] for q in (self._to_host, self._to_dev) if q]
            self.clock.advance_to(min([self.clock.t + self.timeout] + [max(self._busy_until, x) for x in nxt]))
            self._run()
        out = bytearray()
        while self._to_host and self._to_host[0][0] <= self.clock.t and len(out) < n:
            out += self._to_host.popleft()[1]
        return bytes(out)

    @property
    def in_waiting(self) -> int:
        self._run()
        return sum(len(d) for t, d in self._to_host if t <= self.clock.t)

    def reset_input_buffer(self) -> None:
        self._run()
        while self._to_host and self._to_host[0][0] <= self.clock.t:
            self._to_host.popleft()

    def close(self) -> None:
        pass

    # -- the device side -------------------------------------------------------
    def _ready(self) -> bool:
        return bool(self._to_host) and self._to_host[0][0] <= self.clock.t

    def _run(self) -> None:
        """Hand the device every frame that has arrived by now."""
        while self._to_dev:
            at, chunk = self._to_dev[0]
            at = max(at, self._busy_until)
            if at > self.clock.t:
                return
            self._to_dev.popleft()
            self._now_device = at
            before = getattr(self.device, "counters", {}).get("frames_in", self._frames_seen)
            self.device.feed(chunk)
            after = getattr(self.device, "counters", {}).get("frames_in", before + chunk.count(0))
            new = after - before
            self._frames_seen += new
            if self.faults.should_reset(self._frames_seen, new) and self.on_reset:
                self.on_reset()
            pause = self.faults.stall(new)
            if pause:
                self._busy_until = at + pause

    _now_device = 0.0


class Board:
    """The real Python device core and an ST7735 model behind a :class:`SimLine`."""

    def __init__(self, line: SimLine, config: DeviceConfig | None = None) -> None:
        self.config = config or DeviceConfig()
        self.lcd = ST7735()
        self.line = line
        self.boots = 1
        self.done: list[int] = []
        self.snapshots: dict[int, np.ndarray] = {}   # the panel at each end of frame, by frame id
        self.device = Device(self.config, self.lcd, line.tx, on_frame=self._frame_done, boot_id=self.boots)
        line.attach(self.device)
        line.on_reset = self.reset

    def _frame_done(self, frame_id: int) -> None:
        self.done.append(frame_id)
        self.snapshots[frame_id] = self.panel()

    def reset(self) -> None:
        self.boots += 1
        self.device.boot(self.boots)

    def panel(self) -> np.ndarray:
        c = self.config
        return self.lcd.view_rgb565(c.width, c.height, c.x_offset, c.y_offset)


class Scripted:
    """A hostile device: ``answer(ptype, seq, payload, raw)`` returns the bytes to send back
    for each well-formed host packet (``raw`` is its COBS frame); state is the test's."""

    def __init__(self, line: SimLine, answer: Callable[["Scripted", int, int, bytes], bytes | None]) -> None:
        self.line = line
        self.answer = answer
        self.splitter = P.FrameSplitter()
        self.boot_id = 77
        self.base = 0
        self.frames_done = 0
        self.tx_seq = 0
        line.attach(self)

    def feed(self, data: bytes) -> None:
        for raw in self.splitter.feed(data):
            try:
                ptype, seq, payload = P.parse_body(P.cobs_decode(raw))
            except P.PacketError:
                continue
            out = self.answer(self, ptype, seq, payload)
            if out:
                self.line.tx(out)

    # answers a test's script can use
    def send(self, ptype: int, payload: bytes) -> bytes:
        self.tx_seq = (self.tx_seq + 1) & 0xFFFF
        return P.frame(P.build_body(ptype, self.tx_seq, payload))

    def hello(self, nonce: int = 0, flags: int = 0x02, **fields) -> bytes:
        h = dict(version=P.VERSION, flags=flags, width=16, height=16, pixel_format=P.PIXFMT_RGB565,
                 madctl=0x60, x_offset=0, y_offset=0, max_payload=256, credits=8, codings=3,
                 boot_id=self.boot_id, nonce=nonce)
        h.update(fields)
        return self.send(P.T_HELLO, P.hello_payload(P.Hello(**h)))

    def ack(self, seq: int, base: int | None = None, sack: int = 0, frames_done: int | None = None,
            ptype: int = P.T_ACK, extra: int = 8) -> bytes:
        a = P.Ack(self.boot_id, seq, self.base if base is None else base, sack,
                  self.frames_done if frames_done is None else frames_done, extra)
        return self.send(ptype, P.ack_payload(a))

    def answer_sync(self, payload: bytes, **fields) -> bytes:
        nonce, start = P.parse_sync(payload)
        self.base = start
        return self.hello(nonce=nonce, flags=0x01, **fields)


def eof_id(payload: bytes) -> int:
    return struct.unpack("<I", payload)[0]
