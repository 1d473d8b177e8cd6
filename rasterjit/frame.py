"""The result of a render: the picture and the numbers behind every pixel."""
from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .color import rgb888_to_rgb565


@dataclass
class LazyArrays:
    """How a :class:`Frame` makes ``ids`` and (``intensity``, ``depth``) the first time they
    are read.  Both are picklable callables (module-level functions, their
    ``functools.partial``, methods of picklable objects), so a Frame pickles before its
    arrays are made too."""

    ids: Callable[[], np.ndarray]
    floats: Callable[[], tuple[np.ndarray, np.ndarray]]


@dataclass(eq=False, repr=False)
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
    - ``shading`` and ``options`` (precision, samples, lines, shadows): how it was rendered.

    ``ids``, ``intensity`` and ``depth`` are made from the kernels' buffers the first time they
    are read (a frame only shown on an LCD never pays for their 44 bytes a pixel); once all
    three are made, the Frame lets go of those buffers.
    """

    rgb: np.ndarray
    shadow: np.ndarray
    scale: float
    intensity_range: tuple[float, float]
    shading: str = "bilinear"
    stages: tuple[str, ...] = field(default=())
    options: dict[str, Any] = field(default_factory=dict)
    arrays: LazyArrays | None = None
    _ids: np.ndarray | None = None
    _floats: tuple[np.ndarray, np.ndarray] | None = None

    def __repr__(self) -> str:
        opts = "".join(f", {k}={v!r}" for k, v in self.options.items())
        return f"Frame({self.width} x {self.height}, shading={self.shading!r}{opts})"

    def _made(self) -> None:
        if self._ids is not None and self._floats is not None:
            self.arrays = None   # the pass buffers behind them go back to the pool

    @property
    def ids(self) -> np.ndarray:
        if self._ids is None:
            self._ids = self.arrays.ids()
            self._made()
        return self._ids

    def _float_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        if self._floats is None:
            self._floats = self.arrays.floats()
            self._made()
        return self._floats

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
        return rgb888_to_rgb565(self.rgb)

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
