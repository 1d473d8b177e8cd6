"""Compilation flags shared by the kernels, and the decorator of the parallel kernels.

Numba does not bounds-check inside prange loops, so under ``NUMBA_BOUNDSCHECK=1`` (the
tests' checked run) the kernels compile serially and uncached: every index is checked and
no checked build ever lands in the cache that production runs load."""
import types

from numba import njit
from numba import types as nbtypes
from numba.core import cgutils, config
from numba.core.registry import CPUDispatcher
from numba.extending import intrinsic

BOUNDSCHECK = bool(config.BOUNDSCHECK)
PARALLEL = not BOUNDSCHECK
CACHE = not BOUNDSCHECK

#: How every parallel kernel shares rows between threads: the rows are dealt into `workers`
#: interleaved row sets, worker t (one a thread, its prange index) having rows t, t + workers,
#: t + 2 workers, ..., so threads share the sky and the ground alike whatever the picture (a
#: split into top and bottom halves leaves one thread idle).  Each pixel belongs to one
#: worker, and a worker handles its pixels in the serial order, so the picture is the same
#: for any count.  render() passes the frame's thread count; a caller that gives none gets
#: WORKERS row sets, which any number of threads share.
WORKERS = 64
#: Floating-point division follows IEEE 754 (Numba's error_model="numpy"): the host layer
#: hands the kernels no zero divisor, and Python's model tests every divisor for zero, a
#: branch that keeps the pixel loops from being vectorised.
ERRORS = "numpy"


class HelperDispatcher(CPUDispatcher):
    """The dispatcher of a :func:`helper`: it has no Python wrapper to call, so a call from
    Python is refused (it would jump into a wrapper that was never built)."""

    def __call__(self, *args, **kwargs):
        raise TypeError(f"{self.py_func.__module__}.{self.py_func.__qualname__} is a helper of "
                        f"the compiled kernels, built to be called from compiled code only")


def helper(**flags):
    """``njit(cache=CACHE, error_model=ERRORS, **flags)`` for a function that only compiled
    functions call (the kernels' per-row and per-primitive helpers).  Numba builds every
    compiled function with wrappers through which Python and C may call it, unboxing each
    argument; a helper's are never called, yet they were compiled, optimised and turned to
    machine code, the more so for helpers taking records of arrays: ~1.3 s of what a
    first frame compiled (~15 s).  Built without them, a helper is called from compiled code as
    before, and a call from Python raises TypeError (:class:`HelperDispatcher`).  Tests
    call a helper's own code through a build with wrappers (tests.helpers.python_callable)."""
    def wrap(fn):
        disp = njit(cache=CACHE, error_model=ERRORS, no_cpython_wrapper=True,
                    no_cfunc_wrapper=True, **flags)(fn)
        if isinstance(disp, CPUDispatcher):   # not under NUMBA_DISABLE_JIT
            disp.__class__ = HelperDispatcher
        return disp
    return wrap


def parallel_kernel(**flags):
    """``njit(parallel=PARALLEL, cache=CACHE, **flags)`` for a kernel with a prange loop, with
    its serial twin at ``.serial``: the same code compiled without parallel=True (prange runs
    as range), for frames rendered on one thread.  The twin needs no thread pool and
    compiles in about two thirds of the time (Numba builds no gufunc for the loop), so a
    first LCD-sized frame with an empty cache is ready seconds sooner.  The twin is a copy
    of the function under the name ``<name>_serial``: Numba's cache files are named after
    the function, and the two builds of one function would share (and overwrite) them."""
    def wrap(fn):
        kernel = njit(parallel=PARALLEL, cache=CACHE, **flags)(fn)
        twin = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__ + "_serial",
                                  fn.__defaults__, fn.__closure__)
        twin.__qualname__ = fn.__qualname__ + "_serial"
        twin.__module__, twin.__doc__ = fn.__module__, fn.__doc__
        kernel.serial = njit(cache=CACHE, **flags)(twin)
        return kernel
    return wrap


@njit(cache=CACHE, inline="always")
def first_row(r0: int, t: int, workers: int) -> int:
    """The first row at or after r0 >= 0 of worker t of `workers` (see WORKERS)."""
    return r0 + (t - r0) % workers


def _borrowed(context, builder, typ, value):
    """`value` of Numba type `typ` with every array in it (itself, or a tuple's items) made a
    view holding no reference (null meminfo and parent)."""
    if isinstance(typ, nbtypes.Array):
        view = context.make_array(typ)(context, builder, value=value)
        view.meminfo = cgutils.get_null_value(view.meminfo.type)
        view.parent = cgutils.get_null_value(view.parent.type)
        return view._getvalue()
    if isinstance(typ, nbtypes.BaseTuple):
        for i, item in enumerate(typ):
            value = builder.insert_value(
                value, _borrowed(context, builder, item, builder.extract_value(value, i)), i)
    return value


@intrinsic
def borrow(typingctx, value):
    """`value` (an array, None, or a tuple or named tuple of them) with every array a view that
    holds no reference to its memory (a null meminfo), so passing it to a helper costs no
    reference count.  Numba counts references with an atomic add and subtract for every
    array a compiled call takes; for a kernel's per-row helpers that was as much time as the
    pixels.  Only for arrays that outlive the view: a function's own arguments (its caller
    holds them for the call), or, inside a loop, an array made before the loop (the loop
    keeps it alive) for views used only in that loop's body."""
    def codegen(context, builder, sig, args):
        return _borrowed(context, builder, value, args[0])
    return value(value), codegen


def _int_of(ft):
    return nbtypes.int64 if ft.bitwidth == 64 else nbtypes.int32


def _flip_below_sign(context, builder, b, it):
    """b (of integer type it) with the bits below the sign flipped if b is negative: the
    map between a float's bits and its ordered bits, both ways (it is its own inverse)."""
    width = it.bitwidth
    low = context.get_constant(it, (1 << (width - 1)) - 1)
    sign = builder.ashr(b, context.get_constant(it, width - 1))   # all ones if negative
    return builder.xor(b, builder.and_(sign, low))


@intrinsic
def ordered_bits(typingctx, x):
    """An integer that orders as the float `x` does (float64 -> int64, float32 -> int32):
    its IEEE 754 bits, with the bits below the sign flipped for negative numbers, so -0.0
    orders just below +0.0 and NaN is not expected.  Integer min and max of these
    vectorise without fast-math flags, where floating-point ones do not (LLVM keeps a
    float min/max reduction scalar unless told there are no NaNs and no signed zeros).
    :func:`float_of_ordered` is its inverse."""
    if not isinstance(x, nbtypes.Float):
        return None
    it = _int_of(x)

    def codegen(context, builder, sig, args):
        b = builder.bitcast(args[0], context.get_value_type(it))
        return _flip_below_sign(context, builder, b, it)
    return it(x), codegen


@intrinsic
def float_of_ordered(typingctx, k, like):
    """The float (of the type of `like`) whose :func:`ordered_bits` are `k`."""
    if not isinstance(like, nbtypes.Float) or not isinstance(k, nbtypes.Integer):
        return None
    it = _int_of(like)

    def codegen(context, builder, sig, args):
        b = _flip_below_sign(context, builder, context.cast(builder, args[0], k, it), it)
        return builder.bitcast(b, context.get_value_type(like))
    return like(k, like), codegen
