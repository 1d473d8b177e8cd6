"""Host driver against a real emulator process: lossless, faults, resets, timeouts."""
from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from rasterjit.hw import Display, FrameError, LinkError, LinkTimeout
from rasterjit.hw.st7735 import rgb565_to_rgb888

from hw_helpers import gradient_frame, moving_square


@pytest.mark.parametrize("transport", ["--pty", "--tcp"])
@pytest.mark.parametrize("core", ["python", "c"])
def test_show_puts_the_frame_on_the_panel_bit_for_bit(emulator, transport, core, request):
    if core == "c":
        request.getfixturevalue("c_core")
    args = [transport] + (["127.0.0.1:0"] if transport == "--tcp" else []) + ["--core", core]
    emu = emulator(*args)
    frames = [gradient_frame(seed=1), gradient_frame(seed=2)[::-1].copy()]
    frames.append(moving_square(3, frames[1]))
    with Display(emu.url, timeout=10) as disp:
        assert (disp.width, disp.height) == (160, 128)
        for f in frames:
            stats = disp.show(f)
            assert np.array_equal(emu.panel(), f)
        # only the square changed: far fewer bytes than the frame
        assert stats.changed_pixels < 2 * 12 * 12
        assert stats.wire_bytes < 0.05 * stats.raw_bytes
        assert stats.retransmits == 0 and stats.resets == 0


def test_show_accepts_rgb_arrays_and_objects_with_rgb565(emulator):
    emu = emulator("--pty")
    rgb = rgb565_to_rgb888(gradient_frame(seed=5))

    class Picture:
        def rgb565(self):
            return gradient_frame(seed=6)

    with Display(emu.url) as disp:
        disp.show(rgb)
        assert np.array_equal(emu.panel(), gradient_frame(seed=5))
        disp.show(Picture())
        assert np.array_equal(emu.panel(), gradient_frame(seed=6))


def test_unchanged_frame_costs_only_the_end_of_frame_marker(emulator):
    emu = emulator("--pty")
    f = gradient_frame(seed=3)
    with Display(emu.url) as disp:
        disp.show(f)
        stats = disp.show(f)
    assert stats.packets == 1 and stats.changed_pixels == 0 and stats.wire_bytes < 20


def test_portrait_panel_with_offsets_and_bgr(emulator):
    emu = emulator("--pty", "--size", "128x160", "--offsets", "2,1", "--panel-bgr")
    f = gradient_frame(160, 128, seed=4)
    with Display(emu.url) as disp:
        assert (disp.width, disp.height) == (128, 160)
        assert (disp.hello.x_offset, disp.hello.y_offset) == (2, 1)
        assert disp.hello.madctl & 0x08   # BGR set for a BGR panel
        disp.show(f)
    assert np.array_equal(emu.panel(), f)


def test_wrong_frame_size_is_refused_with_both_sizes_named(emulator):
    emu = emulator("--pty")
    with Display(emu.url) as disp:
        with pytest.raises(FrameError, match="100x50 but the panel is 160x128"):
            disp.show(np.zeros((50, 100), np.uint16))
        with pytest.raises(FrameError, match="float64"):
            disp.show(np.zeros((128, 160)))


@pytest.mark.parametrize("core", ["python", "c"])
def test_faults_120_frames_all_exact_with_retransmits_and_two_resets(emulator, core, request):
    """0.1 % corrupted and 0.1 % dropped bytes, two resets: every frame ends on the panel exactly."""
    if core == "c":
        request.getfixturevalue("c_core")
    emu = emulator("--pty", "--corrupt", "0.001", "--drop", "0.001", "--reset-after", "60,200",
                   "--seed", "7", "--core", core)
    base = gradient_frame(seed=8)
    t0 = time.monotonic()
    with Display(emu.url, timeout=10) as disp:
        for i in range(120):
            f = moving_square(i, base)
            disp.show(f)
            assert np.array_equal(emu.panel(), f), f"frame {i} differs on the panel"
        totals = disp.totals
    stats = emu.stats()
    assert stats["resets"] == 2 and totals.resets == 2
    assert totals.retransmits > 0 and totals.naks > 0
    assert stats["faults"]["corrupted"] > 0 and stats["faults"]["dropped"] > 0
    assert stats["device"]["bad_crc"] + stats["device"]["bad_cobs"] > 0
    assert stats["lcd_dropped_writes"] == 0
    assert time.monotonic() - t0 < 120   # bounded: a hang would end here, not in CI's limit


def test_device_reset_is_detected_and_answered_with_a_full_frame(emulator):
    # the board resets after its 19th received packet: during frame 1 (SYNC + 16 RECTs +
    # EOF = 18 packets) or early in frame 2, depending on how many SYNCs the handshake took
    emu = emulator("--pty", "--reset-after", "19")
    base = gradient_frame(seed=9)
    with Display(emu.url) as disp:
        stats = []
        for i in range(4):
            f = moving_square(i, base)
            stats.append(disp.show(f))
            assert np.array_equal(emu.panel(), f), f"frame {i} differs"
    assert emu.stats()["resets"] == 1
    assert [s.resets for s in stats].count(1) == 1 and sum(s.resets for s in stats) == 1
    hit = next(k for k, s in enumerate(stats) if s.resets)
    assert stats[hit].full                          # answered with the whole frame
    assert stats[hit].packets >= 17
    assert not any(s.full for s in stats[hit + 1:])  # then back to changes only


def test_stalls_and_pacing_still_lossless(emulator):
    emu = emulator("--pty", "--baud", "921600", "--stall-prob", "0.05", "--stall-ms", "100", "--seed", "3")
    base = gradient_frame(seed=10)
    with Display(emu.url, timeout=5) as disp:
        for i in range(6):
            disp.show(moving_square(i, base))
            assert np.array_equal(emu.panel(), moving_square(i, base))
    assert emu.stats()["faults"]["stalls"] > 0


def test_no_device_times_out_with_a_clear_message():
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)   # accepts, never answers
    port = srv.getsockname()[1]
    t0 = time.monotonic()
    with pytest.raises(LinkTimeout, match="no handshake"):
        Display(f"socket://127.0.0.1:{port}", timeout=0.5)
    assert time.monotonic() - t0 < 5
    srv.close()


def test_device_that_dies_mid_run_raises_link_error_not_a_hang(emulator):
    emu = emulator("--tcp", "127.0.0.1:0")
    disp = Display(emu.url, timeout=1.0)
    disp.show(gradient_frame(seed=11))
    emu.proc.kill()
    emu.proc.wait(10)
    t0 = time.monotonic()
    with pytest.raises(LinkError):
        for i in range(3):
            disp.show(moving_square(i, gradient_frame(seed=11)))
    assert time.monotonic() - t0 < 10
    assert disp.reference is None   # the next show would send a full frame
    disp.close()


def test_bad_url_is_a_value_error():
    with pytest.raises(ValueError, match="bad port URL"):
        Display("nosuchscheme://x", timeout=0.5)


class NoModemLines:
    """The pty as PortManager sees it: a pty has no modem status lines to poll."""

    cts = dsr = ri = cd = False

    def __init__(self, port) -> None:
        object.__setattr__(self, "_port", port)

    def __getattr__(self, name):
        return getattr(self._port, name)

    def __setattr__(self, name, value) -> None:
        try:
            setattr(self._port, name, value)
        except OSError:   # RTS/DTR/break: no such lines on a pty
            pass


def test_rfc2217_url_through_pyserials_port_manager(emulator):
    """rfc2217://: a real RFC 2217 server (pyserial's PortManager) in front of the emulator's pty."""
    import threading

    import serial
    import serial.rfc2217

    emu = emulator("--pty")
    port = serial.Serial(emu.url, timeout=0.05)
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    stop = threading.Event()

    def serve() -> None:
        conn, _ = srv.accept()
        conn.settimeout(0.05)

        class Connection:   # PortManager writes its telnet negotiation through .write()
            write = conn.sendall

        manager = serial.rfc2217.PortManager(NoModemLines(port), Connection())
        while not stop.is_set():
            try:
                data = conn.recv(4096)
                if not data:
                    break
                port.write(b"".join(manager.filter(data)))
            except socket.timeout:
                pass
            waiting = port.in_waiting
            if waiting:
                conn.sendall(b"".join(manager.escape(port.read(waiting))))
        conn.close()

    t = threading.Thread(target=serve, daemon=True)
    t.start()
    try:
        f = gradient_frame(seed=12)
        with Display(f"rfc2217://127.0.0.1:{srv.getsockname()[1]}?ign_set_control", timeout=10) as disp:
            disp.show(f)
            disp.show(moving_square(4, f))
        assert np.array_equal(emu.panel(), moving_square(4, f))
    finally:
        stop.set()
        t.join(5)
        srv.close()
        port.close()


def test_one_percent_corrupted_and_dropped_both_ways_through_the_emulator(emulator):
    """Issue 14: with 1 % corrupted and 1 % dropped bytes in both directions every frame is exact."""
    emu = emulator("--pty", "--corrupt", "0.01", "--drop", "0.01", "--both-ways", "--seed", "5")
    base = gradient_frame(seed=13)
    with Display(emu.url, timeout=10) as disp:
        for i in range(6):
            f = moving_square(i, base)
            disp.show(f)
            assert np.array_equal(emu.panel(), f), f"frame {i} differs on the panel"
        assert disp.packet_size < 1024
    faults = emu.stats()["faults"]
    assert faults["answer_corrupted"] > 0 and faults["answer_dropped"] > 0


def _bad_hello_server(**fields):
    """A TCP 'board' that answers SYNC with a HELLO carrying ``fields``."""
    import threading

    from rasterjit.hw import protocol as P

    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)

    def serve() -> None:
        conn, _ = srv.accept()
        conn.settimeout(5)
        splitter = P.FrameSplitter()
        try:
            while True:
                data = conn.recv(4096)
                if not data:
                    return
                for raw in splitter.feed(data):
                    ptype, _, payload = P.parse_body(P.cobs_decode(raw))
                    if ptype == P.T_SYNC:
                        nonce, _ = P.parse_sync(payload)
                        h = dict(version=1, flags=1, width=160, height=128, pixel_format=5, madctl=0x60,
                                 x_offset=0, y_offset=0, max_payload=1024, credits=8, codings=3,
                                 boot_id=9, nonce=nonce)
                        h.update(fields)
                        conn.sendall(P.frame(P.build_body(P.T_HELLO, 1, P.hello_payload(P.Hello(**h)))))
        except OSError:
            pass
        finally:
            conn.close()

    threading.Thread(target=serve, daemon=True).start()
    return srv


@pytest.mark.parametrize("field, value", [("max_payload", 10), ("max_payload", 0), ("credits", 0), ("codings", 0)])
def test_flash_exits_1_naming_the_field_for_a_hello_this_host_cannot_use(field, value):
    srv = _bad_hello_server(**{field: value})
    root = Path(__file__).resolve().parents[2]
    try:
        out = subprocess.run([sys.executable, "-m", "rasterjit.hw.cli", "flash", "demo", "--port",
                              f"socket://127.0.0.1:{srv.getsockname()[1]}", "--timeout", "2", "--no-progress"],
                             cwd=root, env={**os.environ, "PYTHONPATH": str(root)}, capture_output=True,
                             text=True, timeout=120)
    finally:
        srv.close()
    assert out.returncode == 1, out.stderr
    assert f"{field} = {value}" in out.stderr and "Traceback" not in out.stderr
