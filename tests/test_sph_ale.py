"""SPH-ALE: kernels against references, conservation for any transport field,
free stream, Sod and acoustic convergence, FV comparison; Sedov, Gresho and KH are slow.

The figures are computed by ``hybrid.studies.sph_ale`` (``python -m hybrid.studies.sph_ale``).
"""
import numpy as np
import pytest

from conftest import CASES
from hybrid import ale
from hybrid.errors import CaseError
from hybrid.io.case import load_case
from hybrid.particles.operators import ParticleOperators
from hybrid.pairs import scatter_pair_fluxes
from hybrid.pairs.closure import close_pair_vectors
from hybrid.run import build, run_case
from hybrid.studies import sph_ale as study


def _scheme(dim=2, n=10, perturbation=0.2, initial=None, smoothing="variable", h_over_dx=1.3,
            **scheme):
    case = load_case({
        "title": "t", "description": "d", "reference": "r", "name": "t",
        "physics": {"dim": dim},
        "particles": {"bounds": [[0.0, 1.0]] * dim, "count": [n] * dim,
                      "periodic": ["x", "y", "z"][:dim], "perturbation": perturbation,
                      "smoothing": smoothing, "h_over_dx": h_over_dx},
        "initial": initial or {"type": "sound_wave", "amplitude": 0.1, "wavenumber": [1.0] * dim},
        "scheme": {"name": "sph-ale", **scheme},
        "time": {"t_end": 1.0},
    })
    law, scheme_, state, _ = build(case)
    return scheme_, state


# --------------------------------------------------------------------------- transport fields

def test_transport_registry_and_errors():
    assert set(ale.TRANSPORTS) == {"lagrangian", "eulerian", "prescribed", "regularized"}
    with pytest.raises(CaseError, match="choose one of: eulerian, lagrangian, prescribed, regularized"):
        ale.get_transport("shifted", 2)
    with pytest.raises(CaseError, match="unknown key 'speed'"):
        ale.get_transport({"type": "prescribed", "speed": 1.0}, 2)
    with pytest.raises(CaseError, match="transport"):
        _scheme(transport="warp")


def test_prescribed_and_basic_fields():
    x = np.random.default_rng(0).random((50, 2))
    W = np.random.default_rng(1).random((50, 4)) + 0.5
    ctx = ale.TransportContext(x=x, t=0.3, W=W, c=np.ones(50), h=np.full(50, 0.1), ops=None,
                               dstar_one=lambda: None)
    f = ale.get_transport({"type": "prescribed", "velocity": [1.0, -0.5], "amplitude": [0.0, 0.2],
                           "wavenumber": [2.0], "frequency": 1.5}, 2)
    v0 = f.velocity(ctx)
    expect_y = -0.5 + 0.2 * np.sin(2 * np.pi * (2.0 * x[:, 0] - 1.5 * 0.3))
    assert np.allclose(v0[:, 0], 1.0) and np.allclose(v0[:, 1], expect_y)
    assert np.array_equal(ale.get_transport("lagrangian", 2).velocity(ctx), W[:, 1:3])
    assert not ale.get_transport("eulerian", 2).moves


def test_regularized_shift_reduces_disorder():
    """The shifting velocity points against D*(1) = (1/w) sum_j A_ij: a short run with pure
    shifting (no flow) lowers max |sum_j A_ij| / w on a disordered cloud."""
    sch, st = _scheme(n=10, perturbation=0.3, smoothing="constant", order=1,
                      initial={"type": "uniform", "velocity": [0.0, 0.0]},
                      transport={"type": "regularized", "smoothing": 0.0, "shifting": 0.1})
    r0 = np.abs(sch.pair_sums(sch.configuration(st)) / sch.weights(st)[:, None]).max()
    from hybrid.run import kernel_threads
    from hybrid.time import ssp_rk2
    with kernel_threads(sch.n):
        for _ in range(20):
            st = ssp_rk2(st, 0.0, sch.max_dt(st, 0.4), sch.rhs, sch.after_stage)
    r1 = np.abs(sch.pair_sums(sch.configuration(st)) / sch.weights(st)[:, None]).max()
    assert r1 < 0.5 * r0, (r0, r1)


# --------------------------------------------------------------------------- kernels

@pytest.mark.parametrize("dim, form, transport, correction, volumes, extra", [
    (1, "weak", "eulerian", "none", "geometry", {}),
    (2, "renormalized", "lagrangian", "none", "geometry", {}),
    (2, "renormalized", "regularized", "free_stream", "integrated", {}),
    (3, "constant_h", "lagrangian", "none", "geometry", {}),
    (2, "renormalized", "lagrangian", "none", "geometry", {"reconstruction": "particle"}),
    (2, "renormalized", "lagrangian", "none", "geometry", {"limiter": "barth_jespersen"}),
    (2, "renormalized", "lagrangian", "free_stream", "geometry",
     {"limiter": "mc", "variables": "characteristic"}),
    (3, "constant_h", "lagrangian", "none", "geometry", {"variables": "characteristic"}),
])
def test_fused_kernel_matches_pair_machinery(dim, form, transport, correction, volumes, extra):
    """rhs (fused per-pair kernel) = reference_rhs (PairSet + hybrid.pairs.accumulate_pair_fluxes)."""
    sch, st = _scheme(dim=dim, n=12 if dim < 3 else 8, form=form, transport=transport,
                      correction=correction, volumes=volumes,
                      smoothing="constant" if form == "constant_h" else "variable", **extra)
    a, b = sch.rhs(st, 0.0), sch.reference_rhs(st, 0.0)
    assert a.keys() == b.keys()
    for k in a:
        scale = max(np.abs(b[k]).max(), 1e-300)
        assert np.abs(a[k] - b[k]).max() <= 1e-13 * scale, k


def test_pair_limiters_are_the_registry_ratio_limiters():
    from hybrid.fluxes import reconstruction as rec
    from hybrid.pairs.limiters import PHI_ORDER, limited_increment

    rng = np.random.default_rng(2)
    for dlt, g in rng.normal(size=(2000, 2)):
        for name, phi in (("minmod", rec.phi_minmod), ("van_leer", rec.phi_van_leer), ("mc", rec.phi_mc)):
            lim = PHI_ORDER.index(name)
            assert limited_increment(lim, dlt, g, 0.0) == pytest.approx(phi(dlt, g, 0.0) * g, rel=1e-14, abs=1e-300)
        assert limited_increment(PHI_ORDER.index("none"), dlt, g, 0.0) == g


def test_gradients_and_B_match_operators():
    sch, st = _scheme(n=14, perturbation=0.3)
    cfg = sch.configuration(st)
    W = sch.primitive(st)
    grad = sch.gradients(cfg, W)
    ops = ParticleOperators(cfg.geo.x, cfg.w, cfg.geo.h, cfg.geo.neighbours, sch.kernel.name,
                            renormalize=True)
    assert np.allclose(cfg.B, ops.B, rtol=1e-12, atol=1e-12)
    assert np.allclose(grad, ops.D(W), rtol=1e-11, atol=1e-13)


def test_pair_vectors_antisymmetric_linear_exact_and_closed():
    """A_ij = -A_ji by construction; on a lattice sum_j A_ij = 0 and sum_j A_ij (x)(x_j - x_i)/2
    = w_i I (linear fluxes exact); the closure makes sum_j A_ij = 0 on a disordered cloud."""
    sch, st = _scheme(n=12, perturbation=0.0, smoothing="constant")
    cfg = sch.configuration(st)
    ps = sch.pair_set(cfg)
    r = sch.pair_sums(cfg)
    assert np.abs(r).max() < 1e-14 * np.abs(ps.A).max()
    i, j, dx, _ = cfg.geo.neighbours.unique_pairs(cfg.geo.x)
    M = np.zeros((sch.n, 2, 2))
    np.add.at(M, i, ps.A[:, :, None] * (-dx)[:, None, :] / 2)
    np.add.at(M, j, ps.A[:, :, None] * (-dx)[:, None, :] / 2)
    assert np.allclose(M / cfg.w[:, None, None], np.eye(2), atol=1e-13)

    sch, st = _scheme(n=12, perturbation=0.3)
    cfg = sch.configuration(st)
    ps = sch.pair_set(cfg)
    r = sch.pair_sums(cfg)
    assert np.abs(r).max() > 1e-3 * np.abs(ps.A).max()  # disordered: not closed
    A = ps.A.copy()
    mu, its, res = close_pair_vectors(ps.i, ps.j, A, r, sch.frozen)
    closed = np.zeros_like(r)  # -sum_j A'_ij
    scatter_pair_fluxes(ps.i, ps.j, A, closed, sch.n)
    assert res < 1e-12 * np.abs(A).max() and np.abs(closed).max() == pytest.approx(res)


def test_cell_centroids_and_volumes():
    """c_i = sum_j (A_ij . delta_ij) delta_ij / ((d+1) w^A_i), w^A_i = sum_j A_ij . delta_ij / d
    (delta_ij = (x_j - x_i)/2) against numpy on a disordered cloud; on a lattice c = 0 and
    w^A = w."""
    sch, st = _scheme(n=12, perturbation=0.3)
    cfg = sch.configuration(st)
    c = sch.centroids(cfg)
    ps = sch.pair_set(cfg)
    i, j, dx, _ = cfg.geo.neighbours.unique_pairs(cfg.geo.x)
    delta = -0.5 * dx
    s = (ps.A * delta).sum(axis=1)
    vol = np.zeros(sch.n)
    mom = np.zeros((sch.n, 2))
    np.add.at(vol, i, s)
    np.add.at(vol, j, s)  # A_ji . delta_ji = A_ij . delta_ij
    np.add.at(mom, i, s[:, None] * delta)
    np.add.at(mom, j, -s[:, None] * delta)
    assert np.allclose(cfg.wA, vol / 2, rtol=1e-12)
    assert np.allclose(c, mom / (3 * cfg.wA[:, None]), rtol=1e-11, atol=1e-15)
    assert np.abs(c).max() > 1e-3 * cfg.geo.h.min()

    sch, st = _scheme(n=12, perturbation=0.0, smoothing="constant")
    cfg = sch.configuration(st)
    assert np.abs(sch.centroids(cfg)).max() < 1e-14
    assert np.allclose(cfg.wA, cfg.w, rtol=1e-12)


def _bj_case(dim, n, perturbation, h_over_dx=1.3):
    sch, st = _scheme(dim=dim, n=n, perturbation=perturbation, limiter="barth_jespersen",
                      h_over_dx=h_over_dx,
                      initial={"type": "riemann", "x0": 0.5, "left": {"rho": 1.0, "p": 1.0},
                               "right": {"rho": 0.125, "p": 0.1}})
    return sch, st, sch.configuration(st), sch.primitive(st)


def test_barth_jespersen_local_maximum_principle_and_mc_in_1d():
    """The limited gradient keeps every pair-midpoint value (from the centroid) within the
    neighbourhood's min and max; on a uniform 1D lattice it is the MC slope."""
    sch, st, cfg, W = _bj_case(2, 16, 0.3)
    W = W + 0.05 * np.sin(7.0 * cfg.geo.x[:, :1])  # a smooth part too
    grad = sch.gradients(cfg, W)
    cen = sch.centroids(cfg)
    i, j, dx, _ = cfg.geo.neighbours.unique_pairs(cfg.geo.x)
    lo, hi = W.copy(), W.copy()
    np.minimum.at(lo, i, W[j])
    np.minimum.at(lo, j, W[i])
    np.maximum.at(hi, i, W[j])
    np.maximum.at(hi, j, W[i])
    for a, b, off in ((i, j, -0.5 * dx), (j, i, 0.5 * dx)):
        face = W[a] + np.einsum("pva,pa->pv", grad[a], off - cen[a])
        assert np.all(face <= hi[a] + 1e-12) and np.all(face >= lo[a] - 1e-12)
    assert np.abs(grad).max() > 0.0

    sch, st, cfg, W = _bj_case(1, 40, 0.0, h_over_dx=1.0)  # two neighbours
    W = W + 0.02 * np.sin(9.0 * cfg.geo.x[:, :1])
    grad = sch.gradients(cfg, W)[:, :, 0]
    o = np.argsort(cfg.geo.x[:, 0])
    dxl = 1.0 / 40
    Wo = W[o]
    dm, dp = (Wo[1:-1] - Wo[:-2]) / dxl, (Wo[2:] - Wo[1:-1]) / dxl
    mc = np.where(dm * dp > 0, np.sign(dm) * np.minimum(np.minimum(2 * abs(dm), 2 * abs(dp)),
                                                         0.5 * abs(dm + dp)), 0.0)
    assert np.allclose(grad[o][1:-1], mc, atol=1e-10)


def test_characteristic_variables_round_trip():
    from hybrid.pairs.reconstruction import from_characteristic, to_characteristic

    rng = np.random.default_rng(4)
    for d in (1, 2, 3):
        n = rng.normal(size=d)
        n /= np.linalg.norm(n)
        q = rng.normal(size=d + 2)
        w = np.empty(d + 3)
        back = np.empty(d + 2)
        to_characteristic(q, n, 1.3, 0.7, w)
        from_characteristic(w, n, 1.3, 0.7, back)
        assert np.allclose(back, q, rtol=1e-13, atol=1e-14)
        assert abs(np.dot(w[1:1 + d], n)) < 1e-13  # the shear part is tangential


def test_reused_pair_list_exact_galilean_and_rebuilt():
    """The filtered lists equal a fresh search; a uniform translation and a small rotation
    reuse the candidates, a random displacement beyond the skin rebuilds them; the gather
    volume sum comes out of the same pass."""
    from hybrid.particles.neighbours import Box, ReusedPairList, find_neighbours
    from hybrid.particles.smoothing import gather_volume

    n = 40
    g = (np.arange(n) + 0.5) / n
    x0 = np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1).reshape(-1, 2)
    x0 = x0 + np.random.default_rng(0).uniform(-0.1, 0.1, x0.shape) / n
    box = Box.make([0.0, 0.0], [1.0, 1.0], True)
    h = np.full(x0.shape[0], 1.3 / n)
    R = 2.0 * h
    pl = ReusedPairList(0.2, box)

    def check(x):
        nb, ksum, (uoff, uidx) = pl.get(x, R, h, 0)
        ref = find_neighbours(x, R, box)
        for k in range(x.shape[0]):
            mine = np.sort(nb.index[nb.offsets[k]:nb.offsets[k + 1]])
            assert np.array_equal(mine, np.sort(ref.index[ref.offsets[k]:ref.offsets[k + 1]]))
            up = np.sort(uidx[uoff[k]:uoff[k + 1]])
            assert np.array_equal(up, mine[mine > k])
        assert np.allclose(1.0 / ksum, gather_volume(x, h, ref), rtol=1e-13)

    check(x0)
    assert pl.n_builds == 1
    check(x0 + np.array([3.7, -1.2]))  # uniform flow: no rebuild, however far
    c = x0 - 0.5
    theta = 0.1 / n  # a slow rotation about the centre: relative displacements ~ 0.1 dx
    rot = 0.5 + c @ np.array([[np.cos(theta), np.sin(theta)], [-np.sin(theta), np.cos(theta)]])
    check(rot)
    assert pl.n_builds == 1 and pl.n_reuses == 2
    check(x0 + np.random.default_rng(1).uniform(-0.3, 0.3, x0.shape) / n)
    assert pl.n_builds == 2


def test_fused_primitive_matches_law():
    sch, st = _scheme(n=10, perturbation=0.2)
    W = sch.primitive(st)
    ref = sch.law.cons_to_prim(st["wU"] / sch.weights(st)[:, None])
    assert np.allclose(W, ref, rtol=1e-14, atol=1e-15)
    W[:] = 0.0  # the public copy may be changed: the cache is not
    assert np.allclose(sch.primitive(st), ref, rtol=1e-14, atol=1e-15)


# --------------------------------------------------------------------------- conservation

@pytest.mark.parametrize("transport", ["lagrangian", "regularized"])
def test_conservation_1000_steps_periodic_2d(transport):
    r = study.conservation(transport, steps=1000)
    assert r["steps"] == 1000
    assert np.all(r["drift"] <= 1e-12), r["drift"]


def test_conservation_prescribed_transport_and_integrated_volumes():
    r = study.conservation({"type": "prescribed", "velocity": [0.3, -0.2], "amplitude": [0.1, 0.1],
                            "wavenumber": [1.0, 1.0], "frequency": 0.5},
                           steps=300, volumes="integrated")
    assert np.all(r["drift"] <= 1e-12), r["drift"]


# --------------------------------------------------------------------------- free stream

def test_free_stream():
    """Eulerian on a lattice: exact (sum_j A_ij = 0 by symmetry); a disordered cloud needs the
    closure (uncorrected, the deviation is O(1), reported by the study)."""
    assert study.free_stream()["velocity_deviation"] <= 1e-10
    assert study.free_stream(perturbation=0.2, correction="free_stream")["velocity_deviation"] <= 1e-10
    moving = study.free_stream(perturbation=0.2, transport="lagrangian", correction="free_stream",
                               volumes="integrated", steps=300)
    assert moving["velocity_deviation"] <= 1e-10


# --------------------------------------------------------------------------- Sod

def test_sod_lagrangian_case_400():
    r = run_case(CASES / "sod_sph_ale.toml", write=False)
    assert r.errors["density"] <= 2.0e-3
    assert np.all(r.drift < 1e-12)


def test_sod_lagrangian_order():
    Ns = [200, 400, 800]
    errs = [study.sod(N).errors["density"] for N in Ns]
    assert study.observed_order(Ns, errs) >= 0.8, errs


def test_sod_eulerian_400():
    r = run_case(CASES / "sod_sph_ale.toml", write=False, overrides={"scheme.transport": "eulerian"})
    assert r.errors["density"] <= 3.0e-3


def test_sod_against_fv():
    """Same resolution (400), same frame (Eulerian), the same flux (HLLC, the pairs' flux; the
    FV default's exact solver at strong jumps is not in the pairs) and the MC slope FV's
    Barth-Jespersen limiter gives in 1D: SPH-ALE within 1.2x of the second-order FV error."""
    fv = run_case(CASES / "sod_fv.toml", write=False,
                  overrides={"scheme.flux": "hllc"}).errors["density"]
    sph = run_case(CASES / "sod_sph_ale.toml", write=False,
                   overrides={"scheme.transport": "eulerian", "scheme.limiter": "mc"}).errors["density"]
    assert sph <= 1.2 * fv, (sph, fv)


def _sod_sharpest_lagrangian():
    return run_case(CASES / "sod_sph_ale.toml", write=False,
                    overrides={"scheme.limiter": "barth_jespersen",
                               "scheme.correction": "free_stream",
                               "scheme.volumes": "integrated"})


def test_sod_lagrangian_within_1_2_of_fv_on_one_measure():
    """The FV comparison at N = 400, each method scored on the same measure
    (``studies.sph_ale.fv_comparison``): against exact cell averages (FV's measure of
    docs/errors.md; particle cells bounded by the pair midpoints, the SPH-ALE faces) and
    against exact point values (the particles' measure; FV at its centroids)."""
    cmp = study.fv_comparison(400)
    lag = cmp["lagrangian"]
    assert lag["ratio_cell_average"] <= 1.2, cmp
    assert lag["ratio_point"] <= 1.2, cmp
    # the Eulerian set-up is FV's scheme on FV's faces: it must match FV on either measure
    assert cmp["eulerian"]["ratio_cell_average"] <= 1.05, cmp
    assert cmp["eulerian"]["ratio_point"] <= 1.05, cmp
    # why the measures must not be mixed: scoring FV's own cells at their centroids instead
    # of on averages adds over 10% at Sod's three discontinuities
    assert cmp["fv"]["point"] >= 1.1 * cmp["fv"]["cell_average"], cmp


def test_cell_average_measure_of_a_step():
    """``cell_average_l1`` against a hand-computed average: at t = 0 every particle cell
    lies on one side of x0 = 0.5 (the particles are at (k + 1/2)/N), so the exact cell
    averages are the initial states and the error is zero (to rounding); moving the particles so that a
    cell straddles x0 gives that cell's mixing error, w |rho_i - avg|."""
    case = load_case(CASES / "sod_sph_ale.toml")
    law, scheme, state, exact = build(case)
    assert scheme.cell_average_l1(state, exact, 0.0)["density"] <= 1e-15  # rho = (w rho) / w
    x = state["x"][:, 0]
    i = int(np.argmin(np.abs(x - (0.5 - 0.5 / 400))))  # last particle left of x0
    shifted = dict(state, x=state["x"] + np.where(np.arange(x.size) == i, 0.25 / 400,
                                                  0.0)[:, None])
    # particle i's cell is now [x_i - 3/8 dx, x_i + 5/8 dx] around the moved x_i: 1/8 dx of
    # it lies right of x0 where rho = 0.125
    xs = shifted["x"][:, 0]
    avg = np.where(xs < 0.5, 1.0, 0.125)
    avg[i] = (7 / 8) * 1.0 + (1 / 8) * 0.125
    w = scheme.weights(shifted)  # the gather volumes (and so rho) change near i too
    rho = scheme.primitive(shifted)[:, 0]
    m = scheme.scored(shifted)
    expect = (w * np.abs(rho - avg))[m].sum() / w[m].sum()
    got = scheme.cell_average_l1(shifted, exact, 0.0)["density"]
    assert abs(got - expect) <= 1e-12 * expect + 1e-15, (got, expect)


def test_sod_lagrangian_against_fv():
    """Lagrangian transport (the README's Sod figure), N = 400, with the FV limiter
    (Barth-Jespersen), the free-stream closure and volumes from dw/dt = sum_j A_ij . v0_ij:
    1.41e-3 at the points (1.30e-3 on cell averages; FV: 1.28e-3 / 1.137e-3), as an ALE
    finite-volume scheme with the same faces, limiter and centroid reconstruction (1.40e-3).
    What remains is the rarefaction: the particles thin out 2.35x there, 61 of them instead
    of FV's 89 cells."""
    r = _sod_sharpest_lagrangian()
    assert r.errors["density"] <= 2.0e-3  # the recorded Lagrangian Sod target
    assert np.all(r.drift < 1e-12)
    default = run_case(CASES / "sod_sph_ale.toml", write=False).errors["density"]
    particle = run_case(CASES / "sod_sph_ale.toml", write=False,
                        overrides={"scheme.reconstruction": "particle"}).errors["density"]
    assert default < 0.97 * particle, (default, particle)  # the centroid reconstruction


# --------------------------------------------------------------------------- acoustic wave

def test_sound_wave_order_1d():
    errs, order = study.wave_convergence([64, 128, 256], dim=1, transport="lagrangian")
    assert order >= 1.8, errs


def test_sound_wave_order_2d_perturbed_lattice():
    """10% random lattice perturbation, free-stream closure, MC pair limiter, 32/64/128."""
    errs, order = study.wave_convergence([32, 64, 128], dim=2, perturbation=0.1,
                                         correction="free_stream", limiter="mc")
    assert order >= 1.6, errs


@pytest.mark.parametrize("transport", ["lagrangian", "eulerian"])
def test_hancock_second_order_and_conservative(transport):
    """The one-stage MUSCL-Hancock step (time.integrator = 'hancock'): second order on the
    smooth wave (unlimited, so that the time accuracy shows), conservative on Sod."""
    errs, order = study.wave_convergence([64, 128, 256], dim=1, transport=transport,
                                         integrator="hancock", limiter="none")
    assert order >= 1.9, errs
    r = run_case(CASES / "sod_sph_ale.toml", write=False,
                 overrides={"time.integrator": "hancock", "scheme.transport": transport})
    target = {"lagrangian": 2.0e-3, "eulerian": 3.0e-3}[transport]  # the recorded RK targets
    assert r.errors["density"] <= target and np.all(r.drift < 1e-12)


# --------------------------------------------------------------------------- slow studies

@pytest.mark.slow
def test_sedov_2d_shock_radius():
    r = study.sedov(dim=2)
    assert abs(r["front_error"]) <= 0.02, r
    assert np.all(r["drift"] < 1e-12)


@pytest.mark.slow
def test_gresho_converges():
    errs, order = study.gresho_figures((32, 64))
    assert order > 1.0, errs


@pytest.mark.slow
def test_kelvin_helmholtz_grows():
    r = study.kelvin_helmholtz(64, t_end=2.0, every=0.5)
    M = dict(r["curve"])
    assert M[2.0] > 3.0 * M[0.5]
    assert np.all(r["drift"] < 1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("name, n1d, eta", [("sod_sph_ale_2d", 200, 1.3), ("sod_sph_ale_3d", 200, 1.0)])
def test_planar_sod_matches_1d(name, n1d, eta):
    r = run_case(CASES / f"{name}.toml", write=False)
    assert np.abs(r.fields["velocity"][:, 1:]).max() < 1e-8  # planar
    transport = r.case["scheme"]["transport"]["type"]
    smoothing = r.case["particles"]["smoothing"]
    ref = study.sod(n1d, transport=transport, smoothing=smoothing, h_over_dx=eta).errors["density"]
    assert r.errors["density"] <= 1.1 * ref, (r.errors["density"], ref)
