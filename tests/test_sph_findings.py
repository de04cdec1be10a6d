"""The SPH schemes are what their docstrings say, and the seed's findings hold (§2.4, §3.2, §3.3).

Part 1 checks the numba pair kernels against plain numpy over all pairs (and the weak form
against the particle operator D*). Part 2 reproduces the paper's findings with
``hybrid.studies.sph``; the thresholds are the recorded targets (README's validation tables), the margins quoted in each
test are what was measured (python -m hybrid.studies.sph prints them all).
"""
import numpy as np
import pytest

from hybrid.particles.kernels import get_kernel
from hybrid.particles.neighbours import Box, find_neighbours
from hybrid.particles.operators import ParticleOperators
from hybrid.schemes.sph_classical import monaghan_rates, summation_density, vila_rates
from hybrid.schemes.sph_weak import (ShapedGeometry, ShapedOperators, kernel_metric, weak_rates,
                                     weak_rates_shaped)
from hybrid.studies import sph

KERNEL = get_kernel("cubic_spline")
ALPHA, BETA, EPS = 1.0, 2.0, 0.01


# ---------------------------------------------------------------------------------------
# part 1: kernels against dense references


def cloud(dim, seed=0, m=10):
    """Perturbed periodic lattice in [0, 1)^dim, variable h, random flow state."""
    rng = np.random.default_rng(seed)
    dx = 1.0 / m
    g = np.stack(np.meshgrid(*[np.arange(m)] * dim, indexing="ij"), -1).reshape(-1, dim)
    x = np.ascontiguousarray((g + 0.5) * dx + 0.25 * dx * rng.uniform(-1, 1, g.shape))
    n = x.shape[0]
    h = 1.3 * dx * (1.0 + 0.3 * np.sin(2 * np.pi * x[:, 0]))
    box = Box.make(np.zeros(dim), np.ones(dim), True)
    nb = find_neighbours(x, KERNEL.support * h, box, "symmetric")
    state = {
        "w": dx ** dim * rng.uniform(0.7, 1.3, n),
        "m": dx ** dim * rng.uniform(0.5, 1.5, n),
        "rho": rng.uniform(0.5, 2.0, n),
        "v": np.ascontiguousarray(rng.normal(0.0, 0.5, (n, dim))),
        "p": rng.uniform(0.2, 2.0, n),
    }
    state["c"] = np.sqrt(1.4 * state["p"] / state["rho"])
    return x, h, nb, box, state


def dense(x, h, period):
    """d = x_i - x_j (minimum image), r, W_ij = W(r, h_i), a_ij = grad_i W(., h_i), a_ji."""
    d = x[:, None, :] - x[None, :, :]
    for a in range(x.shape[1]):
        d[..., a] -= period[a] * np.floor(d[..., a] / period[a] + 0.5)
    r = np.sqrt((d * d).sum(-1))
    W, dWi = KERNEL.radial(r, np.broadcast_to(h[:, None], r.shape), x.shape[1])
    _, dWj = KERNEL.radial(r, np.broadcast_to(h[None, :], r.shape), x.shape[1])
    rs = np.where(r > 0, r, 1.0)
    aij = np.where(r > 0, dWi / rs, 0.0)[..., None] * d
    aji = -np.where(r > 0, dWj / rs, 0.0)[..., None] * d
    return d, r, W, aij, aji


def dense_pi(d, r, h, s):
    v, rho, c = s["v"], s["rho"], s["c"]
    vr = ((v[:, None, :] - v[None, :, :]) * d).sum(-1)
    hij = 0.5 * (h[:, None] + h[None, :])
    mu = hij * vr / (r * r + EPS * hij * hij)
    Pi = mu * (BETA * mu - ALPHA * 0.5 * (c[:, None] + c[None, :])) / (0.5 * (rho[:, None] + rho[None, :]))
    return np.where(vr < 0.0, Pi, 0.0)


def close(a, b, scale):
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * scale)


@pytest.mark.parametrize("dim", [1, 2])
def test_summation_density_and_monaghan_rates_match_dense_reference(dim):
    x, h, nb, box, s = cloud(dim, m=24 if dim == 1 else 10)
    d, r, W, aij, _ = dense(x, h, box.period)
    W = W + np.diag(KERNEL.radial(np.zeros(len(h)), h, dim)[0] - np.diag(W))  # self term W(0, h_i)
    rho = np.empty(len(h))
    summation_density(x, h, s["m"], nb.offsets, nb.index, nb.period, KERNEL.kid, rho)
    ref_rho = (W * s["m"][None, :]).sum(1)
    close(rho, ref_rho, ref_rho.max())

    dv, du = np.zeros_like(s["v"]), np.zeros(len(h))
    monaghan_rates(x, h, s["m"], s["rho"], s["v"], s["p"], s["c"], nb.offsets, nb.index,
                   nb.period, KERNEL.kid, ALPHA, BETA, EPS, dv, du)
    Pi = dense_pi(d, r, h, s)
    pr = s["p"] / s["rho"] ** 2
    coef = s["m"][None, :] * (pr[:, None] + pr[None, :] + Pi)
    ref_dv = -(coef[..., None] * aij).sum(1)
    vg = ((s["v"][:, None, :] - s["v"][None, :, :]) * aij).sum(-1)
    ref_du = (s["m"][None, :] * (pr[:, None] + 0.5 * Pi) * vg).sum(1)
    close(dv, ref_dv, np.abs(ref_dv).max())
    close(du, ref_du, np.abs(ref_du).max())


@pytest.mark.parametrize("dim", [1, 2])
def test_vila_rates_match_eq8(dim):
    x, h, nb, box, s = cloud(dim, seed=1, m=24 if dim == 1 else 10)
    _, _, _, aij, _ = dense(x, h, box.period)
    P = s["p"] * 1.3  # any per-particle pressure (p + Pi_v)
    dv, du = np.zeros_like(s["v"]), np.zeros(len(h))
    vila_rates(x, h, s["m"], s["rho"], s["v"], P, nb.offsets, nb.index, nb.period, KERNEL.kid, dv, du)
    k = s["m"][None, :] / (s["rho"][:, None] * s["rho"][None, :])
    ref_dv = -((k * (P[:, None] + P[None, :]))[..., None] * aij).sum(1)
    vg = ((s["v"][None, :, :] - s["v"][:, None, :]) * aij).sum(-1)
    ref_du = -(k * P[None, :] * vg).sum(1)
    close(dv, ref_dv, np.abs(ref_dv).max())
    close(du, ref_du, np.abs(ref_du).max())


@pytest.mark.parametrize("renormalize", [False, True])
@pytest.mark.parametrize("dim", [1, 2])
def test_weak_rates_are_w_Dstar_F_plus_symmetric_viscosity(dim, renormalize):
    """Inviscid: d(w U)/dt = -w D*.F exactly (the operator of hybrid.particles); with the
    viscosity: the dense pair formula, and sum_i d(w_i U_i)/dt = 0 to round-off."""
    x, h, nb, box, s = cloud(dim, seed=2, m=24 if dim == 1 else 10)
    w, v, p = s["w"], s["v"], s["p"]
    ops = ParticleOperators(x, w, h, nb, KERNEL, renormalize=renormalize)
    n = len(h)
    F = np.zeros((n, dim + 2, dim))
    for a in range(dim):
        F[:, 1 + a, a] = p
    F[:, dim + 1, :] = p[:, None] * v
    ref = -w[:, None] * ops.Dstar_div(F)
    dU = np.empty((n, dim + 2))
    weak_rates(x, h, w, ops.B, s["rho"], v, p, s["c"], nb.offsets, nb.index, nb.period,
               KERNEL.kid, 0.0, 0.0, EPS, dU)
    close(dU, ref, np.abs(ref).max())

    weak_rates(x, h, w, ops.B, s["rho"], v, p, s["c"], nb.offsets, nb.index, nb.period,
               KERNEL.kid, ALPHA, BETA, EPS, dU)
    d, r, _, aij, aji = dense(x, h, box.period)
    q = 0.5 * s["rho"][:, None] * s["rho"][None, :] * dense_pi(d, r, h, s)
    B = ops.B
    A = (w[:, None] * w[None, :])[..., None] * (np.einsum("iab,ijb->ija", B, aij)
                                                - np.einsum("jab,ijb->ija", B, aji))
    vbar = 0.5 * (v[:, None, :] + v[None, :, :])
    ref_visc = np.zeros_like(ref)
    ref_visc[:, 1:1 + dim] = -(q[..., None] * A).sum(1)
    ref_visc[:, -1] = -(q * (vbar * A).sum(-1)).sum(1)
    close(dU, ref + ref_visc, np.abs(ref + ref_visc).max())
    np.testing.assert_allclose(dU.sum(0), 0.0, atol=1e-13 * np.abs(dU).sum())


def shaped_cloud(seed=4, m=16, periodic=True, aspect=2.0):
    """2D perturbed lattice with random kernel metrics M_i = R diag(mu, 1/mu) R^T, mu in
    [1, aspect], and a symmetric list holding the ellipses (radius support h_i sqrt(mu_i))."""
    rng = np.random.default_rng(seed)
    dx = 1.0 / m
    g = np.stack(np.meshgrid(np.arange(m), np.arange(m), indexing="ij"), -1).reshape(-1, 2)
    x = np.ascontiguousarray((g + 0.5) * dx + 0.25 * dx * rng.uniform(-1, 1, g.shape))
    n = x.shape[0]
    h = 1.1 * dx * (1.0 + 0.2 * np.sin(2 * np.pi * x[:, 0]))
    mu = rng.uniform(1.0, aspect, n)
    phi = rng.uniform(0, np.pi, n)
    R = np.stack([np.stack([np.cos(phi), -np.sin(phi)], -1), np.stack([np.sin(phi), np.cos(phi)], -1)], 1)
    M = np.ascontiguousarray(np.einsum("nab,nb,ncb->nac", R, np.stack([mu, 1 / mu], -1), R))
    box = Box.make(np.zeros(2), np.ones(2), periodic)
    nb = find_neighbours(x, KERNEL.support * h * np.sqrt(mu), box, "symmetric")
    return x, h, M, np.sqrt(mu), 1 / np.sqrt(mu), nb, box, rng


def dense_shaped(x, h, M, period):
    """d = x_i - x_j, s_ij = |d|_M_i, s_ji = |d|_M_j, a_ij = grad_i W_i(x_i - x_j), a_ji =
    grad_j W_j(x_j - x_i) (seen from row i), inside_ij (s_ij < 2 h_i), symmetric mask."""
    d = x[:, None, :] - x[None, :, :]
    for a in range(2):
        if period[a] > 0:
            d[..., a] -= period[a] * np.floor(d[..., a] / period[a] + 0.5)
    Mi_d = np.einsum("iab,ijb->ija", M, d)
    Mj_d = np.einsum("jab,ijb->ija", M, d)
    si = np.sqrt((d * Mi_d).sum(-1))
    sj = np.sqrt((d * Mj_d).sum(-1))
    _, dWi = KERNEL.radial(si, np.broadcast_to(h[:, None], si.shape), 2)
    _, dWj = KERNEL.radial(sj, np.broadcast_to(h[None, :], sj.shape), 2)
    aij = np.where(si > 0, dWi / np.where(si > 0, si, 1), 0.0)[..., None] * Mi_d
    aji = -np.where(sj > 0, dWj / np.where(sj > 0, sj, 1), 0.0)[..., None] * Mj_d
    inside = si < KERNEL.support * h[:, None]
    sym = (inside | (sj < KERNEL.support * h[None, :])) & ~np.eye(len(h), dtype=bool)
    return d, si, sj, aij, aji, inside, sym


def test_kernel_metric_is_the_unit_determinant_shape_of_F():
    rng = np.random.default_rng(5)
    F = np.eye(2) + 0.4 * rng.normal(size=(200, 2, 2))
    F[0] = np.diag([3.0, 0.5])  # axis ratio 6 > max_aspect
    M, smax, smin = kernel_metric(F, 4.0)
    np.testing.assert_allclose(np.linalg.det(M), 1.0, rtol=1e-12)
    b = np.einsum("nac,nbc->nab", F, F)
    ref = np.linalg.inv(b) * np.sqrt(np.linalg.det(b))[:, None, None]
    aspect = np.sqrt(np.linalg.eigvalsh(b)[:, 1] / np.linalg.eigvalsh(b)[:, 0])
    ok = aspect <= 4.0
    np.testing.assert_allclose(M[ok], ref[ok], rtol=1e-10, atol=1e-12)
    mu = np.linalg.eigvalsh(M)
    np.testing.assert_allclose(smax, 1 / np.sqrt(mu[:, 0]), rtol=1e-10)
    np.testing.assert_allclose(smin, 1 / np.sqrt(mu[:, 1]), rtol=1e-10)
    np.testing.assert_allclose(mu[0], [0.25, 4.0], rtol=1e-12)  # capped: axis ratio 4
    assert np.allclose(M[0], np.diag([0.25, 4.0]))  # same axes as b


@pytest.mark.parametrize("renormalize", [False, True])
def test_shaped_rates_match_dense_reference(renormalize):
    """Lagrangian kernel shapes: E_i, grad v, the neighbour selection and the pair exchange
    (pressure and viscosity) against dense numpy over random metrics; conservative; with
    M = I the isotropic kernel (weak_rates) exactly."""
    x, h, M, smax, smin, nb, box, rng = shaped_cloud()
    n = len(h)
    w = (1.0 / 16) ** 2 * rng.uniform(0.7, 1.3, n)
    rho = rng.uniform(0.5, 2.0, n)
    v = np.ascontiguousarray(rng.normal(0.0, 0.5, (n, 2)))
    p = rng.uniform(0.2, 2.0, n)
    c = np.sqrt(1.4 * p / rho)
    geo = ShapedGeometry(x, h, w, nb, M, smax, smin)
    ops = ShapedOperators(geo, w, v, np.broadcast_to(np.eye(2), (n, 2, 2)).copy(), np.ones(n),
                          KERNEL.kid, renormalize)
    d, si, sj, aij, aji, inside, sym = dense_shaped(x, h, M, box.period)
    ref_E = -np.einsum("j,ija,ijb->iab", w, np.where(inside[..., None], aij, 0.0), d)
    close(ops.E, ref_E, np.abs(ref_E).max())
    Gv = np.einsum("j,ija,ijb->iab", w, v[None, :, :] - v[:, None, :], np.where(inside[..., None], aij, 0.0))
    ref_L = np.einsum("iac,ibc->iab", Gv, np.linalg.inv(ref_E))
    np.testing.assert_allclose(ops.L, ref_L, rtol=0, atol=1e-10 * np.abs(ref_L).max())
    assert np.array_equal(ops.cnt, sym.sum(1))
    for i in (0, 7, 100):
        assert set(ops.sel[nb.offsets[i]:nb.offsets[i] + ops.cnt[i]]) == set(np.flatnonzero(sym[i]))

    dU = np.empty((n, 4))
    weak_rates_shaped(x, h, M, w, ops.B, rho, v, p, c, nb.offsets, ops.cnt, ops.sel, ops.gi, nb.period,
                      KERNEL.kid, ALPHA, BETA, EPS, dU, ops.pair, ops.mirror)
    B = ops.B
    ww = (w[:, None] * w[None, :])[..., None]
    P = ww * np.einsum("iab,ijb->ija", B, aij)
    Q = ww * np.einsum("jab,ijb->ija", B, aji)
    A = P - Q
    r2 = (d * d).sum(-1)
    r = np.sqrt(r2)
    hij = 0.5 * (h[:, None] * r / np.where(si > 0, si, 1) + h[None, :] * r / np.where(sj > 0, sj, 1))
    vr = ((v[:, None, :] - v[None, :, :]) * d).sum(-1)
    with np.errstate(invalid="ignore"):  # the diagonal (0/0) is masked below
        mu = hij * vr / (r2 + EPS * hij * hij)
    Pi = np.where(vr < 0, mu * (BETA * mu - ALPHA * 0.5 * (c[:, None] + c[None, :]))
                  / (0.5 * (rho[:, None] + rho[None, :])), 0.0)
    q = np.where(sym, 0.5 * rho[:, None] * rho[None, :] * Pi, 0.0)
    gm = p[:, None, None] * P - p[None, :, None] * Q + q[..., None] * A
    vbar = 0.5 * (v[:, None, :] + v[None, :, :])
    ge = (p[:, None] * np.einsum("ia,ija->ij", v, P) - p[None, :] * np.einsum("ja,ija->ij", v, Q)
          + q * (vbar * A).sum(-1))
    ref = np.zeros_like(dU)
    ref[:, 1:3] = -np.where(sym[..., None], gm, 0.0).sum(1)
    ref[:, 3] = -np.where(sym, ge, 0.0).sum(1)
    close(dU, ref, np.abs(ref).max())
    np.testing.assert_allclose(dU.sum(0), 0.0, atol=1e-13 * np.abs(dU).sum())

    # M = I: the isotropic scheme
    I = np.ascontiguousarray(np.broadcast_to(np.eye(2), (n, 2, 2)))
    geo = ShapedGeometry(x, h, w, nb, I, np.ones(n), np.ones(n))
    ops = ShapedOperators(geo, w, v, I.copy(), np.ones(n), KERNEL.kid, renormalize)
    weak_rates_shaped(x, h, I, w, ops.B, rho, v, p, c, nb.offsets, ops.cnt, ops.sel, ops.gi, nb.period,
                      KERNEL.kid, ALPHA, BETA, EPS, dU, ops.pair, ops.mirror)
    iso = ParticleOperators(x, w, h, nb, KERNEL, renormalize=renormalize)
    ref = np.empty_like(dU)
    weak_rates(x, h, w, iso.B, rho, v, p, c, nb.offsets, nb.index, nb.period, KERNEL.kid,
               ALPHA, BETA, EPS, ref)
    close(dU, ref, np.abs(ref).max())


def test_shaped_gradient_is_exact_on_linear_fields():
    """The renormalized D of the shaped kernels (which transports the shapes) is P1-exact on a
    disordered cloud with random metrics, boundary particles included."""
    x, h, M, smax, smin, nb, box, rng = shaped_cloud(seed=6, periodic=False, aspect=3.0)
    n = len(h)
    w = (1.0 / 16) ** 2 * rng.uniform(0.7, 1.3, n)
    G = rng.normal(size=(2, 2))
    v = np.ascontiguousarray(x @ G.T + 0.3)
    F = np.ascontiguousarray(np.eye(2) + 0.1 * rng.normal(size=(n, 2, 2)))
    ops = ShapedOperators(ShapedGeometry(x, h, w, nb, M, smax, smin), w, v, F, np.ones(n),
                          KERNEL.kid, True)
    np.testing.assert_allclose(ops.L, np.broadcast_to(G, (n, 2, 2)), atol=1e-12)
    np.testing.assert_allclose(ops.div, np.trace(G), atol=1e-12)
    np.testing.assert_allclose(ops.dF, np.einsum("ab,nbc->nac", G, F), atol=1e-12)


def test_shaped_smoothing_length_and_density():
    """h_i solves sum_j theta(s_ij / h_i) = eta^d with the kernel distance (j = i included),
    w_i = h_i^d / S_i, and the shaped summation density, on a disordered periodic lattice."""
    case = sph.periodic_tube(2, 16, "sph-renormalized", "variable")
    case["scheme"].update({"kernel_shape": "lagrangian", "volumes": "mass"})
    from hybrid.io.case import load_case
    from hybrid.run import build
    _, s, st, _ = build(load_case(case))
    rng = np.random.default_rng(7)
    st["F"] = np.ascontiguousarray(np.eye(2) + 0.25 * rng.normal(size=(s.n, 2, 2)))
    d = s.derived(st)
    g = d.geo
    _, si, _, _, _, inside, _ = dense_shaped(st["x"], g.h, g.M, s.box.period)
    th = np.where(inside, KERNEL.radial(si / g.h[:, None], np.ones_like(si), 2)[0], 0.0)
    th0 = KERNEL.radial(np.zeros(1), np.ones(1), 2)[0][0]
    np.fill_diagonal(th, th0)
    np.testing.assert_allclose(th.sum(1), s.eta ** 2, rtol=1e-9)
    np.testing.assert_allclose(d.rho, (th / g.h[:, None] ** 2 * s.m[None, :]).sum(1), rtol=1e-9)
    np.testing.assert_allclose(d.w, s.m / d.rho, rtol=1e-14)


# ---------------------------------------------------------------------------------------
# part 2: the paper's findings


def test_variable_h_fixes_the_rarefaction():
    """§2.4: at constant h the particles spread in the fan and the scheme fails there.

    Measured (h/dx = 1.3, 400 particles): fan L1(rho) 6.4e-2 (sph-conservative, constant h)
    vs 6.9e-3 (sph-weak, variable h), a factor 9.3; asserted: a factor 5.
    """
    rows = sph.rarefaction(pairs=(("sph-conservative", "constant"), ("sph-weak", "variable")))
    const, var = rows
    assert var["fan_density"] < const["fan_density"] / 5, rows
    assert var["fan_pressure"] < const["fan_pressure"] / 5, rows


@pytest.mark.parametrize("dim", [1, 2])
def test_conservative_forms_conserve_to_round_off(dim):
    """§2.2, §3.2: sph-conservative (constant h) and sph-weak (variable h) over 1000 steps."""
    for scheme, smoothing in (("sph-conservative", "constant"), ("sph-weak", "variable")):
        c = sph.conservation(dim, scheme, smoothing)
        assert c["steps"] == 1000 and c["conservative"]
        assert max(c["drift"]) <= 1e-12, c


@pytest.mark.parametrize("dim", [1, 2])
def test_naive_gather_variable_h_does_not_conserve(dim):
    """§2.4: the gather form with variable h (grad W_ji != -grad W_ij) drifts measurably.

    Measured after 1000 steps: momentum 4e-2 (1D) and 0.5 (2D), energy 7e-2 / 0.37 relative.
    """
    c = sph.conservation(dim, "sph-monaghan", "variable")
    assert not c["conservative"]
    assert max(c["drift"][1:]) > 1e-4, c
    assert c["drift"][0] == 0.0  # masses are constant


def test_fig3_ratio_sweep():
    """§3.3 Fig. 3. Measured plateau errors (dx/h = 0.5, 0.8, 1, 1.25, 1.666):
    renormalized 0.0019 0.0012 0.0010 0.0006 0.0075; sph-weak 0.0029 0.018 0.020 0.32 0.82."""
    rows = sph.ratio_sweep()
    ren = {r["dx_over_h"]: r["plateau"] for r in rows if r["scheme"] == "sph-renormalized"}
    weak = {r["dx_over_h"]: r["plateau"] for r in rows if r["scheme"] == "sph-weak"}
    assert all(e <= 0.01 for e in ren.values()), ren
    assert weak[1.666] >= 3 * ren[1.666], (weak, ren)
    assert weak[0.5] <= 0.01, weak  # the standard scheme is right near dx/h = 0.5 ...
    assert weak[1.25] > 0.05 and weak[1.666] > 0.05, weak  # ... and wrong far from it


@pytest.mark.slow
def test_renormalized_with_8_neighbours_matches_standard_with_25():
    """§3.3: in 2D, 8 neighbours suffice for the renormalized scheme (planar Sod, 200 x 16).

    Measured: renormalized, h = dx, lagrangian kernel shapes, 8.0 neighbours initially (9.4
    at t = 0.2): L1(rho) 3.55e-3, max |v_y| 3e-5; standard sph-weak, h = 1.5 dx, 24.0
    neighbours: 4.03e-3; ratio 0.88 (target 1.2). With isotropic kernels the renormalized
    scheme gives 8.1e-3 (12.0e-3 when held 1D: the deformed lattice is under-resolved across
    the compression, and the contact goes unstable). Cost per step: hybrid bench
    sph2d_neighbours (not timed here).
    """
    std, ren = sph.neighbours_2d()
    assert 20 <= std["neighbours_initial"] <= 30 and 6 <= ren["neighbours_initial"] <= 10
    assert ren["neighbours_final"] <= 12, ren
    assert ren["density"] <= 1.2 * std["density"], (std, ren)
    assert ren["transverse"] <= 1e-3, ren  # the planar flow stays planar


@pytest.mark.slow
def test_lagrangian_kernel_shapes_stabilize_deformed_lattices():
    """§3.3, why the isotropic 8-neighbour scheme fails in planar flows: on a lattice
    compressed 2.1x along x (behind the Sod shock) the linearized renormalized operator of a
    uniform state has a real eigenvalue 1.83 c/Delta with isotropic kernels (B^yy = 2.2), 0.47
    with lagrangian shapes (B = I), close to the undeformed lattice's 0.30; standard scheme
    with 28 neighbours: 0.07."""
    iso = sph.lattice_growth(1 / 2.1, {"scheme.kernel_shape": "isotropic"})
    lag = sph.lattice_growth(1 / 2.1)
    assert iso["growth"] > 1.5 and iso["B_max"] > 2.0, iso
    assert lag["growth"] < 0.6 and lag["B_max"] < 1.05 and lag["neighbours"] <= 9, lag


def test_lagrangian_kernel_shapes_conserve_and_reduce_to_isotropic_in_1d():
    """The shaped pair exchange stays antisymmetric: round-off conservation (2D periodic
    tube, 300 steps); in 1D a kernel has no shape: bitwise the isotropic Sod up to round-off."""
    from hybrid.run import run_case
    case = sph.periodic_tube(2, 24, "sph-renormalized", "variable")
    case["scheme"].update({"kernel_shape": "lagrangian", "volumes": "mass"})
    r = run_case(case, write=False, max_steps=300)
    assert r.steps == 300 and max(abs(r.drift)) <= 1e-12, r.drift
    a = sph.sod("sod_sph", **{"scheme.name": "sph-renormalized"})
    b = sph.sod("sod_sph", **{"scheme.name": "sph-renormalized", "scheme.kernel_shape": "lagrangian"})
    assert a.steps == b.steps
    assert abs(a.errors["density"] - b.errors["density"]) <= 1e-12


@pytest.mark.slow
def test_sod_every_scheme():
    """Every scheme on 1D Sod (equal spacing and equal masses): the README's table figures,
    and ranked as in the paper: with variable h the weak forms beat the naive gather forms,
    and the renormalized scheme is the most accurate."""
    from hybrid.validate import SPH_SOD_TABLE

    rows = sph.sod_table()
    err = {(r["case"], r["scheme"], r["smoothing"]): r["density"] for r in rows}
    # the README's table (equal spacing), each figure to 1% (hybrid validate checks the same)
    for r in rows:
        ref = SPH_SOD_TABLE.get((r["scheme"], r["smoothing"])) if r["case"] == "sod_sph" else None
        if ref is not None:
            got = (r["density"], r["velocity"], r["pressure"])
            np.testing.assert_allclose(got, ref, rtol=0.01, err_msg=str(r))
    for case in ("sod_sph", "sod_sph_equal_mass"):
        ren = err[(case, "sph-renormalized", "variable")]
        assert ren <= err[(case, "sph-weak", "variable")]
        assert err[(case, "sph-weak", "variable")] < err[(case, "sph-monaghan", "variable")]
