"""The device side of the protocol (hw/PROTOCOL.md sections 4-5), in Python.

:class:`Device` is what the emulator runs and what the C firmware
(hw/firmware/src/rj_device.c) implements: it cuts the received byte stream
into COBS frames, checks length and CRC, keeps the selective-repeat receive
window, validates each RECT against the panel before touching the controller,
streams its pixels through CASET/RASET/RAMWR into an ST7735 (any object with
``command(byte)`` and ``data(bytes)``), and answers every frame with ACK, NAK
or HELLO.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np

from . import protocol as P
from .coding import QOI_OK, _qoi_decode

__all__ = ["DeviceConfig", "Device", "Lcd", "COUNTERS"]

COUNTERS = ("frames_in", "acks", "naks", "rects", "eofs", "frames_done", "duplicates", "syncs",
            "bad_crc", "bad_cobs", "oversize", "unknown_type", "bad_window", "bad_pixels",
            "out_of_window", "bad_length", "unsynced")
_REASON_COUNTER = {1: "bad_crc", 2: "bad_cobs", 3: "oversize", 4: "unknown_type", 5: "bad_window",
                   6: "bad_pixels", 7: "out_of_window", 8: "bad_length"}


def cobs_decode_lenient(raw: bytes) -> tuple[bytes, bool]:
    """COBS-decode as a byte-at-a-time receiver does: a truncated last block keeps
    the bytes that arrived; returns ``(body, complete)`` (PROTOCOL section 2.3)."""
    out = bytearray()
    i, n, prev_code = 0, len(raw), None
    while i < n:
        code = raw[i]
        if prev_code is not None and prev_code != 0xFF:
            out.append(0)
        out += raw[i + 1:i + code]
        prev_code = code
        i += code
    return bytes(out), i == n


class Lcd(Protocol):
    """What the device drives: the SPI bus of an ST7735."""

    def command(self, cmd: int) -> None: ...
    def data(self, data: bytes) -> None: ...


@dataclass
class DeviceConfig:
    """The board: panel geometry as the host sees it, buffers and credits (PROTOCOL 4.2)."""

    width: int = 160
    height: int = 128
    madctl: int = 0x60          # MX | MV: landscape on a 128 x 160 portrait panel
    x_offset: int = 0           # added to every CASET address
    y_offset: int = 0           # added to every RASET address
    max_payload: int = 1024
    credits: int = 8
    codings: int = 0x03         # bit 0 raw, bit 1 qoi565

    def __post_init__(self) -> None:
        if not 1 <= self.credits <= P.MAX_WINDOW:
            raise ValueError(f"credits must be 1..{P.MAX_WINDOW}, got {self.credits}")
        if not 64 <= self.max_payload <= 65000:
            raise ValueError(f"max payload must be 64..65000 bytes, got {self.max_payload}")
        if self.width * 2 + P.RECT_HEADER > self.max_payload:
            raise ValueError(f"max payload {self.max_payload} cannot hold one raw row of {self.width} pixels")

    @property
    def max_body(self) -> int:
        """Largest decoded packet (type + seq + payload + CRC)."""
        return P.HEADER + self.max_payload + P.CRC


class Device:
    """The board's firmware, minus the hardware (PROTOCOL sections 4-5)."""

    def __init__(self, config: DeviceConfig, lcd: Lcd, tx: Callable[[bytes], None],
                 on_frame: Callable[[int], None] | None = None, boot_id: int = 1) -> None:
        self.config = config
        self.lcd = lcd
        self.tx = tx
        self.on_frame = on_frame
        self.counters = {k: 0 for k in COUNTERS}
        self.boot(boot_id)

    # -- boot --------------------------------------------------------------
    def boot(self, boot_id: int) -> None:
        """Power-up: initialise the panel, clear it, announce HELLO (flag BOOTED)."""
        self.boot_id = boot_id & 0xFFFFFFFF
        self.synced = False
        self.base = 0
        self.sack = 0
        self.frames_done = 0
        self.pending_eof: tuple[int, int] | None = None
        self.tx_seq = 0
        self._rx = bytearray()
        self._rx_overflow = False
        self._init_panel()
        self._send_hello(nonce=0, flags=0x02)

    def _init_panel(self) -> None:
        c = self.config
        self.lcd.command(0x01)          # SWRESET
        self.lcd.command(0x11)          # SLPOUT
        self.lcd.command(0x3A)          # COLMOD
        self.lcd.data(b"\x05")          # 16-bit RGB565
        self.lcd.command(0x36)          # MADCTL
        self.lcd.data(bytes([c.madctl]))
        self.lcd.command(0x20)          # INVOFF
        self._window(0, 0, c.width, c.height)
        self.lcd.data(bytes(c.width * c.height * 2))  # black
        self.lcd.command(0x29)          # DISPON

    def _window(self, x: int, y: int, w: int, h: int) -> None:
        c = self.config
        xs, ys = x + c.x_offset, y + c.y_offset
        self.lcd.command(0x2A)
        self.lcd.data(struct.pack(">HH", xs, xs + w - 1))
        self.lcd.command(0x2B)
        self.lcd.data(struct.pack(">HH", ys, ys + h - 1))
        self.lcd.command(0x2C)

    # -- receive -------------------------------------------------------------
    def feed(self, data: bytes) -> None:
        """Bytes from the link, in any chunking (PROTOCOL section 2.3)."""
        start = 0
        while True:
            z = data.find(b"\x00", start)
            chunk = data[start:] if z < 0 else data[start:z]
            if not self._rx_overflow:
                if len(self._rx) + len(chunk) > 2 * self.config.max_body + 8:
                    self._rx_overflow = True   # surely longer than the buffer once decoded
                    self._rx.clear()
                else:
                    self._rx += chunk
            if z < 0:
                return
            self._end_of_frame()
            start = z + 1

    def _end_of_frame(self) -> None:
        raw, overflow = bytes(self._rx), self._rx_overflow
        self._rx.clear()
        self._rx_overflow = False
        if overflow:
            self.counters["frames_in"] += 1
            self._nak(3)
        elif raw:
            self.counters["frames_in"] += 1
            self.handle_frame(raw)

    def handle_frame(self, raw: bytes) -> None:
        """One COBS-encoded frame (without its delimiter): oversize, then COBS, length, CRC."""
        body, complete = cobs_decode_lenient(raw)
        if len(body) > self.config.max_body:
            return self._nak(3)
        if not complete or len(body) < P.HEADER + P.CRC:
            return self._nak(2)
        try:
            ptype, seq, payload = P.parse_body(body)
        except P.PacketError:
            return self._nak(1)
        self.handle_packet(ptype, seq, payload)

    def handle_packet(self, ptype: int, seq: int, payload: bytes) -> None:
        """A packet whose CRC is good."""
        if ptype == P.T_SYNC:
            return self._sync(payload)
        if ptype not in (P.T_RECT, P.T_EOF):
            return self._nak(4, seq)
        if not self.synced:
            self.counters["unsynced"] += 1
            return self._send_hello(nonce=0, flags=0x02)
        d = (seq - self.base) & 0xFFFF
        if d >= 0x8000 or (d and self.sack >> (d - 1) & 1):
            self.counters["duplicates"] += 1
            return self._ack(seq)
        if d >= self.config.credits:
            return self._nak(7, seq)
        reason = self._apply_rect(payload) if ptype == P.T_RECT else self._note_eof(seq, payload)
        if reason:
            return self._nak(reason, seq)
        self._mark_received(d)
        self._complete_frame()
        self._ack(seq)

    def _sync(self, payload: bytes) -> None:
        try:
            nonce, start = P.parse_sync(payload)
        except P.PacketError:
            return self._nak(8)
        self.counters["syncs"] += 1
        self.synced = True
        self.base, self.sack, self.pending_eof = start, 0, None
        self._send_hello(nonce=nonce, flags=0x01)

    def _mark_received(self, d: int) -> None:
        if d == 0:
            self.base = (self.base + 1) & 0xFFFF
            while self.sack & 1:
                self.sack >>= 1
                self.base = (self.base + 1) & 0xFFFF
            self.sack >>= 1
        else:
            self.sack |= 1 << (d - 1)

    def _note_eof(self, seq: int, payload: bytes) -> int:
        if len(payload) != 4:
            return 8
        self.counters["eofs"] += 1
        self.pending_eof = (seq, struct.unpack("<I", payload)[0])
        return 0

    def _complete_frame(self) -> None:
        if self.pending_eof is None:
            return
        seq, frame_id = self.pending_eof
        if (seq - self.base) & 0xFFFF >= 0x8000:  # every packet up to the EOF is in
            self.pending_eof = None
            self.frames_done = frame_id
            self.counters["frames_done"] += 1
            if self.on_frame:
                self.on_frame(frame_id)

    def _apply_rect(self, payload: bytes) -> int:
        """Validate a RECT fully, then stream it to the panel; returns a NAK reason or 0."""
        if len(payload) < P.RECT_HEADER:
            return 8
        x, y, w, h, coding = P.parse_rect_header(payload)
        c = self.config
        if w == 0 or h == 0 or x + w > c.width or y + h > c.height:
            return 5
        data = payload[P.RECT_HEADER:]
        n = w * h
        if coding == P.CODING_RAW and c.codings & 1:
            if len(data) != 2 * n:
                return 6
            pixels = data
        elif coding == P.CODING_QOI and c.codings & 2:
            out = np.empty(n, np.uint16)
            status, _ = _qoi_decode(np.frombuffer(data, np.uint8), out)
            if status != QOI_OK:
                return 6
            pixels = out.astype(">u2").tobytes()
        else:
            return 6
        self.counters["rects"] += 1
        self._window(x, y, w, h)
        self.lcd.data(pixels)
        return 0

    # -- transmit -------------------------------------------------------------
    def _send(self, ptype: int, payload: bytes) -> None:
        self.tx(P.frame(P.build_body(ptype, self.tx_seq, payload)))
        self.tx_seq = (self.tx_seq + 1) & 0xFFFF

    def _send_hello(self, nonce: int, flags: int) -> None:
        c = self.config
        h = P.Hello(P.VERSION, flags, c.width, c.height, P.PIXFMT_RGB565, c.madctl, c.x_offset,
                    c.y_offset, c.max_payload, c.credits, c.codings, self.boot_id, nonce)
        self._send(P.T_HELLO, P.hello_payload(h))

    def _ack(self, seq: int) -> None:
        self.counters["acks"] += 1
        a = P.Ack(self.boot_id, seq, self.base, self.sack, self.frames_done, self.config.credits)
        self._send(P.T_ACK, P.ack_payload(a))

    def _nak(self, reason: int, seq: int = P.NO_SEQ) -> None:
        self.counters["naks"] += 1
        self.counters[_REASON_COUNTER[reason]] += 1
        a = P.Ack(self.boot_id, seq, self.base, self.sack, self.frames_done, reason)
        self._send(P.T_NAK, P.ack_payload(a))
