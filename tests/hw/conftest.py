"""Fixtures for the hardware-link tests: emulator processes, the C core library, the QEMU board.

Every test that starts an emulator runs twice: once on the core it asks for (the
model) and once on the ARM firmware in QEMU (``board`` = ``qemu``), which replaces
any ``--core`` it passes.  A test parametrized over the host cores runs its QEMU
variant once (under ``core=python``); the ``core=c`` duplicate is deselected.
"""
from __future__ import annotations

import os
import select
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
FIRMWARE = ROOT / "hw" / "firmware"
START_TIMEOUT = 60.0   # the first start compiles the Numba decoder (cached afterwards)


class EmulatorProcess:
    """A running ``rasterjit emulate`` process; ``url`` is what it announced."""

    def __init__(self, args: list[str], tmp: Path) -> None:
        self.snapshot = tmp / "panel.png"
        self.stats_path = tmp / "emu-stats.json"
        cmd = [sys.executable, "-m", "rasterjit.hw.cli", "emulate", *args,
               "--snapshot", str(self.snapshot), "--stats-json", str(self.stats_path)]
        self.proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     env={**os.environ, "PYTHONPATH": str(ROOT)})
        self.url = self._announced()

    def _announced(self) -> str:
        deadline = time.monotonic() + START_TIMEOUT
        line = b""
        while not line.endswith(b"\n"):
            left = deadline - time.monotonic()
            ready, _, _ = select.select([self.proc.stdout], [], [], max(0.0, left))
            if not ready:
                self.stop()
                raise TimeoutError(f"emulator did not announce its port within {START_TIMEOUT} s")
            ch = os.read(self.proc.stdout.fileno(), 1)
            if not ch:
                err = self.proc.stderr.read().decode(errors="replace")
                raise RuntimeError(f"emulator exited with {self.proc.wait(5)}: {err}")
            line += ch
        return line.decode().strip()

    def panel(self) -> np.ndarray:
        """The last end-of-frame snapshot as RGB565."""
        from PIL import Image
        from rasterjit.hw.st7735 import rgb888_to_rgb565
        with Image.open(self.snapshot) as im:
            return rgb888_to_rgb565(np.asarray(im.convert("RGB")))

    def stats(self) -> dict:
        import json
        return json.loads(self.stats_path.read_text())

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        for f in (self.proc.stdout, self.proc.stderr):
            f.close()
        return self.proc.returncode


def _on_board(args: tuple[str, ...], image: Path) -> list[str]:
    """``args`` with the core replaced by the QEMU board running ``image``."""
    out, it = [], iter(args)
    for a in it:
        if a == "--core":
            next(it)
        else:
            out.append(a)
    return out + ["--core", "qemu", "--firmware", str(image)]


@pytest.fixture(params=["model", "qemu"])
def emulator(request, tmp_path):
    """Factory: ``emulator('--pty', '--baud', '0', ...)`` starts one, stopped at teardown
    (on the QEMU board for the ``qemu`` parameter)."""
    procs: list[EmulatorProcess] = []
    image = request.getfixturevalue("qemu_image") if request.param == "qemu" else None

    def start(*args: str) -> EmulatorProcess:
        sub = tmp_path / f"emu{len(procs)}"
        sub.mkdir()
        p = EmulatorProcess(_on_board(args, image) if image else list(args), sub)
        procs.append(p)
        return p

    yield start
    for p in procs:
        p.stop()


@pytest.fixture(scope="session")
def c_core():
    """Build the C device core with the host gcc (``make -C hw/firmware host``) and name it in
    ``$RASTERJIT_CDEVICE_LIB`` for this process and the emulators it starts."""
    out = subprocess.run(["make", "-C", str(FIRMWARE), "host"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, f"host build of the firmware core failed:\n{out.stdout}\n{out.stderr}"
    from rasterjit.hw.cdevice import ENV, load_library
    os.environ[ENV] = str(FIRMWARE / "build" / "host" / "librjdev.so")
    return load_library()


def pytest_collection_modifyitems(config, items):
    """The QEMU board replaces the host core: keep one QEMU variant per test."""
    keep, drop = [], []
    for item in items:
        params = getattr(getattr(item, "callspec", None), "params", {})
        (drop if params.get("emulator") == "qemu" and params.get("core") == "c" else keep).append(item)
    if drop:
        config.hook.pytest_deselected(items=drop)
        items[:] = keep


def qemu_missing() -> str | None:
    """Why the QEMU board cannot run here (None when it can)."""
    if shutil.which("arm-none-eabi-gcc") is None:
        return "arm-none-eabi-gcc not installed (apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi)"
    if shutil.which("qemu-system-arm") is None and not os.environ.get("RASTERJIT_QEMU"):
        return "qemu-system-arm not installed (apt-get install qemu-system-arm)"
    return None


@pytest.fixture(scope="session")
def qemu_image(tmp_path_factory) -> Path:
    """``make -C hw/firmware qemu`` into a fresh directory: the image the QEMU board runs."""
    why = qemu_missing()
    if why:
        pytest.skip(why)
    build = tmp_path_factory.mktemp("fw-build")
    out = subprocess.run(["make", "-C", str(FIRMWARE), "qemu", f"BUILD={build}"], capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, f"make qemu failed:\n{out.stdout}\n{out.stderr}"
    return build / "qemu" / "rasterjit.elf"
