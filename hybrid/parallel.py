"""Kernels whose parallel version is compiled only when more than one thread runs.

``@threaded`` makes two cached numba dispatchers of one function: the parallel one
(``parallel=True``) and a serial twin, in which ``prange`` is a plain ``range``. A call from
Python runs the twin when numba runs on one thread (every run below
``hybrid.run.SERIAL_BELOW`` points, ``--threads 1``), so such runs never compile the parallel
variant, which costs 2-4x the serial one's compile time (parfor lowering). The twin uses the
parallel version's numpy error model (a division by zero gives inf or nan, not an exception).
For loops whose iterations write disjoint outputs or take exact reductions (min, max), the two
give the same numbers. Only for kernels called from Python (a numba caller needs a dispatcher).
"""
from __future__ import annotations

import functools
from types import FunctionType

from numba import get_num_threads, njit


def _thread_count_reader():
    """A function returning ``numba.get_num_threads()``: after the threading layer is up, its
    C getter alone (``get_num_threads`` takes two locks on every call, about a tenth of a 1D
    step on 800 cells); ``get_num_threads`` itself where this numba has no such getter."""
    get_num_threads()  # starts the threading layer (once)
    from numba.np.ufunc import parallel as numba_parallel

    fast = getattr(numba_parallel, "_get_num_threads", None)
    if fast is None or fast() != get_num_threads():
        return get_num_threads
    return fast


class Threaded:
    """The callable ``@threaded`` makes; ``parallel`` and ``serial`` are the dispatchers."""

    def __init__(self, f, **options):
        self.parallel = njit(parallel=True, **options)(f)
        twin = FunctionType(f.__code__, f.__globals__, f.__name__, f.__defaults__, f.__closure__)
        twin.__qualname__ = f.__qualname__ + "__serial"  # its own on-disk cache entry
        twin.__module__, twin.__doc__ = f.__module__, f.__doc__
        self.serial = njit(error_model="numpy", **options)(twin)  # the parallel one's model
        functools.update_wrapper(self, f)

    _threads = None  # the thread count's reader, set at the first call (_thread_count_reader)

    def __call__(self, *args):
        threads = Threaded._threads
        if threads is None:
            threads = Threaded._threads = _thread_count_reader()
        return (self.serial if threads() == 1 else self.parallel)(*args)


def threaded(f=None, **options):
    """Decorator: ``@threaded(cache=True)`` in place of ``@njit(cache=True, parallel=True)``."""
    if f is None:
        return lambda g: Threaded(g, **options)
    return Threaded(f, **options)
