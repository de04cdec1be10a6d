"""Boundaries for particles and cells: the [boundary] table, the outside states, walls
(ghost and weak), open sides with particles created and removed, and the figures of
``hybrid.studies.boundaries`` against exact solutions and conservation laws."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from hybrid.boundary.spec import periodic_axes, resolve_boundary
from hybrid.boundary.states import (CHARACTERISTIC, INFLOW, NONREFLECTING, TRANSMISSIVE, WALL,
                                    ghost_states)
from hybrid.boundary.walls import mirror_gradients, mirror_matrices, wall_pressure
from hybrid.errors import CaseError
from hybrid.exact.riemann import RiemannProblem
from hybrid.exact.shock_wall import piston_state
from hybrid.io.case import load_case
from hybrid.particles.population import FLUID
from hybrid.run import build, run_case
from hybrid.studies import boundaries as B

G = 1.4


# ------------------------------------------------------------------ the [boundary] table

def test_boundary_table_errors():
    with pytest.raises(CaseError, match="boundary.xmin: 'slip' is not a boundary condition"):
        resolve_boundary({"xmin": "slip"})
    with pytest.raises(CaseError, match="boundary.xmin: a table condition needs type"):
        resolve_boundary({"xmin": {"type": "outlet"}})
    with pytest.raises(CaseError, match="boundary.xmax: missing key 'p'"):
        resolve_boundary({"xmax": {"type": "inflow", "rho": 1.0, "velocity": [1.0]}})
    with pytest.raises(CaseError, match="boundary.default: 'periodic' pairs two sides"):
        resolve_boundary({"default": "periodic"})
    b = resolve_boundary({"xmin": "periodic"})
    with pytest.raises(CaseError, match="boundary.xmin = 'periodic' needs boundary.xmax"):
        periodic_axes(b, [], 2, "particles.periodic")
    b = resolve_boundary({"ymin": "periodic", "ymax": "periodic"})
    assert periodic_axes(b, ["x"], 2, "mesh.periodic") == [0, 1]
    with pytest.raises(CaseError, match="contradicts the periodic axis 'x'"):
        periodic_axes(resolve_boundary({"xmin": "wall"}), ["x"], 2, "mesh.periodic")


def test_outside_states():
    W = np.array([[0.8, 0.3, 0.1, 0.7]])
    n = np.array([[1.0, 0.0]])
    far = np.array([[1.0, 0.2, 0.0, 1.0, 1.0]])

    def g(code, data):
        out = np.empty_like(W)
        ghost_states(W, n, np.array([code]), data, G, out)
        return out[0]

    assert np.array_equal(g(TRANSMISSIVE, far), W[0])
    assert np.array_equal(g(INFLOW, far), far[0, :4])
    moving = np.array([[0.0, 0.5, 0.0, 0.0, 1.0]])  # wall at u_w = 0.5: u' = 2 u_w - u
    assert np.allclose(g(WALL, moving), [0.8, 0.7, 0.1, 0.7], rtol=0, atol=1e-15)
    # characteristic: the far state itself is a fixed point; supersonic ends take one side
    assert np.allclose(g(CHARACTERISTIC, np.concatenate([W, [[1.0]]], axis=1)), W[0], atol=1e-14)
    fast_out = np.array([[1.0, 3.0, 0.0, 1.0]])
    out = np.empty_like(fast_out)
    ghost_states(fast_out, n, np.array([CHARACTERISTIC]), far, G, out)
    assert np.array_equal(out[0], fast_out[0])
    fast_in = np.array([[1.0, -3.0, 0.0, 1.0]])
    ghost_states(fast_in, n, np.array([CHARACTERISTIC]), far, G, out)
    assert np.array_equal(out[0], far[0, :4])
    # subsonic: the outgoing invariant u_n + 2c/(g-1) is the inside one, the incoming the far one
    Wg = g(CHARACTERISTIC, far)
    c = lambda s: np.sqrt(G * s[-1] / s[0])  # noqa: E731
    assert np.isclose(Wg[1] + 2 * c(Wg) / (G - 1), W[0, 1] + 2 * c(W[0]) / (G - 1), rtol=1e-13)
    assert np.isclose(Wg[1] - 2 * c(Wg) / (G - 1), far[0, 1] - 2 * c(far[0]) / (G - 1), rtol=1e-13)
    # outflow (u_b > 0): entropy and tangential velocity of the inside
    assert np.isclose(Wg[-1] / Wg[0] ** G, W[0, -1] / W[0, 0] ** G, rtol=1e-13)
    assert Wg[2] == W[0, 2]


def test_nonreflecting_ghost_changes_the_incoming_wave_only():
    """W_g - W is the incoming acoustic wave of amplitude delta: w- = p - rho c u_n moves by
    delta, w+ = p + rho c u_n and the tangential velocity stay, rho moves by dp / c^2."""
    W = np.array([[0.8, 0.3, 0.1, 0.7]])
    n = np.array([[0.6, 0.8]])
    c = np.sqrt(G * W[0, -1] / W[0, 0])

    def g(state, delta):
        out = np.empty_like(state)
        far = np.array([[1.0, 0.2, 0.0, 1.0, 0.0, delta]])
        ghost_states(state, n, np.array([NONREFLECTING]), far, G, out)
        return out[0]

    assert np.array_equal(g(W, 0.0), W[0])
    Wg = g(W, 0.05)
    un, ung = W[0, 1:3] @ n[0], Wg[1:3] @ n[0]
    rc = W[0, 0] * c
    assert np.isclose(Wg[-1] - rc * ung, W[0, -1] - rc * un + 0.05, rtol=0, atol=1e-15)
    assert np.isclose(Wg[-1] + rc * ung, W[0, -1] + rc * un, rtol=0, atol=1e-15)
    t = np.array([-0.8, 0.6])
    assert np.isclose(Wg[1:3] @ t, W[0, 1:3] @ t, rtol=0, atol=1e-15)
    assert np.isclose(Wg[0] - W[0, 0], (Wg[-1] - W[0, -1]) / c ** 2, rtol=1e-14)
    assert g(W, -10.0)[-1] == 0.5 * W[0, -1]  # the increment is bounded: p_g >= p / 2
    fast_out = np.array([[1.0, 3.0, 3.0, 1.0]])
    assert np.array_equal(g(fast_out, 0.05), fast_out[0])
    assert np.array_equal(g(-fast_out * [[-1, 1, 1, -1]], 0.05), [1.0, 0.2, 0.0, 1.0])


def test_nonreflecting_table_errors():
    state = {"type": "nonreflecting", "rho": 1.0, "velocity": [0.5], "p": 1.0}
    with pytest.raises(CaseError, match="boundary.xmax: missing key 'length'"):
        resolve_boundary({"xmax": state})
    with pytest.raises(CaseError, match="boundary.xmax: 'sigma' must be >= 0"):
        resolve_boundary({"xmax": {**state, "length": 1.0, "sigma": -0.1}})
    assert resolve_boundary({"xmax": {**state, "length": 2.0}})["xmax"]["sigma"] == 0.05


@pytest.mark.parametrize("un", [2.0, 0.5, 1e-3, 0.0, -0.3, -1.5])
def test_wall_pressure_is_the_symmetric_riemann_problem(un):
    """p* of (rho, u, p) against its mirror = the exact Riemann solver's star pressure."""
    rp = RiemannProblem(left=(1.0, un, 1.0), right=(1.0, -un, 1.0), gamma=G, x0=0.0)
    assert np.isclose(wall_pressure(1.0, un, 1.0, G), rp.solution(np.array([0.0]), 1.0)["pressure"][0],
                      rtol=1e-12)
    assert wall_pressure(1.0, -10.0, 1.0, G) == 0.0  # vacuum


def test_piston_state_is_the_wall_pressure():
    S, rho1, p1 = piston_state(1.0, 1.0, 0.5, G)
    assert np.isclose(p1, wall_pressure(1.0, 0.5, 1.0, G), rtol=1e-13)
    assert np.isclose(rho1 * (S - 0.5), S)  # mass through the shock


def test_mirror_of_gradients_and_matrices():
    rng = np.random.default_rng(0)
    grad = rng.normal(size=(1, 4, 2))
    refl = np.array([[True, False]])
    g = mirror_gradients(grad, refl)
    # rho, p: d/dx flips; u (normal): d/dy flips; v (tangential): d/dx flips
    assert np.array_equal(g[0, 0], [-grad[0, 0, 0], grad[0, 0, 1]])
    assert np.array_equal(g[0, 1], [grad[0, 1, 0], -grad[0, 1, 1]])
    assert np.array_equal(g[0, 2], [-grad[0, 2, 0], grad[0, 2, 1]])
    Bm = rng.normal(size=(1, 2, 2))
    assert np.array_equal(mirror_matrices(Bm, refl)[0], np.diag([-1.0, 1.0]) @ Bm[0] @ np.diag([-1.0, 1.0]))


# -------------------------------------------------------------------------- walls, figures

def test_piston_shock_and_state_within_1_percent():
    r = B.piston()
    assert r["shock_speed_error"] <= 0.01, r
    assert max(r["rho1_error"], r["u1_error"], r["p1_error"]) <= 0.01, r
    assert r["drift"] <= 1e-12


def test_noh_post_shock_density_within_3_percent():
    r = B.noh()
    assert r["rho1_error"] <= 0.03, r
    assert r["rho1_max_error"] <= 0.03, r
    assert r["created"] > 0 and r["drift"] <= 1e-12


@pytest.mark.parametrize("walls", ["ghost", "weak"])
def test_closed_box_2000_steps(walls):
    """Off-centre blast in a closed box: mass and energy constant to round-off, the momentum
    change equals the impulse summed from the wall fluxes, no particle leaves the box."""
    r = B.closed_box(walls, steps=2000, count=24)
    assert r["steps"] == 2000
    assert r["mass_change"] <= 1e-12 and r["energy_change"] <= 1e-12, r
    assert r["momentum_minus_impulse"] <= 1e-12, r
    assert max(abs(v) for v in r["impulse"]) > 1e-4  # the walls did push
    assert r["min_wall_distance"] > 0.0


def test_closed_box_3d_500_steps():
    r = B.closed_box("ghost", steps=500, dim=3, count=10)
    assert r["steps"] == 500
    assert r["mass_change"] <= 1e-12 and r["energy_change"] <= 1e-12, r
    assert r["momentum_minus_impulse"] <= 1e-12, r
    assert r["min_wall_distance"] > 0.0


def test_rest_in_curved_container_weak_walls():
    r = B.rest_curved(steps=1000)
    assert r["steps"] == 1000
    assert r["max_v_over_c"] <= 1e-10, r



@pytest.mark.parametrize("ymax", ["transmissive", "wall"])
def test_supersonic_stream_along_weak_walls_stays_uniform(ymax):
    """A Mach 3 stream along weak walls, entering through an inflow side and leaving through
    a transmissive one (the set-up of the Mach 3 cylinder without the body): uniform to
    round-off. The closure corrects the wall vectors along their normals only; corrected as
    whole vectors they tilted, and the corners with the open sides lost 1.2% of the density."""
    from hybrid.particles.population import FLUID

    stream = {"rho": 1.4, "velocity": [3.0, 0.0], "p": 1.0}
    case = {"name": "stream", "title": "stream along walls", "description": "uniform",
            "reference": "exact: uniform", "physics": {"dim": 2, "gamma": 1.4},
            "particles": {"bounds": [[-1.0, 0.0], [0.0, 0.4]], "count": [40, 16],
                          "h_over_dx": 1.0},
            "initial": {"type": "uniform", **stream},
            "boundary": {"xmin": {"type": "inflow", **stream}, "xmax": "transmissive",
                         "ymin": "wall", "ymax": ymax},
            "scheme": {"name": "sph-ale", "flux": "hllc", "order": 2, "limiter": "barth_jespersen",
                       "transport": "eulerian", "walls": "weak", "correction": "free_stream",
                       "volumes": "integrated"},
            "time": {"t_end": 1.0, "cfl": 0.4, "integrator": "hancock"},
            "output": {"snapshots": 0, "history": False}}
    r = run_case(case, write=False)
    W = r.scheme.primitive(r.state)[r.state["kind"] == FLUID]
    assert r.steps > 100
    assert np.abs(W - [1.4, 3.0, 0.0, 1.0]).max() <= 1e-12 * 3.0

# ----------------------------------------------------------------- open sides, buffers

@pytest.mark.parametrize("dim", [1, 2])
def test_open_channel_uniform_flow_five_flow_throughs(dim):
    r = B.channel(dim)
    assert r["max_deviation"] <= 1e-6, r
    assert 0.99 <= r["count_min"] and r["count_max"] <= 1.01, r["counts"]
    assert r["created"] > 0 and r["removed"] > 0
    assert r["mass_balance"] <= 1e-12, r


@pytest.mark.parametrize("problem", ["drift", "expansion"])
def test_lagrangian_moving_ends_within_1_2_of_eulerian(problem):
    lag = B.moving_ends(problem)
    eul = B.moving_ends(problem, transport="eulerian")
    assert lag["l1_density"] <= 1.2 * eul["l1_density"], (lag, eul)
    assert lag["drift"] <= 1e-12


# --------------------------------------------------- the vortex through a subsonic outlet

def test_vortex_leaves_the_nonreflecting_outlet_reflecting_at_most_1_percent():
    """Poinsot & Lele's test on the shipped channel (M = 0.5, Yee-Shu vortex beta = 5):
    after the vortex has left, max |p - p_inf| in the domain <= 1% of its amplitude (100^2
    quads, the default relaxation sigma = 0.05); the boundary fluxes close the mass and
    energy balance to round-off. The same
    window of a domain twice as long (no outlet reached) is the floor of the measure."""
    r = B.vortex_outlet(100, "quad")
    assert r["reflected"] <= 0.01, r
    assert r["mass_balance"] <= 1e-12 and r["energy_balance"] <= 1e-12, r
    floor = B.vortex_outlet(50, "quad", length=20.0)
    assert floor["reflected"] <= 0.002, floor


def test_vortex_leaves_the_nonreflecting_outlet_of_triangles_reflecting_at_most_1_percent():
    """The same on 100^2 squares cut into right triangles, where only every other cell of
    the outlet's column has a face on it (0.76% measured; 1.12% while the increment took
    the depth |cell| / |face| instead of the centroid-to-ghost distance)."""
    r = B.vortex_outlet(100, "tri")
    assert r["reflected"] <= 0.01, r
    assert r["mass_balance"] <= 1e-12 and r["energy_balance"] <= 1e-12, r


@pytest.mark.parametrize("element", ["tri", "quad"])
def test_uniform_flow_stays_uniform_through_the_nonreflecting_outlet(element):
    """Uniform M = 0.5 flow: the increments vanish (no gradient, p = p_inf) and the outlet's
    ghost is the inside state, so the state stays uniform to round-off (3 flow-throughs)."""
    far = {"rho": 1.0, "velocity": [0.5916079783099616, 0.0], "p": 1.0}
    over = {"initial": {"type": "uniform", **far}, "mesh.cells": [20, 10],
            "mesh.bounds": [[0.0, 2.0], [0.0, 1.0]], "mesh.element": element,
            "boundary.xmax": {"type": "nonreflecting", **far, "length": 2.0},
            "time.t_end": 3 * 2.0 / far["velocity"][0], "output.snapshots": 0}
    r = run_case(B.CASES / "channel_subsonic_fv.toml", overrides=over, write=False)
    W = r.scheme.primitive(r.state)
    ref = np.array([1.0, far["velocity"][0], 0.0, 1.0])
    assert np.abs(W - ref).max() <= 1e-12, np.abs(W - ref).max()
    assert r.drift.max() <= 1e-12


def test_fluid_gradients_are_exact_on_linear_fields_and_skip_buffers():
    """The one-sided least-squares gradient of the particles next to a nonreflecting side:
    exact on a linear field over the fluid neighbours, whatever the buffers hold."""
    from hybrid.boundary.openings import fluid_gradients

    rng = np.random.default_rng(3)
    x = rng.uniform(0.0, 1.0, (60, 2))
    slope = np.array([[1.5, -2.0], [0.3, 0.7], [-1.0, 0.25], [2.0, 1.0]])
    W = 1.0 + x @ slope.T
    fluid = x[:, 0] < 0.6
    W[~fluid] = 1e3 * rng.standard_normal((int((~fluid).sum()), 4))  # buffers: garbage
    offsets = np.arange(0, 60 * 59 + 1, 59, dtype=np.int64)
    index = np.array([j for i in range(60) for j in range(60) if j != i], dtype=np.int64)
    rows = np.flatnonzero(fluid)[:10]
    G = np.zeros((rows.size, 4, 2))
    fluid_gradients(x, W, offsets, index, np.zeros(2), rows, fluid, G)
    assert np.abs(G - slope[None]).max() <= 1e-12


def _particle_channel(over):
    far = {"rho": 1.0, "velocity": [0.5916079783099616, 0.0], "p": 1.0}
    base = {"initial": {"type": "uniform", **far}, "particles.count": [20, 10],
            "particles.bounds": [[0.0, 2.0], [0.0, 1.0]],
            "boundary.xmax": {"type": "nonreflecting", **far, "length": 2.0},
            "time.t_end": 3 * 2.0 / far["velocity"][0], "output.snapshots": 0}
    return run_case(B.CASES / "channel_subsonic_sph_ale.toml", overrides={**base, **over},
                    write=False), np.array([1.0, far["velocity"][0], 0.0, 1.0])


def test_uniform_flow_stays_uniform_through_the_particles_nonreflecting_outlet():
    """Uniform M = 0.5 flow through particles: the buffers of the nonreflecting side take the
    inside state (no gradient, p = p_inf), so the fluid stays uniform to round-off over 3
    flow-throughs, and mass and energy balance with the boundary fluxes."""
    r, ref = _particle_channel({})
    W = r.scheme.primitive(r.state)[r.state["kind"] == FLUID]
    assert np.abs(W - ref).max() <= 1e-12, np.abs(W - ref).max()
    assert r.drift.max() <= 1e-12


def test_particles_vortex_reflects_less_at_the_nonreflecting_outlet_than_at_the_far_field():
    """The particle channel at 50^2 (Yee-Shu vortex through x = 10): the nonreflecting
    side's buffers reflect at most half of what the characteristic far field does on the
    same run (3.8% against 12.4% measured; the 1% of the finite volumes is not reached), and
    both close the mass and energy balance to round-off."""
    nr = B.vortex_outlet(50, kind="sph_ale")
    far = B.vortex_outlet(50, kind="sph_ale", outlet="characteristic")
    assert nr["reflected"] <= 0.5 * far["reflected"], (nr, far)
    for r in (nr, far):
        assert r["mass_balance"] <= 1e-12 and r["energy_balance"] <= 1e-12, r


# ------------------------------------------------------------------------- bad geometry

def _case(**over):
    case = {"name": "bad", "title": "t", "description": "d", "reference": "r",
            "physics": {"dim": 2},
            "particles": {"bounds": [[0.0, 1.0], [0.0, 1.0]], "count": [10, 10]},
            "initial": {"type": "uniform", "rho": 1.0, "velocity": [0.0], "p": 1.0},
            "scheme": {"name": "sph-ale", "walls": "weak", "correction": "free_stream",
                       "volumes": "integrated"},
            "boundary": {"default": "wall"},
            "time": {"t_end": 0.1}}
    for k, v in over.items():
        case[k] = v
    return case


@pytest.mark.parametrize("over, message", [
    ({"boundary": {"default": "wall", "body": {"type": "wall", "shape": "circle",
                                               "center": [3.0, 3.0], "radius": 0.5}}},
     "boundary.body: the wall lies outside the domain"),
    ({"boundary": {"xmin": {"type": "inflow", "rho": -1.0, "velocity": [1.0], "p": 1.0}}},
     "boundary.xmin: 'rho' must be > 0"),
    ({"particles": {"bounds": [[0.0, 1.0], [0.0, 1.0]], "count": [10, 10], "perturbation": 0.9}},
     "particles: a fluid particle lies inside a wall"),
    ({"boundary": {"xmin": "periodic", "xmax": "wall"}},
     "boundary.xmin = 'periodic' needs boundary.xmax = 'periodic' too"),
    ({"boundary": {"default": "wall", "body": {"type": "wall", "shape": "circle",
                                               "center": [0.5, 0.5], "radius": 0.2}},
      "scheme": {"name": "sph-ale", "walls": "ghost"}},
     "ghost walls mirror across planes"),
    ({"scheme": {"name": "sph-ale", "walls": "weak"}}, "needs scheme.correction = 'free_stream'"),
    ({"scheme": {"name": "sph-weak"}}, "scheme 'sph-weak' supports only 'transmissive'"),
])
def test_bad_geometry_is_one_line(over, message):
    with pytest.raises(CaseError, match=message):
        build(load_case(_case(**over)))


def test_periodic_sides_of_unequal_meshes_is_an_error():
    from hybrid.mesh import builders

    pts = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0, 0.5]], dtype=float)
    tris = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4]])
    mesh = builders.from_cells(pts, tris, "triangle")
    with pytest.raises(CaseError, match="periodic along x: 2 low-side and 1 high-side"):
        builders.make_periodic(mesh, 0)


def test_cli_bad_boundary_exit_2(tmp_path):
    case = tmp_path / "c.toml"
    case.write_text(
        'title = "t"\ndescription = "d"\nreference = "r"\n[physics]\ndim = 1\n'
        '[particles]\nbounds = [[0.0, 1.0]]\ncount = [20]\n'
        '[initial]\ntype = "uniform"\n[scheme]\nname = "sph"\n[time]\nt_end = 0.1\n')
    p = subprocess.run([sys.executable, "-m", "hybrid.cli", "run", str(case), "--set",
                        "boundary.default=wall", "--set", "scheme.name=sph-monaghan",
                        "--no-progress"], capture_output=True, text=True)
    assert p.returncode == 2, p.stderr
    assert p.stderr.count("\n") == 1 and "boundary.xmin = 'wall'" in p.stderr
