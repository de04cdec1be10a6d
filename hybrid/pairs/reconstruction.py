"""The states at a pair's interface, from the values, gradients and offsets of its two ends
(written once for the FV faces, the particle pairs and the coupling pairs).

End e of a pair has a value W_e (primitive), a gradient grad W_e and an offset r_e from where
W_e sits (cell centroid, particle cell centroid) to the interface point. Its interface value:

* with a gradient already limited at the point (FV cells; particles with the particle-wise
  Barth-Jespersen limiter): W_f = W_e + grad W_e . r_e                ``extrapolated_side``
* limited along the pair (particle pairs: minmod, van Leer, MC): with the doubled increment
  g_e = 2 grad W_e . r_e and the pair difference Delta_e = W_other - W_e,
  W_f = W_e + phi(Delta_e, g_e) g_e / 2                               ``limited_value``
  on the primitive variables, or on the characteristic components along the pair's normal
  of Delta and g (``limit_characteristic``).

Positivity: a side whose components ``positive`` (Euler primitive: density 0 and pressure
nvar - 1) would not be > 0 falls back to W_e, first order (``keep_positive``).
All helpers are inlined and index-based (no array views in the parallel pair loops).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from hybrid.pairs.limiters import limited_increment


@njit(cache=True, inline="always")
def keep_positive(out, W, e, positive):
    """out <- W[e] if a component of out listed in ``positive`` is not > 0 (the positivity
    fallback of a reconstructed side); returns 1 if it fell back, else 0."""
    for q in range(positive.shape[0]):
        if not out[positive[q]] > 0.0:
            for v in range(out.shape[0]):
                out[v] = W[e, v]
            return 1
    return 0


@njit(cache=True, inline="always")
def extrapolated_side(W, G, e, r, k, positive, out):
    """out <- W[e] + G[e] . r[k] (the side of end e at offset r[k]), with the positivity
    fallback; returns 1 if it fell back, else 0."""
    nvar = W.shape[1]
    dim = r.shape[1]
    for v in range(nvar):
        dw = 0.0
        for q in range(dim):
            dw += G[e, v, q] * r[k, q]
        out[v] = W[e, v] + dw
    return keep_positive(out, W, e, positive)


@njit(cache=True, inline="always")
def limited_value(w, delta, g, kind):
    """w + phi_kind(delta, g) g / 2: the MUSCL value at a pair's interface seen from one end
    (w its value, g = 2 grad w . r its doubled increment to the interface, delta = the other
    end's value - w; ``hybrid.pairs.limiters.limited_increment``)."""
    return w + 0.5 * limited_increment(kind, delta, g, 0.0)


@njit(cache=True, inline="always")
def pair_mean_sound(W, i, j, params):
    """(rho_m, c_m) of a pair: the mean density and the sound speed sqrt(gamma p_m / rho_m)
    of the mean pressure (where the characteristic decomposition is linearised)."""
    nvar = W.shape[1]
    rho_m = 0.5 * (W[i, 0] + W[j, 0])
    p_m = 0.5 * (W[i, nvar - 1] + W[j, nvar - 1])
    return rho_m, np.sqrt(params[0] * p_m / rho_m)


@njit(cache=True, inline="always")
def to_characteristic(q, n, rho, c, out):
    """out <- the characteristic components along n of a primitive increment q = (drho,
    dv, dp), linearised about (rho, c): out[0] = (dp - rho c du_n) / (2 c^2) (u - c wave),
    out[1:1+d] = dv - du_n n (shear), out[d+1] = (dp + rho c du_n) / (2 c^2) (u + c), and
    the entropy wave drho - dp / c^2 in out[d+2] (out has nvar + 1 entries)."""
    d = n.shape[0]
    dun = 0.0
    for a in range(d):
        dun += q[1 + a] * n[a]
    dp = q[d + 1]
    ic2 = 1.0 / (c * c)
    out[0] = 0.5 * (dp - rho * c * dun) * ic2
    for a in range(d):
        out[1 + a] = q[1 + a] - dun * n[a]
    out[d + 1] = 0.5 * (dp + rho * c * dun) * ic2
    out[d + 2] = q[0] - dp * ic2


@njit(cache=True, inline="always")
def from_characteristic(wq, n, rho, c, out):
    """The primitive increment of characteristic components (inverse of
    ``to_characteristic``): drho = w_- + w_+ + w_0, du_n = c (w_+ - w_-) / rho,
    dv = du_n n + w_t, dp = c^2 (w_- + w_+)."""
    d = n.shape[0]
    wm = wq[0]
    wp = wq[d + 1]
    dun = c * (wp - wm) / rho
    out[0] = wm + wp + wq[d + 2]
    for a in range(d):
        out[1 + a] = dun * n[a] + wq[1 + a]
    out[d + 1] = c * c * (wm + wp)


@njit(cache=True, inline="always")
def limit_characteristic(kind_i, kind_j, qd, qi, qj, n, rho, c, cd, ci, cj):
    """qi, qj <- phi(Delta, g) g / 2 on the characteristic components along n (linearised about
    rho, c) of the pair difference Delta = qd and of the doubled increments g = qi (from
    end i, limiter ``kind_i``) and qj (from end j, ``kind_j``; both along x_j - x_i), back in
    primitive variables: the sides are then W_i + qi and W_j - qj. cd, ci, cj: scratch of
    nvar + 1 entries."""
    to_characteristic(qd, n, rho, c, cd)
    to_characteristic(qi, n, rho, c, ci)
    to_characteristic(qj, n, rho, c, cj)
    for k in range(cd.shape[0]):
        ci[k] = 0.5 * limited_increment(kind_i, cd[k], ci[k], 0.0)
        cj[k] = 0.5 * limited_increment(kind_j, cd[k], cj[k], 0.0)
    from_characteristic(ci, n, rho, c, qi)
    from_characteristic(cj, n, rho, c, qj)
