"""``mpiexec -n K hybrid bench --mpi``: where the time of an MPI finite-volume step goes.

The 2D benchmark case (``hybrid.bench.fv2d_case``: ~200k periodic triangles, MUSCL + HLLC,
SSP-RK2), one thread per rank unless told. Alternating, ``repeats`` times: (A) rank 0 alone
runs the serial scheme while the other ranks wait, (B) every rank runs its share; medians.
Per rank, a step of (B) splits into

    compute    the rates on the rank's cells (``rhs``)
    halo       packing, posting and unpacking the halo rows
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
    """Wall time of ``steps`` CFL steps (dt reduced as the run loop does)."""
    s = state
    t0 = time.perf_counter()
    for _ in range(steps):
        dt = scheme.max_dt(s, 0.5)
        scheme.prepare_step(s, 0.0, dt)
        s = integrator(s, 0.0, dt, scheme.rhs, scheme.after_stage)
        scheme.unphysical(s)
    return time.perf_counter() - t0


def bench_fv2d_mpi(repeats=5, size="full", steps=5, threads=1):
    """The breakdown above; rank 0 returns the figures (other ranks: None)."""
    from numba import set_num_threads

    from hybrid.bench import fv2d_case
    from hybrid.mpi.comm import world
    from hybrid.run import build
    from hybrid.time import get_integrator

    comm = world()
    set_num_threads(threads)
    case = fv2d_case(size, "ssp_rk2")
    integrator = get_integrator("ssp_rk2")
    _, scheme, state, _ = build(case, comm)
    serial = build(case)[1:3] if comm.root else None
    _steps(scheme, state, integrator, 1)  # JIT warm-up
    if serial is not None:
        _steps(*serial, integrator, 1)
    link = ping_pong(comm)
    t_serial, t_par, parts = [], [], []
    for _ in range(repeats):
        comm.barrier()
        if serial is not None and comm.size > 1:
            t_serial.append(_steps(*serial, integrator, steps) / steps)
        comm.barrier()
        if comm.size > 1:
            h, c = scheme.halo, comm
            h.seconds = h.wait_seconds = c.reduce_seconds = scheme.compute_seconds = 0.0
            h.bytes = h.messages = h.exchanges = 0
        wall = _steps(scheme, state, integrator, steps) / steps
        t_par.append(wall)
        if comm.size > 1:
            parts.append({"step": wall, "compute": scheme.compute_seconds / steps,
                          "halo": (h.seconds - h.wait_seconds) / steps,
                          "wait": (h.wait_seconds + c.reduce_seconds) / steps})
    mine = {"rank": comm.rank, "step": statistics.median(t_par)}
    if comm.size > 1:
        for k in ("compute", "halo", "wait"):
            mine[k] = statistics.median(p[k] for p in parts)
        mine["other"] = mine["step"] - mine["compute"] - mine["halo"] - mine["wait"]
        mine.update(owned=scheme.n_owned, halo_cells=int(scheme.mesh.n_cells - scheme.n_owned),
                    bytes_per_exchange=h.bytes / max(h.exchanges, 1),
                    messages_per_exchange=h.messages / max(h.exchanges, 1))
    ranks = comm.gather(mine)
    if not comm.root:
        return None
    cells = int(sum(r.get("owned", scheme.mesh.n_cells) for r in ranks))
    out = {"benchmark": "fv2d_mpi", "cells": cells, "ranks": comm.size, "threads": threads,
           "seconds_per_step": max(r["step"] for r in ranks), "per_rank": ranks, **link}
    if comm.size > 1:
        out["serial_seconds_per_step"] = statistics.median(t_serial)
        out["speedup"] = out["serial_seconds_per_step"] / out["seconds_per_step"]
        out["halo_and_wait_share"] = max((r["halo"] + r["wait"]) / r["step"] for r in ranks)
        out["cpu_seconds_per_cell_step"] = out["serial_seconds_per_step"] / cells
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
    t_c = m["cpu_seconds_per_cell_step"]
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
