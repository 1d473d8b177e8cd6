"""A model of the ST7735 display controller (CONVENTIONS "The LCD").

The model is fed what the MCU puts on the SPI bus: ``command(byte)`` with D/CX
low and ``data(bytes)`` with D/CX high.  It keeps the 132 x 162 GRAM in
18-bit colour (6 bits a primary) and implements SWRESET, SLPIN/SLPOUT,
INVON/INVOFF, DISPON/DISPOFF, COLMOD 12/16/18-bit, MADCTL (MY, MX, MV, BGR),
CASET/RASET windows and RAMWR streaming with wrap-around.  The address mapping
is the datasheet's table 9.10.2 (GM = 132 x 162): with MV the column counter
drives the physical row; MX mirrors the physical column (131 - c), MY the
physical row (161 - r).  Writes that fall outside the GRAM are dropped and
counted, as the chip ignores them.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from ..color import rgb565_to_rgb888, rgb888_to_rgb565  # noqa: F401 - part of this module's API

__all__ = ["ST7735", "GRAM_COLS", "GRAM_ROWS", "MADCTL_MY", "MADCTL_MX", "MADCTL_MV",
           "MADCTL_ML", "MADCTL_BGR", "MADCTL_MH", "ROTATIONS", "rgb565_to_rgb888",
           "rgb888_to_rgb565"]

GRAM_COLS, GRAM_ROWS = 132, 162
MADCTL_MY, MADCTL_MX, MADCTL_MV, MADCTL_ML, MADCTL_BGR, MADCTL_MH = 0x80, 0x40, 0x20, 0x10, 0x08, 0x04
#: MADCTL for rotations 0..3 of a portrait-native panel (0 and 2 portrait, 1 and 3 landscape).
ROTATIONS = (MADCTL_MX | MADCTL_MY, MADCTL_MY | MADCTL_MV, 0x00, MADCTL_MX | MADCTL_MV)

SWRESET, SLPIN, SLPOUT, INVOFF, INVON, DISPOFF, DISPON = 0x01, 0x10, 0x11, 0x20, 0x21, 0x28, 0x29
CASET, RASET, RAMWR, MADCTL, COLMOD = 0x2A, 0x2B, 0x2C, 0x36, 0x3A
_BYTES_PER_GROUP = {0x03: (3, 2), 0x05: (2, 1), 0x06: (3, 1)}  # COLMOD -> (bytes, pixels)


@njit(cache=True)
def _store_run(gram, rgb, counter, xs, ys, ww, wh, madctl):
    """Write ``rgb[k]`` at RAMWR address ``counter + k`` of the window (``xs``, ``ys``,
    ``ww`` x ``wh``, wrapping) through ``madctl``; returns how many fell outside the GRAM."""
    rows, cols = gram.shape[0], gram.shape[1]
    dropped = 0
    for k in range(rgb.shape[0]):
        i = counter + k
        x = xs + i % ww
        y = ys + (i // ww) % wh
        if madctl & MADCTL_MV:
            pc, pr = y, x
        else:
            pc, pr = x, y
        if madctl & MADCTL_MX:
            pc = cols - 1 - pc
        if madctl & MADCTL_MY:
            pr = rows - 1 - pr
        if 0 <= pc < cols and 0 <= pr < rows:
            gram[pr, pc, 0] = rgb[k, 0]
            gram[pr, pc, 1] = rgb[k, 1]
            gram[pr, pc, 2] = rgb[k, 2]
        else:
            dropped += 1
    return dropped


class ST7735:
    """The controller: feed it SPI commands and data, read the GRAM or the panel."""

    def __init__(self, panel_bgr: bool = False, seed: int = 0) -> None:
        self.panel_bgr = panel_bgr
        # power-on GRAM content is undefined: model it as noise
        self.gram = np.random.default_rng(seed).integers(0, 64, (GRAM_ROWS, GRAM_COLS, 3), dtype=np.uint8)
        self.commands = 0
        self.dropped_writes = 0
        self.hardware_reset()

    # -- state -----------------------------------------------------------
    def hardware_reset(self) -> None:
        """RESX low: registers to their defaults (GRAM keeps its content)."""
        self.sleeping = True
        self.display_on = False
        self.inverted = False
        self.madctl = 0x00
        self.colmod = 0x06
        self.xs, self.xe, self.ys, self.ye = 0, GRAM_COLS - 1, 0, GRAM_ROWS - 1
        self._cmd: int | None = None
        self._args = bytearray()
        self._counter = 0
        self._pending = bytearray()

    # -- the bus ---------------------------------------------------------
    def command(self, cmd: int) -> None:
        """A byte with D/CX low: ends any RAMWR and starts a command."""
        self._finish()
        self.commands += 1
        cmd &= 0xFF
        self._cmd, self._args = cmd, bytearray()
        if cmd == SWRESET:
            self.hardware_reset()
        elif cmd == SLPIN:
            self.sleeping = True
        elif cmd == SLPOUT:
            self.sleeping = False
        elif cmd in (INVOFF, INVON):
            self.inverted = cmd == INVON
        elif cmd in (DISPOFF, DISPON):
            self.display_on = cmd == DISPON
        elif cmd == RAMWR:
            self._counter = 0
            self._pending = bytearray()

    def data(self, data: bytes | bytearray | list[int]) -> None:
        """Bytes with D/CX high: command parameters or pixel data after RAMWR."""
        data = bytes(data)
        if self._cmd == RAMWR:
            self._write_pixels(data)
        elif self._cmd is not None:
            self._args += data
            self._apply_args()

    def _finish(self) -> None:
        self._pending = bytearray()

    def _apply_args(self) -> None:
        a = self._args
        if self._cmd == CASET and len(a) >= 4:
            self.xs, self.xe = a[0] << 8 | a[1], a[2] << 8 | a[3]
        elif self._cmd == RASET and len(a) >= 4:
            self.ys, self.ye = a[0] << 8 | a[1], a[2] << 8 | a[3]
        elif self._cmd == MADCTL and len(a) >= 1:
            self.madctl = a[0] & 0xFC
        elif self._cmd == COLMOD and len(a) >= 1 and (a[0] & 0x07) in _BYTES_PER_GROUP:
            self.colmod = a[0] & 0x07

    # -- pixel path ------------------------------------------------------
    def _write_pixels(self, data: bytes) -> None:
        nbytes, npix = _BYTES_PER_GROUP[self.colmod]
        buf = self._pending + data
        ngroups = len(buf) // nbytes
        self._pending = bytearray(buf[ngroups * nbytes:])
        if not ngroups:
            return
        g = np.frombuffer(bytes(buf[:ngroups * nbytes]), np.uint8).reshape(ngroups, nbytes).astype(np.uint16)
        rgb = self._decode_groups(g).reshape(-1, 3)
        if self.madctl & MADCTL_BGR:
            rgb = rgb[:, ::-1]
        self._store(rgb)

    def _decode_groups(self, g: np.ndarray) -> np.ndarray:
        """Byte groups -> (n, 3) 6-bit primaries (the datasheet's 16->18 bit LUT default)."""
        if self.colmod == 0x05:
            px = g[:, 0] << 8 | g[:, 1]
            r, gg, b = (px >> 11) & 31, (px >> 5) & 63, px & 31
            return np.stack([(r << 1) | (r >> 4), gg, (b << 1) | (b >> 4)], -1).astype(np.uint8)
        if self.colmod == 0x06:
            return (g >> 2).astype(np.uint8)
        n4 = np.stack([g[:, 0] >> 4, g[:, 0] & 15, g[:, 1] >> 4, g[:, 1] & 15, g[:, 2] >> 4, g[:, 2] & 15], -1)
        return ((n4 << 2) | (n4 >> 2)).astype(np.uint8).reshape(-1, 2, 3)

    def _store(self, rgb: np.ndarray) -> None:
        n = len(rgb)
        ww, wh = self.xe - self.xs + 1, self.ye - self.ys + 1
        if ww <= 0 or wh <= 0:
            self.dropped_writes += n
        else:
            self.dropped_writes += int(_store_run(self.gram, np.ascontiguousarray(rgb), self._counter,
                                                  self.xs, self.ys, ww, wh, self.madctl))
        self._counter += n

    def physical(self, x, y):
        """GRAM (column, row) of logical address (x, y) under the current MADCTL."""
        m = self.madctl
        pc, pr = (y, x) if m & MADCTL_MV else (x, y)
        if m & MADCTL_MX:
            pc = GRAM_COLS - 1 - pc
        if m & MADCTL_MY:
            pr = GRAM_ROWS - 1 - pr
        return pc, pr

    # -- what the panel shows ---------------------------------------------
    def view6(self, width: int, height: int, x_offset: int = 0, y_offset: int = 0) -> np.ndarray:
        """(height, width, 3) 6-bit GRAM content seen through the current MADCTL:
        logical pixel (x, y) of a window starting at the offsets."""
        y, x = np.mgrid[0:height, 0:width]
        pc, pr = self.physical(x + x_offset, y + y_offset)
        if (pc.min() < 0 or pr.min() < 0 or pc.max() >= GRAM_COLS or pr.max() >= GRAM_ROWS):
            raise ValueError(f"a {width}x{height} view at offset ({x_offset}, {y_offset}) "
                             f"leaves the {GRAM_COLS}x{GRAM_ROWS} GRAM under MADCTL 0x{self.madctl:02x}")
        rgb = self.gram[pr, pc]
        if self.panel_bgr:
            rgb = rgb[..., ::-1]
        return rgb

    def view_rgb565(self, width: int, height: int, x_offset: int = 0, y_offset: int = 0) -> np.ndarray:
        """:meth:`view6` as RGB565 (the colour the host sent in COLMOD 0x05)."""
        v = self.view6(width, height, x_offset, y_offset).astype(np.uint16)
        return ((v[..., 0] >> 1) << 11 | v[..., 1] << 5 | (v[..., 2] >> 1)).astype(np.uint16)

    def view_rgb888(self, width: int, height: int, x_offset: int = 0, y_offset: int = 0) -> np.ndarray:
        """What a viewer sees: 8-bit colour, black when the display is off or asleep,
        inverted after INVON."""
        if self.sleeping or not self.display_on:
            return np.zeros((height, width, 3), np.uint8)
        v = self.view6(width, height, x_offset, y_offset)
        v = (v << 2) | (v >> 4)
        return (255 - v) if self.inverted else v
