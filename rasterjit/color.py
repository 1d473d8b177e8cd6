"""RGB565, the ST7735's 16-bit pixel format (COLMOD 0x05): 5 bits red, 6 green, 5 blue,
sent high byte first.  Used by ``Frame.rgb565()``, the link's host side and the panel model."""
from __future__ import annotations

import numpy as np

__all__ = ["rgb888_to_rgb565", "rgb565_to_rgb888"]


def rgb888_to_rgb565(rgb: np.ndarray) -> np.ndarray:
    """(..., 3) uint8 -> (...,) uint16 RGB565, keeping each primary's top bits."""
    rgb = np.asarray(rgb, np.uint16)
    return ((rgb[..., 0] >> 3) << 11 | (rgb[..., 1] >> 2) << 5 | (rgb[..., 2] >> 3)).astype(np.uint16)


def rgb565_to_rgb888(px: np.ndarray) -> np.ndarray:
    """(...,) uint16 RGB565 -> (..., 3) uint8 by bit replication (the inverse of
    :func:`rgb888_to_rgb565` on every RGB565 value)."""
    px = np.asarray(px, np.uint16)
    r, g, b = (px >> 11) & 31, (px >> 5) & 63, px & 31
    out = np.stack([(r << 3) | (r >> 2), (g << 2) | (g >> 4), (b << 3) | (b >> 2)], axis=-1)
    return out.astype(np.uint8)
