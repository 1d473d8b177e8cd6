"""Numba kernels: small pure functions over arrays and scalars, no Python objects, no I/O.

The host layer (rasterjit.pipeline, rasterjit.render) validates and clips every argument
before a kernel runs; the kernels have no bounds checks in production builds."""
from .lines import draw_lines
from .post import intensity_range, to_levels
from .raster import fill_flat, fill_shadow, raster_exact, raster_gouraud, raster_ids

__all__ = ["draw_lines", "fill_flat", "fill_shadow", "intensity_range", "raster_exact",
           "raster_gouraud", "raster_ids", "to_levels"]
