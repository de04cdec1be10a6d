"""Fused second-order finite-volume rates: the MUSCL(-Hancock) step of ``FiniteVolume`` in
three parallel passes over flat arrays (docs/schemes.md).

    cells:  G_i = alpha_i grad W_i (LS gradient and limiter of ``hybrid.fluxes.reconstruction``),
            W*_i = W_i + dt/2 W_t(W_i, G_i) (MUSCL-Hancock; W*_i = W_i for SSP-RK stages)
    faces:  W_L = W*_i + G_i . r_L,  W_R = W*_j + G_j . r_R  (positivity fallback to W*:
            ``hybrid.pairs.reconstruction.extrapolated_side``),
            F_f = |A_f| g(n_f, W_L, W_R; 0);  boundary faces against their ghost state
    cells:  dU_i = sum_{faces of i} -+ F_f  (a gather over the cell's faces, no write races:
            ``hybrid.pairs.accumulate.gather_pair_fluxes``)

The same formulas as the general path (``reconstruction.reconstruct`` +
``hybrid.pairs.accumulate_pair_fluxes``, which tests compare with this one), without the
face-state arrays W_L, W_R, the per-pair allocations and the serial scatter. Each pair
flux is computed once and added with both signs, so totals change only through boundary
faces.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from hybrid.boundary.fv import ghost_state_row
from hybrid.fluxes.reconstruction import (bounds_alpha_cell, characteristic_limit_cell,
                                         ls_gradient_cell, ratio_alpha_cell)
from hybrid.fluxes.registry import flux_kernels
from hybrid.pairs.accumulate import chunk_bounds, chunk_count
from hybrid.pairs.reconstruction import extrapolated_side
from hybrid.parallel import threaded
from hybrid.physics.euler import primitive_time_derivative_row


@dataclass
class FaceGeometry:
    """Face arrays of a mesh laid out for the fused kernels.

    n, area      unit normals and areas of the interior faces (i -> j)
    rL, rR       face centroid minus the centroid of cell i / of cell j (periodic frame of j)
    bn, barea, rB  the same for boundary faces (owner bcell)
    offsets, face, sign   CSR over cells of (face, sign): interior face f is entry f,
                 boundary face b entry n_faces + b; sign -1 on the owner side i, +1 on j
    """

    fi: np.ndarray
    fj: np.ndarray
    n: np.ndarray
    area: np.ndarray
    rL: np.ndarray
    rR: np.ndarray
    bcell: np.ndarray
    bA: np.ndarray
    bn: np.ndarray
    barea: np.ndarray
    rB: np.ndarray
    offsets: np.ndarray
    face: np.ndarray
    sign: np.ndarray


def face_geometry(mesh) -> FaceGeometry:
    """The ``FaceGeometry`` of an FVMesh (built once per scheme)."""
    f = mesh.faces
    cen = mesh.centroids
    nf, nb = len(f), mesh.n_bfaces
    area = np.linalg.norm(f.A, axis=1)
    barea = np.linalg.norm(mesh.bA, axis=1)
    cell = np.concatenate([f.i, f.j, mesh.bcell])
    face = np.concatenate([np.arange(nf), np.arange(nf), nf + np.arange(nb)]).astype(np.int64)
    sign = np.concatenate([-np.ones(nf), np.ones(nf), -np.ones(nb)])
    order = np.argsort(cell, kind="stable")
    offsets = np.concatenate([[0], np.cumsum(np.bincount(cell, minlength=mesh.n_cells))])
    c = np.ascontiguousarray
    return FaceGeometry(
        fi=c(f.i), fj=c(f.j), n=c(f.A / area[:, None]), area=area,
        rL=c(f.x - cen[f.i]), rR=c(f.x - mesh.faces_shift - cen[f.j]),
        bcell=c(mesh.bcell), bA=c(mesh.bA), bn=c(mesh.bA / barea[:, None]), barea=barea,
        rB=c(mesh.bx - cen[mesh.bcell]),
        offsets=offsets.astype(np.int64), face=c(face[order]), sign=c(sign[order]))


@threaded(cache=True)
def limited_gradients(kind, bounded, characteristic, offsets, nbr, wd, Minv, geo, W, Wg, eps2,
                      params, dt_half, hancock, bounds, G, Wp):
    """G[i] <- alpha_i grad W_i (kind 0: unlimited; per primitive variable, or per
    characteristic component if ``characteristic``:
    ``reconstruction.characteristic_limit_cell``); Wp[i] <- the Hancock predictor
    W_i + dt_half W_t(W_i, G_i) if ``hancock`` else W_i. Cells in row blocks ``bounds``."""
    n, nvar = W.shape
    dim = wd.shape[1]
    for c in prange(bounds.shape[0] - 1):
        nv = np.empty(dim)
        q = np.empty(nvar)
        ch = np.empty(nvar + 1)
        lo = np.empty(nvar + 1)
        hi = np.empty(nvar + 1)
        gc = np.empty((nvar + 1, dim))
        for i in range(bounds[c], bounds[c + 1]):
            ls_gradient_cell(offsets, nbr, wd, Minv, W, Wg, i, G)
            if kind != 0 and characteristic:
                characteristic_limit_cell(kind, bounded, offsets, nbr, geo, G, W, Wg, eps2, i,
                                          params, nv, q, ch, lo, hi, gc)
            elif kind != 0:
                if bounded:
                    bounds_alpha_cell(kind, offsets, nbr, geo, G, W, Wg, eps2, i, lo, hi, ch, q)
                else:
                    ratio_alpha_cell(kind, offsets, nbr, geo, G, W, Wg, eps2, i, lo, hi, ch, q)
                for v in range(nvar):
                    for b in range(dim):
                        G[i, v, b] *= q[v]
            if hancock:
                primitive_time_derivative_row(W, G, i, params, dt_half, Wp, W, False)  # at rest
            else:
                for v in range(nvar):
                    Wp[i, v] = W[i, v]


def _face_fluxes(args):
    """F[f] <- |A_f| FLUX(n_f, W_L, W_R; 0) on interior faces, F[nf + b] <- the flux of
    boundary face b against the ghost of its reconstructed inside state (a nonreflecting
    face's ghost takes the incoming-wave increment that ``FiniteVolume.set_incoming_waves``
    put in W_inflow this stage). Arguments in
    tuples: args = (faces, boundary, states, F), faces = (fi, fj, n, area, rL, rR),
    boundary = (bcell, bA, bn, barea, rB, btype, W_inflow), states = (Wp, G, positive,
    params, bounds), the faces k (interior, then boundary) in row blocks
    bounds[c]:bounds[c+1] (``hybrid.pairs.accumulate.chunk_bounds``). Compiled once per
    flux (``FACE_FLUXES``)."""
    faces, boundary, states, F = args
    fi, fj, n, area, rL, rR = faces
    bcell, bA, bn, barea, rB, btype, W_inflow = boundary
    Wp, G, positive, params, bounds = states
    nf = fi.shape[0]
    nvar = Wp.shape[1]
    for c in prange(bounds.shape[0] - 1):
        WL = np.empty(nvar)
        WR = np.empty((1, nvar))
        WB = np.empty((1, nvar))
        Fk = np.empty(nvar)
        nk = np.empty(n.shape[1])
        for k in range(bounds[c], bounds[c + 1]):
            if k < nf:
                extrapolated_side(Wp, G, fi[k], rL, k, positive, WL)
                extrapolated_side(Wp, G, fj[k], rR, k, positive, WR[0])
                for q in range(nk.shape[0]):
                    nk[q] = n[k, q]
                a = area[k]
            else:
                b = k - nf
                extrapolated_side(Wp, G, bcell[b], rB, b, positive, WL)
                for v in range(nvar):
                    WB[0, v] = WL[v]
                ghost_state_row(WB, 0, bA, b, btype, W_inflow, WR, 0, params[0])
                for q in range(nk.shape[0]):
                    nk[q] = bn[b, q]
                a = barea[b]
            FLUX(nk, WL, WR[0], 0.0, params, Fk)  # noqa: F821 (a global of each compiled copy)
            for v in range(nvar):
                F[k, v] = a * Fk[v]


#: the face-flux kernel of every registered flux, by name (``hybrid.fluxes.registry``)
FACE_FLUXES = flux_kernels(_face_fluxes)
