"""Branch-free loads of one row of a small-width array, for the inlined helpers of pair loops.

An ``inline="always"`` helper that reads an array argument inside a branch (``if dim > 1:
... x[i, 1]``) leaves numba an atomic reference count increment and decrement of that array
per call: its reference count pruning cannot pair them across the branch. In a pair loop that
cost 25 ns per pair, 10x the arithmetic of ``pair_offset``. The helpers here read every
element in one block, the axes beyond the array's width reading its last axis (so that
every read is in bounds); the caller discards those values and branches on scalars only.
"""
from __future__ import annotations

from numba import njit


@njit(cache=True, inline="always")
def row3(a, i):
    """(a[i, 0], a[i, 1], a[i, 2]) of an (n, d) array, d <= 3; axes >= d repeat a[i, d - 1]."""
    last = a.shape[1] - 1
    return a[i, 0], a[i, min(last, 1)], a[i, min(last, 2)]


@njit(cache=True, inline="always")
def block3(A, i):
    """The 9 entries A[i, a, b] (row-major) of an (n, d, d) array, d <= 3; indices >= d
    repeat index d - 1."""
    last = A.shape[1] - 1
    k1 = min(last, 1)
    k2 = min(last, 2)
    return (A[i, 0, 0], A[i, 0, k1], A[i, 0, k2],
            A[i, k1, 0], A[i, k1, k1], A[i, k1, k2],
            A[i, k2, 0], A[i, k2, k1], A[i, k2, k2])

