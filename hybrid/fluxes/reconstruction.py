"""MUSCL reconstruction on unstructured cell-centred meshes (docs/fluxes.md).

Every cell i sees one stencil entry per face k: the neighbour value W_k (cell j across an
interior face, or the ghost state of a boundary face) at displacement d_k, and the face
centroid at offset r_k = x_f - x_i:

    interior face:  d_k = x_j + s_f - x_i     (s_f = faces_shift, periodic offset)
    boundary face:  d_k = 2 ((x_f - x_i).n) n (ghost at the mirror image of x_i)

Least-squares gradient (weights w_k = |d_k|^-q):
    M_i = sum_k w_k d_k d_k^T,     grad W_i = M_i^-1 sum_k w_k d_k (W_k - W_i)
exact for linear fields (when the ghosts carry the linear values).

Limited face value:  W_f = W_i + alpha_i (grad W_i . r_k), alpha_i = min_k phi(num_k, den_k)
per variable, with two families of face ratios r = num/den:
    slope ratio (minmod, van_leer, mc):   num = W_k - W_i,  den = grad W_i . d_k
    bounds (barth_jespersen, venkatakrishnan):
        num = max_k(W_k, W_i) - W_i if den > 0 else min_k(W_k, W_i) - W_i,
        den = grad W_i . r_k
On a uniform 1D mesh (grad = (D- + D+)/(2dx), D-+ = one-sided differences) these give
alpha grad dx = minmod(D-, D+) (minmod), 2 D- D+/(D- + D+) (van_leer, harmonic), and
minmod((D- + D+)/2, 2D-, 2D+) (mc and barth_jespersen). Refs: Barth & Jespersen, AIAA
89-0366 (1989); Venkatakrishnan, J. Comput. Phys. 118 (1995) 120; van Leer, J. Comput.
Phys. 32 (1979) 101.

Positivity: a face side whose reconstructed component in ``positive`` (Euler primitive:
density 0 and pressure -1) would be <= 0 falls back to the first-order cell value.
Reconstruct PRIMITIVE variables.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import NamedTuple

import numpy as np
from numba import njit, prange

from hybrid.errors import CaseError
from hybrid.pairs.limiters import (NOISE_ABS, PHI_ORDER, bounded_phi, noise_floor,  # noqa: F401
                                   phi_barth_jespersen,
                                   phi_by_index, phi_mc, phi_minmod, phi_none, phi_van_leer,
                                   phi_venkatakrishnan)
from hybrid.pairs.reconstruction import from_characteristic, keep_positive, to_characteristic
from hybrid.parallel import threaded


# --------------------------------------------------------------------------- stencil

@dataclass
class Stencil:
    """Cell-to-face stencil of an FVMesh (CSR over cells) and the mesh arrays needed here.

    offsets (n_cells+1,)  entries of cell i are offsets[i]:offsets[i+1]
    nbr     (nnz,)        neighbour cell (>= 0) or ghost -1-b of boundary face b (< 0)
    d       (nnz, dim)    neighbour (or ghost) position minus x_i
    r       (nnz, dim)    face centroid minus x_i (in i's periodic frame)
    wd      (nnz, dim)    w_k d_k, the LS right-hand-side weights
    Minv    (n_cells, dim, dim)  inverse LS matrices M_i^-1
    h       (n_cells,)    cell sizes w_i^(1/dim)
    ghost_x (n_bfaces, dim) ghost positions (mirror of x_i across each boundary face)
    """

    offsets: np.ndarray
    nbr: np.ndarray
    d: np.ndarray
    r: np.ndarray
    wd: np.ndarray
    Minv: np.ndarray
    h: np.ndarray
    ghost_x: np.ndarray
    fi: np.ndarray
    fj: np.ndarray
    fx: np.ndarray
    fshift: np.ndarray
    bcell: np.ndarray
    bx: np.ndarray
    centroids: np.ndarray
    weight_power: float = 0.0
    #: Venkatakrishnan eps^2 = (K h)^3 per K, computed once (a pow over all cells per call
    #: cost ~3 ms on 200k cells)
    eps2_cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def n_cells(self) -> int:
        return int(self.offsets.shape[0] - 1)


def ghost_points(mesh) -> np.ndarray:
    """(n_bfaces, dim) mirror images x_i + 2 ((x_f - x_i).n) n of the owner centroids
    across the boundary faces: where the ghost states of ``ls_gradient`` sit."""
    c = mesh.centroids[mesh.bcell]
    n = mesh.bA / np.linalg.norm(mesh.bA, axis=1)[:, None]
    return c + 2.0 * np.einsum("bd,bd->b", mesh.bx - c, n)[:, None] * n


def ls_matrix_inverse(cell, d, w, n_cells) -> np.ndarray:
    """(n_cells, dim, dim) inverses of M_i = sum_{k: cell[k]=i} w_k d_k d_k^T."""
    dim = d.shape[1]
    M = np.zeros((n_cells, dim, dim))
    np.add.at(M, cell, w[:, None, None] * d[:, :, None] * d[:, None, :])
    try:
        return np.ascontiguousarray(np.linalg.inv(M))
    except np.linalg.LinAlgError as exc:
        raise CaseError("least-squares gradient: a cell has a singular stencil "
                        "(too few non-aligned neighbours)") from exc


def build_stencil(mesh, weight_power: float = 0.0) -> Stencil:
    """Stencil of ``mesh`` with LS weights w_k = |d_k|^-weight_power; build once, reuse."""
    f = mesh.faces
    cen = mesh.centroids
    dj = cen[f.j] + mesh.faces_shift - cen[f.i]
    gx = ghost_points(mesh)
    nf, nb = len(f), mesh.n_bfaces
    cell = np.concatenate([f.i, f.j, mesh.bcell])
    nbr = np.concatenate([f.j, f.i, -1 - np.arange(nb, dtype=np.int64)])
    d = np.concatenate([dj, -dj, gx - cen[mesh.bcell]])
    r = np.concatenate([f.x - cen[f.i], f.x - mesh.faces_shift - cen[f.j],
                        mesh.bx - cen[mesh.bcell]])
    order = np.argsort(cell, kind="stable")
    cell, nbr, d, r = cell[order], nbr[order], d[order], r[order]
    offsets = np.concatenate([[0], np.cumsum(np.bincount(cell, minlength=mesh.n_cells))])
    w = np.linalg.norm(d, axis=1) ** (-float(weight_power))
    assert cell.shape[0] == 2 * nf + nb
    return Stencil(
        offsets=offsets.astype(np.int64), nbr=np.ascontiguousarray(nbr, dtype=np.int64),
        d=np.ascontiguousarray(d), r=np.ascontiguousarray(r),
        wd=np.ascontiguousarray(w[:, None] * d),
        Minv=ls_matrix_inverse(cell, d, w, mesh.n_cells),
        h=np.ascontiguousarray(mesh.cell_sizes), ghost_x=np.ascontiguousarray(gx),
        fi=f.i, fj=f.j, fx=np.ascontiguousarray(f.x), fshift=mesh.faces_shift,
        bcell=mesh.bcell, bx=mesh.bx, centroids=cen, weight_power=float(weight_power),
    )


#: largest amplification |(I - S)^-1| of an extrapolated ghost (``extrapolated_ghost_map``):
#: beyond it the cell's other neighbours barely span the face normal (Cartesian quads: 2,
#: right triangles: 3.2, a corner triangle 6) and its ghosts take the one-step extrapolation
MAX_GHOST_AMPLIFICATION = 10.0


def extrapolated_ghost_map(st: Stencil, faces: np.ndarray):
    """The ghosts of boundary ``faces`` that are the linear extrapolation of their cell by the
    gradient they enter: g_b = W_i + d_b . G_i, with G_i the least-squares gradient whose
    stencil holds the g_c themselves. Since G_i = G1_i + M_i^-1 sum_c w_c d_c (g_c - W_i),
    G1_i the gradient with g_c = W_i, the excesses e_b = g_b - W_i solve

        (I - S) e = d . G1,    S_bc = d_b . M_i^-1 w_c d_c   (b, c ghosts of the same cell i),

    exact for linear fields. Returns the sparse (I - S)^-1, one block per cell (1 / (1 - S_bb)
    for a cell with one such face, 2 on a Cartesian quad); a cell whose block is singular or
    amplifies more than ``MAX_GHOST_AMPLIFICATION`` keeps e = d . G1 (its block I)."""
    import scipy.sparse as sp

    faces = np.asarray(faces, dtype=np.int64)
    ghost_entry = np.empty(st.bcell.shape[0], dtype=np.int64)
    k = np.nonzero(st.nbr < 0)[0]
    ghost_entry[-1 - st.nbr[k]] = k
    cell = st.bcell[faces]
    order = np.argsort(cell, kind="stable")
    _, start, count = np.unique(cell[order], return_index=True, return_counts=True)
    rows, cols, vals = [], [], []
    for m in np.unique(count):  # the block sizes: 1, and 2-3 at corners
        blk = order[start[count == m][:, None] + np.arange(m)]          # (blocks, m) faces
        i = cell[blk[:, 0]]
        d = st.ghost_x[faces[blk]] - st.centroids[i][:, None, :]       # (blocks, m, dim)
        wd = st.wd[ghost_entry[faces[blk]]]
        A = np.eye(m) - np.einsum("rad,rde,rbe->rab", d, st.Minv[i], wd)
        ok = np.linalg.cond(A) < 1e12
        R = np.broadcast_to(np.eye(m), A.shape).copy()
        R[ok] = np.linalg.inv(A[ok])
        R[np.abs(R).sum(axis=2).max(axis=1) > MAX_GHOST_AMPLIFICATION] = np.eye(m)
        rows.append(np.repeat(blk, m, axis=1).ravel())
        cols.append(np.tile(blk, (1, m)).ravel())
        vals.append(R.ravel())
    n = faces.size
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(n, n))


# --------------------------------------------------------------------------- gradients

@njit(cache=True, inline="always")
def stencil_value(W, Wg, m, v):
    """Variable v of stencil entry m: cell m (m >= 0) or ghost -1-m (m < 0). Both rows are
    read before the choice, which is then on scalars only (an array read inside a branch of
    an inlined helper costs an atomic reference count per call: ``hybrid.rowloads``), so Wg
    must have a row even where the mesh has no boundary face (``ghost_rows``)."""
    a = W[max(m, 0), v]
    b = Wg[max(-1 - m, 0), v]
    return a if m >= 0 else b


def ghost_rows(Wg, nvar):
    """Wg, or one row of zeros where it has none (what ``stencil_value`` reads)."""
    return Wg if Wg.shape[0] else np.zeros((1, nvar))


@njit(cache=True, inline="always")
def ls_gradient_cell(offsets, nbr, wd, Minv, W, Wg, i, grad):
    """grad[i, v, :] <- M_i^-1 sum_k w_k d_k (W_k[v] - W_i[v]) for every v (W_k = Wg[-1-nbr]
    for ghosts); index-based, for parallel loops. The stencil entries are the outer loop
    (each neighbour's row read once, every variable from it)."""
    nvar = W.shape[1]
    dim = wd.shape[1]
    for v in range(nvar):
        for a in range(dim):
            grad[i, v, a] = 0.0
    for k in range(offsets[i], offsets[i + 1]):
        m = nbr[k]
        for v in range(nvar):
            dv = stencil_value(W, Wg, m, v) - W[i, v]
            for a in range(dim):
                grad[i, v, a] += wd[k, a] * dv
    for v in range(nvar):
        b0 = grad[i, v, 0]
        b1 = grad[i, v, 1] if dim > 1 else 0.0
        b2 = grad[i, v, 2] if dim > 2 else 0.0
        for a in range(dim):
            s = Minv[i, a, 0] * b0
            if dim > 1:
                s += Minv[i, a, 1] * b1
            if dim > 2:
                s += Minv[i, a, 2] * b2
            grad[i, v, a] = s


@threaded(cache=True)
def ls_gradient_kernel(offsets, nbr, wd, Minv, W, Wg, grad):
    """grad <- least-squares gradients of every cell (``ls_gradient_cell``)."""
    for i in prange(W.shape[0]):
        ls_gradient_cell(offsets, nbr, wd, Minv, W, Wg, i, grad)


def _ghosts(st: Stencil, W, Wghost):
    nb = st.bcell.shape[0]
    if Wghost is None:
        if nb:
            raise ValueError("ghost states are required: the mesh has boundary faces")
        return np.zeros((1, W.shape[1]))  # read by ``stencil_value``, never used
    Wg = np.ascontiguousarray(Wghost, dtype=np.float64)
    if Wg.shape != (nb, W.shape[1]):
        raise ValueError(f"Wghost must be (n_bfaces, nvar) = {(nb, W.shape[1])}, got {Wg.shape}")
    return ghost_rows(Wg, W.shape[1])


def ls_gradient(st: Stencil, W, Wghost=None, out=None) -> np.ndarray:
    """(n_cells, nvar, dim) least-squares gradients of the cell field W (n_cells, nvar),
    ghost states Wghost (n_bfaces, nvar) at ``st.ghost_x``."""
    W = np.ascontiguousarray(W, dtype=np.float64)
    Wg = _ghosts(st, W, Wghost)
    if out is None:
        out = np.empty((W.shape[0], W.shape[1], st.d.shape[1]))
    ls_gradient_kernel(st.offsets, st.nbr, st.wd, st.Minv, W, Wg, out)
    return out


# --------------------------------------------------------------------------- limiters

@njit(cache=True, inline="always")
def stencil_ranges(offsets, nbr, W, Wg, i, wmin, wmax, tol):
    """wmin[v], wmax[v] <- the range of every variable v over cell i and its stencil
    (ghosts included), tol[v] <- its ``noise_floor``; the stencil entries the outer loop
    (``ls_gradient_cell``)."""
    nvar = W.shape[1]
    for v in range(nvar):
        wmin[v] = W[i, v]
        wmax[v] = W[i, v]
    for k in range(offsets[i], offsets[i + 1]):
        m = nbr[k]
        for v in range(nvar):
            wk = stencil_value(W, Wg, m, v)
            wmax[v] = max(wmax[v], wk)
            wmin[v] = min(wmin[v], wk)
    for v in range(nvar):
        tol[v] = noise_floor(W[i, v], wmin[v], wmax[v])


@njit(cache=True, inline="always")
def ratio_alpha_cell(kind, offsets, nbr, d, grad, W, Wg, eps2, i, wmin, wmax, tol, alpha):
    """alpha[v] <- min_k phi(W_k - W_i, grad W_i . d_k) of every variable v in cell i (phi =
    ``phi_by_index(kind)``); faces with |den| not above ``noise_floor`` do not limit.
    Scratch: wmin, wmax, tol (nvar,)."""
    nvar = W.shape[1]
    dim = d.shape[1]
    stencil_ranges(offsets, nbr, W, Wg, i, wmin, wmax, tol)
    for v in range(nvar):
        alpha[v] = 1.0
    for k in range(offsets[i], offsets[i + 1]):
        m = nbr[k]
        for v in range(nvar):
            wi = W[i, v]
            dw = stencil_value(W, Wg, m, v) - wi
            den = 0.0
            for c in range(dim):
                den += grad[i, v, c] * d[k, c]
            if abs(den) > tol[v]:
                alpha[v] = min(alpha[v], phi_by_index(kind, dw, den, eps2[i]))


@njit(cache=True, inline="always")
def bounds_alpha_cell(kind, offsets, nbr, r, grad, W, Wg, eps2, i, wmin, wmax, tol, alpha):
    """alpha[v] <- min_k ``bounded_phi`` of every variable v in cell i for the faces k
    (den = grad W_i . r_k), the range over i and its neighbours (ghosts included): the
    Barth-Jespersen / Venkatakrishnan factor. Scratch: wmin, wmax, tol (nvar,)."""
    nvar = W.shape[1]
    dim = r.shape[1]
    stencil_ranges(offsets, nbr, W, Wg, i, wmin, wmax, tol)
    for v in range(nvar):
        alpha[v] = 1.0
    for k in range(offsets[i], offsets[i + 1]):
        for v in range(nvar):
            wi = W[i, v]
            den = 0.0
            for c in range(dim):
                den += grad[i, v, c] * r[k, c]
            alpha[v] = min(alpha[v], bounded_phi(kind, wi, wmin[v], wmax[v], den, tol[v], eps2[i]))


@njit(cache=True, inline="always")
def characteristic_direction(G, W, i, n):
    """n <- the unit vector along grad ln rho + grad ln p of cell i (the normal of a shock,
    contact or rarefaction through it), the x axis where that vanishes (1D: n = 1)."""
    dim = n.shape[0]
    last = W.shape[1] - 1
    s = 0.0
    for q in range(dim):
        n[q] = G[i, 0, q] / W[i, 0] + G[i, last, q] / W[i, last]
        s += n[q] * n[q]
    if dim > 1 and s > 0.0:
        s = 1.0 / np.sqrt(s)
        for q in range(dim):
            n[q] *= s
    else:
        for q in range(dim):
            n[q] = 0.0
        n[0] = 1.0


@njit(cache=True, inline="always")
def _stencil_difference(W, Wg, m, i, q):
    """q <- W_m - W_i (m a stencil entry: cell or ghost -1-m)."""
    for v in range(q.shape[0]):
        q[v] = stencil_value(W, Wg, m, v) - W[i, v]


@njit(cache=True, inline="always")
def characteristic_limit_cell(kind, bounded, offsets, nbr, geo, G, W, Wg, eps2, i, params,
                              n, q, ch, lo, hi, gc):
    """G[i] <- R diag(alpha) L G[i]: the gradient of cell i limited in the characteristic
    variables of the Euler equations along n_i (``characteristic_direction``), L and R the
    left and right eigenvectors of the primitive Jacobian at W_i
    (``hybrid.pairs.reconstruction.to_characteristic``: u -+ c acoustic, shear, entropy).
    Component m has its own factor alpha_m, from the stencil differences L (W_k - W_i)
    (their range lo_m..hi_m, 0 included) and the increments (L G[i])_m . geo_k, as
    ``bounds_alpha_cell`` / ``ratio_alpha_cell`` take them for one primitive variable.
    Scratch: n (dim,), q (nvar,), ch, lo, hi (nvar + 1,), gc (nvar + 1, dim)."""
    nvar = W.shape[1]
    dim = geo.shape[1]
    nc = ch.shape[0]
    rho = W[i, 0]
    c = np.sqrt(params[0] * W[i, nvar - 1] / rho)
    characteristic_direction(G, W, i, n)
    for a in range(dim):
        for v in range(nvar):
            q[v] = G[i, v, a]
        to_characteristic(q, n, rho, c, ch)
        for m in range(nc):
            gc[m, a] = ch[m]
    for m in range(nc):
        lo[m] = 0.0
        hi[m] = 0.0
    for k in range(offsets[i], offsets[i + 1]):
        _stencil_difference(W, Wg, nbr[k], i, q)
        to_characteristic(q, n, rho, c, ch)
        for m in range(nc):
            lo[m] = min(lo[m], ch[m])
            hi[m] = max(hi[m], ch[m])
    for m in range(nc):
        # the round-off floor (``noise_floor`` about W_i, whose scale is rho for the
        # acoustic and entropy components, c for the shear ones)
        tol = noise_floor(0.0, lo[m], hi[m]) + NOISE_ABS * (c if 0 < m < nc - 2 else rho)
        a = 1.0
        for k in range(offsets[i], offsets[i + 1]):
            den = 0.0
            for b in range(dim):
                den += gc[m, b] * geo[k, b]
            if bounded:
                a = min(a, bounded_phi(kind, 0.0, lo[m], hi[m], den, tol, eps2[i]))
            elif abs(den) > tol:
                _stencil_difference(W, Wg, nbr[k], i, q)
                to_characteristic(q, n, rho, c, ch)
                a = min(a, phi_by_index(kind, ch[m], den, eps2[i]))
        for b in range(dim):
            gc[m, b] *= a
    for a in range(dim):
        for m in range(nc):
            ch[m] = gc[m, a]
        from_characteristic(ch, n, rho, c, q)
        for v in range(nvar):
            G[i, v, a] = q[v]


@threaded(cache=True)
def ratio_limiter_kernel(kind, offsets, nbr, d, grad, W, Wg, eps2, alpha):
    """alpha[i, :] <- ``ratio_alpha_cell`` for every cell."""
    n, nvar = W.shape
    wmin = np.empty((n, nvar))  # scratch rows
    wmax = np.empty((n, nvar))
    tol = np.empty((n, nvar))
    for i in prange(n):
        ratio_alpha_cell(kind, offsets, nbr, d, grad, W, Wg, eps2, i, wmin[i], wmax[i], tol[i], alpha[i])


@threaded(cache=True)
def bounds_limiter_kernel(kind, offsets, nbr, r, grad, W, Wg, eps2, alpha):
    """alpha[i, :] <- ``bounds_alpha_cell`` for every cell."""
    n, nvar = W.shape
    wmin = np.empty((n, nvar))  # scratch rows
    wmax = np.empty((n, nvar))
    tol = np.empty((n, nvar))
    for i in prange(n):
        bounds_alpha_cell(kind, offsets, nbr, r, grad, W, Wg, eps2, i, wmin[i], wmax[i], tol[i], alpha[i])


@dataclass(frozen=True)
class Limiter:
    """A slope limiter: ``phi(num, den, eps2)`` of the face ratio r = num/den, of the
    ``bounded`` family (neighbour max/min, face extrapolation) or the slope-ratio family;
    ``K`` is Venkatakrishnan's constant (eps^2 = (K h)^3)."""

    name: str
    phi: object
    bounded: bool
    K: float = 0.0
    doc: str = ""


LIMITERS = MappingProxyType({
    "none": Limiter("none", phi_none, False, doc="unlimited LS gradient"),
    "minmod": Limiter("minmod", phi_minmod, False, doc="1D: minmod(D-, D+)"),
    "van_leer": Limiter("van_leer", phi_van_leer, False, doc="1D: 2 D- D+ / (D- + D+)"),
    "mc": Limiter("mc", phi_mc, False, doc="1D: minmod((D- + D+)/2, 2 D-, 2 D+)"),
    "barth_jespersen": Limiter("barth_jespersen", phi_barth_jespersen, True,
                               doc="local max principle; 1D: the MC slope"),
    "venkatakrishnan": Limiter("venkatakrishnan", phi_venkatakrishnan, True, K=5.0,
                               doc="smooth Barth-Jespersen, eps^2 = (K h)^3"),
})


def get_limiter(name: str, **params) -> Limiter:
    """The registered limiter ``name`` (parameters: K for venkatakrishnan)."""
    if name not in LIMITERS:
        raise CaseError(f"limiter '{name}' is unknown; choose one of: {', '.join(LIMITERS)}")
    lim = LIMITERS[name]
    allowed = {"K"} if name == "venkatakrishnan" else set()
    bad = set(params) - allowed
    if bad:
        raise CaseError(f"limiter '{name}' takes no parameter {', '.join(sorted(bad))}"
                        + (f"; it takes: {', '.join(sorted(allowed))}" if allowed else ""))
    if "K" in params and not float(params["K"]) >= 0.0:
        raise CaseError(f"limiter '{name}': K must be >= 0, got {params['K']}")
    return replace(lim, **{k: float(v) for k, v in params.items()})


def limiter_arrays(limiter: Limiter, st: Stencil):
    """(kind, bounded, geo, eps2) the limiter kernels take: the PHI_ORDER index, the
    family, the stencil vectors its ratios use (r_k bounded, d_k slope ratio) and the
    per-cell Venkatakrishnan eps^2 (cached on the stencil)."""
    eps2 = st.eps2_cache.get(limiter.K)
    if eps2 is None:
        eps2 = st.eps2_cache[limiter.K] = np.ascontiguousarray((limiter.K * st.h) ** 3)
    if limiter.name not in PHI_ORDER or limiter.phi is not LIMITERS[limiter.name].phi:
        raise ValueError(f"limiter '{limiter.name}': only the registered limiter functions "
                         f"({', '.join(PHI_ORDER)}) run in the limiter kernels")
    return (PHI_ORDER.index(limiter.name), limiter.bounded,
            st.r if limiter.bounded else st.d, eps2)


def limiter_factors(limiter: Limiter, st: Stencil, W, Wghost, grad, out=None) -> np.ndarray:
    """(n_cells, nvar) limiter factors alpha in [0, 1] for the gradients ``grad``."""
    W = np.ascontiguousarray(W, dtype=np.float64)
    Wg = _ghosts(st, W, Wghost)
    if out is None:
        out = np.empty(W.shape)
    if limiter.name == "none":
        out[:] = 1.0
        return out
    kind, bounded, geo, eps2 = limiter_arrays(limiter, st)
    kernel = bounds_limiter_kernel if bounded else ratio_limiter_kernel
    kernel(kind, st.offsets, st.nbr, geo, grad, W, Wg, eps2, out)
    return out


# --------------------------------------------------------------------------- face values

@njit(cache=True, inline="always")
def _extrapolate_row(W, grad, alpha, c, x, f, s, cen, positive, out, o):
    """out[o] <- W[c] + alpha[c] (grad[c] . (x[f] - s[f] - cen[c])) (s = None: no shift);
    W[c] if a component in ``positive`` would be <= 0 (``hybrid.pairs.reconstruction.
    keep_positive``: returns 1 then, else 0). Inlined and index-based but for the row of
    the fallback (a view costs an atomic reference count shared by all threads: the fused
    kernels of ``hybrid.schemes.fv_fused`` work on a scratch row instead)."""
    nvar = W.shape[1]
    dim = cen.shape[1]
    for v in range(nvar):
        dw = 0.0
        for q in range(dim):
            r = x[f, q] - cen[c, q]
            if s is not None:
                r -= s[f, q]
            dw += grad[c, v, q] * r
        out[o, v] = W[c, v] + alpha[c, v] * dw
    return keep_positive(out[o], W, c, positive)


@threaded(cache=True)
def face_values_kernel(fi, fj, fx, fshift, bcell, bx, cen, W, grad, alpha, positive, WL, WR, WB):
    """WL/WR (n_faces, nvar) at interior faces from cells i/j, WB (n_bfaces, nvar) inside
    values at boundary faces; returns the number of first-order fallbacks."""
    nf = fi.shape[0]
    nb = bcell.shape[0]
    nface = 0
    for f in prange(nf):
        a = _extrapolate_row(W, grad, alpha, fi[f], fx, f, None, cen, positive, WL, f)
        b = _extrapolate_row(W, grad, alpha, fj[f], fx, f, fshift, cen, positive, WR, f)
        nface += a + b
    nbnd = 0
    for k in prange(nb):
        nbnd += _extrapolate_row(W, grad, alpha, bcell[k], bx, k, None, cen, positive, WB, k)
    return nface + nbnd


class FaceStates(NamedTuple):
    """Reconstructed face states: WL, WR (n_faces, nvar) on the i/j sides of interior
    faces, WB (n_bfaces, nvar) inside boundary faces; grad (n_cells, nvar, dim) and alpha
    (n_cells, nvar) used (limited gradient = alpha[..., None] * grad); n_fallback face
    sides set to first order by the positivity check."""

    WL: np.ndarray
    WR: np.ndarray
    WB: np.ndarray
    grad: np.ndarray
    alpha: np.ndarray
    n_fallback: int


def _positive_index(positive, nvar) -> np.ndarray:
    if positive is None:
        return np.zeros(0, dtype=np.int64)
    return np.unique(np.asarray(positive, dtype=np.int64).reshape(-1) % nvar)


def face_values(st: Stencil, W, grad, alpha=None, positive=(0, -1)) -> FaceStates:
    """Extrapolate W (n_cells, nvar) with alpha * grad to every face centroid.
    ``positive``: components that must stay > 0 (default density and pressure of Euler
    primitive variables; None or () for none)."""
    W = np.ascontiguousarray(W, dtype=np.float64)
    n, nvar = W.shape
    if alpha is None:
        alpha = np.ones((n, nvar))
    grad = np.ascontiguousarray(grad, dtype=np.float64)
    alpha = np.ascontiguousarray(alpha, dtype=np.float64)
    WL = np.empty((st.fi.shape[0], nvar))
    WR = np.empty_like(WL)
    WB = np.empty((st.bcell.shape[0], nvar))
    nfall = face_values_kernel(st.fi, st.fj, st.fx, st.fshift, st.bcell, st.bx, st.centroids,
                               W, grad, alpha, _positive_index(positive, nvar), WL, WR, WB)
    return FaceStates(WL, WR, WB, grad, alpha, int(nfall))


def reconstruct(st: Stencil, limiter: Limiter, W, Wghost=None, positive=(0, -1)) -> FaceStates:
    """MUSCL face states: LS gradient, limiter factors, limited extrapolation with the
    positivity fallback (one call per stage)."""
    grad = ls_gradient(st, W, Wghost)
    alpha = limiter_factors(limiter, st, W, Wghost, grad)
    return face_values(st, W, grad, alpha, positive)


#: the name the FV scheme uses for ``build_stencil``
least_squares_setup = build_stencil


def muscl_face_states(mesh, st: Stencil, W, Wghost, limiter, K=None, positive=(0, -1)):
    """(WL, WR, WB) of ``reconstruct`` for a limiter given by name or ``Limiter``;
    ``K`` overrides Venkatakrishnan's constant. ``mesh`` is the mesh ``st`` was built on
    (kept for the calling convention; the stencil holds what is needed)."""
    if isinstance(limiter, str):
        limiter = get_limiter(limiter)
    if K is not None and limiter.name == "venkatakrishnan":
        limiter = get_limiter("venkatakrishnan", K=K)
    fs = reconstruct(st, limiter, W, Wghost, positive)
    return fs.WL, fs.WR, fs.WB
