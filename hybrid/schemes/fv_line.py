"""The finite-volume rates of a 1D mesh in one compiled kernel (every 1D FV run uses it).

The formulas of ``hybrid.schemes.fv_fused`` (least-squares gradient, limiter, MUSCL-Hancock
predictor, face extrapolation with the positivity fallback, flux, the sum over the faces of each cell), specialised to
dim = 1 and nvar = 3 (rho, u, p), with every cell's two stencil entries (left and right
neighbour or ghost) read from the ``Stencil`` of ``hybrid.fluxes.reconstruction``:

    cells:  g_i = M_i^-1 sum_k w_k d_k (W_k - W_i),   G_i = alpha_i g_i,
            W*_i = W_i + dt/2 W_t(W_i, G_i)  (MUSCL-Hancock; W*_i = W_i for SSP-RK stages)
    faces:  W_L = W*_i + G_i r_L,  W_R = W*_j + G_j r_R,  F_f = |A_f| g(n_f, W_L, W_R; 0)
    cells:  dU_i = sum_{faces of i} -+ F_f  (scattered face by face)

in two passes of one serial kernel (a 1D mesh is below the serial-run threshold of
``hybrid.run.SERIAL_BELOW`` in every shipped case), into work arrays the scheme allocates
once. The general kernels compute the same numbers (tests compare to round-off); this one
avoids their run-time dimension and variable-count loops, the calls from Python between the
passes and the per-call allocations (measured 5-6x less time per cell on Sod, N = 1600).
"""
from __future__ import annotations

from types import MappingProxyType

import numpy as np
from numba import njit

from hybrid.boundary.states import COUPLED, ghost_state_row as _ghost_inline
from hybrid.fluxes.adaptive import strong_jump
from hybrid.fluxes.hllc import hllc_normal
from hybrid.fluxes.reconstruction import characteristic_limit_cell as _char_inline
from hybrid.fluxes.exact import exact
from hybrid.fluxes.registry import REGISTRY
from hybrid.pairs.limiters import bounded_phi, noise_floor, phi_by_index
from hybrid.specialize import specialized

NVAR = 3
ROW0, ROW1 = np.int64(0), np.int64(1)

#: called, not inlined, here: the characteristic limiter (an option) and the ghost states (two
#: boundary rows a step) cost nothing at run time as calls, but inlined into the one kernel
#: they took 7.6 s of its 21.3 s cold compile
characteristic_limit_cell = njit(cache=True)(_char_inline.py_func)
ghost_state_row = njit(cache=True)(_ghost_inline.py_func)
# (meshes with nonreflecting faces run through the general kernels of ``fv_fused``: their
# incoming-wave increments need the cells' gradients before the faces)


@njit(cache=True)
def no_characteristic_limit(kind, bounded, offsets, nbr, geo, G, W, Wg, eps2, i, params,
                            n, q, ch, lo, hi, gc):
    """Stands in for ``characteristic_limit_cell`` in the kernels of runs that limit the
    primitive variables (never called there): the limiter is not compiled into them."""


@njit(cache=True)
def no_array_flux(n, WL, WR, s, params, F):
    """Stands in for the array flux in the kernel of the scalar-HLLC mode (never called)."""


#: how ``_line_rates`` evaluates the face flux: through the registered array flux, or on
#: scalars with ``hllc_normal`` (hllc), or with ``hllc_normal`` where ``strong_jump`` is
#: false and the array exact flux where it is true (adaptive)
ARRAY, HLLC, ADAPTIVE = 0, 1, 2
SCALAR_MODE = {"hllc": HLLC, "adaptive": ADAPTIVE}


def _line_rates(args):
    """dU (n, 3) and the boundary faces' summed flux ``outflow`` (3,) of the 1D MUSCL(-Hancock)
    scheme (module docstring), the template of the kernels ``LINE_RATES`` (compiled with the
    globals FLUX, the array flux, and LIMIT_CHARACTERISTIC, the characteristic limiter or its
    stand-in). args = (stencil, limiter, faces, boundary, state, work, out):
        stencil  = (offsets, nbr, wd, Minv, d, r)   (``Stencil``: two entries per cell)
        limiter  = (kind, bounded, characteristic, eps2)   (kind -1: no gradient, first order)
        faces    = (fi, fj, n, area, rL, rR), boundary = (bcell, bA, bn, barea, rB, btype, W_inflow)
        state    = (W, params, dt_half, hancock, mode)   (mode: ARRAY, HLLC or ADAPTIVE)
        work     = (Wg, G, Wp, rows, ends): ghosts, gradients, predicted states, scratch rows (n (1,), q (3,), ch, lo, hi (4,), gc (4, 1)) and
                   ends (3, 3): W_L, W_R and the flux of one face; out = (dU, outflow).
    Positivity (rho, p > 0) as in ``fv_fused``. The hot loops read and write array
    elements only (no array passed to an inlined function: each such call costs reference
    counts, measured ~40 ns a face)."""
    stencil, limiter, faces, boundary, state, work, out = args
    st_offsets, nbr, wd, Minv, d, r = stencil
    kind, bounded, characteristic, eps2 = limiter
    fi, fj, n, area, rL, rR = faces
    bcell, bA, bn, barea, rB, btype, W_inflow = boundary
    W, params, dt_half, hancock, mode = state
    Wg, G, Wp, rows, ends = work
    dU, outflow = out
    ncell = W.shape[0]
    nf = fi.shape[0]
    nb = bcell.shape[0]
    gamma = params[0]
    for b in range(nb):  # the ghosts of the cell states (the gradients' stencil)
        ghost_state_row(W, bcell[b], bA, b, btype, W_inflow, Wg, b, gamma)
    nv, q, ch, lo, hi, gc = rows
    # cells: limited gradient (``ls_gradient_cell``, ``bounds_alpha_cell``,
    # ``ratio_alpha_cell``) and predictor (``primitive_time_derivative_row``)
    for i in range(ncell):
        if kind < 0:
            for v in range(NVAR):
                G[i, v, 0] = 0.0
                Wp[i, v] = W[i, v]
            continue
        k0 = 2 * i
        k1 = k0 + 1
        m0 = nbr[k0]
        m1 = nbr[k1]
        for v in range(NVAR):
            wi = W[i, v]
            w0 = W[m0, v] if m0 >= 0 else Wg[-1 - m0, v]
            w1 = W[m1, v] if m1 >= 0 else Wg[-1 - m1, v]
            g = Minv[i, 0, 0] * (wd[k0, 0] * (w0 - wi) + wd[k1, 0] * (w1 - wi))
            if kind > 0 and not characteristic:
                wmin = min(min(wi, w0), w1)
                wmax = max(max(wi, w0), w1)
                tol = noise_floor(wi, wmin, wmax)
                if bounded:
                    a = min(1.0, bounded_phi(kind, wi, wmin, wmax, g * r[k0, 0], tol, eps2[i]))
                    a = min(a, bounded_phi(kind, wi, wmin, wmax, g * r[k1, 0], tol, eps2[i]))
                else:
                    a = 1.0
                    den = g * d[k0, 0]
                    if abs(den) > tol:
                        a = min(a, phi_by_index(kind, w0 - wi, den, eps2[i]))
                    den = g * d[k1, 0]
                    if abs(den) > tol:
                        a = min(a, phi_by_index(kind, w1 - wi, den, eps2[i]))
                g *= a
            G[i, v, 0] = g
        if kind > 0 and characteristic:
            LIMIT_CHARACTERISTIC(kind, bounded, st_offsets, nbr,  # noqa: F821 (a global)
                                 r if bounded else d, G, W, Wg, eps2, i, params, nv, q, ch,
                                 lo, hi, gc)
        if hancock:
            rho = W[i, 0]
            u = W[i, 1]
            p = W[i, 2]
            gr = G[i, 0, 0]
            gu = G[i, 1, 0]
            gp = G[i, 2, 0]
            r0 = rho - dt_half * (u * gr + rho * gu)
            p0 = p - dt_half * (u * gp + gamma * p * gu)
            if r0 > 0.0 and p0 > 0.0:
                Wp[i, 0] = r0
                Wp[i, 1] = u - dt_half * (u * gu + gp / rho)
                Wp[i, 2] = p0
            else:  # first order in time there
                Wp[i, 0] = rho
                Wp[i, 1] = u
                Wp[i, 2] = p
        else:
            for v in range(NVAR):
                Wp[i, v] = W[i, v]
    # faces: k < nf interior (i = fi, j = fj), then boundary faces against their ghosts
    for v in range(NVAR):
        outflow[v] = 0.0
    for i in range(ncell):
        for v in range(NVAR):
            dU[i, v] = 0.0
    for k in range(nf + nb):
        rhoR = uR = pR = 0.0
        # the two sides W_L (s = 0: cell fi or the boundary cell) and W_R (s = 1, interior)
        for s in range(2 if k < nf else 1):
            if k >= nf:
                e = bcell[k - nf]
                x = rB[k - nf, 0]
            elif s == 0:
                e = fi[k]
                x = rL[k, 0]
            else:
                e = fj[k]
                x = rR[k, 0]
            rho = Wp[e, 0] + G[e, 0, 0] * x
            u = Wp[e, 1] + G[e, 1, 0] * x
            p = Wp[e, 2] + G[e, 2, 0] * x
            if not (rho > 0.0 and p > 0.0):
                rho = Wp[e, 0]
                u = Wp[e, 1]
                p = Wp[e, 2]
            if s == 0:
                rhoL, uL, pL = rho, u, p
            else:
                rhoR, uR, pR = rho, u, p
        if k < nf:
            nk = n[k, 0]
            ak = area[k]
        else:
            b = k - nf
            ends[0, 0] = rhoL
            ends[0, 1] = uL
            ends[0, 2] = pL
            # (rows as int64, not literals: a literal 0 and 1 compiled a second copy, 0.9 s)
            ghost_state_row(ends, ROW0, bA, b, btype, W_inflow, ends, ROW1, gamma)
            rhoR = ends[1, 0]
            uR = ends[1, 1]
            pR = ends[1, 2]
            nk = bn[b, 0]
            ak = 0.0 if btype[b] == COUPLED else barea[b]  # the hybrid interface: no flux
        if mode == HLLC or (mode == ADAPTIVE and not strong_jump(
                rhoL, uL * nk, pL, rhoR, uR * nk, pR, gamma)):
            f0, fn, f2 = hllc_normal(rhoL, uL * nk, pL, rhoR, uR * nk, pR, 0.0, gamma)
            f0 = ak * f0
            f1 = ak * (fn * nk)
            f2 = ak * f2
        else:
            ends[0, 0] = rhoL
            ends[0, 1] = uL
            ends[0, 2] = pL
            ends[1, 0] = rhoR
            ends[1, 1] = uR
            ends[1, 2] = pR
            nv[0] = nk
            FLUX(nv, ends[0], ends[1], 0.0, params, ends[2])  # noqa: F821 (a global)
            f0 = ak * ends[2, 0]
            f1 = ak * ends[2, 1]
            f2 = ak * ends[2, 2]
        # scatter: -F to the owner, +F to the other side (serial, so no write races)
        i = fi[k] if k < nf else bcell[k - nf]
        dU[i, 0] -= f0
        dU[i, 1] -= f1
        dU[i, 2] -= f2
        if k < nf:
            j = fj[k]
            dU[j, 0] += f0
            dU[j, 1] += f1
            dU[j, 2] += f2
        else:
            outflow[0] += f0
            outflow[1] += f1
            outflow[2] += f2


def _array_flux(name):
    """The array flux ``_line_rates`` calls for a registered flux: none in the HLLC mode, the
    exact solver in the adaptive one (its strong jumps), else the flux itself."""
    return {"hllc": no_array_flux, "adaptive": exact}.get(name, REGISTRY[name][0])


#: the 1D rates by (registered flux name, characteristic limiting): one cached kernel each,
#: compiled with only what the run calls (the HLLC and adaptive modes without the array
#: HLLC, primitive limiting without the characteristic limiter: 8 s of the cold compile)
LINE_RATES = MappingProxyType({
    (name, characteristic): specialized(
        _line_rates, name + ("__characteristic" if characteristic else ""),
        {"FLUX": _array_flux(name), "LIMIT_CHARACTERISTIC": characteristic_limit_cell
         if characteristic else no_characteristic_limit})
    for name in REGISTRY for characteristic in (False, True)})
