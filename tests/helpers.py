"""Shared helpers of the core tests (imported as a module; tests/hw has a conftest of its own)."""
import dataclasses
import subprocess
import sys

import rasterjit as rj


def with_scale(scene: rj.Scene, scale: float) -> rj.Scene:
    """The scene with an explicit screen scale (pixels per projection-plane unit)."""
    return dataclasses.replace(scene, screen=dataclasses.replace(scene.screen, scale=scale))


def run_cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run the real console entry point in a fresh interpreter."""
    return subprocess.run([sys.executable, "-m", "rasterjit", *args], capture_output=True,
                          text=True, timeout=timeout)
