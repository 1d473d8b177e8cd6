import dataclasses
import subprocess
import sys

import pytest

import rasterjit as rj


@pytest.fixture
def demo() -> rj.Scene:
    return rj.demo_scene()


def with_scale(scene: rj.Scene, scale: float) -> rj.Scene:
    return dataclasses.replace(scene, screen=dataclasses.replace(scene.screen, scale=scale))


def run_cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run the real console entry point in a fresh interpreter."""
    return subprocess.run([sys.executable, "-m", "rasterjit", *args], capture_output=True,
                          text=True, timeout=timeout)
