"""The pair-flux interface: the flux of every pair of a ``PairSet`` (docs/method.md).

A pair (i, j) with area vector A_ij (A_ji = -A_ij), interface normal speed s_ij and
reconstructed primitive states W_L (on the i side) and W_R (on the j side) exchanges

    G_ij = |A_ij| g(n_ij, W_L, W_R; s_ij),      n_ij = A_ij / |A_ij|

    d(w_i U_i)/dt -= G_ij,      d(w_j U_j)/dt += G_ij.

Finite-volume faces, particle pairs and coupling pairs are all ``PairSet``s; since every
G_ij is added once with each sign, sum_i w_i U_i changes only through boundaries and
sources: conservation to round-off by construction.

A numerical flux ``g(n, WL, WR, s, params, F)`` (see ``hybrid.fluxes``) is named by its
registry name (or its function); registered fluxes run through their cached kernel
(``hybrid.fluxes.registry.flux_kernels``), any other jitted flux through an uncached twin.
This is the general path (flat arrays of interface states); the fused kernels of the
schemes compute the same G_ij with the same per-pair helpers without storing the states.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from hybrid.fluxes.registry import flux_kernels, flux_name
from hybrid.pairs.accumulate import scatter_pair_fluxes
from hybrid.specialize import specialized


@dataclass
class PairSet:
    """A family of interacting pairs, as flat arrays.

    i, j   : int64 (npairs,) indices of the two ends (j may index a ghost/boundary state)
    A      : float64 (npairs, dim) area vectors A_ij, pointing from i to j
    x      : float64 (npairs, dim) interface points (face centroids, pair midpoints)
    """

    i: np.ndarray
    j: np.ndarray
    A: np.ndarray
    x: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.i.shape[0])


@njit(cache=True)
def unit_normal(A, k, n):
    """n <- A_k / |A_k|; returns |A_k|."""
    area = 0.0
    for d in range(A.shape[1]):
        area += A[k, d] * A[k, d]
    area = np.sqrt(area)
    for d in range(A.shape[1]):
        n[d] = A[k, d] / area if area > 0.0 else 0.0
    return area


def _pair_fluxes(args):
    """G[k] <- |A_k| FLUX(A_k/|A_k|, WL[k], WR[k]; s[k]) for every pair k (in parallel);
    args = (A, s, WL, WR, params, G)."""
    A, s, WL, WR, params, G = args
    npairs, dim = A.shape
    nvar = WL.shape[1]
    for k in prange(npairs):
        n = np.empty(dim)
        F = np.zeros(nvar)
        area = unit_normal(A, k, n)
        if area > 0.0:
            FLUX(n, WL[k], WR[k], s[k], params, F)  # noqa: F821 (a global of each compiled copy)
        for v in range(nvar):
            G[k, v] = area * F[v]


#: the pair-flux kernel of every registered flux, by name: ``PAIR_FLUXES[name]((A, s, WL, WR, params, G))``
PAIR_FLUXES = flux_kernels(_pair_fluxes)


def pair_fluxes(flux, A, s, WL, WR, params, G):
    """G[k] <- |A_k| g(A_k/|A_k|, WL[k], WR[k]; s[k]) for every pair k, g a registered flux
    (name or function) or any other jitted flux (then through the uncached twin)."""
    name = flux_name(flux)
    if name is None:
        pair_fluxes_custom(flux, (A, s, WL, WR, params, G))
    else:
        PAIR_FLUXES[name]((A, s, WL, WR, params, G))


def pair_fluxes_custom(flux, args):
    """``_pair_fluxes`` for an unregistered jitted flux: compiled once per process and flux,
    not cached on disk (the cache would not see the flux's own source change)."""
    kernel = _CUSTOM.get(flux)
    if kernel is None:
        kernel = _CUSTOM[flux] = specialized(_pair_fluxes, "custom", {"FLUX": flux},
                                             parallel=True, cache=False)
    kernel(args)


#: the kernels of unregistered fluxes compiled in this process (``pair_fluxes_custom``)
_CUSTOM = {}


def accumulate_pair_fluxes(flux, pairs: "PairSet", s, WL, WR, params, dU, G=None):
    """Add -G_ij to dU[i] and +G_ij to dU[j] for all pairs; returns the pair fluxes G.

    ``dU`` has one row per owned point; pair ends beyond ``len(dU)`` are ghosts or
    boundary states (their flux is the boundary flux and leaves the domain).
    """
    if G is None:
        G = np.empty((len(pairs), WL.shape[1]))
    pair_fluxes(flux, pairs.A, s, WL, WR, params, G)
    scatter_pair_fluxes(pairs.i, pairs.j, G, dU, dU.shape[0])
    return G
