"""Compilation flags shared by the kernels.

Numba does not bounds-check inside prange loops, so under ``NUMBA_BOUNDSCHECK=1`` (the
tests' checked run) the kernels compile serially and uncached: every index is checked and
no checked build ever lands in the cache that production runs load."""
from numba.core import config

BOUNDSCHECK = bool(config.BOUNDSCHECK)
PARALLEL = not BOUNDSCHECK
CACHE = not BOUNDSCHECK

#: Rows are dealt to the parallel loop in this many interleaved stripes (stripe t has rows
#: t, t + STRIPES, ...), so threads share the sky and the ground alike whatever the
#: picture (a static split into top and bottom halves leaves one thread idle).
STRIPES = 64
#: Floating-point division follows IEEE 754 (Numba's error_model="numpy"): the host layer
#: hands the kernels no zero divisor, and Python's model tests every divisor for zero, a
#: branch that keeps the pixel loops from being vectorised.
ERRORS = "numpy"
