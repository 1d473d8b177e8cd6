# rasterjit device core for MicroPython, the fast version: rjdevice.Device with its two
# hot loops compiled by the viper emitter (machine words, no objects per byte):
#   - the COBS receive loop (every link byte), up to the next frame delimiter;
#   - the qoi565 check and decoder (every pixel), decoding into a reused buffer.
# Everything else (packets, windows, acknowledgements) is rjdevice.py's, which stays the
# reference: tests/hw/test_hw_micropython.py runs both under the unix port and compares
# the SPI bus and the link byte for byte.  MicroPython only (viper does not exist in CPython).
import array

import micropython

import rjdevice

# receive state words in Device.rx: len, left, code, in_frame, overflow, have_block
_LEN, _LEFT, _CODE, _IN, _OVF, _HAVE = 0, 1, 2, 3, 4, 5


@micropython.viper
def _cobs_scan(data, i: int, n: int, buf, cap: int, rx) -> int:
    """Unstuff data[i:n] into buf until a zero byte; returns its index (n if none)."""
    d = ptr8(data)
    b8 = ptr8(buf)
    st = ptr32(rx)
    ln = st[0]
    left = st[1]
    code = st[2]
    ovf = st[4]
    have = st[5]
    while i < n:
        b = int(d[i])
        if b == 0:
            break
        st[3] = 1
        if left == 0:
            if have and code != 0xFF:
                if ln < cap:
                    b8[ln] = 0
                    ln += 1
                else:
                    ovf = 1
            code = b
            left = b - 1
            have = 1
        else:
            if ln < cap:
                b8[ln] = b
                ln += 1
            else:
                ovf = 1
            left -= 1
        i += 1
    st[0] = ln
    st[1] = left
    st[2] = code
    st[4] = ovf
    st[5] = have
    return i


@micropython.viper
def _qoi_check(data, n: int, npix: int, table) -> int:
    """0 ok, 1 overrun, 2 underrun, 3 truncated (PROTOCOL section 6.2)."""
    d = ptr8(data)
    t = ptr16(table)
    k = 0
    while k < 64:
        t[k] = 0
        k += 1
    i = 0
    j = 0
    p = 0
    while i < n:
        op = int(d[i])
        i += 1
        run = 1
        px = p
        if op < 0x40:
            px = int(t[op])
        elif op < 0x80:
            px = ((((p >> 11) + ((op >> 4) & 3) - 2) & 31) << 11 |
                  ((((p >> 5) & 63) + ((op >> 2) & 3) - 2) & 63) << 5 |
                  (((p & 31) + (op & 3) - 2) & 31))
        elif op < 0xC0:
            if i >= n:
                return 3
            nb = int(d[i])
            i += 1
            dg = (op & 63) - 32
            half = ((op & 63) >> 1) - 16
            px = ((((p >> 11) + half + (nb >> 4) - 8) & 31) << 11 |
                  ((((p >> 5) & 63) + dg) & 63) << 5 |
                  (((p & 31) + half + (nb & 15) - 8) & 31))
        elif op < 0xFE:
            run = (op & 63) + 1
        elif op == 0xFE:
            if i + 1 >= n:
                return 3
            px = int(d[i]) << 8 | int(d[i + 1])
            i += 2
        else:
            if i >= n:
                return 3
            run = int(d[i]) + 63
            i += 1
        t[((px >> 11) * 3 + ((px >> 5) & 63) * 5 + (px & 31) * 7) & 63] = px
        p = px
        if run > npix - j:
            return 1
        j += run
    if j < npix:
        return 2
    return 0


@micropython.viper
def _qoi_fill(data, n: int, pos, table, out, cap: int) -> int:
    """Decode a checked stream into out[0:cap] (big-endian RGB565), resuming from pos =
    [index, pixels of the current op left, pixel]; returns the bytes written."""
    d = ptr8(data)
    t = ptr16(table)
    o8 = ptr8(out)
    st = ptr32(pos)
    i = st[0]
    run = st[1]
    px = st[2]
    o = 0
    while True:
        hi = px >> 8
        lo = px & 0xFF
        while run > 0 and o < cap:
            o8[o] = hi
            o8[o + 1] = lo
            o += 2
            run -= 1
        if o >= cap or i >= n:
            break
        p = px
        op = int(d[i])
        i += 1
        run = 1
        if op < 0x40:
            px = int(t[op])
        elif op < 0x80:
            px = ((((p >> 11) + ((op >> 4) & 3) - 2) & 31) << 11 |
                  ((((p >> 5) & 63) + ((op >> 2) & 3) - 2) & 63) << 5 |
                  (((p & 31) + (op & 3) - 2) & 31))
        elif op < 0xC0:
            nb = int(d[i])
            i += 1
            dg = (op & 63) - 32
            half = ((op & 63) >> 1) - 16
            px = ((((p >> 11) + half + (nb >> 4) - 8) & 31) << 11 |
                  ((((p >> 5) & 63) + dg) & 63) << 5 |
                  (((p & 31) + half + (nb & 15) - 8) & 31))
        elif op < 0xFE:
            run = (op & 63) + 1
        elif op == 0xFE:
            px = int(d[i]) << 8 | int(d[i + 1])
            i += 2
        else:
            run = int(d[i]) + 63
            i += 1
        t[((px >> 11) * 3 + ((px >> 5) & 63) * 5 + (px & 31) * 7) & 63] = px
    st[0] = i
    st[1] = run
    st[2] = px
    return o


def qoi_check(data, npix, table=None):
    return _qoi_check(data, len(data), npix, table or array.array("H", bytes(128)))


def qoi_stream(data, lcd_data, chunk=512, table=None, out=None):
    """Decode a checked stream to lcd_data in pieces of at most ``chunk`` bytes."""
    table = table or array.array("H", bytes(128))
    out = out or bytearray(chunk)
    pos = array.array("i", (0, 0, 0))
    for k in range(64):
        table[k] = 0
    n = len(data)
    view = memoryview(out)
    while True:
        o = _qoi_fill(data, n, pos, table, out, len(out))
        if not o:
            return
        lcd_data(out if o == len(out) else view[:o])


class Device(rjdevice.Device):
    """rjdevice.Device with the viper receive loop and qoi565 decoder."""

    def __init__(self, config, lcd_cmd, lcd_data, tx, boot_id, frame_done=None):
        self.rx = array.array("i", (0, 0, 0, 0, 0, 0))
        self._table = array.array("H", bytes(128))
        self._out = bytearray(512)
        super().__init__(config, lcd_cmd, lcd_data, tx, boot_id, frame_done)

    def _reset_rx(self):
        super()._reset_rx()
        rx = self.rx
        for k in range(6):
            rx[k] = 0

    def feed(self, data):
        n, i, rx = len(data), 0, self.rx
        while i < n:
            i = _cobs_scan(data, i, n, self.buf, self.cap, rx)
            if i >= n:
                return
            # a frame delimiter: hand the viper state to rjdevice's end_of_frame
            self.len, self.left, self.code = rx[_LEN], rx[_LEFT], rx[_CODE]
            self.in_frame, self.overflow, self.have_block = bool(rx[_IN]), bool(rx[_OVF]), bool(rx[_HAVE])
            self.end_of_frame()
            self._reset_rx()
            i += 1

    def rect(self, p):
        if len(p) < 9 or p[8] != 1 or not self.codings & 2:
            return super().rect(p)   # raw pixels and bad headers: the reference path
        x, y, w, h = p[0] | p[1] << 8, p[2] | p[3] << 8, p[4] | p[5] << 8, p[6] | p[7] << 8
        if not w or not h or x + w > self.width or y + h > self.height:
            return 5
        data = p[9:]
        if qoi_check(data, w * h, self._table):
            return 6
        self.counters[3] += 1
        self.window(x, y, w, h)
        qoi_stream(data, self.lcd_data, table=self._table, out=self._out)
        return 0
