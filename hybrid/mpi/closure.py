"""The free-stream closure on several ranks: the system of ``hybrid.pairs.closure``,
L mu = -r, (L mu)_i = sum_j |A_ij| (mu_i - mu_j), over the particles of every rank, solved by
one Jacobi-preconditioned conjugate-gradient iteration across ranks.

Each rank's unknowns are its owned free particles; an owned particle's pairs all lie in the
rank's set (its halo is deeper than a support), so its row of L mu is complete once the
halo rows of the vector are the owners' (one halo exchange per iteration). Dot products,
maxima and the mean of the singular (closed or periodic) case are reductions over ranks.
The dot products are sums in a rank-dependent order, so mu, and what it corrects, equal the
serial ones to round-off (the solver's tolerance, rtol max |A_ij|), not bit for bit.
"""
from __future__ import annotations

import numpy as np

from hybrid.pairs.closure import weighted_laplacian


def close_pair_vectors_across(comm, exchange, owned, pi, pj, A, r, fixed, mu0=None,
                              rtol=1e-15, maxiter=5000):
    """``close_pair_vectors`` (no weak walls) on this rank's rows: ``owned`` (n,) marks the
    rows it solves for, ``exchange(a)`` copies the owners' rows into the halo rows of a
    (n, k) array in place. A is corrected in place for every local pair. Returns (mu (n,
    dim), iterations, max over all ranks of |sum_j A'_ij| over owned free rows)."""
    n, dim = r.shape
    phi = np.sqrt((A * A).sum(axis=1))
    diag = np.zeros(n)
    np.add.at(diag, pi, phi)
    np.add.at(diag, pj, phi)
    fixed = fixed | (diag == 0.0)
    free = ~fixed & owned
    b = np.where(free[:, None], -r, 0.0)
    if not comm.any(bool((fixed & (diag > 0.0) & owned).any())):
        count = comm.sum(float(free.sum()))  # singular: the range is orthogonal to constants
        b[free] -= comm.sum(b[free].sum(axis=0)) / count
    mu = np.zeros((n, dim)) if mu0 is None else np.array(mu0, dtype=np.float64)
    mu[fixed] = 0.0
    tol = rtol * float(comm.max(phi.max() if phi.size else 0.0) or 1.0)
    inv = np.where(free, 1.0 / np.where(diag > 0.0, diag, 1.0), 0.0)
    Ax = np.empty((n, 1))
    itmax = 0
    for c in range(dim):
        x = np.ascontiguousarray(mu[:, c:c + 1])
        exchange(x)
        weighted_laplacian(pi, pj, phi, x, fixed, Ax)
        res = np.where(free, b[:, c] - Ax[:, 0], 0.0)
        rmax = comm.max(float(np.abs(res).max(initial=0.0)))
        it = 0
        if rmax > tol:
            z = inv * res
            d = z[:, None].copy()
            rz = comm.sum(float(res @ z))
            while it < maxiter:
                it += 1
                exchange(d)
                weighted_laplacian(pi, pj, phi, d, fixed, Ax)
                dAd = comm.sum(float(d[free, 0] @ Ax[free, 0]))
                alpha = rz / dAd if dAd > 0.0 else 0.0
                x[free, 0] += alpha * d[free, 0]
                res[free] -= alpha * Ax[free, 0]
                rmax = comm.max(float(np.abs(res).max(initial=0.0)))
                if rmax <= tol:
                    break
                z = inv * res
                rz_new = comm.sum(float(res @ z))
                beta = rz_new / rz if rz > 0.0 else 0.0
                rz = rz_new
                d[:, 0] = z + beta * d[:, 0]
        mu[:, c] = x[:, 0]
        itmax = max(itmax, it)
    mu[~owned & ~fixed] = 0.0
    exchange(mu)
    mu[fixed] = 0.0
    dA = phi[:, None] * (mu[pi] - mu[pj])
    A += dA
    closed = r.copy()
    np.add.at(closed, pi, dA)
    np.add.at(closed, pj, -dA)
    return mu, itmax, float(comm.max(float(np.abs(closed[free]).max(initial=0.0))))
