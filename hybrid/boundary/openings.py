"""Open sides of a particle domain: buffer particles beyond inflow, outflow, transmissive
and far-field sides, created and removed as the flow crosses them.

Beyond every open side of the box (axis a, outward normal n) lies a buffer zone of depth D
(two kernel supports of the particles next to the side, ``zone_depth``). Its particles are
``BUFFER``s (``hybrid.particles.population``): their primitive state is the outside state of
the side's condition (``hybrid.boundary.states``) for the inside state of their donor, the
fluid particle nearest to their foot point on the side; they move with the transport field
like the fluid (Lagrangian: with their own velocity), take part in the pair exchange, and
what they receive is booked as boundary flux (it left the domain). Between steps
(``update``):

* a fluid particle beyond the side becomes a buffer: its w_i U_i leaves (booked out);
* a buffer inside the domain becomes fluid with w_i U_i = w_i U(W_i): it enters (booked in);
* a buffer deeper than D is removed;
* in every column of the side (lattice cells across the side) whose outermost buffer moves
  inwards, or that is empty, buffers are created one spacing further out while they fit in
  the zone, at the column's position: an inflow keeps its lattice.

So sum over the fluid of w_i U_i + (boundary fluxes) + (out - in) is constant to round-off.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from hybrid.boundary.spec import condition, kind as cond_kind
from hybrid.boundary.states import (COUPLED, NONREFLECTING, condition_row, ghost_states,
                                   nonreflecting_increments)
from hybrid.particles.population import BUFFER, FLUID

AXIS_NAMES = "xyz"


@dataclass
class OpenSide:
    """An open side: ``tag`` (xmin ...), ``axis``, ``sign`` (-1 lower, +1 upper), plane
    coordinate, condition code and data row, layer ``spacing`` along the axis, the lattice
    ``cell`` (dim,) of created particles (its tangential entries define the columns) and the
    box corners ``origin``/``upper`` (dim,) that the columns span."""

    tag: str
    axis: int
    sign: int
    coord: float
    code: int
    data: np.ndarray
    spacing: float
    cell: np.ndarray
    origin: np.ndarray
    upper: np.ndarray

    def depth(self, x) -> np.ndarray:
        """Distance beyond the side (> 0 in the buffer zone, < 0 inside the domain)."""
        return self.sign * (np.asarray(x)[:, self.axis] - self.coord)

    @property
    def normal(self) -> np.ndarray:
        n = np.zeros(self.cell.shape[0])
        n[self.axis] = float(self.sign)
        return n


def open_sides(bounds, boundary, periodic, law, cell, wall_tags) -> list[OpenSide]:
    """The open sides of the box ``bounds`` (dim, 2): every non-periodic side whose
    condition is not a wall (``wall_tags``: the sides that are walls)."""
    dim = law.dim
    sides = []
    lo, hi = np.asarray(bounds, dtype=float)[:, 0], np.asarray(bounds, dtype=float)[:, 1]
    for a in range(dim):
        if periodic[a]:
            continue
        for sign, name in ((-1, f"{AXIS_NAMES[a]}min"), (1, f"{AXIS_NAMES[a]}max")):
            if name in wall_tags:
                continue
            spec = condition(boundary, name)
            if cond_kind(spec) == "periodic":
                continue
            code, data = condition_row(spec, law)
            coord = float(bounds[a][0] if sign < 0 else bounds[a][1])
            sides.append(OpenSide(name, a, sign, coord, code, data, float(cell[a]),
                                  np.asarray(cell, dtype=float), lo.copy(), hi.copy()))
    return sides


def assign_sides(x, sides) -> np.ndarray:
    """The open side each point lies beyond (the deepest), -1 if inside every side."""
    best = np.full(x.shape[0], -np.inf)
    side = np.full(x.shape[0], -1, dtype=np.int8)
    for k, s in enumerate(sides):
        d = s.depth(x)
        take = (d > 0.0) & (d > best)
        side[take] = k
        best[take] = d[take]
    return side


def donors(x, fluid, side, sides) -> np.ndarray:
    """Per particle the index of the fluid particle nearest to its foot point on its side
    (buffers; -1 elsewhere or when there is no fluid)."""
    from scipy.spatial import cKDTree

    out = np.full(x.shape[0], -1, dtype=np.int64)
    fidx = np.flatnonzero(fluid)
    if fidx.size == 0:
        return out
    tree = cKDTree(x[fidx])
    for k, s in enumerate(sides):
        b = np.flatnonzero(side == k)
        if b.size == 0 or s.code == COUPLED:  # coupled buffers take the cells' state
            continue
        foot = x[b].copy()
        foot[:, s.axis] = s.coord
        _, j = tree.query(foot)
        out[b] = fidx[j]
    return out


def buffer_states(W, x, side, donor, sides, gamma, out, neighbours=None):
    """out[b] <- the outside state of side[b]'s condition for the donor's state (rows of
    non-buffers untouched). On a NONREFLECTING side (``nonreflecting_buffers``) the donor's
    state is first extrapolated to the buffer; that needs ``neighbours`` = (x_all, offsets,
    index, period, fluid) of the configuration."""
    for k, s in enumerate(sides):
        if s.code == COUPLED:
            continue
        b = np.flatnonzero(side == k)
        b = b[donor[b] >= 0]
        if b.size == 0:
            continue
        if s.code == NONREFLECTING:
            out[b] = nonreflecting_buffers(W, x, b, donor[b], s, gamma, neighbours)
            continue
        Win = np.ascontiguousarray(W[donor[b]])
        bA = np.tile(s.normal, (b.size, 1))
        btype = np.full(b.size, s.code, dtype=np.int64)
        data = np.tile(s.data, (b.size, 1))
        Wg = np.empty_like(Win)
        ghost_states(Win, bA, btype, data, gamma, Wg)
        out[b] = Wg


def nonreflecting_buffers(W, x, b, d, s, gamma, neighbours):
    """The states of the buffers b (donors d) of a NONREFLECTING side s, the finite volumes'
    condition with the buffer in place of the ghost cell: the donor's state continued
    linearly to the side (the buffer's foot point) by its one-sided gradient G_d
    (``fluid_gradients``: over its fluid neighbours only, which the buffers do not bias),
    with the incoming wave w- = p - rho c u_n changed by

      delta_b = h_b (dn_target - dn_inside),    h_b = (x_b - x_d) . n

    (``nonreflecting_increments``; the ghost's h is the centroid-to-ghost distance likewise).
    Continued to the buffer itself instead of to the side, the states amplify the gradient's
    noise (an extrapolation over up to 2.5 spacings) and the run blows up. A continued state
    whose density or pressure falls below half the donor's is replaced by the donor's."""
    xa, offsets, index, period, fluid = neighbours
    donors_, inv = np.unique(d, return_inverse=True)
    G = np.zeros((donors_.size, W.shape[1], x.shape[1]))
    L = np.asarray(period, dtype=np.float64)
    fluid_gradients(xa, W, offsets, index, L, donors_, fluid, G)
    G = G[inv]
    dx = np.asarray(x[b] - x[d], dtype=np.float64)
    wrap = L > 0.0
    dx[:, wrap] -= L[wrap] * np.round(dx[:, wrap] / L[wrap])
    to_side = dx.copy()
    to_side[:, s.axis] = -s.sign * s.depth(x[d])  # the donor's foot point on the side
    Wd = np.ascontiguousarray(W[d], dtype=np.float64)
    Wx = Wd + np.einsum("kvd,kd->kv", G, to_side)
    bad = (Wx[:, 0] < 0.5 * Wd[:, 0]) | (Wx[:, -1] < 0.5 * Wd[:, -1])
    Wx[bad] = Wd[bad]
    m = b.size
    bA = np.tile(s.normal, (m, 1))
    btype = np.full(m, NONREFLECTING, dtype=np.int64)
    data = np.tile(s.data, (m, 1))
    nonreflecting_increments(Wd, G, np.arange(m), bA, np.ascontiguousarray(dx @ s.normal),
                             btype, data, gamma)
    Wg = np.empty_like(Wx)
    ghost_states(Wx, bA, btype, data, gamma, Wg)
    return Wg


@njit(cache=True)
def fluid_gradients(x, W, offsets, index, period, rows, fluid, out):
    """out[k] <- the least-squares gradient of W at particle rows[k] over its neighbours j
    with fluid[j] (j < W.shape[0]), weights 1 / r_ij^2:
        (sum_j w dx dx^T) g_v = sum_j w dx (W_j,v - W_i,v),  dx = x_j - x_i (minimum image);
    zero where that matrix is singular (fewer fluid neighbours than dimensions)."""
    dim = x.shape[1]
    nvar = W.shape[1]
    n = W.shape[0]
    for k in range(rows.shape[0]):
        i = rows[k]
        M = np.zeros((dim, dim))
        rhs = np.zeros((dim, nvar))
        d = np.empty(dim)
        for q in range(offsets[i], offsets[i + 1]):
            j = index[q]
            if j >= n or not fluid[j]:
                continue
            r2 = 0.0
            for a in range(dim):
                da = x[j, a] - x[i, a]
                if period[a] > 0.0:
                    da -= period[a] * np.round(da / period[a])
                d[a] = da
                r2 += da * da
            if r2 == 0.0:
                continue
            wgt = 1.0 / r2
            for a in range(dim):
                for c in range(dim):
                    M[a, c] += wgt * d[a] * d[c]
                for v in range(nvar):
                    rhs[a, v] += wgt * d[a] * (W[j, v] - W[i, v])
        if abs(np.linalg.det(M)) <= 1e-12:  # (entries d_a d_c / r^2 are O(1))
            for v in range(nvar):
                for a in range(dim):
                    out[k, v, a] = 0.0
            continue
        g = np.linalg.solve(M, rhs)
        for v in range(nvar):
            for a in range(dim):
                out[k, v, a] = g[a, v]


def zone_depth(x, h, fluid, sides, support, margin=0.1, reduce_max=float) -> np.ndarray:
    """Per side the buffer depth D: (1 + margin) times two kernel supports of the largest h
    among the fluid particles within reach of the side, plus one spacing. Two supports: the
    buffers that the fluid sees (one support deep) then have complete neighbourhoods, so their
    B_i and gather volumes are those of the medium, not of a truncated cloud; the spacing
    keeps it so between a removal or creation and the next. ``reduce_max``: the maximum of a
    value over every process (an MPI rank passes its owned fluid and the max over ranks)."""
    D = np.empty(len(sides))
    hf = h[fluid]
    hmax = reduce_max(float(hf.max()) if hf.size else 0.0)
    for k, s in enumerate(sides):
        d = -s.depth(x[fluid])
        near = d < 2.0 * support * hmax * (1.0 + margin)
        hk = reduce_max(float(hf[near].max()) if near.any() else -np.inf)
        D[k] = 2.0 * (1.0 + margin) * support * (hk if hk > -np.inf else hmax) + s.spacing
    return D


def _columns(x, s: OpenSide) -> np.ndarray:
    """Integer column id of each point across side s (its lattice cell along the other
    axes, a combined index)."""
    dim = x.shape[1]
    cid = np.zeros(x.shape[0], dtype=np.int64)
    for a in range(dim):
        if a == s.axis:
            continue
        c = np.floor((x[:, a] - s.origin[a]) / s.cell[a]).astype(np.int64)
        cid = cid * 1_000_003 + c
    return cid


def plan_update(x, v0, kind, sides, D):
    """What changes between steps: (to_buffer: fluid indices now beyond a side; to_fluid:
    buffer indices back inside; remove (N,) bool: buffers deeper than D; new buffers:
    positions (M, dim), sides (M,); the side of every particle after the change (N,); the
    order key of each new buffer (M, 4): (side, 0 or 1 (a column moving in or an empty
    one), the column, the step out), whose lexicographic order is the order of the list:
    a process that creates a part of them can place its part in the whole list)."""
    dim = x.shape[1]
    new_side = assign_sides(x, sides)
    fluid = kind == FLUID
    # coupled sides (a hybrid run's interface) keep their buffers: the coupling layer owns them
    coupled = np.array([s.code == COUPLED for s in sides] + [False], dtype=bool)
    free = ~coupled[new_side]
    to_buffer = np.flatnonzero(fluid & (new_side >= 0) & free)
    to_fluid = np.flatnonzero((kind == BUFFER) & (new_side < 0))
    remove = np.zeros(x.shape[0], dtype=bool)
    new_x, new_s, new_key = [], [], []
    for k, s in enumerate(sides):
        if s.code == COUPLED:
            continue
        mine = np.flatnonzero(new_side == k)  # buffers after the change, old and new
        d = s.depth(x[mine])
        deep = d > D[k]
        remove[mine[deep]] = True
        mine, d = mine[~deep], d[~deep]
        # the outermost particle of every column; where it moves inwards, buffers are
        # created one spacing further out while they fit in the zone
        cols = _columns(x[mine], s)
        order = np.lexsort((d, cols))
        last = np.ones(order.size, dtype=bool)
        last[:-1] = cols[order][1:] != cols[order][:-1]
        outer = order[last]
        inward = (v0[mine[outer]] @ s.normal) < 0.0
        for q in outer[inward]:
            depth, p = float(d[q]), x[mine[q]].copy()
            step = 0
            while depth + s.spacing <= D[k]:
                p = p + s.spacing * s.normal
                depth += s.spacing
                new_x.append(p.copy())
                new_s.append(k)
                new_key.append((k, 0, int(cols[q]), step))
                step += 1
        # empty columns: a fresh column of buffers at the lattice positions
        lattice = _side_columns(s, dim)
        empty = ~np.isin(_columns(lattice, s), cols)
        m = int(math.floor(D[k] / s.spacing))
        for c, p0 in zip(np.flatnonzero(empty), lattice[empty]):
            for j in range(m):
                p = p0.copy()
                p[s.axis] = s.coord + s.sign * (j + 0.5) * s.spacing
                new_x.append(p)
                new_s.append(k)
                new_key.append((k, 1, int(c), j))
    return (to_buffer, to_fluid, remove, np.array(new_x).reshape(-1, dim),
            np.array(new_s, dtype=np.int8), new_side,
            np.array(new_key, dtype=np.int64).reshape(-1, 4))


def _side_columns(s: OpenSide, dim):
    """Lattice points on side s, one per column (tangential cell centres)."""
    lo, hi = s.origin, s.upper
    axes = []
    for a in range(dim):
        if a == s.axis:
            axes.append(np.array([s.coord]))
            continue
        n = max(1, int(round((hi[a] - lo[a]) / s.cell[a])))
        axes.append(lo[a] + (np.arange(n) + 0.5) * (hi[a] - lo[a]) / n)
    g = np.meshgrid(*axes, indexing="ij")
    return np.stack([c.ravel() for c in g], axis=1)
