# rasterjit board script for MicroPython (hw/PROTOCOL.md v1): copy rjdevice.py and this
# file to the board.  Pins are for a Raspberry Pi Pico (RP2040); change PINS for yours.
# The UART's receive buffer must hold CREDITS packets of MAX_PAYLOAD bytes.
import time

from machine import SPI, UART, Pin

import rjdevice

PINS = {"uart": 0, "tx": 0, "rx": 1, "spi": 0, "sck": 18, "mosi": 19, "cs": 17, "dc": 16, "rst": 20}
BAUD = 921600
WIDTH, HEIGHT, MADCTL, X_OFFSET, Y_OFFSET = 160, 128, 0x60, 0, 0
MAX_PAYLOAD, CREDITS = 1024, 4

uart = UART(PINS["uart"], baudrate=BAUD, tx=Pin(PINS["tx"]), rx=Pin(PINS["rx"]),
            rxbuf=CREDITS * (MAX_PAYLOAD + 16))
spi = SPI(PINS["spi"], baudrate=24_000_000, polarity=0, phase=0, sck=Pin(PINS["sck"]), mosi=Pin(PINS["mosi"]))
cs = Pin(PINS["cs"], Pin.OUT, value=1)
dc = Pin(PINS["dc"], Pin.OUT, value=1)
rst = Pin(PINS["rst"], Pin.OUT, value=1)


def lcd_cmd(cmd):
    dc(0)
    cs(0)
    spi.write(bytes((cmd,)))
    dc(1)
    if cmd in (0x01, 0x11):
        time.sleep_ms(150)


def lcd_data(data):
    cs(0)
    spi.write(data)


def main():
    rst(0)
    time.sleep_ms(10)
    rst(1)
    time.sleep_ms(120)
    boot_id = time.ticks_cpu() & 0xFFFFFFFF
    dev = rjdevice.Device((WIDTH, HEIGHT, MADCTL, X_OFFSET, Y_OFFSET, MAX_PAYLOAD, CREDITS, 0x03),
                          lcd_cmd, lcd_data, uart.write, boot_id)
    while True:
        n = uart.any()
        if n:
            dev.feed(uart.read(n))


main()
