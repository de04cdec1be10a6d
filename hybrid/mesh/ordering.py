"""Cell numbering along a space-filling curve (Morton / Z-order), for memory locality.

A mesh file numbers its cells in whatever order the generator left them (gmsh: by entity
and front), so the two cells of a face can lie far apart in memory and every face kernel
reads its neighbours' rows from all over the arrays. Numbering the cells by the Morton
code of their vertex mean (the bits of the quantised coordinates interleaved, x lowest)
keeps cells that are close in space close in memory; the interior faces are then sorted
by their (lower, higher) cell numbers, so the face loops walk the cell arrays nearly in
order. 1D meshes keep their left-to-right numbering, which is already this order.
"""
from __future__ import annotations

import numpy as np

#: bits per axis of the quantised coordinates (2D: 2 x 31 = 62 bits, 3D: 3 x 21 = 63)
_BITS = {2: 31, 3: 21}


def _spread(v: np.ndarray, dim: int) -> np.ndarray:
    """Insert dim - 1 zero bits between the bits of v (uint64): the Morton bit spread."""
    v = v.astype(np.uint64)
    if dim == 2:
        masks = ((16, 0x0000FFFF0000FFFF), (8, 0x00FF00FF00FF00FF), (4, 0x0F0F0F0F0F0F0F0F),
                 (2, 0x3333333333333333), (1, 0x5555555555555555))
        v &= np.uint64(0x7FFFFFFF)
    else:
        masks = ((32, 0x1F00000000FFFF), (16, 0x1F0000FF0000FF), (8, 0x100F00F00F00F00F),
                 (4, 0x10C30C30C30C30C3), (2, 0x1249249249249249))
        v &= np.uint64(0x1FFFFF)
    for shift, mask in masks:
        v = (v | (v << np.uint64(shift))) & np.uint64(mask)
    return v


def morton_order(x: np.ndarray) -> np.ndarray:
    """Permutation that sorts the points x (n, dim), dim 2 or 3, by their Morton code
    (ties by index: a stable sort, so the order is the same on every run)."""
    n, dim = x.shape
    lo, hi = x.min(axis=0), x.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    top = float((1 << _BITS[dim]) - 1)
    q = np.floor((x - lo) / span * top).astype(np.int64).clip(0, int(top))
    code = np.zeros(n, dtype=np.uint64)
    for axis in range(dim):
        code |= _spread(q[:, axis], dim) << np.uint64(axis)
    return np.argsort(code, kind="stable")
