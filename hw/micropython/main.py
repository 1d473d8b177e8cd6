# rasterjit board script for MicroPython (hw/PROTOCOL.md v1): copy rjdevice.py, rjfast.py
# and this file to the board (docs/hw.md, "MicroPython").  PROFILE picks the pins; the
# UART's receive buffer must hold CREDITS packets of MAX_PAYLOAD bytes.
import time

from machine import SPI, UART, Pin

try:
    import rjfast as rjdevice   # the viper loops (a port without the native emitter has none)
except (ImportError, SyntaxError):
    import rjdevice

# Raspberry Pi Pico (RP2040) + ST7735: the link on UART0 (GP0 TX, GP1 RX) through a
# 3.3 V USB-UART adapter (the Pico's own USB is the REPL); the panel on SPI0.  The ST7735
# takes a 66 ns serial write cycle at least (15 MHz): the RP2040 divides its 125 MHz
# peripheral clock by an even number, so asking 15 MHz gives 12.5 MHz.
PROFILES = {
    "pico": {"uart": 0, "tx": 0, "rx": 1, "spi": 0, "sck": 18, "mosi": 19, "cs": 17, "dc": 16, "rst": 20,
             "spi_hz": 15_000_000},
}
PROFILE = "pico"
PINS = PROFILES[PROFILE]
BAUD = 921600
WIDTH, HEIGHT, MADCTL, X_OFFSET, Y_OFFSET = 160, 128, 0x60, 0, 0
MAX_PAYLOAD, CREDITS = 1024, 4

uart = UART(PINS["uart"], baudrate=BAUD, tx=Pin(PINS["tx"]), rx=Pin(PINS["rx"]),
            rxbuf=CREDITS * (MAX_PAYLOAD + 16))
spi = SPI(PINS["spi"], baudrate=PINS["spi_hz"], polarity=0, phase=0, sck=Pin(PINS["sck"]), mosi=Pin(PINS["mosi"]))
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
