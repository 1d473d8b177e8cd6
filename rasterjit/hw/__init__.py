"""The hardware link (issue 3): frames to an ST7735 panel on a microcontroller board.

See hw/PROTOCOL.md for the wire protocol and docs/hw.md for usage.  The names are imported
when first used (PEP 562), so ``rasterjit.hw.cli`` (the ``flash`` and ``emulate`` commands'
parsers) loads no Numba code until a command runs.
"""
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

_NAMES = {**{name: "display" for name in ("DeviceRejected", "Display", "FrameError", "FrameStats",
                                          "LinkError", "LinkTimeout", "to_rgb565")},
          "ST7735": "st7735"}

__all__ = ["Display", "FrameStats", "LinkError", "LinkTimeout", "DeviceRejected", "FrameError",
           "ST7735", "to_rgb565"]

if TYPE_CHECKING:
    from .display import (DeviceRejected, Display, FrameError, FrameStats, LinkError, LinkTimeout,
                          to_rgb565)
    from .st7735 import ST7735


def __getattr__(name: str) -> Any:
    module = _NAMES.get(name)
    if module is None:
        raise AttributeError(f"module 'rasterjit.hw' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(_NAMES)
