"""Write the LPC1769 boot checksum into a raw image (UM10360 ch. 32.3.1.1).

    python3 lpc_checksum.py rasterjit.bin

The boot loader runs user code only if the first eight vector-table words sum to
zero (mod 2^32); vector 7 is reserved for that: it becomes the two's complement of
the sum of words 0-6.  Any flasher then works, not only those that patch it.
"""
import struct
import sys


def patch(path: str) -> int:
    with open(path, "r+b") as f:
        head = f.read(32)
        if len(head) < 32:
            raise SystemExit(f"{path}: {len(head)} bytes, too short for a vector table")
        words = struct.unpack("<8I", head)
        check = -sum(words[:7]) & 0xFFFFFFFF
        f.seek(28)
        f.write(struct.pack("<I", check))
    return check


if __name__ == "__main__":
    print(f"{sys.argv[1]}: vector 7 = {patch(sys.argv[1]):#010x}")
