# Run by the MicroPython unix port (tests/hw/test_hw_micropython.py):
#   micropython mp_harness.py DIR_OF_RJDEVICE INPUT OUTPUT CONFIG [MODULE]
# feeds INPUT to MODULE.Device (rjdevice, or rjfast for the viper one) in 61-byte chunks and writes the SPI bus and the
# link as records: b"C" cmd | b"D" u32 length, bytes | b"T" u32 length, bytes.
import struct
import sys

sys.path.insert(0, sys.argv[1])
module = __import__(sys.argv[5] if len(sys.argv) > 5 else "rjdevice")  # noqa: E402

out = open(sys.argv[3], "wb")


def cmd(c):
    out.write(b"C" + bytes((c,)))


def data(d):
    out.write(b"D" + struct.pack("<I", len(d)) + bytes(d))


def tx(d):
    out.write(b"T" + struct.pack("<I", len(d)) + bytes(d))


config = tuple(int(v) for v in sys.argv[4].split(","))
dev = module.Device(config, cmd, data, tx, 0x1234)
stream = open(sys.argv[2], "rb").read()
for i in range(0, len(stream), 61):
    dev.feed(stream[i:i + 61])
out.write(b"N" + struct.pack("<" + "I" * len(dev.counters), *dev.counters))
out.close()
