"""The C firmware core (hw/firmware/src/rj_device.c) as a drop-in for :class:`Device`.

The same source the LPC1769 firmware compiles is built for the host with
``make -C hw/firmware host`` into ``librjdev.so`` and driven through ctypes:
its LCD bytes go to the ST7735 model, its answers to the link.  The package
does not look for the library in a source checkout: pass its path, or set
``RASTERJIT_CDEVICE_LIB`` (``emulate --core c --firmware PATH`` does the former).
"""
from __future__ import annotations

import ctypes as C
import os
from pathlib import Path
from typing import Callable

from .device import COUNTERS, DeviceConfig, Lcd

__all__ = ["CDevice", "library_path", "load_library"]

_LCD_CMD = C.CFUNCTYPE(None, C.c_void_p, C.c_uint8)
_BYTES = C.CFUNCTYPE(None, C.c_void_p, C.POINTER(C.c_uint8), C.c_size_t)
_FRAME = C.CFUNCTYPE(None, C.c_void_p, C.c_uint32)


class _Port(C.Structure):
    _fields_ = [("lcd_cmd", _LCD_CMD), ("lcd_data", _BYTES), ("tx", _BYTES),
                ("frame_done", _FRAME), ("ctx", C.c_void_p)]


class _Config(C.Structure):
    _fields_ = [("width", C.c_uint16), ("height", C.c_uint16), ("madctl", C.c_uint8),
                ("x_offset", C.c_uint16), ("y_offset", C.c_uint16), ("max_payload", C.c_uint16),
                ("credits", C.c_uint8), ("codings", C.c_uint8)]


ENV = "RASTERJIT_CDEVICE_LIB"
_HOW = ("build it with make -C hw/firmware host, then pass its path or set "
        f"{ENV}=hw/firmware/build/host/librjdev.so")


def library_path(path: str | os.PathLike[str] | None = None) -> Path:
    """The C core library: ``path``, else ``$RASTERJIT_CDEVICE_LIB``; it must exist."""
    given = path or os.environ.get(ENV)
    if not given:
        raise FileNotFoundError(f"no C device core library given: {_HOW}")
    p = Path(given)
    if not p.is_file():
        raise FileNotFoundError(f"C device core library {p} does not exist: {_HOW}")
    return p


_libs: dict[Path, C.CDLL] = {}


def load_library(path: str | os.PathLike[str] | None = None) -> C.CDLL:
    """Load librjdev.so once per path; a clear error says how to build and name it."""
    where = library_path(path).resolve()
    if where not in _libs:
        lib = C.CDLL(str(where))
        lib.rj_init.argtypes = [C.c_void_p, C.POINTER(_Config), C.POINTER(_Port), C.c_void_p, C.c_size_t, C.c_uint32]
        lib.rj_init.restype = C.c_int
        lib.rj_boot.argtypes = [C.c_void_p, C.c_uint32]
        lib.rj_feed.argtypes = [C.c_void_p, C.c_char_p, C.c_size_t]
        lib.rj_qoi_check.argtypes = [C.c_char_p, C.c_size_t, C.c_uint32]
        lib.rj_qoi_check.restype = C.c_int
        lib.rj_crc32.argtypes = [C.c_char_p, C.c_size_t]
        lib.rj_crc32.restype = C.c_uint32
        _libs[where] = lib
    return _libs[where]


#: room for rj_device_t, which is opaque here (the library exports its size; checked at start).
_STATE_BYTES = 4096


class CDevice:
    """Same interface as :class:`rasterjit.hw.device.Device`, running the C core."""

    def __init__(self, config: DeviceConfig, lcd: Lcd, tx: Callable[[bytes], None],
                 on_frame: Callable[[int], None] | None = None, boot_id: int = 1,
                 library: str | os.PathLike[str] | None = None) -> None:
        self.lib = load_library(library)
        if C.c_size_t.in_dll(self.lib, "rj_state_size").value > _STATE_BYTES:
            raise RuntimeError("rj_device_t is larger than the buffer cdevice.py reserves for it")
        self.config = config
        self.lcd = lcd
        self.tx = tx
        self.on_frame = on_frame
        self._state = C.create_string_buffer(_STATE_BYTES)
        self._buf = C.create_string_buffer(config.max_body)
        self._callbacks = (_LCD_CMD(lambda _c, cmd: lcd.command(cmd)),
                           _BYTES(lambda _c, p, n: lcd.data(C.string_at(p, n))),
                           _BYTES(lambda _c, p, n: tx(C.string_at(p, n))),
                           _FRAME(self._frame_done))
        self._port = _Port(*self._callbacks, None)
        self._config = _Config(config.width, config.height, config.madctl, config.x_offset,
                               config.y_offset, config.max_payload, config.credits, config.codings)
        if self.lib.rj_init(self._state, C.byref(self._config), C.byref(self._port),
                            self._buf, config.max_body, boot_id) != 0:
            raise ValueError(f"the C core refused the configuration {config}")

    def _frame_done(self, _ctx: object, frame_id: int) -> None:
        if self.on_frame:
            self.on_frame(frame_id)

    def boot(self, boot_id: int) -> None:
        """Power-up (as :meth:`Device.boot`)."""
        self.lib.rj_boot(self._state, boot_id)

    def feed(self, data: bytes) -> None:
        """Bytes from the link."""
        self.lib.rj_feed(self._state, data, len(data))

    @property
    def counters(self) -> dict[str, int]:
        """The C core's counters, named as :data:`COUNTERS`."""
        n = len(COUNTERS)
        off = self.lib_counters_offset()
        arr = (C.c_uint32 * n).from_buffer(self._state, off)
        return dict(zip(COUNTERS, list(arr)))

    def lib_counters_offset(self) -> int:
        """Byte offset of ``counters`` in rj_device_t (exported by the library)."""
        return int(C.c_size_t.in_dll(self.lib, "rj_counters_offset").value)
