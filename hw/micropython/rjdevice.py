# rasterjit device core for MicroPython (hw/PROTOCOL.md v1).
#
# The same state machine as hw/firmware/src/rj_device.c, in the Python subset that
# MicroPython runs (no numpy, no f-strings, no dataclasses).  main.py wires it to a
# UART and an ST7735 on SPI; tests/hw/test_hw_micropython.py runs this file under
# CPython against the C and Python cores.
import struct

try:
    from binascii import crc32 as _crc32
except ImportError:  # a port built without binascii.crc32
    _crc32 = None

VERSION = 1
T_SYNC, T_RECT, T_EOF, T_HELLO, T_ACK, T_NAK = 0x01, 0x10, 0x11, 0x81, 0x82, 0x83
NO_SEQ = 0xFFFF
COUNTERS = ("frames_in", "acks", "naks", "rects", "eofs", "frames_done", "duplicates", "syncs",
            "bad_crc", "bad_cobs", "oversize", "unknown_type", "bad_window", "bad_pixels",
            "out_of_window", "bad_length", "unsynced")
_REASON = (None, 8, 9, 10, 11, 12, 13, 14, 15)   # NAK reason -> counter index


def crc32(data):
    if _crc32 is not None:
        return _crc32(data) & 0xFFFFFFFF
    c = 0xFFFFFFFF
    for b in data:
        c ^= b
        for _ in range(8):
            c = (c >> 1) ^ (0xEDB88320 if c & 1 else 0)
    return c ^ 0xFFFFFFFF


def cobs_encode(data):
    out = bytearray(b"\x00")
    code_at, code = 0, 1
    for b in data:
        if b == 0:
            out[code_at] = code
            code_at, code = len(out), 1
            out.append(0)
        else:
            out.append(b)
            code += 1
            if code == 0xFF:
                out[code_at] = code
                code_at, code = len(out), 1
                out.append(0)
    out[code_at] = code
    return out


def _qoi_op(state, data, i, n):
    """One qoi565 op at data[i]: returns (pixel, run, next i); run 0 if truncated."""
    table = state[0]
    p = state[1]
    op = data[i]
    i += 1
    run = 1
    if op < 0x40:
        px = table[op]
    elif op < 0x80:
        px = ((((p >> 11) + ((op >> 4) & 3) - 2) & 31) << 11 |
              ((((p >> 5) & 63) + ((op >> 2) & 3) - 2) & 63) << 5 |
              (((p & 31) + (op & 3) - 2) & 31))
    elif op < 0xC0:
        if i >= n:
            return 0, 0, i
        nb = data[i]
        i += 1
        dg = (op & 63) - 32
        half = (dg + 32) // 2 - 16
        px = ((((p >> 11) + half + (nb >> 4) - 8) & 31) << 11 |
              ((((p >> 5) & 63) + dg) & 63) << 5 |
              (((p & 31) + half + (nb & 15) - 8) & 31))
    elif op < 0xFE:
        px = p
        run = (op & 63) + 1
    elif op == 0xFE:
        if i + 1 >= n:
            return 0, 0, i
        px = data[i] << 8 | data[i + 1]
        i += 2
    else:
        if i >= n:
            return 0, 0, i
        px = p
        run = data[i] + 63
        i += 1
    table[((px >> 11) * 3 + ((px >> 5) & 63) * 5 + (px & 31) * 7) & 63] = px
    state[1] = px
    return px, run, i


def qoi_check(data, npix):
    """0 ok, 1 overrun, 2 underrun, 3 truncated (PROTOCOL section 6.2)."""
    state = [[0] * 64, 0]
    i, j, n = 0, 0, len(data)
    while i < n:
        _, run, i = _qoi_op(state, data, i, n)
        if not run:
            return 3
        if run > npix - j:
            return 1
        j += run
    return 2 if j < npix else 0


def qoi_stream(data, lcd_data, chunk=128):
    state = [[0] * 64, 0]
    out = bytearray(chunk)
    o, i, n = 0, 0, len(data)
    while i < n:
        px, run, i = _qoi_op(state, data, i, n)
        hi, lo = px >> 8, px & 0xFF
        for _ in range(run):
            out[o] = hi
            out[o + 1] = lo
            o += 2
            if o == chunk:
                lcd_data(out)
                o = 0
    if o:
        lcd_data(out[:o])


class Device:
    """config: (width, height, madctl, x_offset, y_offset, max_payload, credits, codings)."""

    def __init__(self, config, lcd_cmd, lcd_data, tx, boot_id, frame_done=None):
        (self.width, self.height, self.madctl, self.xoff, self.yoff,
         self.max_payload, self.credits, self.codings) = config
        self.cap = self.max_payload + 7
        self.buf = bytearray(self.cap)
        self.lcd_cmd, self.lcd_data, self.tx, self.frame_done = lcd_cmd, lcd_data, tx, frame_done
        self.counters = [0] * len(COUNTERS)
        self.boot(boot_id)

    # -- boot and panel --------------------------------------------------------
    def boot(self, boot_id):
        self.boot_id = boot_id & 0xFFFFFFFF
        self.synced = False
        self.base = self.sack = self.frames_done = self.tx_seq = 0
        self.eof = None
        self._reset_rx()
        self.init_panel()
        self.send_hello(0, 0x02)

    def _reset_rx(self):
        self.len = self.left = self.code = 0
        self.in_frame = self.overflow = self.have_block = False

    def init_panel(self):
        self.lcd_cmd(0x01)
        self.lcd_cmd(0x11)
        self.lcd_cmd(0x3A)
        self.lcd_data(b"\x05")
        self.lcd_cmd(0x36)
        self.lcd_data(bytes((self.madctl,)))
        self.lcd_cmd(0x20)
        self.window(0, 0, self.width, self.height)
        zeros = bytes(64)
        left = self.width * self.height * 2
        while left:
            k = min(left, 64)
            self.lcd_data(zeros[:k])
            left -= k
        self.lcd_cmd(0x29)

    def window(self, x, y, w, h):
        xs, ys = x + self.xoff, y + self.yoff
        self.lcd_cmd(0x2A)
        self.lcd_data(struct.pack(">HH", xs & 0xFFFF, (xs + w - 1) & 0xFFFF))
        self.lcd_cmd(0x2B)
        self.lcd_data(struct.pack(">HH", ys & 0xFFFF, (ys + h - 1) & 0xFFFF))
        self.lcd_cmd(0x2C)

    # -- transmit ---------------------------------------------------------------
    def send(self, ptype, payload):
        body = struct.pack("<BH", ptype, self.tx_seq) + payload
        body += struct.pack("<I", crc32(body))
        self.tx_seq = (self.tx_seq + 1) & 0xFFFF
        wire = cobs_encode(body)
        wire.append(0)
        self.tx(bytes(wire))

    def send_hello(self, nonce, flags):
        self.send(T_HELLO, struct.pack("<BBHHBBHHHBBII", VERSION, flags, self.width, self.height, 0x05,
                                       self.madctl, self.xoff, self.yoff, self.max_payload,
                                       self.credits, self.codings, self.boot_id, nonce))

    def send_ack(self, ptype, seq, extra):
        self.send(ptype, struct.pack("<IHHIIB", self.boot_id, seq, self.base, self.sack,
                                     self.frames_done, extra))

    def ack(self, seq):
        self.counters[1] += 1
        self.send_ack(T_ACK, seq, self.credits)

    def nak(self, reason, seq=NO_SEQ):
        self.counters[2] += 1
        self.counters[_REASON[reason]] += 1
        self.send_ack(T_NAK, seq, reason)

    # -- receive ------------------------------------------------------------------
    def feed(self, data):
        for b in data:
            if b == 0:
                self.end_of_frame()
                self._reset_rx()
                continue
            self.in_frame = True
            if self.left == 0:
                if self.have_block and self.code != 0xFF:
                    self._put(0)
                self.code = b
                self.left = b - 1
                self.have_block = True
            else:
                self._put(b)
                self.left -= 1

    def _put(self, b):
        if self.len < self.cap:
            self.buf[self.len] = b
            self.len += 1
        else:
            self.overflow = True

    def end_of_frame(self):
        if not self.in_frame:
            return
        self.counters[0] += 1
        if self.overflow:
            return self.nak(3)
        n = self.len
        if self.left or n < 7:
            return self.nak(2)
        body = memoryview(self.buf)[:n]
        if crc32(bytes(body[:n - 4])) != struct.unpack("<I", body[n - 4:n])[0]:
            return self.nak(1)
        ptype, seq = struct.unpack("<BH", body[:3])
        self.packet(ptype, seq, bytes(body[3:n - 4]))

    def packet(self, ptype, seq, p):
        if ptype == T_SYNC:
            if len(p) != 6:
                return self.nak(8)
            nonce, start = struct.unpack("<IH", p)
            self.counters[7] += 1
            self.synced = True
            self.base, self.sack, self.eof = start, 0, None
            return self.send_hello(nonce, 0x01)
        if ptype != T_RECT and ptype != T_EOF:
            return self.nak(4, seq)
        if not self.synced:
            self.counters[16] += 1
            return self.send_hello(0, 0x02)
        d = (seq - self.base) & 0xFFFF
        if d >= 0x8000 or (1 <= d <= 32 and (self.sack >> (d - 1)) & 1):
            self.counters[6] += 1
            return self.ack(seq)
        if d >= self.credits:
            return self.nak(7, seq)
        if ptype == T_RECT:
            reason = self.rect(p)
        elif len(p) != 4:
            reason = 8
        else:
            self.counters[4] += 1
            self.eof = (seq, struct.unpack("<I", p)[0])
            reason = 0
        if reason:
            return self.nak(reason, seq)
        self.mark(d)
        self.complete()
        self.ack(seq)

    def rect(self, p):
        if len(p) < 9:
            return 8
        x, y, w, h, coding = struct.unpack("<HHHHB", p[:9])
        if not w or not h or x + w > self.width or y + h > self.height:
            return 5
        data = p[9:]
        npix = w * h
        if coding == 0 and self.codings & 1:
            if len(data) != 2 * npix:
                return 6
            self.counters[3] += 1
            self.window(x, y, w, h)
            self.lcd_data(data)
            return 0
        if coding == 1 and self.codings & 2:
            if qoi_check(data, npix):
                return 6
            self.counters[3] += 1
            self.window(x, y, w, h)
            qoi_stream(data, self.lcd_data)
            return 0
        return 6

    def mark(self, d):
        if d == 0:
            self.base = (self.base + 1) & 0xFFFF
            while self.sack & 1:
                self.sack >>= 1
                self.base = (self.base + 1) & 0xFFFF
            self.sack >>= 1
        else:
            self.sack |= 1 << (d - 1)

    def complete(self):
        if self.eof is None:
            return
        seq, frame_id = self.eof
        if ((seq - self.base) & 0xFFFF) >= 0x8000:
            self.eof = None
            self.frames_done = frame_id
            self.counters[5] += 1
            if self.frame_done:
                self.frame_done(frame_id)
