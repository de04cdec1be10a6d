"""Slope limiters, written once for every family of pairs (cells and their faces, particle
pairs, coupling pairs).

A limiter is a function phi(num, den) of a ratio r = num/den (``PHI_ORDER`` gives each its
index: the kernels select phi by index, see ``phi_by_index``). Two ways to use it:

* along a pair (ratio family): the increment g of an end's value towards the interface and
  the pair difference Delta = W_other - W_end give the limited increment phi(Delta, g) g
  (``limited_increment``; 1D uniform: minmod(D-, D+), the harmonic mean, the MC slope);
* per point over its neighbours (bounds family, Barth & Jespersen, AIAA 89-0366, 1989;
  Venkatakrishnan, J. Comput. Phys. 118, 1995): with den the unlimited increment to one
  face, num = max - W_i if den > 0 else min - W_i over the point and its neighbours, and
  alpha_i = min over the faces of phi (``bounded_phi``), so that every face value stays
  within the neighbourhood's range.

Increments below the round-off floor ``noise_floor`` do not limit.
Refs: van Leer, J. Comput. Phys. 32 (1979) 101.
"""
from __future__ import annotations

from numba import njit


@njit(cache=True, inline="always")
def phi_none(num, den, eps2):
    """phi = 1 (unlimited)."""
    return 1.0


@njit(cache=True, inline="always")
def phi_minmod(num, den, eps2):
    """phi(r) = max(0, min(1, r))."""
    if den == 0.0:
        return 1.0
    r = num / den
    return max(0.0, min(1.0, r))


@njit(cache=True, inline="always")
def phi_van_leer(num, den, eps2):
    """phi(r) = r (2 - r) on [0, 1], 1 for r > 1, 0 for r < 0 (so that min over the two
    faces of a uniform 1D cell, r- + r+ = 2, gives the harmonic slope 2D-D+/(D-+D+))."""
    if den == 0.0:
        return 1.0
    r = num / den
    if r <= 0.0:
        return 0.0
    if r >= 1.0:
        return 1.0
    return r * (2.0 - r)


@njit(cache=True, inline="always")
def phi_mc(num, den, eps2):
    """phi(r) = max(0, min(1, 2 r)) (monotonized central)."""
    if den == 0.0:
        return 1.0
    r = num / den
    return max(0.0, min(1.0, 2.0 * r))


@njit(cache=True, inline="always")
def phi_barth_jespersen(num, den, eps2):
    """phi = min(1, (W_max|min - W_i) / (grad W_i . r_k))."""
    if den == 0.0:
        return 1.0
    return max(0.0, min(1.0, num / den))


@njit(cache=True, inline="always")
def phi_venkatakrishnan(num, den, eps2):
    """phi = (D+^2 + eps^2 + 2 D- D+) / (D+^2 + 2 D-^2 + D- D+ + eps^2), D+ = num, D- = den,
    eps^2 = (K h)^3 (Venkatakrishnan 1995, eq. 14), capped at 1."""
    if den == 0.0:
        return 1.0
    p2 = num * num
    phi = (p2 + eps2 + 2.0 * den * num) / (p2 + 2.0 * den * den + den * num + eps2)
    return min(1.0, phi)


#: registry order = the index ``phi_by_index`` dispatches on
PHI_ORDER = ("none", "minmod", "van_leer", "mc", "barth_jespersen", "venkatakrishnan")


@njit(cache=True)
def phi_by_index(kind, num, den, eps2):
    """phi_kind(num, den, eps2) (see PHI_ORDER). The limiter kernels select phi by index
    rather than taking it as a function argument: a cached kernel with a function-typed
    argument misses numba's on-disk cache in every new process (it was recompiled, and a
    new cache file written, on every run). The phi are inlined here: as six separate
    compiles they cost 0.6 s of a first run."""
    if kind == 1:
        return phi_minmod(num, den, eps2)
    if kind == 2:
        return phi_van_leer(num, den, eps2)
    if kind == 3:
        return phi_mc(num, den, eps2)
    if kind == 4:
        return phi_barth_jespersen(num, den, eps2)
    if kind == 5:
        return phi_venkatakrishnan(num, den, eps2)
    return 1.0


#: the round-off floor of ``noise_floor``
NOISE_REL = 1e-10
NOISE_ABS = 1e-14


@njit(cache=True, inline="always")
def noise_floor(wi, wmin, wmax):
    """NOISE_REL max(wmax - wi, wi - wmin) + NOISE_ABS |wi|: an increment of W_i not above it
    is round-off (e.g. a gradient parallel to a face) and does not limit; wmin, wmax the
    range over the point and its neighbours."""
    return NOISE_REL * max(wmax - wi, wi - wmin) + NOISE_ABS * abs(wi)


@njit(cache=True, inline="always")
def bounded_phi(kind, wi, wmin, wmax, den, tol, eps2):
    """phi of one face for the bounds family: phi_kind(wmax - wi, den) if den > tol,
    phi_kind(wmin - wi, den) if den < -tol, else 1 (tol from ``noise_floor``)."""
    if den > tol:
        return phi_by_index(kind, wmax - wi, den, eps2)
    if den < -tol:
        return phi_by_index(kind, wmin - wi, den, eps2)
    return 1.0


@njit(cache=True, inline="always")
def limited_increment(kind, delta, g, eps2):
    """phi_kind(delta, g) g for the ratio limiters (none, minmod, van_leer, mc): the increment
    g of an end's value towards a pair's interface limited by the pair difference delta
    (r = delta / g). minmod and mc are written without the division (equal to phi g up to
    rounding): minmod(g, delta) and minmod(g, 2 delta), 0 when the signs differ; any other
    kind gives g (the bounds family limits per point, ``bounded_phi``). ``eps2`` is unused
    by these limiters (the signature of phi)."""
    if kind == 1:
        if delta * g <= 0.0:
            return 0.0
        return g if abs(g) <= abs(delta) else delta
    if kind == 3:
        if delta * g <= 0.0:
            return 0.0
        return g if abs(g) <= 2.0 * abs(delta) else 2.0 * delta
    if kind == 2:
        return phi_van_leer(delta, g, eps2) * g
    return g
