"""Finite-volume validation figures (numbers from ``hybrid.studies.fv``).

Every test asserts a measured number against the project's target or an exact reference;
``python -m hybrid.studies.fv`` prints the same figures as a table. The full-period
vortex study and the 3D tube take minutes: they are marked slow
(``python -m pytest -m slow tests/test_fv_validation.py``).
"""
import math

import numpy as np
import pytest

from hybrid.io.case import load_case
from hybrid.exact import RiemannProblem
from hybrid.studies import fv as S

SOD = RiemannProblem(left=(1.0, 0.0, 1.0), right=(0.125, 0.0, 0.1), gamma=1.4, x0=0.5)


# --------------------------------------------------------------------------- helpers

def test_observed_order_recovers_power_law():
    N = np.array([200, 400, 800])
    assert S.observed_order(N, 3.0 * N ** -1.7) == pytest.approx(1.7, abs=1e-12)


@pytest.mark.parametrize("dim, left_fraction", [(1, 0.5), (2, 0.75), (3, 0.875)])
def test_simplex_averages_of_a_step_on_the_unit_simplex(dim, left_fraction):
    """At t = 0 the exact average over the unit simplex of the Sod step at x0 = 0.5 is
    rho_L f + rho_R (1 - f), f = volume fraction with x < 1/2 = 1 - (1/2)^d."""
    V = np.vstack([np.zeros(dim), np.eye(dim)])[None]
    av = S.simplex_averages(SOD, V, 0.0)
    assert av["volume"][0] == pytest.approx(1.0 / math.factorial(dim), rel=1e-14)
    assert av["density"][0] == pytest.approx(left_fraction + 0.125 * (1 - left_fraction), rel=1e-13)
    assert av["pressure"][0] == pytest.approx(left_fraction + 0.1 * (1 - left_fraction), rel=1e-13)


def test_simplex_averages_reduce_to_1d_cell_averages():
    edges = np.linspace(0.0, 1.0, 41)
    V = np.stack([edges[:-1], edges[1:]], axis=1)[:, :, None]
    av = S.simplex_averages(SOD, V, 0.2)
    ref = SOD.cell_averages(edges, 0.2)
    for k in ("density", "velocity", "pressure"):
        np.testing.assert_allclose(av[k], ref[k], rtol=1e-12, atol=1e-14)


def test_advance_reproduces_run_case():
    """The study's own time loop (used for cell-average initial states) is run_case's
    (one snapshot: run_case shortens steps to land on snapshot times, even unwritten)."""
    from hybrid.io.case import load_case
    from hybrid.run import build, run_case

    o = {"mesh.file": str(S.MESHES / "vortex_periodic_tri_0.msh"), "time.t_end": 0.3,
         "output.snapshots": 1}
    r = run_case(S.case_file("isentropic_vortex_fv"), overrides=o, write=False)
    case = load_case(S.case_file("isentropic_vortex_fv"), o)
    _, scheme, state, _ = build(case)
    state, t, steps = S._advance(case, scheme, state, 0.3)
    assert steps == r.steps and t == r.time
    np.testing.assert_array_equal(state["wU"], r.state["wU"])


# --------------------------------------------------------------------------- 1D Sod

@pytest.fixture(scope="module")
def sod():
    return S.sod_convergence()


def test_sod_minmod_l1(sod):
    d = sod["minmod"]
    assert d["density"][d["cells"].index(400)] <= 2.2e-3


@pytest.mark.parametrize("limiter", ["barth_jespersen", "mc"])
def test_sod_sharpest_limiter_l1(sod, limiter):
    d = sod[limiter]
    assert d["density"][d["cells"].index(400)] <= 1.2e-3


def test_sod_barth_jespersen_is_mc_in_1d(sod):
    np.testing.assert_allclose(sod["barth_jespersen"]["density"], sod["mc"]["density"], rtol=1e-10)


def test_sod_first_order_l1(sod):
    d = sod["first_order"]
    assert d["density"][d["cells"].index(400)] <= 7.5e-3


@pytest.mark.parametrize("limiter", S.SOD_LIMITERS)
def test_sod_observed_order(sod, limiter):
    assert sod[limiter]["cells"] == [200, 400, 800]
    assert sod[limiter]["order"]["density"] >= 0.75


def test_lax_and_toro123_converge():
    """Lax: L1(rho) order >= 0.75 over N = 200-800, the shock-tube order target. Toro's 123
    (t = 0.15, two rarefactions and a near-vacuum): L1 of density and pressure decrease at
    every doubling, pressure at order >= 0.75 (the density converges at ~0.5 only: its
    minimum undershoots the exact star density 0.02185 more as N grows, 0.0203 / 0.0159 /
    0.0133 at N = 200 / 400 / 800, the known near-vacuum error). The runs stop on a
    non-positive state, so completing them is the positivity check."""
    d = S.riemann_convergence()
    assert d["lax"]["order"]["density"] >= 0.75, d["lax"]
    t = d["toro123"]
    assert t["star_density"] == pytest.approx(0.021852, rel=1e-4)
    for f in ("density", "pressure"):
        assert np.all(np.diff(t[f]) < 0), t
    assert t["order"]["pressure"] >= 0.75, t


def test_default_scheme_sod_l1_below_the_fortran_peer():
    """The shipped Sod case (MUSCL-Hancock, Barth-Jespersen, adaptive flux) against exact cell
    averages: L1(rho) <= 9.0e-4 at N = 400 and <= 2.8e-4 at N = 1600, below PyClaw's Roe + MC
    (9.26e-4 / 2.83e-4 measured on the same problem and measure)."""
    assert S.sod_1d(400)["density"] <= 9.0e-4
    assert S.sod_1d(1600)["density"] <= 2.8e-4


@pytest.mark.parametrize("case", ["lax_fv", "toro123_fv"])
def test_adaptive_flux_not_worse_than_hllc_on_lax_and_toro123(case):
    """Lax and Toro's 123 with the shipped (adaptive-flux) cases: every L1 at most the HLLC
    run's, and both runs reach t_end (the 123 near-vacuum runs through: the guard would stop
    a run whose density or pressure left (0, inf), so reaching t_end is the positivity check)."""
    a = S.sod_1d(400, case=case)
    h = S.sod_1d(400, case=case, **{"scheme.flux": "hllc"})
    for f in ("density", "velocity", "pressure"):
        assert a[f] <= h[f], (f, a, h)
    t_end = load_case(S.case_file(case))["time"]["t_end"]
    assert a["time"] == pytest.approx(t_end, rel=1e-12) and h["time"] == pytest.approx(t_end, rel=1e-12)


def test_characteristic_limiting_runs_the_riemann_problems():
    """scheme.variables = 'characteristic' (HLLC): Sod within 2% of the primitive limiting,
    Lax better, and Toro's 123 runs with positive density and pressure."""
    c = {"scheme.variables": "characteristic", "scheme.flux": "hllc"}
    p = {"scheme.flux": "hllc"}
    assert S.sod_1d(400, **c)["density"] <= 1.02 * S.sod_1d(400, **p)["density"]
    assert S.sod_1d(400, case="lax_fv", **c)["density"] < S.sod_1d(400, case="lax_fv", **p)["density"]
    t = S.sod_1d(400, case="toro123_fv", **c)
    # (positive density and pressure: the guard stops a run otherwise, so t_end is reached)
    assert t["time"] == pytest.approx(load_case(S.case_file("toro123_fv"))["time"]["t_end"], rel=1e-12)


# --------------------------------------------------------------------------- planar tubes

def _check_tube(d):
    # the exact simplex averages integrate the cell volumes exactly
    assert d["quadrature_volume_error"] < 1e-12
    # within 1.5x of 1D at the same number of unknowns per unit volume
    assert d["ratio"] <= 1.5, d
    # transverse velocity (the exact flow has none): its volume mean stays below the error of
    # the axial velocity alone (the maximum, at the shock, is reported)
    assert d["mean_v_perp"] < d["velocity_axial"], d


def test_planar_sod_2d_triangles():
    _check_tube(S.planar_sod(2, compare_edges=False))


@pytest.mark.slow
def test_planar_sod_3d_tetrahedra():
    _check_tube(S.planar_sod(3, compare_edges=False))


# --------------------------------------------------------------------------- conservation

def test_periodic_unstructured_conservation_1000_steps():
    d = S.periodic_drift(level=0, steps=1000)
    assert d["steps"] == 1000
    assert max(d["drift"].values()) <= 1e-12, d["drift"]


# --------------------------------------------------------------------------- vortex

def test_vortex_order_short():
    """The vortex case (Venkatakrishnan K = 5, CFL 0.6, initial state at centroids) with
    MUSCL-Hancock (one flux evaluation per step: a third of SSP-RK3's cost) to t = 2 on
    levels 0-2, L1(rho) against exact triangle averages. (SSP-RK3 to t = 2 gives the
    same order, 1.98, in three times the time; the shipped SSP-RK3 case for a full
    period is the slow test below.)"""
    d = S.vortex_convergence(levels=(0, 1, 2), t_end=2.0, integrator="hancock")
    assert all(np.diff(d["density"]) < 0)
    assert d["order"]["density"] >= 1.8, d["density"]


@pytest.mark.slow
def test_vortex_order_full_period():
    """The shipped vortex case for one period (t = 10) on levels 1-3."""
    d = S.vortex_convergence(levels=(1, 2, 3), t_end=10.0)
    assert d["order"]["density"] >= 1.8, d["density"]
