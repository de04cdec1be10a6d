"""The free-stream closure of a pair graph: corrected pair vectors whose sums vanish per point.

On a disordered point set r_i = sum_j A_ij != 0, so a uniform state sees the rate -F . r_i.
The antisymmetric correction A'_ij = A_ij + |A_ij| (mu_i - mu_j) of least |A|^-1-weighted
norm that closes every sum (sum_j A'_ij = 0) has its multipliers mu (N, dim) solve the
graph-Laplacian system L mu = -r, (L mu)_i = sum_j |A_ij| (mu_i - mu_j)
(``close_pair_vectors``). Any family of pairs over any points (particles, cells and
particles together) closes this way; points marked ``fixed`` keep mu = 0 and absorb the
residual (frozen buffers, points whose pair vectors are exact already).

Weak-wall vectors A_k of point i (``walls``) are corrected along their own normal only,
A'_k = A_k + |A_k| (mu_i . n_k) n_k, so that they stay normal to the wall (a stream along a
wall sees no flux through it) while every sum closes, sum_j A'_ij + sum_k A'_k = 0: the
multipliers solve (L + D) mu = -r, (D mu)_i = sum_k |A_k| (n_k . mu_i) n_k, all components
at once (``_closure_cg_walls``).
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


@njit(cache=True)
def _walls_apply(pi, pj, phi, wi, wa, wn, x, fixed, out):
    """out = (L + D) x: the weighted Laplacian of every component plus, for each wall
    entry k of point wi[k], wa[k] (n_k . x_i) n_k; rows of ``fixed`` are 0."""
    weighted_laplacian(pi, pj, phi, x, fixed, out)
    dim = x.shape[1]
    for k in range(wi.shape[0]):
        i = wi[k]
        if fixed[i]:
            continue
        s = 0.0
        for d in range(dim):
            s += wn[k, d] * x[i, d]
        s *= wa[k]
        for d in range(dim):
            out[i, d] += s * wn[k, d]


@njit(cache=True)
def _closure_cg_walls(pi, pj, phi, wi, wa, wn, b, fixed, inv, tol, maxiter, mu):
    """Jacobi-preconditioned CG for (L + D) mu = b (``_walls_apply``), all components at
    once, from mu (in place), until max |b - (L + D) mu| <= tol or ``maxiter`` iterations.
    Returns the iteration count."""
    n, dim = b.shape
    Ax = np.empty((n, dim))
    res = np.empty((n, dim))
    z = np.empty((n, dim))
    d = np.empty((n, dim))
    _walls_apply(pi, pj, phi, wi, wa, wn, mu, fixed, Ax)
    rmax = 0.0
    for i in range(n):
        for c in range(dim):
            res[i, c] = b[i, c] - Ax[i, c]
            rmax = max(rmax, abs(res[i, c]))
    it = 0
    if rmax <= tol:
        return it
    rz = 0.0
    for i in range(n):
        for c in range(dim):
            z[i, c] = inv[i, c] * res[i, c]
            d[i, c] = z[i, c]
            rz += res[i, c] * z[i, c]
    while it < maxiter:
        it += 1
        _walls_apply(pi, pj, phi, wi, wa, wn, d, fixed, Ax)
        dAd = 0.0
        for i in range(n):
            for c in range(dim):
                dAd += d[i, c] * Ax[i, c]
        alpha = rz / dAd if dAd > 0.0 else 0.0
        rmax = 0.0
        for i in range(n):
            for c in range(dim):
                mu[i, c] += alpha * d[i, c]
                res[i, c] -= alpha * Ax[i, c]
                rmax = max(rmax, abs(res[i, c]))
        if rmax <= tol:
            break
        rz_new = 0.0
        for i in range(n):
            for c in range(dim):
                z[i, c] = inv[i, c] * res[i, c]
                rz_new += res[i, c] * z[i, c]
        beta = rz_new / rz if rz > 0.0 else 0.0
        rz = rz_new
        for i in range(n):
            for c in range(dim):
                d[i, c] = z[i, c] + beta * d[i, c]
    return it


def corrected_wall_vectors(wi, wA, mu):
    """A'_k = A_k + |A_k| (mu_i . n_k) n_k (the wall vectors of ``close_pair_vectors``)."""
    a = np.sqrt((wA * wA).sum(axis=1))
    n = wA / np.where(a > 0.0, a, 1.0)[:, None]
    return wA + (a * (mu[wi] * n).sum(axis=1))[:, None] * n


def closure_weights(pi, pj, A, n, dim, walls=None):
    """(phi, diag, walls) of the closure system over n points: phi_ij = |A_ij|, the diagonal
    of L, diag_i = sum_j phi_ij (n,), and with weak-wall vectors ``walls`` = (wi, wA):
    (wi, wA, |A_k|, n_k = A_k / |A_k|, the diagonal of D (n, dim)), else None."""
    phi = np.sqrt((A * A).sum(axis=1))
    diag = np.zeros(n)
    np.add.at(diag, pi, phi)
    np.add.at(diag, pj, phi)
    if walls is None or not walls[0].size:
        return phi, diag, None
    wi, wA = walls
    wa = np.sqrt((wA * wA).sum(axis=1))
    wn = np.ascontiguousarray(wA / np.where(wa > 0.0, wa, 1.0)[:, None])
    wdiag = np.zeros((n, dim))
    np.add.at(wdiag, wi, wa[:, None] * wn * wn)
    return phi, diag, (wi, wA, wa, wn, wdiag)


def close_pair_vectors(pi, pj, A, r, fixed, mu0=None, rtol=1e-15, maxiter=5000, walls=None):
    """Free-stream correction of the pair vectors (in place): A_ij <- A_ij + |A_ij| (mu_i - mu_j).

    The vectors mu (N, dim) solve L mu = -r, (L mu)_i = sum_j |A_ij| (mu_i - mu_j), with
    r_i = sum_j A_ij, so that every non-fixed particle's pair vectors close,
    sum_j A'_ij = 0 (to the solver tolerance), while A'_ji = -A'_ij still holds. It is the
    correction of least |A|^-1-weighted norm sum_ij |c_ij|^2 / |A_ij| meeting the closure
    constraints (Lagrange multipliers mu). ``fixed`` particles (frozen buffers) keep mu = 0
    and absorb the residual. Jacobi-preconditioned conjugate gradients from ``mu0``
    (warm start), per component, until max_i |sum_j A'_ij| <= rtol max |A_ij|.
    ``walls`` = (wi, wA): weak-wall vectors wA[k] of point wi[k], already summed into r,
    corrected along their normals (module docstring; their corrected values:
    ``corrected_wall_vectors``).
    Returns (mu, iterations, final max |sum_j A'_ij (+ A'_k)| over non-fixed particles).
    """
    n, dim = r.shape
    phi, diag, walls = closure_weights(pi, pj, A, n, dim, walls)
    diag = diag[:, None]
    if walls is not None:
        wi, wA, wa, wn, wdiag = walls
    # a node without a pair of non-zero |A| has nothing to correct: it counts as fixed
    fixed = fixed | (diag[:, 0] == 0.0)
    free = ~fixed
    b = -r.copy()
    b[fixed] = 0.0
    linked = diag[:, 0] > 0.0
    if not (fixed & linked).any():
        # no fixed end in any pair (periodic, a closed container): L + D is singular on the
        # free nodes along the constants m with D m = 0 (every m without walls), its range
        # orthogonal to them
        if walls is None:
            b[free] -= b[free].mean(axis=0)
        else:
            lam, vec = np.linalg.eigh(np.einsum("k,ka,kb->ab", wa, wn, wn))
            for e in vec.T[lam <= 1e-12 * lam.max()]:
                b[free] -= np.outer(b[free] @ e / free.sum(), e)
    mu = np.zeros((n, dim)) if mu0 is None else np.array(mu0, dtype=np.float64)
    mu[fixed] = 0.0
    tol = rtol * (phi.max() if phi.size else 1.0)
    if walls is None:
        inv = np.where(free[:, None], 1.0 / np.where(diag > 0.0, diag, 1.0), 0.0)
        it = _closure_cg(pi, pj, phi, b, fixed, inv, tol, maxiter, mu)
    else:
        full = diag + wdiag
        inv = np.where(free[:, None], 1.0 / np.where(full > 0.0, full, 1.0), 0.0)
        it = _closure_cg_walls(pi, pj, phi, wi, wa, wn, b, fixed, inv, tol, maxiter, mu)
    dA = phi[:, None] * (mu[pi] - mu[pj])
    A += dA
    closed = r.copy()  # r_i + sum_j (A'_ij - A_ij) (+ A'_k - A_k): what is left open
    scatter_pair_fluxes(pi, pj, -dA, closed, n)
    if walls is not None:
        np.add.at(closed, wi, corrected_wall_vectors(wi, wA, mu) - wA)
    return mu, it, float(np.abs(closed[free]).max(initial=0.0))
