"""Woodward & Colella's Mach 3 forward-facing step at t = 4: where the shocks are.

    python -m hybrid.studies.step                     # FV at 1/80 and 1/160 against the reference
    python -m hybrid.studies.step --particles 80      # also SPH-ALE at 1/80
    python -m hybrid.studies.step --reference --keep  # the FV reference at 1/320 (about 1 h, 2 threads)
    python -m hybrid.studies.step --plot step.png     # the density of every run, side by side

The runs are the shipped ``step_mach3_fv`` / ``step_mach3_sph_ale`` with the spacing 1/n
(``mesh.cells`` / ``particles.count`` = [3 n, n]). At t = 4 the bow shock ahead of the step
meets the top wall in a Mach reflection; the shock reflected from its triple point hits the
step's top near x = 1.3 and, reflected again, the top wall near x = 2.4. Three features
locate that pattern (``features``):

* the triple point (x, y): the corner of the shock front, where the nearly vertical Mach
  stem meets the inclined bow shock (the intersection of two straight lines fitted to the
  front's position row by row, the break chosen by least squares);
* ``step_x``: the reflected shock on the step's top (on the line y = 0.2 + 1/160);
* ``top_x``: the reflected shock on the top wall (on the line y = 1 - 1/160).

Every shock is located at mid-jump of the density. The reference is the FV case at 1/320,
whose features are stored in ``hybrid/studies/data/step_fv320.json`` (written by
``--reference``); the runs at 1/80 and 1/160 are compared with it in units of their own
spacing (the issue's target: within 2 dx)."""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from hybrid.io.cases import shipped_dir
from hybrid.particles.population import FLUID

CASES = shipped_dir("cases")
REFERENCE = Path(__file__).with_name("data") / "step_fv320.json"

STEP_TOP, TUNNEL_TOP, LENGTH = 0.2, 1.0, 3.0
#: the lines (y) on which the reflected shocks are read: the first row of 1/80 cells
#: above the step and below the top wall, for every spacing
STEP_LINE, TOP_LINE = STEP_TOP + 1.0 / 160.0, TUNNEL_TOP - 1.0 / 160.0
#: the rows of the shock front that the triple-point fit uses, and the sampling along x
FRONT_ROWS = np.arange(0.5, TOP_LINE + 1e-12, 1.0 / 160.0)
SAMPLE = 1.0 / 640.0
FEATURES = ("triple_x", "triple_y", "step_x", "top_x")


def _sampler(x, rho):
    """rho(x, y) linearly interpolated over the points' Delaunay triangulation."""
    from scipy.interpolate import LinearNDInterpolator

    return LinearNDInterpolator(np.asarray(x)[:, :2], np.asarray(rho))


def _crossing(xs, r, level):
    """The first x where the sampled r rises through ``level`` (linear between samples)."""
    j = int(np.flatnonzero(r >= level)[0])
    return float(xs[j - 1] + (level - r[j - 1]) * (xs[j] - xs[j - 1]) / (r[j] - r[j - 1]))


def front_position(f, y, rho_inf, window=0.075):
    """x of the shock front on the row y: the first rise of the density above 1.05 rho_inf,
    located at mid-jump between rho_inf and the largest density within ``window`` behind."""
    xs = np.arange(SAMPLE / 2, LENGTH, SAMPLE)
    r = f(xs, np.full_like(xs, y))
    up = np.flatnonzero(r > 1.05 * rho_inf)
    if up.size == 0:
        return float("nan")
    i = int(up[0])
    behind = r[i:i + int(round(window / SAMPLE))]
    return _crossing(xs, np.where(np.isfinite(r), r, -np.inf), 0.5 * (rho_inf + np.nanmax(behind)))


def reflected_shock(f, y, x_from, width=0.05):
    """x of the strongest compression on the line y beyond ``x_from``: the largest rise of the
    density between samples, located at mid-jump between the lowest density ``width`` before
    it and the highest ``width`` after it."""
    xs = np.arange(x_from, LENGTH - SAMPLE / 2, SAMPLE)
    r = f(xs, np.full_like(xs, y))
    r = np.where(np.isfinite(r), r, np.nan)
    rise = np.diff(r)
    k = int(np.nanargmax(rise))
    w = int(round(width / SAMPLE))
    a = max(0, k - w)
    j0 = a + int(np.nanargmin(r[a:k + 1]))
    level = 0.5 * (r[j0] + np.nanmax(r[k + 1:k + 1 + w]))
    return _crossing(xs[j0:], r[j0:], level)


def triple_point(ys, xf):
    """The corner of the front x = xf(y): two straight lines fitted (least squares) to the
    rows below and above a break, the break minimizing the total squared residual (at least
    4 rows on each side), and the point where the two lines cross."""
    ok = np.isfinite(xf)
    ys, xf = ys[ok], xf[ok]
    best = None
    for k in range(4, ys.size - 3):
        fits = [np.polyfit(ys[s], xf[s], 1, full=True) for s in (slice(0, k), slice(k, None))]
        sse = sum(float(fr[1][0]) if fr[1].size else 0.0 for fr in fits)
        if best is None or sse < best[0]:
            best = (sse, fits[0][0], fits[1][0])
    _, (a1, b1), (a2, b2) = best
    y = (b2 - b1) / (a1 - a2)
    return float(a1 * y + b1), float(y)


def features(x, rho, rho_inf=1.4):
    """The triple point (triple_x, triple_y), the reflected shock on the step (step_x) and on
    the top wall (top_x) of a density field on points x (cells' centroids or particles)."""
    f = _sampler(x, rho)
    xf = np.array([front_position(f, y, rho_inf) for y in FRONT_ROWS])
    tx, ty = triple_point(FRONT_ROWS, xf)
    return {"triple_x": tx, "triple_y": ty,
            "step_x": reflected_shock(f, STEP_LINE, 0.8),
            "top_x": reflected_shock(f, TOP_LINE, max(1.0, tx + 0.3))}


def run(kind="fv", n=80, t_end=None, keep=None):
    """The shipped step case of ``kind`` (fv | sph_ale) at spacing 1/n to t_end (default the
    case's 4): its features, point count, steps and wall time. ``keep``: an .npz path where
    the final points and densities are saved (for ``--plot``); the field itself is under
    ``"field"`` (kind, n, t, x, rho), for ``plot``."""
    from hybrid.studies.sph_ale import advance

    path = CASES / f"step_mach3_{kind}.toml"
    over = {("mesh.cells" if kind == "fv" else "particles.count"): [3 * n, n]}
    if t_end is not None:
        over["time.t_end"] = float(t_end)
    t0 = time.perf_counter()
    scheme, state, t, steps, _, _ = advance(path, over)
    wall = time.perf_counter() - t0
    x = np.asarray(scheme.points(state))[:, :2]
    rho = scheme.primitive(state)[:, 0]
    if "kind" in state:
        fluid = state["kind"] == FLUID
        x, rho = x[fluid], rho[fluid]
    field = {"kind": kind, "n": n, "t": float(t), "x": x, "rho": rho}
    if keep:
        np.savez(keep, **field)
    return {"kind": kind, "n": n, **features(x, rho), "points": int(x.shape[0]),
            "steps": steps, "t": t, "wall_time": wall, "field": field}


def compare(r, ref):
    """The differences of run r's features from the reference's, in units of r's spacing."""
    return {f"{k}_dx": (r[k] - ref[k]) * r["n"] for k in FEATURES}


def study(levels=(80, 160), particles=(), reference=None, fields=None):
    """FV at each spacing 1/n of ``levels`` and SPH-ALE at each of ``particles``, their
    features and the features' distances from the reference in dx; per run ``max_dx`` is
    the largest of them, ``triple_max_dx`` that of the triple point's two coordinates,
    ``reflected_max_dx`` that of the two reflected shocks. ``fields``: a list that receives every run's field (for ``plot``)."""
    ref = json.loads(Path(reference or REFERENCE).read_text())
    out = {f"reference_{k}": ref[k] for k in FEATURES}
    for kind, ns in (("fv", levels), ("sph_ale", particles)):
        for n in ns:
            r = run(kind, n)
            field = r.pop("field")
            if fields is not None:
                fields.append(field)
            d = compare(r, ref)
            out.update({f"{kind}_{n}_{k}": v for k, v in {**r, **d}.items()
                        if isinstance(v, (int, float))})
            out[f"{kind}_{n}_max_dx"] = max(abs(v) for v in d.values())
            out[f"{kind}_{n}_triple_max_dx"] = max(abs(d["triple_x_dx"]), abs(d["triple_y_dx"]))
            out[f"{kind}_{n}_reflected_max_dx"] = max(abs(d["step_x_dx"]), abs(d["top_x_dx"]))
    return out


def plot(fields, out):
    """The density of every run's field (``run(...)["field"]`` or a saved .npz path), one
    above the other, into the image ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.tri import Triangulation

    fig, axs = plt.subplots(len(fields), 1, figsize=(10, 3.6 * len(fields)), squeeze=False)
    levels = np.linspace(0.2, 6.5, 31)
    for ax, d in zip(axs[:, 0], fields):
        d = np.load(d) if isinstance(d, (str, Path)) else d
        x, rho = d["x"], d["rho"]
        tri = Triangulation(x[:, 0], x[:, 1])
        cx, cy = x[tri.triangles].mean(axis=1).T
        tri.set_mask((cx > 0.6) & (cy < STEP_TOP))  # no triangles across the step
        ax.tricontour(tri, rho, levels=levels, colors="k", linewidths=0.4)
        ax.fill_between([0.6, LENGTH], 0, STEP_TOP, color="0.6")
        ax.set_aspect("equal")
        ax.set_xlim(0, LENGTH)
        ax.set_ylim(0, TUNNEL_TOP)
        ax.set_title(f"{str(d['kind'])} 1/{int(d['n'])}, t = {float(d['t']):g}: density, 30 contours 0.2 to 6.5")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--levels", type=int, nargs="*", default=[80, 160], help="FV spacings 1/n")
    ap.add_argument("--particles", type=int, nargs="*", default=[], help="SPH-ALE spacings 1/n")
    ap.add_argument("--reference", action="store_true",
                    help=f"run the FV reference at 1/320 and write {REFERENCE.name}")
    ap.add_argument("--plot", default=None, help="also draw the densities into this PNG")
    ap.add_argument("--keep", action="store_true", help="save every run's field as step_KIND_N.npz")
    args = ap.parse_args(argv)

    def keep(kind, n):
        return f"step_{kind}_{n}.npz" if args.keep else None

    if args.reference:
        r = run("fv", 320, keep=keep("fv", 320))
        r.pop("field")
        REFERENCE.write_text(json.dumps(r, indent=1) + "\n")
        print(json.dumps(r, indent=1))
        return
    ref = json.loads(REFERENCE.read_text())
    fields = []
    for kind, ns in (("fv", args.levels), ("sph_ale", args.particles)):
        for n in ns:
            r = run(kind, n, keep=keep(kind, n))
            fields.append(r.pop("field"))
            d = compare(r, ref)
            print(f"{kind} 1/{n}: " + ", ".join(f"{k} {r[k]:.4f} ({d[k + '_dx']:+.2f} dx)"
                                                  for k in FEATURES)
                  + f"; {r['points']} points, {r['steps']} steps, {r['wall_time']:.0f} s", flush=True)
    print("reference FV 1/320: " + ", ".join(f"{k} {ref[k]:.4f}" for k in FEATURES))
    if args.plot:
        plot(fields, args.plot)


if __name__ == "__main__":
    main()
