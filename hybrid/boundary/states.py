"""Outside (ghost) states of the boundary conditions: one implementation for the ghost
states of finite-volume boundary faces and the states of particle buffers.

For a boundary of outward unit normal n, inside primitive state W = (rho, v, p) and the
condition's data D (a row of nvar numbers):

  TRANSMISSIVE    W_g = W
  WALL            W_g = W with v -> v - 2 ((v - v_w) . n) n, v_w = D[1:1+d] the wall velocity
  INFLOW          W_g = D
  COUPLED         the interface of a hybrid run (``hybrid.coupling``): no flux through the
                  face of a cell (the particles carry it); its ghost state D, which the cells'
                  gradients and limiters see, is the particles' state there (W_g = D, set by the
                  coupling each stage)
  CHARACTERISTIC  far field D = (rho_inf, v_inf, p_inf, kappa), Riemann invariants along n:
                    R+ = u_n + 2c/(g-1) from inside, R- = kappa (u_n,inf - 2c_inf/(g-1)) +
                    (1 - kappa) (u_n - 2c/(g-1)): the far field's (kappa = 1), the inside's
                    (kappa = 0: nothing enters, nothing is reflected, the mean state drifts
                    freely) or a blend; u_b = (R+ + R-)/2, c_b = (g-1)(R+ - R-)/4; entropy p/rho^g and the
                    tangential velocity from inside if u_b >= 0 (outflow), else from the far
                    field; supersonic: W_g = W (u_n >= c) or D (u_n <= -c).
                  (the classical far-field condition; Blazek, Computational Fluid Dynamics,
                  2015, section 8.3; non-reflecting for linear waves along n)
  NONREFLECTING   subsonic outlet D = (rho_inf, v_inf, p_inf, sigma / L, delta): the inside
                  state with the incoming acoustic wave w- = p - rho c u_n changed by delta,
                    p_g = p + delta/2,  u_n,g = u_n - delta/(2 rho c),  rho_g = rho + delta/(2 c^2)
                  (w+ = p + rho c u_n, entropy and tangential velocity those of the inside, also
                  where the flow turns back in); supersonic: W_g = W (u_n >= c) or D (u_n <= -c).
                  delta (``nonreflecting_increments``, set by the finite volumes each stage from
                  the inside cell's gradients) makes the incoming wave amplitude that of the
                  3D NSCBC, L_in = K (p - p_inf) - (1 - beta) T (Poinsot & Lele 1992; Yoo & Im
                  2007; Lodato, Domingo & Vervisch 2008), with K = sigma (1 - M_n^2) c / L, T the
                  transverse terms and beta the local convection fraction (below)
"""
from __future__ import annotations

import numpy as np
from numba import njit

TRANSMISSIVE, WALL, INFLOW, CHARACTERISTIC, COUPLED, NONREFLECTING = 0, 1, 2, 3, 4, 5
CODES = {"transmissive": TRANSMISSIVE, "wall": WALL, "inflow": INFLOW,
         "characteristic": CHARACTERISTIC, "coupled": COUPLED, "nonreflecting": NONREFLECTING}


@njit(cache=True, inline="always")
def ghost_state_row(W_in, r, bA, k, btype, W_data, out, o, gamma):
    """out[o] <- the outside state of boundary k (type btype[k], data W_data[k], outward
    area vector bA[k]) for the inside state W_in[r] (index-based, for parallel loops)."""
    nvar = W_in.shape[1]
    dim = bA.shape[1]
    t = btype[k]
    if t == INFLOW or t == COUPLED:
        for v in range(nvar):
            out[o, v] = W_data[k, v]
        return
    for v in range(nvar):
        out[o, v] = W_in[r, v]
    if t == TRANSMISSIVE:
        return
    area = 0.0
    for d in range(dim):
        area += bA[k, d] * bA[k, d]
    area = np.sqrt(area)
    if t == WALL:
        vn = 0.0
        for d in range(dim):
            vn += (W_in[r, 1 + d] - W_data[k, 1 + d]) * bA[k, d] / area
        for d in range(dim):
            out[o, 1 + d] = W_in[r, 1 + d] - 2.0 * vn * bA[k, d] / area
        return
    if t == NONREFLECTING:
        nonreflecting_row(W_in, r, bA, k, W_data, out, o, gamma, area)
        return
    # CHARACTERISTIC
    rho = W_in[r, 0]
    p = W_in[r, nvar - 1]
    rho_f = W_data[k, 0]
    p_f = W_data[k, nvar - 1]
    un = 0.0
    un_f = 0.0
    for d in range(dim):
        un += W_in[r, 1 + d] * bA[k, d] / area
        un_f += W_data[k, 1 + d] * bA[k, d] / area
    c = np.sqrt(gamma * p / rho)
    if un >= c:  # supersonic outflow: everything from inside
        return
    c_f = np.sqrt(gamma * p_f / rho_f)
    if un <= -c:  # supersonic inflow: everything from the far field
        for v in range(nvar):
            out[o, v] = W_data[k, v]
        return
    g1 = gamma - 1.0
    Rp = un + 2.0 * c / g1
    kappa = W_data[k, nvar] if W_data.shape[1] > nvar else 1.0
    Rm = kappa * (un_f - 2.0 * c_f / g1) + (1.0 - kappa) * (un - 2.0 * c / g1)
    ub = 0.5 * (Rp + Rm)
    cb = 0.25 * g1 * (Rp - Rm)
    if ub >= 0.0:  # outflow: entropy and tangential velocity of the inside
        s = p / rho ** gamma
        src = W_in[r]
        unsrc = un
    else:
        s = p_f / rho_f ** gamma
        src = W_data[k]
        unsrc = un_f
    rb = (cb * cb / (gamma * s)) ** (1.0 / g1)
    out[o, 0] = rb
    for d in range(dim):
        out[o, 1 + d] = src[1 + d] + (ub - unsrc) * bA[k, d] / area
    out[o, nvar - 1] = rb * cb * cb / gamma


@njit(cache=True, inline="always")
def nonreflecting_row(W_in, r, bA, k, W_data, out, o, gamma, area):
    """out[o] (holding W_in[r]) <- the NONREFLECTING ghost: the incoming wave changed by
    delta = W_data[k, nvar + 1], bounded below by -p (so that p_g >= p / 2, rho_g > 0)."""
    nvar = W_in.shape[1]
    dim = bA.shape[1]
    rho = W_in[r, 0]
    p = W_in[r, nvar - 1]
    un = 0.0
    for d in range(dim):
        un += W_in[r, 1 + d] * bA[k, d] / area
    c = np.sqrt(gamma * p / rho)
    if un >= c:
        return
    if un <= -c:
        for v in range(nvar):
            out[o, v] = W_data[k, v]
        return
    delta = max(W_data[k, nvar + 1], -p)
    out[o, 0] = rho + 0.5 * delta / (c * c)
    for d in range(dim):
        out[o, 1 + d] = W_in[r, 1 + d] - 0.5 * delta / (rho * c) * bA[k, d] / area
    out[o, nvar - 1] = p + 0.5 * delta


@njit(cache=True)
def nonreflecting_increments(W, G, bcell, bA, depth, btype, W_data, gamma):
    """W_data[k, nvar + 1] <- delta of every NONREFLECTING face k, from its inside cell's
    state W[bcell[k]] and limited gradients G[bcell[k]] (n, nvar, dim):

      delta = h (dn_target - dn_inside),    h = depth[k] = 2 (x_face - x_cell) . n,
      dn_inside = n . grad p - rho c n . grad u_n          (the cell's d w- / dn)
      dn_target = T / (U + c - u_n) - (sigma/L) (1 + u_n/c) (p - p_inf)

    with U = v_inf . n the convection speed, v_t = v - u_n n and the transverse terms
    T = v_t . grad p + rho c^2 div_t v - rho c v_t . grad u_n (div_t v = div v - n . grad u_n).
    So the face sees the incoming amplitude L_in = (u_n - c) dn_target
    = K (p - p_inf) - (1 - beta) T, K = sigma (1 - M_n^2) c / L, beta = U / (U + c - u_n)
    (= M at u_n = U: the fraction of T that a pattern convected at U carries through the
    boundary; Yoo & Im 2007, Lodato et al. 2008 take beta = M). Zero outside (-c, c)."""
    nvar = W.shape[1]
    dim = bA.shape[1]
    for k in range(bcell.shape[0]):
        if btype[k] != NONREFLECTING:
            continue
        i = bcell[k]
        area = 0.0
        for d in range(dim):
            area += bA[k, d] * bA[k, d]
        area = np.sqrt(area)
        rho = W[i, 0]
        p = W[i, nvar - 1]
        c = np.sqrt(gamma * p / rho)
        un = 0.0
        U = 0.0
        for d in range(dim):
            un += W[i, 1 + d] * bA[k, d] / area
            U += W_data[k, 1 + d] * bA[k, d] / area
        if not (-c < un < c):
            W_data[k, nvar + 1] = 0.0
            continue
        dn_p = 0.0
        dn_un = 0.0  # n . grad u_n
        div = 0.0
        vt_p = 0.0   # v_t . grad p
        vt_un = 0.0  # v_t . grad u_n
        for a in range(dim):
            n_a = bA[k, a] / area
            vt_a = W[i, 1 + a] - un * n_a
            g_un = 0.0
            for d in range(dim):
                g_un += bA[k, d] / area * G[i, 1 + d, a]
            dn_p += n_a * G[i, nvar - 1, a]
            dn_un += n_a * g_un
            div += G[i, 1 + a, a]
            vt_p += vt_a * G[i, nvar - 1, a]
            vt_un += vt_a * g_un
        T = vt_p + rho * c * c * (div - dn_un) - rho * c * vt_un
        target = (T / (max(U, 0.0) + c - un)
                  - W_data[k, nvar] * (1.0 + un / c) * (p - W_data[k, nvar - 1]))
        W_data[k, nvar + 1] = depth[k] * (target - (dn_p - rho * c * dn_un))


@njit(cache=True)
def ghost_states(W_in, bA, btype, W_data, gamma, out):
    """out[k] <- the outside state of boundary k for the inside state W_in[k]."""
    for k in range(W_in.shape[0]):
        ghost_state_row(W_in, k, bA, k, btype, W_data, out, k, gamma)


def condition_row(spec, law) -> tuple[int, np.ndarray]:
    """(type code, data row (nvar + 2,)) of a resolved [boundary] entry
    (``hybrid.boundary.spec``): the outside state or wall velocity, then the relaxation kappa
    of a characteristic condition or sigma / L of a nonreflecting one, then the incoming-wave
    increment of a nonreflecting face (0 here; ``nonreflecting_increments`` sets it)."""
    from hybrid.boundary.spec import kind

    name = kind(spec)
    nvar = law.nvar
    row = np.zeros(nvar + 2)
    row[nvar] = 1.0
    if name in ("inflow", "characteristic", "nonreflecting", "wall") and isinstance(spec, dict):
        vel = np.atleast_1d(np.asarray(spec["velocity"], dtype=float))
        if vel.size > law.dim:
            raise ValueError(f"velocity {vel.tolist()} has more than {law.dim} components")
        row[1:1 + vel.size] = vel
        if name != "wall":
            row[0] = spec["rho"]
            row[law.nvar - 1] = spec["p"]
        if name == "characteristic":
            row[nvar] = spec["relaxation"]
        if name == "nonreflecting":
            row[nvar] = spec["sigma"] / spec["length"]
    return CODES[name], row
