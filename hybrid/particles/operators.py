"""Particle approximation operators (seed §2.1, §3.1-§3.3).

Particles i have positions x_i (N, dim), volumes w_i (N,) and smoothing lengths h_i (N,)
(constant h: all equal). With the gather kernel gradient (seed §2.4, §3.2)

    a_ij = grad_{x_i} W(x_i - x_j, h_i) = dW/dr(r_ij, h_i) (x_i - x_j) / r_ij,   r_ij = |x_i - x_j|

(minimum image in periodic boxes; a_ij points from i towards j since dW/dr <= 0, and
a_ji = -dW/dr(r_ij, h_j) (x_i - x_j)/r_ij, so a_ji = -a_ij only when h_i = h_j):

    Pi^h f_i        = sum_j w_j f_j W(x_i - x_j, h_i)              (j = i included)   §2.1
    grad Pi^h f_i   = sum_j w_j f_j a_ij                                               §2.1
    D f_i           = sum_j w_j (f_j - f_i) B_i a_ij                                   (11), §3.3
    D* f_i          = sum_j w_j (f_i B_i a_ij - f_j B_j a_ji)                          §3.2, §3.3
    D*.F_i          = sum_j w_j (F_i . B_i a_ij - F_j . B_j a_ji)   (F_i a vector per particle)

with B_i = I (plain forms) or, renormalized (§3.3, Proposition 2),

    B_i = E_i^{-1},   E_i^{ab} = sum_j w_j a_ij^a (x_j - x_i)^b,   (B_i a)^a = sum_b B_i^{ab} a^b.

This index order is the one for which D(c.x) = B_i E_i c = c exactly (tested). For the radial
kernels here a_ij is parallel to x_i - x_j, so E_i is symmetric and the order is immaterial;
it would matter for an anisotropic kernel. D* is the adjoint: (D* F, g)_h = -(F, D g)_h with
(f, g)_h = sum_i w_i f_i g_i (§3.1); D f = 0 for constant f in every form, so the scheme
d(w_i Phi_i)/dt + w_i D*F_i = w_i S_i (eq. (10)) is conservative.

Sums over j run over the neighbour list (self excluded; a_ii = 0). D needs j with
r_ij < support h_i (gather list); D* and the pair vectors also need r_ij < support h_j, so
they require a *symmetric* neighbour list (|x_i - x_j| < support max(h_i, h_j)) unless h is
constant. Build the list with radius ``support * h``.

From sums to pairs. Group the terms of w_i D*.F_i by unordered pair {i, j}, i < j:

    w_i D*.F_i = sum_{j ~ i} G_ij,    G_ij = F_i . P_ij - F_j . Q_ij,
    P_ij = w_i w_j B_i a_ij,          Q_ij = w_i w_j B_j a_ji,

and G_ji = -G_ij (P_ji = Q_ij), so each pair is one antisymmetric exchange:
d(w_i Phi_i)/dt -= G_ij, d(w_j Phi_j)/dt += G_ij, exactly ``hybrid.pairs``' convention. The
pair area vector is

    A_ij = P_ij - Q_ij = w_i w_j (B_i a_ij - B_j a_ji),    A_ji = -A_ij,

(= 2 w_i w_j grad_i W(x_i - x_j, h) for constant h without renormalization, docs/method.md)
pointing from i to j. With the central flux g = (F_i + F_j).n/2 the pair flux |A| g =
(F_i + F_j)/2 . A_ij equals G_ij - (F_i - F_j)/2 . (P_ij + Q_ij): identical to D* when
P + Q = 0 (constant h, no renormalization), otherwise it differs by a term that vanishes
for constant F (both forms are conservative and consistent).
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from hybrid.errors import CaseError
from hybrid.pairs import PairSet
from hybrid.parallel import threaded
from hybrid.particles.kernels import _fprime, dw, get_kernel, w as kernel_w
from hybrid.particles.neighbours import Neighbours, min_image, pair_offset
from hybrid.rowloads import block3


# ---------------------------------------------------------------------------------------
# numba kernels (all loops over i are gather loops: race-free in parallel)


@njit(cache=True, inline="always")
def _disp(x, i, j, period):
    """(d_0, d_1, d_2, r) with d = x_i - x_j (minimum image, ``neighbours.pair_offset``)."""
    d0, d1, d2, r2 = pair_offset(x, i, j, period)
    return d0, d1, d2, np.sqrt(r2)


@njit(cache=True, inline="always")
def _gfac(r, h, dim, kid):
    """dW/dr(r, h) / r, so that grad_i W(x_i - x_j, h) = _gfac * (x_i - x_j); 0 at r = 0."""
    if r > 0.0:
        return dw(r, h, dim, kid) / r
    return 0.0


@njit(cache=True, inline="always")
def _gfac_h(r, ih, gn, dim, kid):
    """``_gfac(r, h)`` = C_d f'(r/h) / (h^(d+1) r) from ih = 1/h and gn = C_d / h^(d+1),
    which a row or a pass computes once (one division per pair, by r, instead of three)."""
    if r > 0.0:
        return gn * _fprime(r * ih, dim, kid) / r
    return 0.0


@threaded(cache=True)
def _interpolate(x, h, w, off, idx, period, kid, f, out):
    """out[i] = sum_j w_j f_j W(x_i - x_j, h_i), self term included (seed §2.1)."""
    n, dim = x.shape
    k = f.shape[1]
    for i in prange(n):
        W0 = w[i] * kernel_w(0.0, h[i], dim, kid)
        for v in range(k):
            out[i, v] = W0 * f[i, v]
        for e in range(off[i], off[i + 1]):
            j = idx[e]
            r = _disp(x, i, j, period)[3]
            c = w[j] * kernel_w(r, h[i], dim, kid)
            for v in range(k):
                out[i, v] += c * f[j, v]


@threaded(cache=True)
def _grad_interpolant(x, h, w, off, idx, period, kid, f, out):
    """out[i, v, :] = sum_j w_j f_j a_ij (seed §2.1)."""
    n, dim = x.shape
    k = f.shape[1]
    for i in prange(n):
        for v in range(k):
            for a in range(dim):
                out[i, v, a] = 0.0
        for e in range(off[i], off[i + 1]):
            j = idx[e]
            d0, d1, d2, r = _disp(x, i, j, period)
            c = w[j] * _gfac(r, h[i], dim, kid)
            for v in range(k):
                cf = c * f[j, v]
                out[i, v, 0] += cf * d0
                if dim > 1:
                    out[i, v, 1] += cf * d1
                if dim > 2:
                    out[i, v, 2] += cf * d2


@threaded(cache=True)
def _renormalization_matrix(x, h, w, off, idx, period, kid, E):
    """E[i, a, b] = sum_j w_j a_ij^a (x_j - x_i)^b (seed §3.3, Proposition 2)."""
    n, dim = x.shape
    for i in prange(n):
        for a in range(dim):
            for b in range(dim):
                E[i, a, b] = 0.0
        dd = np.empty(3)
        for e in range(off[i], off[i + 1]):
            j = idx[e]
            d0, d1, d2, r = _disp(x, i, j, period)
            c = w[j] * _gfac(r, h[i], dim, kid)
            dd[0] = d0
            dd[1] = d1
            dd[2] = d2
            for a in range(dim):
                ca = c * dd[a]  # a_ij^a
                for b in range(dim):
                    E[i, a, b] -= ca * dd[b]  # (x_j - x_i)^b = -d^b


@threaded(cache=True)
def _invert(E, B, det_min, singular):
    """B[i] = E[i]^{-1} by cofactors (dim <= 3); B[i] = I and singular[i] = True if |det| < det_min."""
    n, dim, _ = E.shape
    for i in prange(n):
        e = E[i]
        if dim == 1:
            det = e[0, 0]
        elif dim == 2:
            det = e[0, 0] * e[1, 1] - e[0, 1] * e[1, 0]
        else:
            det = (e[0, 0] * (e[1, 1] * e[2, 2] - e[1, 2] * e[2, 1])
                   - e[0, 1] * (e[1, 0] * e[2, 2] - e[1, 2] * e[2, 0])
                   + e[0, 2] * (e[1, 0] * e[2, 1] - e[1, 1] * e[2, 0]))
        singular[i] = not (abs(det) >= det_min)
        if singular[i]:
            for a in range(dim):
                for b in range(dim):
                    B[i, a, b] = 1.0 if a == b else 0.0
            continue
        if dim == 1:
            B[i, 0, 0] = 1.0 / det
        elif dim == 2:
            B[i, 0, 0] = e[1, 1] / det
            B[i, 0, 1] = -e[0, 1] / det
            B[i, 1, 0] = -e[1, 0] / det
            B[i, 1, 1] = e[0, 0] / det
        else:
            B[i, 0, 0] = (e[1, 1] * e[2, 2] - e[1, 2] * e[2, 1]) / det
            B[i, 0, 1] = (e[0, 2] * e[2, 1] - e[0, 1] * e[2, 2]) / det
            B[i, 0, 2] = (e[0, 1] * e[1, 2] - e[0, 2] * e[1, 1]) / det
            B[i, 1, 0] = (e[1, 2] * e[2, 0] - e[1, 0] * e[2, 2]) / det
            B[i, 1, 1] = (e[0, 0] * e[2, 2] - e[0, 2] * e[2, 0]) / det
            B[i, 1, 2] = (e[0, 2] * e[1, 0] - e[0, 0] * e[1, 2]) / det
            B[i, 2, 0] = (e[1, 0] * e[2, 1] - e[1, 1] * e[2, 0]) / det
            B[i, 2, 1] = (e[0, 1] * e[2, 0] - e[0, 0] * e[2, 1]) / det
            B[i, 2, 2] = (e[0, 0] * e[1, 1] - e[0, 1] * e[1, 0]) / det


@threaded(cache=True)
def _D(x, h, w, off, idx, period, kid, B, f, out):
    """out[i, v, :] = B_i sum_j w_j (f_jv - f_iv) a_ij (seed eq. (11), §3.3)."""
    n, dim = x.shape
    k = f.shape[1]
    for i in prange(n):
        g = np.zeros((k, 3))
        for e in range(off[i], off[i + 1]):
            j = idx[e]
            d0, d1, d2, r = _disp(x, i, j, period)
            c = w[j] * _gfac(r, h[i], dim, kid)
            for v in range(k):
                cf = c * (f[j, v] - f[i, v])
                g[v, 0] += cf * d0
                g[v, 1] += cf * d1
                g[v, 2] += cf * d2
        for v in range(k):
            for a in range(dim):
                s = 0.0
                for b in range(dim):
                    s += B[i, a, b] * g[v, b]
                out[i, v, a] = s


@njit(cache=True, inline="always")
def _Ba(B, i, c, d0, d1, d2, dim):
    """B_i (c d) as a 3-tuple (zeros beyond dim)."""
    B00, B01, B02, B10, B11, B12, B20, B21, B22 = block3(B, i)  # (``hybrid.rowloads``)
    b0 = c * (B00 * d0)
    b1 = 0.0
    b2 = 0.0
    if dim == 2:
        b0 = c * (B00 * d0 + B01 * d1)
        b1 = c * (B10 * d0 + B11 * d1)
    elif dim == 3:
        b0 = c * (B00 * d0 + B01 * d1 + B02 * d2)
        b1 = c * (B10 * d0 + B11 * d1 + B12 * d2)
        b2 = c * (B20 * d0 + B21 * d1 + B22 * d2)
    return b0, b1, b2


@threaded(cache=True)
def _Dstar(x, h, w, off, idx, period, kid, B, f, out):
    """out[i, v, :] = sum_j w_j (f_iv B_i a_ij - f_jv B_j a_ji) (seed §3.2, §3.3)."""
    n, dim = x.shape
    k = f.shape[1]
    for i in prange(n):
        s = np.zeros(3)  # sum_j w_j a_ij
        acc = np.zeros((k, 3))  # sum_j w_j f_j B_j a_ji
        for e in range(off[i], off[i + 1]):
            j = idx[e]
            d0, d1, d2, r = _disp(x, i, j, period)
            ci = w[j] * _gfac(r, h[i], dim, kid)
            s[0] += ci * d0
            s[1] += ci * d1
            s[2] += ci * d2
            # a_ji = -dW/dr(r, h_j)/r (x_i - x_j)
            b0, b1, b2 = _Ba(B, j, -w[j] * _gfac(r, h[j], dim, kid), d0, d1, d2, dim)
            for v in range(k):
                acc[v, 0] += f[j, v] * b0
                acc[v, 1] += f[j, v] * b1
                acc[v, 2] += f[j, v] * b2
        bs = _Ba(B, i, 1.0, s[0], s[1], s[2], dim)
        for v in range(k):
            for a in range(dim):
                out[i, v, a] = f[i, v] * bs[a] - acc[v, a]


@threaded(cache=True)
def _Dstar_div(x, h, w, off, idx, period, kid, B, F, out):
    """out[i, v] = sum_j w_j (F_iv . B_i a_ij - F_jv . B_j a_ji)  (weak divergence, eq. (10))."""
    n, dim = x.shape
    k = F.shape[1]
    for i in prange(n):
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        for v in range(k):
            out[i, v] = 0.0
        for e in range(off[i], off[i + 1]):
            j = idx[e]
            d0, d1, d2, r = _disp(x, i, j, period)
            ci = w[j] * _gfac(r, h[i], dim, kid)
            s0 += ci * d0
            s1 += ci * d1
            s2 += ci * d2
            b0, b1, b2 = _Ba(B, j, -w[j] * _gfac(r, h[j], dim, kid), d0, d1, d2, dim)
            for v in range(k):
                t = F[j, v, 0] * b0
                if dim > 1:
                    t += F[j, v, 1] * b1
                if dim > 2:
                    t += F[j, v, 2] * b2
                out[i, v] -= t
        bs = _Ba(B, i, 1.0, s0, s1, s2, dim)
        for v in range(k):
            t = F[i, v, 0] * bs[0]
            if dim > 1:
                t += F[i, v, 1] * bs[1]
            if dim > 2:
                t += F[i, v, 2] * bs[2]
            out[i, v] += t


@threaded(cache=True)
def _pair_vectors(x, h, w, pi, pj, period, kid, B, aij, aji, P, Q):
    """Per pair p = (i, j): a_ij, a_ji, P = w_i w_j B_i a_ij, Q = w_i w_j B_j a_ji."""
    dim = x.shape[1]
    for p in prange(pi.shape[0]):
        i = pi[p]
        j = pj[p]
        d0, d1, d2, r = _disp(x, i, j, period)
        ci = _gfac(r, h[i], dim, kid)
        cj = -_gfac(r, h[j], dim, kid)
        ww = w[i] * w[j]
        aij[p, 0] = ci * d0
        aji[p, 0] = cj * d0
        if dim > 1:
            aij[p, 1] = ci * d1
            aji[p, 1] = cj * d1
        if dim > 2:
            aij[p, 2] = ci * d2
            aji[p, 2] = cj * d2
        pb = _Ba(B, i, ww * ci, d0, d1, d2, dim)
        qb = _Ba(B, j, ww * cj, d0, d1, d2, dim)
        for a in range(dim):
            P[p, a] = pb[a]
            Q[p, a] = qb[a]


@threaded(cache=True)
def _midpoints(x, pi, pj, period, lo, xm):
    """xm[p] = x_i - (x_i - x_j)/2 (minimum image), wrapped into [lo, lo + L) on periodic axes."""
    dim = x.shape[1]
    for p in prange(pi.shape[0]):
        i = pi[p]
        j = pj[p]
        for a in range(dim):
            y = x[i, a] - 0.5 * min_image(x[i, a] - x[j, a], period[a])
            L = period[a]
            if L > 0.0 and (y < lo[a] or y >= lo[a] + L):
                y = lo[a] + (y - lo[a]) % L
            xm[p, a] = y


# ---------------------------------------------------------------------------------------
# Python API


class ParticleOperators:
    """The discrete operators of one particle configuration.

    x (N, dim), w (N,) volumes, h scalar or (N,) smoothing lengths, ``neighbours`` a CSR
    list from ``find_neighbours(x, support*h, box, mode)`` (symmetric mode needed for D*,
    pair vectors and variable h), ``kernel`` a name from ``KERNELS``, ``renormalize``
    selects B_i = E_i^{-1} (else B_i = I). Particles whose |det E_i| < ``det_min`` keep
    B_i = I (counted in ``n_singular``).

    Field shapes: a scalar field f is (N,) or (N, k) (k components); D f and D* f are
    (N, dim) or (N, k, dim); a vector field F for ``Dstar_div`` is (N, dim) or (N, k, dim).
    """

    def __init__(self, x, w, h, neighbours: Neighbours, kernel="cubic_spline",
                 renormalize=False, det_min=1e-10):
        self.x = np.ascontiguousarray(x, dtype=np.float64)
        n, dim = self.x.shape
        self.dim = dim
        self.w = np.ascontiguousarray(np.broadcast_to(np.asarray(w, np.float64), (n,)))
        h = np.asarray(h, dtype=np.float64)
        self.constant_h = h.ndim == 0 or bool(np.all(h == h.flat[0]))
        self.h = np.ascontiguousarray(np.broadcast_to(h, (n,)))
        if np.any(self.h <= 0.0):
            raise CaseError("smoothing length h must be > 0")
        if len(neighbours) != n:
            raise CaseError(f"neighbour list has {len(neighbours)} rows for {n} particles")
        self.nb = neighbours
        self.kernel = get_kernel(kernel)
        self.kid = self.kernel.kid
        self.period = np.ascontiguousarray(neighbours.period, dtype=np.float64)
        self.renormalize = bool(renormalize)
        self.E = None
        self.B = np.ascontiguousarray(np.broadcast_to(np.eye(dim), (n, dim, dim)))
        self.n_singular = 0
        if self.renormalize:
            self.E = np.empty((n, dim, dim))
            _renormalization_matrix(*self._geom(), self.E)
            self.B = np.empty((n, dim, dim))
            singular = np.empty(n, dtype=np.bool_)
            _invert(self.E, self.B, det_min, singular)
            self.n_singular = int(singular.sum())

    def _geom(self):
        return (self.x, self.h, self.w, self.nb.offsets, self.nb.index, self.period, self.kid)

    def _need_symmetric(self, what):
        if not self.constant_h and self.nb.mode != "symmetric":
            raise CaseError(f"{what} with variable h needs a symmetric neighbour list")

    @staticmethod
    def _scalar(f, n):
        f = np.asarray(f, dtype=np.float64)
        if f.shape[0] != n or f.ndim not in (1, 2):
            raise CaseError(f"field must have shape (N,) or (N, k) with N = {n}, got {f.shape}")
        return np.ascontiguousarray(f.reshape(n, -1)), f.ndim == 1

    def interpolate(self, f):
        """Pi^h f_i = sum_j w_j f_j W(x_i - x_j, h_i) (seed §2.1). (N,)/(N, k) -> same."""
        f2, flat = self._scalar(f, self.x.shape[0])
        out = np.empty_like(f2)
        _interpolate(*self._geom(), f2, out)
        return out[:, 0] if flat else out

    def grad_interpolant(self, f):
        """grad Pi^h f_i = sum_j w_j f_j a_ij (seed §2.1). (N,)/(N, k) -> (N, dim)/(N, k, dim)."""
        f2, flat = self._scalar(f, self.x.shape[0])
        out = np.empty((f2.shape[0], f2.shape[1], self.dim))
        _grad_interpolant(*self._geom(), f2, out)
        return out[:, 0] if flat else out

    def D(self, f):
        """D f_i = sum_j w_j (f_j - f_i) B_i a_ij (eq. (11), §3.3). (N,)/(N, k) -> (N, dim)/(N, k, dim)."""
        f2, flat = self._scalar(f, self.x.shape[0])
        out = np.empty((f2.shape[0], f2.shape[1], self.dim))
        _D(*self._geom(), self.B, f2, out)
        return out[:, 0] if flat else out

    def Dstar(self, f):
        """D* f_i = sum_j w_j (f_i B_i a_ij - f_j B_j a_ji) (§3.2, §3.3). (N,)/(N, k) -> (N, dim)/(N, k, dim)."""
        self._need_symmetric("D*")
        f2, flat = self._scalar(f, self.x.shape[0])
        out = np.empty((f2.shape[0], f2.shape[1], self.dim))
        _Dstar(*self._geom(), self.B, f2, out)
        return out[:, 0] if flat else out

    def Dstar_div(self, F):
        """D*.F_i = sum_j w_j (F_i . B_i a_ij - F_j . B_j a_ji), the weak divergence of eq. (10).

        F (N, dim) or (N, k, dim) -> (N,) or (N, k).
        """
        self._need_symmetric("D*")
        n, dim = self.x.shape
        F = np.asarray(F, dtype=np.float64)
        if F.shape[0] != n or F.shape[-1] != dim or F.ndim not in (2, 3):
            raise CaseError(f"vector field must have shape (N, dim) or (N, k, dim), got {F.shape}")
        F3 = np.ascontiguousarray(F.reshape(n, -1, dim))
        out = np.empty((n, F3.shape[1]))
        _Dstar_div(*self._geom(), self.B, F3, out)
        return out[:, 0] if F.ndim == 2 else out

    def inner(self, f, g):
        """(f, g)_h = sum_i w_i f_i . g_i (seed §3.1), summed over every trailing index."""
        f = np.asarray(f, dtype=np.float64)
        g = np.asarray(g, dtype=np.float64)
        return float(np.sum(self.w.reshape((-1,) + (1,) * (f.ndim - 1)) * f * g))

    def pair_vectors(self, i=None, j=None):
        """Per pair (default: the unique pairs i < j of the neighbour list):

        returns (i, j, a_ij, a_ji, P, Q), each (npairs,) or (npairs, dim), with
        P_ij = w_i w_j B_i a_ij, Q_ij = w_i w_j B_j a_ji, so that
        w_i D*.F_i = sum_{j ~ i} (F_i . P_ij - F_j . Q_ij) with P_ji = Q_ij.
        """
        self._need_symmetric("pair vectors")
        if i is None:
            i, j = self.nb.unique_pairs(self.x)[:2]
        i = np.ascontiguousarray(i, dtype=np.int64)
        j = np.ascontiguousarray(j, dtype=np.int64)
        m = i.shape[0]
        aij, aji = np.empty((m, self.dim)), np.empty((m, self.dim))
        P, Q = np.empty((m, self.dim)), np.empty((m, self.dim))
        _pair_vectors(self.x, self.h, self.w, i, j, self.period, self.kid, self.B,
                      aij, aji, P, Q)
        return i, j, aij, aji, P, Q

    def pair_set(self) -> PairSet:
        """Unique pairs i < j with A_ij = w_i w_j (B_i a_ij - B_j a_ji) (from i to j) and
        interface points at the pair midpoints x_i - (x_i - x_j)/2 (wrapped into periodic boxes).

        d(w_i U_i)/dt -= |A_ij| g(n_ij, ...) reproduces -w_i D*.F_i exactly for the central flux
        when h is constant and B = I; see the module docstring for the general case.
        """
        i, j, _, _, P, Q = self.pair_vectors()
        A = P - Q
        xm = np.empty_like(A)
        lo = self.nb.box.lo if self.nb.box is not None else np.zeros(self.dim)
        _midpoints(self.x, i, j, self.period, np.ascontiguousarray(lo, dtype=np.float64), xm)
        return PairSet(i=i, j=j, A=A, x=xm)
