"""Benchmarks (``hybrid bench``): medians of several timed runs on this machine.

Each benchmark builds its problem, warms the JIT up, then times ``repeats`` blocks of
steps. Besides the rate (wall clock) it reports the CPU time per step (process time of all
threads: with NUMBA_NUM_THREADS=1 the figure that compares runs on a loaded machine) and the
share of a step spent outside numba kernels, measured by timing every call from Python into
a ``hybrid`` numba kernel (``kernel_timer``: every dispatcher, however it is reached).
"""
from __future__ import annotations

import math
import statistics
import sys
import time
from contextlib import contextmanager

import numpy as np


def _timed(f, spent):
    """f, adding the wall time of each call to spent[0]."""
    def timed(*a, **k):
        t0 = time.perf_counter()
        try:
            return f(*a, **k)
        finally:
            spent[0] += time.perf_counter() - t0
    return timed


def _dispatchers(prefix):
    """Every numba dispatcher alive whose Python function is defined in a module whose
    name starts with ``prefix`` (found by a scan of the garbage collector's objects)."""
    import gc

    from numba.core.registry import CPUDispatcher

    # type(), not isinstance: isinstance on a dead weak proxy raises ReferenceError
    return [o for o in gc.get_objects() if issubclass(type(o), CPUDispatcher)
            and getattr(o.py_func, "__module__", "").startswith(prefix)]


@contextmanager
def kernel_timer(prefix="hybrid", by_kernel=None):
    """Time every call from Python into a numba kernel of the ``prefix`` modules.

    Each dispatcher's class is swapped for a subclass whose ``__call__`` times the call, so
    a kernel is timed however Python reaches it (module attribute, tuple or dict of kernels,
    closure, instance attribute, ``Threaded`` twin). Calls between kernels stay native and
    are inside their caller's time. ``spent[0]`` is the wall time inside kernels; the dict
    ``by_kernel``, if given, gets each kernel's (qualified name: seconds).
    """
    spent = [0.0]
    depth = [0]
    swapped = []
    classes = {}

    def timed_class(cls):
        if cls not in classes:
            def __call__(self, *a, **k):
                depth[0] += 1
                t0 = time.perf_counter()
                try:
                    return cls.__call__(self, *a, **k)
                finally:
                    depth[0] -= 1
                    if depth[0] == 0:
                        dt = time.perf_counter() - t0
                        spent[0] += dt
                        if by_kernel is not None:
                            name = self.py_func.__qualname__
                            by_kernel[name] = by_kernel.get(name, 0.0) + dt
            classes[cls] = type(f"Timed{cls.__name__}", (cls,), {"__call__": __call__})
        return classes[cls]

    for d in _dispatchers(prefix):
        cls = type(d)
        swapped.append((d, cls))
        d.__class__ = timed_class(cls)
    try:
        yield spent
    finally:
        for d, cls in swapped:
            d.__class__ = cls


def _time_steps(scheme, state, integrator, dt, steps, repeats, cpu=None):
    """Median wall time per step and median fraction outside kernels; the median CPU time
    per step (process time, all threads) is appended to ``cpu`` if given."""
    per_step, outside, cpu_step = [], [], []
    for _ in range(repeats):
        with kernel_timer() as spent:
            t0, c0 = time.perf_counter(), time.process_time()
            s = state
            for _ in range(steps):
                scheme.prepare_step(s, 0.0, dt)
                s = integrator(s, 0.0, dt, scheme.rhs, scheme.after_stage)
            wall, used = time.perf_counter() - t0, time.process_time() - c0
        per_step.append(wall / steps)
        cpu_step.append(used / steps)
        outside.append(1.0 - spent[0] / wall)
    if cpu is not None:
        cpu.append(statistics.median(cpu_step))
    return statistics.median(per_step), statistics.median(outside)


def bench_fv1d_hancock(repeats=5, size="full"):
    """1D Sod as shipped (cases/sod_fv.toml: MUSCL-Hancock, HLLC, Barth-Jespersen, CFL 0.8)
    on 1600 cells: ``repeats`` whole solves to t = 0.2 (the run loop's steps, no output),
    after a warm-up solve. CPU time per cell-update = process time of a solve / (cells x
    steps), the figure to compare with another code on one thread."""
    from hybrid.io.case import load_case
    from hybrid.io.cases import find_case
    from hybrid.run import RunLoop

    n = 1600 if size == "full" else 200
    case = load_case(find_case("sod_fv"), {"mesh.cells": [n]})
    RunLoop(case, write=False, max_steps=2).run()  # JIT warm-up
    wall_s, cpu_s, outside = [], [], []
    for _ in range(repeats):
        loop = RunLoop(case, write=False)
        with kernel_timer() as spent:
            t0, c0 = time.perf_counter(), time.process_time()
            while loop.t < loop.t_end * (1 - 1e-14):
                loop.advance(loop.time_step())
            wall, used = time.perf_counter() - t0, time.process_time() - c0
        wall_s.append(wall)
        cpu_s.append(used)
        outside.append(1.0 - spent[0] / wall)
    cells, steps = loop.scheme.mesh.n_cells, loop.step
    wall, used = statistics.median(wall_s), statistics.median(cpu_s)
    return {"benchmark": "fv1d_hancock", "cells": cells, "steps": steps,
            "seconds_per_solve": wall, "cell_updates_per_second": cells * steps / wall,
            "cpu_seconds_per_cell_update": used / (cells * steps),
            "outside_numba_fraction": statistics.median(outside)}


def _loop_cpu(case, repeats, threads=None):
    """(median process time of ``repeats`` run loops of ``case``, steps, the last loop), after
    a warm-up, on ``threads`` threads (None: those ``run_case`` would use)."""
    from hybrid.run import RunLoop, kernel_threads

    warm = RunLoop(case, write=False, max_steps=2)
    with kernel_threads(warm.scheme.mesh.n_cells, threads):  # compiles the kernels timed below
        warm.run()
    cpu = []
    for _ in range(repeats):
        loop = RunLoop(case, write=False)
        with kernel_threads(loop.scheme.mesh.n_cells, threads):  # run_case's rule: 1 below 20 000 cells
            c0 = time.process_time()
            while loop.t < loop.t_end * (1 - 1e-14):
                loop.advance(loop.time_step())
            cpu.append(time.process_time() - c0)
    return statistics.median(cpu), loop.step, loop


#: the accuracy of ``bench_fv1d_accuracy``: Sod L1(rho) on exact cell averages
FV1D_TARGET_L1 = 5e-4


def bench_fv1d_accuracy(repeats=5, size="full"):
    """CPU time to reach Sod L1(rho) = 5e-4 (cells/sod_fv.toml as shipped, one thread): the
    run loop's process time (as ``fv1d_hancock``) and the L1 at even N = 600 ... 1000 (step
    40; 'small': 200 ... 400); N* from the least-squares power law of L1 in N (N L1 swings
    by +-10% from one N to the next with the waves' phase on the grid, so no single N
    decides), the CPU time at N* from the power law of the times. The figure to compare
    with another code's, fitted the same way."""
    from hybrid.io.case import load_case
    from hybrid.io.cases import find_case
    from hybrid.run import run_case

    Ns = np.arange(600, 1001, 40) if size == "full" else np.arange(200, 401, 40)
    errors, times, steps = [], [], []
    for n in Ns:
        case = load_case(find_case("sod_fv"), {"mesh.cells": [int(n)]})
        t, k, _ = _loop_cpu(case, repeats)
        times.append(t)
        steps.append(k)
        errors.append(run_case(case, write=False).errors["density"])
    p = np.polyfit(np.log(Ns), np.log(errors), 1)
    n_star = float(np.exp((math.log(FV1D_TARGET_L1) - p[1]) / p[0]))
    q = np.polyfit(np.log(Ns), np.log(times), 1)
    fit = np.exp(np.polyval(p, np.log(Ns)))
    return {"benchmark": "fv1d_accuracy", "target_l1": FV1D_TARGET_L1, "order": float(-p[0]),
            "l1_scatter": float(np.max(np.abs(np.asarray(errors) / fit - 1.0))),
            "threads": 1, "cells_at_target": n_star, "cpu_seconds_at_target": float(np.exp(np.polyval(q, math.log(n_star)))),
            "cpu_seconds_per_cell_update": float(times[-1] / (Ns[-1] * steps[-1]))}


#: the accuracy of ``bench_fv2d_accuracy``: isentropic vortex L1(rho) after one period
FV2D_TARGET_L1 = 3e-4


def bench_fv2d_accuracy(repeats=3, size="full"):
    """CPU time to reach the isentropic vortex's L1(rho) = 3e-4 after one period (t = 10;
    cases/isentropic_vortex_fv.toml as shipped: SSP-RK3, HLLC, Venkatakrishnan, CFL 0.6, on
    one thread): the run loop's process time and the L1 against exact triangle averages on
    the periodic meshes vortex_periodic_tri_0-2 (2406-37984 triangles; 'small': levels 0-1 to
    t = 2). N = sqrt(cells / area); N* from the least-squares power law of L1 in N, the CPU
    time at N* from the power law of the times: the figure to compare with another code's
    (a structured grid's N = cells per unit length), fitted the same way."""
    from hybrid.studies.fv import MESHES

    levels, t_end = ((0, 1, 2), 10.0) if size == "full" else ((0, 1), 2.0)
    overrides = [{"mesh.file": str(MESHES / f"vortex_periodic_tri_{level}.msh"),
                  "time.t_end": t_end, "output.snapshots": 1} for level in levels]
    return _vortex_accuracy("fv2d_accuracy", overrides, t_end, repeats)


def bench_fv2d_accuracy_hancock(repeats=3, size="full"):
    """``fv2d_accuracy`` with the finite volumes' robust default integrator, MUSCL-Hancock
    (one flux evaluation per step, as every other shipped FV case), at CFL 1.0 of the
    project's time step dt = CFL |cell| / sum_f |lambda_f| |f| (time.check_cfl's guard; 1.8
    goes unstable on level 1): the same triangles, flux, limiter and fits."""
    from hybrid.studies.fv import MESHES

    levels, t_end = ((0, 1, 2), 10.0) if size == "full" else ((0, 1), 2.0)
    overrides = [{"mesh.file": str(MESHES / f"vortex_periodic_tri_{level}.msh"),
                  "time.integrator": "hancock", "time.cfl": 1.0,
                  "time.t_end": t_end, "output.snapshots": 1} for level in levels]
    return _vortex_accuracy("fv2d_accuracy_hancock", overrides, t_end, repeats)


def bench_fv2d_accuracy_quad(repeats=3, size="full"):
    """``fv2d_accuracy`` on periodic squares (N x N = 64^2, 96^2, 128^2 on [0, 10]^2;
    'small': 32^2, 48^2 to t = 2) with MUSCL-Hancock at CFL 1.2 of the project's time step
    dt = CFL |cell| / sum_f |lambda_f| |f|, which on a square is the Courant sum
    (|u| + c + |v| + c) dt / dx = CFL / 2 = 0.6 (above time.check_cfl's guard of 1, which is
    set for triangles; at CFL 1.6, a sum of 0.8, the run at 128^2 goes unstable). The same
    scheme otherwise (HLLC, Venkatakrishnan), scored against exact cell averages."""
    Ns, t_end = ((64, 96, 128), 10.0) if size == "full" else ((32, 48), 2.0)
    overrides = [{"mesh.type": "rectangle", "mesh.cells": [n, n], "mesh.element": "quad",
                  "mesh.bounds": [[0.0, 10.0], [0.0, 10.0]], "time.integrator": "hancock",
                  "time.cfl": 1.2, "time.check_cfl": False, "time.t_end": t_end,
                  "output.snapshots": 1} for n in Ns]
    return _vortex_accuracy("fv2d_accuracy_quad", overrides, t_end, repeats)


def _vortex_accuracy(name, overrides, t_end, repeats):
    """The fits of ``fv2d_accuracy`` over runs of isentropic_vortex_fv with each of
    ``overrides`` (one thread): L1(rho) against exact cell averages, process time, N*."""
    from hybrid.io.case import load_case
    from hybrid.io.cases import find_case
    from hybrid.studies.fv import _vortex_of

    Ns, errors, times, steps, cells = [], [], [], [], []
    for over in overrides:
        case = load_case(find_case("isentropic_vortex_fv"), over)
        t, k, loop = _loop_cpu(case, repeats, threads=1)
        m = loop.scheme.mesh
        exact = _vortex_of(case)
        average = exact.triangle_averages if m.cell_nodes.shape[1] == 3 else exact.polygon_averages
        rho = average(m.points[m.cell_nodes], loop.t)["density"]
        times.append(t)
        steps.append(k)
        cells.append(m.n_cells)
        Ns.append(math.sqrt(m.n_cells / m.volumes.sum()))
        errors.append(float((m.volumes * np.abs(loop.scheme.primitive(loop.state)[:, 0] - rho)).sum()
                            / m.volumes.sum()))
    p = np.polyfit(np.log(Ns), np.log(errors), 1)
    n_star = float(np.exp((math.log(FV2D_TARGET_L1) - p[1]) / p[0]))
    q = np.polyfit(np.log(Ns), np.log(times), 1)
    return {"benchmark": name, "target_l1": FV2D_TARGET_L1, "t_end": t_end,
            "order": float(-p[0]), "threads": 1, "N": Ns, "cells": cells, "steps": steps,
            "l1_density": errors, "cpu_seconds": times, "N_at_target": n_star,
            "cpu_seconds_at_target": float(np.exp(np.polyval(q, math.log(n_star)))),
            "cpu_seconds_per_cell_step": float(times[-1] / (cells[-1] * steps[-1]))}


def fv2d_case(size="full", integrator="ssp_rk2"):
    """The case of the 2D finite-volume benchmarks: the isentropic vortex on ~200k periodic
    triangles (2 x 316^2; 'small': 2 x 39^2), MUSCL + HLLC + Barth-Jespersen."""
    from hybrid.io.case import load_case

    n = 317 if size == "full" else 40
    return load_case({
        "title": "bench", "description": "bench", "reference": "bench", "name": "bench_fv2d",
        "physics": {"dim": 2},
        "mesh": {"type": "rectangle", "cells": [n - 1, n - 1], "bounds": [[0, 10], [0, 10]],
                 "element": "tri", "periodic": ["x", "y"]},
        "initial": {"type": "isentropic_vortex"},
        "scheme": {"name": "fv", "flux": "hllc", "order": 2, "limiter": "barth_jespersen"},
        "time": {"t_end": 1.0, "integrator": integrator},
    })


def bench_fv2d(repeats=5, size="full", integrator="ssp_rk2"):
    """2D Euler, MUSCL + HLLC + Barth-Jespersen, SSP-RK2, ~200k triangles (isentropic vortex)."""
    from hybrid.run import build
    from hybrid.io.case import load_case
    from hybrid.time import get_integrator

    case = fv2d_case(size, integrator)
    law, scheme, state, _ = build(case)
    name = integrator
    integrator = get_integrator(integrator)
    dt = scheme.max_dt(state, 0.5)
    scheme.prepare_step(state, 0.0, dt)
    state = integrator(state, 0.0, dt, scheme.rhs, scheme.after_stage)  # JIT warm-up
    cells = scheme.mesh.n_cells
    cpu = []
    t_step, outside = _time_steps(scheme, state, integrator, dt, 5, repeats, cpu)
    return {"benchmark": "fv2d" if name == "ssp_rk2" else f"fv2d_{name}", "cells": cells, "seconds_per_step": t_step,
            "cell_updates_per_second": cells / t_step, "cpu_seconds_per_step": cpu[0],
            "outside_numba_fraction": outside}


def bench_fv2d_hancock(repeats=5, size="full"):
    """As ``fv2d`` with MUSCL-Hancock (one flux evaluation per step instead of two)."""
    return bench_fv2d(repeats, size, integrator="hancock")


def _sph_case(particles, scheme, initial, dim=2):
    from hybrid.io.case import load_case

    return load_case({"title": "bench", "description": "bench", "reference": "bench",
                      "name": "bench_sph", "physics": {"dim": dim}, "particles": particles,
                      "initial": initial, "scheme": scheme, "time": {"t_end": 1.0}})


@contextmanager
def _search_timer(scheme):
    """Time spent in the scheme's neighbour searches (Verlet list builds and filters, and
    the adaptive smoothing length when h varies, which searches inside)."""
    import hybrid.schemes.particle_base as pb

    spent = [0.0]
    own = hasattr(scheme, "adaptive_geometry")

    def wrap(f):
        return _timed(f, spent)

    update, adapt = scheme.verlet.update, pb.adapt_smoothing_length
    scheme.verlet.update = wrap(update)
    pb.adapt_smoothing_length = wrap(adapt)
    if own:  # the SPH schemes' candidate lists and their variable-h solve
        scheme.adaptive_geometry = wrap(scheme.adaptive_geometry)
        scheme.candidates.get = wrap(scheme.candidates.get)
    try:
        yield spent
    finally:
        scheme.verlet.update = update
        pb.adapt_smoothing_length = adapt
        if own:
            del scheme.adaptive_geometry
            del scheme.candidates.get


def bench_sph2d(repeats=5, size="full"):
    """2D Euler, sph-monaghan, constant h = 1.5 dx (24 neighbours), SSP-RK2, 250k particles
    on a periodic 500 x 500 lattice perturbed by 10% of dx (isentropic vortex)."""
    from hybrid.run import build
    from hybrid.time import get_integrator

    n = 500 if size == "full" else 100
    case = _sph_case({"bounds": [[0, 10], [0, 10]], "count": [n, n], "periodic": ["x", "y"],
                      "h_over_dx": 1.5, "perturbation": 0.1},
                     {"name": "sph-monaghan"}, {"type": "isentropic_vortex"})
    law, scheme, state, _ = build(case)
    integrator = get_integrator("ssp_rk2")
    dt = scheme.max_dt(state, 0.5)
    state = integrator(state, 0.0, dt, scheme.rhs, scheme.after_stage)  # JIT warm-up
    neighbours = float(scheme.neighbour_counts(scheme.geometry(state["x"])).mean())
    steps = 3
    with _search_timer(scheme) as search:
        t0 = time.perf_counter()
        t_step, outside = _time_steps(scheme, state, integrator, dt, steps, repeats)
        wall = time.perf_counter() - t0
    return {"benchmark": "sph2d", "particles": scheme.n, "neighbours": neighbours,
            "seconds_per_step": t_step, "particle_updates_per_second": scheme.n / t_step,
            "neighbour_search_fraction": search[0] / wall, "outside_numba_fraction": outside}


def bench_sph2d_neighbours(repeats=5, size="full"):
    """Planar Sod on a 2D lattice (cases/sod_sph_2d.toml, 800 x 32 particles): cost per step of
    the standard weak scheme with ~25 neighbours (h/dx = 1.5) and of the renormalized scheme
    with ~8 (h/dx = 1.0), both variable h, volumes m/rho (seed §3.3); timed from t = 0.05.
    The two alternate, one block of 3 steps each per repeat, so that each ratio compares
    blocks of the same minute of a shared machine: ``cost_ratio_per_step`` (wall) and
    ``cpu_cost_ratio_per_step`` (CPU time, the figure to quote on one thread) are medians of
    the per-repeat ratios."""
    from hybrid.io.cases import find_case
    from hybrid.io.case import load_case
    from hybrid.run import build
    from hybrid.studies.sph import RENORMALIZED_2D, STANDARD_2D
    from hybrid.time import get_integrator

    nx, ny = (800, 32) if size == "full" else (200, 16)
    integrator = get_integrator("ssp_rk2")
    out = {"benchmark": "sph2d_neighbours"}
    runs = {}
    for tag, ov in (("standard", STANDARD_2D), ("renormalized", RENORMALIZED_2D)):
        case = load_case(find_case("sod_sph_2d"), {**ov, "particles.count": [nx, ny],
                                                   "particles.bounds": [[0.0, 1.0], [0.0, ny / nx]]})
        law, scheme, state, _ = build(case)
        t = 0.0
        while t < 0.05:  # a developed flow: rarefaction, contact and shock
            dt = scheme.max_dt(state, 0.5)
            state = integrator(state, t, dt, scheme.rhs, scheme.after_stage)
            t += dt
        runs[tag] = (scheme, state, scheme.max_dt(state, 0.5))
    blocks = {tag: ([], [], []) for tag in runs}  # wall, cpu per step, search fraction
    for _ in range(repeats):
        for tag, (scheme, state, dt) in runs.items():
            cpu = []
            with _search_timer(scheme) as search:
                t0 = time.perf_counter()
                t_step, _ = _time_steps(scheme, state, integrator, dt, 3, 1, cpu)
                wall = time.perf_counter() - t0
            for lst, val in zip(blocks[tag], (t_step, cpu[0], search[0] / wall)):
                lst.append(val)
    for tag, (scheme, state, dt) in runs.items():
        wall, cpu, search = blocks[tag]
        out[f"{tag}_particles"] = scheme.n
        out[f"{tag}_neighbours"] = float(scheme.neighbour_counts(scheme.derived(state).geo)[scheme.active].mean())
        out[f"{tag}_seconds_per_step"] = statistics.median(wall)
        out[f"{tag}_cpu_seconds_per_step"] = statistics.median(cpu)
        out[f"{tag}_dt"] = dt
        out[f"{tag}_search_fraction"] = statistics.median(search)
    (sw, sc, _), (rw, rc, _) = blocks["standard"], blocks["renormalized"]
    out["cost_ratio_per_step"] = statistics.median(r / s for r, s in zip(rw, sw))
    out["cpu_cost_ratio_per_step"] = statistics.median(r / s for r, s in zip(rc, sc))
    out["cost_ratio_per_time"] = out["cost_ratio_per_step"] * out["standard_dt"] / out["renormalized_dt"]
    return out


def bench_sph_ale2d(repeats=5, size="full"):
    """2D Euler, sph-ale second order (MUSCL along pairs, HLLC, renormalized, Lagrangian),
    250k particles on a periodic 500 x 500 lattice (isentropic vortex), constant h: the
    default h = 1.3 dx (20 neighbours) with SSP-RK2, and h = dx (8 neighbours, enough for
    the renormalized scheme, seed §3.3) with the one-stage MUSCL-Hancock step. Medians over
    ``repeats`` blocks of 3 steps; ``pair_flux_fraction`` is the share of a step spent in the
    fused pair kernel (A_ij, reconstruction, flux, scatter)."""
    from hybrid.run import build
    from hybrid.time import get_integrator

    n = 500 if size == "full" else 100
    out = {"benchmark": "sph_ale2d"}
    for tag, eta, integ in (("", 1.3, "ssp_rk2"), ("h1_hancock_", 1.0, "hancock")):
        case = _sph_case({"bounds": [[0, 10], [0, 10]], "count": [n, n], "periodic": ["x", "y"],
                          "h_over_dx": eta},
                         {"name": "sph-ale", "transport": "lagrangian", "order": 2},
                         {"type": "isentropic_vortex"})
        case["time"]["integrator"] = integ
        law, scheme, state, _ = build(case)
        integrator = get_integrator(integ)
        dt = scheme.max_dt(state, 0.4)
        scheme.prepare_step(state, 0.0, dt)
        state = integrator(state, 0.0, dt, scheme.rhs, scheme.after_stage)  # JIT warm-up
        per_step, cpu_step, flux_share = [], [], []
        for _ in range(repeats):
            for k in scheme.timers:
                scheme.timers[k] = 0.0
            s = state
            t0, c0 = time.perf_counter(), time.process_time()
            for _ in range(3):
                dt = scheme.max_dt(s, 0.4)
                scheme.prepare_step(s, 0.0, dt)
                s = integrator(s, 0.0, dt, scheme.rhs, scheme.after_stage)
            wall, used = time.perf_counter() - t0, time.process_time() - c0
            per_step.append(wall / 3)
            cpu_step.append(used / 3)
            flux_share.append(scheme.timers["pair_flux"] / wall)
        nb = scheme.geometry(s["x"]).neighbours
        t_step = statistics.median(per_step)
        out.update({f"{tag}particles": scheme.n,
                    f"{tag}neighbours": float(nb.counts().mean()),
                    f"{tag}seconds_per_step": t_step,
                    f"{tag}particle_updates_per_second": scheme.n / t_step,
                    f"{tag}cpu_seconds_per_step": statistics.median(cpu_step),
                    f"{tag}pair_flux_fraction": statistics.median(flux_share)})
    return out


def _coupling_timer(scheme):
    """Time the code that exists only for the coupling of a hybrid run: the coupling
    layer's methods (patched on this instance). The cells' limited gradients are not in it:
    computed once per stage, they serve the buffers and then the cells' own faces, which a
    pure FV run computes too."""
    spent = [0.0]
    for name in ("hosts", "cell_ghosts", "buffer_states", "buffer_gradients", "coupling_pairs",
                 "exchange", "closed", "receipts_to_cells", "closure_graph"):
        setattr(scheme.layer, name, _timed(getattr(scheme.layer, name), spent))
    return spent


def _rate(case, steps, repeats, integ="ssp_rk2", cfl=0.4):
    """(points, median seconds per step, scheme, state, integrator, dt) of ``steps`` steps
    of a built case, after one warm-up step."""
    from hybrid.run import build
    from hybrid.time import get_integrator

    law, scheme, state, _ = build(case)
    integrator = get_integrator(integ)
    dt = scheme.max_dt(state, cfl)
    scheme.prepare_step(state, 0.0, dt)
    state = integrator(state, 0.0, dt, scheme.rhs, scheme.after_stage)  # JIT warm-up
    t_step, _ = _time_steps(scheme, state, integrator, dt, steps, repeats)
    return len(scheme.weights(state)), t_step, scheme, state, integrator, dt


def bench_hybrid2d(repeats=5, size="full"):
    """The vortex_hybrid_2d case (triangles on [0, 5] x [0, 10], an Eulerian particle lattice
    on [5, 10] x [0, 10], both interfaces periodic) at >= 100k points, against the pure FV
    (triangles) and pure SPH-ALE (Eulerian lattice) runs of the whole box at the same
    spacings: hybrid point-updates/s over the point-weighted harmonic mean of the pure rates,
    N / (N_c / R_fv + N_p / R_sph), and the coupling share of a step (``_coupling_timer``),
    with the fraction of the points that are buffer particles in the cells."""
    import copy

    from hybrid.io.case import load_case, read_case_file
    from hybrid.io.cases import find_case
    from hybrid.particles.population import BUFFER

    n = 130 if size == "full" else 20
    raw = read_case_file(find_case("vortex_hybrid_2d"))
    raw.pop("_source", None)
    raw["mesh"]["cells"] = [n, 2 * n]
    raw["particles"]["count"] = [n, 2 * n]
    points, t_h, scheme, state, integrator, dt = _rate(load_case(copy.deepcopy(raw)), 3, repeats)
    spent = _coupling_timer(scheme)
    shares = []
    for _ in range(repeats):
        spent[0] = 0.0
        t0 = time.perf_counter()
        s = state
        for _ in range(3):
            scheme.prepare_step(s, 0.0, dt)
            s = integrator(s, 0.0, dt, scheme.rhs, scheme.after_stage)
        shares.append(spent[0] / (time.perf_counter() - t0))
    buffers = int(np.count_nonzero(state["p.kind"] == BUFFER))
    n_cells = scheme.cells.mesh.n_cells
    n_parts = points - n_cells
    fv = {k: v for k, v in copy.deepcopy(raw).items() if k not in ("particles", "coupling")}
    fv["mesh"] = dict(raw["mesh"], cells=[2 * n, 2 * n], bounds=[[0.0, 10.0], [0.0, 10.0]])
    fv["scheme"] = {"name": "fv", **raw["scheme"]["cells"]}
    p_fv, t_fv = _rate(load_case(fv), 3, repeats)[:2]
    sph = {k: v for k, v in copy.deepcopy(raw).items() if k not in ("mesh", "coupling")}
    sph["particles"] = dict(raw["particles"], count=[2 * n, 2 * n], bounds=[[0.0, 10.0], [0.0, 10.0]])
    sph["scheme"] = {"name": "sph-ale", "transport": "eulerian", "correction": "free_stream",
                     **raw["scheme"]["particles"]}
    p_sph, t_sph = _rate(load_case(sph), 3, repeats)[:2]
    r_h, r_fv, r_sph = points / t_h, p_fv / t_fv, p_sph / t_sph
    ref = points / (n_cells / r_fv + n_parts / r_sph)
    return {"benchmark": "hybrid2d", "cells": n_cells, "particles": n_parts, "buffers": buffers,
            "buffer_fraction": buffers / (points + buffers), "seconds_per_step": t_h,
            "point_updates_per_second": r_h, "fv_point_updates_per_second": r_fv,
            "sph_ale_point_updates_per_second": r_sph, "ratio_to_harmonic_mean": r_h / ref,
            "coupling_share": statistics.median(shares)}


BENCHMARKS = {"fv1d_hancock": bench_fv1d_hancock, "fv1d_accuracy": bench_fv1d_accuracy, "fv2d": bench_fv2d,
              "fv2d_hancock": bench_fv2d_hancock, "fv2d_accuracy": bench_fv2d_accuracy,
              "fv2d_accuracy_hancock": bench_fv2d_accuracy_hancock,
              "fv2d_accuracy_quad": bench_fv2d_accuracy_quad}
BENCHMARKS.update(sph2d=bench_sph2d, sph2d_neighbours=bench_sph2d_neighbours)
BENCHMARKS.update(sph_ale2d=bench_sph_ale2d, hybrid2d=bench_hybrid2d)


def run_benchmarks(names=None, repeats=5, size="full"):
    from numba import get_num_threads

    from hybrid.errors import CaseError

    names = names or list(BENCHMARKS)
    for n in names:
        if n not in BENCHMARKS:
            raise CaseError(f"benchmark '{n}' is unknown; choose one of: {', '.join(BENCHMARKS)}")
    results = []
    for n in names:
        r = BENCHMARKS[n](repeats=repeats, size=size)
        r.setdefault("threads", get_num_threads())
        r["repeats"] = repeats
        results.append(r)
        print("  ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in r.items()),
              flush=True)
    return results
