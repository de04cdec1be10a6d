"""The validation set and its report: ``hybrid validate [--quick]``.

Every figure of the README's validation table, and every shipped case with an exact or
reference solution, is a *check*: a number measured by a *study* (one function of
``hybrid.studies``, run once however many checks read it) against a threshold recorded in
``CHECKS`` with its source:

* ``target``      a target the project set itself (the figure it promised), with its value;
* ``published``   a published figure (Kamm & Timmes's Sedov constants, McNally et al.'s
                  Kelvin-Helmholtz reference, the paper's findings);
* ``exact``       an exact property (conservation to round-off, free-stream preservation,
                  an identity of two schemes);
* ``reproduces``  a figure printed in the README that has no external target: the check is
                  that the code still gives it (to the stated relative tolerance).

``run_validation`` runs the studies the selection needs, writes ``report.md`` (the checks
by capability, measured against threshold, the wall and CPU time of every study, figures)
and ``results.json`` (the same numbers), and returns the results; the CLI exits 1 when a threshold is missed or a study fails.
``--quick`` runs the studies marked quick (the set .ci/run always runs); the full set adds
the long ones (the full-period vortex on 151750 triangles, Kelvin-Helmholtz at 128^2, ...).
Timings (benchmarks) are reported by ``hybrid bench``, never checked here.
"""
from __future__ import annotations

import math
import os
import signal
import threading
import time
import traceback
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

import hybrid

SECTIONS = ("Exact solutions", "Finite volumes", "Particle schemes (SPH)", "SPH-ALE",
            "Hybrid FV / particles", "Shipped cases")


@dataclass(frozen=True)
class Check:
    """One recorded threshold: ``value(study result) op limit``."""

    section: str
    what: str
    study: str
    key: str                 # key of the study's result dict
    op: str                  # "<=", ">=", "<", ">", "~" (limit = (value, rel. tolerance))
    limit: object
    source: str              # "target: ...", "published: ...", "exact: ...", "reproduces: README"

    def passes(self, value) -> bool:
        if value is None or not np.all(np.isfinite(np.asarray(value, float))):
            return False
        v = float(value)
        if self.op == "~":
            ref, rel = self.limit
            return abs(v - ref) <= rel * abs(ref)
        return {"<=": v <= self.limit, ">=": v >= self.limit, "<": v < self.limit,
                ">": v > self.limit}[self.op]

    def digits(self) -> int:
        """Significant digits that show the value at the check's precision."""
        if self.op == "~":
            return int(np.clip(math.ceil(-math.log10(self.limit[1])) + 1, 3, 8))
        return 3

    def show(self, value) -> str:
        if value is None:
            return "not measured"
        return f"{float(value):.{self.digits()}g}"

    def threshold(self) -> str:
        if self.op == "~":
            ref, rel = self.limit
            return f"{ref:.{self.digits()}g} +- {100 * rel:g}%"
        return f"{self.op} {self.limit:.3g}"


@dataclass
class Study:
    name: str
    func: Callable        # (ctx) -> dict of values
    quick: bool
    what: str


@dataclass
class Context:
    """What a study may use: the report folder (figures go there)."""

    out_dir: Path
    figures: list = field(default_factory=list)   # (caption, file name)

    def figure(self, caption: str, name: str, fig) -> None:
        """Save ``fig`` (a Figure, or a function drawing into a path) as ``name``."""
        path = self.out_dir / name
        if hasattr(fig, "savefig"):
            fig.savefig(path, dpi=100)
        else:
            fig(path)
        self.figures.append((caption, name))


# ----------------------------------------------------------------------------- studies

def _exact_sedov(ctx):
    from hybrid.exact.sedov import energy_integral, swept_mass_integral

    return {"alpha_3d": energy_integral(1.4, 3), "alpha_2d": energy_integral(1.4, 2),
            "alpha_1d_half": energy_integral(1.4, 1) / 2.0,
            "mass_2d": 2.0 * swept_mass_integral(1.4, 2)}


def _fv_sod(ctx):
    from hybrid import plot
    from hybrid.studies import fv

    d = fv.sod_convergence()
    out = {}
    for lim, v in d.items():
        k = v["cells"].index(400)
        for f in ("density", "velocity", "pressure"):
            out[f"{lim}_{f}"] = v[f][k]
        out[f"{lim}_order"] = v["order"]["density"]
    out["bj_vs_mc"] = float(np.max(np.abs(np.asarray(d["barth_jespersen"]["density"])
                                          / np.asarray(d["mc"]["density"]) - 1.0)))
    ctx.figure("Sod, finite volumes: L1(rho) against N, per limiter", "fv_sod_convergence.png",
               plot.convergence({k: (v["cells"], v["density"]) for k, v in d.items()},
                                title="Sod, FV (MUSCL-Hancock, adaptive flux)"))
    return out


def _fv_riemann(ctx):
    from hybrid.studies import fv

    d = fv.riemann_convergence()
    out = {}
    for name in ("lax", "toro123"):
        v = d[name]
        k = v["cells"].index(400)
        for f in ("density", "velocity", "pressure"):
            out[f"{name}_{f}"] = v[f][k]
        out[f"{name}_order"] = v["order"]["density"]
    t = d["toro123"]
    mins = np.asarray(t["min_density"])
    out["toro123_min_density_positive"] = float(mins.min())
    for f in ("density", "pressure"):
        out[f"toro123_{f}_decreases"] = float(np.all(np.diff(t[f]) < 0))
    out["toro123_pressure_order"] = t["order"]["pressure"]
    # reported: the minimum density against the exact star density 0.02185 (it undershoots)
    out["toro123_min_density_over_star"] = float(mins[list(t["cells"]).index(400)] / t["star_density"])
    return out


def _fv_planar_2d(ctx):
    from hybrid.studies import fv

    d = fv.planar_sod(2, compare_edges=False)
    return {"ratio": d["ratio"], "density": d["density"], "transverse_over_axial":
            d["mean_v_perp"] / d["velocity_axial"], "quadrature": d["quadrature_volume_error"]}


def _fv_planar_3d(ctx):
    from hybrid.studies import fv

    d = fv.planar_sod(3, compare_edges=False)
    return {"ratio": d["ratio"], "density": d["density"], "transverse_over_axial":
            d["mean_v_perp"] / d["velocity_axial"], "drift": max(d["drift"])}


def _fv_hllc(ctx):
    """The README's figures in parentheses, with the other flux than the shipped case's: HLLC
    for 1D Sod, Lax and Toro 123 at N = 400, Sod at N = 1600 and the triangle tube (the
    shipped cases use the adaptive flux); the adaptive flux for the tetrahedra (shipped with
    HLLC). Each planar tube against 1D runs at the same N with the same flux."""
    from hybrid.studies import fv

    H = {"scheme.flux": "hllc"}
    out = {"sod_minmod_density": fv.sod_1d(400, limiter="minmod", **H)["density"]}
    for name, case in (("sod", "sod_fv"), ("lax", "lax_fv"), ("toro123", "toro123_fv")):
        r = fv.sod_1d(400, case=case, **H)
        for f in ("density", "velocity", "pressure"):
            out[f"{name}_{f}"] = r[f]
    out["sod_1600_density"] = fv.sod_1d(1600, **H)["density"]
    for dim, flux in ((2, "hllc"), (3, "adaptive")):
        d = fv.planar_sod(dim, compare_edges=False, overrides={"scheme.flux": flux})
        out[f"planar_{dim}d_{flux}_density"] = d["density"]
        out[f"planar_{dim}d_{flux}_density_1d"] = d["density_1d"]
        out[f"planar_{dim}d_{flux}_ratio"] = d["ratio"]
    return out


def _fv_vortex_short(ctx):
    from hybrid.studies import fv

    d = fv.vortex_convergence(levels=(0, 1, 2), t_end=2.0, integrator="hancock")
    return {"order": d["order"]["density"], "monotone": float(np.all(np.diff(d["density"]) < 0))}


def _fv_vortex_period(ctx):
    from hybrid import plot
    from hybrid.studies import fv

    d = fv.vortex_convergence(levels=(1, 2, 3), t_end=10.0)
    ctx.figure("Isentropic vortex, one period, levels 1-3: L1 against N", "fv_vortex.png",
               plot.convergence({f: (d["N"], d[f]) for f in ("density", "velocity", "pressure")},
                                title="isentropic vortex, t = 10, SSP-RK3", ylabel="L1"))
    return {f"order_{f}": d["order"][f] for f in ("density", "velocity", "pressure")}


def _fv_drift(ctx):
    from hybrid.studies import fv

    d = fv.periodic_drift(level=0, steps=1000)
    return {"drift": max(d["drift"].values()), "steps": d["steps"]}


def _sph_findings(ctx):
    from matplotlib.figure import Figure

    from hybrid.studies import sph

    out = {}
    const, var = sph.rarefaction(pairs=(("sph-conservative", "constant"), ("sph-weak", "variable")))
    out["fan_gain"] = const["fan_density"] / var["fan_density"]
    for dim in (1, 2):
        out[f"cons_drift_{dim}d"] = max(max(sph.conservation(dim, s, h)["drift"])
                                        for s, h in (("sph-conservative", "constant"),
                                                     ("sph-weak", "variable")))
        out[f"gather_drift_{dim}d"] = max(sph.conservation(dim, "sph-monaghan", "variable")["drift"][1:])
    rows = sph.ratio_sweep()
    ren = {r["dx_over_h"]: r["plateau"] for r in rows if r["scheme"] == "sph-renormalized"}
    weak = {r["dx_over_h"]: r["plateau"] for r in rows if r["scheme"] == "sph-weak"}
    out["fig3_renormalized_max"] = max(ren.values())
    out["fig3_standard_0.5"] = weak[0.5]
    out["fig3_standard_1.666"] = weak[1.666]
    out["fig3_renormalized_1.666"] = ren[1.666]
    fig = Figure(figsize=(5.5, 3.8), layout="constrained")
    ax = fig.subplots()
    ax.semilogy(list(weak), list(weak.values()), "s-", label="standard (sph-weak)")
    ax.semilogy(list(ren), list(ren.values()), "o-", label="renormalized")
    ax.set_xlabel("dx / h")
    ax.set_ylabel("plateau error (mean relative error of p, u)")
    ax.set_title(f"Fig. 3 of the paper: Sod, 400 particles, variable h, t = 0.2\n"
                 f"sph-weak vs sph-renormalized, hybrid {hybrid.__version__}", fontsize="medium")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    ctx.figure("The paper's Fig. 3: plateau error of Sod against dx/h", "sph_fig3.png", fig)
    return out


#: the README's particle Sod table (400 particles, h = 1.3 dx): L1 rho, u, p
SPH_SOD_TABLE = {
    ("sph-monaghan", "constant"): (4.77e-2, 9.40e-2, 5.15e-2),
    ("sph-vila", "constant"): (4.77e-2, 9.28e-2, 5.12e-2),
    ("sph-conservative", "constant"): (4.74e-2, 9.46e-2, 5.11e-2),
    ("sph-weak", "variable"): (4.44e-3, 8.00e-3, 5.12e-3),
    ("sph-renormalized", "variable"): (2.75e-3, 3.80e-3, 3.35e-3),
}


def _sph_sod_table(ctx):
    from hybrid.studies import sph

    out = {}
    for (scheme, smoothing) in SPH_SOD_TABLE:
        r = sph.sod("sod_sph", **{"scheme.name": scheme, "particles.smoothing": smoothing})
        for f in ("density", "velocity", "pressure"):
            out[f"{scheme}_{f}"] = r.errors[f]
    return out


def _sph_neighbours(ctx):
    from hybrid.studies import sph

    iso_cfg = {**sph.RENORMALIZED_2D, "scheme.kernel_shape": "isotropic"}
    std, ren, iso = sph.neighbours_2d((sph.STANDARD_2D, sph.RENORMALIZED_2D, iso_cfg))
    return {"ratio": ren["density"] / std["density"], "ren_neighbours": ren["neighbours_initial"],
            "std_neighbours": std["neighbours_initial"], "transverse": ren["transverse"],
            "ren_density": ren["density"], "std_density": std["density"],
            "iso_density": iso["density"], "iso_over_std": iso["density"] / std["density"]}


def _sph_stability(ctx):
    from hybrid.studies import sph

    base = sph.lattice_growth(1.0)
    iso = sph.lattice_growth(1 / 2.1, {"scheme.kernel_shape": "isotropic"})
    lag = sph.lattice_growth(1 / 2.1)
    return {"iso_over_lattice": iso["growth"] / base["growth"],
            "lag_over_lattice": lag["growth"] / base["growth"], "iso_B": iso["B_max"],
            "lag_B": lag["B_max"], "lattice_growth": base["growth"]}


def _ale_sod(ctx):
    from hybrid import plot
    from hybrid.studies import sph_ale as S

    Ns = [200, 400, 800]
    lag = [S.sod(N).errors["density"] for N in Ns]
    out = {"lagrangian_400": lag[1], "order": S.observed_order(Ns, lag),
           "eulerian_400": S.sod(400, transport="eulerian", smoothing="constant",
                                 h_over_dx=1.3).errors["density"]}
    for N in (200, 400, 800):
        runs = S.fv_comparison_runs(N)
        cmp = S.fv_comparison(N, runs=runs)
        for name in ("lagrangian", "eulerian"):
            for m in ("cell_average", "point", "mixed"):
                out[f"{name}_{m}_{N}"] = cmp[name][f"ratio_{m}"]
        if N == 400:
            out["fv_point_over_average"] = cmp["fv"]["point"] / cmp["fv"]["cell_average"]
            ctx.figure("Sod at N = 400: density of FV and SPH-ALE (Lagrangian, Eulerian) against "
                       "the exact solution, and their errors", "sod_fv_sph_ale.png",
                       lambda path, runs=runs: S.plot_fv_comparison(runs, path))
    ctx.figure("Sod, SPH-ALE Lagrangian: L1(rho) against N", "ale_sod_convergence.png",
               plot.convergence({"SPH-ALE Lagrangian": (Ns, lag)}, title="Sod, SPH-ALE"))
    return out


def _ale_waves(ctx):
    from hybrid.studies import sph_ale as S

    out = {}
    out["1d_lagrangian"] = S.wave_convergence([64, 128, 256], dim=1, transport="lagrangian")[1]
    out["1d_eulerian"] = S.wave_convergence([64, 128, 256], dim=1)[1]
    pert = dict(dim=2, perturbation=0.1, correction="free_stream")
    out["2d_mc"] = S.wave_convergence([32, 64, 128], limiter="mc", **pert)[1]
    out["2d_minmod"] = S.wave_convergence([32, 64, 128], **pert)[1]
    return out


def _ale_conservation(ctx):
    from hybrid.studies import sph_ale as S

    out = {f"drift_{tr}": float(S.conservation(tr)["drift"].max())
           for tr in ("lagrangian", "regularized")}
    out["drift_closed_integrated"] = float(S.conservation("regularized", correction="free_stream",
                                                          volumes="integrated")["drift"].max())
    out["fs_lattice"] = S.free_stream()["velocity_deviation"]
    out["fs_disordered"] = S.free_stream(perturbation=0.2)["velocity_deviation"]
    out["fs_closed"] = S.free_stream(perturbation=0.2, correction="free_stream")["velocity_deviation"]
    return out


def _ale_sedov(ctx):
    from hybrid import plot
    from hybrid.studies import sph_ale as S

    d = S.sedov(dim=2, keep=True)
    ctx.figure("Sedov-Taylor blast, SPH-ALE 2D, t = 1: radial profiles against the exact solution",
               "sedov_radial.png", plot.radial(plot.from_state(d["scheme"], d["state"], d["t"], d["case"])))
    return {"front_error": d["front_error"], "drift": float(d["drift"].max()),
            "l1_density": d["l1"]["density"]}


def _ale_kh(ctx, quick: bool):
    from hybrid.studies import sph_ale as S

    out, curves = {}, {}
    for n in ((64,) if quick else (64, 128)):
        r = S.kelvin_helmholtz(n, t_end=2.0 if n == 64 else 1.5, every=0.05)
        c = S.kh_compare(r["curve"])
        M = dict(r["curve"])
        curves[f"SPH-ALE {n}^2"] = r["curve"]
        for tt, q in zip(c["t"], c["ratio"]):
            out[f"ratio_{n}_{tt:g}"] = float(q)
        out[f"rate_{n}"] = c["rate"]
        out[f"drift_{n}"] = float(r["drift"].max())
        if n == 64:
            out["growth_64"] = M[2.0] / M[0.5]
    if not quick:
        out["closer_at_every_time"] = float(all(
            abs(math.log(out[f"ratio_128_{t:g}"])) < abs(math.log(out[f"ratio_64_{t:g}"]))
            for t in S.KH_TIMES))
        out["rate_closer"] = float(abs(out["rate_128"] - 2.66) < abs(out["rate_64"] - 2.66))
    ctx.figure("Kelvin-Helmholtz mode amplitude against McNally et al. (2012)", "kh_growth.png",
               S.plot_kh(curves))
    return out


def _ale_planar(ctx):
    from hybrid.run import run_case
    from hybrid.studies import sph_ale as S

    out = {}
    for name in ("sod_sph_ale_2d", "sod_sph_ale_3d"):
        r = run_case(S.CASES / f"{name}.toml", write=False)
        c = r.case
        ref = S.sod(200, transport=c["scheme"]["transport"]["type"],
                    smoothing=c["particles"]["smoothing"], h_over_dx=c["particles"]["h_over_dx"])
        out[f"{name}_ratio"] = r.errors["density"] / ref.errors["density"]
        out[f"{name}_transverse"] = float(np.abs(r.fields["velocity"][:, 1:]).max())
        out[f"{name}_drift"] = float(r.drift.max())
    return out


def _ale_gresho(ctx):
    from hybrid.studies import sph_ale as S

    return {"order": S.gresho_figures((32, 64))[1]}


#: shipped cases with an exact solution that the quick set runs in full (the others are
#: run by the full set)
QUICK_CASES = ("sod_fv", "lax_fv", "toro123_fv", "sod_sph", "sod_sph_equal_mass", "sod_sph_ale",
               "soundwave_sph_ale", "sod_fv_2d")
#: shipped cases that a study runs as shipped (its drift is checked there): not run twice
RUN_BY_STUDIES = {"sod_fv_3d": "fv_planar_3d", "sod_sph_ale_2d": "ale_planar",
                  "sod_sph_ale_3d": "ale_planar", "sedov_sph_ale_2d": "ale_sedov",
                  "sedov_hybrid_2d": "hybrid_sedov"}


def _hybrid(ctx):
    """The hybrid scheme: Sod across the interface at three positions, cells on either side
    (one measure: exact cell averages), against pure FV and pure SPH-ALE at the same spacing;
    periodic conservation and free stream across the interfaces, 1D and 2D; a figure of the
    Sod run with the interface at 0.5."""
    from hybrid import plot
    from hybrid.run import run_case
    from hybrid.studies import hybrid as H

    out = {}
    for pos in (0.3, 0.5, 0.7):
        for cells in ("left", "right"):
            r = H.sod(pos, cells)
            key = f"sod_{pos}_{cells}"
            out[f"{key}_l1"] = r["l1"]["hybrid"]
            out[f"{key}_ratio"] = r["ratio"]
            out[f"{key}_drift"] = r["drift"]
    out["sod_fv_l1"], out["sod_sph_ale_l1"] = r["l1"]["fv"], r["l1"]["sph_ale"]
    for dim in (1, 2):
        out[f"conservation_{dim}d"] = H.conservation(dim)["max_drift"]
        out[f"free_stream_{dim}d"] = H.free_stream(dim)["max_deviation"]
    out["free_stream_2d_perturbed"] = H.free_stream(2, 0.2, steps=1000,
                                                    limiter="barth_jespersen")["max_deviation"]
    out["free_stream_2d_perturbed_mc"] = H.free_stream(2, 0.2, steps=1000)["max_deviation"]
    fv_raw, sph_raw = H.pure_cases(H._raw("sod_hybrid"))
    runs = [run_case(H._raw("sod_hybrid"), write=False), run_case(fv_raw, write=False),
            run_case(sph_raw, write=False)]
    ctx.figure("Sod across the interface at x = 0.5 (cells left, particles right; dotted: the "
               "interface) against pure FV and pure SPH-ALE at the same spacing",
               "sod_hybrid.png", plot.profiles(runs, fields=("density", "velocity", "pressure"),
                                               xlim=(0.4, 0.9)))
    return out


def _hybrid_sedov(ctx):
    """The Sedov blast from a particle core into triangles (sedov_hybrid_2d as shipped, dx =
    0.025, t = 1): front radius and its angular variation, the interface jump, the drift;
    figures of the run (map and radial profiles)."""
    from hybrid import plot
    from hybrid.run import run_case
    from hybrid.studies import hybrid as H

    h = run_case(H.sedov_raw(1.0), write=False)
    m = {**H.sedov_measures(h.scheme, h.state, h.time, h.case),
         **H.interface_jump(h.scheme, h.state, h.time, h.case)}
    out = {k: v for k, v in m.items() if k != "sectors"}
    out["front_error_abs"] = abs(m["front_error"])
    out["drift"] = float(h.drift.max())
    fr = plot.from_result(h).wrapped([-1.5, -1.5], [1.5, 1.5])
    ctx.figure("Sedov blast from a particle core (|x| < 0.5; dotted: the interfaces) into "
               "triangles, dx = 0.025, t = 1: density", "sedov_hybrid_map.png",
               plot.maps(fr, fields=("density",)))
    ctx.figure("The same run: radial profiles against the exact Sedov-Taylor solution",
               "sedov_hybrid_radial.png", plot.radial(fr))
    return out


def _fv_cylinder(ctx):
    """The Mach 3 cylinder (cylinder_mach3_fv) at R/10, R/20, R/40 to t = 40 R/U: the bow
    shock's stand-off on the stagnation line, its Richardson limit, the change of the
    finest run's stand-off over its last 5 R/U."""
    from hybrid.studies import cylinder as C

    out = C.study((10, 20, 40))
    out.pop("fv")
    out["fv_limit_vs_billig_abs"] = abs(out["fv_limit_vs_billig"])
    out["fv_finest_vs_billig_abs"] = abs(out["fv_finest_vs_billig"])
    return out


def _fv_step(ctx):
    """The Mach 3 forward-facing step (step_mach3_fv) at 1/80 and 1/160 to t = 4: the triple
    point and the reflected shocks on the step and the top wall against the FV run at 1/320,
    in units of each run's spacing; the density pictures one above the other."""
    from hybrid.studies import step as S

    fields = []
    out = S.study(levels=(80, 160), fields=fields)
    ctx.figure("Mach 3 step at t = 4, finite volumes at 1/80 and 1/160: density",
               "step.png", lambda path: S.plot(fields, path))
    return out


def _cases(ctx, quick: bool):
    """Every shipped case with an exact solution, run to its end: its L1 errors and its
    conservation drift (conservative schemes: <= 1e-12)."""
    from hybrid.initial import has_exact
    from hybrid.io.case import load_case
    from hybrid.run import run_case
    from hybrid.studies.fv import CASES

    out = {}
    for p in sorted(CASES.glob("*.toml")):
        case = load_case(p)
        if not has_exact(case):
            continue
        if (quick and p.stem not in QUICK_CASES) or (not quick and p.stem in RUN_BY_STUDIES):
            continue
        r = run_case(p, write=False)
        out[f"{p.stem}_l1"] = r.errors["density"]
        out[f"{p.stem}_drift"] = float(r.drift.max()) if r.scheme.CONSERVATIVE else 0.0
    return out


STUDIES = {s.name: s for s in (
    Study("exact_sedov", _exact_sedov, True, "Sedov-Taylor energy integral"),
    Study("fv_sod", _fv_sod, True, "FV Sod, 4 limiters + first order, N = 200/400/800"),
    Study("fv_riemann", _fv_riemann, True, "FV Lax and Toro 123, N = 200/400/800"),
    Study("fv_planar_2d", _fv_planar_2d, True, "FV planar Sod on 9372 triangles vs 1D"),
    Study("fv_planar_3d", _fv_planar_3d, True, "FV planar Sod on 47962 tetrahedra vs 1D"),
    Study("fv_hllc", _fv_hllc, True, "FV with the HLLC flux alone: Sod, Lax, Toro 123, planar tubes"),
    Study("fv_vortex_short", _fv_vortex_short, True, "FV isentropic vortex, levels 0-2, t = 2"),
    Study("fv_vortex_period", _fv_vortex_period, False, "FV isentropic vortex, levels 1-3, t = 10"),
    Study("fv_drift", _fv_drift, True, "FV periodic unstructured, 1000 steps"),
    Study("fv_cylinder", _fv_cylinder, False, "FV Mach 3 cylinder stand-off, R/10, R/20, R/40, t = 40 R/U"),
    Study("fv_step", _fv_step, False, "FV Mach 3 step, 1/80 and 1/160, t = 4, against 1/320"),
    Study("sph_findings", _sph_findings, True, "SPH: variable h, conservation, Fig. 3"),
    Study("sph_sod_table", _sph_sod_table, True, "SPH Sod table, 5 schemes"),
    Study("sph_neighbours", _sph_neighbours, True, "SPH 2D planar Sod, 8 (flow-carried and isotropic "
          "kernels) vs 24 neighbours"),
    Study("sph_stability", _sph_stability, True, "SPH linear stability of deformed lattices"),
    Study("ale_sod", _ale_sod, True, "SPH-ALE Sod, order, FV comparison at 200/400/800"),
    Study("ale_waves", _ale_waves, True, "SPH-ALE acoustic waves, 1D 64-256, 2D 32-128"),
    Study("ale_conservation", _ale_conservation, True, "SPH-ALE conservation and free stream"),
    Study("ale_sedov", _ale_sedov, False, "SPH-ALE Sedov 2D, 120^2, t = 1"),
    Study("ale_kh", lambda ctx: _ale_kh(ctx, True), True, "SPH-ALE Kelvin-Helmholtz 64^2, t = 2"),
    Study("ale_kh_full", lambda ctx: _ale_kh(ctx, False), False,
          "SPH-ALE Kelvin-Helmholtz 64^2 and 128^2"),
    Study("ale_planar", _ale_planar, False, "SPH-ALE planar Sod 2D / 3D vs 1D"),
    Study("ale_gresho", _ale_gresho, False, "SPH-ALE Gresho vortex 32^2 / 64^2"),
    Study("hybrid", _hybrid, True, "hybrid Sod across the interface, conservation, free stream"),
    Study("hybrid_sedov", _hybrid_sedov, True, "hybrid Sedov from a particle core, 40 x 120 "
          "particles + 19200 triangles, t = 1"),
    Study("cases", lambda ctx: _cases(ctx, True), True, "shipped cases with an exact solution (1D, 2D tube)"),
    Study("cases_full", lambda ctx: _cases(ctx, False), False, "every shipped case with an exact solution"),
)}

T = "target: "
P = "published: "
E = "exact: "
R = "reproduces: README figure"
EX, FV, SPH, ALE, HYB, CS = SECTIONS

#: every recorded threshold, by capability
CHECKS: tuple[Check, ...] = (
    # exact solutions
    Check(EX, "Sedov-Taylor alpha, spherical, gamma = 1.4", "exact_sedov", "alpha_3d", "~", (0.851072, 1e-6),
          P + "Kamm & Timmes 2007, E = 0.851072 puts the shock at r = 1, t = 1"),
    Check(EX, "Sedov-Taylor alpha, cylindrical", "exact_sedov", "alpha_2d", "~", (0.984041, 5e-5),
          P + "Kamm & Timmes 2007, Table 4 (5 reliable digits)"),
    Check(EX, "Sedov-Taylor alpha, planar (half line)", "exact_sedov", "alpha_1d_half", "~", (0.538548, 5e-4),
          P + "Kamm & Timmes 2007, Table 4 (4 digits: their planar quadrature)"),
    Check(EX, "Sedov swept mass d int G xi^(d-1), cylindrical", "exact_sedov", "mass_2d", "~", (1.0, 1e-9),
          E + "mass conservation of the similarity solution"),
    # finite volumes
    Check(FV, "Sod N=400 minmod: L1(rho)", "fv_sod", "minmod_density", "<=", 2.2e-3, T + "<= 2.2e-3"),
    Check(FV, "Sod N=400 Barth-Jespersen: L1(rho)", "fv_sod", "barth_jespersen_density", "<=", 1.2e-3,
          T + "<= 1.2e-3"),
    Check(FV, "Sod N=400 shipped case (Barth-Jespersen, adaptive flux): L1(rho) below PyClaw Roe + MC",
          "fv_sod", "barth_jespersen_density", "<=", 9.0e-4, T + "<= 9.0e-4 (the peer: 9.26e-4)"),
    Check(FV, "Sod N=400 Barth-Jespersen: L1(u)", "fv_sod", "barth_jespersen_velocity", "~", (1.230e-3, 0.01), R),
    Check(FV, "Sod N=400 Barth-Jespersen: L1(p)", "fv_sod", "barth_jespersen_pressure", "~", (4.595e-4, 0.01), R),
    Check(FV, "Sod: Barth-Jespersen = MC in 1D (max rel. difference, N = 200-800)", "fv_sod", "bj_vs_mc",
          "<=", 1e-10, E + "both limiters give the MC slope in 1D"),
    Check(FV, "Sod N=400 van Leer: L1(rho)", "fv_sod", "van_leer_density", "~", (1.058e-3, 0.01), R),
    Check(FV, "Sod N=400 first order: L1(rho)", "fv_sod", "first_order_density", "<=", 7.5e-3, T + "<= 7.5e-3"),
    *(Check(FV, f"Sod L1(rho) order N=200-800, {lim}", "fv_sod", f"{lim}_order", ">=", 0.75, T + ">= 0.75")
      for lim in ("minmod", "van_leer", "mc", "barth_jespersen")),
    *(Check(FV, f"Lax N=400: L1({f})", "fv_riemann", f"lax_{f}", "~", (v, 0.01), R)
      for f, v in (("density", 3.509e-3), ("velocity", 2.489e-3), ("pressure", 2.571e-3))),
    Check(FV, "Lax L1(rho) order N=200-800", "fv_riemann", "lax_order", ">=", 0.75,
          T + ">= 0.75 (the shock-tube order target)"),
    *(Check(FV, f"Toro 123 N=400: L1({f})", "fv_riemann", f"toro123_{f}", "~", (v, 0.01), R)
      for f, v in (("density", 1.684e-3), ("velocity", 5.040e-3), ("pressure", 6.552e-4))),
    *(Check(FV, f"Toro 123: L1({f}) decreases at every doubling of N", "fv_riemann",
            f"toro123_{f}_decreases", ">=", 1.0, E + "convergence to the exact solution")
      for f in ("density", "pressure")),
    Check(FV, "Toro 123: L1(p) order N=200-800", "fv_riemann", "toro123_pressure_order", ">=", 0.75,
          T + ">= 0.75 (the shock-tube order target)"),
    Check(FV, "Planar Sod, 9372 triangles: L1(rho) / 1D at the same N", "fv_planar_2d", "ratio", "<=", 1.5,
          T + "<= 1.5x"),
    Check(FV, "Planar Sod, 9372 triangles: L1(rho)", "fv_planar_2d", "density", "~", (1.44e-3, 0.01), R),
    Check(FV, "Planar Sod, triangles: mean |v_perp| / axial L1(u)", "fv_planar_2d", "transverse_over_axial",
          "<", 1.0, E + "the exact flow has no v_perp: below the scheme's own axial error"),
    Check(FV, "Planar Sod, 47962 tetrahedra: L1(rho) / 1D at the same N", "fv_planar_3d", "ratio", "<=", 1.5,
          T + "<= 1.5x"),
    Check(FV, "Planar Sod, 47962 tetrahedra: L1(rho)", "fv_planar_3d", "density", "~", (2.98e-3, 0.01), R),
    Check(FV, "Planar Sod, tetrahedra: mean |v_perp| / axial L1(u)", "fv_planar_3d", "transverse_over_axial",
          "<", 1.0, E + "the exact flow has no v_perp: below the scheme's own axial error"),
    Check(FV, "Planar Sod, tetrahedra: max drift", "fv_planar_3d", "drift", "<=", 1e-12,
          E + "conservation to round-off"),
    *(Check(FV, f"{name} N={N}, HLLC flux: L1({f})", "fv_hllc", key, "~", (v, 0.01), R)
      for name, N, f, key, v in (
          ("Sod, minmod,", 400, "rho", "sod_minmod_density", 1.81e-3),
          ("Sod, Barth-Jespersen,", 400, "rho", "sod_density", 1.14e-3),
          ("Sod, Barth-Jespersen,", 400, "u", "sod_velocity", 1.71e-3),
          ("Sod, Barth-Jespersen,", 400, "p", "sod_pressure", 7.43e-4),
          ("Sod, Barth-Jespersen,", 1600, "rho", "sod_1600_density", 3.33e-4),
          ("Lax", 400, "rho", "lax_density", 3.52e-3), ("Lax", 400, "u", "lax_velocity", 2.52e-3),
          ("Lax", 400, "p", "lax_pressure", 2.62e-3),
          ("Toro 123", 400, "rho", "toro123_density", 1.89e-3),
          ("Toro 123", 400, "u", "toro123_velocity", 1.50e-2),
          ("Toro 123", 400, "p", "toro123_pressure", 8.04e-4))),
    *(Check(FV, what, "fv_hllc", key, "~", (v, 0.01), R)
      for what, key, v in (
          ("Planar Sod, 9372 triangles, HLLC on both: L1(rho)", "planar_2d_hllc_density", 1.51e-3),
          ("Planar Sod, HLLC on both: 1D L1(rho) at the same N", "planar_2d_hllc_density_1d", 1.42e-3),
          ("Planar Sod, 47962 tetrahedra, adaptive flux on both: L1(rho)", "planar_3d_adaptive_density",
           2.97e-3),
          ("Planar Sod, adaptive flux on both: 1D L1(rho) at the same N", "planar_3d_adaptive_density_1d",
           1.71e-3),
          ("Planar Sod, tetrahedra, adaptive flux on both: ratio to 1D", "planar_3d_adaptive_ratio", 1.73))),
    Check(FV, "Isentropic vortex L0-L2, t=2: L1(rho) order", "fv_vortex_short", "order", ">=", 1.8, T + ">= 1.8"),
    *(Check(FV, f"Isentropic vortex one period, L1-L3, SSP-RK3: L1({f}) order", "fv_vortex_period",
            f"order_{f}", ">=", 1.8, T + ">= 1.8") for f in ("density", "velocity", "pressure")),
    Check(FV, "Periodic 2D unstructured, 1000 steps: max relative drift", "fv_drift", "drift", "<=", 1e-12,
          E + "conservation to round-off"),
    Check(FV, "Mach 3 cylinder (cylinder_mach3_fv, HLL), stand-off Delta / R: Richardson limit of R/10, R/20, R/40 against Billig's 0.649, abs(ratio - 1)",
          "fv_cylinder", "fv_limit_vs_billig_abs", "<=", 0.08, T + "within 8% of Billig's correlation"),
    Check(FV, "same, the R/40 run against Billig's 0.649, abs(ratio - 1)",
          "fv_cylinder", "fv_finest_vs_billig_abs", "<=", 0.08, T + "within 8% of Billig's correlation"),
    Check(FV, "same, R/40: change of the stand-off over the last 5 R/U (settled by t = 40 R/U)",
          "fv_cylinder", "fv_40_settling", "<=", 0.005, T + "steady: <= 0.005 R"),
    *(Check(FV, f"Mach 3 step (step_mach3_fv) at 1/{n}, t = 4: the reflected shocks on the step and the "
                "top wall, largest distance from the 1/320 run, in dx", "fv_step", f"fv_{n}_reflected_max_dx",
                "<=", 2.0, T + "within 2 dx") for n in (80, 160)),
    # particle schemes
    *(Check(SPH, f"Sod, {s} ({h} h): L1({f})", "sph_sod_table", f"{s}_{f}", "~", (v, 0.01), R)
      for (s, h), vals in SPH_SOD_TABLE.items() for f, v in zip(("density", "velocity", "pressure"), vals)),
    Check(SPH, "Variable h: fan L1(rho) gain over constant h", "sph_findings", "fan_gain", ">=", 5.0,
          T + ">= 5x (paper §2.4: constant h fails in the fan)"),
    *(Check(SPH, f"Conservative forms, {d}D, 1000 steps: max drift", "sph_findings", f"cons_drift_{d}d", "<=",
            1e-12, E + "conservation to round-off") for d in (1, 2)),
    *(Check(SPH, f"Naive gather form, variable h, {d}D: momentum/energy drift", "sph_findings",
            f"gather_drift_{d}d", ">", 1e-4, P + "paper §2.4: not conservative (2nd-order error)")
      for d in (1, 2)),
    Check(SPH, "Fig. 3: renormalized plateau error, every dx/h in 0.5-1.666", "sph_findings",
          "fig3_renormalized_max", "<=", 0.01, T + "<= 1% (paper §3.3: insensitive to dx/h)"),
    Check(SPH, "Fig. 3: standard plateau error at dx/h = 0.5", "sph_findings", "fig3_standard_0.5", "<=", 0.01,
          P + "paper §3.3: right near dx/h = 0.5"),
    Check(SPH, "Fig. 3: standard plateau error at dx/h = 1.666", "sph_findings", "fig3_standard_1.666", ">",
          0.05, P + "paper Fig. 3: wrong levels at 1.666"),
    Check(SPH, "2D planar Sod: renormalized (8 neighbours) / standard (24) L1(rho)", "sph_neighbours",
          "ratio", "<=", 1.2, T + "<= 1.2 (paper §3.3: 8 neighbours suffice)"),
    Check(SPH, "2D planar Sod: renormalized neighbours", "sph_neighbours", "ren_neighbours", "<=", 10.0,
          P + "paper §3.3: about 8"),
    *(Check(SPH, f"2D planar Sod: {name} L1(rho)", "sph_neighbours", key, "~", (v, 0.01), R)
      for name, key, v in (("renormalized, 8 neighbours,", "ren_density", 3.55e-3),
                           ("sph-weak, 24 neighbours,", "std_density", 4.03e-3))),
    Check(SPH, "2D planar Sod: renormalized, 8 neighbours, isotropic kernels: L1(rho)", "sph_neighbours",
          "iso_density", "~", (8.1e-3, 0.01), R),
    Check(SPH, "2D planar Sod: isotropic 8-neighbour / sph-weak (24) L1(rho)", "sph_neighbours",
          "iso_over_std", "~", (2.0, 0.01), R + " (the flow-carried ellipses: 0.88)"),
    Check(SPH, "2D planar Sod: sph-weak neighbours", "sph_neighbours", "std_neighbours", "~", (24.0, 0.01), R),
    Check(SPH, "2D planar Sod: renormalized max |v_y|", "sph_neighbours", "transverse", "<=", 1e-3,
          E + "planar flow (exact v_y = 0)"),
    Check(SPH, "Isotropic 8-neighbour kernel, lattice compressed 2.1x: growth / undeformed", "sph_stability",
          "iso_over_lattice", ">=", 5.0, E + "linearly unstable (vs the undeformed lattice)"),
    Check(SPH, "Lagrangian kernel shapes, same lattice: growth / undeformed", "sph_stability",
          "lag_over_lattice", "<=", 2.0, E + "as stable as the undeformed lattice (within 2x)"),
    # SPH-ALE
    Check(ALE, "Sod N=400 Lagrangian (shipped case): L1(rho)", "ale_sod", "lagrangian_400", "<=", 2.0e-3,
          T + "<= 2.0e-3"),
    Check(ALE, "Sod Lagrangian: observed order N=200-800", "ale_sod", "order", ">=", 0.8, T + ">= 0.8"),
    Check(ALE, "Sod N=400 Eulerian: L1(rho)", "ale_sod", "eulerian_400", "<=", 3.0e-3, T + "<= 3.0e-3"),
    *(Check(ALE, f"Sod N=400 Lagrangian / FV on {m.replace('_', ' ')}s", "ale_sod", f"lagrangian_{m}_400",
            "<=", 1.2, T + "<= 1.2x") for m in ("cell_average", "point")),
    *(Check(ALE, f"Sod N=400 Eulerian / FV on {m.replace('_', ' ')}s", "ale_sod", f"eulerian_{m}_400",
            "<=", 1.05, E + "on a lattice the Eulerian pair faces are FV's faces") for m in ("cell_average", "point")),
    *(Check(ALE, f"Sod N={N} Lagrangian / FV on {m.replace('_', ' ')}s", "ale_sod", f"lagrangian_{m}_{N}",
            "~", (v, 0.01), R) for N, m, v in ((200, "cell_average", 1.15), (200, "point", 1.19),
                                               (800, "cell_average", 1.12), (800, "point", 0.99))),
    *(Check(ALE, f"Sod N={N} {name} / FV, mixed measure", "ale_sod", f"{name}_mixed_{N}", "~", (v, 0.01), R)
      for N, name, v in ((400, "lagrangian", 1.24), (400, "eulerian", 1.15), (200, "eulerian", 1.09),
                         (800, "eulerian", 1.28))),
    Check(ALE, "Sod N=400: FV on points / FV on cell averages", "ale_sod", "fv_point_over_average", ">=", 1.1,
          E + "the two measures differ by over 10% at the discontinuities"),
    Check(ALE, "Acoustic wave 1D Lagrangian: order", "ale_waves", "1d_lagrangian", ">=", 1.8, T + ">= 1.8"),
    Check(ALE, "Acoustic wave 1D Eulerian: order", "ale_waves", "1d_eulerian", ">=", 1.8, T + ">= 1.8"),
    Check(ALE, "Acoustic wave 2D perturbed lattice, closure, MC, N=32-128: order", "ale_waves", "2d_mc",
          ">=", 1.6, T + ">= 1.6"),
    Check(ALE, "Acoustic wave 2D perturbed lattice, closure, minmod, N=32-128: order", "ale_waves",
          "2d_minmod", "~", (1.56, 0.01), R),
    *(Check(ALE, f"Periodic 2D, 1000 steps, {k.replace('drift_', '').replace('_', ' ')}: max drift",
            "ale_conservation", k, "<=", 1e-12, E + "conservation to round-off")
      for k in ("drift_lagrangian", "drift_regularized", "drift_closed_integrated")),
    Check(ALE, "Free stream 1000 steps, Eulerian lattice: max |v - v_inf| / |v_inf|", "ale_conservation",
          "fs_lattice", "<=", 1e-10, E + "sum_j A_ij = 0 on a lattice"),
    Check(ALE, "Free stream 1000 steps, disordered + closure", "ale_conservation", "fs_closed", "<=", 1e-10,
          E + "the closure makes sum_j A_ij = 0"),
    Check(ALE, "Free stream 1000 steps, disordered, no closure", "ale_conservation", "fs_disordered", ">",
          1e-3, E + "sum_j A_ij != 0: the closure is needed"),
    Check(ALE, "Sedov 2D, t=1: shock front radius error", "ale_sedov", "front_error", "<=", 0.02,
          T + "within 2% of R = (E t^2 / (alpha rho))^(1/4)"),
    Check(ALE, "Sedov 2D, t=1: shock front radius error (lower side)", "ale_sedov", "front_error", ">=", -0.02,
          T + "within 2%"),
    Check(ALE, "Sedov 2D: max drift", "ale_sedov", "drift", "<=", 1e-12, E + "conservation to round-off"),
    Check(ALE, "Kelvin-Helmholtz 64^2: M(2) / M(0.5)", "ale_kh", "growth_64", ">", 3.0, T + "grows"),
    Check(ALE, "Kelvin-Helmholtz 64^2: growth rate of ln M, 0.5 <= t <= 1.5", "ale_kh", "rate_64", "~",
          (1.33, 0.01), R + " (McNally et al.'s: 2.66)"),
    Check(ALE, "Kelvin-Helmholtz 64^2: drift", "ale_kh", "drift_64", "<=", 1e-12, E + "conservation to round-off"),
    *(Check(ALE, f"Kelvin-Helmholtz 64^2: M/M_ref at t = {t:g}", "ale_kh", f"ratio_64_{t:g}", "~", (v, 0.02),
            P + "McNally et al. 2012 reference; value " + R) for t, v in ((0.5, 0.791), (1.0, 0.434), (1.5, 0.223))),
    *(Check(ALE, f"Kelvin-Helmholtz 128^2: M/M_ref at t = {t:g}", "ale_kh_full", f"ratio_128_{t:g}", "~",
            (v, 0.02), P + "McNally et al. 2012 reference; value " + R)
      for t, v in ((0.5, 0.888), (1.0, 0.701), (1.5, 0.561))),
    Check(ALE, "Kelvin-Helmholtz: 128^2 closer to the reference than 64^2 at t = 0.5, 1, 1.5",
          "ale_kh_full", "closer_at_every_time", ">=", 1.0, P + "McNally et al. 2012: convergence towards it"),
    Check(ALE, "Kelvin-Helmholtz: 128^2 growth rate closer to the reference's 2.66", "ale_kh_full",
          "rate_closer", ">=", 1.0, P + "McNally et al. 2012"),
    *(Check(ALE, f"Planar Sod {n}: L1(rho) / 1D at 200 particles", "ale_planar", f"sod_sph_ale_{n}_ratio",
            "<=", 1.1, T + "<= 1.1x") for n in ("2d", "3d")),
    *(Check(ALE, f"Planar Sod {n}: max |v_perp|", "ale_planar", f"sod_sph_ale_{n}_transverse", "<", 1e-8,
            E + "planar flow on a lattice") for n in ("2d", "3d")),
    *(Check(ALE, f"Planar Sod {n}: max drift", "ale_planar", f"sod_sph_ale_{n}_drift", "<=", 1e-12,
            E + "conservation to round-off") for n in ("2d", "3d")),
    Check(ALE, "Gresho vortex, 32^2-64^2: L1(v) order", "ale_gresho", "order", ">", 1.0, T + "> 1"),
    # hybrid FV / particles
    *(Check(HYB, f"Sod N=400, interface at {pos}, cells {cells}: L1(rho) / max(FV, SPH-ALE)",
            "hybrid", f"sod_{pos}_{cells}_ratio", "<=", 1.1, T + "<= 1.1x the pure schemes")
      for pos in (0.3, 0.5, 0.7) for cells in ("left", "right")),
    *(Check(HYB, f"Sod, interface at {pos}, cells {cells}: max drift", "hybrid",
            f"sod_{pos}_{cells}_drift", "<=", 1e-12, E + "conservation to round-off")
      for pos in (0.3, 0.5, 0.7) for cells in ("left", "right")),
    *(Check(HYB, f"Periodic {d}D, 1000 steps across the interfaces: max drift", "hybrid",
            f"conservation_{d}d", "<=", 1e-12, E + "conservation to round-off") for d in (1, 2)),
    *(Check(HYB, f"Free stream {d}D, 1000 steps across the interfaces: max deviation", "hybrid",
            f"free_stream_{d}d", "<=", 1e-10, E + "a uniform flow stays uniform") for d in (1, 2)),
    Check(HYB, "Free stream 2D, particles perturbed by 0.2 spacings, Barth-Jespersen, 1000 steps: max deviation", "hybrid",
          "free_stream_2d_perturbed", "<=", 1e-10, E + "a uniform flow stays uniform"),
    Check(HYB, "same, MC (the shipped particle limiter): max deviation", "hybrid",
          "free_stream_2d_perturbed_mc", "<=", 1e-10, E + "a uniform flow stays uniform"),
    Check(HYB, "Sedov from a particle core into triangles (sedov_hybrid_2d), t = 1: abs(front radius / Sedov-Taylor - 1)",
          "hybrid_sedov", "front_error_abs", "<=", 0.02, T + "within 2% (Kamm & Timmes's alpha)"),
    Check(HYB, "same: angular variation of the front radius (16 sectors, max - min over the mean)",
          "hybrid_sedov", "angular_variation", "<=", 0.02, T + "<= 2%"),
    Check(HYB, "same: max drift", "hybrid_sedov", "drift", "<=", 1e-12, E + "conservation to round-off"),
)


def _case_checks(study: str, keys) -> list[Check]:
    """The drift of every shipped case run (its L1 errors are reported, not checked: they
    have no recorded target, and a check L1 >= 0 could not fail; a run stopped by the guard
    fails its study)."""
    out = []
    for k in keys:
        if k.endswith("_drift"):
            out.append(Check(CS, f"{k[:-6]}: max drift", study, k, "<=", 1e-12,
                             E + "conservation to round-off (conservative schemes)"))
    return out


# ----------------------------------------------------------------------------- running

@dataclass
class Outcome:
    check: Check
    value: object
    ok: bool


def _known(names) -> list[Study]:
    unknown = [n for n in names if n not in STUDIES]
    if unknown:
        from hybrid.errors import CaseError

        raise CaseError(f"validate: unknown study '{unknown[0]}'; choose from: {', '.join(STUDIES)}")
    return [STUDIES[n] for n in names]


def selection(quick: bool, only=None, also=None) -> list[Study]:
    """The studies of the quick or the full set (``only``: these names; ``also``: these
    added to the set, in the table's order)."""
    if only:
        return _known(only)
    extra = {s.name for s in _known(also or ())}
    if quick:
        return [s for s in STUDIES.values() if s.quick or s.name in extra]
    # the full set: every study, a _full variant replacing its quick twin
    return [s for s in STUDIES.values() if f"{s.name}_full" not in STUDIES]


def _stop_at_once(signum, frame):
    """SIGINT/SIGTERM during a validation: KeyboardInterrupt at once (a run inside a study
    would otherwise stop early and hand the study a truncated result)."""
    raise KeyboardInterrupt(f"{signal.Signals(signum).name} received")


_stop_at_once.stops_at_once = True


@contextmanager
def _signals_stop_validation():
    old = {}
    if threading.current_thread() is threading.main_thread():
        for s in (signal.SIGINT, signal.SIGTERM):
            old[s] = signal.signal(s, _stop_at_once)
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def default_jobs() -> int:
    """Worker processes of ``hybrid validate`` without ``--jobs``: one per core this process
    may run on (the quick set is a list of independent studies)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def run_validation(quick=False, out_dir="runs/validate", only=None, log=print, also=None,
                   jobs: int | None = None) -> dict:
    """Run the selected studies (in ``jobs`` worker processes when jobs > 1; default: one per
    core), evaluate every check they answer, write report.md. SIGINT or SIGTERM ends it at
    once (KeyboardInterrupt; the workers are terminated; no report is written)."""
    if jobs is None:
        jobs = default_jobs()
    if not (isinstance(jobs, int) and jobs >= 1):
        from hybrid.errors import CaseError

        raise CaseError(f"validate: --jobs {jobs}: expected a whole number >= 1")
    with _signals_stop_validation():
        return _run_validation(quick, out_dir, only, log, also, jobs)


def run_study(name: str, ctx: Context) -> tuple:
    """One study: (values or None, error or None, traceback text, (wall, CPU) seconds); a
    study that raises is a failed study, reported (its traceback in the log)."""
    w0, c0 = time.perf_counter(), time.process_time()
    try:
        values, error, tb = STUDIES[name].func(ctx), None, ""
    except Exception as e:
        values, error, tb = None, f"{type(e).__name__}: {' '.join(str(e).split())}", traceback.format_exc()
    return values, error, tb, (time.perf_counter() - w0, time.process_time() - c0)


def _worker_exit(signum, frame):
    """A worker of ``--jobs`` on SIGINT/SIGTERM: exit at once, silently (the parent, which
    got the signal too or sent it through Pool.terminate, reports the interruption)."""
    os._exit(128 + signum)


_worker_exit.stops_at_once = True  # a run's safe stop leaves it in place


def _worker_init(threads: int) -> None:
    """A worker of ``--jobs``: its share of the cores as numba threads (two workers that
    each ran every parallel kernel on all cores slowed some studies 12x), its signals."""
    from numba import set_num_threads

    set_num_threads(threads)
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, _worker_exit)


def _study_in_worker(name: str, out_dir: str) -> tuple:
    """``run_study`` in a worker process of ``--jobs``: its outcome and its figures."""
    ctx = Context(Path(out_dir))
    return (*run_study(name, ctx), ctx.figures)


def _run_studies(studies, ctx: Context, log, jobs: int) -> dict:
    """{name: run_study outcome} of every study: in turn, or in a pool of ``jobs`` spawned
    processes sharing the numba threads, the full set's long studies submitted first (the
    figures are listed in the table's order either way)."""
    outcomes = {}
    if jobs == 1 or len(studies) == 1:
        for s in studies:
            log(f"validate: {s.name} ({s.what}) ...")
            outcomes[s.name] = run_study(s.name, ctx)
            log(f"validate: {s.name} done in {outcomes[s.name][3][0]:.1f} s")
        return outcomes
    import multiprocessing

    from numba import get_num_threads

    order = [s for s in studies if not s.quick] + [s for s in studies if s.quick]
    done = lambda name: lambda r: log(f"validate: {name} done in {r[3][0]:.1f} s")  # noqa: E731
    workers = min(jobs, len(studies))
    threads = max(1, get_num_threads() // workers)
    log(f"validate: {len(studies)} studies in {workers} processes of {threads} numba "
        f"thread{'s' if threads > 1 else ''}: " + ", ".join(s.name for s in order))
    with multiprocessing.get_context("spawn").Pool(workers, _worker_init, (threads,)) as pool:
        pending = {s.name: pool.apply_async(_study_in_worker, (s.name, str(ctx.out_dir)),
                                            callback=done(s.name)) for s in order}
        figures = {}
        for s in studies:
            *outcomes[s.name], figures[s.name] = pending[s.name].get()
    for s in studies:
        ctx.figures.extend(figures[s.name])
    return outcomes


def _run_validation(quick, out_dir, only, log, also, jobs=1) -> dict:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    studies = selection(quick, only, also)
    ctx = Context(out_dir)
    results, timing, errors = {}, {}, {}
    w0 = time.perf_counter()
    for name, (values, error, tb, wall_cpu) in _run_studies(studies, ctx, log, jobs).items():
        if error is None:
            results[name] = values
        else:  # a failing study is a failed validation, reported
            errors[name] = error
            log(tb)
        timing[name] = wall_cpu
    total = (time.perf_counter() - w0, jobs)
    checks = list(CHECKS)
    for name in ("cases", "cases_full"):
        if name in results:
            checks += _case_checks(name, results[name])
    outcomes = []
    for c in checks:
        # a check reads its study, or the study's _full twin when that gives the same figure
        ran = [n for n in (c.study, f"{c.study}_full") if n in results and c.key in results[n]]
        if ran:
            v = results[ran[0]][c.key]
            outcomes.append(Outcome(c, v, c.passes(v)))
        elif c.study in errors or f"{c.study}_full" in errors or (c.study in results):
            outcomes.append(Outcome(c, None, False))  # failed, or the key is missing
    report = write_report(out_dir, quick, studies, outcomes, timing, errors, ctx.figures, results,
                          selected=bool(only), also=() if only else tuple(also or ()), total=total)
    return {"outcomes": outcomes, "errors": errors, "timing": timing, "report": report,
            "results": results, "passed": all(o.ok for o in outcomes) and not errors}


def write_report(out_dir: Path, quick, studies, outcomes, timing, errors, figures, results,
                 selected: bool = False, also=(), total=None) -> Path:
    from hybrid.report import fmt

    n_ok = sum(o.ok for o in outcomes)
    which = ("studies " + ", ".join(s.name for s in studies)) if selected else \
        f"{'quick' if quick else 'full'} set" + (f" + {', '.join(also)}" if also and quick else "")
    lines = [f"# hybrid {hybrid.__version__}: validation report ({which})", "",
             f"{n_ok} of {len(outcomes)} checks pass"
             + (f"; {len(errors)} studies failed: {', '.join(errors)}" if errors else "") + ".", "",
             "Sources: *target* = the figure the project set itself; *published* = a figure from "
             "the literature; *exact* = an exact property; *reproduces* = a README figure with no "
             "external target, checked to the stated tolerance.", ""]
    for section in SECTIONS:
        rows = [o for o in outcomes if o.check.section == section]
        if not rows:
            continue
        lines += [f"## {section}", "", "| check | measured | threshold | source | |", "|---|---|---|---|---|"]
        for o in rows:
            lines.append(f"| {o.check.what} | {o.check.show(o.value) if o.value is not None else 'failed'} | "
                         f"{o.check.threshold()} | {o.check.source} | {'pass' if o.ok else '**FAIL**'} |")
        lines.append("")
    read = {(o.check.study, o.check.key) for o in outcomes}
    extra = [(name, k, v) for name, res in results.items() for k, v in res.items()
             if (name, k) not in read and (name.removesuffix("_full"), k) not in read]
    if extra:
        lines += ["## Reported (not checked)", "", "| study | figure | value |", "|---|---|---|"]
        lines += [f"| {name} | {k} | {fmt(v, '.4g')} |" for name, k, v in extra]
        lines.append("")
    lines += ["## Studies", "", "| study | what | wall [s] | CPU [s] | |", "|---|---|---|---|---|"]
    for s in studies:
        w, c = timing.get(s.name, (float("nan"), float("nan")))
        lines.append(f"| {s.name} | {s.what} | {w:.1f} | {c:.1f} | "
                     f"{'**' + errors[s.name] + '**' if s.name in errors else 'ok'} |")
    lines.append("")
    if total is not None:
        lines += [f"All studies: {total[0]:.1f} s wall, {total[1]} process{'es' if total[1] > 1 else ''}.", ""]
    if figures:
        lines += ["## Figures", ""]
        for caption, name in figures:
            lines += [f"**{caption}**", "", f"![{caption}]({name})", ""]
    path = out_dir / "report.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    import json

    (out_dir / "results.json").write_text(json.dumps(
        {"version": hybrid.__version__, "quick": bool(quick), "timing": timing, "errors": errors,
         "results": {k: {kk: float(vv) for kk, vv in v.items()} for k, v in results.items()},
         "checks": [{"section": o.check.section, "what": o.check.what, "value": o.value,
                     "threshold": o.check.threshold(), "source": o.check.source, "ok": o.ok}
                    for o in outcomes]}, indent=1, default=float), encoding="utf-8")
    return path


def checked_list(result) -> str:
    """One line per check: PASS/FAIL, the figure, measured and threshold (the end of .ci/run)."""
    lines = []
    for o in result["outcomes"]:
        lines.append(f"{'PASS' if o.ok else 'FAIL'}  {o.check.section}: {o.check.what}: "
                     f"{o.check.show(o.value)} ({o.check.threshold()})")
    for name, err in result["errors"].items():
        lines.append(f"FAIL  study {name}: {err}")
    return "\n".join(lines)
