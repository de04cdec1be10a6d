"""SPH-ALE: particles exchanging Godunov-type ALE fluxes (seed §3.4; Vila 1999, seed ref [30]).

Semi-discrete scheme (docs/method.md), for every active particle i:

    dx_i/dt       = v0_i
    d(w_i Phi_i)/dt = - sum_j G_ij,     G_ij = |A_ij| g(n_ij, W_L, W_R; s_ij),
    n_ij = A_ij / |A_ij|,  s_ij = v0_ij . n_ij,  v0_ij = (v0_i + v0_j) / 2,

with g an ALE flux of ``hybrid.fluxes`` (the Riemann fan sampled on the ray x/t = s_ij), and
the interface velocity v0_ij taken as the mean of the two transport velocities: it is
symmetric in (i, j), so G_ji = -G_ij (g(-n, W_R, W_L; -s) = -g(n, W_L, W_R; s)) and the
totals sum_i w_i Phi_i change only through the frozen buffers, for ANY transport field
(``hybrid.ale``). The pair area vector A_ij (A_ji = -A_ij, from i to j), scheme.form:

    constant_h    A_ij = 2 w_i w_j grad_i W(x_i - x_j, h)                 (needs constant h)
    weak          A_ij = w_i w_j (a_ij - a_ji),  a_ij = grad_i W(x_i - x_j, h_i)   (§3.2)
    renormalized  A_ij = w_i w_j (B_i a_ij - B_j a_ji),  B_i = E_i^{-1}            (§3.3, default)

(see ``hybrid.particles.operators`` for E_i and the index order).

Volumes (scheme.volumes): ``geometry`` takes w_i = 1 / sum_j W(x_i - x_j, h_i) from the
current positions (the default, docs/particles.md); ``integrated`` carries w_i in the state
(key ``"w"``) with

    dw_i/dt = w_i div_h(v0)_i := sum_j A_ij . v0_ij

(the geometric conservation law of the scheme: a uniform state stays uniform whenever
sum_j A_ij = 0, and sum_i w_i is conserved). Either way the extensive w_i Phi_i is what is
integrated, and Phi_i = (w_i Phi_i) / w_i.

Second order (scheme.order = 2): MUSCL reconstruction of the primitive variables W along
each pair from the renormalized gradients grad W_i = D W_i (``ParticleOperators.D``), with
Delta = W_j - W_i and g_i = 2 grad W_i . (m_ij - xbar_i) the increment towards the pair
midpoint m_ij = (x_i + x_j)/2 (the "face", which moves with v0_ij), doubled,

    W_L = W_i + 1/2 phi(Delta, g_i) g_i,     W_R = W_j - 1/2 phi(Delta, g_j) g_j,

phi a ratio limiter of ``hybrid.pairs.limiters`` (minmod: the increment is
minmod(g, Delta), docs/fluxes.md; van_leer, mc, none), or, with scheme.limiter =
'barth_jespersen', one limited gradient per particle (``limit_barth_jespersen``: the
midpoint values stay within the neighbourhood's min and max, FV's limiter; the MC slope in
1D) and no limiting along the pairs. With scheme.variables = 'characteristic' the pair
limiter acts on the characteristic components along n_ij of Delta and g (acoustic waves,
entropy, shear, linearised about the pair's mean state) instead of on rho, v, p. A side whose
density or pressure would not be positive falls back to the particle value (first order).

The increments start from xbar_i = x_i + c_i, the centroid of the cell that particle i's
pair faces bound (scheme.reconstruction = 'centroid', the default; ``cell_centroids``),
not from x_i ('particle'): Phi_i = (w Phi)_i / w_i is the mean over that cell, i.e. the
value at its centroid. When particles move the two drift apart wherever the spacing
changes (c_i = (x_{i+1} - 2 x_i + x_{i-1})/4 in 1D), and reconstructing from x_i makes a
first-order error at every kink or jump of the spacing: on Lagrangian Sod (spacing ratio
~5 across the contact, rarefaction head and tail, the start-up) it is the largest part
of the error that the choice of limiter does not remove. On a lattice c_i = 0.

Time: SSP-RK2/RK3 (``hybrid.time``), one stage = one rhs; or time.integrator = 'hancock',
one stage per step with the fluxes of a MUSCL-Hancock half step (see ``SPHALE.rhs``).

Free-stream closure (scheme.correction = 'free_stream'): on a disordered cloud r_i =
sum_j A_ij != 0 (|r_i| / w_i ~ 0.6 eps / dx for a lattice perturbed by eps dx), so a uniform
state sees the rate -F . r_i; ``close_pair_vectors`` (``hybrid.pairs.closure``) adds the
antisymmetric correction |A_ij| (mu_i - mu_j) of least weighted norm that makes every sum
vanish (a graph-Laplacian solve, warm-started between stages): free-stream preservation to round-off, and the
convergence of smooth solutions on perturbed lattices (tests/test_sph_ale.py).

CFL (docs/time.md): dt = cfl min_i h_i / (|v_i - v0_i| + c_i + max_j |v_j - v_i|).

Implementation: per configuration (positions), with a constant h, one filter pass over
Verlet candidates gives the neighbour list, the list of pairs j > i and the gather volumes
(``ReusedPairList``: the candidates are reused while a local, Galilean-invariant bound on
the relative displacements proves them complete, so a flow with a uniform part, like the
benchmark's vortex, rebuilds every few steps instead of every stage); per stage one gather
pass gives B_i and the renormalized gradients (``local_gradients``), one the cell
centroids (``cell_centroids``), and one fused parallel pass over the pairs i < j computes
A_ij, the interface states, the flux and scatters it into per-thread accumulators
(``EXCHANGE``: one cached kernel per flux so that the flux is inlined). The pair
loops work on scalars (``pair_area`` of ``hybrid.particles.pair_vectors``, the pair vectors
A_ij and what they fix; ``pair_offset`` of ``hybrid.particles.neighbours``, ``_kscale`` and
``_fprime`` of ``hybrid.particles.kernels``) with the kernel constants hoisted per row; the interface states, limiters, positivity fallback and accumulation are
the shared pair pieces of ``hybrid.pairs``. ``ReusedPairList`` lives in ``hybrid.particles.neighbours``, next to
``VerletList``.
``SPHALE.reference_rhs`` computes the same rates through ``PairSet`` arrays and
``hybrid.pairs.accumulate_pair_fluxes`` (tests compare the two).

Frozen buffer particles (``particle_base``) keep their initial primitive state, do not
move, and book what they receive in ``outflow``.
"""
from __future__ import annotations

import time
from contextlib import contextmanager

import numpy as np
from numba import get_num_threads, njit, prange

from hybrid.ale import (Lagrangian, Regularized, TransportContext, check_transport,
                        get_transport, resolve_transport)
from hybrid.boundary.openings import assign_sides, buffer_states, donors, plan_update, zone_depth
from hybrid.boundary.particles import WALL_METHODS, ParticleBoundaries, buffer_layers
from hybrid.boundary.states import NONREFLECTING
from hybrid.boundary.walls import (image_positions, mirror_gradients, mirror_images,
                                   mirror_matrices, mirror_vectors, wall_fluxes,
                                   weak_wall_vectors)
from hybrid.errors import CaseError, SolverError
from hybrid.fluxes import FLUXES
from hybrid.fluxes.registry import flux_kernels
from hybrid.io.params import Param, one_of
from hybrid.pairs import PairSet
from hybrid.pairs.accumulate import add_pair_flux, chunk_bounds, reduce_chunks, volume_rate
from hybrid.pairs.closure import close_pair_vectors, corrected_wall_vectors
from hybrid.pairs.limiters import PHI_ORDER, bounded_phi, noise_floor
from hybrid.pairs.reconstruction import (keep_positive, limit_characteristic, limited_value,
                                         pair_mean_sound)
from hybrid.parallel import threaded
from hybrid.particles.kernels import _fprime, _kscale, support_factor
from hybrid.particles.lattice import graded_line
from hybrid.particles.neighbours import Neighbours, ReusedPairList, find_neighbours, pair_offset
from hybrid.particles.operators import ParticleOperators
from hybrid.particles.pair_vectors import (cell_centroids, centroid_terms, pair_area,
                                          pair_area_vectors, pair_vector_sums)
from hybrid.particles.population import BUFFER, FLUID, append, new_population, select
from hybrid.particles.smoothing import adapt_smoothing_length
from hybrid.particles.spacing import spacing_statistics
from hybrid.physics.euler import extensive_to_primitive, primitive_time_derivative
from hybrid.schemes.base import column_sums, prefixed, unprefixed
from hybrid.schemes.particle_base import Geometry, ParticleScheme

FORMS = ("renormalized", "weak", "constant_h")
VOLUMES = ("geometry", "integrated")
CORRECTIONS = ("none", "free_stream")
RECONSTRUCTIONS = ("centroid", "particle")
VARIABLES = ("primitive", "characteristic")
#: pair limiters (the ratio family of hybrid.pairs.limiters, by their PHI_ORDER index)
PAIR_LIMITERS = ("minmod", "van_leer", "mc", "none")
#: particle-wise limiters: one limited gradient per particle, unlimited along the pairs
PARTICLE_LIMITERS = ("barth_jespersen",)
BARTH_JESPERSEN = PHI_ORDER.index("barth_jespersen")
NO_LIMITER = PHI_ORDER.index("none")
LIMITERS = tuple(PAIR_LIMITERS) + PARTICLE_LIMITERS


# ---------------------------------------------------------------------------------------
# numba kernels (per pair, parallel; scatters are serial and race-free)


@njit(cache=True, inline="always")
def _pair_sides(W, grad, gc, i, j, d0, d1, d2, nv, centroid, lim_i, lim_j, characteristic,
                params, positive, qd, qi, qj, cd, ci, cj, WL, WR):
    """WL, WR <- the second-order states of pair (i, j) at d = x_i - x_j (zero-padded to 3
    components), normal nv: the doubled increments along d_ij = -d of each end,
    g_i = -2 grad W_i . (d/2 + c_i) and g_j = -2 grad W_j . (d/2 - c_j) (gc = 2 grad W . c
    if ``centroid``), limited along the pair (limiter ``lim_i`` at i, ``lim_j`` at j;
    ``hybrid.pairs.reconstruction.limited_value``, or ``limit_characteristic`` if
    ``characteristic``), then the positivity fallback.
    Scratch: qd, qi, qj of nvar and cd, ci, cj of nvar + 1 entries (separate arguments: a
    tuple of arrays unpacked per pair costs reference counts). Returns the number of sides
    that fell back."""
    nvar = W.shape[1]
    dim = nv.shape[0]
    for v in range(nvar):
        dlt = W[j, v] - W[i, v]
        gi = -grad[i, v, 0] * d0
        gj = -grad[j, v, 0] * d0
        if dim > 1:
            gi -= grad[i, v, 1] * d1
            gj -= grad[j, v, 1] * d1
        if dim > 2:
            gi -= grad[i, v, 2] * d2
            gj -= grad[j, v, 2] * d2
        if centroid:  # 2 grad W . (midpoint - centroid), from i and from j
            gi -= gc[i, v]
            gj += gc[j, v]
        if characteristic:
            qd[v] = dlt
            qi[v] = gi
            qj[v] = gj
        else:
            WL[v] = limited_value(W[i, v], dlt, gi, lim_i)
            WR[v] = limited_value(W[j, v], -dlt, -gj, lim_j)
    if characteristic:
        rho_m, c_m = pair_mean_sound(W, i, j, params)
        limit_characteristic(lim_i, lim_j, qd, qi, qj, nv, rho_m, c_m, cd, ci, cj)
        for v in range(nvar):
            WL[v] = W[i, v] + qi[v]
            WR[v] = W[j, v] - qj[v]
    return keep_positive(WL, W, i, positive) + keep_positive(WR, W, j, positive)


@threaded(cache=True)
def pair_states(pi, pj, dx, A, W, grad, gc, centroid, v0, lim, order, WL, WR, s,
                characteristic, params, positive, along):
    """Interface states W_L, W_R (npairs, nvar) and normal speeds s (npairs,) of every pair.

    s = (v0_i + v0_j)/2 . A/|A|; order 2: ``_pair_sides`` with d = dx (the reference of the
    fused exchange, pair by pair into arrays), the end k limited along the pair with ``lim``
    if along[k], else extrapolated by its gradient as it is (``none``: a buffer of the
    coupling layer, whose gradient is its cell's limited one). Returns the number of sides
    that fell back.
    """
    npairs, dim = dx.shape
    nvar = W.shape[1]
    nfall = 0
    for p in prange(npairs):
        i = pi[p]
        j = pj[p]
        area2 = 0.0
        sv = 0.0
        for a in range(dim):
            area2 += A[p, a] * A[p, a]
            sv += 0.5 * (v0[i, a] + v0[j, a]) * A[p, a]
        s[p] = sv / np.sqrt(area2) if area2 > 0.0 else 0.0
        if order == 1:
            for v in range(nvar):
                WL[p, v] = W[i, v]
                WR[p, v] = W[j, v]
            continue
        nv = np.zeros(dim)
        d = np.zeros(3)
        for a in range(dim):
            d[a] = dx[p, a]
            if area2 > 0.0:
                nv[a] = A[p, a] / np.sqrt(area2)
        q = np.empty((3, nvar))
        c = np.empty((3, nvar + 1))
        wl = np.empty(nvar)
        wr = np.empty(nvar)
        nfall += _pair_sides(W, grad, gc, i, j, d[0], d[1], d[2], nv, centroid,
                             lim if along[i] else NO_LIMITER, lim if along[j] else NO_LIMITER,
                             characteristic and area2 > 0.0, params, positive,
                             q[0], q[1], q[2], c[0], c[1], c[2], wl, wr)
        for v in range(nvar):
            WL[p, v] = wl[v]
            WR[p, v] = wr[v]
    return nfall


@threaded(cache=True)
def relative_signal_speed(W, v0, off, idx, params):
    """Per particle |v_i - v0_i| + c_i + max_j |v_j - v_i| (j over the neighbours).

    The first two terms are the CFL speed seen by a moving point (docs/time.md); the last
    bounds how fast the Riemann fans of the pairs spread relative to their interfaces
    (s_ij is the mean of the two transport speeds) and, for Lagrangian transport, how fast
    neighbours approach each other (a shock running into particles at rest).
    """
    n, nvar = W.shape
    d = nvar - 2
    out = np.empty(n)
    for i in prange(n):
        r2 = 0.0
        for a in range(d):
            u = W[i, 1 + a] - v0[i, a]
            r2 += u * u
        dv = 0.0
        for e in range(off[i], off[i + 1]):
            j = idx[e]
            q2 = 0.0
            for a in range(d):
                u = W[j, 1 + a] - W[i, 1 + a]
                q2 += u * u
            dv = max(dv, q2)
        out[i] = np.sqrt(r2) + np.sqrt(params[0] * W[i, d + 1] / W[i, 0]) + np.sqrt(dv)
    return out


@threaded(cache=True)
def local_gradients(x, h, w, off, idx, period, kid, W, want_B, want_grad, det_min, bounds,
                    B, grad, singular, want_range, Wmin, Wmax):
    """One gather pass per particle i (rows split in ``bounds`` chunks, one per thread):

    if want_B:     E_i^{ab} = sum_j w_j a_ij^a (x_j - x_i)^b and B_i = E_i^{-1} (I if |det E_i|
                   < det_min, flagged in ``singular``), as ``hybrid.particles.operators``;
    if want_grad:  grad[i, v] = B_i sum_j w_j (W_jv - W_iv) a_ij  (the renormalized gradient D W);
    if want_range: Wmin/Wmax[i, v] = min/max of W_jv over i and its kernel neighbours.
    (E is symmetric for the radial kernels: six scalars.)
    """
    n, dim = x.shape
    nvar = W.shape[1]
    for t in prange(bounds.shape[0] - 1):
        g = np.zeros((nvar, 3))
        Wi = np.empty(nvar)
        lo = np.empty(nvar)
        hi = np.empty(nvar)
        for i in range(bounds[t], bounds[t + 1]):
            ihi = 1.0 / h[i]
            sci = _kscale(h[i], dim, kid, 1)
            e00 = 0.0
            e01 = 0.0
            e02 = 0.0
            e11 = 0.0
            e12 = 0.0
            e22 = 0.0
            for v in range(nvar):
                g[v, 0] = 0.0
                g[v, 1] = 0.0
                g[v, 2] = 0.0
                Wi[v] = W[i, v]
                lo[v] = Wi[v]
                hi[v] = Wi[v]
            for e in range(off[i], off[i + 1]):
                j = idx[e]
                d0, d1, d2, r2 = pair_offset(x, i, j, period)
                r = np.sqrt(r2)
                if r <= 0.0:
                    continue
                c = w[j] * sci * _fprime(r * ihi, dim, kid) / r  # a_ij = (c / w_j) d
                if c == 0.0:
                    continue
                if want_B:
                    e00 -= c * d0 * d0
                    if dim > 1:
                        e01 -= c * d0 * d1
                        e11 -= c * d1 * d1
                    if dim > 2:
                        e02 -= c * d0 * d2
                        e12 -= c * d1 * d2
                        e22 -= c * d2 * d2
                if want_range:
                    for v in range(nvar):
                        Wj = W[j, v]
                        lo[v] = min(lo[v], Wj)
                        hi[v] = max(hi[v], Wj)
                if want_grad:
                    for v in range(nvar):
                        cf = c * (W[j, v] - Wi[v])
                        g[v, 0] += cf * d0
                        if dim > 1:
                            g[v, 1] += cf * d1
                        if dim > 2:
                            g[v, 2] += cf * d2
            if want_range:
                for v in range(nvar):
                    Wmin[i, v] = lo[v]
                    Wmax[i, v] = hi[v]
            if want_B:
                if dim == 1:
                    det = e00
                elif dim == 2:
                    det = e00 * e11 - e01 * e01
                else:
                    det = (e00 * (e11 * e22 - e12 * e12) - e01 * (e01 * e22 - e12 * e02)
                           + e02 * (e01 * e12 - e11 * e02))
                singular[i] = not (abs(det) >= det_min)
                if singular[i]:
                    for a in range(dim):
                        for b in range(dim):
                            B[i, a, b] = 1.0 if a == b else 0.0
                elif dim == 1:
                    B[i, 0, 0] = 1.0 / det
                elif dim == 2:
                    B[i, 0, 0] = e11 / det
                    B[i, 0, 1] = -e01 / det
                    B[i, 1, 0] = -e01 / det
                    B[i, 1, 1] = e00 / det
                else:
                    B[i, 0, 0] = (e11 * e22 - e12 * e12) / det
                    B[i, 0, 1] = (e02 * e12 - e01 * e22) / det
                    B[i, 0, 2] = (e01 * e12 - e02 * e11) / det
                    B[i, 1, 0] = (e12 * e02 - e01 * e22) / det
                    B[i, 1, 1] = (e00 * e22 - e02 * e02) / det
                    B[i, 1, 2] = (e02 * e01 - e00 * e12) / det
                    B[i, 2, 0] = (e01 * e12 - e11 * e02) / det
                    B[i, 2, 1] = (e01 * e02 - e00 * e12) / det
                    B[i, 2, 2] = (e00 * e11 - e01 * e01) / det
            if want_grad:
                for v in range(nvar):
                    for a in range(dim):
                        sg = 0.0
                        for b in range(dim):
                            sg += B[i, a, b] * g[v, b]
                        grad[i, v, a] = sg


#: pairs within this relative distance of the support radius are round-off pairs (a lattice
#: neighbour at r = 2h computed at 2h (1 - 1e-16)): no face for the Barth-Jespersen bound
SUPPORT_ROUNDOFF = 1e-9


@njit(cache=True, inline="always")
def _overlap(r, hi, hj, kid):
    """Whether the pair at distance r > 0 is a face: r within the kernel support of h_i or
    h_j, not merely by round-off."""
    if not r > 0.0:
        return False
    return r < (1.0 - SUPPORT_ROUNDOFF) * support_factor(kid) * max(hi, hj)


@threaded(cache=True)
def limit_barth_jespersen(x, h, off, idx, period, kid, W, cen, centroid, grad):
    """grad[i, v] *= alpha_iv, the particle-wise Barth-Jespersen factor: the largest alpha in
    [0, 1] such that the values reconstructed at all pair midpoints m_ij = (x_i + x_j)/2,
    W_iv + alpha grad W_iv . (m_ij - xbar_i), stay within the min and max of W_v over i and
    its neighbours (the local maximum principle of the FV limiter, the pair midpoints as the
    faces; xbar_i = x_i + cen_i if ``centroid`` else x_i). The pairs that count are those
    within the kernel support of h_i or h_j (``_overlap``: with a variable h, A_ij may be
    non-zero where W(r, h_i) = 0); the others of the list do not, nor do the pairs at the
    support radius up to round-off (a lattice neighbour at exactly 2h, A_ij ~ 1e-30)."""
    n, dim = x.shape
    nvar = W.shape[1]
    for i in prange(n):
        d = np.zeros(3)
        lo = np.empty(nvar)
        hi = np.empty(nvar)
        for v in range(nvar):
            lo[v] = W[i, v]
            hi[v] = W[i, v]
        for e in range(off[i], off[i + 1]):
            j = idx[e]
            r = np.sqrt(pair_offset(x, i, j, period)[3])
            if not _overlap(r, h[i], h[j], kid):
                continue
            for v in range(nvar):
                lo[v] = min(lo[v], W[j, v])
                hi[v] = max(hi[v], W[j, v])
        for v in range(nvar):
            wi = W[i, v]
            floor = noise_floor(wi, lo[v], hi[v])
            alpha = 1.0
            for e in range(off[i], off[i + 1]):
                j = idx[e]
                d[0], d[1], d[2], r2 = pair_offset(x, i, j, period)
                r = np.sqrt(r2)
                if not _overlap(r, h[i], h[j], kid):
                    continue
                den = 0.0
                for a in range(dim):
                    off_a = -0.5 * d[a] - cen[i, a] if centroid else -0.5 * d[a]
                    den += grad[i, v, a] * off_a
                alpha = min(alpha, bounded_phi(BARTH_JESPERSEN, wi, lo[v], hi[v], den, floor, 0.0))
            if alpha < 1.0:
                for a in range(dim):
                    grad[i, v, a] *= alpha


def _exchange(args):
    """The SPH-ALE exchange, fused: for every pair i < j of the symmetric CSR list,

        A_ij (+ |A_ij| (mu_i - mu_j) if ``corrected``), n = A/|A|, s = (v0_i + v0_j)/2 . n,
        W_L, W_R (MUSCL along d_ij, as ``pair_states``), G = |A| FLUX(n, W_L, W_R; s),
        acc[t, i] -= G,  acc[t, j] += G   (t = the thread's chunk of rows: no race)
        accw[t, i] += A . v0_ij, accw[t, j] -= A . v0_ij   (if ``want_w``).

    With ``centroid`` the increments start from the cell centroids: gc[i, v] =
    2 grad W_iv . c_i (``centroid_terms``) is subtracted from the pair increments of i.
    With ``characteristic`` the pair limiter acts on the characteristic components along
    n_ij (linearised about the pair's mean rho and c) of W_j - W_i and of the increments.
    acc[t] and accw[t] are zeroed here, by their own thread.

    Returns the number of reconstructed sides that fell back to first order. Compiled once
    per flux (``EXCHANGE``, see ``hybrid.fluxes.registry``). The arguments come in three
    tuples, args = (geo, rec, out) (``SPHALE.rhs``): geo = (x, h, w, off, idx, period, kid,
    B, renormalize, mu, corrected), rec = (W, grad, gc, centroid, v0, lim, order, params,
    characteristic, positive), out = (bounds, acc, accw, want_w).
    """
    geo, rec, out = args
    x, h, w, off, idx, period, kid, B, renormalize, mu, corrected = geo
    W, grad, gc, centroid, v0, lim, order, params, characteristic, positive = rec
    bounds, acc, accw, want_w = out
    n, dim = x.shape
    nvar = W.shape[1]
    nt = bounds.shape[0] - 1
    falls = np.zeros(nt, dtype=np.int64)
    for t in prange(nt):
        for k in range(acc.shape[1]):
            for v in range(nvar):
                acc[t, k, v] = 0.0
        for k in range(accw.shape[1]):
            accw[t, k] = 0.0
        nv = np.zeros(dim)
        WL = np.zeros(nvar)
        WR = np.zeros(nvar)
        F = np.zeros(nvar)
        qd = np.zeros(nvar)
        qi = np.zeros(nvar)
        qj = np.zeros(nvar)
        cd = np.zeros(nvar + 1)
        ci = np.zeros(nvar + 1)
        cj = np.zeros(nvar + 1)
        nf = 0
        for i in range(bounds[t], bounds[t + 1]):
            ihi = 1.0 / h[i]
            sci = _kscale(h[i], dim, kid, 1)
            for e in range(off[i], off[i + 1]):
                j = idx[e]
                if j <= i:
                    continue
                d0, d1, d2, A0, A1, A2 = pair_area(x, h, w, i, j, period, dim, kid, B,
                                                   renormalize, mu, corrected, ihi, sci)
                area2 = A0 * A0 + A1 * A1 + A2 * A2
                if not area2 > 0.0:
                    continue
                area = np.sqrt(area2)
                ia = 1.0 / area
                nv[0] = A0 * ia
                sv = 0.5 * (v0[i, 0] + v0[j, 0]) * nv[0]
                if dim > 1:
                    nv[1] = A1 * ia
                    sv += 0.5 * (v0[i, 1] + v0[j, 1]) * nv[1]
                if dim > 2:
                    nv[2] = A2 * ia
                    sv += 0.5 * (v0[i, 2] + v0[j, 2]) * nv[2]
                if want_w:
                    fw = sv * area
                    accw[t, i] += fw
                    accw[t, j] -= fw
                if order == 1:
                    for v in range(nvar):
                        WL[v] = W[i, v]
                        WR[v] = W[j, v]
                else:
                    nf += _pair_sides(W, grad, gc, i, j, d0, d1, d2, nv, centroid, lim, lim,
                                      characteristic, params, positive, qd, qi, qj, cd, ci, cj,
                                      WL, WR)
                FLUX(nv, WL, WR, sv, params, F)  # noqa: F821 (a global of each compiled copy)
                add_pair_flux(acc, t, i, j, area, F)
        falls[t] = nf
    return falls.sum()


#: the fused exchange kernel of every registered flux, by name (``hybrid.fluxes.registry``)
EXCHANGE = flux_kernels(_exchange)


@threaded(cache=True)
def count_free_pairs(off, idx, fixed, cut, counts):
    """counts[i] = entries of row i of a CSR list whose two ends are not both fixed and
    neither is cut (pairs that the exchange leaves to a coupling layer)."""
    for i in prange(off.shape[0] - 1):
        c = 0
        for e in range(off[i], off[i + 1]):
            j = idx[e]
            if not (fixed[i] and fixed[j]) and not cut[i] and not cut[j]:
                c += 1
        counts[i] = c


@threaded(cache=True)
def fill_free_pairs(off, idx, fixed, cut, noff, nidx):
    """The entries counted by ``count_free_pairs``, in order, into the CSR (noff, nidx)."""
    for i in prange(off.shape[0] - 1):
        k = noff[i]
        for e in range(off[i], off[i + 1]):
            j = idx[e]
            if not (fixed[i] and fixed[j]) and not cut[i] and not cut[j]:
                nidx[k] = j
                k += 1


class Configuration:
    """One particle configuration, computed on demand and cached by the scheme.

    Rows 0..n-1 are the state's particles (fluid and buffers), rows n..n_all-1 the mirror
    images of ghost walls (``src``: their sources, ``refl``: the axes mirrored, ``vw``: the
    wall velocity along them). ``geo`` holds positions, h, the gather volumes and the
    neighbour lists of all rows; ``w`` the volumes the pairs use; ``fixed`` (n_all,) the rows
    whose rates are not integrated (buffers, images); ``donor`` the fluid particle each
    buffer takes its inside state from; ``wall`` = (particle, wall, A_i^wall) of weak walls.
    Cached on demand: B_i, the closure multipliers mu, r_i = sum_j A_ij (+ A_i^wall), the
    cell centroid offsets c_i and cell volumes w^A_i."""

    def __init__(self, geo, w, n, fixed, src=None, refl=None, vw=None, img_wall=None,
                 donor=None, wall=None, key=None):
        self.geo = geo
        self.w = w
        self.n = n
        self.n_all = geo.x.shape[0]
        self.fixed = fixed
        dim = geo.x.shape[1]
        self.src = np.zeros(0, dtype=np.int64) if src is None else src
        self.refl = np.zeros((0, dim), dtype=bool) if refl is None else refl
        self.vw = np.zeros((0, dim)) if vw is None else vw
        self.img_wall = np.zeros(0, dtype=np.int64) if img_wall is None else img_wall
        self.donor = donor
        self.wall = wall
        self.key = key
        self.pairs = None
        self.B = None
        self.mu = None
        self.rsum = None
        self.cen = None
        self.wA = None

    @property
    def images(self) -> int:
        return self.n_all - self.n

    def mirror_states(self, W):
        """W (n, nvar) -> W_all (n_all, nvar): images take their source's state with the
        velocity reflected about the wall's."""
        if not self.images:
            return W
        d = self.geo.x.shape[1]
        Wi = W[self.src].copy()
        Wi[:, 1:1 + d] = mirror_vectors(Wi[:, 1:1 + d], self.refl, self.vw)
        return np.ascontiguousarray(np.concatenate([W, Wi]))

    def mirror_velocities(self, v0):
        if not self.images:
            return v0
        return np.ascontiguousarray(np.concatenate([v0, mirror_vectors(v0[self.src], self.refl,
                                                                       self.vw)]))


class SPHALE(ParticleScheme):
    """SPH-ALE with Riemann-solver pair fluxes, MUSCL along pairs, any transport field and
    the particle boundaries of ``hybrid.boundary.particles``."""

    name = "sph-ale"
    PARAMS = {
        "name": Param("sph-ale", str),
        "flux": Param("hllc", str, "pair flux: " + " | ".join(FLUXES), one_of(*FLUXES)),
        "order": Param(2, int, "1 (first order) or 2 (MUSCL along pairs)", one_of(1, 2)),
        "limiter": Param("minmod", str, "pair limiter: " + " | ".join(PAIR_LIMITERS)
                         + ", or particle-wise: " + " | ".join(PARTICLE_LIMITERS),
                         one_of(*LIMITERS)),
        "form": Param("renormalized", str, "A_ij: " + " | ".join(FORMS), one_of(*FORMS)),
        "correction": Param("none", str, "none | free_stream (close sum_j A_ij = 0 per particle)",
                            one_of(*CORRECTIONS)),
        "volumes": Param("geometry", str, "geometry (gather) | integrated (dw/dt = w div_h v0)",
                         one_of(*VOLUMES)),
        "variables": Param("primitive", str, "pair limiting of: primitive (rho, v, p) | "
                           "characteristic (components along n_ij)", one_of(*VARIABLES)),
        "reconstruction": Param("centroid", str, "MUSCL origin: centroid (of the particle's cell "
                                "bounded by the pair faces) | particle (x_i)",
                                one_of(*RECONSTRUCTIONS)),
        "transport": Param("lagrangian", (str, dict),
                           "lagrangian | eulerian | prescribed | regularized, or a table "
                           "{type = ..., ...} (hybrid.ale)", check_transport),
        "walls": Param("ghost", str, "particle walls: ghost (mirror images across the sides of "
                       "the box) | weak (the weak-form boundary term; any shape; needs "
                       "correction = 'free_stream' and volumes = 'integrated')",
                       one_of(*WALL_METHODS)),
    }

    def __init__(self, case, law, flux="hllc", order=2, limiter="minmod", form="renormalized",
                 volumes="geometry", transport="lagrangian", correction="none", hancock=False,
                 reconstruction="centroid", variables="primitive", walls="ghost"):
        super().__init__(case, law)
        if form == "constant_h" and self.variable_h:
            raise CaseError("scheme.form = 'constant_h' needs particles.smoothing = 'constant' "
                            "(use 'weak' or 'renormalized' with a variable h)")
        self.flux_name = flux
        self.order = int(order)
        self.limiter_name = limiter
        self.bj = limiter == "barth_jespersen"
        self.reconstruction = reconstruction
        self.centroid = reconstruction == "centroid" and self.order == 2
        self.variables = variables
        self.characteristic = variables == "characteristic" and not self.bj
        self.lim = PHI_ORDER.index("none" if self.bj else limiter)
        self.positive = np.array([0, law.nvar - 1], dtype=np.int64)  # density, pressure
        self.form = form
        self.renormalize = form == "renormalized"
        self.correction = correction
        self.volumes = volumes
        self.transport = get_transport(transport, law.dim)
        self.moves = self.transport.moves
        self.integrate_w = volumes == "integrated" and self.moves
        self.hancock = bool(hancock) and self.order == 2
        if self.hancock and self.integrate_w:
            raise CaseError("time.integrator = 'hancock' needs scheme.volumes = 'geometry' when the "
                            "particles move (use ssp_rk2 or ssp_rk3 with integrated volumes)")
        self.wall_method = walls
        self.bnd = ParticleBoundaries(case, law, self.bounds, self.box.periodic, self._cell,
                                      walls)
        self.ghost_walls = walls == "ghost" and bool(self.bnd.walls)
        self.weak_walls = walls == "weak" and self.bnd.has_walls
        if self.weak_walls:
            if correction != "free_stream":
                raise CaseError("scheme.walls = 'weak' needs scheme.correction = 'free_stream' "
                                "(the pair vectors must close with the wall's: sum_j A_ij + "
                                "A_i^wall = 0)")
            if volumes != "integrated":
                raise CaseError("scheme.walls = 'weak' needs scheme.volumes = 'integrated' "
                                "(gather volumes are truncated at a wall)")
        self._walls = self.bnd.all_walls(depth=self._layers * float(np.max(self._cell)))
        self._side_walls = self._walls[:len(self.bnd.walls)]
        self.wall_names = [wl.tag for wl in self._walls]
        self._vwall = np.ascontiguousarray(np.array([wl.velocity for wl in self._walls]).reshape(-1, law.dim))
        self.walls_move = bool(np.any(self._vwall != 0.0))
        self.dt = 0.0
        self._pairs = None
        self._upper = None
        self._acc = None
        self._prim = None
        self._cfg = None
        self._pop = None
        self._images = None
        #: the coupling layer of a hybrid run (``hybrid.coupling``), None otherwise: it gives
        #: the buffers of coupled sides their state, receives what they receive, and
        #: extends the free-stream closure over the cells
        self.coupling = None
        self._mu = None  # last closure multipliers (warm start of the next solve)
        self._v0 = None
        self._v0_x = None
        self._t = 0.0
        self.fallbacks = 0
        self.n_singular = 0
        self.orphans = 0
        self.closure_iterations = 0
        self.closure_residual = 0.0
        self.timers = dict.fromkeys(("geometry", "gradients", "transport", "pair_flux", "other"), 0.0)
        #: the volume the fluid particles must fill (None: the gather volumes as they are).
        #: Set by a hybrid run: its particle box, so that cells and particles tile the domain.
        #: One factor scales every gather volume; the scheme's U = wU / w is unchanged by it
        #: (w, the pair vectors A_ij and w U all scale alike), the stored measure is not.
        self.tiled_volume = None
        #: neighbour lists in ascending index order (``hybrid.particles.neighbours``): the
        #: sums over a particle's neighbours then do not depend on the cell grid, on reused
        #: candidates or on the other particles of the set (MPI ranks sum as one process). A
        #: hybrid run keeps the cell-scan order: on a lattice its sums cancel a uniform flow's
        #: round-off exactly at the interface, where in index order that round-off grows (to
        #: 2e-7 in 1000 steps of the 2D free stream: the interface's instability, open)
        self.ordered = True

    @classmethod
    def from_case(cls, case, law):
        s = case["scheme"]
        s["transport"] = resolve_transport(s["transport"])  # the resolved table is written out
        return cls(case, law, flux=s["flux"], order=s["order"], limiter=s["limiter"],
                   form=s["form"], volumes=s["volumes"], transport=s["transport"],
                   correction=s["correction"], hancock=case["time"]["integrator"] == "hancock",
                   reconstruction=s["reconstruction"], variables=s["variables"],
                   walls=s["walls"])

    def check_boundary(self, boundary, periodic):
        """Every condition is supported (``ParticleBoundaries`` checks the geometry); a
        'nonreflecting' side needs the Euler equations (its incoming wave is acoustic)."""
        from hybrid.boundary.spec import kind

        for tag, spec in boundary.items():
            if kind(spec) == "nonreflecting" and self.law.name != "euler":
                raise CaseError(f"boundary.{tag} = 'nonreflecting' needs the Euler equations "
                                f"(physics law '{self.law.name}')")

    def _initial_lattice(self, case, bounds, counts, periodic, layers):
        """The particle set is built by ``initial_state`` (``ParticleBoundaries``)."""
        if case["particles"]["equal_mass"]:
            ini = case["initial"]
            if len(counts) != 1 or ini["type"] != "riemann":
                raise CaseError("particles.equal_mass needs a 1D case with initial.type = 'riemann'")

    def prepare_step(self, state, t, dt):
        """The MUSCL-Hancock predictor needs dt."""
        self.dt = dt
        self._t = t

    def after_stage(self, state, t):
        self._t = t

    # -- the particle set ------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Particles of the current set (fluid and buffers)."""
        return int(self._pop["x"].shape[0])

    @property
    def active(self) -> np.ndarray:
        """The fluid particles of the current set."""
        return self._pop["kind"] == FLUID

    @property
    def frozen(self) -> np.ndarray:
        """The buffers of the current set (the particles whose rates are not integrated)."""
        return self._pop["kind"] != FLUID

    def _view(self, x):
        """The current particle set at positions x (for ``geometry(x)``)."""
        return dict(self._pop, x=x)

    FIRST_ORDER_FALLBACK = True

    @contextmanager
    def first_order(self):
        """First-order pair fluxes (no reconstruction, no Hancock predictor) within the block."""
        saved = self.order, self.centroid, self.hancock
        self.order, self.centroid, self.hancock = 1, False, False
        try:
            yield
        finally:
            self.order, self.centroid, self.hancock = saved

    def geometry(self, x) -> Geometry:
        """The Geometry (all rows, images included) of the current set at positions x."""
        return self.configuration(self._view(x)).geo

    # -- configuration -------------------------------------------------------------------
    def configuration(self, state, t=None) -> Configuration:
        """The cached Configuration of the state's positions and volumes (at time t, where
        walls move)."""
        t = self._t if t is None else t
        tkey = t if self.walls_move else 0.0
        x = state["x"]
        ws = state.get("w")
        cfg = self._cfg
        if (cfg is not None and cfg.key[0] is x and cfg.key[1] is ws and cfg.key[2] == tkey
                and cfg.key[3] is state["kind"]):
            return cfg
        n, dim = x.shape
        kind = state["kind"]
        fluid = kind == FLUID
        buffers = np.flatnonzero(~fluid)
        h_state = np.ascontiguousarray(state["h"], dtype=np.float64)
        support = self.kernel.support
        src = refl = vw = wid = None
        x_all, h_all = x, h_state
        if self.ghost_walls:
            src, walls = self._image_members(state, t)
            pos, vw = image_positions(x, src, walls, self._side_walls, t)
            refl = walls >= 0
            wid = walls.max(axis=1)
            x_all = np.ascontiguousarray(np.concatenate([x, pos]))
            h_all = np.ascontiguousarray(np.concatenate([h_state, h_state[src]]))
        donor = (donors(x, fluid, state["side"], self.bnd.sides) if buffers.size
                 else np.full(n, -1, dtype=np.int64))
        if self.variable_h:
            res = adapt_smoothing_length(x_all, self.eta, self.kernel, self.box, h0=h_all)
            h_all, wg, nb = res.h.copy(), res.w.copy(), res.neighbours
            copied = False
            if src is not None and src.size:
                h_all[n:] = h_all[src]
                copied = True
            ok = buffers[donor[buffers] >= 0]
            if ok.size:
                h_all[ok] = h_all[donor[ok]]
                copied = True
            if copied:
                nb = find_neighbours(x_all, support * h_all, self.box, "symmetric")
            self._upper = None
        else:
            if self._pairs is None:
                self._pairs = ReusedPairList(self.verlet.skin, self.box, self.ordered)
            nb, ksum, upper = self._pairs.get(x_all, support * h_all, h_all, self.kernel.kid)
            wg = 1.0 / ksum
        if self.tiled_volume is not None:  # one factor: the fluid volumes tile the region
            wg = wg * (self.tiled_volume / float(wg[:n][fluid].sum()))
        # buffers: their gather volume (complete: the zone is two supports deep), in both
        # volume modes, so that the medium is the same on both sides of an open side
        w_all = np.array(state["w"], dtype=np.float64) if "w" in state else wg[:n].copy()
        w_all[buffers] = wg[buffers]
        if src is not None and src.size:
            w_all = np.concatenate([w_all, w_all[src]])
        w_all = np.ascontiguousarray(w_all)
        geo = Geometry(x_all, h_all, wg, nb)
        fixed = np.ones(x_all.shape[0], dtype=bool)
        fixed[:n] = ~fluid
        wall = None
        if self.weak_walls:
            wp, wk, wA, orphans = weak_wall_vectors(self._walls, t, x, h_all[:n], w_all[:n],
                                                    self.kernel, np.ones(n, dtype=bool))
            keep = ~fixed[wp]  # buffers are fixed ends: their wall share is not needed
            wall = (wp[keep], wk[keep], np.ascontiguousarray(wA[keep]))
            self.orphans = int(orphans)
        cfg = Configuration(geo, w_all, n, fixed, src, refl, vw, wid, donor, wall,
                            key=(x, ws, tkey, state["kind"]))
        cfg.kind, cfg.side, cfg.gid = state["kind"], state["side"], state["gid"]
        if not self.variable_h:
            self._upper = (geo, upper)
        self._cfg = cfg
        return cfg

    def _image_members(self, state, t):
        """(source, walls) of the mirror images (``mirror_images``): every particle within a
        kernel support of a wall side has its images. The set is kept while it still covers
        them (a stable set lets the neighbour candidates be reused) and rebuilt with a margin
        of a Verlet skin when a particle comes within reach from outside it."""
        x = state["x"]
        h = np.asarray(state["h"])
        reach = self.kernel.support * float(h.max())
        base = len(self._side_walls) + 1

        def keys(src, walls):  # one integer per image: its source and its walls
            return src * base ** walls.shape[1] + ((walls + 1) * base ** np.arange(walls.shape[1])).sum(axis=1)

        cache = self._images
        if cache is not None and cache[0] is state["gid"]:
            need = keys(*mirror_images(x, self._side_walls, t, reach))
            if np.isin(need, cache[3]).all():
                return cache[1], cache[2]
        src, walls = mirror_images(x, self._side_walls, t, reach * (1.0 + self.verlet.skin))
        self._images = (state["gid"], src, walls, keys(src, walls))
        return src, walls

    # -- checkpoints -------------------------------------------------------------------
    def checkpoint_arrays(self, state):
        """The configuration of the state (positions, h, gather volumes and neighbour lists
        of all rows, images and their walls, volumes, fixed rows, donors, weak-wall vectors,
        the upper pair list and mu if computed: computed here as the next step would first,
        so that the restored run starts from it instead of solving again from another
        guess), the mirror-image set, the reused pair candidates, the closure's warm start and
        the time the scheme last saw (``Scheme.checkpoint_arrays``)."""
        cfg = self.configuration(state)
        geo = cfg.geo
        out = {"t": np.float64(self._t), "cfg/x": geo.x, "cfg/h": geo.h, "cfg/wg": geo.w,
               **geo.neighbours.arrays("cfg/nb_"), "cfg/w": cfg.w, "cfg/fixed": cfg.fixed,
               "cfg/src": cfg.src, "cfg/refl": cfg.refl, "cfg/vw": cfg.vw,
               "cfg/img_wall": cfg.img_wall}
        if cfg.donor is not None:
            out["cfg/donor"] = cfg.donor
        if cfg.wall is not None:
            out["cfg/wall_particle"], out["cfg/wall_index"], out["cfg/wall_A"] = cfg.wall
        if cfg.mu is not None:
            out["cfg/mu"] = cfg.mu
        if self._upper is not None and self._upper[0] is geo:
            out["cfg/upper_offsets"], out["cfg/upper_index"] = self._upper[1]
        if self._images is not None and self._images[0] is state["gid"]:
            out["images/src"], out["images/walls"], out["images/keys"] = self._images[1:]
        if self._pairs is not None:
            out.update(prefixed("pairs/", self._pairs.checkpoint_arrays()))
        if self._mu is not None:
            out["mu"] = self._mu
        return out

    def restore_arrays(self, arrays, state):
        self._t = float(arrays["t"])
        self._pop = state
        if "cfg/x" not in arrays:  # a checkpoint of an MPI run: caches rebuilt from the state
            self._cfg = self._prim = self._pairs = self._images = self._upper = None
            self._mu = None
            return
        pairs = unprefixed("pairs/", arrays)
        if pairs:
            if self._pairs is None:
                self._pairs = ReusedPairList(self.verlet.skin, self.box, self.ordered)
            self._pairs.restore_arrays(pairs)
        if "images/src" in arrays:
            self._images = (state["gid"], arrays["images/src"], arrays["images/walls"],
                            arrays["images/keys"])
        self._mu = arrays.get("mu")
        x = state["x"]
        x_all = x if arrays["cfg/x"].shape == x.shape else np.ascontiguousarray(arrays["cfg/x"])
        nb = Neighbours.from_arrays(arrays, "cfg/nb_", self.box, x.shape[1])
        geo = Geometry(x_all, arrays["cfg/h"], arrays["cfg/wg"], nb)
        wall = ((arrays["cfg/wall_particle"], arrays["cfg/wall_index"], arrays["cfg/wall_A"])
                if "cfg/wall_particle" in arrays else None)
        cfg = Configuration(geo, arrays["cfg/w"], x.shape[0], arrays["cfg/fixed"],
                            arrays["cfg/src"], arrays["cfg/refl"], arrays["cfg/vw"],
                            arrays["cfg/img_wall"], arrays.get("cfg/donor"), wall,
                            key=(x, state.get("w"), self._t if self.walls_move else 0.0,
                                 state["kind"]))
        cfg.kind, cfg.side, cfg.gid = state["kind"], state["side"], state["gid"]
        cfg.mu = arrays.get("cfg/mu")
        self._cfg = cfg
        self._upper = ((geo, (arrays["cfg/upper_offsets"], arrays["cfg/upper_index"]))
                       if "cfg/upper_offsets" in arrays else None)
        self._prim = None

    def _pair_list(self, cfg):
        """(offsets, index) the exchange loops over: the upper list j > i of the
        configuration when ``geometry`` made one, else the whole symmetric list (the
        exchange skips j <= i); without the pairs of two fixed ends (buffers, images: they
        exchange nothing that counts), and without the pairs of coupled buffers (the coupling
        layer exchanges those, ``hybrid.coupling.layer``)."""
        if cfg.pairs is not None:
            return cfg.pairs
        u = self._upper
        if u is not None and u[0] is cfg.geo:
            off, idx = u[1]
        else:
            nb = cfg.geo.neighbours
            off, idx = nb.offsets, nb.index
        if cfg.fixed.any():
            cut = np.zeros(cfg.n_all, dtype=np.bool_)
            if self.coupling is not None:  # the coupling layer exchanges with its buffers
                cut[self.coupling.coupled_rows(self.coupling.view(cfg))] = True
            counts = np.empty(off.shape[0] - 1, dtype=np.int64)
            count_free_pairs(off, idx, cfg.fixed, cut, counts)
            noff = np.zeros(off.shape[0], dtype=np.int64)
            np.cumsum(counts, out=noff[1:])
            nidx = np.empty(int(noff[-1]), dtype=np.int64)
            fill_free_pairs(off, idx, cfg.fixed, cut, noff, nidx)
            off, idx = noff, nidx
        cfg.pairs = (off, idx)
        return cfg.pairs

    def _geom_args(self, cfg):
        nb = cfg.geo.neighbours
        return (cfg.geo.x, cfg.geo.h, cfg.w, nb.offsets, nb.index,
                np.ascontiguousarray(nb.period, dtype=np.float64), self.kernel.kid)

    def _chunks(self, cfg):
        off = cfg.geo.neighbours.offsets
        return chunk_bounds(off.shape[0] - 1, get_num_threads(), off)

    # -- state -------------------------------------------------------------------------
    def initial_state(self, primitive_at):
        p = self.pcfg
        layers = p["buffer"] if p["buffer"] >= 0 else buffer_layers(self.kernel, self.eta)
        x, kind, side = self.bnd.initial_particles(self._counts, float(p["perturbation"]),
                                                   int(p["seed"]), layers)
        if p["equal_mass"]:
            x, kind, side = self._equal_mass_line(kind, side)
        n = x.shape[0]
        cellvol = float(np.prod(self._cell))
        pop = new_population(x, self.law.nvar, kind, side)
        state = {"x": x, "h": np.full(n, self.eta * cellvol ** (1.0 / self.law.dim)), **pop}
        if p["equal_mass"]:
            state["h"] = self.eta * self._spacing
        if self.integrate_w or self.volumes == "integrated":
            state["w"] = np.full(n, cellvol) if self.weak_walls else None
        state["wU"] = np.zeros((n, self.law.nvar))
        self._pop = state
        if self.integrate_w or self.volumes == "integrated":
            if state["w"] is None:
                del state["w"]
                cfg = self.configuration(state, 0.0)
                state["w"] = np.ascontiguousarray(cfg.geo.w[:n])
                self._cfg = None
        self.bnd.check_inside(x, kind, 0.0)
        cfg = self.configuration(state, 0.0)
        W = np.ascontiguousarray(primitive_at(x), dtype=np.float64)
        state["wU"] = self.law.prim_to_cons(W) * cfg.w[:n, None]
        state["outflow"] = np.zeros(self.law.nvar)
        if self._walls:
            state["wall_impulse"] = np.zeros((len(self._walls), self.law.nvar))
        self._cfg = None
        self._prim = None
        return state

    def _equal_mass_line(self, kind, side):
        """The 1D equal-mass set-up: spacing dx_L left of x0, dx_L rho_L / rho_R right."""
        ini = self._case["initial"]
        bounds = self.bounds[0]
        dxl = (bounds[1] - bounds[0]) / self._counts[0]
        dxr = dxl * ini["left"]["rho"] / ini["right"]["rho"]
        layers = max(buffer_layers(self.kernel, self.eta), 1)
        x, frozen = graded_line(bounds[0], ini["x0"], bounds[1], dxl, dxr, layers)
        self._spacing = np.where(x[:, 0] < ini["x0"], dxl, dxr)
        side = assign_sides(x, self.bnd.sides)
        return x, np.where(side >= 0, BUFFER, FLUID).astype(np.int8), side

    def weights(self, state):
        if "w" in state:
            return state["w"]
        return self.configuration(state).w[:state["x"].shape[0]]

    def totals(self, state):
        return column_sums(state["wU"], state["kind"] == FLUID)

    def primitive(self, state):
        return self._primitive(state).copy()

    def _primitive(self, state):
        """W (n, nvar) of the state's particles: fluid from (w U)_i / w_i, buffers the
        outside state of their side's condition for their donor's state. Cached for the last
        (wU, w, configuration) (the CFL step, the rhs and the transport field of a stage share
        it; integrators never change a state in place); callers must not modify it."""
        wU = state["wU"]
        cfg = self.configuration(state)
        w = cfg.w[:wU.shape[0]]
        c = self._prim
        ckey = self.coupling.W_cells if self.coupling is not None else None
        if c is not None and c[0] is wU and c[1] is cfg and c[3] is ckey:
            return c[2]
        W = np.empty(wU.shape)
        extensive_to_primitive(np.ascontiguousarray(wU, dtype=np.float64),
                               np.ascontiguousarray(w, dtype=np.float64), self.params, W)
        if self.bnd.sides and not np.all(cfg.fixed[:cfg.n] == False):  # noqa: E712
            nbr = None
            if any(s.code == NONREFLECTING for s in self.bnd.sides):  # one-sided gradients
                nb = cfg.geo.neighbours
                nbr = (cfg.geo.x, nb.offsets, nb.index, nb.period, state["kind"] == FLUID)
            buffer_states(W, state["x"], state["side"], cfg.donor, self.bnd.sides,
                          self.law.gamma, W, nbr)
            if self.coupling is not None:
                self.coupling.buffer_states(state, W)
        self._prim = (wU, cfg, W, ckey)
        return W

    def max_dt(self, state, cfl):
        """dt = cfl min_i h_i / s_i over the state's particles (``signal_speed``)."""
        cfg = self.configuration(state)
        s = self.signal_speed(state, self._primitive(state))
        return cfl * float(np.min(cfg.geo.h[:cfg.n] / s))

    # -- per-configuration quantities ---------------------------------------------------
    def gradients(self, cfg, W_all, want_grad=None, want_range=False):
        """Fill cfg.B if missing (renormalized form or order 2) and return grad W
        (n_all, nvar, dim) when ``want_grad`` (default: order 2), in one gather pass; with
        ``want_range`` also (Wmin, Wmax) over each particle's neighbourhood, as (grad, range).
        Images take their source's B and gradients mirrored; buffers have zero gradients."""
        dim = self.law.dim
        n_all = cfg.n_all
        want_grad = self.order == 2 if want_grad is None else want_grad
        need_B = cfg.B is None and (self.renormalize or self.order == 2)
        grad = np.zeros((1, W_all.shape[1], dim))
        if cfg.B is None and not need_B:
            cfg.B = np.ascontiguousarray(np.broadcast_to(np.eye(dim), (n_all, dim, dim)))
        if not (need_B or want_grad or want_range):
            return grad
        B = cfg.B if cfg.B is not None else np.empty((n_all, dim, dim))
        if want_grad:
            grad = np.empty((n_all, W_all.shape[1], dim))
        singular = np.zeros(n_all, dtype=np.bool_)
        rng = np.empty((2,) + W_all.shape) if want_range else np.empty((2, 1, 1))
        local_gradients(*self._geom_args(cfg), W_all, need_B, want_grad, 1e-10, self._chunks(cfg),
                        B, grad, singular, want_range, rng[0], rng[1])
        if need_B:
            if cfg.images:
                B[cfg.n:] = mirror_matrices(B[cfg.src], cfg.refl)
            cfg.B = B
            self.n_singular = int(singular[:cfg.n][~cfg.fixed[:cfg.n]].sum())
        if want_grad and self.bj:
            nb = cfg.geo.neighbours
            limit_barth_jespersen(cfg.geo.x, cfg.geo.h, nb.offsets, nb.index,
                                  np.ascontiguousarray(nb.period, dtype=np.float64),
                                  self.kernel.kid, W_all, self.centroids(cfg), self.centroid, grad)
        if want_grad:
            self._fix_gradients(cfg, grad)
        return (grad, rng) if want_range else grad

    def _fix_gradients(self, cfg, grad):
        """Buffers: zero gradients (first order on their side), coupled buffers the cells'
        (``hybrid.coupling``); images: mirrored sources."""
        buf = np.flatnonzero(cfg.fixed[:cfg.n])
        if buf.size:
            grad[buf] = 0.0
            if self.coupling is not None:  # coupled buffers: their cell's limited gradient
                self.coupling.buffer_gradients(cfg, grad)
        if cfg.images:
            grad[cfg.n:] = mirror_gradients(grad[cfg.src], cfg.refl)

    def _B(self, cfg):
        if cfg.B is None:
            self.gradients(cfg, np.zeros((cfg.n_all, 1)), want_grad=False)
        return cfg.B

    def pair_set(self, cfg) -> PairSet:
        """The unique pairs i < j with their A_ij (before any closure), as a PairSet."""
        nb = cfg.geo.neighbours
        i, j, dx, r = nb.unique_pairs(cfg.geo.x)
        A = np.empty_like(dx)
        pair_area_vectors(cfg.geo.h, cfg.w, dx, r, i, j, self.kernel.kid, self._B(cfg),
                          self.renormalize, A)
        return PairSet(i=i, j=j, A=A)

    def pair_sums(self, cfg) -> np.ndarray:
        """r_i = sum_j A_ij + A_i^wall (n_all, dim), before any closure correction."""
        if cfg.rsum is None:
            cfg.rsum = np.empty((cfg.n_all, self.law.dim))
            pair_vector_sums(*self._geom_args(cfg), self._B(cfg), self.renormalize, cfg.rsum)
            if cfg.wall is not None and cfg.wall[0].size:
                np.add.at(cfg.rsum, cfg.wall[0], cfg.wall[2])
        return cfg.rsum

    def centroids(self, cfg) -> np.ndarray:
        """c_i = xbar_i - x_i (n_all, dim), the centroid offsets of the particle cells (see
        ``cell_centroids``; with the closure's corrected A_ij when correction = 'free_stream');
        a (1, dim) dummy when the reconstruction starts from x_i. Images: mirrored sources;
        buffers: 0."""
        if not self.centroid:
            return np.zeros((1, self.law.dim))
        if cfg.cen is None:
            corrected = self.correction == "free_stream"
            mu = self.closure(cfg) if corrected else np.zeros((1, self.law.dim))
            cen = np.empty((cfg.n_all, self.law.dim))
            cfg.wA = np.empty(cfg.n_all)
            cell_centroids(*self._geom_args(cfg), self._B(cfg), self.renormalize, mu, corrected,
                           cen, cfg.wA)
            cen[np.flatnonzero(cfg.fixed[:cfg.n])] = 0.0
            if cfg.images:
                cen[cfg.n:] = np.where(cfg.refl, -cen[cfg.src], cen[cfg.src])
            cfg.cen = cen
        return cfg.cen

    def closure(self, cfg) -> np.ndarray:
        """The free-stream multipliers mu (n_all, dim) of the configuration (see
        close_pair_vectors): buffers and images are fixed ends; the weak-wall vectors are
        corrected along their own normals only (they stay normal to the wall: a stream along
        a wall sees no flux through it), so that sum_j A'_ij + A'_i^wall closes."""
        if cfg.mu is None:
            ps = self.pair_set(cfg)
            r = self.pair_sums(cfg)
            pi, pj, A, fixed = ps.i, ps.j, ps.A, cfg.fixed
            nodes = None
            if self.coupling is not None:  # coupled buffers contracted into their cells
                nodes, pi, pj, A, r, fixed = self.coupling.closure_graph(cfg, pi, pj, A, r, fixed)
            mu0 = self._mu if self._mu is not None and self._mu.shape == r.shape else None
            walls = (cfg.wall[0], cfg.wall[2]) if cfg.wall is not None else None
            mu, self.closure_iterations, self.closure_residual = self._close_pair_vectors(
                pi, pj, A, r, fixed, mu0, walls)
            self._mu = mu
            cfg.mu = np.ascontiguousarray(mu[:cfg.n_all] if nodes is None else mu[nodes])
            if self.coupling is not None:
                self.coupling.closed(cfg, mu)
        return cfg.mu

    def _close_pair_vectors(self, pi, pj, A, r, fixed, mu0, walls):
        """(mu, iterations, residual) of ``close_pair_vectors`` (an MPI rank solves across
        ranks, ``hybrid.mpi.closure``)."""
        return close_pair_vectors(pi, pj, A, r, fixed, mu0, walls=walls)

    def transport_velocity(self, state, t, W=None) -> np.ndarray:
        """v0 (n, dim) of the state's particles (fluid and buffers), with the approach to a
        wall slowed down next to it (``_wall_guard``)."""
        n = state["x"].shape[0]
        if not self.moves:
            return np.zeros((n, self.law.dim))
        if W is None:
            W = self._primitive(state)
        if type(self.transport) is Lagrangian:  # v0 = v: no context to build
            v0 = np.array(W[:, 1:1 + self.law.dim], dtype=np.float64, order="C")
            return self._adjust_transport(state, t, v0)
        cfg = self.configuration(state, t)
        W_all = cfg.mirror_states(W)
        ops = None
        if isinstance(self.transport, Regularized):
            ops = ParticleOperators(cfg.geo.x, cfg.w, cfg.geo.h, cfg.geo.neighbours,
                                    self.kernel.name)
        ctx = TransportContext(x=cfg.geo.x, t=t, W=W_all, c=self.law.sound_speed(W_all),
                               h=cfg.geo.h, ops=ops,
                               dstar_one=lambda: self.pair_sums(cfg) / cfg.w[:, None])
        v0 = np.ascontiguousarray(self.transport.velocity(ctx)[:n], dtype=np.float64)
        return self._adjust_transport(state, t, v0)

    def _adjust_transport(self, state, t, v0):
        """The transport field next to walls (``_wall_guard``)."""
        return self._wall_guard(state, t, v0)

    #: below this distance from a wall, in units of h, a particle's approach is slowed
    WALL_GUARD = 0.2

    def _wall_guard(self, state, t, v0):
        """Lagrangian particles do not stay off a wall by themselves (the fluid velocity at a
        particle near a wall is not exactly tangential): within d_g = WALL_GUARD h_i of the
        nearest wall, the normal speed towards it relative to the wall is scaled by
        (d / d_g)^2, so that the distance never reaches zero (dd/dt >= -a d^2 / d_g^2). An ALE
        transport velocity like any other: the pair fluxes account for it exactly."""
        if not self.bnd.has_walls:
            return v0
        x = state["x"]
        d, nrm, vw = self.bnd.nearest_wall(x, t)
        dg = self.WALL_GUARD * np.asarray(state["h"], dtype=np.float64)
        near = np.flatnonzero(d < dg)
        if near.size == 0:
            return v0
        rel = np.einsum("ij,ij->i", v0[near] - vw[near], nrm[near])
        towards = rel > 0.0
        f = np.clip(d[near] / dg[near], 0.0, 1.0) ** 2
        v0[near] -= ((1.0 - f) * np.where(towards, rel, 0.0))[:, None] * nrm[near]
        return v0

    # -- rhs ---------------------------------------------------------------------------
    def rhs(self, state, t):
        """Rates of the integrated keys (x, wU, outflow, wall_impulse, w) at the state.

        With time.integrator = 'hancock' (one stage per step, second order in time), the
        fluxes are those of the half step instead (MUSCL-Hancock, Toro §14.4, in the frame
        of the moving particles): with W and v0 at t^n, x^{n+1/2} = x + dt/2 v0, grad W of
        the t^n values on the configuration at x^{n+1/2}, and
            W^{n+1/2} = W - dt/2 ((A(W) - v0 I) grad W)   (clipped to the neighbours' range),
        the rates are the fluxes of W^{n+1/2} through the pairs at x^{n+1/2}, moving with the
        transport velocity v0^{n+1/2} of W^{n+1/2}, and dx/dt = v0^{n+1/2}: the forward-Euler
        stage of the integrator then makes the midpoint rule. Less robust than SSP-RK at
        strong blasts (the Sedov case fails with it: use ssp_rk2 there).

        Buffers and images take part in the exchange; what they receive left the domain
        (booked in ``outflow``; for images and weak walls also in ``wall_impulse``, per wall).
        """
        self._t = t
        tm = self.timers
        t0 = time.perf_counter()
        cfg = self.configuration(state, t)
        W = self._primitive(state)
        t1 = time.perf_counter()
        v0 = self.transport_velocity(state, t, W)
        self._v0, self._v0_x, self._t = v0, state["x"], t
        t2 = time.perf_counter()
        tm["geometry"] += t1 - t0
        tm["transport"] += t2 - t1
        if self.hancock:
            half = 0.5 * self.dt
            hstate = dict(state, x=state["x"] + half * v0) if self.moves else state
            cfg = self.configuration(hstate, t + half)
            t3 = time.perf_counter()
            W_all = cfg.mirror_states(W)
            grad, rng = self.gradients(cfg, W_all, want_range=True)
            Wh = self._predict(cfg, W_all, grad, rng, cfg.mirror_velocities(v0), half)
            W = Wh[:cfg.n]
            t4 = time.perf_counter()
            if self.moves:
                v0 = self.transport_velocity(hstate, t + half, W)
            tm["geometry"] += t3 - t2
            tm["gradients"] += t4 - t3
            tm["transport"] += time.perf_counter() - t4
        else:
            W_all = cfg.mirror_states(W)
            grad = self.gradients(cfg, W_all)
            tm["gradients"] += time.perf_counter() - t2
        W_all = cfg.mirror_states(W)
        v0_all = cfg.mirror_velocities(v0)
        t2 = time.perf_counter()
        corrected = self.correction == "free_stream"
        mu = self.closure(cfg) if corrected else np.zeros((1, self.law.dim))
        B = self._B(cfg)  # identity when B is not used
        t3 = time.perf_counter()
        poff, pidx = self._pair_list(cfg)
        bounds = chunk_bounds(poff.shape[0] - 1, get_num_threads(), poff)
        nt = bounds.shape[0] - 1
        nvar = W.shape[1]
        acc, accw = self._accumulators(nt, cfg.n_all, nvar)
        exchange = EXCHANGE[self.flux_name]
        gc = self._centroid_terms(cfg, grad, nvar)
        x, h, w, _, _, period, kid = self._geom_args(cfg)
        self.fallbacks = exchange((
            (x, h, w, poff, pidx, period, kid, B, self.renormalize, mu, corrected),
            (W_all, grad, gc, self.centroid, v0_all, self.lim, self.order, self.params,
             self.characteristic, self.positive),
            (bounds, acc, accw, self.integrate_w)))
        dU = np.empty((cfg.n_all, nvar))
        reduce_chunks(acc, dU)
        t4 = time.perf_counter()
        n = cfg.n
        dw_ = accw.sum(axis=0) if self.integrate_w else None
        impulse = np.zeros((len(self._walls), nvar))
        counted = self._counted_rows(state)  # the particles whose receipts this process books
        if cfg.images:
            if counted is None:
                np.add.at(impulse, cfg.img_wall, dU[n:])
            else:  # an MPI rank: the images of its owned particles
                own = counted[cfg.src]
                np.add.at(impulse, cfg.img_wall[own], dU[n:][own])
        if cfg.wall is not None and cfg.wall[0].size:
            wp, wk, wA = cfg.wall
            if corrected:
                wA = corrected_wall_vectors(wp, wA, mu)
            if counted is not None:  # an MPI rank: the walls of its owned particles
                own = counted[wp]
                wp, wk, wA = wp[own], wk[own], np.ascontiguousarray(wA[own])
            wall_fluxes(wp, wk, wA, W_all, self._vwall, self.params, dU, impulse,
                        dw_ if self.integrate_w else np.zeros(1), self.integrate_w)
        fixed = cfg.fixed
        buffers = np.flatnonzero(fixed[:n])
        dU = dU[:n]
        if self.coupling is not None:  # the pairs with coupled buffers: the layer's
            coupled = self.coupling.coupled_rows(state)
            self.coupling.exchange(cfg, W_all, grad, gc, v0_all, dU)
            buffers = np.setdiff1d(buffers, coupled, assume_unique=True)
            dU[coupled] = 0.0
        booked = buffers if counted is None else buffers[counted[buffers]]
        out = {"wU": dU, "outflow": column_sums(dU, booked) + column_sums(impulse)}
        if self._walls:
            out["wall_impulse"] = impulse
        dU[buffers] = 0.0
        if self.moves:
            out["x"] = v0
        if self.integrate_w:
            dw_ = np.ascontiguousarray(dw_[:n])
            dw_[fixed[:n]] = 0.0
            out["w"] = dw_
        tm["transport"] += t3 - t2
        tm["pair_flux"] += t4 - t3
        tm["other"] += time.perf_counter() - t4
        return out

    def _accumulators(self, nt, n_all, nvar):
        """The per-thread accumulators (reused between calls; the exchange zeroes them)."""
        shape = (nt, n_all, nvar), (nt, n_all if self.integrate_w else 1)
        if self._acc is None or self._acc[0].shape != shape[0] or self._acc[1].shape != shape[1]:
            self._acc = (np.empty(shape[0]), np.empty(shape[1]))
        return self._acc

    def _centroid_terms(self, cfg, grad, nvar):
        """gc (n_all, nvar) = 2 grad W . c of the exchange (a dummy without centroids)."""
        if not (self.centroid and self.order == 2):
            return np.zeros((1, nvar))
        gc = np.empty((cfg.n_all, nvar))
        centroid_terms(grad, self.centroids(cfg), gc)
        return gc

    def _predict(self, cfg, W_all, grad, rng, v0_all, half):
        """W^{n+1/2} (n_all rows) of the Hancock step: the quasi-linear primitive form in the
        frame of the moving particles (``hybrid.physics.euler.primitive_time_derivative``),
        clipped to [Wmin, Wmax] of the neighbourhood; buffers keep W (those of a hybrid
        run's coupling layer take their host cell's prediction), images mirror their source's
        prediction."""
        Wh = np.empty_like(W_all)
        primitive_time_derivative(W_all, grad, self.params, half, Wh, np.ascontiguousarray(v0_all))
        np.clip(Wh, rng[0], rng[1], out=Wh)
        buf = np.flatnonzero(cfg.fixed[:cfg.n])
        Wh[buf] = W_all[buf]
        if self.coupling is not None and self.coupling.W_half is not None:
            self.coupling.buffer_states(self.coupling.view(cfg), Wh, half=True)
        return cfg.mirror_states(Wh[:cfg.n])

    def reference_rhs(self, state, t):
        """The same rates through the generic pair machinery (``PairSet`` arrays, per-pair
        states, ``hybrid.pairs.accumulate_pair_fluxes``): a slow reference for tests
        (no weak walls)."""
        from hybrid.pairs import accumulate_pair_fluxes

        cfg = self.configuration(state, t)
        W = self.primitive(state)
        W_all = cfg.mirror_states(W)
        grad = self.gradients(cfg, W_all)
        v0_all = cfg.mirror_velocities(self.transport_velocity(state, t, W))
        ps = self.pair_set(cfg)
        if self.correction == "free_stream":
            mu = self.closure(cfg)
            ps.A += np.linalg.norm(ps.A, axis=1)[:, None] * (mu[ps.i] - mu[ps.j])
        i, j, dx, _ = cfg.geo.neighbours.unique_pairs(cfg.geo.x)
        npairs, nvar = len(ps), W.shape[1]
        WL, WR, s = np.empty((npairs, nvar)), np.empty((npairs, nvar)), np.empty(npairs)
        pair_states(i, j, dx, ps.A, W_all, grad, self._centroid_terms(cfg, grad, nvar),
                    self.centroid, v0_all, self.lim, self.order, WL, WR, s, self.characteristic,
                    self.params, self.positive, np.ones(cfg.n_all, dtype=np.bool_))
        dU = np.zeros((cfg.n_all, nvar))
        accumulate_pair_fluxes(self.flux_name, ps, s, WL, WR, self.params, dU)
        n = cfg.n
        impulse = np.zeros((len(self._walls), nvar))
        if cfg.images:
            np.add.at(impulse, cfg.img_wall, dU[n:])
        buffers = np.flatnonzero(cfg.fixed[:n])
        dU = dU[:n]
        out = {"wU": dU, "outflow": column_sums(dU, buffers) + column_sums(impulse)}
        if self._walls:
            out["wall_impulse"] = impulse
        dU[buffers] = 0.0
        if self.moves:
            out["x"] = v0_all[:n]
        if self.integrate_w:
            dw_ = np.zeros(cfg.n_all)
            volume_rate(ps.i, ps.j, ps.A, v0_all, dw_)
            dw_ = dw_[:n]
            dw_[buffers] = 0.0
            out["w"] = dw_
        return out

    # -- time step -----------------------------------------------------------------------
    def signal_speed(self, state, W):
        """|v - v0| + c + max_j |v_j - v_i| of the state's particles (``relative_signal_speed``
        over the configuration, images included as neighbours)."""
        if self._v0 is not None and self._v0_x is state["x"] and self._v0.shape[0] == W.shape[0]:
            v0 = self._v0
        else:
            v0 = self.transport_velocity(state, self._t, W)
        cfg = self.configuration(state)
        nb = cfg.geo.neighbours
        s = relative_signal_speed(np.ascontiguousarray(cfg.mirror_states(W)),
                                  cfg.mirror_velocities(v0), nb.offsets, nb.index, self.params)
        return s[:cfg.n]

    # -- between steps: buffers -----------------------------------------------------------
    def between_steps(self, state, t):
        """Open sides: fluid particles beyond a side become buffers (what they carry leaves),
        buffers back inside become fluid (what they carry enters), buffers beyond the zone
        are removed and new ones created where the flow comes in (``hybrid.boundary.
        openings``); the variable-h guesses follow the last solve. Walls: no fluid particle
        may lie inside one."""
        self._t = t
        if self.variable_h:
            cfg = self.configuration(state, t)
            state = dict(state, h=np.ascontiguousarray(cfg.geo.h[:cfg.n]))
        if self.bnd.sides:
            state = self._update_buffers(state, t)
        if self.bnd.has_walls:
            fluid = state["kind"] == FLUID
            d = self.bnd.wall_distance(state["x"][fluid], t)
            if np.any(d < 0.0):
                k = int(np.argmin(d))
                raise SolverError(f"a fluid particle crossed a wall at t = {t:.6g} (position "
                                  f"{np.round(state['x'][fluid][k], 6).tolist()}, depth {-d[k]:.3g})")
        self._pop = state
        return state

    def _update_buffers(self, state, t):
        cfg = self.configuration(state, t)
        W = self._primitive(state)
        v0 = self.transport_velocity(state, t, W)
        x = state["x"]
        kind = state["kind"]
        fluid = kind == FLUID
        D = self._zone_depth(x, cfg.geo.h[:cfg.n], fluid)
        to_buffer, to_fluid, remove, nx, ns, new_side, keys = plan_update(x, v0, kind,
                                                                          self.bnd.sides, D)
        here = self._creates_here(nx)
        if here is not None:
            nx, ns, keys = nx[here], ns[here], keys[here]
        self._created_keys = keys  # the order keys of what the next lines append
        if not (to_buffer.size or to_fluid.size or remove.any() or nx.shape[0]):
            return state
        counted = self._counted_rows(state)
        if counted is not None:  # what the rank books: its own particles' changes
            to_buffer_c, to_fluid_c = to_buffer[counted[to_buffer]], to_fluid[counted[to_fluid]]
        else:
            to_buffer_c, to_fluid_c = to_buffer, to_fluid
        wU = state["wU"].copy()
        kind = kind.copy()
        side = state["side"].copy()
        booked_out = column_sums(wU[to_buffer_c])
        kind[to_buffer] = BUFFER
        side[to_buffer] = new_side[to_buffer]
        vol = cfg.geo.w[to_fluid]  # the gather volume the buffer had
        wU[to_fluid] = self.law.prim_to_cons(W[to_fluid]) * vol[:, None]
        booked_in = column_sums(wU[to_fluid_c])
        kind[to_fluid] = FLUID
        side[to_fluid] = -1
        new = dict(state, wU=wU, kind=kind, side=side)
        if "w" in state:
            w = state["w"].copy()
            w[to_fluid] = vol
            new["w"] = w
        booked = state["booked"].copy()
        booked[0] += booked_in
        booked[1] += booked_out
        new["booked"] = booked
        new["outflow"] = state["outflow"] + booked_out - booked_in
        if remove.any():
            new = select(new, ~remove)
            counts = new["counts"].copy()
            counts[1] += int((remove if counted is None else remove & counted).sum())
            new["counts"] = counts
        m = nx.shape[0]
        if m:
            cellvol = float(np.prod(self._cell))
            rows = {"x": nx, "wU": np.zeros((m, self.law.nvar)),
                    "h": np.full(m, self.eta * cellvol ** (1.0 / self.law.dim)),
                    "kind": np.full(m, BUFFER, dtype=np.int8), "side": ns}
            if "w" in new:
                rows["w"] = np.full(m, cellvol)
            new = append(new, rows)
        self._cfg = None
        self._prim = None
        return new

    def _counted_rows(self, state):
        """The particles whose receipts (buffers, walls, images of ghost walls), crossings and
        removals this process books (None: all; an MPI rank its owned ones,
        ``hybrid.mpi.sph_ale``)."""
        return None

    def _zone_depth(self, x, h, fluid):
        """The buffer zone depth of every open side (``zone_depth``; an MPI rank's over all
        ranks)."""
        return zone_depth(x, h, fluid, self.bnd.sides, self.kernel.support)

    def _creates_here(self, x_new):
        """Which of the new buffers at x_new (M, dim) this process creates (None: all; an MPI
        rank those in its box)."""
        return None

    # -- views and output ----------------------------------------------------------------
    def points(self, state):
        return state["x"]

    def diagnostics(self, state) -> dict:
        """Particle counts (fluid, buffers, created, removed) and, when the particles move,
        the spacing statistics of the fluid (``hybrid.particles.spacing``)."""
        kind = state["kind"]
        out = {"fluid_particles": int((kind == FLUID).sum()),
               "buffer_particles": int((kind != FLUID).sum()),
               "created": int(state["counts"][0]), "removed": int(state["counts"][1])}
        if self.moves:
            cfg = self.configuration(state)
            rows = np.flatnonzero(kind == FLUID)
            out.update(spacing_statistics(cfg.geo.x, cfg.w, cfg.geo.neighbours, rows))
        return out

    def scored(self, state) -> np.ndarray:
        """Fluid particles inside the physical bounds."""
        x = self.box.wrap(state["x"])
        inside = np.all((x >= self.bounds[:, 0]) & (x <= self.bounds[:, 1]), axis=1)
        return inside & (state["kind"] == FLUID)

    def snapshot(self, state):
        cfg = self.configuration(state)
        W = self._primitive(state)
        data = self.law.primitive_fields(W)
        data.update(volume=np.asarray(self.weights(state)), mass=state["wU"][:, 0],
                    smoothing_length=cfg.geo.h[:cfg.n], frozen=(state["kind"] != FLUID).astype(np.int8),
                    kind=state["kind"].astype(np.int8), gid=state["gid"].astype(np.int64))
        return {"points": self.box.wrap(state["x"]), "cells": None, "cell_data": None,
                "point_data": data}

    def provenance(self):
        p = super().provenance()
        p.update(flux=self.flux_name, order=str(self.order),
                 limiter=self.limiter_name if self.order == 2 else "none", form=self.form,
                 volumes=self.volumes, transport=self.transport.describe(),
                 correction=self.correction,
                 reconstruction=self.reconstruction if self.order == 2 else "none",
                 boundaries=self.bnd.describe())
        return p
