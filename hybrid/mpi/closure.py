"""The free-stream closure on several ranks: the system of ``hybrid.pairs.closure``,
(L + D) mu = -r, (L mu)_i = sum_j |A_ij| (mu_i - mu_j), (D mu)_i = sum_k |A_k| (n_k . mu_i) n_k
over the weak-wall vectors A_k of point i, over the particles of every rank, solved by one
Jacobi-preconditioned conjugate-gradient iteration across ranks (per component without
walls, all components at once with them, as the serial solver).

Each rank's unknowns are its owned free particles; an owned particle's pairs and wall
vectors all lie in the rank's set (its halo is deeper than a support), so its row of
(L + D) mu is complete once the halo rows of the vector are the owners' (one halo exchange
per iteration). Dot products, maxima and the projections of the singular (closed or
periodic) case are reductions over ranks. The dot products are sums in a rank-dependent
order, so mu, and what it corrects, equal the serial ones to round-off (the solver's
tolerance, rtol max |A_ij|), not bit for bit.
"""
from __future__ import annotations

import numpy as np

from hybrid.pairs.closure import (_walls_apply, closure_weights, corrected_wall_vectors,
                                  weighted_laplacian)


def _cg(comm, exchange, apply, b, x, inv, free, tol, maxiter):
    """Jacobi-preconditioned CG for apply(x) = b on the rows ``free`` of every rank, from x
    (n, k) in place (its halo rows refreshed by ``exchange`` before every product)."""
    Ax = np.empty_like(x)
    exchange(x)
    apply(x, Ax)
    res = np.where(free[:, None], b - Ax, 0.0)
    rmax = comm.max(float(np.abs(res).max(initial=0.0)))
    it = 0
    if rmax <= tol:
        return it
    z = inv * res
    d = z.copy()
    rz = comm.sum(float((res * z).sum()))
    while it < maxiter:
        it += 1
        exchange(d)
        apply(d, Ax)
        dAd = comm.sum(float((d[free] * Ax[free]).sum()))
        alpha = rz / dAd if dAd > 0.0 else 0.0
        x[free] += alpha * d[free]
        res[free] -= alpha * Ax[free]
        rmax = comm.max(float(np.abs(res).max(initial=0.0)))
        if rmax <= tol:
            break
        z = inv * res
        rz_new = comm.sum(float((res * z).sum()))
        beta = rz_new / rz if rz > 0.0 else 0.0
        rz = rz_new
        d = z + beta * d
    return it


def close_pair_vectors_across(comm, exchange, owned, pi, pj, A, r, fixed, mu0=None,
                              rtol=1e-15, maxiter=5000, walls=None):
    """``close_pair_vectors`` on this rank's rows: ``owned`` (n,) marks the rows it solves
    for, ``exchange(a)`` copies the owners' rows into the halo rows of an (n, k) array in
    place; ``walls`` = (wi, wA) the weak-wall vectors of the rank's points. A is corrected in
    place for every local pair. Returns (mu (n, dim), iterations, max over all ranks of
    |sum_j A'_ij (+ A'_k)| over owned free rows)."""
    n, dim = r.shape
    phi, diag, walls = closure_weights(pi, pj, A, n, dim, walls)
    if walls is not None:
        wi, wA, wa, wn, wdiag = walls
    has_walls = comm.any(walls is not None)
    fixed = fixed | (diag == 0.0)
    free = ~fixed & owned
    b = np.where(free[:, None], -r, 0.0)
    if not comm.any(bool((fixed & (diag > 0.0) & owned).any())):
        count = comm.sum(float(free.sum()))  # singular: project out the null directions
        if not has_walls:
            b[free] -= comm.sum(b[free].sum(axis=0)) / count
        else:
            M = np.zeros((dim, dim))
            if walls is not None:
                mine = owned[wi]
                M = np.einsum("k,ka,kb->ab", wa[mine], wn[mine], wn[mine])
            lam, vec = np.linalg.eigh(np.asarray(comm.sum(M)).reshape(dim, dim))
            for e in vec.T[lam <= 1e-12 * lam.max()]:
                b[free] -= np.outer(comm.sum(float((b[free] @ e).sum())) / count, e)
    mu = np.zeros((n, dim)) if mu0 is None else np.array(mu0, dtype=np.float64)
    mu[fixed] = 0.0
    tol = rtol * float(comm.max(phi.max() if phi.size else 0.0) or 1.0)
    if not has_walls:
        inv = np.where(free, 1.0 / np.where(diag > 0.0, diag, 1.0), 0.0)[:, None]
        apply = lambda x, out: weighted_laplacian(pi, pj, phi, x, fixed, out)  # noqa: E731
        itmax = 0
        for c in range(dim):
            x = np.ascontiguousarray(mu[:, c:c + 1])
            itmax = max(itmax, _cg(comm, exchange, apply, b[:, c:c + 1], x, inv, free, tol,
                                   maxiter))
            mu[:, c] = x[:, 0]
    else:
        full = diag[:, None] + (wdiag if walls is not None else 0.0)
        inv = np.where(free[:, None], 1.0 / np.where(full > 0.0, full, 1.0), 0.0)
        if walls is None:
            wi, wa, wn = np.zeros(0, np.int64), np.zeros(0), np.zeros((0, dim))
        apply = lambda x, out: _walls_apply(pi, pj, phi, wi, wa, wn, x, fixed, out)  # noqa: E731
        itmax = _cg(comm, exchange, apply, b, mu, inv, free, tol, maxiter)
    mu[~owned & ~fixed] = 0.0
    exchange(mu)
    mu[fixed] = 0.0
    dA = phi[:, None] * (mu[pi] - mu[pj])
    A += dA
    closed = r.copy()
    np.add.at(closed, pi, dA)
    np.add.at(closed, pj, -dA)
    if walls is not None:
        np.add.at(closed, wi, corrected_wall_vectors(wi, wA, mu) - wA)
    return mu, itmax, float(comm.max(float(np.abs(closed[free]).max(initial=0.0))))
