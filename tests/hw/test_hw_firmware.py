"""The device firmware builds with real compilers: host gcc always, arm-none-eabi-gcc if present."""
from __future__ import annotations

import os
import re
import sys
import shutil
import subprocess
from pathlib import Path

import pytest

FIRMWARE = Path(__file__).resolve().parents[2] / "hw" / "firmware"
ARM_GCC = shutil.which("arm-none-eabi-gcc")


def make(target: str, build: Path) -> subprocess.CompletedProcess:
    return subprocess.run(["make", "-C", str(FIRMWARE), target, f"BUILD={build}"], capture_output=True,
                          text=True, timeout=300)


def test_device_core_compiles_with_host_gcc_and_warnings_as_errors(tmp_path):
    out = make("host", tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr
    lib = tmp_path / "host" / "librjdev.so"
    syms = subprocess.run(["nm", "-D", "--defined-only", str(lib)], capture_output=True, text=True).stdout
    for name in ("rj_init", "rj_boot", "rj_feed", "rj_qoi_check", "rj_crc32", "rj_counters_offset"):
        assert re.search(rf"\b{name}\b", syms), f"{name} missing from {lib}"


def test_the_c_core_library_must_be_named_with_a_clear_error(monkeypatch, tmp_path):
    from rasterjit.hw.cdevice import ENV, library_path
    monkeypatch.delenv(ENV, raising=False)
    with pytest.raises(FileNotFoundError, match="RASTERJIT_CDEVICE_LIB"):
        library_path()
    with pytest.raises(FileNotFoundError, match="nothere.so does not exist: build it with make"):
        library_path(tmp_path / "nothere.so")
    monkeypatch.setenv(ENV, str(tmp_path / "nothere.so"))
    with pytest.raises(FileNotFoundError, match="does not exist"):
        library_path()


def test_c_core_state_fits_the_buffer_the_python_wrapper_gives_it(c_core):
    import ctypes

    from rasterjit.hw.cdevice import _STATE_BYTES
    assert ctypes.c_size_t.in_dll(c_core, "rj_state_size").value <= _STATE_BYTES


@pytest.mark.skipif(ARM_GCC is None, reason="arm-none-eabi-gcc not installed (apt-get install gcc-arm-none-eabi "
                    "libnewlib-arm-none-eabi); the host-gcc build above still checks the core")
def test_lpc1769_firmware_cross_compiles_and_fits_the_chip(tmp_path):
    out = make("firmware", tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr
    elf = tmp_path / "lpc1769" / "rasterjit.elf"
    size = subprocess.run(["arm-none-eabi-size", "-A", str(elf)], capture_output=True, text=True).stdout
    sections = {m.group(1): (int(m.group(2)), int(m.group(3)))
                for m in re.finditer(r"^(\.\w+)\s+(\d+)\s+(\d+)", size, re.M)}
    assert sections[".text"][0] < 512 * 1024 and sections[".text"][1] == 0           # flash
    ram = sum(n for name, (n, addr) in sections.items() if 0x10000000 <= addr < 0x10008000)
    ahb = sum(n for name, (n, addr) in sections.items() if 0x2007C000 <= addr < 0x20084000)
    assert ram + 1024 < 32 * 1024, f"{ram} bytes of local SRAM used, the stack needs room"
    assert ahb <= 32 * 1024
    header = subprocess.run(["arm-none-eabi-readelf", "-h", str(elf)], capture_output=True, text=True).stdout
    assert "ARM" in header and "EXEC" in header
    assert (tmp_path / "lpc1769" / "rasterjit.bin").stat().st_size > 1000


def test_c_core_has_no_memory_errors_on_bad_input_under_asan_and_ubsan(tmp_path):
    out = make("host-asan", tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr
    runtimes = [subprocess.run(["gcc", f"-print-file-name={lib}"], capture_output=True, text=True).stdout.strip()
                for lib in ("libasan.so", "libubsan.so")]
    env = {**os.environ, "RASTERJIT_CDEVICE_LIB": str(tmp_path / "host-asan" / "librjdev.so"),
           "LD_PRELOAD": " ".join(runtimes), "ASAN_OPTIONS": "detect_leaks=0:abort_on_error=1",
           "PYTHONPATH": os.pathsep.join([str(FIRMWARE.parents[1]), str(Path(__file__).parent)])}
    res = subprocess.run([sys.executable, str(Path(__file__).with_name("asan_feed.py")), "80"], env=env,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr[-4000:]
    assert "80 streams fed without a sanitizer report" in res.stdout


# --- the LPC1769 port against UM10360 -----------------------------------------------

BAUDS = (115200, 230400, 250000, 460800, 500000, 576000, 921600, 1000000)
PROBE = r"""
#include <stdio.h>
#include "clocks.h"
int main(void) {
    printf("plan %u %u %u %u %u %u %u %u %u\n", PLL0_M, PLL0_N, FCCO_HZ, CCLK_DIV, CCLK_HZ, FLASHTIM,
           SSP_CPSR, SSP_SCR, SSP_HZ);
    unsigned bauds[] = {%BAUDS%};
    for (unsigned i = 0; i < sizeof bauds / sizeof bauds[0]; i++) {
        lpc_uart_div_t d;
        int rc = lpc_uart_divisor(CCLK_HZ, bauds[i], &d);
        printf("uart %u %d %u %u %u %u %u %u\n", bauds[i], rc, d.pclk_div, d.pclksel, d.dl, d.divaddval,
               d.mulval, d.baud_x100);
    }
    return 0;
}
"""


@pytest.fixture(scope="module")
def clock_plan(tmp_path_factory):
    """clocks.h (what lpc1769/main.c programs) compiled on the host and run."""
    d = tmp_path_factory.mktemp("clocks")
    (d / "probe.c").write_text(PROBE.replace("%BAUDS%", ", ".join(map(str, BAUDS))))
    out = subprocess.run(["gcc", "-std=c99", "-Wall", "-Werror", f"-I{FIRMWARE / 'lpc1769'}", "-o", str(d / "probe"),
                          str(d / "probe.c")], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    lines = subprocess.run([str(d / "probe")], capture_output=True, text=True, check=True).stdout.splitlines()
    plan = dict(zip(("m", "n", "fcco", "cclk_div", "cclk", "flashtim", "cpsr", "scr", "ssp"),
                    map(int, lines[0].split()[1:])))
    uart = {}
    for line in lines[1:]:
        baud, rc, div, sel, dl, add, mul, got = map(int, line.split()[1:])
        uart[baud] = dict(rc=rc, pclk_div=div, pclksel=sel, dl=dl, divaddval=add, mulval=mul, baud_x100=got)
    return plan, uart


def uart_violations(pclk: float, dl: int, add: int, mul: int) -> list[str]:
    """UM10360 14.4.12: the constraints on U0DLL/U0DLM/U0FDR."""
    bad = []
    if not 1 <= mul <= 15:
        bad.append("MULVAL outside 1..15")
    if not 0 <= add < mul:
        bad.append("DIVADDVAL >= MULVAL")
    if not 1 <= dl <= 0xFFFF:
        bad.append("DL outside 1..65535")
    if add > 0 and dl >> 8 == 0 and (dl & 0xFF) < 3:
        bad.append("DLL < 3 with the fractional divider on and DLM = 0")
    return bad


def uart_baud(pclk: float, dl: int, add: int, mul: int) -> float:
    return pclk / (16 * dl * (1 + add / mul))


def test_the_old_921600_setting_is_what_the_manual_forbids():
    # DLL = 1, DIVADDVAL/MULVAL = 9/13 at PCLK 25 MHz: close in rate, invalid for the UART
    assert abs(uart_baud(25e6, 1, 9, 13) / 921600 - 1) < 0.01
    assert uart_violations(25e6, 1, 9, 13) == ["DLL < 3 with the fractional divider on and DLM = 0"]


@pytest.mark.parametrize("baud", BAUDS)
def test_uart0_divisors_obey_um10360_within_1_percent_for_every_baud(clock_plan, baud):
    plan, uart = clock_plan
    u = uart[baud]
    assert u["rc"] == 0, f"no valid divisor for {baud} baud"
    pclk = plan["cclk"] / u["pclk_div"]
    assert {1: 1, 2: 2, 4: 0, 8: 3}[u["pclk_div"]] == u["pclksel"]      # PCLKSEL0 code (UM10360 4.7.3)
    assert uart_violations(pclk, u["dl"], u["divaddval"], u["mulval"]) == []
    got = uart_baud(pclk, u["dl"], u["divaddval"], u["mulval"])
    assert abs(got / baud - 1) < 0.01, f"{got:.0f} baud for {baud}"
    assert abs(got - u["baud_x100"] / 100) < 1


def test_921600_baud_uses_the_values_main_c_documents(clock_plan):
    _, uart = clock_plan
    u = uart[921600]
    assert (u["pclk_div"], u["dl"], u["divaddval"], u["mulval"]) == (1, 5, 5, 14)
    assert "uart0_init(921600)" in (FIRMWARE / "lpc1769" / "main.c").read_text()


def test_pll0_flash_and_ssp_clocks_are_within_um10360_and_the_st7735(clock_plan):
    plan, _ = clock_plan
    assert 6 <= plan["m"] <= 512 and 1 <= plan["n"] <= 32                    # UM10360 4.5.10
    assert plan["fcco"] == 2 * plan["m"] * 12_000_000 // plan["n"]
    assert 275e6 <= plan["fcco"] <= 550e6
    assert plan["cclk"] == plan["fcco"] // plan["cclk_div"] and plan["cclk"] <= 120e6
    assert plan["cclk_div"] >= 3   # CCLKCFG >= 2 while PLL0 is connected
    # flash accelerator (UM10360 5.4): FLASHTIM k (k + 1 CPU clocks) is good to 20 MHz * (k + 1); 5 for any CCLK
    assert plan["flashtim"] == 5 or plan["cclk"] <= 20e6 * (plan["flashtim"] + 1)
    assert plan["cpsr"] % 2 == 0 and 2 <= plan["cpsr"] <= 254
    assert plan["ssp"] == plan["cclk"] // (plan["cpsr"] * (plan["scr"] + 1))
    assert 1 / plan["ssp"] >= 66e-9, f"SSP at {plan['ssp'] / 1e6} MHz is faster than the ST7735's 66 ns write cycle"


def test_pll0_writes_are_each_followed_by_the_feed_sequence():
    src = (FIRMWARE / "lpc1769" / "main.c").read_text()
    body = src[src.index("static void clock_100mhz"):]
    body = body[:body.index("\n}\n")]
    statements = [s.strip() for s in re.sub(r"/\*.*?\*/", "", body, flags=re.S).replace("{}", "{};").split(";")]
    writes = [i for i, s in enumerate(statements) if re.match(r"PLL0(CFG|CON)\s*=", s)]
    assert len(writes) == 3   # configure, enable, connect
    for i in writes:
        assert statements[i + 1:i + 3] == ["PLL0FEED = 0xAA", "PLL0FEED = 0x55"], statements[i]
    assert any("PLL0STAT" in s and "26" in s for s in statements)   # waits for PLOCK0 before connecting


@pytest.mark.skipif(ARM_GCC is None, reason="arm-none-eabi-gcc not installed (apt-get install gcc-arm-none-eabi "
                    "libnewlib-arm-none-eabi)")
def test_bin_and_hex_carry_the_boot_checksum(tmp_path):
    import struct
    out = make("firmware", tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr
    bin_ = (tmp_path / "lpc1769" / "rasterjit.bin").read_bytes()
    assert sum(struct.unpack("<8I", bin_[:32])) % 2**32 == 0     # UM10360 32.3.1.1: valid user code
    image = bytearray()
    for line in (tmp_path / "lpc1769" / "rasterjit.hex").read_text().split():
        rec = bytes.fromhex(line[1:])
        assert sum(rec) % 256 == 0, f"bad Intel HEX record checksum: {line}"
        n, addr, kind = rec[0], rec[1] << 8 | rec[2], rec[3]
        if kind == 0:
            assert addr == len(image) % 65536
            image += rec[4:4 + n]
    assert bytes(image) == bin_
