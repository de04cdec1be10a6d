"""Validation figures of the particle boundaries (walls, open sides) and of the
characteristic conditions of the finite volumes: each function runs one study and returns
its numbers; ``main`` prints them.

    python -m hybrid.studies.boundaries            # every figure
    python -m hybrid.studies.boundaries --quick    # the set the default tests assert
    python -m hybrid.studies.boundaries --vortex   # the vortex through the subsonic outlet

Figures: the piston (shock position and post-shock state against Rankine-Hugoniot), planar
Noh (post-shock density away from the wall, the wall-heating dip), a closed 2D/3D box with
ghost or weak walls (conservation to round-off, momentum change = the wall impulses, no
particle crossing a wall), gas at rest in a curved container (weak walls), uniform flow
through open channels (state, particle count, mass balance), Riemann problems whose end
states move (Lagrangian against Eulerian transport), the pressure that a subsonic outlet
reflects when a vortex leaves through it (cells and particles).
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from hybrid.io.case import load_case
from hybrid.particles.population import FLUID
from hybrid.run import build, run_case
from hybrid.io.cases import shipped_dir

CASES = shipped_dir("cases")


def _fluid_profile(r):
    """(x, rho, u, p) of the fluid particles of a 1D run, sorted by x."""
    st = r.state
    fl = st["kind"] == FLUID
    x = st["x"][fl, 0]
    W = r.scheme.primitive(st)[fl]
    o = np.argsort(x)
    return x[o], W[o, 0], W[o, 1], W[o, -1]


def _front(x, rho, level, after):
    """The first x > after where rho falls through ``level`` (linear between particles)."""
    k = np.flatnonzero((rho[:-1] >= level) & (rho[1:] < level) & (x[:-1] > after))
    if k.size == 0:
        return float("nan")
    j = k[0]
    return float(x[j] + (level - rho[j]) * (x[j + 1] - x[j]) / (rho[j + 1] - rho[j]))


def piston(overrides=None):
    """The piston case: measured shock position (mid-jump) and the mean post-shock state
    between the piston + 10 spacings and the shock - 10 spacings, against Rankine-Hugoniot."""
    from hybrid.exact.shock_wall import piston_state

    r = run_case(CASES / "piston_sph_ale.toml", overrides=overrides, write=False)
    ini = r.case["initial"]
    S, rho1, p1 = piston_state(ini["rho"], ini["p"], ini["speed"], r.case["physics"]["gamma"])
    x, rho, u, p = _fluid_profile(r)
    dx = 1.0 / r.case["particles"]["count"][0]
    t = r.time
    xs = _front(x, rho, 0.5 * (ini["rho"] + rho1), ini["speed"] * t)
    post = (x > ini["speed"] * t + 10 * dx) & (x < S * t - 10 * dx)
    return {"t": t, "shock_position": xs, "shock_position_exact": S * t,
            "shock_speed_error": abs(xs / t - S) / S,
            "rho1": float(rho[post].mean()), "rho1_exact": rho1,
            "rho1_error": abs(rho[post].mean() - rho1) / rho1,
            "u1_error": abs(u[post].mean() - ini["speed"]) / ini["speed"],
            "p1_error": abs(p[post].mean() - p1) / p1,
            "l1": r.errors, "drift": float(r.drift.max())}


def noh(overrides=None):
    """Planar Noh: the mean post-shock density between 0.05 and the shock - 10 spacings
    (exact 4 for gamma = 5/3) and the width of the wall-heating dip (particles next to the
    wall whose density is more than 3% below 4)."""
    r = run_case(CASES / "noh_sph_ale.toml", overrides=overrides, write=False)
    ini = r.case["initial"]
    g = r.case["physics"]["gamma"]
    from hybrid.exact.shock_wall import piston_state

    S, rho1, _ = piston_state(ini["rho"], ini["p"], ini["speed"], g)
    x, rho, u, p = _fluid_profile(r)
    dx = 1.0 / r.case["particles"]["count"][0]
    xs = (S - ini["speed"]) * r.time
    post = (x > 0.05) & (x < xs - 10 * dx)
    low = np.abs(rho - rho1) > 0.03 * rho1
    dip = int(np.argmin(low)) if not low.all() else x.size  # leading run of low particles
    return {"t": r.time, "rho1": float(rho[post].mean()), "rho1_exact": rho1,
            "rho1_error": abs(rho[post].mean() - rho1) / rho1,
            "rho1_max_error": float(np.abs(rho[post] - rho1).max() / rho1),
            "dip_particles": dip, "dip_min_density": float(rho[:max(dip, 1)].min()),
            "created": int(r.state["counts"][0]), "l1": r.errors,
            "drift": float(r.drift.max())}


def closed_box(walls="ghost", steps=2000, dim=2, count=None):
    # count: particles per axis (default: the case's)
    """An off-centre blast in a closed box: relative change of mass and energy (no
    bookkeeping: the totals themselves), and the momentum change minus the impulse of the
    walls (integrated from the wall fluxes), relative to the impulses the walls exert (the
    sum of each wall's |impulse|: the opposite walls' pushes nearly cancel, and round-off is
    relative to them); the nearest distance of a particle to a wall (> 0: none crossed)."""
    path = CASES / ("closed_box_sph_ale_2d.toml" if dim == 2 else "closed_box_sph_ale_3d.toml")
    over = {"scheme.walls": walls, "time.max_steps": steps}
    if walls == "weak":
        over.update({"scheme.correction": "free_stream", "scheme.volumes": "integrated"})
    if count is not None:
        over["particles.count"] = [count] * dim
    t0 = time.perf_counter()
    r = run_case(path, overrides=over, write=False)
    wall = time.perf_counter() - t0
    T0, T = r.totals0, r.totals
    d = r.case["physics"]["dim"]
    per_wall = r.state["wall_impulse"]
    imp = per_wall.sum(axis=0)
    scale = np.abs(per_wall[:, 1:1 + d]).sum() + 1e-300
    dmom = (T[1:1 + d] - T0[1:1 + d]) + imp[1:1 + d]
    x = r.state["x"]
    inside = r.scheme.bnd.wall_distance(x, r.time)
    return {"walls": walls, "dim": d, "steps": r.steps, "t": r.time, "particles": int(x.shape[0]),
            "mass_change": float(abs(T[0] - T0[0]) / T0[0]),
            "energy_change": float(abs(T[-1] - T0[-1]) / T0[-1]),
            "momentum_minus_impulse": float(np.abs(dmom).max() / scale),
            "wall_impulse_scale": float(scale),
            "impulse": imp[1:1 + d].tolist(), "min_wall_distance": float(inside.min()),
            "wall_time": wall}


def rest_curved(steps=1000):
    """Gas at rest in the curved container with 20% disorder and weak walls: max |v| / c."""
    r = run_case(CASES / "rest_curved_box_sph_ale_2d.toml", write=False, max_steps=steps)
    W = r.scheme.primitive(r.state)
    fl = r.state["kind"] == FLUID
    c = np.sqrt(r.case["physics"]["gamma"] * W[fl, -1] / W[fl, 0])
    v = np.linalg.norm(W[fl, 1:-1], axis=1)
    return {"steps": r.steps, "particles": int(fl.sum()), "max_v_over_c": float((v / c).max()),
            "closure_residual": r.scheme.closure_residual}


def channel(dim=1, flow_throughs=5.0, outlet="transmissive", count=50, samples=10):
    """Uniform flow (rho 1, u 0.5, p 1) through an open channel with Lagrangian particles:
    inflow at xmin, ``outlet`` at xmax (walls at the sides in 2D). Max relative deviation of
    the state, the fluid particle count over time (min/max over the run relative to the
    start), and the mass balance initial + in - out - final (relative)."""
    from hybrid.studies.sph_ale import advance

    bnd = {"xmin": {"type": "inflow", "rho": 1.0, "velocity": [0.5], "p": 1.0}}
    bnd["xmax"] = (outlet if outlet != "characteristic" else
                   {"type": "characteristic", "rho": 1.0, "velocity": [0.5], "p": 1.0})
    if dim == 2:
        bnd.update(ymin="wall", ymax="wall")
    case = {"name": "channel", "title": "open channel", "description": "uniform flow",
            "reference": "exact: uniform",
            "physics": {"dim": dim, "gamma": 1.4},
            "particles": {"bounds": [[0.0, 1.0]] + ([[0.0, 0.2]] if dim == 2 else []),
                          "count": [count] + ([count // 5] if dim == 2 else []),
                          "h_over_dx": 1.3},
            "initial": {"type": "uniform", "rho": 1.0, "velocity": [0.5], "p": 1.0},
            "scheme": {"name": "sph-ale", "transport": "lagrangian"},
            "boundary": bnd,
            "time": {"t_end": 2.0 * flow_throughs, "cfl": 0.4},
            "output": {"snapshots": 0, "history": False}}
    counts = []

    def record(scheme, state, t):
        counts.append((t, int((state["kind"] == FLUID).sum())))

    scheme, state, t, steps, totals0, _ = advance(case, every=2.0 * flow_throughs / samples,
                                                  callback=record)
    fl = state["kind"] == FLUID
    W = scheme.primitive(state)[fl]
    ref = np.zeros(W.shape[1])
    ref[0], ref[1], ref[-1] = 1.0, 0.5, 1.0
    dev = np.abs(W - ref) / np.maximum(np.abs(ref), 1.0)
    n0 = counts[0][1]
    booked = state["booked"]
    final = scheme.totals(state)
    # initial + in - out - (boundary fluxes) - final, with outflow = fluxes + out - in
    balance = abs(totals0[0] - final[0] - state["outflow"][0]) / totals0[0]
    return {"dim": dim, "outlet": outlet, "steps": steps, "t": t,
            "max_deviation": float(dev.max()),
            "count_start": n0, "count_min": min(c for _, c in counts) / n0,
            "count_max": max(c for _, c in counts) / n0, "counts": counts,
            "created": int(state["counts"][0]), "removed": int(state["counts"][1]),
            "mass_in": float(booked[0, 0]), "mass_out": float(booked[1, 0]),
            "mass_balance": float(balance)}


def moving_ends(problem="drift", count=400, transport="lagrangian"):
    """A Riemann problem whose end states move, on [0, 1] with transmissive ends: Sod with
    a uniform drift 0.5 added to both sides ('drift'), or the symmetric expansion u = -+1
    with rho = 1, p = 0.4 ('expansion', Toro's test 2 at half speed). L1(rho) at t = 0.15."""
    if problem == "drift":
        ini = {"type": "riemann", "x0": 0.4, "left": {"rho": 1.0, "u": 0.5, "p": 1.0},
               "right": {"rho": 0.125, "u": 0.5, "p": 0.1}}
    else:
        ini = {"type": "riemann", "x0": 0.5, "left": {"rho": 1.0, "u": -1.0, "p": 0.4},
               "right": {"rho": 1.0, "u": 1.0, "p": 0.4}}
    case = {"name": f"moving_ends_{problem}", "title": "moving ends", "description": problem,
            "reference": "exact Riemann solution",
            "physics": {"dim": 1, "gamma": 1.4},
            "particles": {"bounds": [[0.0, 1.0]], "count": [count], "smoothing": "variable",
                          "h_over_dx": 1.0},
            "initial": ini,
            "scheme": {"name": "sph-ale", "transport": transport},
            "time": {"t_end": 0.15, "cfl": 0.4},
            "output": {"snapshots": 0, "history": False}}
    r = run_case(case, write=False)
    return {"problem": problem, "transport": transport, "l1_density": r.errors["density"],
            "fluid": int((r.state["kind"] == FLUID).sum()),
            "created": int(r.state["counts"][0]), "removed": int(r.state["counts"][1]),
            "drift": float(r.drift.max())}


def vortex_outlet(cells=100, element="quad", outlet="nonreflecting", relaxation=1.0, sigma=0.05,
                  length=10.0, every=0.1, radii=3.0, kind="fv"):
    """The subsonic channel (``channel_subsonic_fv``: M = 0.5 along x through [0, 10]^2, the
    Yee-Shu vortex of core radius 1 and strength beta = 5 leaving through x = 10) with
    ``cells`` per 10 units of ``element`` (quad | tri) and the outlet x = 10 ``outlet`` =
    'nonreflecting' (relaxation ``sigma``, L = 10) or 'characteristic' (relaxation kappa
    ``relaxation``); the inlet and the sides keep the case's characteristic far field.
    Amplitude A = p_inf - min p at t = 0; reflected pressure

        R = max |p - p_inf| / A over the cells with x < 10 and the sampled times (every
            ``every``) from t_leave, when the vortex centre is ``radii`` core radii past the
            outlet (x_c = 10 + radii; its own pressure there is ~exp(-radii^2) of A), to t_end.

    ``length`` = 20 runs the same flow on a domain twice as long, whose outlet the vortex
    does not reach before t_end: its R (the same window x < 10) is the floor of the
    measure, what the vortex itself leaves behind with no outlet (numerical dissipation
    and its tail). Also the balances initial - final - (boundary fluxes out) of mass and
    energy, relative to the initial totals. ``kind`` = 'sph_ale': the particle twin
    ``channel_subsonic_sph_ale`` with ``cells`` particles per 10 units (``element`` unused)."""
    from hybrid.studies.sph_ale import advance

    path = CASES / f"channel_subsonic_{kind}.toml"
    case = load_case(path)
    ini = case["initial"]
    u, x0, p_inf = ini["velocity"][0], ini["center"][0], ini["p"]
    t_leave = (10.0 + radii - x0) / u
    far = {"rho": ini["rho"], "velocity": ini["velocity"], "p": p_inf}
    xmax = ({"type": "nonreflecting", **far, "sigma": sigma, "length": 10.0}
            if outlet == "nonreflecting" else
            {"type": "characteristic", **far, "relaxation": relaxation})
    counts, bounds = [int(round(cells * length / 10.0)), cells], [[0.0, length], [0.0, 10.0]]
    over = ({"mesh.cells": counts, "mesh.bounds": bounds, "mesh.element": element} if kind == "fv"
            else {"particles.count": counts, "particles.bounds": bounds})
    over["boundary.xmax"] = xmax
    peaks = []

    def record(scheme, state, t):
        window = np.asarray(scheme.points(state))[:, 0] < 10.0
        if "kind" in state:
            window &= state["kind"] == FLUID
        p = scheme.primitive(state)[window, -1]
        peaks.append((t, float(np.abs(p - p_inf).max()), float(p.min())))

    t0 = time.perf_counter()
    scheme, state, t, steps, totals0, _ = advance(path, over, every=every, callback=record)
    wall = time.perf_counter() - t0
    A = p_inf - peaks[0][2]
    after = [d for tt, d, _ in peaks if tt >= t_leave * (1 - 1e-12)]
    end = scheme.totals(state)
    balance = [abs(totals0[v] - end[v] - state["outflow"][v]) / abs(totals0[v]) for v in (0, -1)]
    return {"kind": kind, "cells": cells, "element": element, "outlet": outlet, "length": length,
            "relaxation": relaxation if outlet == "characteristic" else sigma,
            "steps": steps, "t_leave": t_leave, "t_end": t, "amplitude": A,
            "reflected": max(after) / A, "reflected_at_end": after[-1] / A,
            "mass_balance": float(balance[0]), "energy_balance": float(balance[-1]),
            "wall_time": wall}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="the figures the default tests assert")
    ap.add_argument("--vortex", action="store_true",
                    help="only the vortex through the subsonic outlet, at 50^2 and 100^2 (cells, particles)")
    args = ap.parse_args(argv)
    if args.vortex:
        runs = [(f"nonreflecting {n} {el}", dict(cells=n, element=el))
                for el in ("quad", "tri") for n in (50, 100)]
        runs += [("nonreflecting sigma=0 100 quad", dict(sigma=0.0)),
                 ("characteristic kappa=1 100 quad", dict(outlet="characteristic")),
                 ("characteristic kappa=1 100 tri", dict(outlet="characteristic", element="tri")),
                 ("floor: twice as long, 100 quad", dict(length=20.0))]
        runs += [(f"particles nonreflecting {n}", dict(cells=n, kind="sph_ale")) for n in (50, 100)]
        runs += [(f"particles characteristic kappa=1 {n}", dict(cells=n, kind="sph_ale",
                                                               outlet="characteristic"))
                 for n in (50, 100)]
        runs += [("particles floor: twice as long, 50", dict(cells=50, kind="sph_ale", length=20.0))]
        for name, kw in runs:
            r = vortex_outlet(**kw)
            print(f"vortex_outlet {name}: reflected {r['reflected']:.4f} (at t_end "
                  f"{r['reflected_at_end']:.4f}), mass balance {r['mass_balance']:.1e}, "
                  f"{r['wall_time']:.1f} s")
        return
    out = {"piston": piston(), "noh": noh()}
    for w in ("ghost", "weak"):
        out[f"closed_box_{w}"] = closed_box(w)
    out["closed_box_3d"] = closed_box("ghost", steps=500, dim=3)
    out["rest_curved"] = rest_curved()
    out["channel_1d"] = channel(1)
    out["channel_2d"] = channel(2)
    out["vortex_outlet"] = vortex_outlet()
    for prob in ("drift", "expansion"):
        lag, eul = moving_ends(prob), moving_ends(prob, transport="eulerian")
        out[f"moving_ends_{prob}"] = {"lagrangian": lag, "eulerian": eul,
                                      "ratio": lag["l1_density"] / eul["l1_density"]}
    for k, v in out.items():
        if isinstance(v, dict):
            v = {a: b for a, b in v.items() if a != "counts"}
        print(k, json.dumps(v, default=float))


if __name__ == "__main__":
    main()
