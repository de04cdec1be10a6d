"""The hybrid solver (finite volumes + SPH-ALE particles) against its targets: exact
conservation across the interface, a uniform flow kept uniform, Sod through the interface
against the pure FV and SPH-ALE baselines, an acoustic pulse crossing it, bad input."""
from __future__ import annotations

import copy
import functools
import subprocess
import sys

import numpy as np
import pytest

from hybrid.errors import CaseError
from hybrid.io.case import load_case
from hybrid.run import build
from hybrid.studies import hybrid as H


@functools.lru_cache(maxsize=None)
def _sod(position, cells, h_over_dx):
    return H.sod(position, cells, h_over_dx=h_over_dx)


@pytest.mark.parametrize("position", [0.3, 0.5, 0.7])
@pytest.mark.parametrize("cells", ["left", "right"])
def test_sod_through_the_interface(position, cells):
    """The shipped sod_hybrid (h = dx): L1(rho) <= 1.1 x the larger baseline (pure FV, pure
    SPH-ALE, same spacing, one measure), <= 1.5 x within 10 spacings of the interface, no
    overshoot there beyond the baselines' own plus 1% of the local jump; conservative."""
    r = _sod(position, cells, 1.0)
    assert r["ratio"] <= 1.1, r
    assert r["near_ratio"] <= 1.5, r
    assert r["overshoot"] <= max(r["overshoot_baselines"].values()) + 0.01, r
    assert r["drift"] <= 1e-12, r


@pytest.mark.parametrize("position", [0.3, 0.5, 0.7])
@pytest.mark.parametrize("cells", ["left", "right"])
def test_sod_through_the_interface_with_wider_kernels(position, cells):
    """h = 1.3 dx (pairs reach across two spacings, so buffers deeper than the first cell
    exchange with the fluid): L1(rho) <= 1.1 x the larger baseline; conservative."""
    r = _sod(position, cells, 1.3)
    assert r["ratio"] <= 1.1, r
    assert r["overshoot"] <= max(r["overshoot_baselines"].values()) + 0.01, r
    assert r["drift"] <= 1e-12, r


@pytest.mark.parametrize("dim", [1, 2])
@pytest.mark.parametrize("integrator", [None, "hancock"])
def test_periodic_hybrid_conserves_to_round_off(dim, integrator):
    """1000 steps of the case's SSP-RK2, or of MUSCL-Hancock (the buffers take their host
    cells' half-step prediction): mass, momentum, energy to round-off."""
    r = H.conservation(dim, steps=1000, integrator=integrator)
    assert r["steps"] == 1000
    assert r["max_drift"] <= 1e-12, r


@pytest.mark.parametrize("dim, perturbation, limiter, integrator", [
    (1, 0.0, None, None), (2, 0.0, None, None), (2, 0.2, "barth_jespersen", None),
    (2, 0.2, "mc", None), (1, 0.0, None, "hancock"), (2, 0.2, "mc", "hancock")])
def test_free_stream_stays_uniform_across_the_interface(dim, perturbation, limiter, integrator):
    """A uniform flow through the interfaces stays uniform: deviation <= 1e-10 after 1000
    steps (1D; 2D triangles and a particle lattice; 2D with a 20% perturbed particle cloud,
    Barth-Jespersen and MC limiters). With MC the buffers' ends of the coupling pairs had
    been limited a second time along the pair: the round-off grew 2% a step (1e-5 after
    1000 steps)."""
    steps = 1000
    r = H.free_stream(dim, perturbation, steps=steps, limiter=limiter, integrator=integrator)
    assert r["steps"] == steps
    assert r["max_deviation"] <= 1e-10, r


def test_acoustic_pulse_crosses_the_interface():
    """Reflected amplitude <= 0.5% of the incident one at 32 points per half-width, observed
    order >= 1.5 over 16/32/64; the transmitted pulse within 1% of the pure particle run."""
    r = H.acoustic_reflection_order()
    assert r["reflected"][1] <= 5e-3, r
    assert r["order"] >= 1.5, r
    assert max(r["transmitted_error"][1:]) <= 1e-2, r


@functools.lru_cache(maxsize=None)
def _vortex_study():
    return H.vortex(levels=(20, 40))


def test_vortex_across_the_interface():
    """vortex_hybrid_2d at 40 and 80 points across: observed order >= 1.6, and the interface
    adds nothing to the error of the pure particle run (ratio <= 1.1 at each level). (Within
    1.5x of pure FV on the case's triangles is not met: they hold twice the particles'
    unknowns at the same spacing, and the pure particle run has 1.6-1.8x their error.)"""
    r = _vortex_study()
    assert r["order_hybrid"] >= 1.6, r
    assert max(r["ratio_sph_ale"]) <= 1.1, r


def test_vortex_across_the_interface_with_as_many_cells_as_particles():
    """The same with quads (one cell per particle spacing, as many unknowns as the
    particles): the hybrid within 1.5x of pure FV at 40 and 80 points across, order >= 1.6."""
    r = H.vortex(levels=(20, 40), element="quad")
    assert max(r["ratio"]) <= 1.5, r
    assert r["order_hybrid"] >= 1.6, r


# --- the same problems through FV, SPH-ALE and the hybrid, side by side ---------------------

SCHEMES = ("fv", "sph_ale", "hybrid")
C0 = float(np.sqrt(1.4))


def _three(raw):
    """The hybrid raw case and its pure FV and SPH-ALE twins (``H.pure_cases``)."""
    fv, sph = H.pure_cases(raw)
    return {"fv": fv, "sph_ale": sph, "hybrid": raw}


def _l1(raw, N):
    from hybrid.run import run_case

    raw = copy.deepcopy(raw)
    for sec, key in (("mesh", "cells"), ("particles", "count")):
        if sec in raw:
            raw[sec][key] = [N]
    r = run_case(raw, write=False)
    riemann = hasattr(build(r.case)[3], "riemann")
    return H._one_measure_l1(r) if riemann else r.errors["density"]


def _wave_raw():
    """acoustic_pulse_hybrid made periodic, carrying one period of a linear acoustic wave
    (amplitude 1e-6, exact linear solution), unlimited MUSCL, SSP-RK3."""
    raw = H._raw("acoustic_pulse_hybrid")
    raw["boundary"] = {"xmin": "periodic", "xmax": "periodic"}
    raw["initial"] = {"type": "sound_wave", "amplitude": 1e-6, "wavenumber": [1.0]}
    raw["time"]["t_end"] = 1.0 / C0
    raw["output"] = {"snapshots": 0, "history": False}
    return raw


@pytest.mark.parametrize("scheme", SCHEMES)
def test_acoustic_wave_side_by_side(scheme):
    """One period of a small acoustic wave on the periodic unit interval (the hybrid: cells on
    [0, 0.5], particles on [0.5, 1], the wave crossing both interfaces): each scheme, second
    order on a smooth solution, converges at order >= 1.8 over N = 64, 128, 256 (the
    hybrid's error stalled at 7.2e-9 before its particles filled their box)."""
    from hybrid.studies.sph_ale import observed_order

    raw = _three(_wave_raw())[scheme]
    Ns = (64, 128, 256)
    errs = [_l1(raw, N) for N in Ns]
    assert observed_order(Ns, errs) >= 1.8, errs


@pytest.mark.parametrize("scheme", SCHEMES)
def test_sod_side_by_side(scheme):
    """Sod through each scheme (the hybrid: the interface on the initial discontinuity), L1(rho)
    on exact cell averages at N = 100, 200, 400: the contact discontinuity limits a
    second-order scheme's L1 order to about 2/3 (Harten's m/(m+1) for m = 2), the shock and
    rarefaction allow 1; each scheme converges at order >= 0.6."""
    from hybrid.studies.sph_ale import observed_order

    raw = _three(H._raw("sod_hybrid"))[scheme]
    raw["output"] = {"snapshots": 0, "history": False}
    Ns = (100, 200, 400)
    errs = [_l1(raw, N) for N in Ns]
    assert observed_order(Ns, errs) >= 0.6, errs


@pytest.mark.parametrize("scheme", SCHEMES)
def test_vortex_side_by_side(scheme):
    """The isentropic vortex (t = 2, exact solution) in triangles, in particles and across the
    interface, 40 and 80 points across the box: each converges at order >= 1.6."""
    assert _vortex_study()[f"order_{scheme}"] >= 1.6, _vortex_study()


def test_sedov_blast_leaves_the_particle_core_at_the_sedov_taylor_radius():
    """sedov_hybrid_2d at twice its spacing (dx = 0.05): the blast leaves the particle core
    through both interfaces; at t = 1 its front is within 2% of the Sedov-Taylor radius of
    the run's energy (Kamm & Timmes's alpha), the total energy is conserved to round-off, and
    the mean radius of the front is the same in the particle sectors and in the cell sectors
    (within one particle spacing)."""
    from hybrid.run import run_case

    r = run_case(H.sedov_raw(0.5), write=False)
    m = H.sedov_measures(r.scheme, r.state, r.time, r.case)
    assert abs(m["front_error"]) <= 0.02, m
    assert float(r.drift.max()) <= 1e-12
    sectors = np.asarray(m["sectors"])
    mid = -np.pi + (np.arange(sectors.size) + 0.5) * 2.0 * np.pi / sectors.size
    core = np.abs(np.cos(mid)) * m["R_exact"] < 0.5 - 0.05   # sectors crossing the core only
    shell = np.abs(np.cos(mid)) * m["R_exact"] > 0.5 + 0.05
    assert core.any() and shell.any()
    assert abs(sectors[core].mean() - sectors[shell].mean()) <= 0.05, m


def _vortex(**over):
    raw = H._raw("vortex_hybrid_2d")
    for key, value in over.items():
        sec, name = key.split("__")
        raw.setdefault(sec, {})[name] = value
    return raw


@pytest.mark.parametrize("over, message", [
    ({"particles__bounds": [[4.0, 10.0], [0.0, 10.0]], "particles__count": [24, 40]},
     "faces 'xmax' of the mesh are not on the particle box side xmin .* inside the particle box \\(the regions overlap\\)"),
    ({"particles__bounds": [[5.5, 10.0], [0.0, 10.0]], "particles__count": [18, 40]},
     "is 0.5 short of it \\(a gap between the regions\\)"),
    ({"coupling__interface": "nosuch"}, "coupling.interface = 'nosuch': the mesh has no boundary"),
    ({"particles__bounds": [[5.0, 10.0]], "particles__count": [20]},
     "particles: 'bounds' and 'count' need 2 entries for physics.dim = 2"),
    ({"scheme__particles": {"transport": "lagrangian"}}, "hybrid runs use 'eulerian' particles"),
    ({"scheme__cells": {"nosuch": 1}}, "scheme.cells: unknown key 'nosuch'"),
])
def test_bad_regions_are_one_line(over, message):
    with pytest.raises(CaseError, match=message):
        build(load_case(_vortex(**over)))


def test_bad_1d_interface_and_stray_coupling_are_one_line():
    raw = H._raw("sod_hybrid")
    off = copy.deepcopy(raw)
    off["coupling"]["position"] = 0.5013
    with pytest.raises(CaseError, match=r"coupling.position = 0.5013 is not on the grid of the cells"):
        build(load_case(off))
    fv = copy.deepcopy(raw)
    fv.pop("particles")
    fv["scheme"] = {"name": "fv"}
    with pytest.raises(CaseError, match=r"section \[coupling\] is for scheme.name = 'hybrid', not 'fv'"):
        build(load_case(fv))


def test_cli_gapped_regions_exit_2():
    p = subprocess.run([sys.executable, "-m", "hybrid.cli", "run", "vortex_hybrid_2d", "--set",
                        "particles.bounds=[[5.5, 10.0], [0.0, 10.0]]", "--set",
                        "particles.count=[18, 40]", "--no-progress"], capture_output=True, text=True)
    assert p.returncode == 2, p.stderr
    assert p.stderr.count("\n") == 1 and "a gap between the regions" in p.stderr, p.stderr


def test_planar_sod_3d_hybrid_matches_the_1d_hybrid():
    """sod_hybrid_3d at half its resolution (hexahedra + particle lattice, 50 x 5 x 5 each):
    L1(rho) within 1.5x of the 1D hybrid at the same spacing (100 points); conservative."""
    r = H.planar_3d(50, 5)
    assert r["ratio"] <= 1.5, r
    assert r["drift"] <= 1e-12, r
