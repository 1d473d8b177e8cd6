"""The firmware's budget, measured on QEMU's Cortex-M3 (docs/hw.md, "The budget on the chip").

    make -C hw/firmware qemu firmware
    python hw/firmware/qemu/budget.py hw/firmware/build/qemu/rasterjit.elf [--json out.json]

Runs the image in its timing mode under ``-icount shift=0`` (one guest instruction
is one ns of virtual time; SysTick at QEMU's 200 MHz system clock then ticks once
every 5 instructions, checked by the image's calibration loop).  Every ``rj_feed``
call runs with interrupts masked, so the ticks are the core's alone: COBS, CRC,
checks, decoding, the ACK on UART0 and the LPC1769's SSP loop shape writing each
panel byte.  For each coding it sends full packets of one kind of qoi565 op (or raw
pixels), waits for each ACK, and reports instructions per packet, per link byte
and per pixel; then LPC1769 time at 100 and 120 MHz for the assumed CPI, with
the SSP wire time at the configured 12.5 MHz, and the largest baud rate kept up with.
"""
from __future__ import annotations

import argparse
import json
import re
import struct
import sys
import threading
import time
from pathlib import Path

import numpy as np

from rasterjit.hw import protocol as P
from rasterjit.hw.device import DeviceConfig
from rasterjit.hw.qemu import QemuCore

CPI = 1.5            # assumed LPC1769 cycles per instruction (docs/hw.md says why)
SSP_HZ = 12.5e6      # lpc1769/main.c: SSP0CPSR = 8 at CCLK 100 MHz
MAX_PAYLOAD = 1024
W, H = 160, 128


def rect(seq: int, w: int, h: int, coding: int, data: bytes) -> bytes:
    payload = struct.pack("<HHHHB", 0, 0, w, h, coding) + data
    assert len(payload) <= MAX_PAYLOAD, len(payload)
    return P.frame(P.build_body(P.T_RECT, seq, payload))


def streams(rng: np.random.Generator) -> dict[str, tuple[bytes, int, int, int]]:
    """coding name -> (data, w, h, coding): one full packet of each kind."""
    room = MAX_PAYLOAD - P.RECT_HEADER
    out = {}
    n = room // 2 // W * W                                     # whole rows of raw pixels
    out["raw"] = (rng.integers(1, 256, 2 * n, dtype=np.uint8).tobytes(), W, n // W, 0)
    k = W * H // 318                                           # 0xFF ext runs of 318 pixels
    out["qoi565 runs"] = (bytes([0xFF, 0xFF]) * k, 318 // 2, 2 * k, 1)
    n = room // W * W
    out["qoi565 diffs"] = (bytes([0x7A]) * n, W, n // W, 1)   # r + 1: one byte a pixel
    n = room // 2 // W * W
    out["qoi565 luma"] = (bytes([0xA8, 0x9A]) * n, W, n // W, 1)   # dg + 8, two bytes a pixel
    n = room // W * W
    out["qoi565 index"] = (bytes(rng.integers(1, 64, n, dtype=np.uint8)), W, n // W, 1)
    n = room // 3 // W * W
    lit = bytearray()
    for v in rng.integers(1, 65536, n):
        lit += bytes([0xFE, int(v) >> 8 or 1, int(v) & 0xFF or 1])
    out["qoi565 literals"] = (bytes(lit), W, n // W, 1)
    return out


class Probe:
    """The QEMU board in timing mode, one packet at a time."""

    def __init__(self, image: str) -> None:
        self.answers = 0
        self.cond = threading.Condition()
        self._splitter = P.FrameSplitter()
        cfg = DeviceConfig(width=W, height=H, madctl=0x60, x_offset=0, y_offset=0,
                           max_payload=MAX_PAYLOAD, credits=8)
        self.core = QemuCore(cfg, _NoPanel(), self._tx, image=image, measure=True, icount=True)

    def _tx(self, data: bytes) -> None:
        with self.cond:
            self.answers += len(self._splitter.feed(data))
            self.cond.notify_all()

    def send(self, wire: bytes) -> dict[str, int]:
        """Feed one packet, wait for its answer; the instructions and bytes it cost."""
        before = self.core.info()
        with self.cond:
            want = self.answers + 1
        self.core.feed(wire)
        with self.cond:
            if not self.cond.wait_for(lambda: self.answers >= want, 30):
                raise RuntimeError("the board did not answer a packet within 30 s")
        # the ACK leaves from inside rj_feed; its ticks count once that call returns
        deadline = time.monotonic() + 30
        while (after := self.core.info())["feed_bytes"] < before["feed_bytes"] + len(wire):
            if time.monotonic() > deadline:
                raise RuntimeError("the board did not account for a packet within 30 s")
            time.sleep(0.001)
        ticks = ((after["feed_ticks_hi"] << 32 | after["feed_ticks_lo"])
                 - (before["feed_ticks_hi"] << 32 | before["feed_ticks_lo"]))
        per_tick = after["calib_instr"] / after["calib_ticks"]
        return {"instructions": round(ticks * per_tick), "link_bytes": len(wire),
                "lcd_bytes": after["lcd_bytes"] - before["lcd_bytes"]}


class _NoPanel:
    """Timing mode sends nothing to the panel model."""

    def command(self, cmd: int) -> None:
        raise AssertionError("timing mode drove the panel")

    def data(self, data: bytes) -> None:
        raise AssertionError("timing mode drove the panel")


def measure(image: str, repeats: int = 3) -> dict:
    rng = np.random.default_rng(1)
    probe = Probe(image)
    try:
        info = probe.core.info()
        result = {"calibration": {"instructions": info["calib_instr"], "ticks": info["calib_ticks"]},
                  "codings": {}}
        probe.send(P.frame(P.build_body(P.T_SYNC, 0, P.sync_payload(7, 0))))
        seq = 0
        for name, (data, w, h, coding) in streams(rng).items():
            runs = []
            for _ in range(repeats):
                runs.append(probe.send(rect(seq, w, h, coding, data)))
                seq += 1
            r = min(runs, key=lambda x: x["instructions"])
            r.update(pixels=w * h, data_bytes=len(data))
            result["codings"][name] = r
        eof = probe.send(P.frame(P.build_body(P.T_EOF, seq, struct.pack("<I", 1))))
        result["eof_packet"] = eof
        result["stack_high_water"] = probe.core.stack_high_water()
        result["device"] = probe.core.counters
    finally:
        probe.core.close()
    return result


def verdict(r: dict, mhz: float, cpi: float = CPI) -> dict:
    """LPC1769 time per link byte (CPU + SSP wire, conservatively added) and the largest baud."""
    cpu = r["instructions"] * cpi / (mhz * 1e6)
    spi = r["lcd_bytes"] * 8 / SSP_HZ
    per_byte = (cpu + spi) / r["link_bytes"]
    return {"cpu_us_per_packet": cpu * 1e6, "spi_us_per_packet": spi * 1e6,
            "us_per_link_byte": per_byte * 1e6, "max_baud": 10 / per_byte}


def table(res: dict) -> str:
    rows = ["| coding | link bytes/packet | pixels/packet | instr/packet | instr/link byte | instr/pixel "
            "| 100 MHz us/link byte (CPU+SPI) | 120 MHz | largest baud at 100 MHz | keeps up with 921600 |",
            "|---|---|---|---|---|---|---|---|---|---|"]
    for name, r in res["codings"].items():
        v100, v120 = verdict(r, 100), verdict(r, 120)
        rows.append(f"| {name} | {r['link_bytes']} | {r['pixels']} | {r['instructions']} | "
                    f"{r['instructions'] / r['link_bytes']:.1f} | {r['instructions'] / r['pixels']:.1f} | "
                    f"{v100['us_per_link_byte']:.2f} | {v120['us_per_link_byte']:.2f} | "
                    f"{v100['max_baud']:,.0f} | {'yes' if v100['max_baud'] >= 921600 else 'no'} |")
    return "\n".join(rows)


def sizes(map_path: str | Path) -> dict[str, dict[str, int]]:
    """Output sections of a GNU ld map file: name -> address and size in bytes."""
    text = Path(map_path).read_text()
    return {m.group(1): {"addr": int(m.group(2), 16), "size": int(m.group(3), 16)}
            for m in re.finditer(r"^(\.\w+)\s+0x([0-9a-f]+)\s+0x([0-9a-f]+)", text, re.M)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("image", help="hw/firmware/build/qemu/rasterjit.elf")
    ap.add_argument("--repeats", type=int, default=3, help="packets of each kind (the fewest instructions count)")
    ap.add_argument("--json", metavar="PATH", help="write the measurements as JSON")
    ap.add_argument("--lpc-map", metavar="MAP", help="the LPC1769 image's map file: print its flash and RAM use")
    args = ap.parse_args(argv)
    if not Path(args.image).is_file():
        print(f"budget: {args.image} does not exist (make -C hw/firmware qemu)", file=sys.stderr)
        return 2
    res = measure(args.image, args.repeats)
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1))
    print(f"calibration: {res['calibration']['instructions']} instructions = {res['calibration']['ticks']} ticks")
    print(f"EOF packet: {res['eof_packet']['instructions']} instructions; "
          f"stack high-water {res['stack_high_water']} bytes; CPI {CPI}, SSP {SSP_HZ / 1e6:g} MHz\n")
    print(table(res))
    if args.lpc_map:
        sec = sizes(args.lpc_map)
        flash = sec[".text"]["size"] + sec.get(".data", {"size": 0})["size"]
        local = sum(sec[n]["size"] for n in (".data", ".bss", ".noinit") if n in sec)
        ahb = sec.get(".ahb", {"size": 0})["size"]
        print(f"\nLPC1769: flash {flash} of 524288 bytes; local SRAM {local} of 32768 bytes "
              f"(the stack has the other {32768 - local}); AHB SRAM {ahb} of 32768 bytes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
