"""Numba kernels: small pure functions over arrays and scalars, no Python objects, no I/O.

The host layer (rasterjit.pipeline, rasterjit.geometry, rasterjit.render) validates and
clips every argument before a kernel runs; the kernels have no bounds checks in production
builds (see _config for the checked build)."""
from .lines import draw_lines, draw_lines_wu
from .post import finish, ids_of, resolve, to_levels
from .raster import (BILINEAR, EXACT, FLAT, IDS, NO_SHADOWS, PERSPECTIVE, SHADOW_POLYGONS,
                     SHADOW_RAYS, rasterize)

__all__ = ["draw_lines", "draw_lines_wu", "finish", "ids_of", "rasterize", "resolve",
           "to_levels"]
