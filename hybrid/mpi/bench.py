"""``mpiexec -n K hybrid bench --mpi [fv2d | sph_ale2d]``: where the time of an MPI step goes.

The 2D benchmark cases (fv2d: ``hybrid.bench.fv2d_case``, ~200k periodic triangles, MUSCL +
HLLC, SSP-RK2; sph_ale2d: 250k Lagrangian SPH-ALE particles), one thread per rank unless told. Alternating, ``repeats`` times: (A) rank 0 alone
runs the serial scheme while the other ranks wait, (B) every rank runs its share; medians.
Per rank, a step of (B) splits into

    compute    the rates on the rank's cells (``rhs``)
    halo       packing, posting and unpacking the halo rows (particles: and the migration
               of particles to their new ranks between steps)
    wait       waiting for the neighbours' halo rows (``Waitall``) and for the slowest rank
               in the reductions (dt, the guard)
    other      the rest (stage combinations, primitives for dt, the guard's own pass)

and the halo volume (bytes and messages per exchange) feeds the latency-bandwidth model of
``cost_model`` (docs/mpi.md), with the latency and bandwidth measured here by ping-pong.
"""
from __future__ import annotations

import math
import statistics
import time

import numpy as np


def ping_pong(comm, sizes=(8, 1 << 20), repeats=200) -> dict:
    """Latency (s, half the round trip of an 8-byte message) and bandwidth (bytes/s, 1 MiB)
    between ranks 0 and 1."""
    out = {}
    if comm.size < 2:
        return {"latency": float("nan"), "bandwidth": float("nan")}
    c = comm.comm
    for n in sizes:
        buf = np.zeros(n, dtype=np.uint8)
        reps = repeats if n < 1024 else 20
        comm.barrier()
        t0 = time.perf_counter()
        for _ in range(reps):
            if comm.rank == 0:
                c.Send(buf, dest=1)
                c.Recv(buf, source=1)
            elif comm.rank == 1:
                c.Recv(buf, source=0)
                c.Send(buf, dest=0)
        half = (time.perf_counter() - t0) / (2 * reps)
        out[n] = comm.bcast(half)
    return {"latency": out[sizes[0]], "bandwidth": sizes[1] / out[sizes[1]]}


def _steps(scheme, state, integrator, steps, comm=None):
    """Wall time of ``steps`` CFL steps as the run loop makes them (dt reduced over ranks,
    the guard, the between-steps hook: the particles' migration); the last state."""
    s = state
    t0 = time.perf_counter()
    for _ in range(steps):
        dt = scheme.max_dt(s, 0.4)
        scheme.prepare_step(s, 0.0, dt)
        s = integrator(s, 0.0, dt, scheme.rhs, scheme.after_stage)
        scheme.unphysical(s)
        s = scheme.between_steps(s, 0.0)
    return time.perf_counter() - t0, s


def _case(name, size):
    """The case of benchmark ``name``: fv2d (``hybrid.bench.fv2d_case``) or sph_ale2d (the
    isentropic vortex on a periodic 500^2 lattice, Lagrangian SPH-ALE, h = 1.3 dx, SSP-RK2,
    as ``hybrid bench sph_ale2d``; 'small': 100^2)."""
    from hybrid.bench import _sph_case, fv2d_case

    if name == "fv2d":
        return fv2d_case(size, "ssp_rk2")
    n = 500 if size == "full" else 100
    case = _sph_case({"bounds": [[0, 10], [0, 10]], "count": [n, n], "periodic": ["x", "y"],
                      "h_over_dx": 1.3}, {"name": "sph-ale", "transport": "lagrangian",
                                           "order": 2}, {"type": "isentropic_vortex"})
    case["time"]["integrator"] = "ssp_rk2"
    return case


NAMES = ("fv2d", "sph_ale2d")


def bench_mpi(name="fv2d", repeats=5, size="full", steps=5, threads=1):
    """The breakdown above for benchmark ``name`` (``NAMES``); rank 0 returns the figures
    (other ranks: None)."""
    from numba import set_num_threads

    from hybrid.mpi.comm import world
    from hybrid.run import build
    from hybrid.time import get_integrator

    comm = world()
    set_num_threads(threads)
    case = _case(name, size)
    integrator = get_integrator("ssp_rk2")
    _, scheme, state, _ = build(case, comm)
    serial = build(case)[1:3] if comm.root else None
    state = _steps(scheme, state, integrator, 1)[1]  # JIT warm-up
    if serial is not None:
        serial = (serial[0], _steps(*serial, integrator, 1)[1])
    link = ping_pong(comm)
    t_serial, t_par, parts = [], [], []
    particles = name == "sph_ale2d"
    for _ in range(repeats):
        comm.barrier()
        if serial is not None and comm.size > 1:
            t, s1 = _steps(*serial, integrator, steps)
            t_serial.append(t / steps)
            serial = (serial[0], s1)
        comm.barrier()
        if comm.size > 1:
            c = comm
            c.reduce_seconds = scheme.compute_seconds = 0.0
            if particles:
                scheme.migrate_seconds = 0.0
            h = scheme.halo
            h.seconds = h.wait_seconds = 0.0
            h.bytes = h.messages = h.exchanges = 0
        wall, state = _steps(scheme, state, integrator, steps)
        wall /= steps
        t_par.append(wall)
        if comm.size > 1:
            h = scheme.halo  # (particles: the plan of the last step)
            parts.append({"step": wall, "compute": scheme.compute_seconds / steps,
                          "halo": (h.seconds - h.wait_seconds) / steps
                          + (scheme.migrate_seconds / steps if particles else 0.0),
                          "wait": (h.wait_seconds + c.reduce_seconds) / steps})
    mine = {"rank": comm.rank, "step": statistics.median(t_par)}
    if comm.size > 1:
        for k in ("compute", "halo", "wait"):
            mine[k] = statistics.median(p[k] for p in parts)
        mine["other"] = mine["step"] - mine["compute"] - mine["halo"] - mine["wait"]
        if particles:
            n_own = int(scheme.owned.sum())
            n_halo = int((~scheme.owned).sum())
        else:
            n_own, n_halo = scheme.n_owned, int(scheme.mesh.n_cells - scheme.n_owned)
        mine.update(owned=n_own, halo_cells=n_halo,
                    bytes_per_exchange=h.bytes / max(h.exchanges, 1),
                    messages_per_exchange=h.messages / max(h.exchanges, 1))
    ranks = comm.gather(mine)
    if not comm.root:
        return None
    cells = int(sum(r["owned"] for r in ranks)) if comm.size > 1 else int(
        scheme.extensive(state).shape[0])
    out = {"benchmark": f"{name}_mpi", "points": cells, "ranks": comm.size, "threads": threads,
           "seconds_per_step": max(r["step"] for r in ranks), "per_rank": ranks, **link}
    if comm.size > 1:
        out["serial_seconds_per_step"] = statistics.median(t_serial)
        out["speedup"] = out["serial_seconds_per_step"] / out["seconds_per_step"]
        out["halo_and_wait_share"] = max((r["halo"] + r["wait"]) / r["step"] for r in ranks)
        out["seconds_per_point_step"] = out["serial_seconds_per_step"] / cells
        if name == "fv2d":  # the model of the finite volumes' halo (docs/mpi.md)
            out["model"] = cost_model(out)
    return out


def cost_model(m: dict, points=1e8, ranks=1e3, stages=2, reductions=3, neighbours=6,
               latency=2e-6, bandwidth=1e10) -> dict:
    """Latency-bandwidth model of a step at ``points`` cells on ``ranks`` ranks (2D):

        T = t_c n + stages (k a + b_h n_h / B) + reductions log2(P) a,   n = N / P,
        n_h = c_h sqrt(n)

    t_c the measured serial time per cell-step, c_h = halo cells / sqrt(owned cells) as
    measured (two layers of halo cells along a cut that grows as sqrt(n) in 2D), b_h the
    measured bytes per halo cell, k = ``neighbours`` messages per exchange (a METIS part
    of a large 2D mesh has about six neighbours), a and B a cluster interconnect's latency
    and bandwidth (defaults 2 us, 10 GB/s; also given with the ping-pong figures of this
    machine). Returns the compute and communication times and the parallel efficiency."""
    n = points / ranks
    rs = [r for r in m["per_rank"] if r.get("halo_cells")]
    c_h = statistics.median(r["halo_cells"] / math.sqrt(r["owned"]) for r in rs)
    b_h = statistics.median(r["bytes_per_exchange"] / r["halo_cells"] for r in rs)
    t_c = m["seconds_per_point_step"]
    n_h = c_h * math.sqrt(n)

    def comm_time(a, B):
        return stages * (neighbours * a + b_h * n_h / B) + reductions * math.log2(ranks) * a

    compute = t_c * n
    out = {"points": points, "ranks": ranks, "cells_per_rank": n, "halo_cells_per_rank": n_h,
           "halo_per_cell": c_h, "bytes_per_halo_cell": b_h, "compute_seconds": compute}
    for name, (a, B) in {"cluster": (latency, bandwidth),
                         "this_machine": (m["latency"], m["bandwidth"])}.items():
        t = comm_time(a, B)
        out[f"{name}_communication_seconds"] = t
        out[f"{name}_efficiency"] = compute / (compute + t)
    return out


def report(r: dict) -> str:
    """The benchmark's lines: one per rank, the totals, the model."""
    lines = []
    for q in r["per_rank"]:
        lines.append("  ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                               for k, v in q.items()))
    head = {k: v for k, v in r.items() if k not in ("per_rank", "model")}
    lines.append("  ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                           for k, v in head.items()))
    if "model" in r:
        lines.append("model: " + "  ".join(f"{k}={v:.4g}" for k, v in r["model"].items()))
    return "\n".join(lines)
