"""The ST7735 controller model, checked against luma.lcd's st7735 driver and the datasheet."""
from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from rasterjit.hw.st7735 import GRAM_COLS, GRAM_ROWS, ST7735, rgb565_to_rgb888, rgb888_to_rgb565

luma_device = pytest.importorskip("luma.lcd.device", reason="luma.lcd is a test dependency (pip install luma.lcd)")


class ForwardToModel:
    """luma's serial interface, replaced: command/data bytes go into the model."""

    def __init__(self, model: ST7735) -> None:
        self.model = model

    def command(self, *cmd: int) -> None:
        for c in cmd:
            self.model.command(c)

    def data(self, data) -> None:
        self.model.data(bytes(data))

    def cleanup(self) -> None:
        pass


def luma_st7735(model: ST7735, **kw):
    return luma_device.st7735(ForwardToModel(model), backlight=lambda on: None, **kw)


def random_image(w: int, h: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


@pytest.mark.parametrize("rotate", [0, 1, 2, 3])
def test_panel_shows_exactly_what_luma_was_given(rotate):
    """luma's rotate=r turns the picture r x 90 degrees clockwise on the 160x128 panel."""
    model = ST7735()
    dev = luma_st7735(model, rotate=rotate)
    first = random_image(dev.width, dev.height, rotate)
    second = first.copy()
    second[10:30, 20:50] = 255 - second[10:30, 20:50]   # luma's diff framebuffer sends a small window
    for img in (first, second):
        dev.display(Image.fromarray(img))
        expected = np.rot90(img, k=-rotate) >> 2          # 18-bit COLMOD keeps 6 bits a primary
        assert np.array_equal(model.view6(160, 128), expected)
    assert model.dropped_writes == 0
    assert model.colmod == 0x06 and model.madctl == 0x60 and not model.sleeping


def test_luma_offsets_land_in_the_offset_window():
    model = ST7735()
    dev = luma_st7735(model, h_offset=2, v_offset=1)
    img = random_image(160, 128, 7)
    dev.display(Image.fromarray(img))
    assert np.array_equal(model.view6(160, 128, 2, 1), img >> 2)


@pytest.mark.parametrize("panel_bgr", [True, False])
def test_luma_bgr_flag_against_a_bgr_panel(panel_bgr):
    model = ST7735(panel_bgr=panel_bgr)
    dev = luma_st7735(model, bgr=True)
    img = random_image(160, 128, 8)
    dev.display(Image.fromarray(img))
    shown = model.view6(160, 128)
    want = img >> 2 if panel_bgr else (img >> 2)[..., ::-1]
    assert np.array_equal(shown, want)


def test_luma_inverse_and_display_off_change_what_a_viewer_sees():
    model = ST7735()
    dev = luma_st7735(model, inverse=True)
    img = random_image(160, 128, 9)
    dev.display(Image.fromarray(img))
    v = model.view6(160, 128)
    assert np.array_equal(model.view_rgb888(160, 128), 255 - ((v << 2) | (v >> 4)))
    dev.hide()
    assert not model.view_rgb888(160, 128).any()


def _window(m: ST7735, xs: int, xe: int, ys: int, ye: int) -> None:
    m.command(0x2A)
    m.data(bytes([xs >> 8, xs & 255, xe >> 8, xe & 255]))
    m.command(0x2B)
    m.data(bytes([ys >> 8, ys & 255, ye >> 8, ye & 255]))
    m.command(0x2C)


def _rgb565_mode(m: ST7735, madctl: int = 0) -> None:
    m.command(0x11)
    m.command(0x3A)
    m.data(b"\x05")
    m.command(0x36)
    m.data(bytes([madctl]))


# datasheet 9.10.2 (132 x 162): where logical (x, y) lands, per (MV, MX, MY)
DATASHEET = {
    (0, 0, 0): lambda x, y: (x, y),
    (0, 0, 1): lambda x, y: (x, 161 - y),
    (0, 1, 0): lambda x, y: (131 - x, y),
    (0, 1, 1): lambda x, y: (131 - x, 161 - y),
    (1, 0, 0): lambda x, y: (y, x),
    (1, 0, 1): lambda x, y: (y, 161 - x),
    (1, 1, 0): lambda x, y: (131 - y, x),
    (1, 1, 1): lambda x, y: (131 - y, 161 - x),
}


@pytest.mark.parametrize("bits", sorted(DATASHEET))
def test_madctl_address_mapping_follows_the_datasheet(bits):
    mv, mx, my = bits
    m = ST7735()
    _rgb565_mode(m, mv << 5 | mx << 6 | my << 7)
    m.gram[:] = 0
    # 0xF81F = (31, 0, 31) in RGB565 -> (63, 0, 63) in the 18-bit GRAM
    for x, y in [(0, 0), (5, 3), (100, 20), (127, 127)]:
        _window(m, x, x, y, y)
        m.data(b"\xf8\x1f")
        col, row = DATASHEET[bits](x, y)
        assert m.gram[row, col].tolist() == [63, 0, 63]
    assert (m.gram != 0).any(axis=2).sum() == 4


def test_ramwr_wraps_inside_the_window_and_restarts_at_its_corner():
    m = ST7735()
    _rgb565_mode(m)
    _window(m, 10, 12, 20, 21)                 # 3 x 2 window
    px = np.arange(1, 10, dtype=">u2")         # 9 pixels: the 7th..9th overwrite row 0
    m.data(px.tobytes())
    got = m.view_rgb565(3, 2, 10, 20)
    assert got.tolist() == [[7, 8, 9], [4, 5, 6]]


def test_pixel_data_may_arrive_in_any_split():
    m1, m2 = ST7735(seed=1), ST7735(seed=1)
    for m in (m1, m2):
        _rgb565_mode(m)
        _window(m, 0, 9, 0, 9)
    data = np.random.default_rng(0).integers(0, 256, 200, dtype=np.uint8).tobytes()
    m1.data(data)
    for i in range(0, 200, 3):
        m2.data(data[i:i + 3])
    assert np.array_equal(m1.gram, m2.gram)


def test_12_bit_colour_packs_two_pixels_in_three_bytes():
    m = ST7735()
    m.command(0x3A)
    m.data(b"\x03")
    _window(m, 0, 1, 0, 0)
    m.data(bytes([0xF0, 0x8A, 0x5C]))           # (F, 0, 8) and (A, 5, C)
    v = m.view6(2, 1)
    expand = lambda n: (n << 2) | (n >> 2)      # noqa: E731
    assert v[0].tolist() == [[expand(0xF), 0, expand(0x8)], [expand(0xA), expand(0x5), expand(0xC)]]


def test_writes_outside_the_gram_are_dropped_and_counted():
    m = ST7735()
    _rgb565_mode(m)
    before = m.gram.copy()
    _window(m, 130, 133, 0, 0)                 # columns 132 and 133 do not exist
    m.data(b"\xff\xff" * 4)
    assert m.dropped_writes == 2
    assert (m.gram != before).any(axis=2).sum() == 2


def test_swreset_restores_defaults_and_any_command_ends_ramwr():
    m = ST7735()
    _rgb565_mode(m, 0x60)
    _window(m, 0, 0, 0, 0)
    m.data(b"\x00")
    m.command(0x00)                            # NOP ends the write; the half pixel is dropped
    m.data(b"\xff")
    m.command(0x01)
    assert (m.colmod, m.madctl, m.sleeping, m.display_on) == (0x06, 0x00, True, False)
    assert (m.xs, m.xe, m.ys, m.ye) == (0, GRAM_COLS - 1, 0, GRAM_ROWS - 1)


def test_rgb565_rgb888_round_trip_is_lossless():
    px = np.arange(65536, dtype=np.uint16)
    assert np.array_equal(rgb888_to_rgb565(rgb565_to_rgb888(px)), px)
