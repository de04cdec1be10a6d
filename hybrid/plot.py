"""Figures of runs: run folders written by :class:`hybrid.io.output.RunWriter` or
:class:`hybrid.run.Result` objects (PNG, Agg, no screen; no pyplot state).

A *frame* is one snapshot of a run: its parts (cells and/or particles, the active particles
only: frozen buffers are dropped), time, provenance and exact solution. Every figure takes
frames, run folders or results (``as_frame``), returns the saved path when ``path`` is given
and the :class:`matplotlib.figure.Figure` otherwise (it displays in a notebook):

* ``profiles``      1D fields of several runs overlaid: cells as steps (scatter of centroids
                    for 2D/3D tubes), particles as markers, the exact solution as a line;
* ``maps``          2D fields, cells (their triangles) and particles (their own cells: each
                    pixel takes the value of the nearest particle, i.e. the Voronoi cells,
                    blank farther than 1.5 particle sizes from any) drawn together;

* ``slice``         a 3D field on the plane z = z_mid: cells cut with pyvista, particles as
                    the Voronoi cells of the particles near the plane;
* ``radial``        Sedov blasts: density, pressure and radial velocity against r, binned
                    means and the exact Sedov-Taylor solution;
* ``history``       the conserved totals and dt over time from ``history.csv``;
* ``time_series``   a field at every snapshot (1D: overlaid profiles coloured by time; 2D:
                    a row of maps);
* ``convergence``   L1 against N on log axes with the least-squares order.

The two regions of a hybrid run (its cells and its particles, the two parts of its
snapshots) are drawn on the same axes, the interface between them as a dotted line.

Titles carry the case title, scheme, flux, resolution, time and version. :func:`plot_run`
writes the figures that fit a run folder (``hybrid plot``).
"""
from __future__ import annotations

import math
import tomllib
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
from matplotlib import colormaps
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.tri import Triangulation

import hybrid
from hybrid.errors import CaseError
from hybrid.io.output import atomic_write, read_collection, read_history, read_vtu
from hybrid.run import exact_fields

DEFAULT_FIELDS = ("density", "velocity", "pressure", "internal_energy")
MAP_FIELDS = ("density", "pressure")
TUBE_RATIO = 4.0  # a 2D/3D domain is a "tube" when its longest side is this many times the next
AXES = "xyz"
CMAP = "viridis"
UNITS = {"density": "rho", "velocity": "v", "pressure": "p", "internal_energy": "e",
         "radial_velocity": "u_r"}
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "h", "<", ">")
LINE_STYLES = ("-", "--", "-.", (0, (4, 1, 1, 1, 1, 1)))  # not ":", the interface's
RUN_COLOURS = ("tab:blue", "tab:red", "tab:green", "tab:orange", "tab:purple", "tab:brown",
               "tab:pink", "tab:olive", "tab:cyan", "tab:gray")


# ----------------------------------------------------------------------------- frames

@dataclass
class Part:
    """The cells or the (active) particles of one snapshot."""

    kind: str                 # "cells" or "particles"
    x: np.ndarray             # (M, 3) sample positions: centroids, particle positions
    fields: dict              # name -> (M,) or (M, 3)
    nodes: np.ndarray | None = None           # (N, 3) mesh vertices (cells)
    cells: list | None = None                 # [(meshio type, connectivity)] (cells)

    @property
    def size(self) -> np.ndarray:
        """Linear size of each sample: volume^(1/d) (d from the spread of the positions)."""
        d = max(1, len(_spread_axes(self.x)))
        if "volume" in self.fields:
            return np.asarray(self.fields["volume"], float) ** (1.0 / d)
        return np.full(len(self.x), _spacing(self.x, _spread_axes(self.x)))


@dataclass
class Frame:
    """One snapshot of a run."""

    time: float
    parts: list
    provenance: dict = field(default_factory=dict)
    title: str = ""
    case: dict | None = None
    exact: Callable | None = None   # exact(x (M, k), t) -> {field: array}
    label: str = ""

    @property
    def lo(self):
        return np.min([_extent(p)[0] for p in self.parts], axis=0)

    @property
    def hi(self):
        return np.max([_extent(p)[1] for p in self.parts], axis=0)

    @property
    def interfaces(self) -> list[tuple[int, float]]:
        """(axis, coordinate) of the plane between the cells and the particles of a hybrid
        run (from its case), none for other runs."""
        case = self.case or {}
        if case.get("scheme", {}).get("name") != "hybrid" or "coupling" not in case:
            return []
        cp = case["coupling"]
        if case.get("physics", {}).get("dim", 1) == 1:
            return [(0, float(cp["position"]))]
        a = AXES.index(cp["side"][0])
        lo, hi = (float(v) for v in case["particles"]["bounds"][a])
        if case.get("boundary", {}).get(f"{AXES[a]}min") != "periodic":
            return [(a, lo if cp["side"].endswith("min") else hi)]
        # periodic along a: coupled on both sides; the planes inside the drawn extent
        # (one lies on its edge unless the frame is ``wrapped``)
        e_lo, e_hi = float(self.lo[a]), float(self.hi[a])
        tol = 1e-9 * max(1.0, e_hi - e_lo)
        return [(a, c) for c in (lo, hi) if e_lo + tol < c < e_hi - tol]

    def wrapped(self, lo, hi) -> "Frame":
        """The frame with every sample (and every cell, whole) moved by whole periods into
        the periodic box [lo, hi) (one bound per axis; None: that axis as it is), e.g. the
        cells of a hybrid run that continue the particle region across a periodic side."""
        parts = [_wrapped_part(p, lo, hi) for p in self.parts]
        return Frame(self.time, parts, self.provenance, self.title, self.case, self.exact,
                     self.label)

    def resolution(self) -> str:
        """'400 cells', '64 x 64 particles', '9372 cells + 1200 particles'."""
        out = []
        for p in self.parts:
            n = len(p.x)
            out.append(f"{n} {p.kind}")
        return " + ".join(out)

    def describe(self, brief: bool = False) -> str:
        """Scheme, flux (and limiter / form), resolution: the legend of a run; a hybrid run
        names the scheme of each region ('hybrid (cells: fv, hllc, ...; particles: ...)'),
        with ``brief`` only the scheme and flux of each region (a legend entry)."""
        pv = self.provenance
        if pv.get("scheme") == "hybrid":
            regions = []
            for region in ("cells", "particles"):
                sub = {k[len(region) + 1:]: v for k, v in pv.items() if k.startswith(region + "_")}
                if brief:
                    sub = {k: v for k, v in sub.items() if k in ("scheme", "flux")}
                if sub:
                    regions.append(f"{region}: {_scheme_bits(sub)}")
            head = f"hybrid ({'; '.join(regions)})" if regions else "hybrid"
            return f"{head}, {self.resolution()}"
        return f"{_scheme_bits(pv)}, {self.resolution()}"

    def heading(self) -> str:
        version = self.provenance.get("version", hybrid.__version__)
        return f"{self.title}\n" + _wrap(f"{self.describe()}, t = {self.time:.4g}, hybrid {version}")


def _titled(title: str | None, fr: "Frame", when: bool = True) -> str | None:
    """A title given by the caller, with the run's description line (scheme, flux,
    resolution, time if ``when``, version) below it; None without a title."""
    if not title:
        return None
    version = fr.provenance.get("version", hybrid.__version__)
    at = f", t = {fr.time:.4g}" if when else ""
    return f"{title}\n" + _wrap(f"{fr.describe()}{at}, hybrid {version}")


def _wrap(line: str, width: int = 90) -> str:
    """A long title line broken into lines of at most ``width`` characters (at spaces)."""
    import textwrap

    return textwrap.fill(line, width, break_on_hyphens=False)


def _scheme_bits(pv: dict) -> str:
    """'fv, adaptive, barth_jespersen': scheme, flux, limiter, form, transport of a provenance."""
    bits = [pv.get("scheme", "")]
    for key in ("flux", "limiter", "form", "transport"):
        if pv.get(key) and pv.get(key) != "none":
            bits.append(pv[key])
    if pv.get("order") == "1":
        bits.append("1st order")
    if pv.get("smoothing") and pv.get("scheme", "").startswith("sph") and "flux" not in pv:
        bits.append(f"{pv['smoothing']} h")
    return ", ".join(b for b in bits if b)


def _period_shift(x, lo, hi) -> np.ndarray:
    """Whole periods (M, 3) that move the points x into [lo, hi) along the given axes."""
    out = np.zeros((len(x), 3))
    for a, (l, h) in enumerate(zip(lo, hi)):
        if l is not None and h is not None:
            L = float(h) - float(l)
            out[:, a] = -L * np.floor((x[:, a] - float(l)) / L)
    return out


def _wrapped_part(p: Part, lo, hi) -> Part:
    lo, hi = list(lo) + [None] * (3 - len(lo)), list(hi) + [None] * (3 - len(hi))
    shift = _period_shift(p.x, lo, hi)
    if p.nodes is None or p.cells is None:
        return Part(p.kind, p.x + shift, p.fields)
    # cells move whole, by the shift of their centroid: each cell gets its own nodes
    nodes, cells, start = [], [], 0
    for cell_type, conn in p.cells:
        k = conn.shape[1]
        nodes.append((p.nodes[conn] + shift[start:start + len(conn), None, :]).reshape(-1, 3))
        base = sum(len(n) for n in nodes[:-1])
        cells.append((cell_type, base + np.arange(len(conn) * k).reshape(len(conn), k)))
        start += len(conn)
    return Part(p.kind, p.x + shift, p.fields, np.concatenate(nodes), cells)


def _extent(p: Part):
    pts = p.nodes if p.nodes is not None else p.x
    return pts.min(axis=0), pts.max(axis=0)


def _pad3(x) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    x = x[:, None] if x.ndim == 1 else x
    return np.pad(x, ((0, 0), (0, 3 - x.shape[1])))


def _parts_of(points, cells, cell_data, point_data) -> list[Part]:
    """Parts of a snapshot (``RunWriter.snapshot`` arguments or a read VTU)."""
    points = _pad3(points)
    real = [(c, np.asarray(conn)) for c, conn in (cells or []) if c != "vertex"]
    if real and cell_data:
        centroids = np.concatenate([points[conn].mean(axis=1) for _, conn in real])
        return [Part("cells", centroids, {k: np.asarray(v) for k, v in cell_data.items()},
                     points, real)]
    data = {k: np.asarray(v) for k, v in (point_data or {}).items()}
    if "frozen" in data:
        keep = data.pop("frozen").astype(bool) == 0
        data = {k: v[keep] for k, v in data.items()}
        points = points[keep]
    return [Part("particles", points, data)] if len(points) else []


def _read_case(run_dir: Path) -> dict | None:
    path = run_dir / "case.toml"
    if not path.is_file():
        return None
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as err:
        raise CaseError(f"{str(path)!r} is not valid TOML: {err}") from None


def run_times(run_dir) -> list[float]:
    """The snapshot times of a run folder, in order."""
    return sorted({e.time for e in read_collection(Path(run_dir))})


def load_run(run_dir, time: float | None = None, exact: Callable | None = None) -> Frame:
    """The snapshot of ``run_dir`` at the time nearest ``time`` (default: the last)."""
    run_dir = Path(run_dir)
    entries = read_collection(run_dir)
    if not entries:
        raise CaseError(f"the collection in {str(run_dir)!r} lists no snapshot")
    times = sorted({e.time for e in entries})
    t = times[-1] if time is None else min(times, key=lambda s: abs(s - time))
    parts, prov = [], {}
    for e in entries:
        if e.time == t:
            snap = read_vtu(e.path)
            prov = {**snap.field_data.get("provenance", {}), **prov}
            parts += _parts_of(snap.points, snap.cells, snap.cell_data, snap.point_data)
    case = _read_case(run_dir)
    title = (case or {}).get("title") or prov.get("title") or run_dir.name
    if exact is None and case is not None and "initial" in case and "physics" in case:
        try:
            exact = exact_fields(case)
        except (CaseError, KeyError):
            exact = None
    return Frame(t, parts, prov, title, case, exact, label=prov.get("case", run_dir.name))


def from_result(result) -> Frame:
    """The final state of a :class:`hybrid.run.Result` (no files needed)."""
    return from_state(result.scheme, result.state, result.time, result.case)


def from_state(scheme, state, t: float, case: dict) -> Frame:
    """A frame of a scheme's state at time t (e.g. inside a time loop's callback)."""
    snap = scheme.snapshot(state)
    parts = [p for kw in snap.get("parts", {"": snap}).values()
             for p in _parts_of(kw["points"], kw["cells"], kw["cell_data"], kw["point_data"])]
    prov = {"version": hybrid.__version__, **scheme.provenance()}
    return Frame(float(t), parts, prov, case.get("title", case.get("name", "")), case,
                 exact_fields(case), label=case.get("name", ""))


def as_frame(obj, time: float | None = None) -> Frame:
    """A Frame, a run folder (path) or a Result, as a Frame."""
    if isinstance(obj, Frame):
        return obj
    if isinstance(obj, (str, Path)):
        return load_run(obj, time)
    if hasattr(obj, "scheme") and hasattr(obj, "state"):
        return from_result(obj)
    raise TypeError(f"cannot plot a {type(obj).__name__}: give a run folder, a Result or a Frame")


# ----------------------------------------------------------------------------- helpers

def _spread_axes(x: np.ndarray) -> list[int]:
    ext = np.ptp(x, axis=0) if len(x) else np.zeros(3)
    return [k for k in range(3) if ext[k] > 1e-12 * max(ext.max(), 1e-300)] or [0]


def _spacing(x: np.ndarray, axes: list[int]) -> float:
    """Mean spacing (bounding-box measure / count)^(1/d) of points over the given axes."""
    ext = np.ptp(x[:, axes], axis=0)
    ext = ext[ext > 0]
    return float(np.prod(ext) / max(len(x), 1)) ** (1.0 / len(ext)) if len(ext) else 1.0


def _component(a: np.ndarray, axis: int) -> np.ndarray:
    a = np.asarray(a)
    return a if a.ndim == 1 else (a[:, axis] if a.shape[1] > axis else np.zeros(len(a)))


def _label(name: str, values=None, axis: int = 0) -> str:
    label = name.replace("_", " ")
    if values is not None and np.ndim(values) == 2:
        return f"{label} {UNITS.get(name, '')}_{AXES[axis]}".replace("  ", " ")
    sym = UNITS.get(name)
    return f"{label} {sym}" if sym else label


def _finish(fig: Figure, path) -> Path | Figure:
    if path is None:
        return fig
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))


def _panels(n: int, w: float = 5.2, h: float = 3.6, ncols: int = 2):
    ncols = min(ncols, n)
    nrows = math.ceil(n / ncols)
    fig = Figure(figsize=(w * ncols, h * nrows + 0.5), layout="constrained")
    axs = fig.subplots(nrows, ncols, squeeze=False).ravel()
    for ax in axs[n:]:
        ax.set_visible(False)
    return fig, axs[:n]


def _geometry(frames):
    lo = np.min([f.lo for f in frames], axis=0)
    hi = np.max([f.hi for f in frames], axis=0)
    ext = hi - lo
    axes = [k for k in range(3) if ext[k] > 1e-12 * max(ext.max(), 1e-300)] or [0]
    return lo, hi, axes


def _map_box(frames, lo, hi, axes):
    """The drawn box of a map: the points' extent with half a particle size added on the
    axes where particles reach its edge (their own cells extend that far: a periodic box of
    particles is drawn whole)."""
    lo, hi = np.array(lo, float), np.array(hi, float)
    for fr in frames:
        for p in fr.parts:
            if p.kind != "particles" or not len(p.x):
                continue
            half = 0.5 * float(np.median(p.size))
            for k in axes:
                if p.x[:, k].min() <= lo[k] + 1e-9 * half:
                    lo[k] = min(lo[k], p.x[:, k].min() - half)
                if p.x[:, k].max() >= hi[k] - 1e-9 * half:
                    hi[k] = max(hi[k], p.x[:, k].max() + half)
    return lo, hi


def _exact_line(exact, t, lo, hi, axis, ncoord, n=2001):
    xs = np.linspace(lo[axis], hi[axis], n)
    coords = np.tile(0.5 * (lo + hi)[:ncoord], (n, 1))
    coords[:, axis] = xs
    return xs, exact(coords, t)


def _edges_1d(part: Part, axis: int):
    """Cell edges of a 1D mesh part (sorted), or None if the cells are not line segments."""
    if part.kind != "cells" or part.cells is None or part.nodes is None:
        return None
    if [c for c, _ in part.cells] != ["line"]:
        return None
    conn = part.cells[0][1]
    a, b = part.nodes[conn[:, 0], axis], part.nodes[conn[:, 1], axis]
    order = np.argsort(0.5 * (a + b))
    lo, hi = np.minimum(a, b)[order], np.maximum(a, b)[order]
    if not np.allclose(lo[1:], hi[:-1]):
        return None
    return order, np.concatenate([lo, hi[-1:]])


# ----------------------------------------------------------------------------- profiles

def profiles(runs, path=None, fields=DEFAULT_FIELDS, axis: int | None = None,
             labels=None, title: str | None = None, xlim=None):
    """Fields of one or several runs along ``axis`` (default: the longest), overlaid.

    1D cells are drawn as steps over their cells, cells of 2D/3D tubes and particles as
    markers (active particles only), the exact solution of the first run as a black line.
    ``labels``: legend text per run (default: scheme, flux, resolution).
    """
    frames = [as_frame(r) for r in (runs if isinstance(runs, (list, tuple)) else [runs])]
    lo, hi, axes = _geometry(frames)
    if axis is None:
        axis = int(np.argmax(hi - lo))
    ncoord = axes[-1] + 1
    present = [f for f in fields if any(f in p.fields for fr in frames for p in fr.parts)]
    if not present:
        have = sorted({k for fr in frames for p in fr.parts for k in p.fields})
        raise CaseError(f"none of the fields {list(fields)} in the runs (they have {have})")
    fig, axs = _panels(len(present))
    ex = frames[0]
    ref = _exact_line(ex.exact, ex.time, lo, hi, axis, ncoord) if ex.exact is not None else None
    single = len(frames) == 1 and labels is None  # the title describes the run
    labels = labels or [_wrap(fr.describe(brief=True), 60) for fr in frames]
    for ax, name in zip(axs, present):
        unit, shown = None, []  # shown: (x, values) drawn, to fit the y range to xlim
        if ref is not None and name in ref[1]:
            exact_values = _component(ref[1][name], axis)
            ax.plot(ref[0], exact_values, "k-", lw=0.9, label="exact", zorder=1)
            shown.append((ref[0], exact_values))
        for k, (fr, lab) in enumerate(zip(frames, labels)):
            colour = RUN_COLOURS[k % len(RUN_COLOURS)]
            both = len({p.kind for p in fr.parts}) > 1
            for a, c in fr.interfaces:
                if a == axis:
                    ax.axvline(c, color=colour, ls=":", lw=1.0,
                               label="interface" if single else f"{lab}: interface")
            for p in fr.parts:
                if name not in p.fields:
                    continue
                plab = (p.kind if single else f"{lab}: {p.kind}") if both else lab
                v = p.fields[name]
                unit = _label(name, v, axis)
                vals = _component(v, axis)
                shown.append((p.x[:, axis], vals))
                edges = _edges_1d(p, axis) if len(axes) == 1 else None
                if edges is not None:  # each run its own line style: overlaid runs stay visible
                    order, e = edges
                    ax.stairs(vals[order], e, color=colour, lw=1.2, label=plab, baseline=None,
                              ls=LINE_STYLES[k % len(LINE_STYLES)], zorder=3.0 - 0.1 * k)
                    continue
                order = np.argsort(p.x[:, axis], kind="stable")
                n = len(vals)
                ms = 4.0 if n < 100 else 3.0 if n < 300 else 2.0 if n < 1500 else 1.0
                ax.plot(p.x[order, axis], vals[order], ls="none", marker=MARKERS[k % len(MARKERS)],
                        ms=ms + (0.8 * k if len(frames) > 1 else 0.0), mfc="none", mew=0.8,
                        color=colour, label=plab, rasterized=n > 3000, alpha=0.6 if n > 3000 else 1.0,
                        zorder=3.0 - 0.1 * k)  # the first run on top
        ax.set_xlabel(AXES[axis])
        ax.set_ylabel(unit or _label(name))
        if xlim is not None:
            ax.set_xlim(*xlim)
            _fit_y(ax, shown, xlim)
        ax.grid(alpha=0.3)
    spare = fig.axes[len(present)] if len(fig.axes) > len(present) else None
    if spare is not None:  # an odd number of panels: the legend takes the empty one
        spare.set_visible(True)
        spare.axis("off")
        spare.legend(*axs[0].get_legend_handles_labels(), loc="center", fontsize="small")
    else:
        axs[0].legend(fontsize="small")
    t = frames[0].time
    fig.suptitle(_titled(title, frames[0]) if title and len(frames) == 1 else
                 f"{title}, hybrid {hybrid.__version__}" if title else
                 (frames[0].heading() if len(frames) == 1 else
                           f"{_common_title([f.title for f in frames])}, t = {t:.4g}, "
                           f"hybrid {hybrid.__version__}"))
    return _finish(fig, path)


def _fit_y(ax, shown, xlim) -> None:
    """The y range of the values drawn inside xlim (5% margin), not of the whole run."""
    inside = [v[(x >= xlim[0]) & (x <= xlim[1])] for x, v in shown]
    inside = np.concatenate([v for v in inside if len(v)]) if any(len(v) for v in inside) else []
    if len(inside):
        lo, hi = float(np.min(inside)), float(np.max(inside))
        pad = 0.05 * (hi - lo) if hi > lo else 0.05 * max(abs(hi), 1.0)
        ax.set_ylim(lo - pad, hi + pad)


def _common_title(titles) -> str:
    """The titles' common beginning up to a word boundary ('Sod shock tube' of 'Sod shock
    tube, finite volumes' and 'Sod shock tube, SPH-ALE'), or the first title."""
    if len(set(titles)) == 1:
        return titles[0]
    import os

    head = os.path.commonprefix(list(titles)).rstrip(" ,(-:")
    return head if len(head) >= 3 else titles[0]


# ----------------------------------------------------------------------------- maps

def _voronoi_image(p: Part, name: str, a: int, b: int, lo, hi, pixels: int):
    """The particles' own cells on a pixel grid: each pixel the value of the nearest particle,
    NaN farther than 1.5 particle sizes from it. Returns (image, extent)."""
    from scipy.spatial import cKDTree

    ext_a, ext_b = hi[a] - lo[a], hi[b] - lo[b]
    n = len(p.x)
    per = max(3.0, pixels / math.sqrt(max(n, 1)) * math.sqrt(ext_b / max(ext_a, 1e-300)))
    na = int(min(pixels, max(64, round(per * math.sqrt(n * ext_a / max(ext_b, 1e-300))))))
    nb = int(min(pixels, max(32, round(na * ext_b / max(ext_a, 1e-300)))))
    ga = lo[a] + (np.arange(na) + 0.5) * ext_a / na
    gb = lo[b] + (np.arange(nb) + 0.5) * ext_b / nb
    A, B = np.meshgrid(ga, gb)
    tree = cKDTree(p.x[:, [a, b]])
    dist, idx = tree.query(np.column_stack([A.ravel(), B.ravel()]))
    img = _field_values(p, name)[idx].astype(float)
    img[dist > 1.5 * p.size[idx]] = np.nan
    # not beyond the part's own box (half a spacing, the median distance to the nearest
    # particle, past its outermost particles): next to the cells of a hybrid run the
    # particles' cells stop at the interface
    half = 0.5 * float(np.median(tree.query(p.x[:, [a, b]], k=2)[0][:, 1])) if n > 1 else 0.0
    for g, k in ((A.ravel(), a), (B.ravel(), b)):
        img[(g < p.x[:, k].min() - half) | (g > p.x[:, k].max() + half)] = np.nan
    return img.reshape(nb, na), (lo[a], hi[a], lo[b], hi[b])


def _has(p: Part, name: str) -> bool:
    """``name`` is a field of the part, or a component 'velocity_y' of a vector field."""
    return name in p.fields or (name[-2:] in ("_x", "_y", "_z") and name[:-2] in p.fields)


def _field_values(p: Part, name: str) -> np.ndarray:
    """Scalar values of a field for a map: the field, the norm of a vector field, or the
    component of 'velocity_x' / '_y' / '_z'."""
    if name not in p.fields:
        v = np.asarray(p.fields[name[:-2]], float)
        return v[:, AXES.index(name[-1])]
    v = np.asarray(p.fields[name], float)
    return np.linalg.norm(v, axis=1) if v.ndim == 2 else v


def _map_label(p_list, name: str) -> str:
    """'density rho', 'speed |v|' (norm of a vector field), 'velocity v_y' (a component)."""
    vector = any(name in p.fields and np.ndim(p.fields[name]) == 2 for p in p_list)
    if vector:
        return f"|{name.replace('_', ' ')}|" if name != "velocity" else "speed |v|"
    if name[-2:] in ("_x", "_y", "_z") and name not in UNITS:
        base = name[:-2]
        return f"{base.replace('_', ' ')} {UNITS.get(base, base)}_{name[-1]}"
    return _label(name)


def _cell_triangles(p: Part):
    """Triangles of 2D cells (quads split in two) and the cell index of each."""
    tris, owner, start = [], [], 0
    for cell_type, conn in p.cells:
        idx = np.arange(start, start + len(conn))
        if cell_type == "triangle":
            tris.append(conn)
            owner.append(idx)
        elif cell_type == "quad":
            tris += [conn[:, [0, 1, 2]], conn[:, [0, 2, 3]]]
            owner += [idx, idx]
        start += len(conn)
    if not tris:
        return None, None
    return np.concatenate(tris), np.concatenate(owner)


def _panel_size(ext_a: float, ext_b: float, wide: bool) -> tuple[float, float]:
    """Axes (width, height) in inches for an equal-aspect plot of an ext_a x ext_b box."""
    if wide:
        w = 9.0
        return w, float(np.clip(w * ext_b / ext_a, 0.6, 4.0))
    h = float(np.clip(4.5 * ext_b / ext_a, 2.5, 5.5))
    return float(np.clip(h * ext_a / ext_b, 2.5, 5.5)), h


def _draw_field(ax, fr: Frame, name: str, a: int, b: int, lo, hi, norm, cmap, pixels):
    mappable = None
    for p in fr.parts:
        if not _has(p, name):
            continue
        if p.kind == "cells" and p.cells is not None:
            tri, owner = _cell_triangles(p)
            if tri is None:
                continue
            T = Triangulation(p.nodes[:, a], p.nodes[:, b], tri)
            mappable = ax.tripcolor(T, facecolors=_field_values(p, name)[owner], norm=norm,
                                    cmap=cmap, rasterized=True)
        else:
            img, extent = _voronoi_image(p, name, a, b, lo, hi, pixels)
            mappable = ax.imshow(img, origin="lower", extent=extent, norm=norm, cmap=cmap,
                                 interpolation="nearest", aspect="equal")
    return mappable


def maps(run, path=None, fields=MAP_FIELDS, cmap=CMAP, pixels: int = 700,
         title: str | None = None):
    """2D fields, cells and particles together (particles as their own cells)."""
    fr = as_frame(run)
    lo, hi, axes = _geometry([fr])
    if len(axes) != 2:
        raise CaseError(f"maps need a 2D run (this one spans axes {[AXES[k] for k in axes]})")
    a, b = axes
    lo, hi = _map_box([fr], lo, hi, axes)
    present = [f for f in fields if any(_has(p, f) for p in fr.parts)]
    ext_a, ext_b = hi[a] - lo[a], hi[b] - lo[b]
    wide = ext_a >= 2.0 * ext_b
    w, h = _panel_size(ext_a, ext_b, wide)
    nrows, ncols = (len(present), 1) if wide else (1, len(present))
    fig = Figure(figsize=(ncols * (w + 1.6), nrows * (h + 0.8) + 0.7), layout="constrained")
    axs = fig.subplots(nrows, ncols, squeeze=False).ravel()
    for ax, name in zip(axs, present):
        vals = np.concatenate([_field_values(p, name) for p in fr.parts if _has(p, name)])
        norm = Normalize(float(vals.min()), float(vals.max()))
        m = _draw_field(ax, fr, name, a, b, lo, hi, norm, cmap, pixels)
        ax.set_aspect("equal")
        ax.set_xlim(lo[a], hi[a])
        ax.set_ylim(lo[b], hi[b])
        ax.set_xlabel(AXES[a])
        ax.set_ylabel(AXES[b])
        ax.set_title(_map_label(fr.parts, name))
        _mark_interfaces(ax, fr, a, b)
        if m is not None:
            fig.colorbar(m, ax=ax, label=_map_label(fr.parts, name), fraction=0.04, pad=0.015)
    fig.suptitle(_titled(title, fr) or fr.heading())
    return _finish(fig, path)


def _mark_interfaces(ax, fr: Frame, a: int, b: int) -> None:
    """The interface planes of a hybrid run as dotted lines on a map of axes (a, b)."""
    for k, c in fr.interfaces:
        if k in (a, b):
            (ax.axvline if k == a else ax.axhline)(c, color="tab:red", ls=":", lw=1.2,
                                                   label="interface")


# ----------------------------------------------------------------------------- 3D slices

VTK_TYPES = {"tetra": 10, "hexahedron": 12, "wedge": 13, "pyramid": 14}


def _cut_cells(p: Part, name: str, z: float):
    """Polygons of the cells cut by the plane z (pyvista), triangulated: (points (K, 3),
    triangles (T, 3), value per triangle)."""
    import pyvista as pv

    conn, types = [], []
    for cell_type, c in p.cells:
        if cell_type not in VTK_TYPES:
            raise CaseError(f"cannot slice {cell_type} cells (supported: {', '.join(VTK_TYPES)})")
        conn.append(np.hstack([np.full((len(c), 1), c.shape[1]), c]).ravel())
        types.append(np.full(len(c), VTK_TYPES[cell_type], dtype=np.uint8))
    grid = pv.UnstructuredGrid(np.concatenate(conn), np.concatenate(types), p.nodes)
    grid.cell_data["value"] = _field_values(p, name)
    cut = grid.slice(normal="z", origin=(0.0, 0.0, z)).triangulate()
    if cut.n_cells == 0:
        return None
    faces = cut.faces.reshape(-1, 4)[:, 1:]
    return np.asarray(cut.points), faces, np.asarray(cut.cell_data["value"])


def slice_z(run, path=None, field_name: str = "density", z: float | None = None, cmap=CMAP,
            pixels: int = 700, title: str | None = None):
    """A 3D field on the plane z (default: mid-plane): cells cut exactly, particles within one
    particle size of the plane drawn as their own cells."""
    fr = as_frame(run)
    lo, hi = fr.lo, fr.hi
    z = 0.5 * (lo[2] + hi[2]) if z is None else float(z)
    ext_x, ext_y = hi[0] - lo[0], hi[1] - lo[1]
    w, h = _panel_size(ext_x, ext_y, ext_x >= 2.0 * ext_y)
    fig = Figure(figsize=(w + 1.8, h + 1.2), layout="constrained")
    ax = fig.subplots()
    pieces = []
    for p in fr.parts:
        if field_name not in p.fields:
            continue
        if p.kind == "cells":
            cut = _cut_cells(p, field_name, z)
            if cut is not None:
                pieces.append(("cells", cut))
        else:
            near = np.abs(p.x[:, 2] - z) < p.size
            if near.any():
                sub = Part("particles", p.x[near], {k: v[near] for k, v in p.fields.items()})
                pieces.append(("particles", sub))
    if not pieces:
        raise CaseError(f"nothing with {field_name!r} on the plane z = {z:.6g}")
    vals = np.concatenate([c[2] if k == "cells" else _field_values(c, field_name) for k, c in pieces])
    norm = Normalize(float(vals.min()), float(vals.max()))
    m = None
    for kind, piece in pieces:
        if kind == "cells":
            pts, tri, val = piece
            m = ax.tripcolor(Triangulation(pts[:, 0], pts[:, 1], tri), facecolors=val, norm=norm,
                             cmap=cmap, rasterized=True)
        else:
            img, extent = _voronoi_image(piece, field_name, 0, 1, lo, hi, pixels)
            m = ax.imshow(img, origin="lower", extent=extent, norm=norm, cmap=cmap,
                          interpolation="nearest", aspect="equal")
    ax.set_aspect("equal")
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_title(f"{_label(field_name)} on the plane z = {z:.4g}")
    fig.colorbar(m, ax=ax, label=_label(field_name), shrink=0.9)
    fig.suptitle(_titled(title, fr) or fr.heading())
    return _finish(fig, path)


# ----------------------------------------------------------------------------- Sedov

def sedov_center(fr: Frame) -> np.ndarray:
    dim = int(fr.case["physics"].get("dim", 1)) if fr.case else 3
    c = np.zeros(3)
    given = (fr.case or {}).get("initial", {}).get("center", [0.0, 0.0, 0.0])
    c[:min(dim, len(given))] = given[:dim]
    return c


def sedov_displacement(fr: Frame, x) -> np.ndarray:
    """x - centre (M, 3), the minimum image along the axes of the blast's ``period``."""
    d = np.asarray(x, float) - sedov_center(fr)
    period = (fr.case or {}).get("initial", {}).get("period", [])
    for a, L in enumerate(list(period)[:3]):
        if L and L > 0.0:
            d[:, a] -= L * np.round(d[:, a] / L)
    return d


def radial(run, path=None, nbins: int = 120, title: str | None = None):
    """Density, pressure and radial velocity against r = |x - centre| (Sedov blasts): every
    point (grey), volume-weighted means in nbins shells (colour) and the exact solution."""
    fr = as_frame(run)
    centre = sedov_center(fr)
    names = ("density", "pressure", "radial_velocity")
    fig, axs = _panels(3, w=4.6, h=3.6, ncols=3)
    r_all, vals, wts = [], {n: [] for n in names}, []
    for p in fr.parts:
        d = sedov_displacement(fr, p.x)
        r = np.linalg.norm(d, axis=1)
        er = d / np.where(r > 0, r, 1.0)[:, None]
        vel = np.asarray(p.fields.get("velocity", np.zeros((len(r), 3))), float)
        vel = _pad3(vel) if vel.ndim == 2 else np.zeros((len(r), 3))
        f = {"density": p.fields["density"], "pressure": p.fields["pressure"],
             "radial_velocity": (vel * er).sum(axis=1)}
        for n in names:
            vals[n].append(np.asarray(f[n], float))
        r_all.append(r)
        wts.append(np.asarray(p.fields.get("volume", np.ones(len(r))), float))
    r = np.concatenate(r_all)
    w = np.concatenate(wts)
    rmax = float(r.max())
    edges = np.linspace(0.0, rmax, nbins + 1)
    k = np.clip(np.digitize(r, edges) - 1, 0, nbins - 1)
    rc = 0.5 * (edges[1:] + edges[:-1])
    ws = np.bincount(k, weights=w, minlength=nbins)
    ref = None
    if fr.exact is not None:
        # along the diagonal (1, ..., 1)/sqrt(d): in a periodic box the longest minimum image
        dim = int((fr.case or {}).get("physics", {}).get("dim", 3))
        e = np.zeros(3)
        e[:dim] = 1.0 / math.sqrt(dim)
        rr = np.linspace(0.0, rmax, 2000)
        pts = centre + rr[:, None] * e
        ref = fr.exact(pts, fr.time)
        ref["radial_velocity"] = (_pad3(np.asarray(ref["velocity"], float)) * e).sum(axis=1)
    for ax, n in zip(axs, names):
        v = np.concatenate(vals[n])
        ax.plot(r, v, ",", color="0.6", rasterized=True, label=f"points ({len(r)})")
        mean = np.bincount(k, weights=w * v, minlength=nbins) / np.maximum(ws, 1e-300)
        ok = ws > 0
        ax.plot(rc[ok], mean[ok], "o", ms=2.5, color="tab:blue", label="shell means")
        if ref is not None:
            ax.plot(rr, ref[n], "k-", lw=1.0, label="exact (Sedov-Taylor)")
        ax.set_xlabel("r")
        ax.set_ylabel(_label(n))
        ax.grid(alpha=0.3)
    axs[0].legend(fontsize="small")
    fig.suptitle(_titled(title, fr) or fr.heading())
    return _finish(fig, path)


# ----------------------------------------------------------------------------- history

def history(run_dir, path=None, title: str | None = None):
    """Conserved totals T(t) of ``history.csv``: |T(t) - T(0)| relative to the largest |T|
    of the run (momentum components share their scale), and dt against t. Where the file
    has ``outflow_<name>`` columns they are added (the balance of the run summary);
    otherwise the change includes what crossed the boundaries (e.g. the pressure force
    on the ends of a shock tube changes its momentum)."""
    run_dir = Path(run_dir)
    names, rows = read_history(run_dir)
    if len(rows) < 2:
        raise CaseError(f"history.csv in {str(run_dir)!r} has fewer than 2 rows")
    t, dt = rows[:, 1], rows[:, 2]
    cols = [k for k in range(3, len(names)) if not names[k].startswith("outflow")]
    qnames = [names[k] for k in cols]
    tot = rows[:, cols].copy()
    balanced = all(f"outflow_{n}" in names for n in qnames)
    if balanced:  # totals + what left through the boundaries: constant for a conservative scheme
        tot += rows[:, [names.index(f"outflow_{n}") for n in qnames]]
    scale = np.abs(tot).max(axis=0)
    mom = [k for k, n in enumerate(qnames) if n.startswith("momentum")]
    if mom:
        scale[mom] = np.linalg.norm(tot[:, mom], axis=1).max()
    scale = np.where(scale > 0, scale, np.abs(tot).max())
    fig = Figure(figsize=(10.5, 3.9), layout="constrained")
    ax, bx = fig.subplots(1, 2)
    for k, n in enumerate(qnames):
        dev = np.abs(tot[:, k] - tot[0, k]) / scale[k]
        ax.semilogy(t[1:], np.maximum(dev[1:], 1e-17), lw=1.2, label=n.replace("_", " "))
    ax.axhline(1e-12, color="k", ls=":", lw=0.8, label="1e-12")
    ax.set_xlabel("t")
    ax.set_ylabel("|T(t) - T(0)| / max |T|")
    ax.set_ylim(1e-17, None)
    case = _read_case(run_dir) or {}
    dim = int(case.get("physics", {}).get("dim", 0))
    periodic = case.get("mesh", case.get("particles", {})).get("periodic", [])
    closed = dim > 0 and len(periodic) >= dim
    ax.set_title("conserved totals, outflow added" if balanced else
                 "conserved totals (periodic: no boundary)" if closed else
                 "conserved totals (change includes boundary fluxes)", fontsize="medium")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize="small", ncols=2)
    bx.plot(t[1:], dt[1:], lw=1.0, color="tab:gray")
    bx.set_xlabel("t")
    bx.set_ylabel("dt")
    bx.set_title(f"time step ({len(rows) - 1} steps)")
    bx.grid(alpha=0.3)
    fig.suptitle(title or f"{case.get('title', run_dir.name)}, hybrid {hybrid.__version__}")
    return _finish(fig, path)


# ----------------------------------------------------------------------------- time series

def time_series(run, path=None, field_name: str = "density", times=None, max_maps: int = 4,
                cmap=CMAP, title: str | None = None):
    """``field_name`` at several times: the snapshots of a run folder (``times``, default
    all of them), or a list of frames. 1D: profiles overlaid, coloured by time; 2D: a row of
    maps (up to ``max_maps``, evenly chosen, unless ``times`` are given)."""
    if isinstance(run, (list, tuple)):
        frames = [as_frame(f) for f in run]
    else:
        run_dir = Path(run)
        frames = [load_run(run_dir, t) for t in (times or run_times(run_dir))]
    lo, hi, axes = _geometry(frames)
    if len(axes) == 1 or (len(axes) > 1 and (hi - lo).max() >= TUBE_RATIO *
                          sorted(hi - lo)[-2]):
        axis = int(np.argmax(hi - lo))
        fig = Figure(figsize=(7.5, 4.2), layout="constrained")
        ax = fig.subplots()
        cm = colormaps[cmap]
        tmax = max(fr.time for fr in frames) or 1.0
        for fr in frames:
            colour = cm(0.85 * fr.time / tmax)
            for p in fr.parts:
                if field_name not in p.fields:
                    continue
                vals = _component(p.fields[field_name], axis)
                edges = _edges_1d(p, axis) if len(axes) == 1 else None
                if edges is not None:
                    order, e = edges
                    ax.stairs(vals[order], e, color=colour, lw=1.0, baseline=None)
                else:
                    order = np.argsort(p.x[:, axis])
                    ax.plot(p.x[order, axis], vals[order], ".", ms=1.5 if len(order) > 3000 else 2.5,
                            color=colour)
        from matplotlib.cm import ScalarMappable
        from matplotlib.colors import ListedColormap

        shown = ListedColormap(cm(np.linspace(0.0, 0.85, 256)))
        fig.colorbar(ScalarMappable(Normalize(0.0, tmax), shown), ax=ax, label="t")
        ax.set_xlabel(AXES[axis])
        ax.set_ylabel(_label(field_name))
        ax.grid(alpha=0.3)
        fig.suptitle(_titled(title, frames[-1], when=False) or f"{frames[-1].title}: {len(frames)} snapshots\n"
                     + _wrap(f"{frames[-1].describe()}, hybrid {frames[-1].provenance.get('version', hybrid.__version__)}"))
        return _finish(fig, path)
    if len(axes) != 2:
        raise CaseError("time series of 3D runs: plot slices of single snapshots (slice_z)")
    if times is None and len(frames) > max_maps:
        pick = np.unique(np.round(np.linspace(0, len(frames) - 1, max_maps)).astype(int))
        frames = [frames[k] for k in pick]
    a, b = axes
    lo, hi = _map_box(frames, lo, hi, axes)
    vals = np.concatenate([_field_values(p, field_name) for fr in frames for p in fr.parts
                           if field_name in p.fields])
    norm = Normalize(float(vals.min()), float(vals.max()))
    ext_a, ext_b = hi[a] - lo[a], hi[b] - lo[b]
    w = 3.3
    fig = Figure(figsize=(w * len(frames) + 1.2, w * ext_b / ext_a + 1.3), layout="constrained")
    axs = fig.subplots(1, len(frames), squeeze=False).ravel()
    m = None
    for ax, fr in zip(axs, frames):
        m = _draw_field(ax, fr, field_name, a, b, lo, hi, norm, cmap, 400) or m
        _mark_interfaces(ax, fr, a, b)
        ax.set_aspect("equal")
        ax.set_xlim(lo[a], hi[a])
        ax.set_ylim(lo[b], hi[b])
        ax.set_title(f"t = {fr.time:.3g}")
        ax.set_xlabel(AXES[a])
    axs[0].set_ylabel(AXES[b])
    fig.colorbar(m, ax=list(axs), label=_label(field_name), fraction=0.02, pad=0.01)
    fig.suptitle(_titled(title, frames[-1], when=False) or f"{frames[-1].title}\n" + _wrap(
        f"{frames[-1].describe()}, hybrid {frames[-1].provenance.get('version', hybrid.__version__)}"))
    return _finish(fig, path)


# ----------------------------------------------------------------------------- convergence

def fitted_order(N, err) -> tuple[float, float]:
    """(order, log-intercept) of the least-squares line log err = c - order log N."""
    slope, icpt = np.polyfit(np.log(np.asarray(N, float)), np.log(np.asarray(err, float)), 1)
    return float(-slope), float(icpt)


def convergence(series: dict, path=None, title: str = "convergence", ylabel: str = "L1(rho)",
                xlabel: str = "N (points per unit length)"):
    """L1 against N of each series ``{label: (N, L1)}`` on log axes, each with its fitted
    order (dashed line, order in the legend). Each series has its own marker, open and
    larger than the one before, so that series that coincide (e.g. two limiters equal in
    1D) stay visible."""
    fig = Figure(figsize=(6.2, 4.6), layout="constrained")
    ax = fig.subplots()
    for k, (label, (N, err)) in enumerate(series.items()):
        colour = RUN_COLOURS[k % len(RUN_COLOURS)]
        N, err = np.asarray(N, float), np.asarray(err, float)
        p, c = fitted_order(N, err)
        ax.loglog(N, err, ls="none", marker=MARKERS[k % len(MARKERS)], ms=5.0 + 1.5 * k,
                  mfc=colour if k == 0 else "none", mew=1.3, color=colour,
                  label=f"{label}: order {p:.2f}")
        NN = np.geomspace(N.min(), N.max(), 20)
        ax.loglog(NN, np.exp(c) * NN ** -p, "--", color=colour, lw=1.0)
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    Ns = sorted({float(n) for N, _ in series.values() for n in N})
    ax.set_xticks(Ns)
    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize="small")
    ax.set_title(f"{title}, hybrid {hybrid.__version__}")
    return _finish(fig, path)


# ----------------------------------------------------------------------------- plot_run

def _is_sedov(fr: Frame) -> bool:
    return bool(fr.case) and fr.case.get("initial", {}).get("type") == "sedov"


def plot_run(run_dir: Path, exact: Callable | None = None,
             fields: tuple[str, ...] = DEFAULT_FIELDS) -> list[Path]:
    """Write the PNG figures that fit a run folder into it; return their paths.

    1D: ``profiles.png``; 2D: ``maps.png`` (and ``profiles.png`` for tubes); 3D:
    ``slice.png`` and ``profiles.png``; Sedov blasts: ``radial.png``; runs with more than one
    snapshot: ``series.png``; runs with a history: ``history.png``.

    exact : ``exact(x, t) -> {field: array}`` (default: from the run's case.toml); ``x`` is an
            (M, k) array of points on the line through the domain centre along the profile
            axis; vector fields are shown by their component along that axis.
    """
    run_dir = Path(run_dir)
    fr = load_run(run_dir, exact=exact)
    if not fr.parts:
        raise CaseError(f"the last snapshot of {str(run_dir)!r} has no points")
    present = [f for f in fields if any(f in p.fields for p in fr.parts)]
    if not present:
        have = sorted({k for p in fr.parts for k in p.fields})
        raise CaseError(f"none of the fields {list(fields)} in the last snapshot of "
                        f"{str(run_dir)!r} (it has {have})")
    lo, hi, axes = _geometry([fr])
    ext = hi - lo
    long_axis = int(np.argmax(ext))
    others = sorted((ext[k] for k in axes if k != long_axis), reverse=True)
    tube = bool(others) and ext[long_axis] >= TUBE_RATIO * others[0]

    out = []
    if len(axes) == 2 and any(f in p.fields for f in MAP_FIELDS for p in fr.parts):
        out.append(maps(fr, run_dir / "maps.png"))
    if len(axes) == 3 and any("density" in p.fields for p in fr.parts):
        try:
            out.append(slice_z(fr, run_dir / "slice.png"))
        except ImportError:
            warnings.warn("3D slices of cells need pyvista (pip install 'hybrid[viz]'): "
                          "slice.png not written", stacklevel=2)
    if len(axes) == 1 or tube or len(axes) == 3:
        out.append(profiles(fr, run_dir / "profiles.png", fields=present, axis=long_axis))
    if _is_sedov(fr):
        out.append(radial(fr, run_dir / "radial.png"))
    if len(run_times(run_dir)) > 1 and len(axes) < 3:
        out.append(time_series(run_dir, run_dir / "series.png"))
    if (run_dir / "history.csv").is_file() and len(read_history(run_dir)[1]) > 1:
        out.append(history(run_dir, run_dir / "history.png"))
    return out


__all__ = ["Frame", "Part", "as_frame", "convergence", "exact_fields", "fitted_order",
           "from_result", "from_state", "history", "load_run", "maps", "plot_run", "profiles", "radial",
           "run_times", "slice_z", "time_series"]
