"""The result of a render: the picture and the numbers behind every pixel."""
from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np


@dataclass(eq=False)
class Frame:
    """A rendered frame.

    - ``rgb`` (H, W, 3) uint8: the post-processed picture with the lines drawn over it.
    - ``intensity`` (H, W, 3) float64: the raw seed value I_c = K_c cos(phi)/|r|^2 (seed
      eq. 3) before post-processing; 0 where unlit, shadowed or without a light, NaN on the
      background.
    - ``ids`` (H, W) int32: -1 background, 0 ground, k the k-th cube (from 1).
    - ``depth`` (H, W) float64: viewer z_v of the surface under the pixel, inf on background.
    - ``shadow`` (H, W) bool: ground pixels inside a cube's shadow.
    - ``scale``: pixels per projection-plane unit used (fitted when the scene gave none).
    - ``intensity_range``: (I_min, I_max) that post-processing mapped to (floor, 255).

    ``ids``, ``intensity`` and ``depth`` are made from the kernels' buffers the first time they
    are read (a frame only shown on an LCD never pays for their 44 bytes a pixel).
    """

    rgb: np.ndarray
    shadow: np.ndarray
    scale: float
    intensity_range: tuple[float, float]
    shading: str = "bilinear"
    stages: tuple[str, ...] = field(default=())
    make_ids: Callable[[], np.ndarray] | None = field(default=None, repr=False)
    make_arrays: Callable[[], tuple[np.ndarray, np.ndarray]] | None = field(default=None, repr=False)
    _ids: np.ndarray | None = field(default=None, repr=False)
    _arrays: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)

    @property
    def ids(self) -> np.ndarray:
        if self._ids is None:
            self._ids = self.make_ids()
            self.make_ids = None
        return self._ids

    def _float_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        if self._arrays is None:
            self._arrays = self.make_arrays()
            self.make_arrays = None
        return self._arrays

    @property
    def intensity(self) -> np.ndarray:
        return self._float_arrays()[0]

    @property
    def depth(self) -> np.ndarray:
        return self._float_arrays()[1]

    @property
    def width(self) -> int:
        return self.rgb.shape[1]

    @property
    def height(self) -> int:
        return self.rgb.shape[0]

    def rgb565(self) -> np.ndarray:
        """The picture as (H, W) uint16 RGB565 (5 bits red, 6 green, 5 blue), the ST7735's
        COLMOD 0x05 format; send each value high byte first."""
        return rgb_to_rgb565(self.rgb)

    def png_bytes(self) -> bytes:
        """The picture encoded as PNG."""
        from PIL import Image

        buf = io.BytesIO()
        Image.fromarray(self.rgb, mode="RGB").save(buf, format="PNG")
        return buf.getvalue()

    def save(self, path: str | Path) -> None:
        """Write the picture as a PNG file."""
        Path(path).write_bytes(self.png_bytes())

    def _repr_png_(self) -> bytes:
        return self.png_bytes()


def rgb_to_rgb565(rgb: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 -> (H, W) uint16 RGB565 by truncating each primary."""
    rgb = np.asarray(rgb, dtype=np.uint8)
    r = rgb[..., 0].astype(np.uint16) >> 3
    g = rgb[..., 1].astype(np.uint16) >> 2
    b = rgb[..., 2].astype(np.uint16) >> 3
    return (r << 11) | (g << 5) | b
