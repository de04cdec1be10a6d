"""Mach 3 flow past a cylinder: the bow shock's stand-off distance on the stagnation line,
finite volumes on three grids and their Richardson extrapolation, against Billig's
correlation Delta / R = 0.386 exp(4.67 / M^2) (0.649 at M = 3).

    python -m hybrid.studies.cylinder                  # FV at R/10, R/20, R/40
    python -m hybrid.studies.cylinder --levels 10 20   # coarser grids only
    python -m hybrid.studies.cylinder --particles 20   # also SPH-ALE at R/dx = 20

The runs are the shipped ``cylinder_mach3_fv`` / ``cylinder_mach3_sph_ale`` with the grid
spacing R / n (cells: ``mesh.cells = [2.5 n, 4 n]``; particles: ``particles.count``). The
stand-off is sampled every ``every`` time units, so that the report shows it has settled
(its change over the last 5 R/U)."""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from hybrid.io.case import load_case
from hybrid.io.cases import shipped_dir
from hybrid.particles.population import FLUID

CASES = shipped_dir("cases")

#: Delta / R at M = 3 (Billig 1967, cylinders): 0.649
BILLIG_M3 = 0.386 * float(np.exp(4.67 / 9.0))


def _free_stream(case):
    """(rho, speed, p) of the inflow side xmin: the stream the shock stands in."""
    inflow = case["boundary"]["xmin"]
    return float(inflow["rho"]), float(np.linalg.norm(inflow["velocity"])), float(inflow["p"])


def standoff(scheme, state, case, spacing, radius=1.0, center=(0.0, 0.0), band=None):
    """Shock stand-off distance Delta / R on the stagnation line: the points (cell centroids
    or fluid particles) within ``band`` (default 1.5 ``spacing``) of y = center_y upstream of
    the cylinder, binned along x by ``spacing``; the shock is the last upstream crossing of
    the mid-jump density (rho_inf + rho_2) / 2, rho_2 the normal-shock density at the free
    stream's Mach number (Rankine-Hugoniot), and Delta = (x_c - R) - x_shock."""
    W = scheme.primitive(state)
    x = np.asarray(scheme.points(state))[:, :2]
    if "kind" in state:
        fluid = state["kind"] == FLUID
        x, W = x[fluid], W[fluid]
    band = 1.5 * spacing if band is None else band
    xc, yc = center
    sel = (np.abs(x[:, 1] - yc) < band) & (x[:, 0] < xc - radius)
    xs, rho = x[sel, 0], W[sel, 0]
    g = case["physics"]["gamma"]
    rho_inf, speed, p_inf = _free_stream(case)
    M2 = speed * speed * rho_inf / (g * p_inf)
    rho2 = rho_inf * (g + 1) * M2 / ((g - 1) * M2 + 2)
    mid = 0.5 * (rho_inf + rho2)
    k = np.unique(np.floor((xs - xs.min()) / spacing).astype(np.int64), return_inverse=True)[1]
    count = np.bincount(k)
    xb = np.bincount(k, xs) / count
    rb = np.bincount(k, rho) / count
    up = np.flatnonzero((rb[:-1] < mid) & (rb[1:] >= mid))
    if up.size == 0:
        return float("nan")
    j = up[-1]
    xshock = xb[j] + (mid - rb[j]) * (xb[j + 1] - xb[j]) / (rb[j + 1] - rb[j])
    return float((xc - radius - xshock) / radius)


def run(kind="fv", n=20, t_end=None, every=None):
    """The shipped cylinder case of ``kind`` (fv | sph_ale) at spacing R / n, to t_end
    (default: the case's). Returns the final stand-off, its samples [(t U / R, Delta / R)],
    its change over the last 5 R/U, the point count, steps and wall time."""
    from hybrid.studies.sph_ale import advance

    path = CASES / f"cylinder_mach3_{kind}.toml"
    case = load_case(path)
    (x0, x1), (y0, y1) = case["mesh" if kind == "fv" else "particles"]["bounds"][:2]
    R = float(case["boundary"]["cylinder"]["radius"])
    speed = _free_stream(case)[1]
    cells = [int(round((x1 - x0) * n / R)), int(round((y1 - y0) * n / R))]
    over = {"mesh.cells": cells} if kind == "fv" else {"particles.count": cells}
    if t_end is not None:
        over["time.t_end"] = float(t_end)
    spacing = R / n
    every = float(every if every is not None else R / speed)
    samples = []

    def record(scheme, state, t):
        if t > 0:
            samples.append((t * speed / R, standoff(scheme, state, case, spacing, R)))

    t0 = time.perf_counter()
    scheme, state, t, steps, _, _ = advance(path, over, every=every, callback=record)
    wall = time.perf_counter() - t0
    tail = [d for tt, d in samples if tt >= samples[-1][0] - 5.0 * (1 + 1e-9)]
    points = int((state["kind"] == FLUID).sum()) if "kind" in state else scheme.extensive(state).shape[0]
    return {"kind": kind, "n": n, "standoff": samples[-1][1], "samples": samples,
            "settling": float(max(tail) - min(tail)), "t_over_R_U": t * speed / R,
            "points": points, "steps": steps, "wall_time": wall}


def richardson(coarse, medium, fine, ratio=2.0):
    """Richardson extrapolation of three values on grids refined by ``ratio``: the observed
    order p = log((coarse - medium) / (medium - fine)) / log(ratio) and the limit
    fine + (fine - medium) / (ratio^p - 1). (nan, nan) where the differences change sign
    (no monotone convergence to extrapolate)."""
    d1, d2 = coarse - medium, medium - fine
    if d1 * d2 <= 0.0:
        return float("nan"), float("nan")
    p = float(np.log(d1 / d2) / np.log(ratio))
    return float(fine + (fine - medium) / (ratio ** p - 1.0)), p


def study(levels=(10, 20, 40), particles=None, every=None):
    """FV at R / n for each n of ``levels`` (three: Richardson), optionally SPH-ALE at
    R / ``particles``: stand-offs, the grid-converged FV value (the Richardson limit where
    the three converge monotonically, else the finest, the grids agreeing to within the
    finest two's difference, reported as ``fv_uncertainty``), the ratios to Billig's
    correlation and of the particle run to the FV limit."""
    out = {"billig": BILLIG_M3}
    fv = [run("fv", n, every=every) for n in levels]
    out["fv"] = fv
    for r in fv:
        out[f"fv_{r['n']}"] = r["standoff"]
        out[f"fv_{r['n']}_settling"] = r["settling"]
    if len(fv) == 3:
        values = [r["standoff"] for r in fv]
        lim, p = richardson(*values)
        # no monotone convergence: the grids agree to within their spread, the limit is
        # taken as the finest value, its uncertainty the finest two's difference
        out["fv_extrapolated"] = bool(np.isfinite(lim))
        out["fv_limit"] = lim if np.isfinite(lim) else values[-1]
        out["fv_order"] = p
        out["fv_uncertainty"] = abs(values[-1] - out["fv_limit"]) + abs(values[-1] - values[-2])
        out["fv_limit_vs_billig"] = out["fv_limit"] / BILLIG_M3 - 1.0
    out["fv_finest_vs_billig"] = fv[-1]["standoff"] / BILLIG_M3 - 1.0
    if particles:
        sp = run("sph_ale", particles, every=every)
        out["sph_ale"] = sp
        out["sph_ale_standoff"] = sp["standoff"]
        out["sph_ale_vs_billig"] = sp["standoff"] / BILLIG_M3 - 1.0
        if np.isfinite(out.get("fv_limit", np.nan)):
            out["sph_ale_vs_fv_limit"] = sp["standoff"] / out["fv_limit"] - 1.0
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--levels", type=int, nargs="+", default=[10, 20, 40],
                    help="FV grids, spacing R / n (default 10 20 40)")
    ap.add_argument("--particles", type=int, default=None,
                    help="also the SPH-ALE case at particle spacing R / n")
    args = ap.parse_args(argv)
    out = study(tuple(args.levels), args.particles)
    for r in out.pop("fv") + ([out.pop("sph_ale")] if "sph_ale" in out else []):
        print(f"{r['kind']} R/{r['n']}: stand-off {r['standoff']:.4f} R at t = "
              f"{r['t_over_R_U']:.1f} R/U (change over the last 5 R/U {r['settling']:.4f}), "
              f"{r['points']} points, {r['steps']} steps, {r['wall_time']:.1f} s")
        print("  samples " + " ".join(f"{t:.0f}:{d:.4f}" for t, d in r["samples"][::5]))
    print(json.dumps(out, default=float, indent=1))


if __name__ == "__main__":
    main()
