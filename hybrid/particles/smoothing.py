"""Smoothing lengths and particle volumes (seed §2.4 "h variable", §3.2; docs/particles.md).

Gather volume ("from the geometry"):   w_i = 1 / sum_j W(x_i - x_j, h_i)   (j = i included)

Variable smoothing length: h_i = eta w_i^(1/d) with the gather volume at h_i. Since
h^d W(r, h) = theta(r/h), this is one scalar equation per particle,

    S_i(h_i) = sum_j theta(|x_i - x_j| / h_i) = eta^d,

with S_i non-decreasing in h (theta decreasing) from S_i(0+) = theta(0): a unique root
whenever eta^d > theta(0). On a lattice of spacing dx, S(h) ~ (h/dx)^d, so h ~ eta dx and
the neighbour count stays near that of the lattice (e.g. 2 floor(2 eta) in 1D for support
2h). Solved per particle by safeguarded Newton (default) or the fixed point
h <- eta h S(h)^(-1/d), on a gather candidate list with a skin that is widened for the
particles whose root lies beyond it.

Volumes are selectable: ``geometry`` (gather volume) or ``mass`` (m_i / rho_i).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from hybrid.errors import CaseError
from hybrid.parallel import threaded
from hybrid.particles.kernels import dtheta, get_kernel, theta, w as kernel_w
from hybrid.particles.neighbours import (ROW_BLOCKS, Box, Neighbours, find_neighbours,
                                         longest_row, pair_offset)

METHODS = {"newton": 0, "fixed_point": 1}
VOLUME_SOURCES = ("geometry", "mass")
SMOOTHING_MODES = ("constant", "variable")


@threaded(cache=True)
def _kernel_sum(x, h, off, idx, period, kid, out):
    """out[i] = sum_j W(x_i - x_j, h_i), self term included."""
    n, dim = x.shape
    for i in prange(n):
        s = kernel_w(0.0, h[i], dim, kid)
        for e in range(off[i], off[i + 1]):
            s += kernel_w(np.sqrt(pair_offset(x, i, idx[e], period)[3]), h[i], dim, kid)
        out[i] = s


@njit(cache=True)
def _S(r, h, dim, kid, support):
    """(S(h), dS/dh) = sum_j theta(r_j/h) (+ theta(0)) and sum_j -theta'(q) q / h."""
    s = theta(0.0, dim, kid)
    ds = 0.0
    for m in range(r.shape[0]):
        q = r[m] / h
        if q < support:
            s += theta(q, dim, kid)
            ds -= dtheta(q, dim, kid) * q / h
    return s, ds


@threaded(cache=True)
def _solve_h(x, hg, hmax, off, idx, period, kid, support, target, method, tol, max_iter,
             h, w, iters, flagged):
    """Per particle: root of S_i(h) = target on (0, hmax_i], starting from hg_i, until
    |S_i - target| <= tol target or a step changes h by <= tol h.

    flagged[i] = True when S_i(hmax_i) < target (the root lies beyond the candidates).
    """
    n, dim = x.shape
    kmax = longest_row(off)
    blocks = min(n, ROW_BLOCKS)
    # the candidate distances in one small buffer per block of rows (one buffer for all rows
    # is fresh pages at every call, whose page faults cost a large part of the pass)
    for b in prange(blocks):
        dist = np.empty(kmax)
        for i in range(b * n // blocks, (b + 1) * n // blocks):
            m = off[i + 1] - off[i]
            r = dist[:m]
            for e in range(m):
                r[e] = np.sqrt(pair_offset(x, i, idx[off[i] + e], period)[3])
            hi = hmax[i]
            s_hi = _S(r, hi, dim, kid, support)[0]
            flagged[i] = s_hi < target
            if flagged[i]:
                h[i] = hi
                w[i] = hi ** dim / s_hi
                iters[i] = 0
                continue
            lo = 0.0
            hc = min(max(hg[i], 1e-3 * hi), hi)
            it = 0
            while it < max_iter:
                s, ds = _S(r, hc, dim, kid, support)
                g = s - target
                if abs(g) <= tol * target:
                    break
                it += 1
                if g < 0.0:
                    lo = hc
                else:
                    hi = hc
                if method == 0:
                    hn = hc - g / ds if ds > 0.0 else -1.0
                    if not (lo <= hn <= hi):
                        hn = 0.5 * (lo + hi)
                else:
                    hn = min(hc * (target / s) ** (1.0 / dim), hmax[i])
                done = abs(hn - hc) <= tol * hc
                hc = hn
                if done:
                    break
            s = _S(r, hc, dim, kid, support)[0]
            h[i] = hc
            w[i] = hc ** dim / s
            iters[i] = it


def gather_volume(x, h, neighbours: Neighbours, kernel="cubic_spline"):
    """w_i = 1 / sum_j W(x_i - x_j, h_i), j = i included (seed §3.2, docs/particles.md). Returns (N,).

    ``neighbours`` must contain every j with |x_i - x_j| < support h_i (gather or symmetric).
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    n = x.shape[0]
    h = np.ascontiguousarray(np.broadcast_to(np.asarray(h, dtype=np.float64), (n,)))
    k = get_kernel(kernel)
    out = np.empty(n)
    _kernel_sum(x, h, neighbours.offsets, neighbours.index,
                np.ascontiguousarray(neighbours.period, dtype=np.float64), k.kid, out)
    return 1.0 / out


def particle_volumes(source, *, x=None, h=None, neighbours=None, kernel="cubic_spline",
                     m=None, rho=None):
    """Volumes w (N,) from ``geometry`` (gather volume of x, h, neighbours) or ``mass`` (m / rho)."""
    if source == "geometry":
        if x is None or h is None or neighbours is None:
            raise CaseError("geometry volumes need x, h and neighbours")
        return gather_volume(x, h, neighbours, kernel)
    if source == "mass":
        if m is None or rho is None:
            raise CaseError("mass volumes need m and rho")
        rho = np.asarray(rho, dtype=np.float64)
        if np.any(rho <= 0.0):
            raise CaseError("mass volumes need rho > 0")
        return np.asarray(m, dtype=np.float64) / rho
    raise CaseError(
        f"volume source {source!r} is unknown; choose one of: {', '.join(VOLUME_SOURCES)}"
    )


@dataclass
class SmoothingResult:
    """h (N,), gather volumes w (N,) at h, symmetric ``neighbours`` at radius support*h,
    gather neighbour counts (N,) (|x_i - x_j| < support h_i, self excluded), iterations (N,)
    of the last solve, and the number of candidate searches."""

    h: np.ndarray
    w: np.ndarray
    neighbours: Neighbours
    counts: np.ndarray
    iterations: np.ndarray
    searches: int


def adapt_smoothing_length(x, eta, kernel="cubic_spline", box: Box | None = None, h0=None,
                           tol=1e-10, max_iter=100, method="newton", skin=0.3,
                           max_searches=20) -> SmoothingResult:
    """h_i = eta w_i^(1/d) with the gather volume w_i at h_i, i.e. S_i(h_i) = eta^d (see module doc).

    x (N, dim); eta > theta(0)^(1/d); h0 scalar or (N,) initial guess (default: eta times the
    mean spacing of the box or bounding box); Newton or fixed-point iterations to relative
    tolerance ``tol``; candidates searched with radius (1 + skin) support h.
    """
    k = get_kernel(kernel)
    x = np.ascontiguousarray(x, dtype=np.float64)
    n, dim = x.shape
    try:
        mid = METHODS[method]
    except KeyError:
        raise CaseError(
            f"smoothing method {method!r} is unknown; choose one of: {', '.join(METHODS)}"
        ) from None
    target = float(eta) ** dim
    th0 = float(theta(0.0, dim, k.kid))
    if not target > th0:
        raise CaseError(f"eta = {eta!r} too small: need eta^d > theta(0) = {th0:.4g} ({k.name}, d = {dim})")
    if h0 is None:
        ext = np.ptp(x, axis=0) if n > 1 else np.ones(dim)
        if box is not None:
            ext = np.where(box.periodic, box.length, ext)
        vol = float(np.prod(np.where(ext > 0, ext, 1.0)))
        h0 = eta * (vol / max(n, 1)) ** (1.0 / dim)
    hg = np.array(np.broadcast_to(np.asarray(h0, dtype=np.float64), (n,)))
    h = np.empty(n)
    w = np.empty(n)
    iters = np.empty(n, dtype=np.int64)
    flagged = np.empty(n, dtype=np.bool_)
    period = box.period if box is not None else np.zeros(dim)
    for search in range(1, max_searches + 1):
        hmax = (1.0 + skin) * hg
        cand = find_neighbours(x, k.support * hmax, box, "gather")
        _solve_h(x, hg, hmax, cand.offsets, cand.index, period, k.kid, k.support, target,
                 mid, tol, max_iter, h, w, iters, flagged)
        if not flagged.any():
            break
        hg = np.where(flagged, 2.0 * hmax, h)
    else:
        raise CaseError(f"smoothing length did not settle after {max_searches} searches")
    nb = find_neighbours(x, k.support * h, box, "symmetric")
    counts = np.diff(find_neighbours(x, k.support * h, box, "gather").offsets)
    return SmoothingResult(h, w, nb, counts, iters, search)


def smoothing_lengths(mode, x, eta, *, dx=None, kernel="cubic_spline", box=None, **kw):
    """h (N,): ``constant`` (eta dx for all, dx given) or ``variable`` (adapt_smoothing_length)."""
    if mode == "constant":
        if dx is None:
            raise CaseError("a constant smoothing length needs the particle spacing dx")
        return np.full(np.shape(x)[0], float(eta) * float(dx))
    if mode == "variable":
        return adapt_smoothing_length(x, eta, kernel, box, **kw).h
    raise CaseError(
        f"smoothing mode {mode!r} is unknown; choose one of: {', '.join(SMOOTHING_MODES)}"
    )
