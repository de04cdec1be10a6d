"""Neighbour search by a cell linked list (seed §2.4).

Particles are binned in cells of side >= the largest search radius R_max, so every
neighbour of a particle lies in its own cell or an adjacent one (3^d stencil). Each
particle i has a search radius R_i (= support * h_i). Two criteria:

* ``gather``:    j is a neighbour of i  iff  |x_i - x_j| < R_i         (not symmetric)
* ``symmetric``: j is a neighbour of i  iff  |x_i - x_j| < max(R_i, R_j)

The result is a CSR list (``offsets`` (N+1,), ``index`` (nnz,)): the neighbours of i are
``index[offsets[i]:offsets[i+1]]``, in the order of the cell scan, or with ``ordered`` in
ascending order; i itself is never listed. The ascending order does not depend on the cell
grid, on reused candidates or on which other particles are in the set: every sum over a
particle's neighbours is then taken in the order of their indices (an MPI rank holding a
subset of the particles in global-id order sums as one process does). The unique pairs i < j of the
symmetric list, with the displacement x_i - x_j (minimum image) and the distance, come from
``Neighbours.unique_pairs``; in gather mode their union over both directions is the same
set, so pairs are always taken from a symmetric list.

Periodic axes (``Box``) use the minimum image d - L floor(d/L + 1/2), which needs
R_max < L/2 on those axes; ``pair_offset`` is the same displacement of one pair as scalars
(d_0, d_1, d_2, r^2), inlined into the pair loops of the particle schemes. Counting is done
in two passes (count, prefix sum, fill), both parallel over particles and race-free; no
Python lists. ``VerletList`` reuses a list built with a skin between steps;
``ReusedPairList`` (SPH-ALE's lists of moving particles with a constant h) reuses its
candidates under a local, Galilean-invariant test and sums the gather volumes in its filter.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from hybrid.errors import CaseError
from hybrid.parallel import threaded
from hybrid.particles.kernels import _fvalue, _kscale
from hybrid.rowloads import row3

GATHER = 0
SYMMETRIC = 1
MODES = {"gather": GATHER, "symmetric": SYMMETRIC}


@dataclass(frozen=True)
class Box:
    """Per-axis periodicity. ``lo``, ``length`` (dim,); ``periodic`` (dim,) bool.

    Non-periodic axes need no bounds (their ``lo``/``length`` are ignored by the search).
    """

    lo: np.ndarray
    length: np.ndarray
    periodic: np.ndarray

    @classmethod
    def make(cls, lo, length, periodic=True):
        lo = np.atleast_1d(np.asarray(lo, dtype=np.float64))
        length = np.atleast_1d(np.asarray(length, dtype=np.float64))
        periodic = np.broadcast_to(np.asarray(periodic, dtype=bool), lo.shape).copy()
        if lo.shape != length.shape:
            raise CaseError(f"box lo {lo.shape} and length {length.shape} differ in shape")
        if np.any(length[periodic] <= 0.0):
            raise CaseError("periodic box lengths must be > 0")
        return cls(lo, length, periodic)

    @property
    def dim(self):
        return self.lo.shape[0]

    @property
    def period(self):
        """(dim,) float64: L on periodic axes, 0 elsewhere (the numba kernels' convention)."""
        return np.where(self.periodic, self.length, 0.0)

    def wrap(self, x):
        """Positions mapped into [lo, lo + L) on periodic axes; coordinates already inside
        are returned bitwise unchanged (a new array)."""
        x = np.array(x, dtype=np.float64)
        for a in np.flatnonzero(self.periodic):
            lo, L = self.lo[a], self.length[a]
            out = (x[:, a] < lo) | (x[:, a] >= lo + L)
            x[out, a] = lo + np.mod(x[out, a] - lo, L)
        return x


@dataclass
class Neighbours:
    """CSR neighbour lists. offsets (N+1,) int64; index (nnz,) int64; mode; period (dim,)."""

    offsets: np.ndarray
    index: np.ndarray
    mode: str
    period: np.ndarray
    box: Box | None = None

    def __len__(self):
        return self.offsets.shape[0] - 1

    def arrays(self, prefix: str) -> dict:
        """The CSR arrays under ``prefix`` (for checkpoints; ``from_arrays`` inverts)."""
        return {prefix + "offsets": self.offsets, prefix + "index": self.index,
                prefix + "mode": np.int64(MODES[self.mode])}

    @classmethod
    def from_arrays(cls, arrays: dict, prefix: str, box: Box | None, dim: int):
        mode = {v: k for k, v in MODES.items()}[int(arrays[prefix + "mode"])]
        period = box.period if box is not None else np.zeros(dim)
        return cls(np.ascontiguousarray(arrays[prefix + "offsets"], dtype=np.int64),
                   np.ascontiguousarray(arrays[prefix + "index"], dtype=np.int64), mode,
                   period, box)

    def counts(self):
        """(N,) number of neighbours of each particle (itself excluded)."""
        return np.diff(self.offsets)

    def unique_pairs(self, x):
        """(i, j, dx, r): pairs i < j (npairs,), dx = x_i - x_j minimum image (npairs, dim), r = |dx|."""
        if self.mode != "symmetric":
            raise CaseError("unique pairs need a symmetric neighbour list (mode='symmetric')")
        x = _as_coords(x)
        cnt = np.empty(len(self), dtype=np.int64)
        _count_upper(self.offsets, self.index, cnt)
        poff = np.zeros(len(self) + 1, dtype=np.int64)
        np.cumsum(cnt, out=poff[1:])
        n = int(poff[-1])
        pi = np.empty(n, dtype=np.int64)
        pj = np.empty(n, dtype=np.int64)
        dx = np.empty((n, x.shape[1]))
        r = np.empty(n)
        _fill_upper(x, self.offsets, self.index, self.period, poff, pi, pj, dx, r)
        return pi, pj, dx, r


# ---------------------------------------------------------------------------------------
# numba kernels


@njit(cache=True)
def min_image(d, L):
    """d - L floor(d/L + 1/2) if L > 0 (periodic axis), else d."""
    if L > 0.0:
        return d - L * np.floor(d / L + 0.5)
    return d


@njit(cache=True, inline="always")
def _mi(d, L):
    """``min_image(d, L)`` bitwise, for any d, without its division where |d| < 0.49 L or
    0.51 L < |d| < 1.49 L: there floor(d/L + 1/2) is 0 or +-1 whatever the rounding of d/L,
    and d - L floor(...) is d, d - L or d + L exactly. Elsewhere (|d| within 1% of L/2, or
    an unwrapped image beyond 1.49 L) it calls ``min_image``, which numba does not inline:
    the pair loops stay as fast as with the comparisons alone."""
    if L > 0.0:
        a = abs(d)
        if a < 0.49 * L:
            return d
        if 0.51 * L < a < 1.49 * L:
            return d - L if d > 0.0 else d + L
        return min_image(d, L)
    return d


@njit(cache=True, inline="always")
def pair_offset(x, i, j, period):
    """(d_0, d_1, d_2, r^2), d = x_i - x_j (minimum image, as ``min_image``), padded with
    zeros to 3 components; scalars, so that the pair loops keep them in registers. Every
    array element is read before the first branch (``hybrid.rowloads``)."""
    dim = x.shape[1]
    xi0, xi1, xi2 = row3(x, i)
    xj0, xj1, xj2 = row3(x, j)
    L0, L1, L2 = period[0], period[min(dim - 1, 1)], period[min(dim - 1, 2)]
    d0 = _mi(xi0 - xj0, L0)
    d1 = 0.0
    d2 = 0.0
    r2 = d0 * d0
    if dim > 1:
        d1 = _mi(xi1 - xj1, L1)
        r2 += d1 * d1
    if dim > 2:
        d2 = _mi(xi2 - xj2, L2)
        r2 += d2 * d2
    return d0, d1, d2, r2


#: rows of a CSR list per block of a kernel that keeps one small work buffer per block
#: (``longest_row`` long) instead of one array of the whole list per call (fresh pages)
ROW_BLOCKS = 256


@njit(cache=True)
def longest_row(offsets):
    """max_i (offsets[i+1] - offsets[i]) of a CSR list (0 when it has no rows): the size of a
    per-row work buffer."""
    k = 0
    for i in range(offsets.shape[0] - 1):
        k = max(k, offsets[i + 1] - offsets[i])
    return k


@threaded(cache=True)
def _cell_coords(x, lo, cs, nc, per, cc, cid):
    """Integer cell coordinates cc (N, 3) and flat cell id of every particle (x inside the box)."""
    n, dim = x.shape
    for i in prange(n):
        for a in range(3):
            c = 0
            if a < dim and nc[a] > 1:
                # clamp, also on periodic axes: positions are wrapped into [lo, lo + L)
                # already, and x = lo + L - ulp must stay in the last cell (the image
                # shifts of the stencil assume each particle lies in its cell)
                c = int(np.floor((x[i, a] - lo[a]) / cs[a]))
                if c < 0:
                    c = 0
                elif c >= nc[a]:
                    c = nc[a] - 1
            cc[i, a] = c
        cid[i] = cc[i, 0] + nc[0] * (cc[i, 1] + nc[1] * cc[i, 2])


@njit(cache=True)
def _counting_sort(cid, ncell, order, start):
    """order: particles sorted by cell (stable); start (ncell+1,): cell c holds order[start[c]:start[c+1]]."""
    for c in range(ncell + 1):
        start[c] = 0
    for i in range(cid.shape[0]):
        start[cid[i] + 1] += 1
    for c in range(ncell):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    for i in range(cid.shape[0]):
        c = cid[i]
        order[fill[c]] = i
        fill[c] += 1


@threaded(cache=True)
def _permute(x, R, cc, order, xs, Rs, ccs):
    """xs[k] = x[order[k]], Rs[k] = R[order[k]], ccs[k] = cc[order[k]]."""
    n, dim = x.shape
    for k in prange(n):
        i = order[k]
        for a in range(dim):
            xs[k, a] = x[i, a]
        for a in range(3):
            ccs[k, a] = cc[i, a]
        Rs[k] = R[i]


@njit(cache=True)
def _axis_cells(c, n, per):
    """(first offset, number of distinct cells) of the stencil along one axis."""
    if n == 1:
        return 0, 1
    if per and n == 2:
        return 0, 2
    return -1, 3


@njit(cache=True, inline="always")
def _scan_cell(xs, Rs, order, k, m0, m1, s0, s1, s2, period, general, mode, fill, pos, cnt, index):
    """Test particles m0 <= m < m1 (cell order, k excluded by the caller) against particle k.

    Returns the updated count. Displacement per axis: (x_k - x_m) - s_a with the stencil's
    image shift s_a, bitwise equal to ``min_image`` for every pair within the search
    radius; ``general`` (1 or 2 periodic cells on an axis) uses ``min_image`` itself.
    One loop per dimension, no branch on m besides the test (the counting pass vectorizes).
    """
    dim = xs.shape[1]
    Ri = Rs[k]
    sym = mode == SYMMETRIC
    if general:
        for m in range(m0, m1):
            r2 = 0.0
            for a in range(dim):
                d = min_image(xs[k, a] - xs[m, a], period[a])
                r2 += d * d
            R = max(Ri, Rs[m]) if sym else Ri
            if r2 < R * R:
                if fill:
                    index[pos + cnt] = order[m]
                cnt += 1
    elif dim == 1:
        y0 = xs[k, 0]
        for m in range(m0, m1):
            d = (y0 - xs[m, 0]) - s0
            r2 = d * d
            R = max(Ri, Rs[m]) if sym else Ri
            if r2 < R * R:
                if fill:
                    index[pos + cnt] = order[m]
                cnt += 1
    elif dim == 2 and not fill:
        y0 = xs[k, 0]
        y1 = xs[k, 1]
        for m in range(m0, m1):
            d = (y0 - xs[m, 0]) - s0
            r2 = d * d
            d = (y1 - xs[m, 1]) - s1
            r2 += d * d
            R = max(Ri, Rs[m]) if sym else Ri
            if r2 < R * R:
                cnt += 1
    elif dim == 2:
        y0 = xs[k, 0]
        y1 = xs[k, 1]
        for m in range(m0, m1):
            d = (y0 - xs[m, 0]) - s0
            r2 = d * d
            d = (y1 - xs[m, 1]) - s1
            r2 += d * d
            R = max(Ri, Rs[m]) if sym else Ri
            if r2 < R * R:
                if fill:
                    index[pos + cnt] = order[m]
                cnt += 1
    else:
        y0 = xs[k, 0]
        y1 = xs[k, 1]
        y2 = xs[k, 2]
        for m in range(m0, m1):
            d = (y0 - xs[m, 0]) - s0
            r2 = d * d
            d = (y1 - xs[m, 1]) - s1
            r2 += d * d
            d = (y2 - xs[m, 2]) - s2
            r2 += d * d
            R = max(Ri, Rs[m]) if sym else Ri
            if r2 < R * R:
                if fill:
                    index[pos + cnt] = order[m]
                cnt += 1
    return cnt


@njit(cache=True, inline="always")
def _stencil_axis(c, n, per, L, o):
    """(cell, shift, general) along one axis for stencil offset o; cell -1 if outside an open axis.

    With >= 3 periodic cells a wrapped neighbour cell gets the image shift -L or +L, which is
    the minimum image of every pair closer than one cell side; with 1 or 2 periodic cells
    the shift is ambiguous and ``general`` asks for the full minimum image.
    """
    cc = c + o
    if not per:
        if cc < 0 or cc >= n:
            return -1, 0.0, False
        return cc, 0.0, False
    if n < 3:
        return cc % n, 0.0, True
    if cc < 0:
        return cc + n, -L, False
    if cc >= n:
        return cc - n, L, False
    return cc, 0.0, False


@threaded(cache=True)
def _scan_cells(xs, Rs, order, ccs, start, nc, per, period, mode, fill, offsets, counts, index):
    """Pass 1 (fill=False): counts[i] <- number of neighbours; pass 2 (fill=True): write index.

    xs, Rs, ccs are in cell order (xs[k] = x[order[k]]); rows are in original order.
    """
    n = xs.shape[0]
    for k in prange(n):
        i = order[k]
        pos = 0
        if fill:
            pos = offsets[i]
        cnt = 0
        o0, n0 = _axis_cells(ccs[k, 0], nc[0], per[0])
        o1, n1 = _axis_cells(ccs[k, 1], nc[1], per[1])
        o2, n2 = _axis_cells(ccs[k, 2], nc[2], per[2])
        for t2 in range(n2):
            c2, s2, g2 = _stencil_axis(ccs[k, 2], nc[2], per[2], period[2], o2 + t2)
            if c2 < 0:
                continue
            for t1 in range(n1):
                c1, s1, g1 = _stencil_axis(ccs[k, 1], nc[1], per[1], period[1], o1 + t1)
                if c1 < 0:
                    continue
                for t0 in range(n0):
                    c0, s0, g0 = _stencil_axis(ccs[k, 0], nc[0], per[0], period[0], o0 + t0)
                    if c0 < 0:
                        continue
                    c = c0 + nc[0] * (c1 + nc[1] * c2)
                    g = g0 or g1 or g2
                    m0 = start[c]
                    m1 = start[c + 1]
                    if m0 <= k < m1:  # own cell: skip k itself
                        cnt = _scan_cell(xs, Rs, order, k, m0, k, s0, s1, s2,
                                         period, g, mode, fill, pos, cnt, index)
                        m0 = k + 1
                    cnt = _scan_cell(xs, Rs, order, k, m0, m1, s0, s1, s2,
                                     period, g, mode, fill, pos, cnt, index)
        if not fill:
            counts[i] = cnt


@threaded(cache=True)
def _filter_candidates(x, R, coff, cidx, period, mode, fill, offsets, counts, index):
    """Keep the candidates j of i with |x_i - x_j| < R_i (gather) or max(R_i, R_j) (symmetric)."""
    n, dim = x.shape
    for i in prange(n):
        cnt = 0
        pos = 0
        if fill:
            pos = offsets[i]
        for e in range(coff[i], coff[i + 1]):
            j = cidx[e]
            r2 = pair_offset(x, i, j, period)[3]
            Rij = R[i]
            if mode == SYMMETRIC and R[j] > Rij:
                Rij = R[j]
            if r2 < Rij * Rij:
                if fill:
                    index[pos + cnt] = j
                cnt += 1
        if not fill:
            counts[i] = cnt


@threaded(cache=True)
def _sort_rows(offsets, index):
    """Every row index[offsets[i]:offsets[i+1]] in ascending order (insertion sort: rows
    hold tens of entries)."""
    for i in prange(offsets.shape[0] - 1):
        a = offsets[i]
        b = offsets[i + 1]
        for e in range(a + 1, b):
            v = index[e]
            k = e - 1
            while k >= a and index[k] > v:
                index[k + 1] = index[k]
                k -= 1
            index[k + 1] = v


@threaded(cache=True)
def _count_upper(offsets, index, cnt):
    for i in prange(offsets.shape[0] - 1):
        c = 0
        for e in range(offsets[i], offsets[i + 1]):
            if index[e] > i:
                c += 1
        cnt[i] = c


@threaded(cache=True)
def _fill_upper(x, offsets, index, period, poff, pi, pj, dx, r):
    dim = x.shape[1]
    for i in prange(offsets.shape[0] - 1):
        p = poff[i]
        for e in range(offsets[i], offsets[i + 1]):
            j = index[e]
            if j > i:
                d0, d1, d2, r2 = pair_offset(x, i, j, period)
                dx[p, 0] = d0
                if dim > 1:
                    dx[p, 1] = d1
                if dim > 2:
                    dx[p, 2] = d2
                pi[p] = i
                pj[p] = j
                r[p] = np.sqrt(r2)
                p += 1


@njit(cache=True)
def displacement_spread(x, x0, period):
    """A bound on max_{i,j} |d_i - d_j| of the displacements d = x - x0 (minimum image): the
    smaller of 2 max_k |d_k| and the diagonal of the displacements' bounding box, in one
    pass. A pair list built at x0 with radii R0 then holds every pair with r < R at x while
    this bound is below min (R0 - R), since r0 <= r + |d_i - d_j|; the box diagonal is
    Galilean invariant, so a uniform drift does not force rebuilds."""
    n, dim = x.shape
    if n == 0:
        return 0.0
    lo = np.full(dim, np.inf)
    hi = np.full(dim, -np.inf)
    r2max = 0.0
    for k in range(n):
        r2 = 0.0
        for a in range(dim):
            d = min_image(x[k, a] - x0[k, a], period[a])
            r2 += d * d
            lo[a] = min(lo[a], d)
            hi[a] = max(hi[a], d)
        r2max = max(r2max, r2)
    diag2 = 0.0
    for a in range(dim):
        diag2 += (hi[a] - lo[a]) ** 2
    return min(2.0 * np.sqrt(r2max), np.sqrt(diag2))


# ---------------------------------------------------------------------------------------
# Python orchestration


def _as_coords(x):
    x = np.ascontiguousarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] not in (1, 2, 3):
        raise CaseError(f"coordinates must have shape (N, dim) with dim in 1..3, got {x.shape}")
    return x


def _as_radius(radius, n):
    R = np.ascontiguousarray(np.broadcast_to(np.asarray(radius, dtype=np.float64), (n,)))
    if n and not np.all(R > 0.0):
        raise CaseError("search radius must be > 0 for every particle")
    return R


def _mode_id(mode):
    try:
        return MODES[mode]
    except KeyError:
        raise CaseError(
            f"neighbour mode {mode!r} is unknown; choose one of: {', '.join(MODES)}"
        ) from None


def _grid(x, Rmax, box, max_cells):
    """Cell grid (lo, cs, nc, per) padded to 3 axes, cell side >= Rmax on every axis."""
    n, dim = x.shape
    lo = np.zeros(3)
    ext = np.zeros(3)
    per = np.zeros(3, dtype=np.bool_)
    if box is not None:
        per[:dim] = box.periodic
        if np.any(Rmax >= 0.5 * box.length[box.periodic]):
            raise CaseError(
                f"search radius {Rmax:g} must be < half the periodic box length "
                f"{box.length[box.periodic].min():g} (minimum image)"
            )
    for a in range(dim):
        if per[a]:
            lo[a] = box.lo[a]
            ext[a] = box.length[a]
        elif n:
            lo[a] = x[:, a].min()
            ext[a] = x[:, a].max() - lo[a]
    R = Rmax * (1.0 + 1e-9)  # keep cs >= Rmax despite rounding
    while True:
        nc = np.ones(3, dtype=np.int64)
        for a in range(dim):
            nc[a] = max(1, int(ext[a] / R))
        if np.prod(nc) <= max_cells:
            break
        R *= 1.26
    cs = np.ones(3)
    for a in range(dim):
        cs[a] = ext[a] / nc[a] if ext[a] > 0.0 else 1.0
    return lo, cs, nc, per


def find_neighbours(x, radius, box: Box | None = None, mode="symmetric",
                    ordered=False) -> Neighbours:
    """Neighbour lists by cell linked list (seed §2.4).

    x (N, dim) positions; radius scalar or (N,) search radii R_i (support * h_i);
    box: periodic axes (None: open space); mode 'gather' (|x_i-x_j| < R_i) or
    'symmetric' (|x_i-x_j| < max(R_i, R_j)); ``ordered``: every row in ascending order.
    """
    x = _as_coords(x)
    n, dim = x.shape
    R = _as_radius(radius, n)
    mid = _mode_id(mode)
    if box is not None and box.dim != dim:
        raise CaseError(f"box has dimension {box.dim}, coordinates have {dim}")
    period = box.period if box is not None else np.zeros(dim)
    if box is not None and box.periodic.any():
        x = box.wrap(x)  # cells and image shifts assume positions inside the box
    Rmax = float(R.max()) if n else 1.0
    lo, cs, nc, per = _grid(x, Rmax, box, max_cells=max(64, 4 * n))
    ncell = int(np.prod(nc))
    cc = np.empty((n, 3), dtype=np.int64)
    cid = np.empty(n, dtype=np.int64)
    _cell_coords(x, lo, cs, nc, per, cc, cid)
    order = np.empty(n, dtype=np.int64)
    start = np.empty(ncell + 1, dtype=np.int64)
    _counting_sort(cid, ncell, order, start)
    xs = np.empty_like(x)
    Rs = np.empty_like(R)
    ccs = np.empty_like(cc)
    _permute(x, R, cc, order, xs, Rs, ccs)
    counts = np.empty(n, dtype=np.int64)
    offsets = np.zeros(n + 1, dtype=np.int64)
    index = np.empty(0, dtype=np.int64)
    _scan_cells(xs, Rs, order, ccs, start, nc, per, period, mid, False, offsets, counts, index)
    np.cumsum(counts, out=offsets[1:])
    index = np.empty(int(offsets[-1]), dtype=np.int64)
    _scan_cells(xs, Rs, order, ccs, start, nc, per, period, mid, True, offsets, counts, index)
    if ordered:
        _sort_rows(offsets, index)
    return Neighbours(offsets, index, mode, period, box)


def filter_neighbours(x, radius, candidates: Neighbours, mode=None) -> Neighbours:
    """Sub-list of ``candidates`` satisfying the criterion at positions x and radii ``radius``."""
    x = _as_coords(x)
    n = x.shape[0]
    R = _as_radius(radius, n)
    mode = candidates.mode if mode is None else mode
    mid = _mode_id(mode)
    if mode == "symmetric" and candidates.mode != "symmetric":
        raise CaseError("a symmetric list cannot be filtered from gather candidates")
    counts = np.empty(n, dtype=np.int64)
    offsets = np.zeros(n + 1, dtype=np.int64)
    index = np.empty(0, dtype=np.int64)
    co, ci, per = candidates.offsets, candidates.index, candidates.period
    _filter_candidates(x, R, co, ci, per, mid, False, offsets, counts, index)
    np.cumsum(counts, out=offsets[1:])
    index = np.empty(int(offsets[-1]), dtype=np.int64)
    _filter_candidates(x, R, co, ci, per, mid, True, offsets, counts, index)
    return Neighbours(offsets, index, mode, candidates.period, candidates.box)


def candidate_arrays(x0, R0, candidates) -> dict:
    """The build positions, radii and candidates of a reused list, for checkpoints ({} before
    the first build); ``candidates_from`` inverts."""
    return {} if candidates is None else {"x0": x0, "R0": R0, **candidates.arrays("cand_")}


def candidates_from(arrays: dict, box: Box | None):
    """(x0, R0, candidates) from ``candidate_arrays``, or (None, None, None)."""
    if not arrays:
        return None, None, None
    x0 = np.array(arrays["x0"], dtype=np.float64)
    return (x0, np.ascontiguousarray(arrays["R0"], dtype=np.float64),
            Neighbours.from_arrays(arrays, "cand_", box, x0.shape[1]))


class VerletList:
    """Neighbour lists reused between steps with a skin.

    A build searches with R0_i = (1 + skin) R_i at positions x0. A later call with positions
    x and radii R is served by filtering the stored candidates, which is exact while

        max_{i,j} |d_i - d_j| < min_k (R0_k - R_k),   d = x - x0

    (then r < max(R_i, R_j) implies r0 <= r + |d_i - d_j| < max(R0_i, R0_j)), the left side
    bounded by ``displacement_spread``; otherwise the list is rebuilt. A uniform drift
    moves no particle relative to another and keeps the list.
    """

    def __init__(self, skin=0.1, box: Box | None = None, mode="symmetric"):
        if not skin >= 0.0:
            raise CaseError(f"Verlet skin must be >= 0, got {skin!r}")
        _mode_id(mode)
        self.skin = float(skin)
        self.box = box
        self.mode = mode
        self.n_builds = 0
        self.rebuilt = False
        self._cand = None
        self._x0 = None
        self._R0 = None

    def needs_rebuild(self, x, R):
        if self._cand is None or self._x0.shape != x.shape:
            return True
        spread = displacement_spread(x, self._x0, self._cand.period)
        return not (spread < float(np.min(self._R0 - R)))

    def checkpoint_arrays(self) -> dict:
        """Build positions, radii and candidates: what decides the next rebuild and list."""
        return candidate_arrays(self._x0, self._R0, self._cand)

    def restore_arrays(self, arrays: dict) -> None:
        self._x0, self._R0, self._cand = candidates_from(arrays, self.box)

    def update(self, x, radius) -> Neighbours:
        """Neighbours at positions x (N, dim) with radii ``radius``; rebuilds when needed."""
        x = _as_coords(x)
        R = _as_radius(radius, x.shape[0])
        self.rebuilt = self.needs_rebuild(x, R)
        if self.rebuilt:
            self._R0 = (1.0 + self.skin) * R
            self._x0 = x.copy()
            self._cand = find_neighbours(x, self._R0, self.box, self.mode)
            self.n_builds += 1
        return filter_neighbours(x, R, self._cand, self.mode)


# ---------------------------------------------------------------------------------------
# neighbour lists of moving particles: Verlet candidates reused under a local criterion


@njit(cache=True)
def _cell_ids(x0, lo, cs, m, periodic, out):
    """out[k] = flat index of the cell (side cs[a], m[a] cells per axis, from lo) holding x0_k
    (periodic axes wrapped, others clipped)."""
    n, dim = x0.shape
    for k in range(n):
        c = 0
        stride = 1
        for a in range(dim):
            u = (x0[k, a] - lo[a]) / cs[a]
            if periodic[a]:
                u -= m[a] * np.floor(u / m[a])
            q = min(max(int(np.floor(u)), 0), m[a] - 1)
            c += q * stride
            stride *= m[a]
        out[k] = c


@njit(cache=True)
def _reuse_bounds(x, x0, cells, m, periodic):
    """(local, global) bounds of the relative displacements |d_i - d_j|, d = x - x0: for
    the pairs whose build positions x0 lie in adjacent (or the same) cells of the grid
    ``cells`` (flat ids, m cells per axis; periodic axes wrap), the largest diagonal of the
    union of two adjacent cells' displacement bounding boxes; for all pairs, the diagonal
    of the bounding box of all displacements."""
    n, dim = x.shape
    ncell = 1
    for a in range(dim):
        ncell *= m[a]
    bmin = np.full((ncell, dim), np.inf)
    bmax = np.full((ncell, dim), -np.inf)
    gmin = np.full(dim, np.inf)
    gmax = np.full(dim, -np.inf)
    for k in range(n):
        c = cells[k]
        for a in range(dim):
            d = x[k, a] - x0[k, a]
            bmin[c, a] = min(bmin[c, a], d)
            bmax[c, a] = max(bmax[c, a], d)
            gmin[a] = min(gmin[a], d)
            gmax[a] = max(gmax[a], d)
    g2 = 0.0
    for a in range(dim):
        if gmax[a] >= gmin[a]:
            g2 += (gmax[a] - gmin[a]) ** 2
    loc2 = 0.0
    q = np.zeros(3, dtype=np.int64)
    nbr = np.zeros(3, dtype=np.int64)
    for c in range(ncell):
        if not bmax[c, 0] >= bmin[c, 0]:
            continue  # empty cell
        r = c
        for a in range(dim):
            q[a] = r % m[a]
            r //= m[a]
        for o in range(3 ** dim):
            oo = o
            ok = True
            cn = 0
            stride = 1
            for a in range(dim):
                nbr[a] = q[a] + oo % 3 - 1
                oo //= 3
                if periodic[a]:
                    nbr[a] = nbr[a] % m[a]
                elif nbr[a] < 0 or nbr[a] >= m[a]:
                    ok = False
                cn += nbr[a] * stride
                stride *= m[a]
            if not ok or cn < c or not bmax[cn, 0] >= bmin[cn, 0]:
                continue
            u2 = 0.0
            for a in range(dim):
                u2 += (max(bmax[c, a], bmax[cn, a]) - min(bmin[c, a], bmin[cn, a])) ** 2
            loc2 = max(loc2, u2)
    return np.sqrt(loc2), np.sqrt(g2)


@threaded(cache=True)
def _filter_kernel_sum(x, R, h, coff, cidx, period, kid, keep, counts, ucounts, ksum):
    """Pass 1 of the filter: keep[e] = |x_i - x_j| < max(R_i, R_j) for the candidates e of
    i, counts[i] = the kept number (ucounts[i]: those with j > i), and ksum[i] =
    sum_j W(x_i - x_j, h_i) over i itself and its kept neighbours (the gather-volume sum,
    in the same pass)."""
    n, dim = x.shape
    for i in prange(n):
        cnt = 0
        ucnt = 0
        ihi = 1.0 / h[i]
        sw = _kscale(h[i], dim, kid, 0)
        s = sw * _fvalue(0.0, dim, kid)
        Ri = R[i]
        for e in range(coff[i], coff[i + 1]):
            j = cidx[e]
            d0, d1, d2, r2 = pair_offset(x, i, j, period)
            r = np.sqrt(r2)
            Rij = max(Ri, R[j])
            if r < Rij:
                keep[e] = True
                cnt += 1
                if j > i:
                    ucnt += 1
                s += sw * _fvalue(r * ihi, dim, kid)
            else:
                keep[e] = False
        counts[i] = cnt
        ucounts[i] = ucnt
        ksum[i] = s


@threaded(cache=True)
def _compact(coff, cidx, keep, offsets, index, uoffsets, uindex):
    """Pass 2 of the filter: the kept candidates of every row, in order, into (offsets,
    index), and those with j > i into (uoffsets, uindex) (the pairs, once each)."""
    for i in prange(coff.shape[0] - 1):
        pos = offsets[i]
        upos = uoffsets[i]
        for e in range(coff[i], coff[i + 1]):
            if keep[e]:
                j = cidx[e]
                index[pos] = j
                pos += 1
                if j > i:
                    uindex[upos] = j
                    upos += 1


class ReusedPairList:
    """Symmetric neighbour lists of moving particles with constant radii R (and gather
    volumes in the same pass), filtered from Verlet candidates built at x0 with radius
    R0 = (1 + skin) R and reused while a local criterion proves them complete.

    Only relative displacements change distances: with d = x - x0, a pair missing from the
    candidates (|x0_i - x0_j| >= R0) can be within R now only if |d_i - d_j| > R0 - R. On a
    grid of cells of side L >= R0 over the build positions, |d_i - d_j| is bounded by the
    diagonal of the union of the displacement bounding boxes of the two cells of i and j
    when these are adjacent, and by the diagonal of the global box otherwise, where
    |x0_i - x0_j| >= L, so that the pair needs |d_i - d_j| > L - R. The candidates are
    complete when, on one of a few grids (L = R0 2^k),

        local < R0 - R   and   (global < L - R  or every pair of cells is adjacent).

    Unlike the usual test 2 max_k |d_k| < R0 - R (``VerletList``), this is Galilean invariant (a uniform flow never forces a rebuild) and
    local (a vortex or a shear only costs what the velocity varies over 2 L).
    """

    LEVELS = 5

    def __init__(self, skin, box, ordered=False):
        self.skin = float(skin)
        self.box = box
        self.ordered = bool(ordered)  # candidate rows (hence every list) in ascending order
        self.n_builds = 0
        self.n_reuses = 0
        self._cand = None
        self._level = 0
        self._pool = {}

    def _build(self, x, R):
        self._cand = find_neighbours(x, (1.0 + self.skin) * R, self.box, "symmetric",
                                     self.ordered)
        self._reference(x, R)
        self.n_builds += 1

    def checkpoint_arrays(self) -> dict:
        """Build positions, radii, candidates and the grid level last used."""
        if self._cand is None:
            return {}
        return {"x0": self._x0, "R": self._R, "level": np.int64(self._level),
                **self._cand.arrays("cand_")}

    def restore_arrays(self, arrays: dict) -> None:
        if not arrays:
            self._cand = None
            return
        x0 = np.ascontiguousarray(arrays["x0"], dtype=np.float64)
        self._cand = Neighbours.from_arrays(arrays, "cand_", self.box, x0.shape[1])
        self._reference(x0, np.ascontiguousarray(arrays["R"], dtype=np.float64))
        self._level = int(arrays["level"])

    def _reference(self, x, R):
        """The build positions and radii, and the grids of the reuse test over them."""
        R0 = (1.0 + self.skin) * R
        self._x0 = x.copy()
        self._R = R.copy()
        self._slack = float(np.min(R0 - R))
        dim = x.shape[1]
        per = np.zeros(dim, dtype=np.bool_)
        lo = x.min(axis=0)
        ext = x.max(axis=0) - lo
        if self.box is not None:
            per[:] = self.box.periodic
            lo = np.where(per, self.box.lo, lo)
            ext = np.where(per, self.box.length, ext)
        self._grids = []
        L0 = float(R0.max())
        for k in range(self.LEVELS):
            L = L0 * 2.0 ** k
            m = np.maximum(1, (ext / L).astype(np.int64))
            m = np.where(per, m, np.floor(ext / L).astype(np.int64) + 1)
            cs = np.where(per, ext / np.maximum(m, 1), L)
            cs = np.where(cs > 0.0, cs, 1.0)
            separated = bool(np.any(np.where(per, m >= 4, m >= 3)))
            cells = np.empty(x.shape[0], dtype=np.int64)
            _cell_ids(x, lo, cs, m, per, cells)
            self._grids.append((float(np.min(cs[m > 1])) if np.any(m > 1) else np.inf,
                                m, per, cells, separated))
            if not separated:
                break

    def complete(self, x, R) -> bool:
        """Whether the stored candidates contain every pair within R at positions x."""
        if self._cand is None or self._x0.shape != x.shape or np.any(R > self._R):
            return False
        Rmax = float(R.max())
        k0 = min(self._level, len(self._grids) - 1)
        for k in [k0] + [k for k in range(len(self._grids)) if k != k0]:
            L, m, per, cells, separated = self._grids[k]
            loc, glob = _reuse_bounds(x, self._x0, cells, m, per)
            if loc < self._slack and (not separated or glob < L - Rmax):
                self._level = k
                return True
        return False

    def _buffer(self, key, size, dtype):
        """A (size,) array, a view of a pooled buffer that nothing else references any more
        (its reference count says so), else of a new one: lists of ~10^7 entries are above
        malloc's mmap threshold, and fresh pages cost a fault each (a third of the filter)."""
        pool = self._pool.setdefault(key, [])
        for k in range(len(pool)):
            if sys.getrefcount(pool[k]) == 2 and pool[k].shape[0] >= size:  # pool + argument
                return pool[k][:size]
        buf = np.empty(int(1.05 * size) + 16, dtype=dtype)
        if len(pool) < 4:
            pool.append(buf)
        return buf[:size]

    def get(self, x, R, h, kid):
        """(Neighbours within R at x, sum_j W(x_i - x_j, h_i) with j = i included, the
        upper list (offsets, index) of the pairs j > i)."""
        x = np.ascontiguousarray(x, dtype=np.float64)
        if self.complete(x, R):
            self.n_reuses += 1
        else:
            self._build(x, R)
        cand = self._cand
        n = x.shape[0]
        keep = self._buffer("keep", cand.index.shape[0], np.bool_)
        counts = np.empty(n, dtype=np.int64)
        ucounts = np.empty(n, dtype=np.int64)
        ksum = np.empty(n)
        period = np.ascontiguousarray(cand.period, dtype=np.float64)
        _filter_kernel_sum(x, R, h, cand.offsets, cand.index, period, kid, keep, counts,
                           ucounts, ksum)
        offsets = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(counts, out=offsets[1:])
        uoffsets = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(ucounts, out=uoffsets[1:])
        index = self._buffer("index", int(offsets[-1]), np.int64)
        uindex = self._buffer("upper", int(uoffsets[-1]), np.int64)
        _compact(cand.offsets, cand.index, keep, offsets, index, uoffsets, uindex)
        nb = Neighbours(offsets, index, "symmetric", cand.period, cand.box)
        return nb, ksum, (uoffsets, uindex)


def neighbour_search_cost(n=250_000, dim=2, neighbours=25, repeats=3, seed=0):
    """Median wall time of ``find_neighbours`` (symmetric, constant radius) on n uniformly
    random particles in the periodic unit box with the given mean neighbour count.

    Returns a dict: median and all times [s], mean neighbour count, and the median time of
    ``unique_pairs`` on top of the search.
    """
    from math import gamma, pi

    rng = np.random.default_rng(seed)
    x = rng.random((n, dim))
    vball = pi ** (dim / 2) / gamma(dim / 2 + 1)
    R = (neighbours / (n * vball)) ** (1.0 / dim)
    box = Box.make(np.zeros(dim), np.ones(dim), True)
    find_neighbours(x[:100], R, box)  # compile / load the cache
    times, ptimes = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        nb = find_neighbours(x, R, box)
        t1 = time.perf_counter()
        nb.unique_pairs(x)
        t2 = time.perf_counter()
        times.append(t1 - t0)
        ptimes.append(t2 - t1)
    return {
        "n": n,
        "dim": dim,
        "median": float(np.median(times)),
        "times": times,
        "pairs_median": float(np.median(ptimes)),
        "mean_neighbours": float(nb.counts().mean()),
    }
