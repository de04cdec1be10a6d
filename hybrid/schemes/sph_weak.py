"""Conservative SPH in (w Phi) variables: the classical conservative form (6)/(7) and the
weak-form schemes of seed §3.1-§3.3, for the Euler equations.

Lagrangian particles (dx_i/dt = v_i) carry the extensive state w_i Phi_i, Phi = (rho,
rho v, E), whose flux in the particle frame is F = (0, p I, p v) (seed §2.3). Every scheme
here is one antisymmetric exchange per pair {i, j}:

    d(w_i Phi_i)/dt = - sum_{j ~ i} (G_ij + V_ij),          G_ji = -G_ij, V_ji = -V_ij,

    G_ij = F_i . P_ij - F_j . Q_ij,   P_ij = w_i w_j B_i a_ij,   Q_ij = w_i w_j B_j a_ji,
    V_ij = Pi_ij . A_ij / 2,          A_ij = P_ij - Q_ij,

with a_ij = grad_i W(x_i - x_j, h_i) (``hybrid.particles.operators``), so that
sum_j G_ij = w_i D*.F_i exactly, and the symmetric viscous "flux"
Pi_ij = (0, q_ij I, q_ij (v_i + v_j)/2), q_ij = rho_i rho_j Pi^M_ij with Monaghan's Pi^M_ij
(``hybrid.schemes.sph_classical``). Mass has no flux: w_i rho_i = m_i is constant.

* ``sph-conservative``: constant h, B = I. Then Q_ij = -P_ij = -w_i w_j grad W_ij and the
  scheme is eq. (7): d(w_i Phi_i)/dt + w_i sum_j w_j (F_i + F_j + Pi_ij) grad W_ij = 0 (with
  Pi_ij grad W_ij = V_ij / (w_i w_j)); the viscous part equals Monaghan's.
* ``sph-weak``: variable h, B = I: eq. (10) with the D* of §3.2 (eq. (11) and its adjoint),
  d(w_i Phi_i)/dt + w_i D*(F)_i + viscosity = 0.
* ``sph-renormalized``: the same with B_i = E_i^{-1} (§3.3, Proposition 2), which makes D
  exact on linear functions.

All three conserve mass, momentum and energy to round-off by construction (``CONSERVATIVE``).

Volumes (``scheme.volumes``):

* ``geometry``: w_i = 1 / sum_j W(x_i - x_j, h_i) (gather volume, docs/particles.md), rho_i = m_i / w_i;
* ``mass``:     w_i = m_i / rho_i with the summation density rho_i = sum_j m_j W(x_i - x_j, h_i);
* ``integrated``: dw_i/dt = w_i (div v)_i with the scheme's own operator D (seed §2.1,
  docs/method.md), w_i(0) the lattice quadrature weight; with particles.smoothing = 'variable'
  the smoothing length is then h_i = eta w_i^(1/d) with this volume (explicit, any eta > 0),
  instead of the gather fixed point of the base (which needs eta^d > theta(0)).

Masses are m_i = rho_i(0) w_i(0) with w_i(0) the gather volume (``geometry``) or the lattice
quadrature weight (``mass``, ``integrated``), so that rho_i(0) is the initial density for
``geometry`` and ``integrated``.

Kernel shapes (``scheme.kernel_shape``, sph-weak and sph-renormalized, variable h):

* ``isotropic`` (default): W(x_i - x_j, h_i) as above.
* ``lagrangian``: each particle's kernel is an ellipsoid carried by the flow,

      W_i(d) = theta(s_ij / h_i) / h_i^d,   s_ij^2 = d . M_i d,   M_i = det(b_i)^(1/d) b_i^-1,

  b_i = F_i F_i^T with the deformation gradient integrated along the particle path,
  dF_i/dt = L_i F_i, F_i(0) = I, L_i = (D v)_i the renormalized velocity gradient (det M_i = 1:
  only the shape is taken from F; the size h_i is the same gather fixed point with s in place
  of r, so the volumes and neighbour counts are those of the isotropic scheme on the
  undeformed lattice). The axis ratio is capped at ``scheme.max_aspect`` (M_i <- M_i^k).
  a_ij = grad_i W_i(x_i - x_j) = (dW/ds)(s_ij, h_i) M_i d / s_ij replaces the isotropic gradient
  everywhere (E_i, D, D*, the pair exchange, which stays antisymmetric: conservation is kept),
  Monaghan's Pi_ij takes h_ij = mean of h_i |d| / s_ij (the kernel lengths along the bond) and
  the CFL the shortest axis h_i / sqrt(mu_max(M_i)). In 1D it is the isotropic scheme.

Why (seed §3.3, "8 neighbours in 2D"; ``hybrid.studies.sph.lattice_growth``): a Lagrangian
flow that compresses or expands one direction (planar shocks, rarefactions, contacts) leaves
an anisotropic lattice; an isotropic h set by the volume then has one neighbour ring at
q ~ 1.5 in the sparse direction when the target is ~8 neighbours. E_i^{yy} drops (B_i^{yy}
= 2.2 at 2.1x compression, B^{xx} = 4.0 at 2.35x expansion) and the zeroth-order part of
the conservative renormalized D* (sum_j A_ij != 0: a uniform pressure pushes the particles)
becomes anti-restoring for the shear of neighbouring rows: the linearized semi-discrete
operator of a uniform state at rest has real eigenvalues 1.83 c/Delta (compressed 2.1x) and
3.16 c/Delta (expanded 2.35x), Delta the mean spacing: growth from round-off within ~100
steps (planar Sod, 200 x 16: 1.34x per step at the contact). The Lagrangian shape maps the
deformed lattice back to the square one in kernel coordinates: 0.47 and 0.50 c/Delta, near
the undeformed lattice's 0.30 (standard scheme with ~25 neighbours: 0.07 - 0.25), ~8
neighbours and B_i = I again.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from hybrid.errors import CaseError
from hybrid.io.params import NUMBER, Param, one_of
from hybrid.parallel import threaded
from hybrid.particles.kernels import (_fboth, _hpow, _profile, norm, support_factor, theta,
                                     w as kernel_w)
from hybrid.particles.neighbours import ROW_BLOCKS, Neighbours, longest_row, pair_offset
from hybrid.particles.operators import _Ba, _gfac, _gfac_h, _invert
from hybrid.physics.euler import cons_to_prim_array
from hybrid.rowloads import block3, row3
from hybrid.schemes.particle_base import Geometry
from hybrid.schemes.sph_classical import (
    VISCOSITY_PARAMS,
    Derived,
    LagrangianSPH,
    monaghan_pi,
    require_constant_h,
    summation_density,
)

VOLUMES = ("geometry", "mass", "integrated")
SHAPES = ("isotropic", "lagrangian")


@njit(cache=True, inline="always")
def _pressure_pair(p, v, i, j, P0, P1, P2, Q0, Q1, Q2, dim):
    """G_ij = F_i.P_ij - F_j.Q_ij with F = (0, p I, p v): (momentum components, energy)."""
    vi0, vi1, vi2 = row3(v, i)  # every read before a branch (``hybrid.rowloads``)
    vj0, vj1, vj2 = row3(v, j)
    pi = p[i]
    pj = p[j]
    vP = vi0 * P0
    vQ = vj0 * Q0
    if dim > 1:
        vP += vi1 * P1
        vQ += vj1 * Q1
    if dim > 2:
        vP += vi2 * P2
        vQ += vj2 * Q2
    return (pi * P0 - pj * Q0, pi * P1 - pj * Q1, pi * P2 - pj * Q2, pi * vP - pj * vQ)


@njit(cache=True, inline="always")
def _store_rates(dU, i, m0, m1, m2, en, dim):
    """dU[i] <- (0, m, en): the mass rate is zero (masses are constant). No branch
    (``hybrid.rowloads``): the components beyond dim go to the energy's column first, and
    the energy, written last, overwrites them."""
    e = dim + 1
    dU[i, 0] = 0.0
    dU[i, 1] = m0
    dU[i, min(2, e)] = m1
    dU[i, min(3, e)] = m2
    dU[i, e] = en


@njit(cache=True, inline="always")
def _viscous_pair(Pi, rho, v, i, j, P0, P1, P2, Q0, Q1, Q2, dim, g0, g1, g2, ge):
    """Monaghan's Pi_ij added to the pair exchange: g += q A, ge += q vbar_ij . A with
    q = rho_i rho_j Pi_ij / 2, A = P_ij - Q_ij, vbar_ij = (v_i + v_j) / 2."""
    vi0, vi1, vi2 = row3(v, i)  # every read before a branch (``hybrid.rowloads``)
    vj0, vj1, vj2 = row3(v, j)
    q = 0.5 * (rho[i] * rho[j] * Pi)
    A0 = P0 - Q0
    A1 = P1 - Q1
    A2 = P2 - Q2
    vA = (0.5 * (vi0 + vj0)) * A0
    if dim > 1:
        vA += (0.5 * (vi1 + vj1)) * A1
    if dim > 2:
        vA += (0.5 * (vi2 + vj2)) * A2
    return g0 + q * A0, g1 + q * A1, g2 + q * A2, ge + q * vA


@threaded(cache=True)
def weak_rates(x, h, w, B, rho, v, p, c, off, idx, period, kid, alpha, beta, eps, dU):
    """dU_i = -sum_j (G_ij + V_ij) (module docstring); a gather loop over i in which each
    pair term is computed so that the one seen from j is its exact negative."""
    n, dim = x.shape
    sf = support_factor(kid)
    for i in prange(n):
        m0 = 0.0
        m1 = 0.0
        m2 = 0.0
        en = 0.0
        for e in range(off[i], off[i + 1]):
            j = idx[e]
            d0, d1, d2, r2 = pair_offset(x, i, j, period)
            R = sf * max(h[i], h[j])
            if r2 >= R * R:  # beyond both supports (candidate lists)
                continue
            r = np.sqrt(r2)
            ci = _gfac(r, h[i], dim, kid)
            cj = -_gfac(r, h[j], dim, kid)
            if ci == 0.0 and cj == 0.0:
                continue
            ww = w[i] * w[j]
            P0, P1, P2 = _Ba(B, i, ww * ci, d0, d1, d2, dim)
            Q0, Q1, Q2 = _Ba(B, j, ww * cj, d0, d1, d2, dim)
            # G_ij = F_i.P_ij - F_j.Q_ij, F = (0, p I, p v)
            g0, g1, g2, ge = _pressure_pair(p, v, i, j, P0, P1, P2, Q0, Q1, Q2, dim)
            Pi = monaghan_pi(x, v, h, rho, c, i, j, d0, d1, d2, r2, alpha, beta, eps)
            if Pi != 0.0:
                g0, g1, g2, ge = _viscous_pair(Pi, rho, v, i, j, P0, P1, P2, Q0, Q1, Q2, dim,
                                               g0, g1, g2, ge)
            m0 -= g0
            m1 -= g1
            m2 -= g2
            en -= ge
        _store_rates(dU, i, m0, m1, m2, en, dim)


# ---------------------------------------------------------------------------------------
# shaped (anisotropic) kernels: W_i(d) = theta(s_i / h_i) / h_i^dim, s_i^2 = d.M_i.d


@njit(cache=True, inline="always")
def _Md(M, i, d0, d1, d2, dim):
    """M_i d (padded with zeros)."""
    M00, M01, M02, M10, M11, M12, M20, M21, M22 = block3(M, i)  # (``hybrid.rowloads``)
    m0 = M00 * d0
    m1 = 0.0
    m2 = 0.0
    if dim > 1:
        m0 += M01 * d1
        m1 = M10 * d0 + M11 * d1
    if dim > 2:
        m0 += M02 * d2
        m1 += M12 * d2
        m2 = M20 * d0 + M21 * d1 + M22 * d2
    return m0, m1, m2


@njit(cache=True, inline="always")
def _metric_norm(M, i, d0, d1, d2, dim):
    """(s, M_i d) with s = sqrt(d.M_i.d), the kernel distance of d seen from particle i."""
    m0, m1, m2 = _Md(M, i, d0, d1, d2, dim)
    s2 = m0 * d0 + m1 * d1 + m2 * d2
    return np.sqrt(max(s2, 0.0)), m0, m1, m2


@njit(cache=True, inline="always")
def _S_rho_shaped(r, jj, m, i, h, dim, kid, support, C):
    """(S(h), dS/dh, t): S = theta(0) + sum_m theta(r_m/h), dS/dh = sum_m -theta'(q_m) q_m / h
    and, in the same pass, t = m_i theta(0) + sum_m m_j theta(r_m / h), the mass-weighted sum
    of the summation density h^dim rho_i (one profile evaluation per term; C = the
    normalisation of theta, jj the indices j of the distances r)."""
    f0 = _profile(0.0, dim, kid)[0]
    s = f0
    t = m[i] * f0
    ds = 0.0
    ih = 1.0 / h  # one division per evaluation, not two per term
    for e in range(r.shape[0]):
        q = r[e] * ih
        if q < support:
            f, df = _fboth(q, dim, kid)
            s += f
            t += m[jj[e]] * f
            ds += df * q
    return C * s, -C * ds * ih, C * t


@threaded(cache=True)
def _solve_h_shaped(x, M, hg, hmax, off, idx, period, kid, support, target, tol, max_iter,
                    m, want_rho, h, w, rho, flagged, near, ncnt):
    """Per particle: root of S_i(h) = sum_j theta(s_ij / h) = target on (0, hmax_i] (the
    equation of ``hybrid.particles.smoothing`` with the kernel distance s_ij = |x_i - x_j|_M_i),
    safeguarded Newton from hg_i; w_i = h_i^dim / S_i(h_i) (gather volume, det M_i = 1) and,
    if want_rho, the summation density rho_i = sum_j m_j W_i(x_i - x_j) (j = i included).
    flagged[i] = True when S_i(hmax_i) < target (the root lies beyond the candidates).
    The same pass filters the candidates once: near[off[i]:off[i] + ncnt[i]] are those with
    s_ij < support hmax_i or s_ji < support hmax_j (candidate order), a superset of the true
    neighbours at any h <= hmax (``shaped_neighbours`` compacts them)."""
    n, dim = x.shape
    C = norm(dim, kid)
    kmax = longest_row(off)
    blocks = min(n, ROW_BLOCKS)
    # the kept distances and indices in one small buffer per block of rows (one buffer for all
    # rows is fresh pages at every call: their page faults cost a third of this pass)
    for b in prange(blocks):
        rbuf = np.empty(kmax)
        jbuf = np.empty(kmax, dtype=np.int64)
        for i in range(b * n // blocks, (b + 1) * n // blocks):
            k = off[i + 1] - off[i]
            r = rbuf[:k]
            jj = jbuf[:k]
            c = 0
            nc = 0
            for e in range(k):
                j = idx[off[i] + e]
                d0, d1, d2, _ = pair_offset(x, i, j, period)
                si = _metric_norm(M, i, d0, d1, d2, dim)[0]
                if si < support * hmax[i]:  # only these can enter the support
                    r[c] = si
                    jj[c] = j
                    c += 1
                    near[off[i] + nc] = j
                    nc += 1
                elif _metric_norm(M, j, d0, d1, d2, dim)[0] < support * hmax[j]:
                    near[off[i] + nc] = j
                    nc += 1
            ncnt[i] = nc
            r = r[:c]
            jj = jj[:c]
            lo = 0.0
            hi = hmax[i]
            checked = False
            flagged[i] = False
            hc = min(max(hg[i], 1e-3 * hi), hi)
            # t: the mass-weighted sum at hc, evaluated in the same pass as S (most particles
            # keep their h: the first evaluation is then the last)
            s, ds, t = _S_rho_shaped(r, jj, m, i, hc, dim, kid, support, C)
            for _ in range(max_iter):
                g = s - target
                if abs(g) <= tol * target:
                    break
                if g < 0.0:
                    lo = hc
                    if not checked:  # is there a root below hmax at all?
                        checked = True
                        if _S_rho_shaped(r, jj, m, i, hmax[i], dim, kid, support, C)[0] < target:
                            flagged[i] = True
                            hc = hmax[i]
                            s, ds, t = _S_rho_shaped(r, jj, m, i, hc, dim, kid, support, C)
                            break
                else:
                    hi = hc
                hn = hc - g / ds if ds > 0.0 else -1.0
                if not (lo <= hn <= hi):
                    hn = 0.5 * (lo + hi)
                done = abs(hn - hc) <= tol * hc
                hc = hn
                s, ds, t = _S_rho_shaped(r, jj, m, i, hc, dim, kid, support, C)
                if done:
                    break
            h[i] = hc
            w[i] = hc ** dim / s
            if want_rho:
                rho[i] = t / hc ** dim


@threaded(cache=True)
def summation_density_shaped(x, h, M, m, off, idx, period, kid, rho):
    """rho_i = sum_j m_j W_i(x_i - x_j), self term included (shaped gather form)."""
    n, dim = x.shape
    sf = support_factor(kid)
    for i in prange(n):
        s = m[i] * kernel_w(0.0, h[i], dim, kid)
        R = sf * h[i]
        for e in range(off[i], off[i + 1]):
            j = idx[e]
            d0, d1, d2, _ = pair_offset(x, i, j, period)
            si = _metric_norm(M, i, d0, d1, d2, dim)[0]
            if si < R:
                s += m[j] * kernel_w(si, h[i], dim, kid)
        rho[i] = s


@threaded(cache=True)
def shaped_counts(x, h, M, off, idx, period, kid, out):
    """Number of j with s_ij < support h_i or s_ji < support h_j (true neighbours)."""
    n, dim = x.shape
    sf = support_factor(kid)
    for i in prange(n):
        c = 0
        for e in range(off[i], off[i + 1]):
            j = idx[e]
            d0, d1, d2, _ = pair_offset(x, i, j, period)
            if (_metric_norm(M, i, d0, d1, d2, dim)[0] < sf * h[i]
                    or _metric_norm(M, j, d0, d1, d2, dim)[0] < sf * h[j]):
                c += 1
        out[i] = c


@threaded(cache=True)
def _compact_rows(off, cnt, rows, offsets, index):
    """CSR (offsets, index) of the rows rows[off[i]:off[i] + cnt[i]]."""
    for i in prange(cnt.shape[0]):
        a = offsets[i]
        for e in range(cnt[i]):
            index[a + e] = rows[off[i] + e]


def shaped_neighbours(nb: Neighbours, near, ncnt) -> Neighbours:
    """The candidates of ``nb`` that ``_solve_h_shaped`` kept (near, ncnt), as a CSR list."""
    offsets = np.zeros(ncnt.shape[0] + 1, dtype=np.int64)
    np.cumsum(ncnt, out=offsets[1:])
    index = np.empty(offsets[-1], dtype=np.int64)
    _compact_rows(nb.offsets, ncnt, near, offsets, index)
    return Neighbours(offsets, index, nb.mode, nb.period, nb.box)


@threaded(cache=True)
def shaped_moments(x, h, M, w, v, off, idx, period, kid, sel, gi, cnt, E, Gv):
    """One pass over the candidates: the true symmetric neighbours of i (s_ij < support h_i
    or s_ji < support h_j) into sel[off[i]:off[i] + cnt[i]] (candidate order), their factors
    _gfac(s_ij, h_i) into gi (the same slots, for ``weak_rates_shaped``), and

        E_i = sum_j w_j a_ij (x) (x_j - x_i),   Gv_i = sum_j w_j (v_j - v_i) (x) a_ij

    with the shaped gradient a_ij = grad_i W_i(x_i - x_j) = _gfac(s_ij, h_i) M_i (x_i - x_j)
    (the sums in scalars, padded to 3 x 3 with zeros, stored for the dim x dim block)."""
    n, dim = x.shape
    sf = support_factor(kid)
    C = norm(dim, kid)
    for i in prange(n):
        e00 = e01 = e02 = e10 = e11 = e12 = e20 = e21 = e22 = 0.0
        g00 = g01 = g02 = g10 = g11 = g12 = g20 = g21 = g22 = 0.0
        c = 0
        ih = 1.0 / h[i]
        gn = C / _hpow(h[i], dim + 1)
        for e in range(off[i], off[i + 1]):
            j = idx[e]
            d0, d1, d2, _ = pair_offset(x, i, j, period)
            si, m0, m1, m2 = _metric_norm(M, i, d0, d1, d2, dim)
            if si >= sf * h[i]:
                if _metric_norm(M, j, d0, d1, d2, dim)[0] < sf * h[j]:
                    sel[off[i] + c] = j
                    gi[off[i] + c] = _gfac_h(si, ih, gn, dim, kid)
                    c += 1
                continue
            f = _gfac_h(si, ih, gn, dim, kid)
            sel[off[i] + c] = j
            gi[off[i] + c] = f
            c += 1
            g = w[j] * f
            a0 = g * m0
            a1 = g * m1
            a2 = g * m2
            u0 = v[j, 0] - v[i, 0]
            u1 = v[j, 1] - v[i, 1] if dim > 1 else 0.0
            u2 = v[j, 2] - v[i, 2] if dim > 2 else 0.0
            e00 -= a0 * d0
            e01 -= a0 * d1
            e02 -= a0 * d2
            e10 -= a1 * d0
            e11 -= a1 * d1
            e12 -= a1 * d2
            e20 -= a2 * d0
            e21 -= a2 * d1
            e22 -= a2 * d2
            g00 += u0 * a0
            g01 += u0 * a1
            g02 += u0 * a2
            g10 += u1 * a0
            g11 += u1 * a1
            g12 += u1 * a2
            g20 += u2 * a0
            g21 += u2 * a1
            g22 += u2 * a2
        cnt[i] = c
        E[i, 0, 0] = e00
        Gv[i, 0, 0] = g00
        if dim > 1:
            E[i, 0, 1] = e01
            E[i, 1, 0] = e10
            E[i, 1, 1] = e11
            Gv[i, 0, 1] = g01
            Gv[i, 1, 0] = g10
            Gv[i, 1, 1] = g11
        if dim > 2:
            E[i, 0, 2] = e02
            E[i, 1, 2] = e12
            E[i, 2, 0] = e20
            E[i, 2, 1] = e21
            E[i, 2, 2] = e22
            Gv[i, 0, 2] = g02
            Gv[i, 1, 2] = g12
            Gv[i, 2, 0] = g20
            Gv[i, 2, 1] = g21
            Gv[i, 2, 2] = g22


@threaded(cache=True)
def _finish_operators(Gv, B, F, moving, L, div, dF):
    """L_i = (D v)_i = Gv_i B_i^T (the operator D of §3.3), div_i = tr L_i and the rate of the
    deformation gradient dF_i/dt = L_i F_i moving_i."""
    n, dim, _ = B.shape
    for i in prange(n):
        for a in range(dim):
            for c in range(dim):
                t = 0.0
                for k in range(dim):
                    t += Gv[i, a, k] * B[i, c, k]
                L[i, a, c] = t
        tr = 0.0
        for a in range(dim):
            tr += L[i, a, a]
        div[i] = tr
        for a in range(dim):
            for c in range(dim):
                t = 0.0
                for k in range(dim):
                    t += L[i, a, k] * F[i, k, c]
                dF[i, a, c] = t * moving[i]


@threaded(cache=True)
def weak_rates_shaped(x, h, M, w, B, rho, v, p, c, off, cnt, sel, gi, period, kid, alpha, beta,
                      eps, dU, pair, mirror):
    """``weak_rates`` with the shaped kernels over the true neighbours sel[off[i]:off[i] +
    cnt[i]] (``shaped_moments``, with gi = _gfac(s_ij, h_i) in the same slots):
    a_ij = _gfac(s_ij, h_i) M_i d, a_ji = -_gfac(s_ji, h_j) M_j d
    (d = x_i - x_j; _gfac = 0 beyond the support), and Monaghan's Pi_ij with h_ij the mean of
    the kernel lengths along the bond, h_i |d| / s_ij (= h_i for M_i = I).

    Each pair term is computed once: the one seen from j is its exact negative, so the first
    pass computes it in the row of the lower index only, into pair[e] (4 work slots per
    neighbour slot), and finds mirror[e], the slot of i in the row of j (-1 if j does not list
    i: then row i computes its own); the second pass sums each row in its order, so dU is
    bitwise the one of a gather that computes every term twice."""
    n, dim = x.shape
    C = norm(dim, kid)
    ih = np.empty(n)  # 1/h_j and C/h_j^(d+1), once per particle (``_gfac_h``)
    gn = np.empty(n)
    for j in prange(n):
        ih[j] = 1.0 / h[j]
        gn[j] = C / _hpow(h[j], dim + 1)
    for i in prange(n):
        for e in range(off[i], off[i] + cnt[i]):
            j = sel[e]
            if j < i:  # computed in row j, if row j lists i
                t = -1
                for f in range(off[j], off[j] + cnt[j]):
                    if sel[f] == i:
                        t = f
                        break
                mirror[e] = t
                if t >= 0:
                    continue
            d0, d1, d2, r2 = pair_offset(x, i, j, period)
            si, a0, a1, a2 = _metric_norm(M, i, d0, d1, d2, dim)
            sj, b0, b1, b2 = _metric_norm(M, j, d0, d1, d2, dim)
            ci = gi[e]
            cj = -_gfac_h(sj, ih[j], gn[j], dim, kid)
            g0 = g1 = g2 = ge = 0.0
            if ci != 0.0 or cj != 0.0:
                ww = w[i] * w[j]
                P0, P1, P2 = _Ba(B, i, ww * ci, a0, a1, a2, dim)
                Q0, Q1, Q2 = _Ba(B, j, ww * cj, b0, b1, b2, dim)
                g0, g1, g2, ge = _pressure_pair(p, v, i, j, P0, P1, P2, Q0, Q1, Q2, dim)
                vr = (v[i, 0] - v[j, 0]) * d0
                if dim > 1:
                    vr += (v[i, 1] - v[j, 1]) * d1
                if dim > 2:
                    vr += (v[i, 2] - v[j, 2]) * d2
                if vr < 0.0:
                    r = np.sqrt(r2)
                    hi_ = h[i] * r / si if si > 0.0 else h[i]
                    hj_ = h[j] * r / sj if sj > 0.0 else h[j]
                    hij = 0.5 * (hi_ + hj_)
                    mu = hij * vr / (r2 + eps * hij * hij)
                    Pi = mu * (beta * mu - alpha * 0.5 * (c[i] + c[j])) / (0.5 * (rho[i] + rho[j]))
                    g0, g1, g2, ge = _viscous_pair(Pi, rho, v, i, j, P0, P1, P2, Q0, Q1, Q2,
                                                   dim, g0, g1, g2, ge)
            pair[e, 0] = g0
            pair[e, 1] = g1
            pair[e, 2] = g2
            pair[e, 3] = ge
    for i in prange(n):
        m0 = 0.0
        m1 = 0.0
        m2 = 0.0
        en = 0.0
        for e in range(off[i], off[i] + cnt[i]):
            if sel[e] < i and mirror[e] >= 0:  # m - g_ij = m + g_ji exactly
                t = mirror[e]
                m0 += pair[t, 0]
                m1 += pair[t, 1]
                m2 += pair[t, 2]
                en += pair[t, 3]
            else:
                m0 -= pair[e, 0]
                m1 -= pair[e, 1]
                m2 -= pair[e, 2]
                en -= pair[e, 3]
        _store_rates(dU, i, m0, m1, m2, en, dim)


@threaded(cache=True)
def _metric_2d(F, max_aspect, M, smax, smin):
    """2D: with b = F F^T, M = det(b)^(1/2) b^-1 (det M = 1); its axis ratio
    sqrt(mu_max/mu_min) = mu_max is capped at max_aspect by M <- M^k (same axes,
    log-eigenvalues scaled by k <= 1); smax/smin = 1/sqrt(mu_min), 1/sqrt(mu_max): the
    longest/shortest kernel semi-axis over h. A degenerate F (det F = 0) gives M = I."""
    for i in prange(F.shape[0]):
        f00 = F[i, 0, 0]
        f01 = F[i, 0, 1]
        f10 = F[i, 1, 0]
        f11 = F[i, 1, 1]
        p = f00 * f00 + f01 * f01
        q = f10 * f10 + f11 * f11
        o = f00 * f10 + f01 * f11
        sq = abs(f00 * f11 - f01 * f10)  # sqrt(det b)
        if not sq > 0.0:
            p = 1.0
            q = 1.0
            o = 0.0
            sq = 1.0
        m00 = q / sq
        m11 = p / sq
        m01 = -o / sq
        t = m00 + m11  # = mu + 1/mu
        mu = 0.5 * (t + np.sqrt(max(t * t - 4.0, 0.0)))
        if mu > max_aspect:
            # M^k = alpha M + beta I with eigenvalues A, 1/A on the axes of M
            al = (max_aspect - 1.0 / max_aspect) / (mu - 1.0 / mu)
            be = max_aspect - al * mu
            m00 = al * m00 + be
            m11 = al * m11 + be
            m01 = al * m01
            mu = max_aspect
        M[i, 0, 0] = m00
        M[i, 1, 1] = m11
        M[i, 0, 1] = m01
        M[i, 1, 0] = m01
        smax[i] = np.sqrt(mu)
        smin[i] = 1.0 / np.sqrt(mu)


def kernel_metric(F, max_aspect):
    """(M, smax, smin) of the deformation gradients F (N, d, d) (``_metric_2d``; any d by eigh)."""
    n, dim, _ = F.shape
    if dim == 1:
        return np.ones((n, 1, 1)), np.ones(n), np.ones(n)
    if dim == 2:
        M = np.empty((n, 2, 2))
        smax = np.empty(n)
        smin = np.empty(n)
        _metric_2d(np.ascontiguousarray(F), float(max_aspect), M, smax, smin)
        return M, smax, smin
    b = np.einsum("nac,nbc->nab", F, F)
    bad = ~(np.abs(np.linalg.det(F)) > 0.0)
    b[bad] = np.eye(dim)
    lam, V = np.linalg.eigh(b)
    loglam = -np.log(lam)
    loglam -= loglam.mean(axis=1, keepdims=True)  # eigenvalues of M = det(b)^(1/d) b^-1
    spread = 0.5 * (loglam[:, -1] - loglam[:, 0])  # log of the axis ratio
    k = np.minimum(1.0, np.log(max_aspect) / np.maximum(spread, 1e-300))
    mu = np.exp(loglam * k[:, None])
    M = np.einsum("nab,nb,ncb->nac", V, mu, V)
    return np.ascontiguousarray(M), 1.0 / np.sqrt(mu.min(axis=1)), 1.0 / np.sqrt(mu.max(axis=1))


@dataclass
class ShapedGeometry(Geometry):
    """A ``Geometry`` whose kernels are ellipsoids: W_i(d) = theta(s/h_i)/h_i^dim with
    s^2 = d.M_i.d (det M_i = 1); smax/smin the longest/shortest semi-axis factor (the support
    of particle i reaches |d| = support h_i smax_i); ``neighbours`` are candidates (a superset);
    rho the shaped summation density when it was computed with h."""

    M: np.ndarray = None
    smax: np.ndarray = None
    smin: np.ndarray = None
    rho: np.ndarray = None


class ShapedOperators:
    """One pass (``shaped_moments``) gives the true neighbour lists (sel, cnt), B_i = E_i^-1
    (I if not renormalized), the velocity gradient L_i = (D v)_i, its trace and the rate dF of
    the deformation gradients F (always with the renormalized D: it transports the shapes)."""

    def __init__(self, geo: ShapedGeometry, w, v, F, moving, kid, renormalize):
        n, dim = geo.x.shape
        nb = geo.neighbours
        self.sel = np.empty(nb.index.shape[0], dtype=np.int64)
        self.gi = np.empty(nb.index.shape[0])
        self.cnt = np.empty(n, dtype=np.int64)
        self.pair = np.empty((nb.index.shape[0], 4))  # ``weak_rates_shaped``'s work slots
        self.mirror = np.empty(nb.index.shape[0], dtype=np.int64)
        E = np.empty((n, dim, dim))
        Gv = np.empty((n, dim, dim))
        shaped_moments(geo.x, geo.h, geo.M, w, v, nb.offsets, nb.index, nb.period, kid,
                       self.sel, self.gi, self.cnt, E, Gv)
        Br = np.empty((n, dim, dim))
        singular = np.empty(n, dtype=np.bool_)
        _invert(E, Br, 1e-10, singular)
        self.E = E
        self.n_singular = int(singular.sum())
        self.L = np.empty((n, dim, dim))
        self.div = np.empty(n)
        self.dF = np.empty((n, dim, dim))
        _finish_operators(Gv, Br, np.ascontiguousarray(F), moving, self.L, self.div, self.dF)
        self.B = Br if renormalize else np.ascontiguousarray(np.broadcast_to(np.eye(dim), (n, dim, dim)))


class WeakFormSPH(LagrangianSPH):
    """Shared implementation of the conservative pair-exchange schemes (module docstring)."""

    PARAMS_VOLUMES = {
        "volumes": Param("geometry", str, "geometry (gather) | mass (m / summation rho) | "
                         "integrated (dw/dt = w div v)", one_of(*VOLUMES)),
    }
    PARAMS_SHAPE = {
        "kernel_shape": Param("isotropic", str, "isotropic | lagrangian (kernel ellipsoids "
                              "carried by the flow's deformation; variable h only)", one_of(*SHAPES)),
        "max_aspect": Param(4.0, NUMBER, "largest axis ratio of a lagrangian kernel ellipsoid",
                            lambda v: None if v >= 1.0 else "must be >= 1"),
    }
    CONSERVATIVE = True

    def __init__(self, case, law):
        super().__init__(case, law)
        sch = case["scheme"]
        self.volumes = sch["volumes"]
        self._eye = np.ascontiguousarray(np.broadcast_to(np.eye(self.dim), (self.n, self.dim, self.dim)))
        self._geo_int = None
        self.shaped = sch.get("kernel_shape", "isotropic") == "lagrangian"
        self.max_aspect = float(sch.get("max_aspect", 4.0))
        self._shaped_cache = None
        if self.shaped and not self.variable_h:
            raise CaseError("scheme.kernel_shape = 'lagrangian' needs particles.smoothing = 'variable'")

    def initial_volumes(self):
        if self.volumes == "geometry":
            return self.geometry(self.x0).w.copy()
        return self.V0

    def initial_state(self, primitive_at):
        state = super().initial_state(primitive_at)
        if self.volumes == "integrated":
            state["w"] = self.V0.copy()
        if self.shaped:
            state["F"] = self._eye.copy()
        return state

    # -- shaped kernels -----------------------------------------------------------------
    def geometry(self, x, F=None) -> Geometry:
        """As the base; with lagrangian kernel shapes, the ``ShapedGeometry`` of the
        deformation gradients F (default: I, the initial isotropic shapes)."""
        if not self.shaped:
            return super().geometry(x)
        return self.shaped_geometry(x, self._eye if F is None else F)

    def shaped_geometry(self, x, F, w=None) -> ShapedGeometry:
        """Kernel metrics M_i of the shapes F_i F_i^T, smoothing lengths and neighbours: h_i
        solves sum_j theta(s_ij / h_i) = eta^d (the gather fixed point with the kernel
        distance, so that w_i = h_i^d / S_i is the shaped gather volume), or h_i = eta w_i^(1/d)
        with integrated volumes w; candidates within support h_i smax_i (``CandidateList``)."""
        key = (x, F, w)
        c = self._shaped_cache
        if c is not None and all(a is k for a, k in zip(c[0], key)):
            return c[1]
        M, smax, smin = kernel_metric(F, self.max_aspect)
        x = np.ascontiguousarray(x)
        if w is None:
            geo = self.adaptive_geometry(x, (M, smax, smin))
        else:
            h = self.eta * w ** (1.0 / self.dim)
            geo = ShapedGeometry(x, h, w, self.candidates.get(x, self.kernel.support * h * smax),
                                 M, smax, smin)
        self._shaped_cache = (key, geo)
        return geo

    def adaptive_geometry(self, x, shape=None) -> Geometry:
        """The base's solve; with shape = (M, smax, smin) the ``ShapedGeometry`` whose h_i is
        the root of S_i(h) = sum_j theta(s_ij / h) = eta^d (kernel distance s) on
        (0, Rv_i / (support smax_i)], Rv_i the radius up to which the candidates are complete,
        with the shaped summation density when the volumes are m / rho."""
        if shape is None:
            return super().adaptive_geometry(x)
        M, smax, smin = shape
        support = self.kernel.support
        target = self.eta ** self.dim
        th0 = float(theta(0.0, self.dim, self.kernel.kid))
        if not target > th0:
            raise CaseError(f"particles.h_over_dx = {self.eta} is too small for a variable h: "
                            f"eta^d must exceed theta(0) = {th0:.4g}")
        cl = self.candidates
        hg = self._h_guess
        want_rho = self.volumes == "mass" and self.m is not None
        m = self.m if self.m is not None else np.zeros(self.n)
        for _ in range(20):
            Rv = cl.valid_radius(x)
            if Rv is None or np.any(Rv <= support * hg * smax):
                cl.build(x, (1.0 + cl.skin) * support * hg * smax)
                Rv = cl.R0
            hmax = Rv / (support * smax)
            h = np.empty(self.n)
            w = np.empty(self.n)
            rho = np.empty(self.n)
            flagged = np.empty(self.n, dtype=np.bool_)
            nb = cl.nb
            near = np.empty(nb.index.shape[0], dtype=np.int64)
            ncnt = np.empty(self.n, dtype=np.int64)
            _solve_h_shaped(x, M, hg, hmax, nb.offsets, nb.index, nb.period, self.kernel.kid,
                            support, target, 1e-10, 100, m, want_rho, h, w, rho, flagged,
                            near, ncnt)
            if not flagged.any():
                break
            hg = np.where(flagged, 1.5 * hmax, h)
            cl.nb = None
        else:
            raise CaseError("smoothing length did not settle after 20 searches")
        self._h_guess = h
        return ShapedGeometry(x, h, w, shaped_neighbours(nb, near, ncnt), M, smax, smin,
                              rho if want_rho else None)

    def neighbour_counts(self, geo: Geometry) -> np.ndarray:
        if not isinstance(geo, ShapedGeometry):
            return super().neighbour_counts(geo)
        nb = geo.neighbours
        out = np.empty(geo.x.shape[0], dtype=np.int64)
        shaped_counts(geo.x, geo.h, geo.M, nb.offsets, nb.index, nb.period, self.kernel.kid, out)
        return out

    def derived(self, state) -> Derived:
        if not self.shaped:
            return super().derived(state)
        key = (state["x"], state["wU"], state.get("w"), state["F"])
        d = self._derived
        if d is not None and d.matches(key):
            return d
        d = self.compute_derived(state, key)
        self._derived = d
        return d

    def particle_operators(self, d: Derived):
        if not self.shaped:
            return super().particle_operators(d)
        if d.ops is None:
            d.ops = ShapedOperators(d.geo, d.w, self.velocity(d), d.key[3], self._moving[:, 0],
                                    self.kernel.kid, self.renormalize)
        return d.ops

    def divergence(self, d: Derived) -> np.ndarray:
        if not self.shaped:
            return super().divergence(d)
        if d.div is None:
            d.div = self.particle_operators(d).div
        return d.div

    def _h_min(self, d: Derived) -> np.ndarray:
        """The shortest kernel length of each particle (h_i, or h_i smin_i when shaped)."""
        geo = d.geo
        return geo.h * geo.smin if isinstance(geo, ShapedGeometry) else geo.h

    def signal_speed(self, state, W):
        if not self.shaped:
            return super().signal_speed(state, W)
        d = self.derived(state)
        div = self.divergence(d)
        vel = np.linalg.norm(W[:, 1:1 + self.dim], axis=1)
        mu = self._h_min(d) * np.maximum(0.0, -div)
        return vel + d.c + 1.2 * (self.alpha * d.c + self.beta * mu)

    def max_dt(self, state, cfl):
        if not self.shaped:
            return super().max_dt(state, cfl)
        d = self.derived(state)
        return cfl * float(np.min(self._h_min(d) / self.signal_speed(state, d.W)))

    # -- state, rates ----------------------------------------------------------------------
    def integrated_geometry(self, x, w) -> Geometry:
        """Geometry with the integrated volumes; h_i = eta w_i^(1/d) if the smoothing is variable."""
        g = self._geo_int
        if g is not None and g.x is x and g.w is w:
            return g
        if self.variable_h:
            h = self.eta * w ** (1.0 / self.dim)
            nb = self.candidates.get(x, self.kernel.support * h)
        else:
            base = self.neighbour_geometry(x)
            h, nb = base.h, base.neighbours
        self._geo_int = Geometry(x, h, w, nb)
        return self._geo_int

    def compute_derived(self, state, key) -> Derived:
        x, wU = state["x"], state["wU"]
        if self.shaped:
            geo = self.shaped_geometry(x, state["F"], state["w"] if self.volumes == "integrated" else None)
            w = geo.w
            if self.volumes == "mass":
                rho = geo.rho
                if rho is None:
                    nb = geo.neighbours
                    rho = np.empty(self.n)
                    summation_density_shaped(geo.x, geo.h, geo.M, self.m, nb.offsets, nb.index,
                                             nb.period, self.kernel.kid, rho)
                w = self.m / rho
                geo = ShapedGeometry(geo.x, geo.h, w, geo.neighbours, geo.M, geo.smax, geo.smin, rho)
        elif self.volumes == "integrated":
            geo = self.integrated_geometry(x, state["w"])
            w = geo.w
        else:
            if self.volumes == "geometry":
                geo = self.geometry(x)
                w = geo.w
            else:
                geo = self.neighbour_geometry(x)
                nb = geo.neighbours
                rho = np.empty(self.n)
                summation_density(geo.x, geo.h, self.m, nb.offsets, nb.index, nb.period,
                                  self.kernel.kid, rho)
                w = self.m / rho
                geo = Geometry(geo.x, geo.h, w, geo.neighbours)
        W = cons_to_prim_array(np.ascontiguousarray(wU / w[:, None]), self.params)
        return Derived(key, geo, w, W[:, 0].copy(), W, np.sqrt(self.law.gamma * W[:, -1] / W[:, 0]))

    def rhs(self, state, t):
        d = self.derived(state)
        geo = d.geo
        nb = geo.neighbours
        dU = np.empty_like(state["wU"])
        v = self.velocity(d)
        p = np.ascontiguousarray(d.W[:, -1])
        if self.shaped:
            ops = self.particle_operators(d)
            weak_rates_shaped(geo.x, geo.h, geo.M, d.w, ops.B, d.rho, v, p, d.c, nb.offsets,
                              ops.cnt, ops.sel, ops.gi, nb.period, self.kernel.kid, self.alpha,
                              self.beta, self.eps, dU, ops.pair, ops.mirror)
        else:
            B = self.particle_operators(d).B if self.renormalize else self._eye
            weak_rates(geo.x, geo.h, d.w, B, d.rho, v, p, d.c, nb.offsets, nb.index, nb.period,
                       self.kernel.kid, self.alpha, self.beta, self.eps, dU)
        out = self.book_frozen(dU)
        rates = {"x": self.position_rate(d), "wU": dU, "outflow": out}
        if self.volumes == "integrated":
            rates["w"] = d.w * self.divergence(d) * self._moving[:, 0]
        if self.shaped:
            # the shapes follow the deformation: dF/dt = L F (L = D v)
            rates["F"] = self.particle_operators(d).dF
        return rates

    def provenance(self):
        out = super().provenance()
        out["volumes"] = self.volumes
        out["renormalized"] = str(self.renormalize).lower()
        if self.shaped:
            out["kernel_shape"] = "lagrangian"
            out["max_aspect"] = repr(self.max_aspect)
        return out


class ConservativeSPH(WeakFormSPH):
    """Conservative SPH, seed eqs. (6)/(7), constant h, symmetric Pi_ij."""

    name = "sph-conservative"
    PARAMS = {"name": Param("sph-conservative", str), **VISCOSITY_PARAMS, **WeakFormSPH.PARAMS_VOLUMES}

    def __init__(self, case, law):
        super().__init__(case, law)
        require_constant_h(self)


class WeakSPH(WeakFormSPH):
    """Weak-form SPH with variable h, d(w Phi)/dt + w D*(F) + viscosity = 0 (seed eq. (10), §3.2)."""

    name = "sph-weak"
    PARAMS = {"name": Param("sph-weak", str), **VISCOSITY_PARAMS, **WeakFormSPH.PARAMS_VOLUMES,
              **WeakFormSPH.PARAMS_SHAPE}


class RenormalizedSPH(WeakFormSPH):
    """Renormalized weak-form SPH, B_i = E_i^{-1} in D and D* (seed §3.3)."""

    name = "sph-renormalized"
    PARAMS = {"name": Param("sph-renormalized", str), **VISCOSITY_PARAMS, **WeakFormSPH.PARAMS_VOLUMES,
              **WeakFormSPH.PARAMS_SHAPE}
    renormalize = True
