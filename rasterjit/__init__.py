"""rasterjit: a Numba software renderer for tiny 3D scenes on microcontroller LCDs.

``render(scene)`` turns a :class:`Scene` (cubes over a ground plane, a point light, world
axes) into a :class:`Frame`, with the mathematics of the course's lecture notes
(docs/conventions.md).

The names are imported when first used (PEP 562): ``import rasterjit`` or
``rasterjit.scene`` loads no kernel, so building, loading and checking scenes does not pay
for Numba; ``rasterjit.render`` does.
"""
from __future__ import annotations

import importlib
import sys
import types
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: Each public name and the module that defines it.
_NAMES = {
    **{name: "scene" for name in ("Axes", "Camera", "Cube", "Ground", "Light", "Rays", "Scene",
                                  "SceneError", "Screen", "demo_scene", "load_scene",
                                  "save_scene", "scene_from_dict")},
    "Frame": "frame",
    "render": "render",
}

__all__ = sorted(_NAMES)

if TYPE_CHECKING:
    from .frame import Frame
    from .render import render
    from .scene import (Axes, Camera, Cube, Ground, Light, Rays, Scene, SceneError, Screen,
                        demo_scene, load_scene, save_scene, scene_from_dict)


class _Package(types.ModuleType):
    """The package's module type: importing the submodule ``rasterjit.render`` binds the
    function ``render``, not the submodule, to ``rasterjit.render`` (the import system sets
    a submodule as an attribute of its package once it has run)."""

    def __setattr__(self, name: str, value: Any) -> None:
        if isinstance(value, types.ModuleType) and _NAMES.get(name) == name:
            value = getattr(value, name)
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package


def __getattr__(name: str) -> Any:
    module = _NAMES.get(name)
    if module is None:
        raise AttributeError(f"module 'rasterjit' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value   # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted({*_NAMES, "__version__", "cli", "frame", "render", "scene"})
