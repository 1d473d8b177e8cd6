"""The hardware link (issue 3): frames to an ST7735 panel on a microcontroller board.

See hw/PROTOCOL.md for the wire protocol and docs/hw.md for usage.
"""
from .display import (DeviceRejected, Display, FrameError, FrameStats, LinkError, LinkTimeout,
                      to_rgb565)
from .st7735 import ST7735

__all__ = ["Display", "FrameStats", "LinkError", "LinkTimeout", "DeviceRejected", "FrameError",
           "ST7735", "to_rgb565"]
