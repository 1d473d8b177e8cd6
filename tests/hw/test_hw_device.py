"""The device side against bad input (hypothesis), and the C core against the Python one.

Both cores get the same byte streams: random bytes, mutated valid packets, and
packets with a good CRC but bad content.  They must never raise, never write
outside the panel, answer every frame, count every rejection, and (C vs
Python) put identical bytes on the SPI bus and on the link.
"""
from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rasterjit.hw import protocol as P
from rasterjit.hw.coding import qoi_decode, qoi_encode
from rasterjit.hw.device import COUNTERS, Device, DeviceConfig
from rasterjit.hw.display import plan_frame
from rasterjit.hw.st7735 import GRAM_COLS, GRAM_ROWS, ST7735

CONFIG = DeviceConfig(width=160, height=128, madctl=0x60, x_offset=0, y_offset=0, max_payload=512, credits=8)
SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


class Board:
    """A device core driving a recorded ST7735 model."""

    def __init__(self, core: str, config: DeviceConfig = CONFIG) -> None:
        self.model = ST7735(seed=3)
        self.events: list[tuple[str, object]] = []
        self.tx: list[bytes] = []
        cls = Device
        if core == "c":
            from rasterjit.hw.cdevice import CDevice
            cls = CDevice
        self.core = cls(config, self, self.tx.append, boot_id=0x1234)
        self.outside = ~self.panel_cells(config)
        self.gram_at_boot = self.model.gram.copy()

    @staticmethod
    def panel_cells(c: DeviceConfig) -> np.ndarray:
        m = ST7735()
        m.madctl = c.madctl
        y, x = np.mgrid[0:c.height, 0:c.width]
        pc, pr = m.physical(x + c.x_offset, y + c.y_offset)
        inside = np.zeros((GRAM_ROWS, GRAM_COLS), bool)
        inside[pr, pc] = True
        return inside

    # the SPI bus
    def command(self, cmd: int) -> None:
        self.events.append(("C", cmd))
        self.model.command(cmd)

    def data(self, data: bytes) -> None:
        if self.events and self.events[-1][0] == "D":
            self.events[-1] = ("D", self.events[-1][1] + bytes(data))
        else:
            self.events.append(("D", bytes(data)))
        self.model.data(data)

    def feed(self, data: bytes) -> None:
        self.core.feed(data)

    def responses(self) -> list[tuple[int, int, bytes]]:
        out = []
        for raw in P.FrameSplitter().feed(b"".join(self.tx)):
            out.append(P.parse_body(P.cobs_decode(raw)))
        return out

    def check_invariants(self) -> None:
        assert self.model.dropped_writes == 0
        assert np.array_equal(self.model.gram[self.outside], self.gram_at_boot[self.outside]), \
            "the device wrote outside the panel"
        counters = self.core.counters
        # one answer (ACK, NAK or HELLO) per frame received, plus the HELLO at boot
        assert len(self.responses()) == counters["frames_in"] + 1


def packet(ptype: int, seq: int, payload: bytes) -> bytes:
    return P.frame(P.build_body(ptype, seq, payload))


def sync(seq: int = 0) -> bytes:
    return packet(P.T_SYNC, 0, P.sync_payload(99, seq))


def valid_stream(frame: np.ndarray, max_payload: int = 512) -> list[bytes]:
    payloads, _, _ = plan_frame(frame, None, max_payload)
    out = [sync()]
    out += [packet(P.T_RECT, i, p) for i, p in enumerate(payloads)]
    out.append(packet(P.T_EOF, len(payloads), struct.pack("<I", 1)))
    return out


def small_frame(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    f = np.repeat(rng.integers(0, 65536, (128, 20), dtype=np.uint16), 8, axis=1)
    return f


@pytest.fixture(params=["python", "c"])
def core(request):
    if request.param == "c":
        request.getfixturevalue("c_core")
    return request.param


# --- valid traffic ----------------------------------------------------------

def test_valid_frame_lands_on_the_panel_and_is_reported_done(core):
    b = Board(core)
    f = small_frame(1)
    for p in valid_stream(f):
        b.feed(p)
    assert np.array_equal(b.model.view_rgb565(160, 128), f)
    last = P.parse_ack(b.responses()[-1][2])
    assert last.frames_done == 1
    b.check_invariants()


def test_out_of_order_packets_in_the_window_are_applied_and_acknowledged_selectively(core):
    b = Board(core)
    f = small_frame(2)
    pk = valid_stream(f)
    b.feed(pk[0])
    b.feed(pk[2])                  # seq 1 before seq 0
    a = P.parse_ack(b.responses()[-1][2])
    assert a.base == 0 and a.sack == 1
    for p in [pk[1]] + pk[3:]:
        b.feed(p)
    assert np.array_equal(b.model.view_rgb565(160, 128), f)
    b.feed(pk[1])                  # a late duplicate: acknowledged, not reapplied
    assert b.core.counters["duplicates"] == 1
    b.check_invariants()


# --- crafted bad packets: each rejected, counted, nothing written ----------

def _rect(x, y, w, h, coding, data):
    return P.rect_payload(x, y, w, h, coding, data)


BAD = {
    "bad_crc": lambda: P.frame(P.build_body(P.T_RECT, 0, _rect(0, 0, 1, 1, 0, b"\xff\xff"))[:-1] + b"\x01"),
    "oversize": lambda: packet(P.T_RECT, 0, _rect(0, 0, 160, 2, 0, b"\x55" * 640)[:9] + b"\x55" * 600),
    "bad_window": lambda: packet(P.T_RECT, 0, _rect(150, 0, 11, 1, 0, b"\x11\x22" * 11)),
    "bad_window_zero": lambda: packet(P.T_RECT, 0, _rect(0, 0, 0, 1, 0, b"")),
    "bad_window_y": lambda: packet(P.T_RECT, 0, _rect(0, 120, 1, 9, 0, b"\x11\x22" * 9)),
    "bad_pixels_raw": lambda: packet(P.T_RECT, 0, _rect(0, 0, 4, 4, 0, b"\x11\x22" * 15)),
    "bad_pixels_overrun": lambda: packet(P.T_RECT, 0, _rect(0, 0, 4, 4, 1, qoi_encode(np.arange(17, dtype=np.uint16)))),
    "bad_pixels_long_run": lambda: packet(P.T_RECT, 0, _rect(0, 0, 4, 4, 1, b"\xff\x00")),
    "bad_pixels_underrun": lambda: packet(P.T_RECT, 0, _rect(0, 0, 4, 4, 1, b"\xc0")),
    "bad_pixels_truncated": lambda: packet(P.T_RECT, 0, _rect(0, 0, 1, 1, 1, b"\xfe\x12")),
    "bad_pixels_coding": lambda: packet(P.T_RECT, 0, _rect(0, 0, 1, 1, 7, b"\x12\x34")),
    "unknown_type": lambda: packet(0x42, 0, b"hello"),
    "out_of_window": lambda: packet(P.T_RECT, 8, _rect(0, 0, 1, 1, 0, b"\x12\x34")),
    "bad_length": lambda: packet(P.T_EOF, 0, b"\x01\x02"),
    "bad_cobs": lambda: b"\x09\x01\x02\x00",
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_packet_is_rejected_counted_and_writes_nothing(core, case):
    b = Board(core)
    b.feed(sync())
    gram = b.model.gram.copy()
    before = dict(b.core.counters)
    b.feed(BAD[case]())
    after = b.core.counters
    counter = case.split("_zero")[0].split("_y")[0]
    counter = "bad_pixels" if counter.startswith("bad_pixels") else counter
    assert after[counter] == before[counter] + 1
    assert after["naks"] == before["naks"] + 1
    assert np.array_equal(b.model.gram, gram)
    ptype, _, payload = b.responses()[-1]
    assert ptype == P.T_NAK
    b.check_invariants()


def test_data_before_sync_is_answered_with_hello(core):
    b = Board(core)
    b.feed(packet(P.T_RECT, 0, _rect(0, 0, 1, 1, 0, b"\x12\x34")))
    ptype, _, payload = b.responses()[-1]
    assert ptype == P.T_HELLO and P.parse_hello(payload).booted
    assert b.core.counters["unsynced"] == 1


# --- hypothesis: random and mutated streams --------------------------------

def _mutate(stream: bytes, draw_ops) -> bytes:
    a = bytearray(stream)
    for kind, pos, val in draw_ops:
        if not a:
            break
        i = pos % len(a)
        if kind == 0:
            a[i] ^= val or 1
        elif kind == 1:
            del a[i]
        elif kind == 2:
            a.insert(i, val)
        else:
            a[i:i] = a[i:i + val % 40]
    return bytes(a)


ops = st.lists(st.tuples(st.integers(0, 3), st.integers(0, 1 << 20), st.integers(0, 255)), max_size=12)


def _run_both(stream: bytes, chunk: int) -> None:
    boards = [Board("python"), Board("c")]
    for b in boards:
        for i in range(0, len(stream), chunk):
            b.feed(stream[i:i + chunk])
        b.check_invariants()
    py, c = boards
    assert py.events == c.events, "C and Python cores drove the panel differently"
    assert b"".join(py.tx) == b"".join(c.tx), "C and Python cores answered differently"
    assert py.core.counters == c.core.counters


@SETTINGS
@given(seed=st.integers(0, 1000), mutations=ops, chunk=st.integers(1, 700))
def test_mutated_valid_streams_never_write_outside_and_both_cores_agree(c_core, seed, mutations, chunk):
    stream = b"".join(valid_stream(small_frame(seed)))
    _run_both(_mutate(stream, mutations), chunk)


@SETTINGS
@given(data=st.binary(max_size=3000), chunk=st.integers(1, 500))
def test_random_bytes_never_write_outside_and_both_cores_agree(c_core, data, chunk):
    _run_both(sync() + data, chunk)


@SETTINGS
@given(x=st.integers(0, 0xFFFF), y=st.integers(0, 0xFFFF), w=st.integers(0, 0xFFFF), h=st.integers(0, 0xFFFF),
       coding=st.integers(0, 3), body=st.binary(max_size=500), seq=st.integers(0, 0xFFFF),
       ptype=st.sampled_from([P.T_RECT, P.T_EOF, P.T_SYNC, 0x00, 0x7F, 0xFF]))
def test_well_formed_packets_with_any_fields_are_safe_and_both_cores_agree(c_core, x, y, w, h, coding, body, seq, ptype):
    payload = _rect(x, y, w, h, coding, body) if ptype == P.T_RECT else body[:8]
    _run_both(sync() + packet(ptype, seq, payload), 97)


@SETTINGS
@given(pixels=st.lists(st.integers(0, 0xFFFF), max_size=600), runs=st.lists(st.integers(1, 400), max_size=8))
def test_qoi565_round_trip(pixels, runs):
    px = np.array(pixels + sum(([v] * r for v, r in zip(pixels, runs)), []), dtype=np.uint16)
    code = qoi_encode(px)
    out, status = qoi_decode(code, px.size)
    assert status == 0 and np.array_equal(out, px)


@SETTINGS
@given(code=st.binary(max_size=300), n=st.integers(0, 400))
def test_c_and_python_qoi565_decoders_agree_on_any_bytes(c_core, code, n):
    _, status = qoi_decode(code, n)
    assert c_core.rj_qoi_check(code, len(code), n) == status


@SETTINGS
@given(data=st.binary(max_size=2000))
def test_cobs_round_trip_has_no_zero_bytes(data):
    enc = P.cobs_encode(data)
    assert 0 not in enc and P.cobs_decode(enc) == data


def test_crc32_check_value_and_c_agrees(c_core):
    assert P.crc32(b"123456789") == 0xCBF43926
    assert c_core.rj_crc32(b"123456789", 9) == 0xCBF43926
    blob = bytes(range(256)) * 5
    assert c_core.rj_crc32(blob, len(blob)) == P.crc32(blob)


def test_counters_cover_every_nak_reason():
    from rasterjit.hw.device import _REASON_COUNTER
    assert set(_REASON_COUNTER) == set(P.REASONS)
    assert set(_REASON_COUNTER.values()) <= set(COUNTERS)


@SETTINGS
@given(h=st.integers(1, 40), w=st.integers(1, 60), seed=st.integers(0, 10_000), p=st.sampled_from([0.002, 0.05, 0.5]))
def test_dirty_rects_cover_every_change_inside_the_frame_without_overlap(h, w, seed, p):
    from rasterjit.hw.display import dirty_rects
    mask = np.random.default_rng(seed).random((h, w)) < p
    count = np.zeros((h, w), int)
    for x, y, rw, rh in dirty_rects(mask):
        assert rw >= 1 and rh >= 1 and x + rw <= w and y + rh <= h
        count[y:y + rh, x:x + rw] += 1
    assert (count[mask] == 1).all() and count.max() <= 1   # covered once: packets of a frame are disjoint


@SETTINGS
@given(seed=st.integers(0, 10_000), change=st.sampled_from([0.0, 0.001, 0.05, 1.0]),
       packet=st.sampled_from([64, 200, 1024]), allow_qoi=st.booleans())
def test_planned_packets_rebuild_the_frame_from_the_reference(seed, change, packet, allow_qoi):
    rng = np.random.default_rng(seed)
    ref = np.repeat(rng.integers(0, 65536, (30, 10), dtype=np.uint16), 5, axis=1)
    new = ref.copy()
    hit = rng.random(ref.shape) < change
    new[hit] = rng.integers(0, 65536, int(hit.sum()), dtype=np.uint16)
    payloads, _, changed = plan_frame(new, ref, packet, allow_qoi)
    assert changed == int((new != ref).sum())
    panel = ref.copy()
    for pl in payloads:
        assert len(pl) <= packet
        x, y, w, h, coding = P.parse_rect_header(pl)
        assert allow_qoi or coding == P.CODING_RAW
        data = pl[P.RECT_HEADER:]
        px = qoi_decode(data, w * h)[0] if coding == P.CODING_QOI else np.frombuffer(data, ">u2")
        panel[y:y + h, x:x + w] = np.asarray(px, np.uint16).reshape(h, w)
    assert np.array_equal(panel, new)


def test_raw_only_packets_hold_as_many_whole_rows_as_fit():
    frame = np.random.default_rng(3).integers(0, 65536, (128, 160), dtype=np.uint16)
    payloads, _, _ = plan_frame(frame, None, 1024, allow_qoi=False)
    per_packet = (1024 - P.RECT_HEADER) // (2 * 160)                  # 3 rows of 160 pixels
    assert len(payloads) == -(-128 // per_packet)
    assert all(P.parse_rect_header(p)[3] == per_packet for p in payloads[:-1])
