"""Compilation flags shared by the kernels.

Numba does not bounds-check inside prange loops, so under ``NUMBA_BOUNDSCHECK=1`` (the
tests' checked run) the kernels compile serially and uncached: every index is checked and
no checked build ever lands in the cache that production runs load."""
from numba.core import config

BOUNDSCHECK = bool(config.BOUNDSCHECK)
PARALLEL = not BOUNDSCHECK
CACHE = not BOUNDSCHECK
