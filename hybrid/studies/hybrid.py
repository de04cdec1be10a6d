"""Validation figures of the hybrid solver (finite volumes + SPH-ALE particles): each
function runs one study and returns its numbers; ``main`` prints them.

    python -m hybrid.studies.hybrid            # every figure
    python -m hybrid.studies.hybrid --quick    # the set the default tests assert

Baselines are the pure FV and pure SPH-ALE runs of the same problem with the hybrid's
integrator, CFL, limiters and volumes, at the same spacing, scored on one measure (1D
Riemann problems: exact cell averages over each cell and over each particle's cell,
``particle_base.cell_average_l1``).
"""
from __future__ import annotations

import argparse
import copy
import functools
import json

import numpy as np

from hybrid.io.case import load_case, read_case_file
from hybrid.particles.population import FLUID
from hybrid.run import build, run_case
from hybrid.schemes.hybrid import CELLS, PARTS, _sub
from hybrid.io.cases import shipped_dir

CASES = shipped_dir("cases")


def _raw(name):
    raw = read_case_file(CASES / f"{name}.toml")
    raw.pop("_source", None)
    return raw


def pure_cases(raw):
    """The pure FV and pure SPH-ALE raw cases of a 1D hybrid raw case: the same domain,
    spacings, schemes, integrator and CFL."""
    fv = copy.deepcopy(raw)
    fv.pop("particles")
    fv.pop("coupling", None)
    fv["scheme"] = {"name": "fv", **raw["scheme"].get("cells", {})}
    sph = copy.deepcopy(raw)
    sph.pop("mesh")
    sph.pop("coupling", None)
    sph["scheme"] = {"name": "sph-ale", "transport": "eulerian", "correction": "free_stream",
                     **raw["scheme"].get("particles", {})}
    return fv, sph


def _one_measure_l1(r):
    """L1(rho) on exact cell averages (FV's measure) for FV, SPH-ALE and hybrid 1D runs."""
    sch, st = r.scheme, r.state
    exact = build(r.case)[3]
    if r.case["scheme"]["name"] == "sph-ale":
        return sch.cell_average_l1(st, exact, r.time)["density"]
    return r.errors["density"]


@functools.lru_cache(maxsize=4)
def _baselines(count, h_over_dx):
    """The pure FV and SPH-ALE runs of ``sod_hybrid`` at ``count`` points (they do not depend
    on where the interface is)."""
    raw = _raw("sod_hybrid")
    raw["mesh"]["cells"] = [count]
    raw["particles"]["count"] = [count]
    raw["particles"]["h_over_dx"] = h_over_dx
    fv_raw, sph_raw = pure_cases(raw)
    return run_case(fv_raw, write=False), run_case(sph_raw, write=False)


def sod(position=0.5, cells="left", count=400, h_over_dx=None):
    """Sod across the interface: hybrid L1(rho), the two baselines, the ratio to the larger,
    the L1 within 10 spacings of the interface (hybrid and baselines, per unit length), and
    the largest overshoot next to the interface over the local jump."""
    raw = _raw("sod_hybrid")
    raw["coupling"] = {"position": position, "cells": cells}
    raw["mesh"]["cells"] = [count]
    raw["particles"]["count"] = [count]
    if h_over_dx is not None:
        raw["particles"]["h_over_dx"] = h_over_dx
    h = run_case(raw, write=False)
    fv, sph = _baselines(count, raw["particles"]["h_over_dx"])
    e = {"hybrid": _one_measure_l1(h), "fv": _one_measure_l1(fv), "sph_ale": _one_measure_l1(sph)}
    dx = 1.0 / count
    near = {k: _local_l1(r, position, 10 * dx) for k, r in (("hybrid", h), ("fv", fv), ("sph_ale", sph))}
    return {"position": position, "cells": cells, "l1": e,
            "ratio": e["hybrid"] / max(e["fv"], e["sph_ale"]),
            "near_interface": near,
            "near_ratio": near["hybrid"] / max(near["fv"], near["sph_ale"]),
            "overshoot": _overshoot(h, position, 10 * dx),
            "overshoot_baselines": {"fv": _overshoot(fv, position, 10 * dx),
                                    "sph_ale": _overshoot(sph, position, 10 * dx)},
            "drift": float(h.drift.max())}


def _profile(r):
    """(x, rho, length) of a 1D run's points in x order (cells, fluid particles; the length
    of each point's cell)."""
    x = np.asarray(r.coords)[:, 0]
    rho = np.asarray(r.fields["density"])
    w = np.asarray(r.scheme.weights(r.state))
    o = np.argsort(x)
    return x[o], rho[o], w[o]


def _local_l1(r, x0, half):
    """sum |rho - exact cell average| w over the points within ``half`` of x0, over 2 half."""
    exact = build(r.case)[3]
    x, rho, w = _profile(r)
    edges = np.concatenate([[x[0] - w[0] / 2], x[:-1] + w[:-1] / 2, [x[-1] + w[-1] / 2]])
    av = exact.riemann.cell_averages(edges, r.time)["density"]
    m = np.abs(x - x0) <= half
    return float((np.abs(rho - av) * w)[m].sum() / (2 * half))


def _overshoot(r, x0, half):
    """Largest excursion of rho outside [min, max] of the exact solution over the points
    within ``half`` of the interface, over the jump of the exact solution there."""
    exact = build(r.case)[3]
    x, rho, w = _profile(r)
    m = np.abs(x - x0) <= half
    xs = np.linspace(x0 - half, x0 + half, 401)
    ex = exact.riemann.solution(xs, r.time)["density"]
    lo, hi = float(ex.min()), float(ex.max())
    jump = max(hi - lo, 1e-300)
    over = max(float((rho[m] - hi).max(initial=0.0)), float((lo - rho[m]).max(initial=0.0)))
    return over / jump if hi - lo > 1e-12 * hi else over / hi


def conservation(dim=1, steps=1000, integrator=None):
    """Periodic hybrid runs of a travelling nonlinear sound wave (1D) or the vortex case
    (2D): max relative drift of mass, momentum, energy over ``steps`` steps (``integrator``:
    time.integrator if not the case's)."""
    if dim == 1:
        raw = _raw("acoustic_pulse_hybrid")
        raw["boundary"] = {"xmin": "periodic", "xmax": "periodic"}
        raw["initial"] = {"type": "sound_wave", "amplitude": 0.1, "velocity": [0.5],
                          "wavenumber": [1.0]}
    else:
        raw = _raw("vortex_hybrid_2d")
    if integrator is not None:
        raw["time"]["integrator"] = integrator
    raw["time"]["t_end"] = 1e9  # no end: max_steps ends the run
    raw["time"]["dt_min"] = 1e-12  # the guard's floor then absolute (its default is 1e-12 t_end)
    raw["time"]["max_steps"] = steps
    r = run_case(raw, write=False)
    return {"dim": dim, "steps": r.steps, "drift": r.drift.tolist(), "max_drift": float(r.drift.max()),
            **r.diagnostics}


def free_stream(dim=1, perturbation=0.0, steps=1000, limiter=None, integrator=None):
    """Uniform flow (rho 1, v = (0.7, 0.3), p 1) across the interfaces of a periodic hybrid
    domain: max relative deviation of the state after ``steps`` steps, and the tiling of the
    volumes (cells + fluid particles) against the domain. ``limiter``: the particles' limiter
    if not the case's; ``integrator``: time.integrator if not the case's."""
    if dim == 1:
        raw = _raw("acoustic_pulse_hybrid")
        raw["boundary"] = {"xmin": "periodic", "xmax": "periodic"}
        area = 1.0
    else:
        raw = _raw("vortex_hybrid_2d")
        area = 100.0
    raw["initial"] = {"type": "uniform", "rho": 1.0, "velocity": [0.7, 0.3][:dim], "p": 1.0}
    raw["particles"]["perturbation"] = perturbation
    if limiter is not None:
        raw["scheme"]["particles"]["limiter"] = limiter
    if integrator is not None:
        raw["time"]["integrator"] = integrator
    raw["time"]["t_end"] = 1e9  # no end: max_steps ends the run
    raw["time"]["dt_min"] = 1e-12  # the guard's floor then absolute (its default is 1e-12 t_end)
    raw["time"]["max_steps"] = steps
    r = run_case(raw, write=False)
    W = r.scheme.primitive(r.state)
    ref = np.array([1.0, 0.7, 0.3, 1.0]) if dim == 2 else np.array([1.0, 0.7, 1.0])
    dev = float((np.abs(W - ref) / np.maximum(np.abs(ref), 1.0)).max())
    vol = float(np.asarray(r.scheme.weights(r.state)).sum())
    return {"dim": dim, "perturbation": perturbation, "steps": r.steps, "max_deviation": dev,
            "volume_sum": vol, "domain": area, "tiling_error": abs(vol - area) / area,
            "closure_residual": r.scheme.particles.closure_residual}


def vortex(levels=(20, 40, 80), t_end=2.0, element=None):
    """The vortex across the interface at the FV spacings 5/levels[k]/... (particles at the
    same spacing): hybrid, pure FV (the whole box in the case's cells) and pure SPH-ALE (the
    whole box in particles) L1(rho), the hybrid's ratios to both, and the observed orders.
    ``element``: the cells' shape if not the case's triangles ("quad": as many cells as
    particles at the same spacing; a right triangle is half a square, so the triangles hold
    twice the particles' unknowns)."""
    from hybrid.studies.sph_ale import observed_order

    out = {"N": [], "hybrid": [], "fv": [], "sph_ale": []}
    for n in levels:
        raw = _raw("vortex_hybrid_2d")
        raw["mesh"]["cells"] = [n, 2 * n]
        raw["particles"]["count"] = [n, 2 * n]
        raw["time"]["t_end"] = t_end
        if element is not None:
            raw["mesh"]["element"] = element
        h = run_case(raw, write=False)
        fv, sph = whole_box_cases(raw, [[0.0, 10.0], [0.0, 10.0]], [2 * n, 2 * n])
        out["N"].append(2 * n)
        out["hybrid"].append(h.errors["density"])
        out["fv"].append(run_case(fv, write=False).errors["density"])
        out["sph_ale"].append(run_case(sph, write=False).errors["density"])
    out["ratio"] = [a / b for a, b in zip(out["hybrid"], out["fv"])]
    out["ratio_sph_ale"] = [a / b for a, b in zip(out["hybrid"], out["sph_ale"])]
    out["order_hybrid"] = observed_order(out["N"], out["hybrid"])
    out["order_fv"] = observed_order(out["N"], out["fv"])
    out["order_sph_ale"] = observed_order(out["N"], out["sph_ale"])
    return out


def planar_3d(nx=50, ny=5):
    """sod_hybrid_3d with nx x ny x ny hexahedra and particles per region against the 1D
    hybrid at the same spacing (2 nx points): both L1(rho), their ratio, the 3D drift."""
    raw = _raw("sod_hybrid_3d")
    raw["mesh"]["cells"] = [nx, ny, ny]
    raw["particles"]["count"] = [nx, ny, ny]
    r3 = run_case(raw, write=False)
    one = _raw("sod_hybrid")
    one["mesh"]["cells"] = [2 * nx]
    one["particles"]["count"] = [2 * nx]
    r1 = run_case(one, write=False)
    return {"points_1d": 2 * nx, "l1_3d": r3.errors["density"], "l1_1d": r1.errors["density"],
            "ratio": r3.errors["density"] / r1.errors["density"], "drift": float(r3.drift.max())}


def acoustic_pulse(points=32, cells="left"):
    """The pulse of ``acoustic_pulse_hybrid`` with ``points`` points per half-width, run until
    it has crossed the interface: the reflected amplitude (max |p - p0| behind, in the upstream
    region, over the incident A p0) and the transmitted pulse against the pure run of the
    downstream scheme (max |p_hybrid - p_pure| downstream over A p0)."""
    raw = _raw("acoustic_pulse_hybrid")
    n = int(round(points / raw["initial"]["width"]))
    raw["mesh"]["cells"] = [n]
    raw["particles"]["count"] = [n]
    if cells == "right":  # the pulse starts in the particles and runs into the cells
        raw["coupling"]["cells"] = "right"
    h = run_case(raw, write=False)
    fv_raw, sph_raw = pure_cases(raw)
    pure = run_case(sph_raw if cells == "left" else fv_raw, write=False)
    A = raw["initial"]["amplitude"] * 1.0
    x, _, _ = _profile(h)
    p = np.asarray(h.fields["pressure"])[np.argsort(np.asarray(h.coords)[:, 0])]
    x0 = raw["coupling"]["position"]
    up = x < x0
    xp = np.asarray(pure.coords)[:, 0]
    pp = np.asarray(pure.fields["pressure"])
    o = np.argsort(xp)
    xp, pp = xp[o], pp[o]
    down = (x > x0) & (x <= xp.max()) & (x >= xp.min())
    trans = np.interp(x[down], xp, pp)
    return {"points": points, "reflected": float(np.abs(p[up] - 1.0).max() / A),
            "transmitted_error": float(np.abs(p[down] - trans).max() / A),
            "drift": float(h.drift.max())}


def acoustic_reflection_order(points=(16, 32, 64)):
    """The reflected amplitude at 16 / 32 / 64 points per half-width and its observed order."""
    from hybrid.studies.sph_ale import observed_order

    runs = [acoustic_pulse(n) for n in points]
    refl = [r["reflected"] for r in runs]
    return {"points": list(points), "reflected": refl, "order": observed_order(points, refl),
            "transmitted_error": [r["transmitted_error"] for r in runs]}


def sedov_measures(scheme, state, t, case, sectors=16):
    """Radii and errors of a 2D Sedov state (hybrid, FV or SPH-ALE): the mean front radius
    over ``sectors`` angular sectors against R = (E t^2 / (alpha rho0))^(1/4) (E the run's
    total energy minus the ambient internal energy), the angular variation of the front
    (max - min over the mean of the sectors' radii), and L1(rho) against the exact blast."""
    from hybrid.studies.sph_ale import radial_front

    ini, gamma = case["initial"], case["physics"]["gamma"]
    exact = build(case)[3]
    blast = exact.sedov
    d = blast.displacement(scheme.points(state))
    rad = np.linalg.norm(d, axis=1)
    rho = scheme.primitive(state)[:, 0]
    w = np.asarray(scheme.weights(state))
    E = float(scheme.totals(state)[-1]) - ini["p"] / (gamma - 1.0) * float(w.sum())
    R = (E * t ** 2 / (blast.alpha * ini["rho"])) ** 0.25
    theta = np.arctan2(d[:, 1], d[:, 0])
    k = np.clip(((theta + np.pi) / (2.0 * np.pi) * sectors).astype(int), 0, sectors - 1)
    fronts = np.array([radial_front(rad[k == j], rho[k == j], w[k == j], nbins=100)[1]
                       for j in range(sectors)])
    mean = float(fronts.mean())
    return {"R_exact": R, "R_front": mean, "front_error": mean / R - 1.0,
            "angular_variation": float((fronts.max() - fronts.min()) / mean),
            "sectors": fronts.tolist(), "l1": float(scheme.l1_errors(state, exact, t)["density"])}


def interface_jump(scheme, state, t, case):
    """Across the interfaces x = +-x0 of ``sedov_hybrid_2d`` inside the blast: in bins of y
    (two particle spacings), the mean density of the particles within two spacings inside
    against that of the cells within two spacings outside; the largest difference over the
    bins, the same for the exact solution at the same points (what a smooth solution has),
    and their difference, all over the peak density."""
    exact = build(case)[3]
    blast = exact.sedov
    R = blast.shock_radius(t)
    pts = scheme.points(state)
    d = blast.displacement(pts)
    rho = scheme.primitive(state)[:, 0]
    rho_x = blast.primitive(pts, t)[:, 0]
    is_cell = np.arange(pts.shape[0]) < scheme.cells.mesh.n_cells
    band = 2.0 * float(np.min(scheme.particles._cell))
    x0 = float(case["particles"]["bounds"][0][1])
    worst, worst_exact = 0.0, 0.0
    edges = np.arange(-0.8 * R, 0.8 * R + 1e-12, band)
    for sgn in (1.0, -1.0):
        s = sgn * d[:, 0]
        inner = ~is_cell & (s > x0 - band) & (s < x0)
        outer = is_cell & (s > x0) & (s < x0 + band)
        for lo, hi in zip(edges[:-1], edges[1:]):
            yb = (d[:, 1] >= lo) & (d[:, 1] < hi)
            a, b = inner & yb, outer & yb
            if a.any() and b.any():
                worst = max(worst, abs(rho[a].mean() - rho[b].mean()))
                worst_exact = max(worst_exact, abs(rho_x[a].mean() - rho_x[b].mean()))
    peak = float(rho.max())
    return {"jump": worst / peak, "jump_exact": worst_exact / peak,
            "excess": (worst - worst_exact) / peak}


def sedov_raw(scale=1.0):
    """``sedov_hybrid_2d`` at the spacing 0.025 / scale, the energy deposited over the same
    two spacings (sigma = 0.05 / scale; a deposit of one spacing evacuates the centre and
    collapses the time step)."""
    raw = _raw("sedov_hybrid_2d")
    raw["mesh"]["cells"] = [int(round(80 * scale)), int(round(120 * scale))]
    raw["particles"]["count"] = [int(round(40 * scale)), int(round(120 * scale))]
    raw["initial"]["width"] = 0.05 / scale
    return raw


def whole_box_cases(raw, box, counts):
    """The pure FV (the whole box in the mesh's cells) and pure SPH-ALE (the whole box in
    particles) raw cases of a 2D/3D hybrid raw case: ``counts`` cells / particles per axis
    over ``box``, each region's scheme as in the hybrid (Eulerian, free-stream closure)."""
    fv = {k: v for k, v in copy.deepcopy(raw).items() if k not in ("particles", "coupling")}
    fv["mesh"] = dict(raw["mesh"], cells=list(counts), bounds=box)
    fv["scheme"] = {"name": "fv", **raw["scheme"]["cells"]}
    sph = {k: v for k, v in copy.deepcopy(raw).items() if k not in ("mesh", "coupling")}
    sph["particles"] = dict(raw["particles"], count=list(counts), bounds=box)
    sph["scheme"] = {"name": "sph-ale", "transport": "eulerian", "correction": "free_stream",
                     **raw["scheme"]["particles"]}
    return fv, sph


def sedov_baselines(raw):
    """The pure FV and pure SPH-ALE cases of a ``sedov_hybrid_2d`` raw case, at its spacing."""
    n = int(raw["particles"]["count"][1])
    return whole_box_cases(raw, [[-1.5, 1.5], [-1.5, 1.5]], [n, n])


def _sedov_of(r):
    return sedov_measures(r.scheme, r.state, r.time, r.case)


def sedov(scale=1.0, baselines=True):
    """The blast from a particle core into triangles (``sedov_hybrid_2d`` at spacing
    0.025 / scale): front radius against Sedov-Taylor, its angular variation, L1(rho), the
    jump at the interfaces and the drift; with ``baselines``, pure FV and pure SPH-ALE."""
    raw = sedov_raw(scale)
    h = run_case(raw, write=False)
    out = {"hybrid": {**_sedov_of(h), **interface_jump(h.scheme, h.state, h.time, h.case)},
           "drift": float(h.drift.max()), "steps": h.steps}
    if baselines:
        fv, sph = sedov_baselines(raw)
        out["fv"] = _sedov_of(run_case(fv, write=False))
        out["sph_ale"] = _sedov_of(run_case(sph, write=False))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    out = {}
    for pos in (0.3, 0.5, 0.7):
        for side in ("left", "right"):
            out[f"sod_{pos}_{side}"] = sod(pos, side)
    out["conservation_1d"] = conservation(1)
    out["conservation_2d"] = conservation(2)
    out["free_stream_1d"] = free_stream(1)
    out["free_stream_2d"] = free_stream(2)
    out["free_stream_2d_perturbed"] = free_stream(2, 0.2, limiter="barth_jespersen")
    out["free_stream_2d_perturbed_mc"] = free_stream(2, 0.2)
    out["vortex"] = vortex(levels=(20, 40) if args.quick else (20, 40, 80))
    out["acoustic"] = acoustic_reflection_order()
    out["planar_3d"] = planar_3d() if args.quick else planar_3d(100, 10)
    out["sedov"] = sedov(0.5 if args.quick else 1.0)
    for k, v in out.items():
        print(k, json.dumps(v, default=float))


if __name__ == "__main__":
    main()
