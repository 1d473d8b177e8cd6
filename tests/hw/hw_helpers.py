"""Test pictures for the hardware-link tests."""
from __future__ import annotations

import numpy as np


def gradient_frame(h: int = 128, w: int = 160, seed: int = 0) -> np.ndarray:
    """A shaded-looking RGB565 test picture: gradients, flat areas and some noise."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:h, 0:w]
    r = (x * 31 // max(1, w - 1)).astype(np.uint16)
    g = ((x + y) * 63 // max(1, w + h - 2)).astype(np.uint16)
    b = (y * 31 // max(1, h - 1)).astype(np.uint16)
    img = (r << 11) | (g << 5) | b
    img[h // 4: h // 2, w // 4: w // 2] = 0xF800
    noise = rng.random((h, w)) < 0.02
    img[noise] = rng.integers(0, 65536, int(noise.sum()), dtype=np.uint16)
    return img.astype(np.uint16)


def moving_square(i: int, base: np.ndarray, size: int = 12) -> np.ndarray:
    """``base`` with a small square at a place that depends on ``i``."""
    h, w = base.shape
    img = base.copy()
    x, y = (7 * i) % (w - size), (5 * i) % (h - size)
    img[y:y + size, x:x + size] = (0x001F + 0x0841 * (i % 16)) & 0xFFFF
    return img
