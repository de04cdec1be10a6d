"""SPH-ALE validation figures: each function runs one study and returns its numbers;
``main`` prints them all.

    python -m hybrid.studies.sph_ale            # every figure (Sedov, Gresho, KH: minutes)
    python -m hybrid.studies.sph_ale --quick    # the fast set the default tests assert
    python -m hybrid.studies.sph_ale --kh-png kh.png   # also draw the KH growth curve
    python -m hybrid.studies.sph_ale --quick --sod-png notebooks/figures/sod_fv_sph_ale.png
    python -m hybrid.studies.sph_ale --kh --kh-png notebooks/figures/kh_growth.png
                                                # only KH, against McNally et al.'s reference

Errors follow docs/errors.md: L1 = sum_i w_i |f_i - f_exact(x_i)| / sum_i w_i over the active
particles in the physical bounds, observed orders from a least-squares fit of log L1
against log N (N particles per unit length). The FV comparison (``fv_comparison``) scores
both methods on each of §8's two measures, cell averages and point values, since the
particles' and FV's measures differ by over 10% on the same fields at Sod's discontinuities.
"""
from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

import hybrid
from hybrid.exact.sedov import energy_integral
from hybrid.run import build, run_case
from hybrid.time import get_integrator
from hybrid.io.cases import shipped_dir

CASES = shipped_dir("cases")

SOD = {"type": "riemann", "x0": 0.5, "left": {"rho": 1.0, "u": 0.0, "p": 1.0},
       "right": {"rho": 0.125, "u": 0.0, "p": 0.1}}


def observed_order(N, err) -> float:
    """Least-squares slope of -log(err) against log(N)."""
    return float(-np.polyfit(np.log(np.asarray(N, float)), np.log(np.asarray(err, float)), 1)[0])


def _case(dim, particles, initial, scheme, t_end, cfl=0.4, integrator="ssp_rk2", gamma=1.4,
          name="sph_ale_study"):
    return {"title": name, "description": "SPH-ALE study run (hybrid.studies.sph_ale)",
            "reference": "hybrid.studies.sph_ale", "name": name,
            "physics": {"dim": dim, "gamma": gamma},
            "particles": particles, "initial": initial,
            "scheme": {"name": "sph-ale", **scheme},
            "time": {"t_end": t_end, "cfl": cfl, "integrator": integrator},
            "output": {"snapshots": 0, "history": False}}


def advance(case, overrides=None, t_end=None, max_steps=None, every=None, callback=None):
    """Build a case (path or raw dict, plus overrides) and step it like ``run_case``
    (without output); ``callback(scheme, state, t)`` at t = 0 and every ``every`` time units.
    Returns (scheme, state, t, steps, totals0, absolute0)."""
    from hybrid.io.case import load_case
    from hybrid.run import kernel_threads

    case = load_case(case, overrides)
    law, scheme, state, exact = build(case)
    integ = get_integrator(case["time"]["integrator"])
    t_end = float(case["time"]["t_end"] if t_end is None else t_end)
    cfl = float(case["time"]["cfl"])
    totals0 = scheme.totals(state)
    absolute0 = np.abs(scheme.extensive(state)).sum(axis=0)
    t, steps = 0.0, 0
    marks = list(np.arange(every, t_end * (1 + 1e-12), every)) if every else []
    if callback is not None:
        callback(scheme, state, t)
    with kernel_threads(scheme.extensive(state).shape[0]):
        while t < t_end * (1 - 1e-14) and (max_steps is None or steps < max_steps):
            dt = min(scheme.max_dt(state, cfl), t_end - t)
            if marks and t + dt > marks[0]:
                dt = max(marks[0] - t, 1e-300)
            scheme.prepare_step(state, t, dt)
            state = integ(state, t, dt, scheme.rhs, scheme.after_stage)
            t += dt
            steps += 1
            state = scheme.between_steps(state, t)
            if marks and t >= marks[0] * (1 - 1e-12):
                marks.pop(0)
                if callback is not None:
                    callback(scheme, state, t)
    return scheme, state, t, steps, totals0, absolute0


def drift(scheme, state, totals0, absolute0) -> np.ndarray:
    """|T(t) + outflow - T(0)| / sum|w U| per conserved quantity (``hybrid.run``'s measure)."""
    scale = np.maximum(np.maximum(absolute0, np.abs(scheme.extensive(state)).sum(axis=0)), 1e-300)
    return np.abs(scheme.totals(state) + state.get("outflow", 0.0) - totals0) / scale


# --------------------------------------------------------------------------- Sod 1D

def sod(N=400, transport="lagrangian", limiter="minmod", h_over_dx=1.0, smoothing="variable",
        **scheme):
    """1D Sod, N particles uniform on [0, 1], t = 0.2; returns the run Result."""
    case = _case(1, {"bounds": [[0.0, 1.0]], "count": [N], "smoothing": smoothing,
                     "h_over_dx": h_over_dx}, SOD,
                 {"transport": transport, "limiter": limiter, **scheme}, 0.2)
    return run_case(case, write=False)


def sod_figures(quick=False):
    """Lagrangian L1 at 400 and the order over 200/400/800; Eulerian; the FV comparison."""
    out = {}
    Ns = [200, 400, 800]
    lag = [sod(N).errors["density"] for N in Ns]
    out["lagrangian"] = dict(zip(Ns, lag))
    out["lagrangian_order"] = observed_order(Ns, lag)
    out["lagrangian_h1.3"] = sod(400, h_over_dx=1.3).errors["density"]
    out["eulerian"] = sod(400, transport="eulerian", smoothing="constant",
                          h_over_dx=1.3).errors["density"]
    out["eulerian_h1.0"] = sod(400, transport="eulerian", smoothing="constant").errors["density"]
    out["eulerian_mc"] = sod(400, transport="eulerian", smoothing="constant",
                             limiter="mc").errors["density"]
    out["lagrangian_mc"] = sod(400, limiter="mc").errors["density"]
    # the sharpest Lagrangian set-up: particle-wise Barth-Jespersen, closed pair vectors,
    # integrated volumes (the set-up of the FV comparison)
    out["lagrangian_bj_closed"] = sod(400, limiter="barth_jespersen", correction="free_stream",
                                      volumes="integrated").errors["density"]
    out["fv"] = run_case(CASES / "sod_fv.toml", write=False,
                         overrides={"scheme.flux": "hllc"}).errors["density"]  # the pairs' flux
    out["case"] = run_case(CASES / "sod_sph_ale.toml", write=False).errors["density"]
    return out


#: the SPH-ALE set-ups of the FV comparison: the sharpest Lagrangian one (FV's limiter,
#: closed pair vectors, integrated volumes) and the Eulerian one (on a lattice with h = dx
#: the pair faces are FV's faces; the case's time integration, MUSCL-Hancock at CFL 0.8)
FV_COMPARISON = {
    "lagrangian": ({"limiter": "barth_jespersen", "correction": "free_stream",
                    "volumes": "integrated"}, {}),
    "eulerian": ({"transport": "eulerian", "limiter": "barth_jespersen"},
                 {"smoothing": "constant", "integrator": "hancock", "cfl": 0.8}),
}


def both_measures(result):
    """L1(density) of a 1D Sod run on both measures of docs/errors.md: against the exact
    averages over the cells ('cell_average', FV's measure; particle cells bounded by the
    pair midpoints) and against the exact values at the points ('point', the particles'
    measure; FV cells at their centroids)."""
    from hybrid.initial import get_initial
    from hybrid.schemes.base import weighted_l1

    case, sch, st = result.case, result.scheme, result.state
    exact = get_initial(case["initial"]["type"]).exact(case["initial"], sch.law)
    if case["scheme"]["name"] == "fv":
        W = sch.cell_primitives(st)
        point = weighted_l1(W, exact(sch.mesh.centroids, result.time), sch.volumes, 1)
        return {"cell_average": result.errors["density"], "point": point["density"]}
    return {"cell_average": sch.cell_average_l1(st, exact, result.time)["density"],
            "point": result.errors["density"]}


def fv_comparison_runs(N=400):
    """The runs of ``fv_comparison``: name -> Result (FV first)."""
    runs = {"fv": run_case(CASES / "sod_fv.toml", write=False,
                           overrides={"mesh.cells": [N], "scheme.flux": "hllc"})}
    for name, (scheme, run) in FV_COMPARISON.items():
        run = dict(run)
        integ = {k: run.pop(k) for k in ("integrator", "cfl") if k in run}
        case = _case(1, {"bounds": [[0.0, 1.0]], "count": [N], "smoothing": "variable",
                         "h_over_dx": 1.0, **run}, SOD,
                     {"transport": "lagrangian", **scheme}, 0.2, **integ)
        runs[name] = run_case(case, write=False)
    return runs


def fv_comparison(N=400, runs=None):
    """Sod at N cells / N particles: FV (cases/sod_fv.toml at N cells, with the HLLC flux of
    the SPH-ALE pairs, so that the two discretisations are compared at one flux) and the SPH-ALE
    set-ups of ``FV_COMPARISON``, each on both measures, with the ratios to FV on the same
    measure (the target 1.2x) and on the mixed measure of §8 (particles at points, FV on
    cell averages)."""
    runs = fv_comparison_runs(N) if runs is None else runs
    fv = both_measures(runs["fv"])
    out = {"fv": fv}
    for name in FV_COMPARISON:
        e = both_measures(runs[name])
        e["ratio_cell_average"] = e["cell_average"] / fv["cell_average"]
        e["ratio_point"] = e["point"] / fv["point"]
        e["ratio_mixed"] = e["point"] / fv["cell_average"]
        out[name] = e
    return out


def plot_fv_comparison(runs, path):
    """Density of the ``fv_comparison_runs`` against the exact solution (top) and the
    error |rho - rho_exact(x)| of each (bottom, log), side by side on one x axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from hybrid.initial import get_initial

    fv = runs["fv"]
    exact = get_initial("riemann").exact(fv.case["initial"], fv.scheme.law)
    xe = np.linspace(0.0, 1.0, 2001)
    fig, axes = plt.subplots(2, 1, figsize=(7.0, 6.5), sharex=True,
                             gridspec_kw={"height_ratios": [3, 2]})
    axes[0].plot(xe, exact(xe[:, None], fv.time)[:, 0], "k-", lw=1.2, label="exact")
    cmp = fv_comparison(runs=runs)
    styles = {"fv": ("s", "FV, MUSCL-Hancock, Barth-Jespersen"),
              "lagrangian": ("o", "SPH-ALE Lagrangian"),
              "eulerian": ("^", "SPH-ALE Eulerian")}
    for name, r in runs.items():
        x = np.asarray(r.coords)[:, 0]
        rho = np.asarray(r.fields["density"])
        keep = (x >= 0.0) & (x <= 1.0)
        o = np.argsort(x[keep])
        x, rho = x[keep][o], rho[keep][o]
        e = cmp[name]
        marker, label = styles[name]
        label += f": L1 {e['cell_average']:.3g} (cell av.), {e['point']:.3g} (points)"
        axes[0].plot(x, rho, marker, ms=2.5, mfc="none", label=label)
        axes[1].semilogy(x, np.abs(rho - exact(x[:, None], r.time)[:, 0]) + 1e-12, marker, ms=2,
                         mfc="none")
    axes[0].set_ylabel("density")
    axes[0].set_title(f"Sod, t = {fv.time:g}, N = {len(runs['fv'].fields['density'])}: FV and "
                      f"SPH-ALE (HLLC), hybrid {hybrid.__version__}", fontsize=9)
    axes[0].legend(fontsize=7, loc="lower left")
    axes[1].set_ylabel("|rho - rho_exact(x)|")
    axes[1].set_ylim(1e-6, 1.0)
    axes[1].set_xlabel("x")
    axes[1].grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# --------------------------------------------------------------------------- acoustic wave

def sound_wave(N, dim=1, perturbation=0.0, transport="eulerian", limiter="minmod",
               h_over_dx=1.3, amplitude=1e-6, periods=1.0, seed=1, integrator="ssp_rk2",
               **scheme):
    """A linear acoustic wave (k = (1, .., 1)) through the periodic unit box, ``periods``
    periods; returns the Result (errors against the exact linear solution)."""
    k = [1.0] * dim
    c0 = math.sqrt(1.4)
    T = periods / (math.sqrt(dim) * c0)
    case = _case(dim, {"bounds": [[0.0, 1.0]] * dim, "count": [N] * dim,
                       "periodic": ["x", "y", "z"][:dim], "h_over_dx": h_over_dx,
                       "perturbation": perturbation, "seed": seed},
                 {"type": "sound_wave", "amplitude": amplitude, "wavenumber": k},
                 {"transport": transport, "limiter": limiter, **scheme}, T,
                 integrator=integrator)
    return run_case(case, write=False)


def wave_convergence(Ns, **kw):
    errs = [sound_wave(N, **kw).errors["density"] for N in Ns]
    return dict(zip(Ns, errs)), observed_order(Ns, errs)


def wave_figures(quick=False):
    out = {}
    out["1d_eulerian"] = wave_convergence([64, 128, 256], dim=1)
    out["1d_lagrangian"] = wave_convergence([64, 128, 256], dim=1, transport="lagrangian")
    out["1d_lagrangian_32"] = wave_convergence([32, 64, 128, 256], dim=1, transport="lagrangian")
    Ns2 = [16, 32, 64] if quick else [32, 64, 128]
    pert = dict(dim=2, perturbation=0.1, correction="free_stream")
    out["2d_perturbed_closed_mc"] = wave_convergence(Ns2, limiter="mc", **pert)
    out["2d_perturbed_closed_minmod"] = wave_convergence(Ns2, **pert)
    out["2d_lattice_minmod"] = wave_convergence(Ns2, dim=2)
    out["2d_perturbed_uncorrected"] = wave_convergence(Ns2[:2], dim=2, perturbation=0.1)
    if not quick:
        out["2d_perturbed_closed_mc_lagrangian_integrated"] = wave_convergence(
            Ns2, limiter="mc", transport="lagrangian", volumes="integrated", **pert)
    return out


# --------------------------------------------------------------------------- conservation

def conservation(transport="lagrangian", steps=1000, n=16, perturbation=0.2, **scheme):
    """Periodic 2D box (perturbed lattice, a shear flow with a density bump), ``steps`` steps:
    relative drift of mass, momentum, energy."""
    case = _case(2, {"bounds": [[0.0, 1.0], [0.0, 1.0]], "count": [n, n], "periodic": ["x", "y"],
                     "perturbation": perturbation, "seed": 3},
                 {"type": "kelvin_helmholtz", "amplitude": 0.05},
                 {"transport": transport, **scheme}, 1e9, gamma=5.0 / 3.0)
    scheme_, state, t, nsteps, T0, A0 = advance(case, max_steps=steps)
    return {"steps": nsteps, "t": t, "drift": drift(scheme_, state, T0, A0)}


# --------------------------------------------------------------------------- free stream

def free_stream(n=16, perturbation=0.0, transport="eulerian", steps=1000, velocity=(1.0, 0.5),
                **scheme):
    """Uniform flow (rho = 1, p = 1, v) through a periodic 2D cloud: max |v - v_inf| / |v_inf|
    after ``steps`` steps."""
    case = _case(2, {"bounds": [[0.0, 1.0], [0.0, 1.0]], "count": [n, n], "periodic": ["x", "y"],
                     "perturbation": perturbation, "seed": 5},
                 {"type": "uniform", "rho": 1.0, "p": 1.0, "velocity": list(velocity)},
                 {"transport": transport, **scheme}, 1e9)
    sch, state, t, nsteps, _, _ = advance(case, max_steps=steps)
    W = sch.primitive(state)[sch.active]
    v = np.asarray(velocity)
    dev = float(np.abs(W[:, 1:3] - v).max() / np.linalg.norm(v))
    return {"steps": nsteps, "t": t, "velocity_deviation": dev,
            "density_deviation": float(np.abs(W[:, 0] - 1.0).max())}


# --------------------------------------------------------------------------- Sedov

def shock_radius(scheme, state, nbins=200):
    """(R_peak, R_front, rho_max) of a run's active particles (``radial_front``)."""
    x = scheme.box.wrap(state["x"])[scheme.active]
    W = scheme.primitive(state)[scheme.active]
    w = scheme.weights(state)[scheme.active]
    return radial_front(np.linalg.norm(x, axis=1), W[:, 0], w, nbins)


def radial_front(rad, rho, w, nbins=200):
    """(R_peak, R_front, rho_max) of points at radii ``rad`` with densities ``rho`` and
    volumes ``w``: the radius of the maximum of the radially binned density (w-weighted means
    in nbins shells) and of its outer half-height crossing (rho_max + rho_ambient)/2, the
    middle of the smeared front."""
    edges = np.linspace(0.0, rad.max(), nbins + 1)
    k = np.clip(np.digitize(rad, edges) - 1, 0, nbins - 1)
    m = np.bincount(k, weights=w * rho, minlength=nbins)
    v = np.bincount(k, weights=w, minlength=nbins)
    filled = v > 0.0
    rc = 0.5 * (edges[1:] + edges[:-1])[filled]
    rho = m[filled] / v[filled]
    nb = rho.size
    i = int(np.argmax(rho))
    amb = float(np.median(rho[-max(nb // 10, 1):]))
    half = 0.5 * (rho[i] + amb)
    j = i
    while j + 1 < nb and rho[j + 1] > half:
        j += 1
    front = rc[j] + (half - rho[j]) * (rc[j + 1] - rc[j]) / (rho[j + 1] - rho[j])
    return float(rc[i]), float(front), float(rho[i])


def sedov(path=None, overrides=None, dim=2, keep=False):
    """Run a Sedov case; returns radii against R = (E t^2 / (alpha rho0))^(1/(d+2)) with E the
    deposited energy of the run (total energy minus the ambient internal energy), the L1
    errors against the exact self-similar solution at the points, and (``keep``) the
    scheme, state and case under "scheme", "state", "case"."""
    from hybrid.initial import get_initial
    from hybrid.io.case import load_case

    path = path or CASES / f"sedov_sph_ale_{dim}d.toml"
    case = load_case(path, overrides)
    sch, state, t, steps, T0, A0 = advance(path, overrides)
    ini, gamma = case["initial"], case["physics"]["gamma"]
    dim = case["physics"]["dim"]
    vol = float(np.prod(np.diff(np.asarray(case["particles"]["bounds"], float), axis=1)))
    E = float(T0[-1]) - ini["p"] / (gamma - 1.0) * vol
    R = (E * t * t / (energy_integral(gamma, dim) * ini["rho"])) ** (1.0 / (dim + 2))
    peak, front, rho_max = shock_radius(sch, state)
    exact = get_initial("sedov").exact(ini, sch.law)
    out = {"t": t, "steps": steps, "n": sch.n, "E": E, "R_exact": R, "R_peak": peak,
           "R_front": front, "front_error": front / R - 1.0, "peak_error": peak / R - 1.0,
           "rho_max": rho_max, "drift": drift(sch, state, T0, A0),
           "l1": sch.l1_errors(state, exact, t)}
    if keep:
        out.update(scheme=sch, state=state, case=case)
    return out


# --------------------------------------------------------------------------- planar Sod

def planar_sod():
    """cases/sod_sph_ale_2d.toml and _3d.toml: L1(density), the largest transverse velocity,
    and the 1D run with the same transport, smoothing and h/dx at 200 particles."""
    out = {}
    for name in ("sod_sph_ale_2d", "sod_sph_ale_3d"):
        r = run_case(CASES / f"{name}.toml", write=False)
        c = r.case
        ref = sod(200, transport=c["scheme"]["transport"]["type"],
                  smoothing=c["particles"]["smoothing"], h_over_dx=c["particles"]["h_over_dx"])
        out[name] = {"L1": r.errors["density"], "L1_1d": ref.errors["density"],
                     "transverse": float(np.abs(r.fields["velocity"][:, 1:]).max()),
                     "steps": r.steps}
    return out


# --------------------------------------------------------------------------- Gresho

def gresho(n, t_end=1.0, transport="eulerian", **scheme):
    case = _case(2, {"bounds": [[0.0, 1.0], [0.0, 1.0]], "count": [n, n], "periodic": ["x", "y"]},
                 {"type": "gresho"}, {"transport": transport, **scheme}, t_end)
    return run_case(case, write=False)


def gresho_figures(ns=(32, 64), **kw):
    errs = [gresho(n, **kw).errors["velocity"] for n in ns]
    return dict(zip(ns, errs)), observed_order(ns, errs)


# --------------------------------------------------------------------------- Kelvin-Helmholtz

def kh_mode_amplitude(scheme, state):
    """McNally et al. (2012) eqs. (6)-(9): M = 2 sqrt((sum s_i w_i / sum d_i w_i)^2 +
    (sum c_i w_i / sum d_i w_i)^2), s, c = v_y sin, cos(4 pi x) e^(-4 pi |y - y_k|), d =
    e^(-4 pi |y - y_k|), y_k = 1/4 (y < 1/2) or 3/4, w_i the particle volumes."""
    x = scheme.box.wrap(state["x"])
    W = scheme.primitive(state)
    w = scheme.weights(state)
    y = x[:, 1]
    yk = np.where(y < 0.5, 0.25, 0.75)
    d = np.exp(-4.0 * np.pi * np.abs(y - yk))
    s = W[:, 2] * np.sin(4.0 * np.pi * x[:, 0]) * d
    c = W[:, 2] * np.cos(4.0 * np.pi * x[:, 0]) * d
    D = (d * w).sum()
    return float(2.0 * math.hypot((s * w).sum() / D, (c * w).sum() / D))


def kelvin_helmholtz(n=64, t_end=2.0, every=0.25, path=None, overrides=None):
    """Mode amplitude M(t) every ``every`` (cases/kelvin_helmholtz_sph_ale.toml with
    count = [n, n])."""
    path = path or CASES / "kelvin_helmholtz_sph_ale.toml"
    ov = {"particles.count": [n, n], "time.t_end": t_end}
    ov.update(overrides or {})
    curve = []

    def record(scheme, state, t):
        curve.append((round(float(t), 6), kh_mode_amplitude(scheme, state)))

    sch, state, t, steps, T0, A0 = advance(path, ov, every=every, callback=record)
    return {"n": n, "steps": steps, "curve": curve, "drift": drift(sch, state, T0, A0)}


KH_REFERENCE = "mcnally2012_kh.csv"   # in hybrid/studies/data (shipped as package data)
KH_TIMES = (0.5, 1.0, 1.5)            # comparison times; the reference ends at t = 1.5
KH_WINDOW = (0.5, 1.5)                # fit window of the growth rate (the reference grows
                                      # only after its t < 0.5 transient dip)


def kh_reference(path=None):
    """McNally, Lyra & Passy (2012) reference mode amplitude: the authors' file
    khmode_rev0.txt (www.colinmcnally.ca/khcomp), stored as hybrid/studies/data/
    mcnally2012_kh.csv (source and checksum in its header). Returns arrays ``t``, ``M`` and
    ``gci`` (the GCI uncertainty of M), t = 0 ... 1.5 every 0.02, M(0) = 0.01, same
    normalisation as ``kh_mode_amplitude``."""
    if path is None:
        from importlib.resources import files

        text = files("hybrid.studies").joinpath("data", KH_REFERENCE).read_text()
    else:
        text = Path(path).read_text()
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    header = [h.strip() for h in lines[0].split(",")]
    data = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])
    return {name: data[:, i] for i, name in enumerate(header)}


def _log_interp(t, tp, fp):
    """Log-linear interpolation of a positive curve; NaN outside [tp[0], tp[-1]]."""
    t = np.asarray(t, float)
    out = np.exp(np.interp(t, tp, np.log(fp)))
    span = (t >= tp[0] - 1e-9) & (t <= tp[-1] + 1e-9)
    return np.where(span, out, np.nan)


def growth_rate(t, M, window=KH_WINDOW) -> float:
    """Least-squares slope of ln M(t) over ``window`` (an e-folding rate, 1/time)."""
    t, M = np.asarray(t, float), np.asarray(M, float)
    sel = (t >= window[0] - 1e-9) & (t <= window[1] + 1e-9)
    return float(np.polyfit(t[sel], np.log(M[sel]), 1)[0])


def kh_compare(curve, times=KH_TIMES, window=KH_WINDOW, ref=None):
    """Figure of merit against McNally et al.'s reference: our M and theirs at ``times``
    (log-linear interpolation in both curves; NaN past the reference's t = 1.5), their ratio,
    and the growth rate fitted to ln M over ``window`` for both curves (ours on its own
    samples, theirs on its 0.02 grid)."""
    ref = kh_reference() if ref is None else ref
    t, M = np.array(curve, float).T
    ours = _log_interp(times, t, M)
    theirs = _log_interp(times, ref["t"], ref["M"])
    return {"t": np.asarray(times, float), "M": ours, "M_ref": theirs, "ratio": ours / theirs,
            "rate": growth_rate(t, M, window), "rate_ref": growth_rate(ref["t"], ref["M"], window),
            "window": window}


def plot_kh(curves, path=None, reference=True):
    """M(t) of each run (``curves``: label -> [(t, M)]) on a log axis, with McNally et al.'s
    reference (``reference=True``) and, below, the ratio of each run to it (t <= 1.5).
    Saved to ``path`` if given; returns the Figure otherwise."""
    from matplotlib.figure import Figure

    ref = kh_reference() if reference else None
    if ref is None:
        fig = Figure(figsize=(5.5, 3.8), layout="constrained")
        axes = [fig.subplots()]
    else:
        fig = Figure(figsize=(5.8, 6.2), layout="constrained")
        axes = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [2, 1]})
        axes[0].semilogy(ref["t"], ref["M"], "k-", lw=2, zorder=1,
                         label="McNally et al. 2012 reference")
    ax = axes[0]
    for label, curve in curves.items():
        t, M = np.array(curve).T
        line, = ax.semilogy(t, M, "o-", ms=3, label=label)
        if ref is not None:
            keep = t <= ref["t"][-1] + 1e-9
            axes[1].plot(t[keep], M[keep] / _log_interp(t[keep], ref["t"], ref["M"]), "o-",
                         ms=3, color=line.get_color())
    ax.set_ylabel("mode amplitude M")
    ax.set_title(f"Kelvin-Helmholtz (McNally et al. 2012), SPH-ALE, hybrid {hybrid.__version__}",
                 fontsize="medium")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    if ref is not None:
        axes[1].axhline(1.0, color="k", lw=1)
        axes[1].set_ylabel("M / M_ref")
        axes[1].set_ylim(0.0, 1.3)
        axes[1].grid(alpha=0.3)
    axes[-1].set_xlabel("t")
    if path is None:
        return fig
    fig.savefig(path, dpi=120)
    return Path(path)


def kh_figures(ns=(64, 128), every=0.05, png=""):
    """KH runs at ``ns`` particles per side, each compared with the reference
    (``kh_compare``); draws ``png`` if given."""
    out = {}
    for n in ns:
        r = kelvin_helmholtz(n, every=every)
        r["compare"] = kh_compare(r["curve"])
        out[n] = r
    if png:
        Path(png).parent.mkdir(parents=True, exist_ok=True)
        plot_kh({f"SPH-ALE {n}^2": r["curve"] for n, r in out.items()}, png)
    return out


def _kh_table(kh):
    rows = []
    for n, r in kh.items():
        c = r["compare"]
        for t, m, mr, q in zip(c["t"], c["M"], c["M_ref"], c["ratio"]):
            rows.append(f"   {n:>4}^2  t = {t:.2f}  M = {m:.4e}  M_ref = {mr:.4e}  M/M_ref = {q:.3f}")
        lo, hi = c["window"]
        rows.append(f"   {n:>4}^2  growth rate of ln M over {lo:g} <= t <= {hi:g}: {c['rate']:.3f}"
                    f" (reference {c['rate_ref']:.3f}, ratio {c['rate'] / c['rate_ref']:.3f});"
                    f" {r['steps']} steps, max drift {r['drift'].max():.1e}")
    return "\n".join(rows)


# --------------------------------------------------------------------------- main

def _fmt(v):
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, np.ndarray):
        return "[" + ", ".join(f"{x:.2e}" for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k}: {_fmt(x)}" for k, x in v.items()) + "}"
    if isinstance(v, tuple):
        return "(" + ", ".join(_fmt(x) for x in v) + ")"
    return str(v)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="only the fast figures")
    ap.add_argument("--kh", action="store_true",
                    help="only the KH growth curves against McNally et al.'s reference")
    ap.add_argument("--kh-n", type=int, nargs="+", default=[64, 128],
                    help="KH resolutions, particles per side (default: 64 128)")
    ap.add_argument("--kh-every", type=float, default=0.05,
                    help="KH sampling interval of M(t) (default: 0.05)")
    ap.add_argument("--kh-png", default="", help="draw the KH growth curves into this PNG")
    ap.add_argument("--sod-png", default="",
                    help="draw the Sod FV / SPH-ALE comparison (N = 400) into this PNG")
    args = ap.parse_args(argv)

    def show(title, res, t0):
        print(f"== {title} ({time.perf_counter() - t0:.0f} s)", flush=True)
        items = res.items() if isinstance(res, dict) else [("", res)]
        for k, v in items:
            print(f"   {k}: {_fmt(v)}", flush=True)

    def kh_section():
        t0 = time.perf_counter()
        kh = kh_figures(tuple(args.kh_n), every=args.kh_every, png=args.kh_png)
        print(f"== Kelvin-Helmholtz mode amplitude M(t) against McNally et al. (2012)'s "
              f"reference ({time.perf_counter() - t0:.0f} s)", flush=True)
        print(_kh_table(kh), flush=True)
        for n, r in kh.items():
            print(f"   {n}^2 curve (t: M): " + ", ".join(f"{t:g}: {m:.4e}" for t, m in r["curve"]),
                  flush=True)
        if args.kh_png:
            print(f"   figure: {args.kh_png}")

    if args.kh:
        kh_section()
        return
    t0 = time.perf_counter()
    show("Sod 1D, t = 0.2, L1(density)", sod_figures(args.quick), t0)
    t0 = time.perf_counter()
    runs = fv_comparison_runs(400)
    show("Sod 1D, N = 400: SPH-ALE against FV on both measures", fv_comparison(runs=runs), t0)
    if args.sod_png:
        plot_fv_comparison(runs, args.sod_png)
        print(f"   figure: {args.sod_png}")
    t0 = time.perf_counter()
    show("acoustic wave, one period, L1(density) and observed order", wave_figures(args.quick), t0)
    t0 = time.perf_counter()
    cons = {tr: conservation(tr) for tr in ("lagrangian", "regularized")}
    cons["regularized_closed_integrated"] = conservation("regularized", correction="free_stream",
                                                         volumes="integrated")
    show("conservation, periodic 2D, 1000 steps: drift (mass, momentum x, y, energy)", cons, t0)
    t0 = time.perf_counter()
    fs = {"eulerian_lattice": free_stream(),
          "eulerian_disordered": free_stream(perturbation=0.2),
          "eulerian_disordered_closed": free_stream(perturbation=0.2, correction="free_stream"),
          "lagrangian_disordered": free_stream(perturbation=0.2, transport="lagrangian"),
          "lagrangian_disordered_closed_integrated": free_stream(
              perturbation=0.2, transport="lagrangian", correction="free_stream",
              volumes="integrated")}
    show("free stream, 1000 steps: max |v - v_inf| / |v_inf|", fs, t0)
    if args.quick:
        return
    t0 = time.perf_counter()
    show("Sedov 2D (cases/sedov_sph_ale_2d.toml), t = 1", sedov(dim=2), t0)
    t0 = time.perf_counter()
    show("planar Sod 2D/3D against 1D at the same spacing (200 per unit length)", planar_sod(), t0)
    t0 = time.perf_counter()
    show("Gresho vortex, t = 1, L1(velocity) and order", {
        tr: gresho_figures(transport=tr) for tr in ("eulerian", "lagrangian")}, t0)
    kh_section()


if __name__ == "__main__":
    main()
