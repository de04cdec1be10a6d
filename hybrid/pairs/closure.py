"""The free-stream closure of a pair graph: corrected pair vectors whose sums vanish per point.

On a disordered point set r_i = sum_j A_ij != 0, so a uniform state sees the rate -F . r_i.
The antisymmetric correction A'_ij = A_ij + |A_ij| (mu_i - mu_j) of least |A|^-1-weighted
norm that closes every sum (sum_j A'_ij = 0) has its multipliers mu (N, dim) solve the
graph-Laplacian system L mu = -r, (L mu)_i = sum_j |A_ij| (mu_i - mu_j)
(``close_pair_vectors``). Any family of pairs over any points (particles, cells and
particles together) closes this way; points marked ``fixed`` keep mu = 0 and absorb the
residual (frozen buffers, points whose pair vectors are exact already).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from hybrid.pairs.accumulate import scatter_pair_fluxes


@njit(cache=True)
def weighted_laplacian(pi, pj, phi, x, fixed, out):
    """out = L x with (L x)_i = sum_j phi_ij (x_i - x_j) over pairs; rows of ``fixed`` are 0."""
    npairs = pi.shape[0]
    n, k = x.shape
    for i in range(n):
        for c in range(k):
            out[i, c] = 0.0
    for p in range(npairs):
        i = pi[p]
        j = pj[p]
        for c in range(k):
            d = phi[p] * (x[i, c] - x[j, c])
            out[i, c] += d
            out[j, c] -= d
    for i in range(n):
        if fixed[i]:
            for c in range(k):
                out[i, c] = 0.0


@njit(cache=True)
def _closure_cg(pi, pj, phi, b, fixed, inv, tol, maxiter, mu):
    """Jacobi-preconditioned CG for L mu = b (``weighted_laplacian``), each of the dim
    components separately, from mu (in place), until max |b - L mu| <= tol or ``maxiter``
    iterations (the largest count over the components is returned)."""
    n, dim = b.shape
    x = np.empty((n, 1))
    Ax = np.empty((n, 1))
    res = np.empty(n)
    z = np.empty(n)
    d = np.empty((n, 1))
    itmax = 0
    for c in range(dim):
        for i in range(n):
            x[i, 0] = mu[i, c]
        weighted_laplacian(pi, pj, phi, x, fixed, Ax)
        rmax = 0.0
        for i in range(n):
            res[i] = b[i, c] - Ax[i, 0]
            rmax = max(rmax, abs(res[i]))
        it = 0
        if rmax > tol:
            rz = 0.0
            for i in range(n):
                z[i] = inv[i, 0] * res[i]
                d[i, 0] = z[i]
                rz += res[i] * z[i]
            while it < maxiter:
                it += 1
                weighted_laplacian(pi, pj, phi, d, fixed, Ax)
                dAd = 0.0
                for i in range(n):
                    dAd += d[i, 0] * Ax[i, 0]
                alpha = rz / dAd if dAd > 0.0 else 0.0
                rmax = 0.0
                for i in range(n):
                    x[i, 0] += alpha * d[i, 0]
                    res[i] -= alpha * Ax[i, 0]
                    rmax = max(rmax, abs(res[i]))
                if rmax <= tol:
                    break
                rz_new = 0.0
                for i in range(n):
                    z[i] = inv[i, 0] * res[i]
                    rz_new += res[i] * z[i]
                beta = rz_new / rz if rz > 0.0 else 0.0
                rz = rz_new
                for i in range(n):
                    d[i, 0] = z[i] + beta * d[i, 0]
        for i in range(n):
            mu[i, c] = x[i, 0]
        itmax = max(itmax, it)
    return itmax


def close_pair_vectors(pi, pj, A, r, fixed, mu0=None, rtol=1e-15, maxiter=5000):
    """Free-stream correction of the pair vectors (in place): A_ij <- A_ij + |A_ij| (mu_i - mu_j).

    The vectors mu (N, dim) solve L mu = -r, (L mu)_i = sum_j |A_ij| (mu_i - mu_j), with
    r_i = sum_j A_ij, so that every non-fixed particle's pair vectors close,
    sum_j A'_ij = 0 (to the solver tolerance), while A'_ji = -A'_ij still holds. It is the
    correction of least |A|^-1-weighted norm sum_ij |c_ij|^2 / |A_ij| meeting the closure
    constraints (Lagrange multipliers mu). ``fixed`` particles (frozen buffers) keep mu = 0
    and absorb the residual. Jacobi-preconditioned conjugate gradients from ``mu0``
    (warm start), per component, until max_i |sum_j A'_ij| <= rtol max |A_ij|.
    Returns (mu, iterations, final max |sum_j A'_ij| over non-fixed particles).
    """
    n, dim = r.shape
    phi = np.sqrt((A * A).sum(axis=1))
    diag = np.zeros((n, 1))
    np.add.at(diag[:, 0], pi, phi)
    np.add.at(diag[:, 0], pj, phi)
    # a node without a pair of non-zero |A| has nothing to correct: it counts as fixed
    fixed = fixed | (diag[:, 0] == 0.0)
    free = ~fixed
    inv = np.where(free[:, None], 1.0 / np.where(diag > 0.0, diag, 1.0), 0.0)
    b = -r.copy()
    b[fixed] = 0.0
    linked = diag[:, 0] > 0.0
    if not (fixed & linked).any():
        # no fixed end in any pair (periodic): L is singular on the free nodes, its range
        # the zero-mean vectors
        b[free] -= b[free].mean(axis=0)
    mu = np.zeros((n, dim)) if mu0 is None else np.array(mu0, dtype=np.float64)
    mu[fixed] = 0.0
    tol = rtol * (phi.max() if phi.size else 1.0)
    it = _closure_cg(pi, pj, phi, b, fixed, inv, tol, maxiter, mu)
    dA = phi[:, None] * (mu[pi] - mu[pj])
    A += dA
    closed = r.copy()  # r_i + sum_j (A'_ij - A_ij): what is left open at each node
    scatter_pair_fluxes(pi, pj, -dA, closed, n)
    return mu, it, float(np.abs(closed[free]).max(initial=0.0))
