"""Numba kernels: small pure functions over arrays and scalars, no Python objects, no I/O.

The host layer (rasterjit.pipeline, rasterjit.geometry, rasterjit.render) validates and
clips every argument before a kernel runs; the kernels have no bounds checks in production
builds (see _config for the checked build)."""
from .lines import draw_lines, draw_lines_wu
from .post import finish, intensity_range, resolve, to_levels
from .raster import (fill_flat, fill_shadow, raster_exact, raster_flat, raster_gouraud, raster_ids,
                     shadow_rays)

__all__ = ["draw_lines", "draw_lines_wu", "fill_flat", "finish", "fill_shadow", "intensity_range",
           "raster_exact", "raster_flat", "raster_gouraud", "raster_ids", "resolve",
           "shadow_rays", "to_levels"]
