"""The pair vectors A_ij of particle pairs and what they fix: the particle family's pair
geometry (seed §3.2-3.3), for the SPH-ALE scheme and any pair with a particle end.

With a_ij = grad_i W(x_i - x_j, h_i), d = x_i - x_j (minimum image), B_i = E_i^{-1}
(``hybrid.particles.operators``; B = I unless renormalized):

    A_ij = w_i w_j (B_i a_ij - B_j a_ji)        A_ji = -A_ij

(constant_h: a_ij = -a_ji, A_ij = 2 w_i w_j a_ij), optionally closed by the free-stream
multipliers mu of ``hybrid.pairs.closure``, A_ij + |A_ij| (mu_i - mu_j). From them: the sums
r_i = sum_j A_ij (``pair_vector_sums``) and the centroids of the cells the pair faces bound
(``cell_centroids``). The per-pair helpers work on scalars with the kernel constants of row
i hoisted (ihi = 1/h_i, sci = _kscale(h_i, dim, kid, 1)).
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from hybrid.parallel import threaded
from hybrid.particles.kernels import _fprime, _kscale, dw
from hybrid.particles.neighbours import pair_offset
from hybrid.rowloads import block3, row3


@threaded(cache=True)
def pair_area_vectors(h, w, dx, r, pi, pj, kid, B, renormalize, A):
    """A[p] = w_i w_j (B_i a_ij - B_j a_ji) (B = I unless ``renormalize``), with
    a_ij = dW/dr(r, h_i) dx/r, a_ji = -dW/dr(r, h_j) dx/r, dx = x_i - x_j (minimum image)."""
    npairs, dim = dx.shape
    for p in prange(npairs):
        i = pi[p]
        j = pj[p]
        rp = r[p]
        ci = 0.0
        cj = 0.0
        if rp > 0.0:
            ci = dw(rp, h[i], dim, kid) / rp
            cj = -dw(rp, h[j], dim, kid) / rp
        ww = w[i] * w[j]
        if renormalize:
            for a in range(dim):
                s = 0.0
                for b in range(dim):
                    s += (B[i, a, b] * ci - B[j, a, b] * cj) * dx[p, b]
                A[p, a] = ww * s
        else:
            for a in range(dim):
                A[p, a] = ww * (ci - cj) * dx[p, a]


@njit(cache=True, inline="always")
def _area(h, w, i, j, dim, kid, B, renormalize, d0, d1, d2, r, ihi, sci):
    """(A0, A1, A2) = w_i w_j (B_i a_ij - B_j a_ji) for the pair (i, j) at d = x_i - x_j,
    r = |d| (padded with zeros to 3 components); ihi = 1/h_i and sci = _kscale(h_i, ., 1)
    are the row's constants. B holds every particle's matrix (I unless ``renormalize``);
    every array element is read before the first branch (``hybrid.rowloads``)."""
    hi = h[i]
    hj = h[j]
    ww = w[i] * w[j]
    Bi00, Bi01, Bi02, Bi10, Bi11, Bi12, Bi20, Bi21, Bi22 = block3(B, i)
    Bj00, Bj01, Bj02, Bj10, Bj11, Bj12, Bj20, Bj21, Bj22 = block3(B, j)
    ci = 0.0
    cj = 0.0
    if r > 0.0:
        ci = sci * _fprime(r * ihi, dim, kid) / r
        if hj == hi:
            cj = -ci
        else:
            cj = -_kscale(hj, dim, kid, 1) * _fprime(r / hj, dim, kid) / r
    if not renormalize:
        f = ww * (ci - cj)
        return f * d0, f * d1, f * d2
    if dim == 1:
        return ww * (Bi00 * ci - Bj00 * cj) * d0, 0.0, 0.0
    if dim == 2:
        A0 = ((Bi00 * ci - Bj00 * cj) * d0 + (Bi01 * ci - Bj01 * cj) * d1)
        A1 = ((Bi10 * ci - Bj10 * cj) * d0 + (Bi11 * ci - Bj11 * cj) * d1)
        return ww * A0, ww * A1, 0.0
    A0 = ((Bi00 * ci - Bj00 * cj) * d0 + (Bi01 * ci - Bj01 * cj) * d1
          + (Bi02 * ci - Bj02 * cj) * d2)
    A1 = ((Bi10 * ci - Bj10 * cj) * d0 + (Bi11 * ci - Bj11 * cj) * d1
          + (Bi12 * ci - Bj12 * cj) * d2)
    A2 = ((Bi20 * ci - Bj20 * cj) * d0 + (Bi21 * ci - Bj21 * cj) * d1
          + (Bi22 * ci - Bj22 * cj) * d2)
    return ww * A0, ww * A1, ww * A2


@njit(cache=True, inline="always")
def pair_area(x, h, w, i, j, period, dim, kid, B, renormalize, mu, corrected, ihi, sci):
    """(d0, d1, d2, A0, A1, A2): d = x_i - x_j (minimum image) and the pair vector A_ij of
    ``_area``, plus the closure |A_ij| (mu_i - mu_j) if ``corrected`` (else mu may be a
    single row: its row 0 is read and discarded, no read in a branch, ``hybrid.rowloads``)."""
    # row 0 unless corrected; a product, not ``i if corrected else 0``: in a parfor the
    # prange index is unsigned, and unsigned | signed unify to float64
    mi0, mi1, mi2 = row3(mu, i * corrected)
    mj0, mj1, mj2 = row3(mu, j * corrected)
    d0, d1, d2, r2 = pair_offset(x, i, j, period)
    A0, A1, A2 = _area(h, w, i, j, dim, kid, B, renormalize, d0, d1, d2, np.sqrt(r2), ihi, sci)
    if corrected:
        ar = np.sqrt(A0 * A0 + A1 * A1 + A2 * A2)
        A0 += ar * (mi0 - mj0)
        if dim > 1:
            A1 += ar * (mi1 - mj1)
        if dim > 2:
            A2 += ar * (mi2 - mj2)
    return d0, d1, d2, A0, A1, A2


@threaded(cache=True)
def pair_vector_sums(x, h, w, off, idx, period, kid, B, renormalize, out):
    """out[i] = sum_j A_ij over the whole (symmetric) neighbour list, a race-free gather."""
    n, dim = x.shape
    nomu = np.zeros((1, 3))  # no closure here
    for i in prange(n):
        ihi = 1.0 / h[i]
        sci = _kscale(h[i], dim, kid, 1)
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        for e in range(off[i], off[i + 1]):
            j = idx[e]
            _, _, _, A0, A1, A2 = pair_area(x, h, w, i, j, period, dim, kid, B, renormalize,
                                            nomu, False, ihi, sci)
            s0 += A0
            s1 += A1
            s2 += A2
        out[i, 0] = s0
        if dim > 1:
            out[i, 1] = s1
        if dim > 2:
            out[i, 2] = s2


@threaded(cache=True)
def cell_centroids(x, h, w, off, idx, period, kid, B, renormalize, mu, corrected, out, vol_out):
    """out[i] = c_i, the offset from x_i of the centroid of particle i's cell: the cell that
    the pair faces bound (face j: vector area A_ij at the pair midpoint, offset
    delta_ij = (x_j - x_i)/2), decomposed into the cones from x_i to the faces (volume
    A_ij . delta_ij / d, centroid x_i + d/(d+1) delta_ij):

        c_i = sum_j (A_ij . delta_ij) delta_ij / ((d + 1) w^A_i),  w^A_i = sum_j A_ij . delta_ij / d

    (w^A_i = w_i and c_i = 0 on a lattice; 1D: the centroid (x_{i-1} + 2 x_i + x_{i+1})/4 of
    [midpoint(i-1, i), midpoint(i, i+1)]). A gather over the symmetric list, race-free."""
    n, dim = x.shape
    for i in prange(n):
        ihi = 1.0 / h[i]
        sci = _kscale(h[i], dim, kid, 1)
        m0 = 0.0
        m1 = 0.0
        m2 = 0.0
        vol = 0.0
        for e in range(off[i], off[i + 1]):
            j = idx[e]
            d0, d1, d2, A0, A1, A2 = pair_area(x, h, w, i, j, period, dim, kid, B,
                                               renormalize, mu, corrected, ihi, sci)
            sa = -0.5 * (A0 * d0 + A1 * d1 + A2 * d2)  # A_ij . delta_ij, delta_ij = -d/2
            vol += sa
            m0 -= 0.5 * sa * d0
            m1 -= 0.5 * sa * d1
            m2 -= 0.5 * sa * d2
        vol /= dim
        vol_out[i] = vol
        f = 1.0 / ((dim + 1.0) * vol) if vol > 0.0 else 0.0
        out[i, 0] = m0 * f
        if dim > 1:
            out[i, 1] = m1 * f
        if dim > 2:
            out[i, 2] = m2 * f


@threaded(cache=True)
def centroid_terms(grad, cen, out):
    """out[i, v] = 2 grad W_iv . c_i (the pair increments' shift from x_i to the centroid)."""
    n, nvar, dim = grad.shape
    for i in prange(n):
        for v in range(nvar):
            s = 0.0
            for a in range(dim):
                s += grad[i, v, a] * cen[i, a]
            out[i, v] = 2.0 * s
