"""The host driver never gets stuck (issue 14): recovery after any failure, every wait
bounded, degradation on a noisy line, HELLO checked.

These run the real ``Display`` against devices on a simulated line in virtual time
(``link_sim``): the real Python device core with faults in both directions, and a zoo
of hostile devices.  The time bounds are checked on the virtual clock, so they are
exact and independent of the machine's load.
"""
from __future__ import annotations

import types

import numpy as np
import pytest

import rasterjit.hw.display as display_module
from rasterjit.hw import Display, LinkError, LinkTimeout
from rasterjit.hw import protocol as P
from rasterjit.hw.device import DeviceConfig
from rasterjit.hw.emulator import FaultConfig

from hw_helpers import gradient_frame, moving_square
from link_sim import Board, Clock, Scripted, SimLine, eof_id

TIMEOUT = 1.0
SLACK = 0.02   # the driver's read poll (3 ms) and one write's time on the simulated line


@pytest.fixture
def clock(monkeypatch):
    c = Clock()
    monkeypatch.setattr(display_module, "time", types.SimpleNamespace(monotonic=c.monotonic, sleep=c.sleep))
    return c


def board(clock, faults: FaultConfig | None = None, **config) -> Board:
    return Board(SimLine(clock, faults=faults), DeviceConfig(**config) if config else None)


def display(b, **kw) -> Display:
    return Display("sim://board", serial=b.line, timeout=kw.pop("timeout", TIMEOUT), **kw)


def frames(n: int, h: int = 128, w: int = 160, seed: int = 8) -> list[np.ndarray]:
    base = gradient_frame(h, w, seed=seed)
    return [moving_square(i, base, size=min(12, h // 2, w // 2)) for i in range(n)]


# -- the defects of issue 14 ------------------------------------------------------

def test_after_an_outage_longer_than_the_timeout_the_next_show_recovers(clock):
    """Defect 1: the host-to-device bytes are lost for 3 s after a frame's second packet."""
    b = board(clock)
    disp = display(b)
    f = frames(3)
    disp.show(f[0])
    writes = []

    def outage(t: float) -> bool:
        writes.append(t)
        return len(writes) > 2 and t < writes[2] + 3.0

    b.line.blackout = outage
    with pytest.raises(LinkTimeout):
        disp.show(gradient_frame(seed=99))
    clock.advance_to(writes[2] + 3.0)          # the line is clean again
    for g in f[1:]:
        stats = disp.show(g)
        assert np.array_equal(b.panel(), g)
    assert stats.retransmits == 0


def test_a_device_that_repeats_its_last_ack_and_never_reports_the_frame_done_times_out(clock):
    """Defect 2: a chatty device kept show(timeout=1) waiting for more than 40 s."""
    line = SimLine(clock)
    last: list[bytes] = []

    def answer(dev, ptype, seq, payload):
        if ptype == P.T_SYNC:
            return dev.answer_sync(payload)
        dev.base = (seq + 1) & 0xFFFF
        last[:] = [dev.ack(seq)]          # acknowledges everything, frames_done stays 0
        return last[0]

    Scripted(line, answer)
    disp = Display("sim://chatty", serial=line, timeout=TIMEOUT)
    real_read = line.read

    def chatty_read(n=1):                 # and repeats its last ACK every 20 ms
        if last and int(clock.t * 50) != int((clock.t - line.timeout) * 50):
            line.tx(last[0])
        return real_read(n)

    line.read = chatty_read
    t0 = clock.t
    with pytest.raises(LinkTimeout, match="never reported done"):
        disp.show(np.zeros((16, 16), np.uint16))
    assert clock.t - t0 <= TIMEOUT + SLACK


def test_packet_size_never_exceeds_a_small_devices_max_payload_on_a_lossy_line(clock):
    """Defect 3: after a lossy frame the host picked 96 bytes for a device of 64."""
    b = board(clock, FaultConfig(corrupt=0.01, drop=0.01, seed=2), width=16, height=16, max_payload=64)
    disp = display(b, timeout=5)
    sizes = []
    real_write = b.line.write

    def write(data):
        for raw in data.split(b"\x00")[:-1]:
            sizes.append(len(P.cobs_decode(raw)) - 7)
        return real_write(data)

    b.line.write = write
    for g in frames(20, 16, 16):
        disp.show(g)
        assert np.array_equal(b.panel(), g)
    assert max(sizes) <= 64          # (oversize NAKs still happen: a dropped delimiter joins two packets)


@pytest.mark.parametrize("rate", [0.002, 0.003, 0.005, 0.01])
def test_moderately_noisy_lines_deliver_every_frame(clock, rate):
    """Defect 4: corrupted = dropped byte rate 0.3 % failed every run, 0.5 % at once."""
    b = board(clock, FaultConfig(corrupt=rate, drop=rate, seed=4))
    disp = display(b)
    for g in frames(12):
        disp.show(g)
        assert np.array_equal(b.panel(), g)
    assert disp.totals.retransmits > 0


def test_a_stale_ack_after_the_eofs_ack_does_not_undo_the_frame(clock):
    """Defect 6: a copy of an earlier ACK arriving after the EOF's ACK overwrote frames_done."""
    b = board(clock)
    acks: list[bytes] = []
    real_tx = b.line.tx

    def tx(data):
        real_tx(data)
        ptype = P.parse_body(P.cobs_decode(data[:-1]))[0]
        if ptype == P.T_ACK:
            acks.append(data)
            done = P.parse_ack(P.parse_body(P.cobs_decode(data[:-1]))[2]).frames_done
            if len(acks) > 2 and done == b.done[-1:][0] if b.done else False:
                real_tx(acks[-3])   # a stale copy right behind the ACK that reports the frame

    b.device.tx = tx
    disp = display(b)
    for g in frames(4):
        stats = disp.show(g)
        assert np.array_equal(b.panel(), g)
        assert stats.timeouts == 0


# -- HELLO checked --------------------------------------------------------------------

@pytest.mark.parametrize("field, value", [
    ("max_payload", 10), ("max_payload", 0), ("credits", 0), ("credits", 33), ("codings", 0),
    ("codings", 2), ("codings", 7), ("version", 2), ("pixel_format", 3), ("width", 0), ("height", 0),
    ("width", 5000), ("x_offset", 65535), ("flags", 0x11)])
def test_every_hello_field_is_checked_with_a_message_naming_it(clock, field, value):
    line = SimLine(clock)

    def answer(dev, ptype, seq, payload):
        if ptype == P.T_SYNC:
            fields = {field: value}
            if field == "flags":
                nonce, _ = P.parse_sync(payload)
                return dev.hello(nonce=nonce, **fields)
            return dev.answer_sync(payload, **fields)
        return None

    Scripted(line, answer)
    with pytest.raises(LinkError, match=f"{field} = (0x)?0*{value:x}|{field} = {value}"):
        Display("sim://liar", serial=line, timeout=TIMEOUT)


# -- every wait bounded: the zoo --------------------------------------------------------

def _zoo_device(kind: str):
    state = {"n": 0}

    def answer(dev, ptype, seq, payload):
        state["n"] += 1
        if kind == "endless_hellos":               # never answers our nonce
            return dev.hello() * 3
        if ptype == P.T_SYNC:
            return dev.answer_sync(payload)
        if kind == "silent_after_handshake":
            return None
        if kind == "resets_every_packet":
            dev.boot_id += 1
            return dev.hello()
        if kind == "hello_after_handshake":
            return dev.hello()
        if kind == "no_progress":                  # answers, never acknowledges anything
            return dev.ack(seq, base=dev.base)
        if kind == "acks_unsent":                  # acknowledges sequence numbers never sent
            return dev.ack((seq + 500) & 0xFFFF, base=(seq + 1000) & 0xFFFF)
        if kind == "nak_everything":
            return dev.ack(seq, ptype=P.T_NAK, extra=7)
        if kind == "damage_naks":
            return dev.ack(P.NO_SEQ, ptype=P.T_NAK, extra=1)
        if kind == "never_done":
            dev.base = (seq + 1) & 0xFFFF
            return dev.ack(seq)
        raise AssertionError(kind)

    return answer


@pytest.mark.parametrize("kind", ["silent_after_handshake", "resets_every_packet", "hello_after_handshake",
                                  "no_progress", "acks_unsent", "nak_everything", "damage_naks", "never_done"])
def test_show_returns_or_raises_within_the_timeout_whatever_the_device_does(clock, kind):
    line = SimLine(clock)
    Scripted(line, _zoo_device(kind))
    disp = Display("sim://zoo", serial=line, timeout=TIMEOUT)
    for _ in range(2):
        t0 = clock.t
        with pytest.raises(LinkError):
            disp.show(gradient_frame(16, 16, seed=1))
        assert clock.t - t0 <= TIMEOUT + SLACK   # the bound: timeout after the last progress (the start)


@pytest.mark.parametrize("kind", ["silent", "garbage", "endless_hellos"])
def test_the_constructor_gives_up_within_the_timeout(clock, kind):
    line = SimLine(clock)
    if kind == "garbage":
        rng = np.random.default_rng(5)
        real_read = line.read

        def read(n=1):
            line.tx(rng.integers(0, 256, 64, dtype=np.uint8).tobytes())
            return real_read(n)

        line.read = read
        Scripted(line, lambda *a: None)
    elif kind == "silent":
        Scripted(line, lambda *a: None)
    else:
        Scripted(line, _zoo_device(kind))
    t0 = clock.t
    with pytest.raises(LinkTimeout, match="no handshake"):
        Display("sim://zoo", serial=line, timeout=TIMEOUT)
    assert clock.t - t0 <= TIMEOUT + SLACK


def _wrapped_board(clock, rewrite):
    """The real device core whose answers pass through ``rewrite(list of frames) -> frames``."""
    b = board(clock)
    real_tx = b.line.tx
    pending: list[bytes] = []

    def tx(data):
        pending.append(data)
        for out in rewrite(pending):
            real_tx(out)

    b.device.tx = tx
    return b


def test_lying_credits_shrink_the_window_and_frames_still_arrive(clock):
    # losses open gaps in the device's window, so packets land more than 3 past its base
    b = board(clock, FaultConfig(corrupt=0.002, drop=0.002, seed=3), credits=3)
    real_tx = b.line.tx

    def tx(data):   # the HELLO says 32 credits, the device holds 3
        body = P.cobs_decode(data[:-1])
        ptype, seq, payload = P.parse_body(body)
        if ptype == P.T_HELLO:
            h = P.parse_hello(payload)
            data = P.frame(P.build_body(ptype, seq, P.hello_payload(P.Hello(**{**h.__dict__, "credits": 32}))))
        real_tx(data)

    b.device.tx = tx
    disp = display(b)
    for g in frames(6):
        disp.show(g)
        assert np.array_equal(b.panel(), g)
    assert disp.hello.credits == 32 and disp.window <= 3
    assert b.device.counters["out_of_window"] > 0


def test_duplicated_and_out_of_order_answers_still_deliver_every_frame(clock):
    state = {"k": 0}

    def rewrite(pending):
        state["k"] += 1
        if state["k"] % 3 == 0:            # every third answer twice
            out = pending[:] + pending[-1:]
        elif state["k"] % 5 == 0 and len(pending) == 1:
            return []                       # held back: goes out after the next one
        else:
            out = pending[::-1]
        pending.clear()
        return out

    b = _wrapped_board(clock, rewrite)
    disp = display(b)
    for g in frames(6):
        disp.show(g)
        assert np.array_equal(b.panel(), g)


def test_a_swapped_device_is_handshaken_and_gets_the_whole_frame(clock):
    b = board(clock)
    disp = display(b)
    f = frames(3)
    disp.show(f[0])
    b.reset()                              # another board (new boot id) on the same port
    b.line.reset_input_buffer()
    stats = disp.show(f[1])
    assert stats.resets == 1 and stats.full
    assert np.array_equal(b.panel(), f[1])


# -- chaos ---------------------------------------------------------------------------

@pytest.mark.parametrize("seed", [2, 3, 4])
def test_chaos_both_ways_every_frame_exact(clock, seed):
    """Corruption, drops, duplicated bytes and garbage bursts in both directions, resets and
    stalls: an animation loop that catches LinkError puts every frame on the panel."""
    faults = FaultConfig(corrupt=0.004, drop=0.004, duplicate=0.002, garbage=0.0005,
                         answer_corrupt=0.004, answer_drop=0.004, answer_duplicate=0.002,
                         answer_garbage=0.0005, reset_prob=0.001, reset_after=(200,), stall_prob=0.005,
                         stall_ms=300, seed=seed)
    b = board(clock, faults)
    disp = display(b, timeout=5.0)
    failures = 0
    for i, g in enumerate(frames(40, seed=seed)):
        for attempt in range(3):
            try:
                stats = disp.show(g)
                break
            except LinkError:
                failures += 1
        # the panel when the device reported the frame done (a reset may clear it right after)
        assert np.array_equal(b.snapshots[stats.frame], g), f"frame {i} differs on the panel"
    counts = b.line.faults.counts
    assert counts["resets"] > 0 and counts["stalls"] > 0 and counts["garbage_bursts"] > 0
    assert counts["answer_dropped"] > 0 and counts["duplicated"] > 0
    assert disp.totals.resets == counts["resets"]
    assert failures == 0


def test_one_percent_corrupted_and_one_percent_dropped_both_ways_nothing_raises(clock):
    faults = FaultConfig(corrupt=0.01, drop=0.01, answer_corrupt=0.01, answer_drop=0.01, seed=11)
    b = board(clock, faults)
    disp = display(b, timeout=5.0)
    for i, g in enumerate(frames(30)):
        disp.show(g)
        assert np.array_equal(b.panel(), g), f"frame {i} differs on the panel"
    assert disp.totals.packet_size < 1024      # it adapted down...


def test_packet_size_shrinks_inside_a_frame_and_grows_back_on_a_clean_line(clock):
    b = board(clock, FaultConfig(corrupt=0.01, drop=0.01, seed=6))
    disp = display(b)
    first = disp.show(gradient_frame(seed=1))    # a whole frame, starting at 1024-byte packets
    assert first.packet_size < 300
    b.line.faults.cfg.corrupt = b.line.faults.cfg.drop = 0.0
    sizes = [disp.show(g).packet_size for g in frames(60)]
    assert sizes[-1] == 1024 and sizes == sorted(sizes)


def test_best_packet_size_maximises_the_goodput_bound():
    from rasterjit.hw.display import FRAMING, best_packet_size

    def bound(n, p):
        return n / (n + FRAMING) * (1 - p) ** (n + FRAMING)

    for p in (0.0005, 0.001, 0.003, 0.01, 0.03):
        n = best_packet_size(p, 65535) - P.RECT_HEADER
        assert bound(n, p) >= max(bound(k, p) for k in range(1, 5000)) * 0.999
    assert best_packet_size(0.0, 1024) == 1024 and best_packet_size(0.5, 1024) == 24
    assert best_packet_size(0.01, 20) == 20


def test_on_a_noisy_line_idle_copies_make_good_most_losses_without_a_timer(clock):
    """Issue 14: at 1 % both ways a lost packet or answer at the window's edge or the frame's
    end is made good by a copy sent while the line would idle, not by waiting for a timer
    (the driver without copies waited out about two expiries a frame here)."""
    faults = FaultConfig(corrupt=0.005, drop=0.005, answer_corrupt=0.005, answer_drop=0.005, seed=21)
    b = board(clock, faults)
    disp = display(b, timeout=5.0)
    f = frames(31)
    disp.show(f[0])
    stats = [disp.show(g) for g in f[1:]]
    assert np.array_equal(b.panel(), f[-1])
    assert sum(s.retransmits for s in stats) > 100          # the line is lossy
    assert sum(s.timeouts for s in stats) <= len(stats) // 4


def test_late_answers_on_a_clean_line_neither_shrink_the_packets_nor_flood_the_line(clock):
    """A device whose answers come late (a loaded host or board) makes the timer expire;
    an expiry resends one packet and proves nothing lost, so the packets stay at the
    device's maximum and the retransmits stay few."""
    b = board(clock)
    real_tx = b.line.tx
    rng = np.random.default_rng(5)

    def late_tx(data):
        if rng.random() < 0.05:
            b.line._back_free += 0.08     # this answer, and those behind it, 80 ms late
        real_tx(data)

    b.line.tx = late_tx
    b.device.tx = late_tx
    disp = display(b)
    f = frames(40)
    for g in f:
        stats = disp.show(g)
        assert np.array_equal(b.panel(), g)
    assert disp.totals.timeouts > 0                         # the timer did expire
    assert stats.packet_size == 1024
    assert disp.totals.retransmits <= 2 * disp.totals.timeouts
