"""The wire format of hw/PROTOCOL.md: COBS framing, CRC-32, packet layouts.

Every packet on the wire is ``COBS(body) 0x00`` (PROTOCOL section 2) where
``body = type u8 | seq u16 | payload | crc32 u32`` (all integers little-endian,
pixels big-endian RGB565).  This module only builds and parses bodies; the
state machines live in :mod:`rasterjit.hw.device` and :mod:`rasterjit.hw.display`.
"""
from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass

__all__ = [
    "VERSION", "T_SYNC", "T_RECT", "T_EOF", "T_HELLO", "T_ACK", "T_NAK",
    "CODING_RAW", "CODING_QOI", "PIXFMT_RGB565", "NO_SEQ", "MAX_WINDOW", "REASONS",
    "cobs_encode", "cobs_decode", "crc32", "build_body", "parse_body", "frame",
    "FrameSplitter", "Hello", "Ack", "PacketError",
    "hello_payload", "parse_hello", "ack_payload", "parse_ack", "rect_payload", "parse_rect_header",
]

VERSION = 1

# packet types (PROTOCOL section 3)
T_SYNC = 0x01
T_RECT = 0x10
T_EOF = 0x11
T_HELLO = 0x81
T_ACK = 0x82
T_NAK = 0x83

CODING_RAW = 0
CODING_QOI = 1
PIXFMT_RGB565 = 0x05
NO_SEQ = 0xFFFF
MAX_WINDOW = 32
HEADER = 3
CRC = 4
RECT_HEADER = 9

# NAK reasons (PROTOCOL section 5)
REASONS = {
    1: "bad CRC",
    2: "bad COBS or packet too short",
    3: "packet longer than the device buffer",
    4: "unknown packet type",
    5: "window outside the panel",
    6: "pixel data does not fill the window exactly",
    7: "sequence number outside the receive window",
    8: "bad payload length",
}


class PacketError(ValueError):
    """A body that is not a valid packet (the message says why)."""


def cobs_encode(data: bytes) -> bytes:
    """Consistent Overhead Byte Stuffing of ``data`` (no trailing delimiter; PROTOCOL 2.1)."""
    out = bytearray()
    for part in bytes(data).split(b"\x00"):
        while len(part) >= 254:
            out.append(0xFF)
            out += part[:254]
            part = part[254:]
        out.append(len(part) + 1)
        out += part
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    """Invert :func:`cobs_encode`; raises :class:`PacketError` on a malformed block."""
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        code = data[i]
        end = i + code
        if code == 0 or end > n:
            raise PacketError("COBS: bad block length")
        block = data[i + 1:end]
        if 0 in block:
            raise PacketError("COBS: zero byte inside a frame")
        out += block
        i = end
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)


def crc32(data: bytes) -> int:
    """CRC-32 (IEEE 802.3, zlib; PROTOCOL section 2)."""
    return zlib.crc32(data) & 0xFFFFFFFF


def build_body(ptype: int, seq: int, payload: bytes = b"") -> bytes:
    """``type | seq | payload | crc32`` (PROTOCOL section 2)."""
    head = struct.pack("<BH", ptype, seq & 0xFFFF) + payload
    return head + struct.pack("<I", crc32(head))


def frame(body: bytes) -> bytes:
    """The bytes on the wire for one body: COBS plus the 0x00 delimiter."""
    return cobs_encode(body) + b"\x00"


def parse_body(body: bytes) -> tuple[int, int, bytes]:
    """Check the CRC of a decoded body and return ``(type, seq, payload)``."""
    if len(body) < HEADER + CRC:
        raise PacketError(f"packet of {len(body)} bytes is shorter than the 7-byte minimum")
    (want,) = struct.unpack_from("<I", body, len(body) - CRC)
    if crc32(body[:-CRC]) != want:
        raise PacketError("bad CRC")
    ptype, seq = struct.unpack_from("<BH", body)
    return ptype, seq, body[HEADER:-CRC]


class FrameSplitter:
    """Cut a byte stream into COBS frames at 0x00 delimiters (resynchronises
    after any lost or corrupted byte: the next delimiter starts afresh)."""

    def __init__(self, limit: int = 1 << 16) -> None:
        self._buf = bytearray()
        self._limit = limit
        self.oversize = 0

    def feed(self, data: bytes) -> list[bytes]:
        """Append ``data`` and return the complete (still COBS-encoded) frames."""
        self._buf += data
        if b"\x00" not in data:
            self._trim()
            return []
        parts = self._buf.split(b"\x00")
        self._buf = bytearray(parts.pop())
        self._trim()
        return [bytes(p) for p in parts if p]

    def _trim(self) -> None:
        if len(self._buf) > self._limit:
            self._buf.clear()
            self.oversize += 1


# ---------------------------------------------------------------------------
# payloads (PROTOCOL section 4)

_HELLO = struct.Struct("<BBHHBBHHHBBII")
_ACK = struct.Struct("<IHHIIB")
_RECT = struct.Struct("<HHHHB")
_SYNC = struct.Struct("<IH")


@dataclass(frozen=True)
class Hello:
    """The device's handshake (PROTOCOL section 4.2)."""

    version: int
    flags: int
    width: int
    height: int
    pixel_format: int
    madctl: int
    x_offset: int
    y_offset: int
    max_payload: int
    credits: int
    codings: int
    boot_id: int
    nonce: int

    @property
    def booted(self) -> bool:
        """True when the device has not been synchronised since it booted."""
        return bool(self.flags & 0x02)


def hello_payload(h: Hello) -> bytes:
    """Serialise a :class:`Hello`."""
    return _HELLO.pack(h.version, h.flags, h.width, h.height, h.pixel_format, h.madctl,
                       h.x_offset, h.y_offset, h.max_payload, h.credits, h.codings,
                       h.boot_id, h.nonce)


def parse_hello(payload: bytes) -> Hello:
    """Parse a HELLO payload."""
    if len(payload) != _HELLO.size:
        raise PacketError(f"HELLO payload must be {_HELLO.size} bytes, got {len(payload)}")
    return Hello(*_HELLO.unpack(payload))


@dataclass(frozen=True)
class Ack:
    """An ACK or NAK (PROTOCOL section 4.4): the receive window and progress."""

    boot_id: int
    seq: int
    base: int
    sack: int
    frames_done: int
    extra: int  # credits for an ACK, the reason for a NAK

    def received(self, seq: int) -> bool:
        """Whether the device reports ``seq`` as received."""
        d = (seq - self.base) & 0xFFFF
        if d >= 0x8000:
            return True
        return 1 <= d <= MAX_WINDOW and bool(self.sack >> (d - 1) & 1)


def ack_payload(a: Ack) -> bytes:
    """Serialise an :class:`Ack`."""
    return _ACK.pack(a.boot_id, a.seq, a.base, a.sack, a.frames_done, a.extra)


def parse_ack(payload: bytes) -> Ack:
    """Parse an ACK/NAK payload."""
    if len(payload) != _ACK.size:
        raise PacketError(f"ACK payload must be {_ACK.size} bytes, got {len(payload)}")
    return Ack(*_ACK.unpack(payload))


def rect_payload(x: int, y: int, w: int, h: int, coding: int, data: bytes) -> bytes:
    """RECT payload: window ``(x, y, w, h)``, coding, pixel data."""
    return _RECT.pack(x, y, w, h, coding) + data


def parse_rect_header(payload: bytes) -> tuple[int, int, int, int, int]:
    """``(x, y, w, h, coding)`` of a RECT payload."""
    if len(payload) < RECT_HEADER:
        raise PacketError(f"RECT payload of {len(payload)} bytes is shorter than its 9-byte header")
    return _RECT.unpack_from(payload)


def sync_payload(nonce: int, start_seq: int) -> bytes:
    """SYNC payload: the host's nonce and the first sequence number it will use."""
    return _SYNC.pack(nonce, start_seq)


def parse_sync(payload: bytes) -> tuple[int, int]:
    """``(nonce, start_seq)`` of a SYNC payload."""
    if len(payload) != _SYNC.size:
        raise PacketError(f"SYNC payload must be {_SYNC.size} bytes, got {len(payload)}")
    return _SYNC.unpack(payload)
