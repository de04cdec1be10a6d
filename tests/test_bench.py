"""The benchmarks' measuring instruments (``hybrid.bench``): figures, not timings, are checked."""
import time

import numpy as np
import pytest
from numba import get_num_threads, njit, prange, set_num_threads

from hybrid.bench import kernel_timer
from hybrid.parallel import threaded


@njit(cache=True)
def _spin(a, rounds):
    """Work that takes a known while: rounds passes of sin over a."""
    s = 0.0
    for _ in range(rounds):
        for k in range(a.shape[0]):
            s += np.sin(a[k])
    return s


@njit(cache=True)
def _outer(a, rounds):
    """A kernel calling a kernel: one native call, timed once."""
    return _spin(a, rounds)


@threaded(cache=True)
def _spin_threaded(a, rounds):
    s = 0.0
    for _ in prange(rounds):
        s += _spin(a, 1)
    return s


KERNELS = (_spin,)                  # a module-level tuple of kernels
TABLE = {"spin": _spin}             # a table of kernels


def _closure():
    k = _spin
    return lambda a, rounds: k(a, rounds)


class _Holder:
    def __init__(self):
        self.kernel = _spin


def test_kernel_timer_counts_kernels_however_reached():
    """Every path from Python into a kernel is timed: through a tuple, a dict, a closure, an
    instance attribute, a ``Threaded`` twin, and a kernel calling a kernel (counted once).
    Each call is ~5 ms of native work against ~1 us of Python, so the time inside kernels
    must be >= 95% of the wall time of the calls, and never more than it. (Patching the
    modules' attributes, as before, missed the tuple and the closure: 0% for those.)"""
    a = np.linspace(0.0, 1.0, 20_000)
    rounds = 10
    paths = [lambda: KERNELS[0](a, rounds), lambda: TABLE["spin"](a, rounds),
             _closure(), lambda: _Holder().kernel(a, rounds), lambda: _spin_threaded(a, rounds),
             lambda: _outer(a, rounds)]
    for p in paths:  # JIT warm-up
        p() if p.__code__.co_argcount == 0 else p(a, rounds)
    for p in paths:
        call = (lambda p=p: p()) if p.__code__.co_argcount == 0 else (lambda p=p: p(a, rounds))
        with kernel_timer(prefix=__name__) as spent:
            t0 = time.perf_counter()
            for _ in range(4):
                call()
            wall = time.perf_counter() - t0
        assert 0.95 * wall <= spent[0] <= wall
    # and the dispatchers are themselves again afterwards
    assert type(_spin).__name__ == "CPUDispatcher"


def _perf_jit_share(run):
    """(share of the CPU samples in JIT-compiled code and numba's dispatcher, the samples
    line, what ``run()`` returned) of ``run()`` run while ``perf record`` samples this
    process at 499 Hz, or None without a working perf."""
    import os
    import shutil
    import signal
    import subprocess
    import tempfile

    if shutil.which("perf") is None:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        data = os.path.join(tmp, "perf.data")
        rec = subprocess.Popen(["perf", "record", "-F", "499", "-p", str(os.getpid()), "-o", data],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(1.0)  # attached (no samples while this process sleeps)
        out = run()
        rec.send_signal(signal.SIGINT)  # perf writes its data and stops
        rec.wait(30)
        if not os.path.exists(data):
            return None
        rep = subprocess.run(["perf", "report", "-i", data, "--sort", "dso", "--stdio",
                              "--percentage", "relative"], capture_output=True, text=True)
    shares = [float(line.split("%")[0]) / 100 for line in rep.stdout.splitlines()
              if ("[JIT]" in line or "_dispatcher" in line) and "%" in line]
    samples = [line for line in rep.stdout.splitlines() if line.startswith("# Samples")]
    if rep.returncode != 0 or not samples:
        return None
    return sum(shares), samples[0], out


@pytest.mark.slow  # a timing comparison: on a loaded machine the two shares drift apart
def test_outside_fraction_agrees_with_a_sampling_profile():
    """On a small fv2d_hancock problem on one thread (MUSCL-Hancock on 7200 triangles), the
    share of the steps outside numba kernels from ``kernel_timer`` agrees within 0.05 with an
    independent measure: the share of perf's CPU samples outside JIT-compiled code and
    numba's dispatcher (the Python interpreter, numpy, libc, the OS). Measured on a loaded
    2-core machine: timer 0.03-0.05, perf 0.05-0.08. A timer that missed the gradients or
    the face fluxes (0.68 and 0.25 of a step) fails it; the tuple and closure paths are
    checked one by one above."""
    import pytest

    from hybrid.io.case import load_case
    from hybrid.run import build
    from hybrid.time import get_integrator

    case = load_case({
        "title": "t", "description": "t", "reference": "t", "name": "t", "physics": {"dim": 2},
        "mesh": {"type": "rectangle", "cells": [60, 60], "bounds": [[0, 10], [0, 10]],
                 "element": "tri", "periodic": ["x", "y"]},
        "initial": {"type": "isentropic_vortex"},
        "scheme": {"name": "fv", "flux": "hllc", "order": 2, "limiter": "barth_jespersen"},
        "time": {"t_end": 1.0, "integrator": "hancock"}})
    law, scheme, state, _ = build(case)
    integrator = get_integrator("hancock")
    dt = scheme.max_dt(state, 0.5)
    for _ in range(2):  # JIT warm-up
        scheme.prepare_step(state, 0.0, dt)
        state = integrator(state, 0.0, dt, scheme.rhs, scheme.after_stage)

    def steps():
        s = state
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < 4.0:
            scheme.prepare_step(s, 0.0, dt)
            s = integrator(s, 0.0, dt, scheme.rhs, scheme.after_stage)
        return 1.0 - spent[0] / (time.perf_counter() - t0)

    threads = get_num_threads()
    set_num_threads(1)  # serial kernels: no worker threads waiting in the threading layer
    try:
        with kernel_timer() as spent:  # its set-up and tear-down outside the profile
            got = _perf_jit_share(steps)
    finally:
        set_num_threads(threads)
    if got is None:
        pytest.skip("perf cannot sample this process here")
    jit, samples, outside = got
    print(f"outside numba: timer {outside:.4f}, perf {1.0 - jit:.4f} ({samples})")
    assert abs(outside - (1.0 - jit)) <= 0.05, (outside, 1.0 - jit, samples)


def test_fv1d_accuracy_fit_predicts_an_unseen_resolution():
    """bench fv1d_accuracy's power law (fitted on N = 200-400, 'small') places L1 = 5e-4 at
    N* ~ 720; a run at the even N nearest N* (outside the fit) has L1 within 20% of 5e-4: N L1
    swings by +-10-12% from one even N to the next (the waves' phase on the grid,
    ``hybrid.studies.fv.sod_1d_reference``), and the fit extrapolates by a factor 2."""
    from hybrid.bench import FV1D_TARGET_L1, bench_fv1d_accuracy
    from hybrid.io.cases import find_case
    from hybrid.run import run_case

    r = bench_fv1d_accuracy(repeats=1, size="small")
    assert 0.7 <= r["order"] <= 1.1, r  # Sod: L1 order below 1 (the contact, Toro 2009 §14)
    n = 2 * round(r["cells_at_target"] / 2)
    e = run_case(find_case("sod_fv"), overrides={"mesh.cells": [n]}, write=False).errors["density"]
    assert abs(e / FV1D_TARGET_L1 - 1.0) <= 0.2, (n, e, r)
    assert r["cpu_seconds_at_target"] > 0.0


def test_fv2d_accuracy_measures_the_vortex_study_l1():
    """bench fv2d_accuracy ('small': levels 0-1 to t = 2) scores a level by the vortex
    study's measure (L1 against exact triangle averages, ``vortex_run``), bit for bit, and
    its power law gives the scheme's second order on this smooth flow."""
    from hybrid.bench import bench_fv2d_accuracy
    from hybrid.studies.fv import vortex_run

    r = bench_fv2d_accuracy(repeats=1, size="small")
    assert r["l1_density"][0] == vortex_run(0, t_end=2.0)["density"], r
    assert 1.8 <= r["order"] <= 2.3, r
    assert r["threads"] == 1 and min(r["cpu_seconds"]) > 0.0


def test_fv2d_accuracy_with_hancock_converges_at_second_order():
    """bench fv2d_accuracy_hancock ('small': levels 0-1 to t = 2, MUSCL-Hancock at CFL 1):
    second order on the smooth vortex against exact triangle averages, in fewer steps than
    the shipped SSP-RK3 at CFL 0.6."""
    from hybrid.bench import bench_fv2d_accuracy, bench_fv2d_accuracy_hancock

    r = bench_fv2d_accuracy_hancock(repeats=1, size="small")
    assert 1.8 <= r["order"] <= 2.3, r
    assert r["threads"] == 1 and min(r["cpu_seconds"]) > 0.0
    rk3 = bench_fv2d_accuracy(repeats=1, size="small")
    assert all(a < b for a, b in zip(r["steps"], rk3["steps"])), (r, rk3)


def test_fv2d_accuracy_on_squares_converges_at_second_order():
    """bench fv2d_accuracy_quad ('small': 32^2 and 48^2 squares to t = 2, MUSCL-Hancock at a
    Courant sum of 0.6): second order on the smooth vortex, against exact cell averages."""
    from hybrid.bench import bench_fv2d_accuracy_quad

    r = bench_fv2d_accuracy_quad(repeats=1, size="small")
    assert r["cells"] == [32 * 32, 48 * 48], r
    assert 1.8 <= r["order"] <= 2.6, r
    assert r["threads"] == 1 and min(r["cpu_seconds"]) > 0.0
