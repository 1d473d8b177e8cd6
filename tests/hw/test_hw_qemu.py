"""The ARM firmware image on QEMU's Cortex-M3 against the Python device core.

The same hostile streams as tests/hw/test_hw_device.py (random bytes, mutated valid
streams, crafted bad packets) go to the QEMU board and to the Python core: the panel
bytes (with their D/CX level), the answers on the link and the counters must be
identical.  Then the budget tooling, the stack high-water mark after a fault-injected
run, and the image sizes.
"""
from __future__ import annotations

import contextlib
import importlib.util
import re
import socket
import struct
import subprocess
import threading
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rasterjit.hw import Display
from rasterjit.hw import protocol as P

from hw_helpers import gradient_frame, moving_square
from test_hw_device import BAD, CONFIG, Board, _mutate, _rect, ops, packet, small_frame, sync, valid_stream

QEMU_SETTINGS = settings(max_examples=15, deadline=None, derandomize=True,
                         suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


class Recorder:
    """The SPI bus as events, as Board records them."""

    def __init__(self) -> None:
        self.events: list[tuple[str, object]] = []

    def command(self, cmd: int) -> None:
        self.events.append(("C", cmd))

    def data(self, data: bytes) -> None:
        if self.events and self.events[-1][0] == "D":
            self.events[-1] = ("D", self.events[-1][1] + bytes(data))
        else:
            self.events.append(("D", bytes(data)))


class QemuBoard:
    """One QEMU for the module; every stream starts on a freshly reset board."""

    def __init__(self, image) -> None:
        from rasterjit.hw.qemu import QemuCore
        self.rec = Recorder()
        self.tx: list[bytes] = []
        self.cond = threading.Condition()
        self.core = QemuCore(CONFIG, self, self._tx, boot_id=0x1234, image=image)

    def command(self, cmd: int) -> None:
        self.rec.command(cmd)

    def data(self, data: bytes) -> None:
        self.rec.data(data)

    def _tx(self, data: bytes) -> None:
        with self.cond:
            self.tx.append(data)
            self.cond.notify_all()

    def answers(self) -> int:
        return len(P.FrameSplitter().feed(b"".join(self.tx)))

    def run(self, stream: bytes, chunk: int):
        """Feed ``stream`` after a reset; the panel events, the answers, the counters."""
        with self.cond:
            self.rec, self.tx = Recorder(), []
        self.core.boot(0x1234)
        first = self.core.frames_in
        for i in range(0, len(stream), chunk):
            self.core.feed(stream[i:i + chunk])
        want = self.core.frames_in - first + 1          # one answer a frame, and the boot HELLO
        with self.cond:
            assert self.cond.wait_for(lambda: self.answers() >= want, 30), "the board stopped answering"
        self.core.settle()
        return self.rec.events, b"".join(self.tx), self.core.counters


@pytest.fixture(scope="module")
def qemu_board(qemu_image):
    board = QemuBoard(qemu_image)
    yield board
    board.core.close()


def same_as_python(board: QemuBoard, stream: bytes, chunk: int) -> None:
    py = Board("python")
    for i in range(0, len(stream), chunk):
        py.feed(stream[i:i + chunk])
    py.check_invariants()
    events, tx, counters = board.run(stream, chunk)
    assert events == py.events, "the ARM image drove the panel differently from the Python core"
    assert tx == b"".join(py.tx), "the ARM image answered differently from the Python core"
    assert counters == py.core.counters


def test_a_valid_frame_runs_the_same_on_the_arm_core(qemu_board):
    boots = qemu_board.core.board_stats()["boots"]
    stream = b"".join(valid_stream(small_frame(1)))
    seen = []   # what each core reports while its frame-done callback runs
    qemu_board.core.on_frame = lambda fid: seen.append(("qemu", fid, qemu_board.core.counters))
    py = Board("python")
    py.core.on_frame = lambda fid: seen.append(("python", fid, dict(py.core.counters)))
    try:
        for i in range(0, len(stream), 97):
            py.feed(stream[i:i + 97])
        same_as_python(qemu_board, stream, 97)      # after a QMP system_reset
    finally:
        qemu_board.core.on_frame = None
    assert [k for k, _, _ in seen] == ["python", "qemu"] and seen[0][1:] == seen[1][1:]
    assert qemu_board.core.counters["frames_done"] == 1
    assert qemu_board.core.board_stats()["boots"] == boots + 1   # counted across the reset


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_packets_are_rejected_by_the_arm_core_as_by_python(qemu_board, case):
    same_as_python(qemu_board, sync() + BAD[case](), 61)


@QEMU_SETTINGS
@given(seed=st.integers(0, 1000), mutations=ops, chunk=st.integers(1, 700))
def test_mutated_valid_streams_on_the_arm_core(qemu_board, seed, mutations, chunk):
    stream = b"".join(valid_stream(small_frame(seed)))
    same_as_python(qemu_board, _mutate(stream, mutations), chunk)


@QEMU_SETTINGS
@given(data=st.binary(max_size=3000), chunk=st.integers(1, 500))
def test_random_bytes_on_the_arm_core(qemu_board, data, chunk):
    same_as_python(qemu_board, sync() + data, chunk)


@QEMU_SETTINGS
@given(x=st.integers(0, 0xFFFF), y=st.integers(0, 0xFFFF), w=st.integers(0, 0xFFFF), h=st.integers(0, 0xFFFF),
       coding=st.integers(0, 3), body=st.binary(max_size=500), seq=st.integers(0, 0xFFFF),
       ptype=st.sampled_from([P.T_RECT, P.T_EOF, P.T_SYNC, 0x00, 0x7F, 0xFF]))
def test_well_formed_packets_with_any_fields_on_the_arm_core(qemu_board, x, y, w, h, coding, body, seq, ptype):
    payload = _rect(x, y, w, h, coding, body) if ptype == P.T_RECT else body[:8]
    same_as_python(qemu_board, sync() + packet(ptype, seq, payload), 97)


# --- the budget and the memory -------------------------------------------------------

def _firmware_dir():
    from conftest import FIRMWARE
    return FIRMWARE


def _budget():
    from conftest import FIRMWARE
    spec = importlib.util.spec_from_file_location("rj_budget", FIRMWARE / "qemu" / "budget.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_budget_counts_instructions_on_the_emulated_core(qemu_image):
    budget = _budget()
    res = budget.measure(str(qemu_image), repeats=1)
    # -icount shift=0 with SysTick at QEMU's 200 MHz: the calibration loop's 20000 instructions are 4000 ticks
    assert res["calibration"] == {"instructions": 20000, "ticks": 4000}
    raw = res["codings"]["raw"]
    assert raw["lcd_bytes"] == 2 * raw["pixels"] + 11       # CASET, RASET (4 bytes each), RAMWR, the pixels
    runs = res["codings"]["qoi565 runs"]
    assert runs["pixels"] > 100 * runs["link_bytes"] and runs["lcd_bytes"] == 2 * runs["pixels"] + 11
    for name, r in res["codings"].items():
        # every pixel costs work (decode, check, the SSP loop), every link byte COBS and CRC
        assert r["instructions"] > r["pixels"] + 10 * r["link_bytes"], name
    assert res["device"]["naks"] == 0 and res["device"]["rects"] == len(res["codings"])
    slow = budget.verdict(runs, 100)
    assert slow["max_baud"] < 921600 and slow["spi_us_per_packet"] > slow["cpu_us_per_packet"]


@contextlib.contextmanager
def served_over_tcp(emu):
    """The emulator serving TCP on a free local port, in a thread: yields its socket://
    URL; stopped and its device closed afterwards."""
    urls: list[str] = []
    t = threading.Thread(target=emu.serve_tcp, args=("127.0.0.1", 0, urls.append), daemon=True)
    t.start()
    try:
        while not urls:
            time.sleep(0.01)
        yield urls[0]
    finally:
        emu.stop()
        t.join(5)
        emu.device.close()


def test_stack_high_water_after_a_fault_injected_run(qemu_image):
    from rasterjit.hw.emulator import Emulator, FaultConfig
    emu = Emulator(CONFIG, faults=FaultConfig(corrupt=0.002, drop=0.002, seed=5), core="qemu", firmware=str(qemu_image))
    with served_over_tcp(emu) as url:
        base = gradient_frame(seed=4)
        with Display(url, timeout=10) as disp:
            for i in range(8):
                disp.show(moving_square(i, base))
        stats = emu.stats()
    assert stats["faults"]["corrupted"] + stats["faults"]["dropped"] > 0
    board = stats["board"]
    assert 128 < board["stack_high_water"] < board["stack_bytes"] // 2, board


def test_a_host_that_hangs_up_while_the_board_answers_leaves_it_serving_the_next(qemu_image):
    """An unplugged cable: the host resets its connection while the QEMU board is still
    answering a burst of packets (each unsynced packet is answered with a HELLO); the
    answers after the reset are lost, nothing dies in the emulator, and the next host to
    connect gets its handshake and the whole frame."""
    from rasterjit.hw.emulator import Emulator
    emu = Emulator(CONFIG, core="qemu", firmware=str(qemu_image))
    died: list[BaseException] = []
    hook, threading.excepthook = threading.excepthook, lambda a: died.append(a.exc_value)
    try:
        with served_over_tcp(emu) as url:
            _hang_up_then_show(emu, url)
    finally:
        threading.excepthook = hook
    assert not died, died


def _hang_up_then_show(emu, url: str) -> None:
    """Bursts of packets, each connection reset while the board answers; then a frame."""
    host, port = url.removeprefix("socket://").rsplit(":", 1)
    burst = P.frame(P.build_body(P.T_RECT, 0, P.rect_payload(0, 0, 1, 1, 0, b"\x12\x34"))) * 400
    for pause in (0.05, 0.005, 0.0):
        s = socket.create_connection((host, int(port)), timeout=5)
        s.sendall(burst)
        time.sleep(pause)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
        s.close()   # with linger 0: a reset, so the board's next answer fails to send
        time.sleep(0.2)
    frame = gradient_frame(seed=13)
    with Display(url, timeout=10) as disp:
        disp.show(frame)
    c = emu.config
    assert np.array_equal(emu.lcd.view_rgb565(c.width, c.height, c.x_offset, c.y_offset), frame)


def test_map_file_sizes_agree_with_the_elf(qemu_image):
    budget = _budget()
    sec = budget.sizes(qemu_image.with_suffix(".map"))
    size = subprocess.run(["arm-none-eabi-size", "-A", str(qemu_image)], capture_output=True, text=True).stdout
    elf = {m.group(1): int(m.group(2)) for m in re.finditer(r"^(\.\w+)\s+(\d+)\s+\d+", size, re.M)}
    for name in (".text", ".data", ".bss", ".stack"):
        assert sec[name]["size"] == elf[name], name
    assert sec[".data"]["addr"] == 0x20000000       # the info block is the first word of SRAM


@pytest.mark.parametrize("args, env, message", [
    (["--core", "qemu"], {}, "no QEMU firmware image: build it with make -C hw/firmware qemu"),
    (["--core", "qemu", "--firmware", "nothere.elf"], {}, "nothere.elf does not exist"),
    (["--core", "qemu", "--max-payload", "5000"], {"RASTERJIT_QEMU_FW": "x"}, "--max-payload must be 1..4096"),
    (["--core", "qemu"], {"RASTERJIT_QEMU": "/nonexistent/qemu"}, "RASTERJIT_QEMU=/nonexistent/qemu is not an executable"),
    (["--core", "c", "--firmware", "nothere.so"], {}, "nothere.so does not exist: build it with make"),
])
def test_emulate_names_what_the_core_is_missing_with_exit_2(args, env, message, tmp_path):
    import os
    import sys

    from conftest import ROOT
    base = {k: v for k, v in os.environ.items()
            if k not in ("RASTERJIT_QEMU_FW", "RASTERJIT_QEMU", "RASTERJIT_CDEVICE_LIB")}
    out = subprocess.run([sys.executable, "-m", "rasterjit.hw.cli", "emulate", "--pty", *args], cwd=tmp_path,
                         env={**base, **env, "PYTHONPATH": str(ROOT)}, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stderr
    assert message in out.stderr and "Traceback" not in out.stderr


def test_an_image_that_is_not_the_board_fails_with_qemus_reason(qemu_image, tmp_path):
    from rasterjit.hw.qemu import QemuCore, QemuError
    from rasterjit.hw.st7735 import ST7735
    junk = tmp_path / "junk.elf"
    junk.write_bytes(b"not an image")
    with pytest.raises(QemuError, match="junk.elf is not an ARM ELF image"):
        QemuCore(CONFIG, ST7735(), lambda b: None, image=junk)
    lpc = qemu_image.parents[1] / "lpc1769" / "rasterjit.elf"     # an ARM image, but another board's
    out = subprocess.run(["make", "-C", str(_firmware_dir()), "firmware",
                          f"BUILD={qemu_image.parents[1]}"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    with pytest.raises(QemuError, match="(did not start the board|did not boot within).*lpc1769"):
        QemuCore(CONFIG, ST7735(), lambda b: None, image=lpc, boot_timeout=1.0)
