"""Walls for particles: mirror (ghost) images and the weak wall term (seed §3.1).

**Ghost walls** (planar sides of the box): every particle within ``reach`` of a wall side
has a mirror image across it (and across two or three sides at a corner: double and triple
images); an image copies its source's h, volume and renormalisation (B' = R B R), its
primitive state with the velocity reflected about the wall's, v' = R v + 2 (v_w . n) n, and
its gradients (grad' W_v = s_v R grad W_v: the normal component of the velocity flips with
the reflection R). The pair fluxes of a particle with images are the wall's action on it;
the images receive nothing (what they would receive is the wall's impulse, booked).

**Weak walls** (any shape): in the weak form, the wall is a boundary term: the surface
integral of phi F . n over the wall, regularised by the kernel, is a source on the particles
near it (seed §3.1). Each wall element s (centroid y_s, area vector A_s out of the fluid,
``hybrid.boundary.geometry``) is spread over the particles with the partition of unity

    psi_i(y_s) = w_i W(y_s - x_i, h_i) / sum_k w_k W(y_s - x_k, h_k),
    A_i^wall = sum_s psi_i(y_s) A_s,      sum_i A_i^wall = sum_s A_s exactly,

and consistency needs the pair vectors of every particle to close with its wall vectors,
sum_j A_ij + A_i^wall = 0 (De Leffe et al. 2009; Ferrand et al. 2013): the free-stream
closure solves for it, correcting the wall vectors along their own normals only (they stay
normal to the wall, so a stream along it sees no flux through it; corrected as whole vectors,
as pairs to a fixed anchor, they tilted, and a Mach 3 stream along a wall lost 1.2% of its
density at the corners with the open sides; ``hybrid.pairs.closure``).
The flux through A_i^wall is the half Riemann problem of the particle state against its
mirror about the moving wall: no mass, the pressure p* of the symmetric problem

    f(p*; rho, p) = (v - v_w) . n      (f: the shock / rarefaction branch, Toro 2009 §4.3),
    G_iw = |A_iw| (0, p* n, p* v_w . n),

so mass is conserved exactly and the momentum change is the sum of the wall impulses.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from hybrid.particles.kernels import w as kernel_w


@njit(cache=True, inline="always")
def wall_pressure(rho, un, p, gamma):
    """p* of the Riemann problem between (rho, un, p) and its mirror (rho, -un, p) along the
    wall normal (un > 0: towards the wall, a compression): the root of f(p*) = un with f
    Toro's shock/rarefaction function of the state; 0 at vacuum (un <= -2c/(gamma-1))."""
    c = np.sqrt(gamma * p / rho)
    g1 = gamma - 1.0
    if un <= -2.0 * c / g1:
        return 0.0
    A = 2.0 / ((gamma + 1.0) * rho)
    Bk = g1 / (gamma + 1.0) * p
    # start: the two-rarefaction solution (exact for un <= 0), else the acoustic estimate
    if un <= 0.0:
        return p * (1.0 + 0.5 * g1 * un / c) ** (2.0 * gamma / g1)
    ps = max(p + rho * c * un, p)
    for _ in range(50):
        q = np.sqrt(A / (ps + Bk))
        f = (ps - p) * q - un
        df = q * (1.0 - 0.5 * (ps - p) / (ps + Bk))
        step = f / df
        ps_new = ps - step
        if ps_new <= p:
            ps_new = 0.5 * (ps + p)
        if abs(ps_new - ps) <= 1e-15 * ps:
            ps = ps_new
            break
        ps = ps_new
    return ps


@njit(cache=True)
def wall_fluxes(wp, wk, A, W, vwall, params, dU, impulse, dw, want_w):
    """For every wall pair k (particle wp[k], wall wk[k], vector A[k], the closure's
    corrected one ``corrected_wall_vectors`` with the free-stream correction):
    G = |A| (0, p* n, p* v_w . n) with the wall pressure of the particle state; dU[i] -= G,
    impulse[wall] += G (what the wall receives), and dw[i] += A . v_w if ``want_w`` (the
    wall face moves with the wall)."""
    gamma = params[0]
    nvar = W.shape[1]
    dim = A.shape[1]
    for k in range(wp.shape[0]):
        i = wp[k]
        wall = wk[k]
        area = 0.0
        for d in range(dim):
            area += A[k, d] * A[k, d]
        area = np.sqrt(area)
        if not area > 0.0:
            continue
        un = 0.0
        s = 0.0
        for d in range(dim):
            nd = A[k, d] / area
            un += (W[i, 1 + d] - vwall[wall, d]) * nd
            s += vwall[wall, d] * nd
        ps = wall_pressure(W[i, 0], un, W[i, nvar - 1], gamma)
        for d in range(dim):
            g = ps * A[k, d]
            dU[i, 1 + d] -= g
            impulse[wall, 1 + d] += g
        ge = ps * s * area
        dU[i, nvar - 1] -= ge
        impulse[wall, nvar - 1] += ge
        if want_w:
            f = 0.0
            for d in range(dim):
                f += A[k, d] * vwall[wall, d]
            dw[i] += f


@njit(cache=True)
def spread_elements(y, Aelem, welem, x, h, w, off, idx, kid, eligible, out_i, out_k, out_A):
    """The weak wall vectors: for every element s (rows of the CSR list ``off/idx`` over
    particles within reach of y_s), psi_i = w_i W(y_s - x_i, h_i) / sum_k w_k W(...) over the
    eligible particles, and A_i^wall += psi_i A_s accumulated per (particle, wall). Returns
    the number of (particle, wall) entries written to out_* (one per particle and wall:
    out_k the wall) and the number of elements that no particle could take."""
    m, dim = y.shape
    n = x.shape[0]
    nwall = 0
    for s in range(m):
        nwall = max(nwall, welem[s] + 1)
    slot = np.full((n, max(nwall, 1)), -1, dtype=np.int64)
    count = 0
    orphans = 0
    for s in range(m):
        tot = 0.0
        for e in range(off[s], off[s + 1]):
            i = idx[e]
            if not eligible[i]:
                continue
            r2 = 0.0
            for d in range(dim):
                q = y[s, d] - x[i, d]
                r2 += q * q
            tot += w[i] * kernel_w(np.sqrt(r2), h[i], dim, kid)
        if not tot > 0.0:
            orphans += 1
            continue
        for e in range(off[s], off[s + 1]):
            i = idx[e]
            if not eligible[i]:
                continue
            r2 = 0.0
            for d in range(dim):
                q = y[s, d] - x[i, d]
                r2 += q * q
            psi = w[i] * kernel_w(np.sqrt(r2), h[i], dim, kid) / tot
            if psi == 0.0:
                continue
            k = welem[s]
            if slot[i, k] < 0:
                slot[i, k] = count
                out_i[count] = i
                out_k[count] = k
                for d in range(dim):
                    out_A[count, d] = 0.0
                count += 1
            c = slot[i, k]
            for d in range(dim):
                out_A[c, d] += psi * Aelem[s, d]
    return count, orphans


def weak_wall_vectors(walls, t, x, h, w, kernel, eligible):
    """(particle index (K,), wall index (K,), A_i^wall (K, dim), orphan elements) of every
    particle near a wall at time t (the elements move with their wall); ``eligible`` (N,) marks the
    particles that share the wall elements (the fluid and buffers; not images)."""
    from hybrid.particles.neighbours import find_neighbours

    dim = x.shape[1]
    if not walls:
        return (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros((0, dim)), 0)
    y = np.concatenate([wl.centroids + t * wl.velocity for wl in walls])
    Ael = np.concatenate([wl.areas for wl in walls])
    wel = np.concatenate([np.full(wl.centroids.shape[0], k, dtype=np.int64)
                          for k, wl in enumerate(walls)])
    reach = kernel.support * float(np.max(h))
    m = y.shape[0]
    pts = np.concatenate([y, x])
    rad = np.concatenate([np.full(m, reach), np.full(x.shape[0], 1e-300)])
    nb = find_neighbours(pts, rad, None, "gather")
    # rows of the elements, particle indices only
    off = nb.offsets[:m + 1].copy()
    idx = nb.index[:off[-1]]
    keep = idx >= m
    row = np.repeat(np.arange(m), np.diff(off))
    counts = np.bincount(row[keep], minlength=m)
    off2 = np.zeros(m + 1, dtype=np.int64)
    np.cumsum(counts, out=off2[1:])
    idx2 = np.ascontiguousarray(idx[keep] - m)
    cap = int(idx2.shape[0]) + 1
    out_i = np.empty(cap, dtype=np.int64)
    out_k = np.empty(cap, dtype=np.int64)
    out_A = np.empty((cap, dim))
    count, orphans = spread_elements(np.ascontiguousarray(y), np.ascontiguousarray(Ael), wel,
                                     x, h, w, off2, idx2, kernel.kid,
                                     np.ascontiguousarray(eligible), out_i, out_k, out_A)
    return out_i[:count].copy(), out_k[:count].copy(), out_A[:count].copy(), orphans


def mirror_images(x, sides, t, reach):
    """The mirror images of the particles within ``reach`` of the planar wall sides.

    ``sides``: walls with ``plane = (axis, coordinate, sign)`` and a velocity (the plane at
    time t is coordinate + t v_axis). Returns (source (G,), walls (G, dim) int: per axis the
    index in ``sides`` of the wall the image is mirrored across, -1 where it is not). A
    particle near two sides on different axes also gets the double image (a corner), near
    three the triple one. Positions: ``image_positions``."""
    n, dim = x.shape
    by_axis = {}
    for k, wl in enumerate(sides):
        axis, coord, sign = wl.plane
        c = coord + t * wl.velocity[axis]
        by_axis.setdefault(axis, []).append((k, np.flatnonzero(sign * (c - x[:, axis]) < reach)))
    combos = [[]]
    for a in sorted(by_axis):
        combos = combos + [c + [(a,) + e] for c in combos for e in by_axis[a]]
    src, walls = [], []
    for combo in combos:
        if not combo:
            continue
        members = combo[0][2]
        for e in combo[1:]:
            members = np.intersect1d(members, e[2], assume_unique=True)
        if members.size == 0:
            continue
        w = np.full((members.size, dim), -1, dtype=np.int64)
        for (axis, k, _) in combo:
            w[:, axis] = k
        src.append(members)
        walls.append(w)
    if not src:
        return np.zeros(0, dtype=np.int64), np.zeros((0, dim), dtype=np.int64)
    return np.concatenate(src), np.concatenate(walls)


def image_positions(x, src, walls, sides, t):
    """Positions (G, dim) of the images (``mirror_images``) at time t: each mirrored axis a
    takes 2 c_a(t) - x_a, c_a(t) the plane of the wall walls[:, a]; and the wall velocity
    along the mirrored axes (G, dim), 0 elsewhere."""
    pos = x[src].copy()
    vw = np.zeros(pos.shape)
    for k, wl in enumerate(sides):
        axis, coord, _ = wl.plane
        sel = walls[:, axis] == k
        if sel.any():
            c = coord + t * wl.velocity[axis]
            pos[sel, axis] = 2.0 * c - pos[sel, axis]
            vw[sel, axis] = wl.velocity[axis]
    return np.ascontiguousarray(pos), vw


def mirror_vectors(v, reflected, wall_velocity_normal):
    """v' = R v + 2 (v_w . n) n per image: each mirrored axis a flips v_a to 2 vw_a - v_a
    (``wall_velocity_normal`` (G, dim): the wall velocity component along each mirrored
    axis, 0 elsewhere)."""
    out = np.where(reflected, 2.0 * wall_velocity_normal - v, v)
    return np.ascontiguousarray(out)


def mirror_gradients(grad, reflected):
    """grad'[v, b] = s_v s_b grad[v, b]: s_b = -1 on mirrored axes b, s_v = -1 for the
    velocity components along mirrored axes (grad (G, nvar, dim))."""
    G, nvar, dim = grad.shape
    sb = np.where(reflected, -1.0, 1.0)  # (G, dim)
    sv = np.ones((G, nvar))
    sv[:, 1:1 + dim] = sb
    return np.ascontiguousarray(grad * sv[:, :, None] * sb[:, None, :])


def mirror_matrices(B, reflected):
    """B' = R B R with R = diag(s_b) (B (G, dim, dim))."""
    sb = np.where(reflected, -1.0, 1.0)
    return np.ascontiguousarray(B * sb[:, :, None] * sb[:, None, :])
