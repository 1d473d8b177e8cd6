"""The firmware on an emulated Cortex-M3: QEMU's ``lm3s6965evb`` as a device core.

:class:`QemuCore` has the interface of :class:`rasterjit.hw.device.Device`, but the
device is the ARM image ``make -C hw/firmware qemu`` builds (the LPC1769's
``src/rj_device.c`` with the same flags, plus the board layer in
``hw/firmware/qemu/``) running in ``qemu-system-arm``.  Its UART0 is the link,
its UART1 carries the panel's SPI bytes with their D/CX level (records described
in ``hw/firmware/qemu/board.h``), which this bridge feeds to the ST7735 model.
Resets are QMP ``system_reset``; the board sends its counters with each finished
frame, and otherwise they and the stack are read from guest RAM with QMP
``pmemsave``.  The image is ``$RASTERJIT_QEMU_FW`` unless given.
"""
from __future__ import annotations

import ctypes
import json
import os
import shutil
import signal
import socket
import struct
import subprocess
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Callable

from .device import COUNTERS, DeviceConfig, Lcd

__all__ = ["QemuCore", "QemuError", "check_setup", "firmware_path", "qemu_binary", "INFO_ADDR"]

INFO_ADDR = 0x20000000          # rj_qemu_info_t (board.h) is the first word of SRAM
INFO_MAGIC = 0x4D514A52
_INFO_FIELDS = ("magic", "layout", "counters", "ncounters", "stack_bottom", "stack_top",
                "ring_pauses", "boots", "flags", "feed_calls", "feed_bytes", "feed_ticks_lo",
                "feed_ticks_hi", "lcd_bytes", "calib_instr", "calib_ticks")
STACK_PAINT = 0xC5C5C5C5
REC_FLAG, REC_ESC, CONFIG_MAGIC, ACK_BYTE = 0x7E, 0x7D, 0xA5, 0x06
MAX_PAYLOAD_LIMIT = 4096        # the board's packet buffer (board.h)
FLAG_MEASURE = 1
_BARE = (ord("B"), ord("R"), ord("E"))
_FLAG, _ESC = bytes([REC_FLAG]), bytes([REC_ESC])
_F_BYTES = 4 * (1 + len(COUNTERS) + 3)   # 'F': frame id, counters, boots, ring pauses, stack
START_TIMEOUT = 10.0


class QemuError(RuntimeError):
    """QEMU or the firmware image is missing, or the guest did not come up."""


def qemu_binary() -> str:
    """``$RASTERJIT_QEMU`` or ``qemu-system-arm`` on the PATH; a clear error if neither."""
    given = os.environ.get("RASTERJIT_QEMU")
    exe = shutil.which(given) if given else shutil.which("qemu-system-arm")
    if given and not exe:
        raise QemuError(f"RASTERJIT_QEMU={given} is not an executable qemu-system-arm")
    if not exe:
        raise QemuError("qemu-system-arm not found: install it (Debian: apt-get install qemu-system-arm) "
                        "or set RASTERJIT_QEMU to its path")
    return exe


def firmware_path(path: str | os.PathLike[str] | None = None) -> Path:
    """The QEMU firmware image: ``path``, else ``$RASTERJIT_QEMU_FW``; it must exist."""
    given = path or os.environ.get("RASTERJIT_QEMU_FW")
    if not given:
        raise QemuError("no QEMU firmware image: build it with make -C hw/firmware qemu and pass "
                        "--firmware hw/firmware/build/qemu/rasterjit.elf (or set RASTERJIT_QEMU_FW)")
    p = Path(given)
    if not p.is_file():
        raise QemuError(f"QEMU firmware image {p} does not exist: build it with make -C hw/firmware qemu")
    with open(p, "rb") as f:
        head = f.read(20)
    if head[:4] != b"\x7fELF" or head[18:20] != b"\x28\x00":   # EM_ARM, little-endian
        raise QemuError(f"{p} is not an ARM ELF image: build it with make -C hw/firmware qemu")
    return p


def check_setup(image: str | os.PathLike[str] | None, max_payload: int) -> Path:
    """What ``emulate --core qemu`` needs before it starts: QEMU, the image, a packet size
    the board's buffer holds.  Raises :class:`QemuError` naming what is missing or wrong."""
    qemu_binary()
    if not 0 < max_payload <= MAX_PAYLOAD_LIMIT:
        raise QemuError(f"--max-payload must be 1..{MAX_PAYLOAD_LIMIT} for the QEMU board "
                        f"(its packet buffer), got {max_payload}")
    return firmware_path(image)


def _die_with_parent() -> None:
    """QEMU must not outlive the emulator, even when that is killed (Linux prctl)."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)   # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


class QemuCore:
    """The QEMU board as a device core (same interface as :class:`Device`).

    ``tx`` gets the board's answers as they come (from a reader thread); ``on_frame``
    runs once the panel holds the frame and before the board acknowledges it.
    ``measure`` starts the image in its timing mode (no panel output, SysTick around
    every ``rj_feed``) and ``icount`` makes one guest instruction one ns of virtual time.
    """

    def __init__(self, config: DeviceConfig, lcd: Lcd, tx: Callable[[bytes], None],
                 on_frame: Callable[[int], None] | None = None, boot_id: int = 1,
                 image: str | os.PathLike[str] | None = None, measure: bool = False,
                 icount: bool = False, boot_timeout: float = START_TIMEOUT) -> None:
        if not 0 < config.max_payload <= MAX_PAYLOAD_LIMIT:
            raise ValueError(f"max_payload must be 1..{MAX_PAYLOAD_LIMIT} for the QEMU board, "
                             f"got {config.max_payload}")
        self.image = firmware_path(image)
        self.config = config
        self.lcd = lcd
        self.tx = tx
        self.on_frame = on_frame
        self.measure = measure
        self.frames_in = 0            # frames handed to the board (as rj_feed counts them)
        self._in_frame = False
        self._boot_id = boot_id & 0xFFFFFFFF
        self._booted = threading.Event()
        self._refused = False
        self._qmp_lock = threading.RLock()
        self._send_lock = threading.Lock()
        self._closed = False
        self._rec, self._payload, self._pend = 0, bytearray(), b""   # UART1 parser state
        self._counters_at: int | None = None
        self.panel_bytes = 0          # command and data bytes handed to the model since boot
        self._frame_view: tuple[dict[str, int], dict[str, int]] | None = None
        self._stack_bytes = 0
        self.boot_timeout = boot_timeout
        self._tmp = tempfile.TemporaryDirectory(prefix="rj-qemu-")
        self._start(qemu_binary(), icount)

    # -- process and sockets ---------------------------------------------------
    def _start(self, exe: str, icount: bool) -> None:
        listeners = []
        for _ in range(3):
            s = socket.socket()
            s.bind(("127.0.0.1", 0))
            s.listen(1)
            listeners.append(s)
        p0, p1, pq = (s.getsockname()[1] for s in listeners)
        cmd = [exe, "-M", "lm3s6965evb", "-nographic", "-monitor", "none", "-kernel", str(self.image),
               "-serial", f"tcp:127.0.0.1:{p0},nodelay=on", "-serial", f"tcp:127.0.0.1:{p1},nodelay=on",
               "-qmp", f"tcp:127.0.0.1:{pq}"]
        if icount:
            cmd += ["-icount", "shift=0"]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.PIPE, preexec_fn=_die_with_parent)
        try:
            self._u0, self._u1, self._qmp = (self._accept(s) for s in listeners)
        finally:
            for s in listeners:
                s.close()
        self._qmp_file = self._qmp.makefile("rb")
        try:
            self._qmp_read()                   # greeting
            self.qmp("qmp_capabilities")
        except (OSError, ValueError, QemuError):
            self._fail_start()
        self._threads = [threading.Thread(target=self._link_reader, daemon=True, name="qemu-uart0"),
                         threading.Thread(target=self._panel_reader, daemon=True, name="qemu-uart1")]
        for t in self._threads:
            t.start()
        self._wait_boot()
        info = self.info()
        self._stack_bytes = info["stack_top"] - info["stack_bottom"]

    def _accept(self, srv: socket.socket) -> socket.socket:
        srv.settimeout(0.05)
        deadline = time.monotonic() + START_TIMEOUT
        while True:
            try:
                conn, _ = srv.accept()
                break
            except socket.timeout:
                if self.proc.poll() is None and time.monotonic() < deadline:
                    continue
                self._fail_start()
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.settimeout(None)
        return conn

    def _fail_start(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        err = self.proc.communicate(timeout=5)[1].decode(errors="replace").strip()
        raise QemuError(f"qemu-system-arm did not start the board ({self.image}): "
                        f"{err or 'no answer within %g s' % START_TIMEOUT}") from None

    def _wait_boot(self) -> None:
        if not self._booted.wait(self.boot_timeout):
            self.close()
            raise QemuError(f"the QEMU board did not boot within {self.boot_timeout:g} s: is {self.image} "
                            "the image make -C hw/firmware qemu builds?")
        if self._refused:
            self.close()
            raise QemuError(f"the firmware core refused the configuration {self.config}")

    def close(self) -> None:
        """Stop QEMU and the bridge."""
        if self._closed:
            return
        self._closed = True
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(10)
        if self.proc.stderr:
            self.proc.stderr.close()
        for s in (self._u0, self._u1, self._qmp):
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            s.close()
        self._qmp_file.close()
        self._tmp.cleanup()

    def __enter__(self) -> "QemuCore":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- QMP -------------------------------------------------------------------
    def _qmp_read(self) -> dict[str, Any]:
        line = self._qmp_file.readline()
        if not line:
            raise QemuError("QEMU closed its QMP socket")
        return json.loads(line)

    def qmp(self, command: str, **arguments: Any) -> Any:
        """Run a QMP command; returns its ``return`` value (events are skipped)."""
        with self._qmp_lock:
            msg: dict[str, Any] = {"execute": command}
            if arguments:
                msg["arguments"] = arguments
            self._qmp.sendall(json.dumps(msg).encode() + b"\n")
            while True:
                reply = self._qmp_read()
                if "return" in reply:
                    return reply["return"]
                if "error" in reply:
                    raise QemuError(f"QMP {command}: {reply['error'].get('desc', reply['error'])}")

    def read_memory(self, addr: int, size: int) -> bytes:
        """``size`` bytes of guest memory at ``addr`` (QMP pmemsave)."""
        path = os.path.join(self._tmp.name, "mem.bin")
        with self._qmp_lock:   # one file for every read: no other read in between
            self.qmp("pmemsave", val=addr, size=size, filename=path)
            with open(path, "rb") as f:
                return f.read()

    def info(self) -> dict[str, int]:
        """The board's info block (``rj_qemu_info_t`` in board.h)."""
        raw = self.read_memory(INFO_ADDR, 4 * len(_INFO_FIELDS))
        info = dict(zip(_INFO_FIELDS, struct.unpack(f"<{len(_INFO_FIELDS)}I", raw)))
        if info["magic"] != INFO_MAGIC or info["ncounters"] != len(COUNTERS):
            raise QemuError(f"{self.image} is not the rasterjit QEMU image of this version "
                            f"(info block magic {info['magic']:#x}, {info['ncounters']} counters)")
        return info

    # -- device interface ------------------------------------------------------
    def feed(self, data: bytes) -> None:
        """Bytes from the link, to UART0 (QEMU holds them while the RX FIFO is full)."""
        for b in data:   # count frames as rj_feed does: a zero ends a frame that has begun
            if b:
                self._in_frame = True
            elif self._in_frame:
                self._in_frame = False
                self.frames_in += 1
        with self._send_lock:
            self._u0.sendall(data)

    def boot(self, boot_id: int) -> None:
        """Reset the board (QMP ``system_reset``); returns once it booted again."""
        self._boot_id = boot_id & 0xFFFFFFFF
        self._in_frame = False
        self._booted.clear()
        self.qmp("system_reset")
        self._wait_boot()

    @property
    def counters(self) -> dict[str, int]:
        """The firmware core's counters: during ``on_frame`` the snapshot the board sent
        with the frame, otherwise read from guest RAM (one QMP call)."""
        view = self._snapshot()
        if view:
            return dict(view[0])
        if self._counters_at is None:
            self._counters_at = self.info()["counters"]
        raw = self.read_memory(self._counters_at, 4 * len(COUNTERS))
        return dict(zip(COUNTERS, struct.unpack(f"<{len(COUNTERS)}I", raw)))

    def settle(self, timeout: float = 10.0) -> None:
        """Return once the model holds every panel byte the board has sent so far."""
        deadline = time.monotonic() + timeout
        while self.panel_bytes != self.info()["lcd_bytes"]:
            if time.monotonic() > deadline:
                raise QemuError(f"the panel stream stalled: {self.panel_bytes} bytes in the model, "
                                f"{self.info()['lcd_bytes']} sent by the board")
            time.sleep(0.002)

    def board_stats(self) -> dict[str, int]:
        """What the board layer knows: boots, ring pauses, stack high-water mark (bytes)."""
        view = self._snapshot()
        if view:
            return dict(view[1])
        info = self.info()
        return {"boots": info["boots"], "ring_pauses": info["ring_pauses"],
                "stack_bytes": info["stack_top"] - info["stack_bottom"],
                "stack_high_water": self.stack_high_water(info)}

    def stack_high_water(self, info: dict[str, int] | None = None) -> int:
        """Bytes of the painted stack that were ever written since the last boot."""
        info = info or self.info()
        size = info["stack_top"] - info["stack_bottom"]
        raw = self.read_memory(info["stack_bottom"], size)
        words = struct.unpack(f"<{size // 4}I", raw)
        untouched = next((i for i, w in enumerate(words) if w != STACK_PAINT), len(words))
        return size - 4 * untouched

    # -- the two UART readers --------------------------------------------------
    def _link_reader(self) -> None:
        while True:
            try:
                data = self._u0.recv(4096)
            except OSError:
                return
            if not data:
                return
            self.tx(data)

    def _panel_reader(self) -> None:
        while True:
            try:
                data = self._u1.recv(65536)
            except OSError:
                return
            if not data:
                return
            self._panel_bytes(data)

    def _panel_bytes(self, data: bytes) -> None:
        """Parse UART1's records (board.h), whole slices at a time: the guest waits
        while this thread is behind, so the panel stream must not be parsed byte by byte."""
        parts = (self._pend + data).split(_FLAG)
        self._pend = b""
        last = len(parts) - 1
        for k, part in enumerate(parts):
            if k:                          # a flag: a new record begins
                self._rec, self._payload = -1, bytearray()
            if self._rec == -1:
                if not part:
                    continue
                self._rec, part = part[0], part[1:]
                if self._rec in _BARE:     # records without payload act at once
                    self._bare_record(self._rec)
                    self._rec = 0
            if k == last and part.endswith(_ESC):   # an escape cut by the chunk's end
                part, self._pend = part[:-1], _ESC
            if not part or self._rec == 0:
                continue
            body = part.replace(b"\x7d\x5e", b"\x7e").replace(b"\x7d\x5d", b"\x7d")
            if self._rec == ord("D"):
                self.panel_bytes += len(body)
                self.lcd.data(body)
                continue
            self._payload += body
            if self._rec == ord("C"):
                self.panel_bytes += 1
                self.lcd.command(self._payload[0])
                self._rec = 0
            elif self._rec == ord("F") and len(self._payload) >= _F_BYTES:
                self._rec = 0
                self._frame_done(struct.unpack_from(f"<{_F_BYTES // 4}I", self._payload))

    def _bare_record(self, rec: int) -> None:
        if rec == ord("B"):
            self.panel_bytes = 0
            self._send_config()
        else:                    # 'R' the core is up (HELLO is on its way), 'E' it refused
            self._refused = rec == ord("E")
            self._booted.set()

    def _send_config(self) -> None:
        c = self.config
        blob = struct.pack("<BIHHBHHHBBB", CONFIG_MAGIC, self._boot_id, c.width, c.height, c.madctl,
                           c.x_offset, c.y_offset, c.max_payload, c.credits, c.codings,
                           FLAG_MEASURE if self.measure else 0)
        self._u1.sendall(blob)

    def _frame_done(self, words: tuple[int, ...]) -> None:
        """A frame is on the panel: run ``on_frame`` with the board's own snapshot of its
        counters at hand (no QMP on this path), then let the board acknowledge."""
        n = len(COUNTERS)
        counters = dict(zip(COUNTERS, words[1:1 + n]))
        boots, pauses, stack = words[1 + n:4 + n]
        self._frame_view = (counters, {"boots": boots, "ring_pauses": pauses,
                                       "stack_bytes": self._stack_bytes, "stack_high_water": stack})
        try:
            if self.on_frame:
                self.on_frame(words[0])
        finally:
            self._frame_view = None
            self._u1.sendall(bytes([ACK_BYTE]))

    def _snapshot(self) -> tuple[dict[str, int], dict[str, int]] | None:
        """The frame-done snapshot, to the thread that runs ``on_frame`` only."""
        view = self._frame_view
        return view if view is not None and threading.current_thread() is self._threads[1] else None
