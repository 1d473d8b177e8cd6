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
    env = {**os.environ, "RASTERJIT_RJDEV": str(tmp_path / "host-asan" / "librjdev.so"),
           "LD_PRELOAD": " ".join(runtimes), "ASAN_OPTIONS": "detect_leaks=0:abort_on_error=1",
           "PYTHONPATH": os.pathsep.join([str(FIRMWARE.parents[1]), str(Path(__file__).parent)])}
    res = subprocess.run([sys.executable, str(Path(__file__).with_name("asan_feed.py")), "80"], env=env,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr[-4000:]
    assert "80 streams fed without a sanitizer report" in res.stdout
