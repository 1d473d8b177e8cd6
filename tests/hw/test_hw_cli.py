"""``flash`` and ``emulate`` on the command line: real processes, exit codes, no tracebacks."""
from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def run(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rasterjit.hw.cli", *args], cwd=ROOT, env=ENV,
                          capture_output=True, text=True, timeout=timeout)


def run_main_cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rasterjit", *args], cwd=ROOT, env=ENV,
                          capture_output=True, text=True, timeout=timeout)


def test_flash_animation_ends_with_the_last_frame_on_the_panel(emulator, tmp_path):
    rasterjit = pytest.importorskip("rasterjit")
    from rasterjit.hw.cli import orbit_scenes
    emu = emulator("--pty")
    stats = tmp_path / "run.json"
    out = run("flash", "demo", "--port", emu.url, "--animate", "light", "--frames", "6",
              "--stats-json", str(stats))
    assert out.returncode == 0, out.stderr
    assert "6/6" in out.stderr          # the progress bar
    run_stats = json.loads(stats.read_text())
    assert len(run_stats["frames"]) == 6
    assert run_stats["frames"][0]["full"] and not run_stats["frames"][1]["full"]
    assert run_stats["totals"]["wire_bytes"] == sum(f["wire_bytes"] for f in run_stats["frames"])
    assert run_stats["device"]["width"] == 160
    last = list(orbit_scenes(rasterjit.demo_scene(), "light", 6))[-1]
    assert np.array_equal(emu.panel(), rasterjit.render(last).rgb565())


def test_flash_renders_with_the_chosen_options(emulator):
    import rasterjit
    emu = emulator("--pty")
    out = run_main_cli("flash", "demo", "--port", emu.url, "--shading", "exact", "--samples", "4",
                       "--lines", "wu", "--no-progress")
    assert out.returncode == 0, out.stderr
    want = rasterjit.render(rasterjit.demo_scene(), "exact", samples=4, lines="wu").rgb565()
    assert np.array_equal(emu.panel(), want)
    assert not np.array_equal(want, rasterjit.render(rasterjit.demo_scene()).rgb565())


def test_flash_through_the_main_cli_on_a_portrait_panel_renders_at_the_panel_size(emulator, tmp_path):
    import rasterjit
    emu = emulator("--tcp", "127.0.0.1:0", "--size", "128x160")
    scene = tmp_path / "scene.toml"
    scene.write_text('[camera]\neye = [300, 100, 150]\n[light]\nposition = [0, 0, 300]\n'
                     '[ground]\nsize = 400\n[[cube]]\ncorner = [0, 0, 0]\nsize = 60\n')
    stats = tmp_path / "run.json"
    out = run_main_cli("flash", str(scene), "--port", emu.url, "--animate", "camera", "--frames", "3",
                       "--fps", "10", "--no-progress", "--stats-json", str(stats))
    assert out.returncode == 0, out.stderr
    assert out.stderr == ""                          # --no-progress: no bar
    run_stats = json.loads(stats.read_text())
    assert run_stats["seconds"] >= 2 / 10            # 3 frames capped at 10 fps: 2 intervals at least
    from rasterjit.hw.cli import orbit_scenes
    last = list(orbit_scenes(rasterjit.load_scene(scene).with_size(128, 160), "camera", 3))[-1]
    assert np.array_equal(emu.panel(), rasterjit.render(last).rgb565())


def test_flash_without_a_device_fails_with_exit_1_and_a_message():
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    out = run("flash", "demo", "--port", f"socket://127.0.0.1:{srv.getsockname()[1]}", "--timeout", "0.5")
    srv.close()
    assert out.returncode == 1
    assert "no handshake" in out.stderr and "Traceback" not in out.stderr


@pytest.mark.parametrize("args, message", [
    (["flash", "demo", "--port", "bogus://x"], "bad port URL"),
    (["flash", "nosuchfile.toml", "--port", "socket://127.0.0.1:9"], "not found"),
    (["flash", "demo", "--port", "socket://127.0.0.1:9", "--frames", "3"], "--frames needs --animate"),
    (["flash", "demo", "--port", "socket://127.0.0.1:9", "--fps", "-1"], "must be a finite number > 0"),
    (["emulate", "--tcp", "localhost"], "--tcp must be HOST:PORT"),
    (["emulate", "--pty", "--size", "300x300"], "leaves the 132x162 GRAM"),
    (["emulate", "--pty", "--corrupt", "2"], "between 0 and 1"),
    (["emulate", "--pty", "--credits", "40"], "credits must be 1..32"),
    (["emulate", "--pty", "--reset-after", "x"], "--reset-after"),
    (["emulate"], "one of the arguments --pty --tcp is required"),
])
def test_bad_input_exits_2_naming_the_problem(args, message):
    out = run(*args, timeout=60)
    assert out.returncode == 2, out.stderr
    assert message in out.stderr and "Traceback" not in out.stderr


def test_emulate_stops_cleanly_on_sigterm_and_writes_its_stats(emulator):
    emu = emulator("--tcp", "127.0.0.1:0")
    assert emu.url.startswith("socket://127.0.0.1:")
    assert emu.stop() == 0
    assert emu.stats()["boots"] == 1
