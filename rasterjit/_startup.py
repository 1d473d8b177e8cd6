"""Start-up of a rendering command: Numba's registries loaded without importing scipy.linalg,
Numba's compile-time messages left uncoloured, and Python's cycle collector paused while the
command imports its modules.

The first kernel a process loads from Numba's cache makes Numba load its lowering
registries (``numba.core.cpu.CPUContext.load_additional_registries``, called by
``target_context.refresh()`` in ``numba.core.caching``).  One of them, ``numba.np.arraymath``,
runs ``_HAVE_BLAS = _check_blas()`` at import, which imports ``scipy.linalg.cython_blas``
when SciPy is installed, and with it all of ``scipy.linalg``: SciPy's array-API layer clones
NumPy's namespace, which imports NumPy's lazy submodules (``numpy.f2py``, and through it
``charset_normalizer``, ``numpy.testing``, ``unittest``, ...).  That is ~0.26 s of a ~1 s
``rasterjit render`` here, for an answer rasterjit never uses: ``_HAVE_BLAS`` only chooses
how Numba compiles ``np.correlate`` / ``np.convolve`` (a BLAS dot or a loop), and no
rasterjit kernel calls them (nor any BLAS or LAPACK function).

So a command that renders and exits loads the registries once, up front, while
``scipy.linalg`` cannot be imported, then makes it importable again.  This is for the
command line's own processes only: a program that imports rasterjit as a library keeps
Numba's behaviour as it is (its own Numba code may use ``np.correlate``)."""
from __future__ import annotations

import gc
import os
import sys

#: The module whose import the BLAS probe makes (its package is what costs the time).
_PROBED = "scipy.linalg"


def load_numba_registries_without_scipy_linalg() -> bool:
    """Load Numba's CPU registries with ``scipy.linalg`` hidden from the import system, so
    Numba's BLAS probe finds no SciPy; True if it did so, False when there was nothing to
    gain (the registries, or scipy.linalg, were loaded already).  ``scipy.linalg`` is
    importable again afterwards, for Numba too (its linear-algebra functions import it
    when they are compiled)."""
    if "numba.np.arraymath" in sys.modules or _PROBED in sys.modules:
        return False
    from numba.core.registry import cpu_target

    sys.modules[_PROBED] = None   # an import of scipy.linalg or below raises ImportError
    try:
        cpu_target.target_context.refresh()
    finally:
        if sys.modules.get(_PROBED, 0) is None:
            del sys.modules[_PROBED]
    return True


def plain_numba_messages() -> bool:
    """Have Numba write its messages without terminal colours, for a command's process, before
    Numba is imported; True if it was set here.  Where colorama is installed, Numba colours
    the message of every candidate implementation it rejects while typing a kernel, and a
    first frame compiled from an empty cache types thousands of them (~0.3 s of the
    compile).  A variable the user set stays as it is."""
    if "numba" in sys.modules or "NUMBA_DISABLE_ERROR_MESSAGE_HIGHLIGHTING" in os.environ:
        return False
    os.environ["NUMBA_DISABLE_ERROR_MESSAGE_HIGHLIGHTING"] = "1"
    return True


_paused = False


def pause_collection() -> bool:
    """Pause Python's cycle collector while a command imports Numba and rasterjit; True if
    it was paused here (it was running).  Importing Numba creates a few hundred thousand
    objects that live as long as the process, and the collector, run every 700 new
    objects, keeps walking them: ~0.2 s of a ~0.8 s ``rasterjit render`` here, to find no
    garbage (imports make none).  :func:`resume_collection` starts it again."""
    global _paused
    if _paused or not gc.isenabled():
        return False
    gc.disable()
    _paused = True
    return True


def resume_collection() -> None:
    """Start the collector :func:`pause_collection` paused, with every object alive now
    (the modules, Numba's registries) frozen out of its walks (``gc.freeze``): they stay
    alive to the end, so later collections walk only the objects made after them.  Does
    nothing if it was not paused."""
    global _paused
    if _paused:
        _paused = False
        gc.freeze()
        gc.enable()
