"""``rasterjit emulate``: a process that behaves like the board (PROTOCOL section 8).

It runs the device side of the protocol (:class:`~rasterjit.hw.device.Device`,
the C firmware core with ``--core c``, or the ARM firmware image in QEMU with
``--core qemu``, see :mod:`rasterjit.hw.qemu`) against an :class:`ST7735` model,
behind a pseudo-terminal (``--pty``, prints the device path) or a loopback TCP
port (``--tcp 127.0.0.1:PORT``, prints ``socket://HOST:PORT``).  ``--baud``
paces its reads to a UART's ``baud / 10`` bytes a second; faults (corrupted
and dropped bytes, resets, stalls) are injected on the bytes it receives.
"""
from __future__ import annotations

import json
import os
import select
import signal
import socket
import time
import tty
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from .device import Device, DeviceConfig
from .st7735 import ST7735

__all__ = ["FaultConfig", "Emulator", "Pacer", "Faults"]


@dataclass
class FaultConfig:
    """Fault injection: on the bytes the device receives (probabilities per byte, per
    packet for resets and stalls) and, ``answer_*``, on the bytes it sends back."""

    corrupt: float = 0.0
    drop: float = 0.0
    duplicate: float = 0.0              # a byte arrives twice
    garbage: float = 0.0                # per byte: a burst of 1..32 random bytes is inserted before it
    reset_prob: float = 0.0
    reset_after: tuple[int, ...] = ()   # reset once the device has seen this many frames
    stall_prob: float = 0.0
    stall_ms: float = 200.0
    answer_corrupt: float = 0.0
    answer_drop: float = 0.0
    answer_duplicate: float = 0.0
    answer_garbage: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("corrupt", "drop", "duplicate", "garbage", "reset_prob", "stall_prob", "answer_corrupt",
                     "answer_drop", "answer_duplicate", "answer_garbage"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"fault probability {name} must be between 0 and 1, got {v}")


class Pacer:
    """Lets ``rate`` bytes a second through, as a UART would (``rate <= 0``: unpaced).

    Bytes that the host wrote at once arrive one after the other: a chunk of ``n``
    bytes is complete ``n / rate`` seconds after the previous one, or after the
    moment the line was last seen idle (PROTOCOL section 8)."""

    def __init__(self, rate: float) -> None:
        self.rate = rate
        self._next = time.monotonic()

    def chunk(self) -> int:
        """How many bytes to take at once (about 0.5 ms of link time)."""
        return 4096 if self.rate <= 0 else max(1, int(self.rate * 0.0005))

    def idle(self) -> None:
        """Nothing was waiting: the next byte starts arriving now."""
        self._next = max(self._next, time.monotonic())

    def arrive(self, n: int) -> None:
        """Wait until ``n`` more bytes have come down the line: sleep, then spin the
        last :data:`SPIN` seconds (a sleep wakes 40-100 us late, a UART does not)."""
        if self.rate <= 0:
            return
        self._next += n / self.rate
        delay = self._next - time.monotonic()
        if delay > SPIN:
            time.sleep(delay - SPIN)
        while time.monotonic() < self._next:
            pass


SPIN = 0.00015   # seconds of a pacing delay spent spinning instead of sleeping


class Faults:
    """Applies :class:`FaultConfig` to received chunks and to the answers; counts what it did."""

    def __init__(self, cfg: FaultConfig) -> None:
        self.cfg = cfg
        self.rng = np.random.default_rng(cfg.seed)
        self.answer_rng = np.random.default_rng([cfg.seed, 1])   # its own stream: answers do not shift the rest
        kinds = ("corrupted", "dropped", "duplicated", "garbage_bursts")
        self.counts = {**{k: 0 for k in kinds}, "resets": 0, "stalls": 0, **{"answer_" + k: 0 for k in kinds}}
        self._resets_left = sorted(cfg.reset_after)

    def mangle(self, data: bytes) -> bytes:
        """Corrupt, drop, duplicate bytes of ``data`` and insert garbage (host to device)."""
        c = self.cfg
        return _mangle(data, self.rng, c.corrupt, c.drop, c.duplicate, c.garbage, self.counts, "")

    def mangle_answer(self, data: bytes) -> bytes:
        """The same faults on the device's answers (device to host)."""
        c = self.cfg
        return _mangle(data, self.answer_rng, c.answer_corrupt, c.answer_drop, c.answer_duplicate,
                       c.answer_garbage, self.counts, "answer_")

    def should_reset(self, frames_seen: int, new_frames: int) -> bool:
        """Whether the device resets now (after ``new_frames`` more frames arrived)."""
        if self._resets_left and frames_seen >= self._resets_left[0]:
            self._resets_left.pop(0)
            self.counts["resets"] += 1
            return True
        if self.cfg.reset_prob and new_frames and self.rng.random() < 1 - (1 - self.cfg.reset_prob) ** new_frames:
            self.counts["resets"] += 1
            return True
        return False

    def stall(self, new_frames: int) -> float:
        """Seconds to stop reading now (0 for none)."""
        p = self.cfg.stall_prob
        if p and new_frames and self.rng.random() < 1 - (1 - p) ** new_frames:
            self.counts["stalls"] += 1
            return self.cfg.stall_ms / 1000.0
        return 0.0


class Emulator:
    """The board: device core + controller model + link behaviour."""

    def __init__(self, config: DeviceConfig, baud: int = 0, faults: FaultConfig | None = None,
                 snapshot: str | None = None, stats_json: str | None = None,
                 core: str = "python", panel_bgr: bool = False, firmware: str | None = None) -> None:
        self.config = config
        self.lcd = ST7735(panel_bgr=panel_bgr)
        self.pacer = Pacer(baud / 10.0 if baud else 0)
        self.faults = Faults(faults or FaultConfig())
        self.snapshot = Path(snapshot) if snapshot else None
        self.stats_json = Path(stats_json) if stats_json else None
        self.bytes_in = 0
        self._out = bytearray()
        self._write: Callable[[bytes], None] = lambda b: None
        self._boots = 1
        self.firmware = firmware
        self.device = self._make_core(core)
        self._stop = False

    def _make_core(self, core: str):
        if core == "python":
            _warm_up_decoder()
            return Device(self.config, self.lcd, self._tx, on_frame=self._frame_done, boot_id=self._boot_id())
        if core == "c":
            from .cdevice import CDevice
            return CDevice(self.config, self.lcd, self._tx, on_frame=self._frame_done, boot_id=self._boot_id(),
                           library=self.firmware)
        if core == "qemu":   # the ARM image in QEMU answers from its own thread, through the answer faults
            from .qemu import QemuCore
            return QemuCore(self.config, self.lcd, self._answer_now, on_frame=self._frame_done,
                            boot_id=self._boot_id(), image=self.firmware)
        raise ValueError(f"unknown device core {core!r} (choose python, c or qemu)")

    def _boot_id(self) -> int:
        return (os.getpid() << 8 | self._boots) & 0xFFFFFFFF

    def _tx(self, data: bytes) -> None:
        self._out += data

    def _answer_now(self, data: bytes) -> None:
        """Send answers as they come (the QEMU board's reader thread), through the answer
        faults.  Answers to a host that has just gone (its connection reset, the serving
        loop not yet past it) are lost, as on a UART with nobody listening: the reader
        thread must live on for the next host."""
        data = self.faults.mangle_answer(bytes(data))
        if data:
            try:
                self._write(data)
            except OSError:
                pass

    def _flush(self) -> None:
        """Send the device's answers to the last chunk in one write (through the answer faults)."""
        if self._out:
            data, self._out = self.faults.mangle_answer(bytes(self._out)), bytearray()
            if data:
                self._write(data)

    # -- device events ---------------------------------------------------------
    def _frame_done(self, frame_id: int) -> None:
        if self.snapshot:
            self.save_png(self.snapshot)
        self.write_stats()

    def save_png(self, path: Path) -> None:
        """Write the panel picture atomically (tmp file + rename)."""
        from PIL import Image
        c = self.config
        rgb = self.lcd.view_rgb888(c.width, c.height, c.x_offset, c.y_offset)
        tmp = path.with_name(path.name + ".tmp")
        Image.fromarray(rgb, "RGB").save(tmp, format="PNG")
        os.replace(tmp, path)

    def stats(self) -> dict:
        """Counters of the device core and of the injected faults."""
        out = {"bytes_in": self.bytes_in, "boots": self._boots, "resets": self._boots - 1,
               "device": dict(self.device.counters), "faults": dict(self.faults.counts),
               "lcd_dropped_writes": self.lcd.dropped_writes}
        if hasattr(self.device, "board_stats"):
            out["board"] = self.device.board_stats()
        return out

    def write_stats(self) -> None:
        """Rewrite ``--stats-json`` (atomically)."""
        if self.stats_json:
            tmp = self.stats_json.with_name(self.stats_json.name + ".tmp")
            tmp.write_text(json.dumps(self.stats(), indent=1))
            os.replace(tmp, self.stats_json)

    # -- the receive path -------------------------------------------------------
    def receive(self, data: bytes) -> None:
        """Bytes from the host: faults, then the device core frame by frame, with
        resets and stalls decided after each frame (bytes arriving during a reboot are lost)."""
        self.bytes_in += len(data)
        data = self.faults.mangle(data)
        pos = 0
        while pos < len(data):
            z = data.find(b"\x00", pos)
            end = len(data) if z < 0 else z + 1
            before = self._frames_in()
            self.device.feed(data[pos:end])
            pos = end
            new = self._frames_in() - before
            if self.faults.should_reset(before + new, new):
                self.reset()
                return
            pause = self.faults.stall(new)
            if pause:
                time.sleep(pause)

    def _frames_in(self) -> int:
        """Frames the core received (the QEMU core counts them as it forwards them)."""
        n = getattr(self.device, "frames_in", None)
        return self.device.counters["frames_in"] if n is None else n

    def reset(self) -> None:
        """The MCU resets: the core reboots (clears the panel, announces HELLO)."""
        self._boots += 1
        self.device.boot(self._boot_id())

    # -- transports ------------------------------------------------------------
    def stop(self, *_: object) -> None:
        """Ask the serving loop to end."""
        self._stop = True

    def _pump(self, read: Callable[[int], bytes | None], fd) -> bool:
        """Read one chunk when ready; False when the peer went away."""
        ready, _, _ = select.select([fd], [], [], 0)
        if not ready:
            ready, _, _ = select.select([fd], [], [], 0.1)
            if not ready:
                return True
            self.pacer.idle()
        data = read(self.pacer.chunk())
        if data is None:
            return True
        if not data:
            return False
        pos = 0
        while pos < len(data):   # a device answers a packet when its last byte is in
            z = data.find(b"\x00", pos)
            end = len(data) if z < 0 else z + 1
            self.pacer.arrive(end - pos)
            self.receive(data[pos:end])
            self._flush()
            pos = end
        return True

    def serve_pty(self, announce: Callable[[str], None]) -> None:
        """Serve on a new pseudo-terminal (raw mode); announce its path."""
        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._write = lambda b: _write_all(master, b)
        announce(os.ttyname(slave))
        try:
            while not self._stop:
                try:
                    self._pump(lambda n: _read_some(master, n), master)
                except OSError:  # EIO while nobody has the slave open
                    time.sleep(0.05)
        finally:
            os.close(master)
            os.close(slave)

    def serve_tcp(self, host: str, port: int, announce: Callable[[str], None]) -> None:
        """Serve one client at a time on ``host:port``; announce ``socket://host:port``."""
        srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        srv.bind((host, port))
        srv.listen(1)
        announce(f"socket://{host}:{srv.getsockname()[1]}")
        try:
            while not self._stop:
                ready, _, _ = select.select([srv], [], [], 0.1)
                if ready:
                    conn, _ = srv.accept()
                    self._serve_conn(conn)
        finally:
            srv.close()

    def _serve_conn(self, conn: socket.socket) -> None:
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._write = conn.sendall
        try:
            while not self._stop and self._pump(conn.recv, conn):
                pass
        except OSError:
            pass
        finally:
            self._write = lambda b: None
            conn.close()


def _mangle(data: bytes, rng: np.random.Generator, corrupt: float, drop: float, duplicate: float,
            garbage: float, counts: dict[str, int], prefix: str) -> bytes:
    """``data`` with each byte corrupted (XOR a random non-zero value), dropped or doubled
    with the given probabilities, and bursts of 1..32 random bytes inserted."""
    if not (corrupt or drop or duplicate or garbage) or not data:
        return data
    a = np.frombuffer(data, np.uint8).copy()
    if corrupt:
        hit = rng.random(a.size) < corrupt
        k = int(hit.sum())
        if k:
            a[hit] ^= rng.integers(1, 256, k, dtype=np.uint8)
            counts[prefix + "corrupted"] += k
    if drop:
        keep = rng.random(a.size) >= drop
        counts[prefix + "dropped"] += int(a.size - keep.sum())
        a = a[keep]
    if duplicate and a.size:
        twice = rng.random(a.size) < duplicate
        counts[prefix + "duplicated"] += int(twice.sum())
        a = np.repeat(a, 1 + twice.astype(np.intp))
    if garbage and a.size:
        at = np.flatnonzero(rng.random(a.size) < garbage)
        if at.size:
            counts[prefix + "garbage_bursts"] += int(at.size)
            parts = np.split(a, at)
            bursts = [rng.integers(0, 256, int(rng.integers(1, 33)), dtype=np.uint8) for _ in at]
            a = np.concatenate([parts[0]] + [x for pair in zip(bursts, parts[1:]) for x in pair])
    return a.tobytes()


def _warm_up_decoder() -> None:
    """Load the JIT-compiled qoi565 decoder now, not while the host waits for an answer."""
    from .coding import _qoi_decode
    _qoi_decode(np.frombuffer(b"\xc0", np.uint8), np.empty(1, np.uint16))


def _write_all(fd: int, data: bytes, patience: float = 0.5) -> None:
    """Write to a non-blocking fd; bytes nobody reads within ``patience`` s are lost
    (as on a UART with nobody listening)."""
    view = memoryview(data)
    while view:
        try:
            n = os.write(fd, view)
        except BlockingIOError:
            _, ready, _ = select.select([], [fd], [], patience)
            if not ready:
                return
            continue
        view = view[n:]


def _read_some(fd: int, n: int) -> bytes | None:
    try:
        return os.read(fd, n)
    except BlockingIOError:
        return None


def run(args) -> int:
    """Entry point of ``rasterjit emulate`` (arguments parsed by :mod:`rasterjit.hw.cli`)."""
    emu = Emulator(args.device_config, baud=args.baud, faults=args.faults, snapshot=args.snapshot,
                   stats_json=args.stats_json, core=args.core, panel_bgr=args.panel_bgr,
                   firmware=getattr(args, "firmware", None))
    signal.signal(signal.SIGTERM, emu.stop)
    signal.signal(signal.SIGINT, emu.stop)

    def announce(where: str) -> None:
        print(where, flush=True)

    try:
        if args.pty:
            emu.serve_pty(announce)
        else:
            emu.serve_tcp(args.tcp_host, args.tcp_port, announce)
    finally:
        emu.write_stats()
        if hasattr(emu.device, "close"):
            emu.device.close()
    return 0
