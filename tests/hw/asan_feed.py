"""Feed the C device core many bad streams; run with the sanitizer build preloaded
(tests/hw/test_hw_firmware.py). Any out-of-bounds access or undefined behaviour aborts."""
from __future__ import annotations

import sys

import numpy as np

from test_hw_device import BAD, Board, _mutate, small_frame, sync, valid_stream


def main(n: int) -> int:
    rng = np.random.default_rng(1)
    boards = 0
    for k in range(n):
        b = Board("c")
        good = b"".join(valid_stream(small_frame(k)))
        ops = [(int(rng.integers(0, 4)), int(rng.integers(0, 1 << 20)), int(rng.integers(0, 256)))
               for _ in range(int(rng.integers(1, 16)))]
        noise = rng.integers(0, 256, int(rng.integers(0, 3000)), dtype=np.uint8).tobytes()
        stream = _mutate(good, ops) + sync() + b"".join(f() for f in BAD.values()) + noise
        step = int(rng.integers(1, 700))
        for i in range(0, len(stream), step):
            b.feed(stream[i:i + step])
        b.check_invariants()
        boards += 1
    print(f"{boards} streams fed without a sanitizer report")
    return 0


if __name__ == "__main__":
    sys.exit(main(int(sys.argv[1]) if len(sys.argv) > 1 else 100))
