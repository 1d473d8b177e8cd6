"""rasterjit: a Numba software renderer for tiny 3D scenes on microcontroller LCDs.

``render(scene)`` turns a :class:`Scene` (cubes over a ground plane, a point
light, world axes) into a :class:`Frame`, with the mathematics of the course's
lecture notes (see CONVENTIONS in the README).
"""
from .frame import Frame
from .render import render
from .scene import (Axes, Camera, Cube, Ground, Light, Rays, Scene, SceneError, Screen,
                    demo_scene, load_scene, scene_from_dict)

__all__ = ["Axes", "Camera", "Cube", "Frame", "Ground", "Light", "Rays", "Scene", "SceneError",
           "Screen", "demo_scene", "load_scene", "render", "scene_from_dict"]
__version__ = "0.1.0"
