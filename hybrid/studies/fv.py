"""Finite-volume validation figures: each function runs one study and returns its numbers;
``main`` prints them as a table.

    python -m hybrid.studies.fv            # every figure (the vortex on levels 1-3, t = 10: long)
    python -m hybrid.studies.fv --quick    # the fast set the default tests assert
    python -m hybrid.studies.fv --skip-level3 --startup   # all but the levels 1-3 vortex

Errors follow docs/errors.md: L1 = sum_i w_i |f_i - f_exact_i| / sum_i w_i with f_exact the
EXACT CELL AVERAGE (1D: ``RiemannProblem.cell_averages``; vortex: degree-5 triangle
averages; planar tubes: the 1D solution averaged over each triangle/tetrahedron, see
``simplex_averages``), and observed orders from a least-squares fit of log L1 against
log N, N = cells per unit length (1D: the cell count; dD: (n_cells / |domain|)^(1/d),
the same number of unknowns per unit volume as a uniform grid of N^d cells). The planar
tubes are compared with 1D Sod at that N through a power-law fit of 1D runs around it
(``sod_1d_reference``: one 1D run alone varies by +-10% with the wave phases on the grid).
"""
from __future__ import annotations

import argparse
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from numba import njit

import hybrid
from hybrid.io.cases import shipped_dir

CASES = shipped_dir("cases")
MESHES = shipped_dir("meshes")

SOD_CELLS = (200, 400, 800)
SOD_LIMITERS = ("minmod", "van_leer", "mc", "barth_jespersen")


def case_file(name: str) -> Path:
    return CASES / f"{name}.toml"


def observed_order(N, errors) -> float:
    """-slope of the least-squares line through (log N, log L1)."""
    return float(-np.polyfit(np.log(np.asarray(N, float)), np.log(np.asarray(errors, float)), 1)[0])


# --------------------------------------------------------------------------- 1D Riemann

def sod_1d(cells=400, limiter="barth_jespersen", order=2, integrator="hancock", case="sod_fv",
           **overrides) -> dict:
    """One 1D shock-tube run: L1 of density/velocity/pressure against exact cell averages,
    min density and pressure at the end, steps."""
    from hybrid.run import run_case

    o = {"mesh.cells": [int(cells)], "scheme.order": int(order), "time.integrator": integrator}
    if order == 2:
        o["scheme.limiter"] = limiter
    o.update(overrides)
    r = run_case(case_file(case), overrides=o, write=False)
    return {**r.errors, "steps": r.steps, "min_density": float(r.fields["density"].min()),
            "min_pressure": float(r.fields["pressure"].min()), "time": r.time,
            "drift": float(r.drift.max())}


def sod_convergence(cells=SOD_CELLS, limiters=SOD_LIMITERS, first_order=True) -> dict:
    """Sod (t = 0.2, the shipped case: adaptive flux, MUSCL-Hancock) at each N for each limiter (and first order):
    {name: {"cells", "density", "velocity", "pressure" (lists over N), "order" {field: p}}}."""
    out = {}
    runs = [(lim, 2) for lim in limiters] + ([("first_order", 1)] if first_order else [])
    for name, order in runs:
        rows = [sod_1d(N, limiter=name, order=order) for N in cells]
        d = {"cells": list(cells)}
        for f in ("density", "velocity", "pressure"):
            d[f] = [r[f] for r in rows]
        d["order"] = {f: observed_order(cells, d[f]) for f in ("density", "velocity", "pressure")}
        out[name] = d
    return out


RIEMANN_CASES = (("lax", "lax_fv"), ("toro123", "toro123_fv"))


def riemann_problems(cells=400) -> dict:
    """Lax (t = 0.14) and Toro's 123 (t = 0.15) with the shipped cases (MC / Barth-Jespersen
    limiter, adaptive flux, MUSCL-Hancock): L1 errors and the minimum density and pressure."""
    return {name: sod_1d(cells, case=case) for name, case in RIEMANN_CASES}


def riemann_convergence(cells=SOD_CELLS) -> dict:
    """Lax and Toro's 123 at each N: L1 lists, observed orders, minimum densities, and the
    exact star-region density of 123 (its near-vacuum, Toro 2009 §4.3: 0.02185), which the
    computed minimum density must approach as N grows."""
    from hybrid.exact import TORO123

    out = {}
    for name, case in RIEMANN_CASES:
        rows = [sod_1d(N, case=case) for N in cells]
        d = {"cells": list(cells), **{f: [r[f] for r in rows] for f in
                                      ("density", "velocity", "pressure", "min_density")}}
        d["order"] = {f: observed_order(cells, d[f]) for f in ("density", "velocity", "pressure")}
        out[name] = d
    out["toro123"]["star_density"] = TORO123.star().rho_left
    return out


# --------------------------------------------------------------------------- vortex

def _vortex_of(case):
    from hybrid.exact import IsentropicVortex

    c = case["initial"]
    return IsentropicVortex(beta=c["beta"], center=tuple(c["center"]), velocity=tuple(c["velocity"]),
                            rho_inf=c["rho"], p_inf=c["p"], period=tuple(c["period"]),
                            gamma=case["physics"]["gamma"])


def _advance(case, scheme, state, t_end):
    """The time loop of ``hybrid.run.run_case`` without output (for a custom initial state)."""
    from hybrid.run import kernel_threads
    from hybrid.time import get_integrator

    integrator = get_integrator(case["time"]["integrator"])
    cfl = float(case["time"]["cfl"])
    t, steps = 0.0, 0
    with kernel_threads(state["wU"].shape[0]):
        while t < t_end * (1 - 1e-14):
            dt = min(scheme.max_dt(state, cfl), t_end - t)
            scheme.prepare_step(state, t, dt)
            state = integrator(state, t, dt, scheme.rhs, scheme.after_stage)
            t += dt
            steps += 1
    return state, t, steps


def vortex_run(level=1, t_end=10.0, limiter="venkatakrishnan", K=5.0, integrator="ssp_rk3",
               cfl=0.6, init="centroid") -> dict:
    """Isentropic vortex (cases/isentropic_vortex_fv.toml) on vortex_periodic_tri_<level>:
    L1 of density/velocity/pressure against exact triangle averages at t_end.

    init = "centroid": the shipped path (``run_case``, initial state sampled at centroids,
    second-order accurate); "average": initial conserved state = exact triangle averages
    (so that only the scheme's error is measured), advanced by the same loop. One
    snapshot (no intermediate output times), so both paths take the same steps."""
    from hybrid.io.case import load_case
    from hybrid.run import build, run_case

    o = {"mesh.file": str(MESHES / f"vortex_periodic_tri_{level}.msh"), "time.t_end": float(t_end),
         "scheme.limiter": limiter, "scheme.venkatakrishnan_k": float(K),
         "time.integrator": integrator, "time.cfl": float(cfl),
         "output.snapshots": 1}  # run_case shortens steps to land on snapshot times
    wall0 = time.perf_counter()
    if init == "centroid":
        r = run_case(case_file("isentropic_vortex_fv"), overrides=o, write=False)
        case, scheme, state, t, steps = r.case, r.scheme, r.state, r.time, r.steps
    elif init == "average":
        case = load_case(case_file("isentropic_vortex_fv"), o)
        _, scheme, state, _ = build(case)
        m = scheme.mesh
        av = _vortex_of(case).triangle_averages(m.points[m.cell_nodes], 0.0)
        U = np.column_stack([av["density"], av["momentum"], av["energy"]])
        state["wU"] = U * m.volumes[:, None]
        state, t, steps = _advance(case, scheme, state, float(t_end))
    else:
        raise ValueError(f"init must be 'centroid' or 'average', got {init!r}")
    wall = time.perf_counter() - wall0
    m = scheme.mesh
    ex = _vortex_of(case).triangle_averages(m.points[m.cell_nodes], t)
    W = scheme.primitive(state)
    w = m.volumes
    l1 = lambda a: float((w * a).sum() / w.sum())  # noqa: E731
    return {"level": level, "cells": m.n_cells, "N": math.sqrt(m.n_cells / w.sum()), "steps": steps,
            "density": l1(np.abs(W[:, 0] - ex["density"])),
            "velocity": l1(np.linalg.norm(W[:, 1:3] - ex["velocity"], axis=1)),
            "pressure": l1(np.abs(W[:, 3] - ex["pressure"])),
            "density_vs_centroid": l1(np.abs(W[:, 0] - _vortex_of(case).primitive(m.centroids, t)[:, 0])),
            "wall_time": wall}


def vortex_convergence(levels=(0, 1, 2), t_end=10.0, **kw) -> dict:
    """``vortex_run`` on each level: lists over levels and the observed orders."""
    rows = [vortex_run(level, t_end, **kw) for level in levels]
    d = {k: [r[k] for r in rows] for k in rows[0]}
    d["order"] = {f: observed_order(d["N"], d[f]) for f in ("density", "velocity", "pressure")}
    d["pairwise_order"] = [observed_order(d["N"][k:k + 2], d["density"][k:k + 2])
                           for k in range(len(levels) - 1)]
    d["settings"] = {"t_end": t_end, **kw}
    return d


# --------------------------------------------------------------------------- planar tubes

@njit(cache=True)
def _section_measure(P, x):
    """(d-1)-measure of the section {x' = x} of the simplex P (d+1, d), for x strictly
    between vertex abscissae (1D: 1; 2D: a segment; 3D: a triangle or a quadrilateral)."""
    nv, d = P.shape
    if d == 1:
        return 1.0
    pts = np.empty((4, 2))
    npt = 0
    for a in range(nv):
        for b in range(a + 1, nv):
            xa = P[a, 0]
            xb = P[b, 0]
            if (xa < x < xb) or (xb < x < xa):
                s = (x - xa) / (xb - xa)
                for q in range(d - 1):
                    pts[npt, q] = P[a, 1 + q] + s * (P[b, 1 + q] - P[a, 1 + q])
                npt += 1
    if d == 2:
        lo = pts[0, 0]
        hi = pts[0, 0]
        for k in range(1, npt):
            lo = min(lo, pts[k, 0])
            hi = max(hi, pts[k, 0])
        return hi - lo
    # convex polygon of 3 or 4 points: order by angle about the mean, shoelace
    cy = 0.0
    cz = 0.0
    for k in range(npt):
        cy += pts[k, 0] / npt
        cz += pts[k, 1] / npt
    ang = np.empty(npt)
    for k in range(npt):
        ang[k] = np.arctan2(pts[k, 1] - cz, pts[k, 0] - cy)
    order = np.argsort(ang)
    area = 0.0
    for k in range(npt):
        p = order[k]
        q = order[(k + 1) % npt]
        area += pts[p, 0] * pts[q, 1] - pts[q, 0] * pts[p, 1]
    return 0.5 * abs(area)


@njit(cache=True)
def simplex_x_quadrature(V, breaks, nodes, weights):
    """Quadrature (X, Wt) (n, m) of integrals over simplices V (n, d+1, d) of functions of
    x alone: int_cell f(x) dV = sum_q Wt[c, q] f(X[c, q]). The x-range of each cell is split
    at its vertex abscissae (the section measure is a polynomial of degree d-1 between
    them) and at ``breaks`` (where f is discontinuous or kinked), each piece integrated by
    Gauss-Legendre (nodes, weights on [-1, 1]). Unused entries have Wt = 0."""
    n, nv, d = V.shape
    nq = nodes.size
    m = (nv - 1 + breaks.size) * nq
    X = np.zeros((n, m))
    Wt = np.zeros((n, m))
    br = np.empty(nv + breaks.size)
    for c in range(n):
        lo = V[c, 0, 0]
        hi = V[c, 0, 0]
        for a in range(nv):
            br[a] = V[c, a, 0]
            lo = min(lo, V[c, a, 0])
            hi = max(hi, V[c, a, 0])
        k = nv
        for b in range(breaks.size):
            if lo < breaks[b] < hi:
                br[k] = breaks[b]
                k += 1
        s = np.sort(br[:k])
        q = 0
        for p in range(k - 1):
            a = s[p]
            b = s[p + 1]
            if not b > a:
                continue
            half = 0.5 * (b - a)
            mid = 0.5 * (a + b)
            for g in range(nq):
                x = mid + half * nodes[g]
                X[c, q] = x
                Wt[c, q] = half * weights[g] * _section_measure(V[c], x)
                q += 1
    return X, Wt


def simplex_averages(rp, vertices, t, axis=0, n_gauss=5) -> dict:
    """Exact averages over simplices ``vertices`` (n, d+1, d) of the 1D Riemann solution
    ``rp`` (a RiemannProblem along ``axis``) at time t: density, velocity (along the
    axis), pressure, and the quadrature's cell volumes (a check: they are exact)."""
    V = np.ascontiguousarray(vertices, dtype=np.float64)
    if axis != 0:
        V = np.ascontiguousarray(np.roll(V, -axis, axis=2))
    breaks = np.ascontiguousarray(rp.x0 + t * rp.wave_speeds(), dtype=np.float64)
    nodes, weights = np.polynomial.legendre.leggauss(int(n_gauss))
    X, Wt = simplex_x_quadrature(V, breaks, nodes, weights)
    sol = rp.solution(X.ravel(), t)
    vol = Wt.sum(axis=1)
    out = {k: (Wt * sol[k].reshape(X.shape)).sum(axis=1) / vol for k in ("density", "velocity", "pressure")}
    out["volume"] = vol
    return out


def n_equivalent(mesh) -> float:
    """Comparable 1D cell count of a tube of unit length: (n_cells / |domain|)^(1/d), the
    number of cells per unit length of a uniform grid with as many unknowns per unit
    volume (exactly 1/dx for a uniform Cartesian mesh)."""
    return float((mesh.n_cells / mesh.volumes.sum()) ** (1.0 / mesh.dim))


def n_from_edges(mesh) -> float:
    """1 / mean edge length of the cells (the gmsh size target h: 1/200 tri, 1/100 tet)."""
    P = mesh.points[mesh.cell_nodes]
    nv = P.shape[1]
    L = [np.linalg.norm(P[:, a] - P[:, b], axis=1) for a in range(nv) for b in range(a + 1, nv)]
    return float(1.0 / np.mean(L))


def even_cells(N) -> int:
    """The even cell count nearest N: the 1D reference then has a cell face at x0 = 1/2.
    (With an odd count the middle cell's centroid sits on x0, the sampled initial
    discontinuity is off by dx/2 and L1 is ~40% larger: 3.52e-3 at N = 169 against
    2.52e-3 at 168 and 2.19e-3 at 170.)"""
    return max(2, 2 * round(N / 2))


def sod_1d_reference(N, spread=0.2, count=11, **overrides) -> dict:
    """1D Sod L1(rho) "at N cells", robust to the phase of the waves on the grid: N*L1
    varies by +-12% from one N to the next (0.37-0.47 over even N = 150-326), so the
    reference is the least-squares power law through ``count`` even cell counts in
    [N (1 - spread), N (1 + spread)], evaluated at N; ``scatter`` = max relative
    deviation of the runs from the fit. ``overrides``: case keys of the 1D runs (the flux of
    the tube they are compared with)."""
    Ns = sorted({even_cells(n) for n in np.linspace(N * (1 - spread), N * (1 + spread), count)})
    e = [sod_1d(n, **overrides)["density"] for n in Ns]
    slope, icpt = np.polyfit(np.log(Ns), np.log(e), 1)
    fit = np.exp(icpt + slope * np.log(Ns))
    return {"density": float(np.exp(icpt + slope * np.log(N))), "cells": Ns, "errors": e,
            "scatter": float(np.max(np.abs(np.asarray(e) / fit - 1.0)))}


def planar_sod(dim=2, compare_edges=True, overrides=None) -> dict:
    """Sod along x on the shipped 2D triangle / 3D tetrahedron tube (cases/sod_fv_{2d,3d}):
    L1 over all cells (volume weighted) against exact simplex averages and against the
    exact solution at centroids, the 1D L1 (exact cell averages) at the comparable N
    (``n_equivalent``; ``sod_1d_reference``; also at 1/mean edge length), their ratio
    (the 1D run at the nearest even N alone: ``density_1d_single``), and the transverse
    velocity (max and mean |v_perp|, to compare with the axial velocity error
    ``velocity_axial``, the L1 of the x component alone). The 1D runs use the tube's flux
    (the same scheme on both sides of the ratio). ``overrides``: case keys of the tube
    (e.g. ``{"scheme.flux": "hllc"}``; the 1D runs follow its flux)."""
    from hybrid.run import run_case

    r = run_case(case_file(f"sod_fv_{dim}d"), overrides=dict(overrides or {}), write=False)
    same = {"scheme.flux": r.case["scheme"]["flux"]}
    m = r.scheme.mesh
    cfg = r.case["initial"]
    from hybrid.exact import RiemannProblem

    rp = RiemannProblem(left=(cfg["left"]["rho"], cfg["left"]["u"], cfg["left"]["p"]),
                        right=(cfg["right"]["rho"], cfg["right"]["u"], cfg["right"]["p"]),
                        gamma=r.case["physics"]["gamma"], x0=cfg["x0"])
    av = simplex_averages(rp, m.points[m.cell_nodes], r.time)
    w = m.volumes
    l1 = lambda a: float((w * a).sum() / w.sum())  # noqa: E731
    W = r.scheme.primitive(r.state)
    vel_err = W[:, 1:1 + dim].copy()
    vel_err[:, 0] -= av["velocity"]
    vt = np.linalg.norm(W[:, 2:1 + dim], axis=1)
    N = n_equivalent(m)
    one_d = sod_1d_reference(N, **same)
    out = {"dim": dim, "cells": m.n_cells, "steps": r.steps, "wall_time": r.wall_time,
           "density": l1(np.abs(W[:, 0] - av["density"])),
           "velocity": l1(np.linalg.norm(vel_err, axis=1)),
           "velocity_axial": l1(np.abs(vel_err[:, 0])),
           "pressure": l1(np.abs(W[:, -1] - av["pressure"])),
           "density_vs_centroid": r.errors["density"],
           "quadrature_volume_error": float(np.abs(av["volume"] - w).max() / w.max()),
           "N_1d": N, "density_1d": one_d["density"],
           "density_1d_scatter": one_d["scatter"], "cells_1d": one_d["cells"],
           "density_1d_single": sod_1d(even_cells(N), **same)["density"],
           "ratio": l1(np.abs(W[:, 0] - av["density"])) / one_d["density"],
           "max_v_perp": float(vt.max()), "mean_v_perp": l1(vt),
           "x_of_max_v_perp": float(m.centroids[np.argmax(vt), 0]),
           "drift": r.drift.tolist()}
    if compare_edges:
        Ne = n_from_edges(m)
        out["N_1d_edges"] = Ne
        out["density_1d_edges"] = sod_1d_reference(Ne, **same)["density"]
        out["ratio_edges"] = out["density"] / out["density_1d_edges"]
    return out


# --------------------------------------------------------------------------- conservation

def periodic_drift(level=0, steps=1000) -> dict:
    """The vortex case on the periodic triangle mesh for ``steps`` steps: relative drift
    of mass, momentum and energy (``Result.drift``; no boundary, so plain totals)."""
    from hybrid.run import run_case

    r = run_case(case_file("isentropic_vortex_fv"), write=False, max_steps=steps,
                 overrides={"mesh.file": str(MESHES / f"vortex_periodic_tri_{level}.msh"),
                            "time.t_end": 1e6})
    return {"cells": r.scheme.mesh.n_cells, "steps": r.steps, "time": r.time,
            "drift": dict(zip(r.scheme.law.conserved_names, r.drift.tolist()))}


# --------------------------------------------------------------------------- start-up

def startup_time(repeats=3, case="sod_fv") -> list[float]:
    """Wall times of ``hybrid run cases/<case>.toml`` in fresh processes (warm caches
    unless they were just removed): the whole command, import and JIT included."""
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(repeats):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "hybrid.cli", "run", str(case_file(case)),
                            "--out", str(Path(tmp) / f"run{k}"), "--no-progress"],
                           check=True, capture_output=True)
            times.append(time.perf_counter() - t0)
    return times


# --------------------------------------------------------------------------- table

def _fmt(x):
    return f"{x:.3e}" if isinstance(x, float) else str(x)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m hybrid.studies.fv", description="Finite-volume validation figures.")
    p.add_argument("--quick", action="store_true",
                   help="fast set: vortex levels 0-2 to t = 2 (the default tests), no 3D tube")
    p.add_argument("--skip-level3", action="store_true",
                   help="full set without the vortex study on levels 1-3 (the slow test, ~30 min)")
    p.add_argument("--startup", action="store_true", help="also time 'hybrid run sod_fv' (3 warm runs)")
    a = p.parse_args(argv)
    rows = []

    def row(check, value, target=""):
        rows.append((check, _fmt(value), target))
        print(f"{check:<58} {_fmt(value):>12}  {target}", flush=True)

    print("# Sod 1D, t = 0.2, adaptive flux (exact at strong jumps, HLLC elsewhere), MUSCL-Hancock; L1 vs exact cell averages")
    sod = sod_convergence()
    targets = {"minmod": "<= 2.2e-3", "barth_jespersen": "<= 1.2e-3", "mc": "<= 1.2e-3",
               "first_order": "<= 7.5e-3"}
    for name, d in sod.items():
        k = d["cells"].index(400)
        row(f"sod {name} N=400 L1(rho)", d["density"][k], targets.get(name, ""))
        row(f"sod {name} N=400 L1(u) / L1(p)", f"{d['velocity'][k]:.3e} / {d['pressure'][k]:.3e}")
        row(f"sod {name} L1(rho) order N=200,400,800", round(d["order"]["density"], 3),
            ">= 0.75" if name != "first_order" else "")
    for name, d in riemann_problems().items():
        row(f"{name} N=400 L1 rho / u / p",
            f"{d['density']:.3e} / {d['velocity']:.3e} / {d['pressure']:.3e}")
        row(f"{name} min density / min pressure", f"{d['min_density']:.3e} / {d['min_pressure']:.3e}",
            "> 0" if name == "toro123" else "")

    print("# planar Sod on unstructured meshes (L1 vs exact simplex averages)")
    for dim in ((2,) if a.quick else (2, 3)):
        d = planar_sod(dim)
        row(f"sod {dim}D: cells / N_1D=(n/V)^(1/d)", f"{d['cells']} / {d['N_1d']:.1f}")
        row(f"sod {dim}D L1(rho) / 1D L1(rho) at N_1D (fit N={d['cells_1d'][0]}-{d['cells_1d'][-1]})",
            f"{d['density']:.3e} / {d['density_1d']:.3e} (+-{100 * d['density_1d_scatter']:.0f}%)")
        row(f"sod {dim}D ratio (vs the 1D run at N={even_cells(d['N_1d'])} alone)",
            f"{d['ratio']:.3f} ({d['density'] / d['density_1d_single']:.3f})", "<= 1.5")
        row(f"sod {dim}D L1(u) / L1(p)", f"{d['velocity']:.3e} / {d['pressure']:.3e}")
        row(f"sod {dim}D L1(rho) vs centroids; N=1/mean edge, ratio there",
            f"{d['density_vs_centroid']:.3e}; {d['N_1d_edges']:.0f}, {d['ratio_edges']:.3f}")
        row(f"sod {dim}D max |v_perp| / mean |v_perp|", f"{d['max_v_perp']:.3e} / {d['mean_v_perp']:.3e}")

    print("# periodic conservation")
    d = periodic_drift()
    row(f"vortex L0 {d['steps']} steps: max relative drift", max(d["drift"].values()), "<= 1e-12")

    print("# isentropic vortex, L1(rho) vs exact triangle averages")
    # default: the shipped case (SSP-RK3, Venkatakrishnan K = 5, CFL 0.6, centroid initial state)
    configs = [dict(levels=(0, 1, 2), t_end=2.0, integrator="hancock"),  # the default test
               dict(levels=(0, 1, 2), t_end=2.0),
               dict(levels=(0, 1, 2), t_end=2.0, init="average")]
    if not a.quick:
        configs = [dict(levels=(1, 2, 3), t_end=10.0),  # the slow test
                   dict(levels=(0, 1, 2), t_end=10.0),
                   dict(levels=(0, 1, 2), t_end=10.0, init="average"),
                   dict(levels=(0, 1, 2), t_end=10.0, K=1.0),
                   dict(levels=(0, 1, 2), t_end=10.0, limiter="none"),
                   dict(levels=(0, 1, 2), t_end=10.0, limiter="barth_jespersen"),
                   dict(levels=(0, 1, 2), t_end=10.0, integrator="ssp_rk2"),
                   dict(levels=(0, 1, 2), t_end=10.0, integrator="hancock")]
        if a.skip_level3:
            configs = configs[1:]
    for cfg in configs:
        d = vortex_convergence(**cfg)
        label = ",".join(f"{k}={v}" for k, v in cfg.items() if k != "levels") or "shipped"
        row(f"vortex L{cfg['levels'][0]}-{cfg['levels'][-1]} {label} L1(rho)",
            " ".join(f"{e:.2e}" for e in d["density"]))
        row(f"vortex L{cfg['levels'][0]}-{cfg['levels'][-1]} {label} order (pairwise)",
            f"{d['order']['density']:.3f} (" + ", ".join(f"{p:.2f}" for p in d["pairwise_order"]) + ")",
            ">= 1.8")

    if a.startup:
        ts = startup_time()
        row("hybrid run sod_fv warm wall (median of 3) [s]", round(float(np.median(ts)), 3), "<= 3")
    return 0


if __name__ == "__main__":
    sys.exit(main())
