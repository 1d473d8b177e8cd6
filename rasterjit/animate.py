"""Animations: the light or the camera orbiting the world's z axis, and frames written to a
file (``rasterjit render --animate``; ``rasterjit flash --animate`` shows the same orbits on
an LCD).

An orbit of N frames turns the light (or the camera) about the z axis by 360/N degrees a
frame, starting where the scene puts it; the camera keeps looking at the origin.  Frames
go to an animated GIF (256 colours a frame), an animated PNG (APNG, lossless) or a
numbered sequence of PNG files (``frame_%03d.png``: frame_000.png, frame_001.png, ...).
"""
from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path
from typing import TYPE_CHECKING, Iterable, Iterator

from .scene import Camera, Light, Scene, SceneError

if TYPE_CHECKING:
    import numpy as np

__all__ = ["ORBITS", "check_orbit", "orbit_scenes", "animation_kind", "write_animation"]

#: What an orbit can turn.
ORBITS = ("light", "camera")
#: A printf-style frame number in a file name: %d, %3d or %03d.
_NUMBER = re.compile(r"%0?\d*d")


def check_orbit(scene: Scene, what: str) -> None:
    """Raise SceneError unless `scene` can orbit `what` ("light" needs a light)."""
    if what not in ORBITS:
        raise SceneError(f"an orbit turns the light or the camera, got {what!r}")
    if what == "light" and scene.light is None:
        raise SceneError("--animate light needs a scene with a [light]")


def orbit_scenes(scene: Scene, what: str, frames: int) -> Iterator[Scene]:
    """`frames` scenes with the light (or the camera) turned about the z axis by 360/frames
    degrees each, the first one the scene itself.  Checks its arguments before it returns."""
    check_orbit(scene, what)
    if isinstance(frames, bool) or not isinstance(frames, int) or frames < 1:
        raise SceneError(f"an orbit needs a whole number of frames >= 1, got {frames!r}")
    return _orbit(scene, what, frames)


def _orbit(scene: Scene, what: str, frames: int) -> Iterator[Scene]:
    for i in range(frames):
        a = 2 * math.pi * i / frames
        if what == "light":
            yield dataclasses.replace(scene, light=Light(position=_turn(scene.light.position, a)))
        else:
            yield dataclasses.replace(scene, camera=Camera(eye=_turn(scene.camera.eye, a),
                                                           focal=scene.camera.focal))


def _turn(p: tuple[float, float, float], a: float) -> tuple[float, float, float]:
    c, s = math.cos(a), math.sin(a)
    return (p[0] * c - p[1] * s, p[0] * s + p[1] * c, p[2])


def animation_kind(path: str | Path) -> str:
    """``"sequence"`` for a name with a frame number (``frame_%03d.png``), ``"gif"`` for
    ``.gif``, ``"apng"`` for ``.png``; SceneError naming the path otherwise."""
    name = Path(path).name
    numbers = _NUMBER.findall(name)
    if numbers:
        if len(numbers) > 1 or name.count("%") != 1 or not name.lower().endswith(".png"):
            raise SceneError(f"a numbered frame sequence needs one frame number (%d or %03d) in a "
                             f".png name, e.g. frame_%03d.png, got {str(path)!r}")
        return "sequence"
    if "%" in name:
        raise SceneError(f"the frame number in {str(path)!r} must be %d or %0Nd, e.g. frame_%03d.png")
    suffix = Path(name).suffix.lower()
    if suffix == ".gif":
        return "gif"
    if suffix == ".png":
        return "apng"
    raise SceneError(f"an animation is written as .gif, .png (APNG) or numbered PNGs "
                     f"(frame_%03d.png), got {str(path)!r}")


def write_animation(frames: Iterable[np.ndarray], path: str | Path, fps: float = 30.0) -> list[Path]:
    """Write (H, W, 3) uint8 frames to `path` as :func:`animation_kind` says, `fps` frames a
    second, looping; returns the files written.  GIF and APNG keep every frame in memory
    until they are written; a sequence writes each frame as it comes."""
    from PIL import Image

    kind = animation_kind(path)
    if not (math.isfinite(fps) and fps > 0):
        raise SceneError(f"fps must be a finite number > 0, got {fps!r}")
    path = Path(path)
    if kind == "sequence":
        written = []
        for i, rgb in enumerate(frames):
            p = path.with_name(path.name % i)
            Image.fromarray(rgb, mode="RGB").save(p, format="PNG")
            written.append(p)
        return written
    images = [Image.fromarray(rgb, mode="RGB") for rgb in frames]
    if not images:
        raise SceneError("an animation needs at least one frame")
    ms = max(1, round(1000.0 / fps))
    images[0].save(path, format="GIF" if kind == "gif" else "PNG", save_all=True,
                   append_images=images[1:], duration=ms, loop=0)
    return [path]
