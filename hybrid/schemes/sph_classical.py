"""Classical (Lagrangian) SPH for the Euler equations in (v, u) variables (seed §2.3).

Particles i carry a constant mass m_i, move with their velocity (dx_i/dt = v_i) and take
their density by summation (the "gather" form of §2.4 when h varies):

    rho_i = sum_j m_j W(x_i - x_j, h_i)        (j = i included),   w_i = m_i / rho_i.

Summation is chosen over the continuity equation: it needs no extra integrated field, it
is exact for a uniform translation and it is what the literature form below is usually
paired with. Gradients are the gather ones, grad W_ij = grad_i W(x_i - x_j, h_i).

``sph-monaghan`` -- the standard literature form (seed, after eq. (8); Monaghan 1992,
ARA&A 30, 543):

    dv_i/dt = - sum_j m_j (p_i/rho_i^2 + p_j/rho_j^2 + Pi_ij) grad W_ij
    du_i/dt =   p_i/rho_i^2 sum_j m_j (v_i - v_j).grad W_ij
              + 1/2 sum_j m_j Pi_ij (v_i - v_j).grad W_ij

    Pi_ij = mu_ij (beta mu_ij - alpha c_ij) / rho_ij   if (v_i - v_j).(x_i - x_j) < 0, else 0
    mu_ij = h_ij (v_i - v_j).(x_i - x_j) / (|x_i - x_j|^2 + eps h_ij^2)

with c_ij, rho_ij, h_ij the arithmetic means (alpha = 1, beta = 2, eps = 0.01).

``sph-vila`` -- the seed's eq. (8) with the von Neumann-Richtmyer viscosity p -> p + Pi_v:

    dv_i/dt = - sum_j m_j (P_i + P_j)/(rho_i rho_j) grad W_ij
    du_i/dt = - sum_j m_j P_j/(rho_i rho_j) (v_j - v_i).grad W_ij,     P = p + Pi_v,
    Pi_v,i  = rho_i (beta l^2 (div v)_i^2 - alpha l c_i (div v)_i)  if (div v)_i < 0, else 0,

l = h_i and (div v)_i the trace of the particle operator D v (eq. (11), volumes m/rho). The
seed prints Pi_v = beta rho^2 (div v)^2 - alpha rho l div v, which is not dimensionally a
pressure; the form above (quadratic von Neumann-Richtmyer term plus the linear Landshoff
term, both with the length l) is the standard one and reduces to it up to the factors rho,
l and c that the printed formula drops.

Both forms conserve mass, momentum and total energy exactly (semi-discretely) when h is
constant, since grad W_ji = -grad W_ij; the integrated state is the extensive
wU_i = (m_i, m_i v_i, m_i (u_i + |v_i|^2/2)) with rate (0, m_i dv_i/dt, m_i (du_i/dt +
v_i.dv_i/dt)), so the RK stages keep that balance to round-off. With variable h (the
naive gather form, seed §2.4) grad W_ji != -grad W_ij and conservation is lost (an error of
second order): ``CONSERVATIVE`` is False then.

Also here, shared with ``hybrid.schemes.sph_weak``: :class:`LagrangianSPH` (the state,
frozen buffers, masses, CFL and the viscosity parameters of every Lagrangian SPH scheme)
and the Monaghan pair viscosity kernel.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from hybrid.errors import CaseError
from hybrid.io.params import NUMBER, Param, nonnegative, positive
from hybrid.parallel import threaded
from hybrid.particles.kernels import support_factor, theta, w as kernel_w
from hybrid.particles.neighbours import (Box, candidate_arrays, candidates_from,
                                        displacement_spread, filter_neighbours,
                                        find_neighbours, pair_offset)
from hybrid.particles.operators import ParticleOperators, _gfac
from hybrid.particles.smoothing import _solve_h, gather_volume
from hybrid.physics.euler import cons_to_prim_array
from hybrid.rowloads import row3
from hybrid.schemes.base import prefixed, unprefixed
from hybrid.schemes.particle_base import Geometry, ParticleScheme

VISCOSITY_PARAMS = {
    "alpha": Param(1.0, NUMBER, "linear artificial viscosity coefficient", nonnegative),
    "beta": Param(2.0, NUMBER, "quadratic artificial viscosity coefficient", nonnegative),
    "epsilon": Param(0.01, NUMBER, "Monaghan's mu_ij regularisation (eps h^2)", positive),
}


# ---------------------------------------------------------------------------------------
# numba kernels: gather loops over i (each pair seen from both ends), race-free in parallel


@threaded(cache=True)
def summation_density(x, h, m, off, idx, period, kid, rho):
    """rho_i = sum_j m_j W(x_i - x_j, h_i), self term included (seed §2.4, gather form)."""
    n, dim = x.shape
    sf = support_factor(kid)
    for i in prange(n):
        s = m[i] * kernel_w(0.0, h[i], dim, kid)
        R2 = (sf * h[i]) ** 2
        for e in range(off[i], off[i + 1]):
            j = idx[e]
            r2 = pair_offset(x, i, j, period)[3]
            if r2 < R2:  # beyond the support W = 0 exactly (candidate lists)
                s += m[j] * kernel_w(np.sqrt(r2), h[i], dim, kid)
        rho[i] = s


@njit(cache=True, inline="always")
def monaghan_pi(x, v, h, rho, c, i, j, d0, d1, d2, r2, alpha, beta, eps):
    """Monaghan's Pi_ij (symmetric in i, j) for the pair i, j with d = x_i - x_j, r2 = |d|^2."""
    dim = x.shape[1]
    vi0, vi1, vi2 = row3(v, i)  # every read before a branch (``hybrid.rowloads``)
    vj0, vj1, vj2 = row3(v, j)
    hij = 0.5 * (h[i] + h[j])
    csum = c[i] + c[j]
    rhosum = rho[i] + rho[j]
    vr = (vi0 - vj0) * d0
    if dim > 1:
        vr += (vi1 - vj1) * d1
    if dim > 2:
        vr += (vi2 - vj2) * d2
    if vr >= 0.0:
        return 0.0
    mu = hij * vr / (r2 + eps * hij * hij)
    return mu * (beta * mu - alpha * 0.5 * csum) / (0.5 * rhosum)


@threaded(cache=True)
def monaghan_rates(x, h, m, rho, v, p, c, off, idx, period, kid, alpha, beta, eps, dv, du):
    """dv_i/dt, du_i/dt of the literature form with Monaghan's Pi_ij (module docstring)."""
    n, dim = x.shape
    sf = support_factor(kid)
    for i in prange(n):
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        work = 0.0  # sum_j m_j (p_i/rho_i^2 + Pi_ij/2) (v_i - v_j).grad W_ij
        pi_r = p[i] / (rho[i] * rho[i])
        R2 = (sf * h[i]) ** 2
        for e in range(off[i], off[i + 1]):
            j = idx[e]
            d0, d1, d2, r2 = pair_offset(x, i, j, period)
            if r2 >= R2:
                continue
            r = np.sqrt(r2)
            g = _gfac(r, h[i], dim, kid)  # grad W_ij = g d
            if g == 0.0:
                continue
            Pi = monaghan_pi(x, v, h, rho, c, i, j, d0, d1, d2, r2, alpha, beta, eps)
            f = m[j] * (pi_r + p[j] / (rho[j] * rho[j]) + Pi) * g
            a0 -= f * d0
            a1 -= f * d1
            a2 -= f * d2
            vg = (v[i, 0] - v[j, 0]) * d0
            if dim > 1:
                vg += (v[i, 1] - v[j, 1]) * d1
            if dim > 2:
                vg += (v[i, 2] - v[j, 2]) * d2
            work += m[j] * (pi_r + 0.5 * Pi) * g * vg
        dv[i, 0] = a0
        if dim > 1:
            dv[i, 1] = a1
        if dim > 2:
            dv[i, 2] = a2
        du[i] = work


@threaded(cache=True)
def vila_rates(x, h, m, rho, v, P, off, idx, period, kid, dv, du):
    """dv_i/dt, du_i/dt of the seed's eq. (8) with P = p + Pi_v (module docstring)."""
    n, dim = x.shape
    sf = support_factor(kid)
    for i in prange(n):
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        work = 0.0
        R2 = (sf * h[i]) ** 2
        for e in range(off[i], off[i + 1]):
            j = idx[e]
            d0, d1, d2, r2 = pair_offset(x, i, j, period)
            if r2 >= R2:
                continue
            g = _gfac(np.sqrt(r2), h[i], dim, kid)
            if g == 0.0:
                continue
            k = m[j] * g / (rho[i] * rho[j])
            f = k * (P[i] + P[j])
            a0 -= f * d0
            a1 -= f * d1
            a2 -= f * d2
            vg = (v[j, 0] - v[i, 0]) * d0
            if dim > 1:
                vg += (v[j, 1] - v[i, 1]) * d1
            if dim > 2:
                vg += (v[j, 2] - v[i, 2]) * d2
            work -= k * P[j] * vg
        dv[i, 0] = a0
        if dim > 1:
            dv[i, 1] = a1
        if dim > 2:
            dv[i, 2] = a2
        du[i] = work


@threaded(cache=True)
def extensive_rates(m, v, dv, du, dU):
    """dU_i = (0, m_i dv_i, m_i (du_i + v_i.dv_i)); frozen particles keep their rate here
    (``book_frozen`` books and zeroes it)."""
    n, dim = v.shape
    for i in prange(n):
        dU[i, 0] = 0.0
        ke = 0.0
        for a in range(dim):
            dU[i, 1 + a] = m[i] * dv[i, a]
            ke += v[i, a] * dv[i, a]
        dU[i, dim + 1] = m[i] * (du[i] + ke)


@threaded(cache=True)
def vnr_pressure(rho, c, h, div, p, alpha, beta, P):
    """P_i = p_i + Pi_v,i (von Neumann-Richtmyer + Landshoff, l = h_i; module docstring)."""
    for i in prange(rho.shape[0]):
        q = 0.0
        if div[i] < 0.0:
            q = rho[i] * (beta * h[i] * h[i] * div[i] * div[i] - alpha * h[i] * c[i] * div[i])
        P[i] = p[i] + q


# ---------------------------------------------------------------------------------------
# schemes


class CandidateList:
    """Verlet neighbour candidates kept between stages and used *unfiltered*.

    Built at positions x0 with radii R0 (symmetric mode), the list contains every pair
    with |x_i - x_j| < max(r_i, r_j) at positions x as long as r_i <= R0_i - 2 max_k
    |x_k - x0_k| (``VerletList``'s criterion). The kernels of the SPH schemes skip or add
    exact zeros for pairs beyond the kernel support, so sums over the candidates equal the
    sums over the filtered list bitwise (same order, +0.0 terms), without a filter pass.
    """

    def __init__(self, skin, box: Box):
        self.skin = float(skin)
        self.box = box
        self.nb = None
        self.x0 = None
        self.R0 = None
        self.n_builds = 0

    def build(self, x, R0):
        self.R0 = np.ascontiguousarray(R0, dtype=np.float64)
        self.x0 = np.array(x, dtype=np.float64)
        self.nb = find_neighbours(self.x0, self.R0, self.box, "symmetric")
        self.n_builds += 1

    def checkpoint_arrays(self) -> dict:
        """Build positions, radii and candidates."""
        return candidate_arrays(self.x0, self.R0, self.nb)

    def restore_arrays(self, arrays: dict) -> None:
        self.x0, self.R0, self.nb = candidates_from(arrays, self.box)

    def valid_radius(self, x):
        """R0_i - max_{i,j} |d_i - d_j| (radii up to which the list is complete; the bound of
        ``neighbours.displacement_spread``), or None."""
        if self.nb is None or self.x0.shape != x.shape:
            return None
        x = np.ascontiguousarray(x, dtype=np.float64)
        return self.R0 - displacement_spread(x, self.x0, self.nb.period)

    def get(self, x, R):
        """Candidates complete for radii R (rebuilt with (1 + skin) R when needed)."""
        Rv = self.valid_radius(x)
        if Rv is None or not np.all(R < Rv):
            self.build(x, (1.0 + self.skin) * np.broadcast_to(R, (x.shape[0],)))
        return self.nb


class Derived:
    """Quantities derived from one state (cached per state: ``key`` holds the state's arrays,
    compared by identity, so a freed array's id can never be mistaken for a live one)."""

    __slots__ = ("key", "geo", "w", "rho", "W", "c", "div", "ops")

    def __init__(self, key, geo, w, rho, W, c):
        self.key = key
        self.geo = geo
        self.w = w
        self.rho = rho
        self.W = W
        self.c = c
        self.div = None
        self.ops = None

    def matches(self, key):
        return len(key) == len(self.key) and all(a is b for a, b in zip(key, self.key))


class LagrangianSPH(ParticleScheme):
    """What the Lagrangian SPH schemes share: state {x, wU, outflow} (+ scheme keys), constant
    masses m_i = rho_i(0) V_i (V_i the lattice quadrature weight, seed eq. (1)), frozen
    buffers (booked in ``outflow``), viscosity parameters and the CFL condition

        dt = cfl min_i h_i / (|v_i| + c_i + 1.2 (alpha c_i + beta h_i max(0, -(div v)_i)))

    (Monaghan 1992 §10.3, with h_i max(0, -div v_i) standing for max_j |mu_ij|).
    """

    PARAMS_COMMON = VISCOSITY_PARAMS
    renormalize = False

    def __init__(self, case, law):
        super().__init__(case, law)
        s = case["scheme"]
        self.alpha = float(s["alpha"])
        self.beta = float(s["beta"])
        self.eps = float(s.get("epsilon", VISCOSITY_PARAMS["epsilon"].default))
        self.dim = law.dim
        #: lattice quadrature weights (dx^d, or the graded spacing for equal masses)
        self.V0 = (self.h0 / self.eta) ** self.dim
        self.m = None
        self._derived = None
        self._moving = (~self.frozen).astype(np.float64)[:, None]
        #: neighbour candidates kept between stages (``CandidateList``)
        self.candidates = CandidateList(float(self.pcfg["skin"]), self.box)
        #: one h for every particle (equal-mass lattices have a per-side h even if 'constant')
        self.constant_h = not self.variable_h and bool(np.all(self.h0 == self.h0[0]))

    @classmethod
    def from_case(cls, case, law):
        return cls(case, law)

    def checkpoint_arrays(self, state):
        """The base's, plus the candidate list kept between stages."""
        return {**super().checkpoint_arrays(state),
                **prefixed("candidates/", self.candidates.checkpoint_arrays())}

    def restore_arrays(self, arrays, state):
        super().restore_arrays(arrays, state)
        self.candidates.restore_arrays(unprefixed("candidates/", arrays))

    # -- state -------------------------------------------------------------------------
    def initial_volumes(self):
        """Volumes w_i(0) that define the masses m_i = rho_i(0) w_i(0)."""
        return self.V0

    def initial_state(self, primitive_at):
        x = self.x0.copy()
        W = primitive_at(x)
        w0 = self.initial_volumes()
        wU = self.law.prim_to_cons(W) * w0[:, None]
        self.m = wU[:, 0].copy()
        return {"x": x, "wU": wU, "outflow": np.zeros(self.law.nvar)}

    def geometry(self, x) -> Geometry:
        """Positions, h (constant, or h_i = eta w_i^(1/d) with the gather volume, seed §2.4:
        the base's definition), gather volumes and the neighbours as an unfiltered candidate
        list (``CandidateList``)."""
        if self._geo is not None and self._geo.x is x:
            return self._geo
        if self.variable_h:
            geo = self.adaptive_geometry(x)
        else:
            nb = self.candidates.get(x, self.kernel.support * self.h0)
            geo = Geometry(x, self.h0, gather_volume(x, self.h0, nb, self.kernel), nb)
        self._geo = geo
        return geo

    def adaptive_geometry(self, x) -> Geometry:
        """Solve S_i(h_i) = sum_j theta(|x_i - x_j| / h_i) = eta^d (``hybrid.particles.
        smoothing``, the base's equation and solver kernel) on the candidate list.

        The candidates contain every j with |x_i - x_j| < R0_i - 2 d (``CandidateList``),
        so the root is sought on (0, (R0_i - 2 d)/support]; a particle whose root lies
        beyond (flagged by the solver) triggers a search with larger radii.
        """
        support = self.kernel.support
        target = self.eta ** self.dim
        if not target > float(theta(0.0, self.dim, self.kernel.kid)):
            return super().geometry(x)  # the base's solver raises the explanatory CaseError
        x = np.ascontiguousarray(x)
        cl = self.candidates
        hg = self._h_guess
        for _ in range(20):
            Rv = cl.valid_radius(x)
            if Rv is None or np.any(Rv <= support * hg):
                cl.build(x, (1.0 + cl.skin) * support * hg)
                Rv = cl.R0
            hmax = Rv / support
            h = np.empty(self.n)
            w = np.empty(self.n)
            iters = np.empty(self.n, dtype=np.int64)
            flagged = np.empty(self.n, dtype=np.bool_)
            nb = cl.nb
            _solve_h(x, hg, hmax, nb.offsets, nb.index, nb.period, self.kernel.kid, support,
                     target, 0, 1e-10, 100, h, w, iters, flagged)
            if not flagged.any():
                break
            hg = np.where(flagged, 1.5 * hmax, h)
            cl.nb = None
        else:
            raise CaseError("smoothing length did not settle after 20 searches")
        self._h_guess = h
        return Geometry(x, h, w, nb)

    def neighbour_geometry(self, x) -> Geometry:
        """Positions, h and neighbours; the gather volumes only when h varies (the adaptive
        h computes them anyway), else w = None."""
        if self.variable_h:
            return self.geometry(x)
        return Geometry(x, self.h0, None, self.candidates.get(x, self.kernel.support * self.h0))

    def neighbour_counts(self, geo: Geometry) -> np.ndarray:
        """True neighbour counts (|x_i - x_j| < support max(h_i, h_j)), not candidates."""
        return filter_neighbours(geo.x, self.kernel.support * geo.h, geo.neighbours).counts()

    def derived(self, state) -> Derived:
        key = (state["x"], state["wU"], state.get("w"))
        d = self._derived
        if d is not None and d.matches(key):
            return d
        d = self.compute_derived(state, key)
        self._derived = d
        return d

    def compute_derived(self, state, key) -> Derived:
        """Summation density and primitives (overridden by the weak forms). With constant h
        the neighbours come straight from the Verlet list (no gather volume is needed)."""
        geo = self.neighbour_geometry(state["x"])
        nb = geo.neighbours
        rho = np.empty(self.n)
        summation_density(geo.x, geo.h, self.m, nb.offsets, nb.index, nb.period,
                          self.kernel.kid, rho)
        w = self.m / rho
        geo = Geometry(geo.x, geo.h, w, nb)
        W = cons_to_prim_array(np.ascontiguousarray(state["wU"] / w[:, None]), self.params)
        return Derived(key, geo, w, rho, W, np.sqrt(self.law.gamma * W[:, -1] / W[:, 0]))

    def particle_operators(self, d: Derived) -> ParticleOperators:
        """The operators D, D*, B of the state's geometry and volumes (renormalized if the scheme is)."""
        if d.ops is None:
            d.ops = ParticleOperators(d.geo.x, d.w, d.geo.h, d.geo.neighbours, self.kernel,
                                      renormalize=self.renormalize)
        return d.ops

    def divergence(self, d: Derived) -> np.ndarray:
        """(div v)_i = trace of the particle operator D v (eq. (11); renormalized if the scheme is)."""
        if d.div is None:
            Dv = self.particle_operators(d).D(self.velocity(d))
            d.div = np.ascontiguousarray(np.trace(Dv, axis1=1, axis2=2))
        return d.div

    def velocity(self, d: Derived) -> np.ndarray:
        return np.ascontiguousarray(d.W[:, 1:1 + self.dim])

    def position_rate(self, d: Derived) -> np.ndarray:
        """dx_i/dt = v_i (Lagrangian), 0 for frozen buffers."""
        return self.velocity(d) * self._moving

    # -- views -------------------------------------------------------------------------
    def weights(self, state):
        return self.derived(state).w

    def primitive(self, state):
        return self.derived(state).W

    def smoothing_lengths(self, state):
        return self.derived(state).geo.h

    def signal_speed(self, state, W):
        d = self.derived(state)
        div = self.divergence(d)
        vel = np.linalg.norm(W[:, 1:1 + self.dim], axis=1)
        mu = d.geo.h * np.maximum(0.0, -div)
        return vel + d.c + 1.2 * (self.alpha * d.c + self.beta * mu)

    def max_dt(self, state, cfl):
        d = self.derived(state)
        return cfl * float(np.min(d.geo.h / self.signal_speed(state, d.W)))

    def snapshot(self, state):
        d = self.derived(state)
        data = self.law.primitive_fields(d.W)
        data.update(volume=d.w, mass=state["wU"][:, 0], smoothing_length=d.geo.h,
                    frozen=self.frozen.astype(np.int8))
        return {"points": self.box.wrap(state["x"]), "cells": None, "cell_data": None,
                "point_data": data}

    def provenance(self):
        out = super().provenance()
        out.update(alpha=repr(self.alpha), beta=repr(self.beta))
        if "epsilon" in self.PARAMS:
            out["epsilon"] = repr(self.eps)
        return out


class _ClassicalSPH(LagrangianSPH):
    """(v, u) forms with summation density; CONSERVATIVE only with constant h."""

    def __init__(self, case, law):
        super().__init__(case, law)
        self.CONSERVATIVE = self.constant_h

    def rates(self, d: Derived, dv, du):
        raise NotImplementedError

    def rhs(self, state, t):
        d = self.derived(state)
        dv = np.zeros((self.n, self.dim))
        du = np.zeros(self.n)
        self.rates(d, dv, du)
        dU = np.empty_like(state["wU"])
        extensive_rates(self.m, self.velocity(d), dv, du, dU)
        out = self.book_frozen(dU)
        return {"x": self.position_rate(d), "wU": dU, "outflow": out}


class MonaghanSPH(_ClassicalSPH):
    """Standard SPH with Monaghan's artificial viscosity Pi_ij (seed after eq. (8); Monaghan
    1992, ARA&A 30, 543, eqs. (2.9), (2.23), (4.1))."""

    name = "sph-monaghan"
    PARAMS = {"name": Param("sph-monaghan", str), **VISCOSITY_PARAMS}

    def rates(self, d, dv, du):
        geo = d.geo
        nb = geo.neighbours
        monaghan_rates(geo.x, geo.h, self.m, d.rho, self.velocity(d), np.ascontiguousarray(d.W[:, -1]),
                       d.c, nb.offsets, nb.index, nb.period, self.kernel.kid,
                       self.alpha, self.beta, self.eps, dv, du)


class VilaSPH(_ClassicalSPH):
    """The seed's eq. (8) with von Neumann-Richtmyer viscosity p -> p + Pi_v (seed §2.3)."""

    name = "sph-vila"
    PARAMS = {"name": Param("sph-vila", str),
              "alpha": Param(1.0, NUMBER, "linear (Landshoff) coefficient of Pi_v", nonnegative),
              "beta": Param(2.0, NUMBER, "quadratic (von Neumann-Richtmyer) coefficient of Pi_v",
                            nonnegative)}

    def rates(self, d, dv, du):
        geo = d.geo
        nb = geo.neighbours
        P = np.empty(self.n)
        vnr_pressure(d.rho, d.c, geo.h, self.divergence(d), np.ascontiguousarray(d.W[:, -1]),
                     self.alpha, self.beta, P)
        vila_rates(geo.x, geo.h, self.m, d.rho, self.velocity(d), P, nb.offsets, nb.index,
                   nb.period, self.kernel.kid, dv, du)


def require_constant_h(scheme):
    if not scheme.constant_h:
        raise CaseError(f"scheme '{scheme.name}' needs one smoothing length for all particles "
                        "(particles.smoothing = 'constant', equal_mass = false); "
                        "use sph-weak for a variable smoothing length")
