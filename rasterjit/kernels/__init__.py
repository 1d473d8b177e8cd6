"""Numba kernels: small pure functions over arrays and scalars, no Python objects, no I/O.

The host layer (rasterjit.geometry, rasterjit.render) validates every argument before a
kernel runs; the kernels have no bounds checks in production builds (see _config for the
checked build).  The set-up (setup_faces, setup_outlines, setup_segments, shadow_hulls) turns a
scene's world geometry into the frame plan's records; the raster, post-processing and line
kernels draw them."""
from ..constants import (BILINEAR, EXACT, FLAT, IDS, NO_SHADOWS, PERSPECTIVE, SHADOW_POLYGONS,
                         SHADOW_RAYS)
from .lines import draw_lines, draw_lines_wu
from .post import finish, ids_of, resolve, to_levels
from .raster import Runs, rasterize
from .setup import setup_faces, setup_outlines, setup_segments, shadow_hulls

#: The drawing kernels (each has a serial twin, see _config.parallel_kernel).
__all__ = ["draw_lines", "draw_lines_wu", "finish", "ids_of", "rasterize", "resolve",
           "to_levels"]
