"""The time loop: the Python API that the CLI is a thin wrapper of.

``run_case(path or dict, overrides=None)`` resolves the case, builds the law, the scheme
and the initial state, advances with one dt for all points (CFL), writes snapshots
(VTU + PVD), history.csv, checkpoints and the resolved case, and returns a :class:`Result`.
``run_case(None, overrides, restart=CHECKPOINT)`` goes on from a checkpoint
(``hybrid.io.checkpoint``) bit for bit, optionally with new ``time.*`` / ``output.*`` keys.

A run ends at ``time.t_end``, or earlier ("stopped", ``Result.stopped`` says why): at
``time.max_steps``, at ``time.max_wall_time``, or on SIGINT / SIGTERM, which finish the
current step first (a second SIGINT stops at once); a stopped run writes a checkpoint and a
final snapshot. A step whose result is not physical (``Scheme.unphysical``) raises
:class:`hybrid.errors.UnphysicalState` after writing the last good state and the offending one.
"""
from __future__ import annotations

import json
import math
from array import array
import signal
import sys
import threading
import time as _time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import hybrid
from hybrid.errors import CaseError, SolverError, UnphysicalState
from hybrid.io.case import load_case, restart_case
from hybrid.initial import exact_of, get_initial
from hybrid.mpi.comm import SERIAL
from hybrid.physics import Euler
from hybrid.schemes import get_scheme
from hybrid.time import get_integrator


@dataclass
class Result:
    """What a run produced. ``fields`` are the named primitive fields at ``coords``.

    ``stopped`` is "" when the run reached ``time.t_end``, else why it ended before (the CLI
    then exits with code 4). ``wall_time`` is the time loop's wall time, ``total_time`` that
    of the whole call (set-up, loop, output); ``compile_time`` of it went into compiling
    numba kernels (a first run only: later runs load them from the on-disk cache)."""

    case: dict
    time: float
    steps: int
    wall_time: float
    coords: np.ndarray
    fields: dict
    totals0: np.ndarray
    totals: np.ndarray
    outflow: np.ndarray
    drift: np.ndarray
    errors: dict = field(default_factory=dict)
    diagnostics: dict = field(default_factory=dict)
    run_dir: Path | None = None
    scheme: object = None
    state: dict | None = None
    stopped: str = ""
    compile_time: float = 0.0
    total_time: float = 0.0
    checkpoint: Path | None = None
    fallbacks: int = 0

    def summary(self) -> str:
        names = self.scheme.law.conserved_names if self.scheme is not None else []
        total = max(self.total_time, self.wall_time)
        clock = f"wall time {total:.2f} s"
        if self.compile_time > 0:
            clock += (f" (running {total - self.compile_time:.2f} s, compiling kernels "
                      f"{self.compile_time:.2f} s: first run only)")
        lines = [f"{self.case['name']}: t = {self.time:.6g} after {self.steps} steps, {clock}"]
        if self.stopped:
            lines.append(f"STOPPED before t_end = {self.case['time']['t_end']:.6g}: {self.stopped}")
        if self.fallbacks:
            lines.append(f"first-order fallback steps: {self.fallbacks}")
        lines.append("conservation drift (relative, boundary fluxes accounted): "
                     + ", ".join(f"{n} {d:.2e}" for n, d in zip(names, self.drift)))
        if self.errors:
            at = f" at t = {self.time:.6g}" if self.stopped else ""
            lines.append(f"L1 error vs exact{at}: "
                         + ", ".join(f"{k} {v:.4e}" for k, v in self.errors.items()))
        if self.diagnostics:
            lines.append(", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}"
                                   for k, v in self.diagnostics.items()))
        if self.run_dir is not None:
            lines.append(f"output: {self.run_dir}")
        return "\n".join(lines)


def make_law(case: dict):
    ph = case["physics"]
    return Euler(dim=ph["dim"], gamma=float(ph["gamma"]))


def build(case: dict, comm=SERIAL):
    """Resolved case -> (law, scheme, initial state, exact solution or None); on several
    MPI ranks, the scheme of this rank's share (``hybrid.mpi``)."""
    law = make_law(case)
    if comm.size > 1:
        from hybrid.mpi.schemes import distributed_scheme

        scheme = distributed_scheme(case, law, comm)
    else:
        scheme = get_scheme(case["scheme"]["name"]).from_case(case, law)
    ic = get_initial(case["initial"]["type"])
    state = scheme.initial_state(lambda x: ic.primitive(np.asarray(x), case["initial"], law))
    return law, scheme, state, exact_of(case, law)


#: below this many points a run uses one thread (unless told otherwise): a parallel kernel
#: launch costs more than it saves, and one-thread runs compile only the serial twins of the
#: parallel kernels (``hybrid.parallel``). Measured by ``python -m hybrid.studies.threads``:
#: on a 2-core machine shared at load 5-7, two threads lost at every size up to 160 000
#: points (a busy second core makes every parallel launch wait); the crossover on an idle
#: machine is still to be measured.
SERIAL_BELOW = 20_000


@contextmanager
def kernel_threads(n_points: int, threads: int | None = None):
    """Run numba kernels on ``threads`` threads, or (None) on one thread for small problems
    (fewer than SERIAL_BELOW points) and on all threads otherwise."""
    from numba import get_num_threads, set_num_threads

    check_threads(threads)
    before = get_num_threads()
    set_num_threads(threads if threads is not None else 1 if n_points < SERIAL_BELOW else before)
    try:
        yield
    finally:
        set_num_threads(before)


def check_threads(threads: int | None) -> None:
    """A thread count must be None (automatic) or 1..NUMBA_NUM_THREADS."""
    from numba import config

    if threads is not None and not (isinstance(threads, int) and
                                    1 <= threads <= config.NUMBA_NUM_THREADS):
        raise CaseError(f"threads = {threads!r}: must be an integer from 1 to "
                        f"{config.NUMBA_NUM_THREADS} (the most this process can use; "
                        "NUMBA_NUM_THREADS sets it, the default is the number of cores)")


def write_snapshot(writer, t, step, snap):
    """One snapshot of a scheme: a part per region where the scheme has several (hybrid)."""
    if "parts" in snap:
        for part, kw in snap["parts"].items():
            writer.snapshot(t, step, **kw, part=part)
    else:
        writer.snapshot(t, step, **snap)


def admissible(scheme, state) -> bool:
    """Finite state with positive density, pressure and volume everywhere."""
    return scheme.unphysical(state) is None


def drift_scale(wU, dim) -> np.ndarray:
    """sum_i |w_i U_i| per conserved quantity, the momentum components sharing
    sum_i |w_i rho_i v_i| (vector norm) + sum_i sqrt((w rho)_i (w E)_i): a component whose
    total is zero by symmetry (the y momentum of a planar shock tube), or a gas at rest, is
    then not measured against its own round-off."""
    a = np.abs(wU).sum(axis=0)
    a[1:1 + dim] = np.linalg.norm(wU[:, 1:1 + dim], axis=1).sum()
    # a gas at rest still has a momentum scale: its mass times a speed, sum_i sqrt((w rho)_i
    # (w E)_i), the geometric mean of the mass and energy scales (rho c w up to a constant)
    a[1:1 + dim] += np.sqrt(np.abs(wU[:, 0] * wU[:, -1])).sum()
    return a


def conservation_drift(totals0, totals, outflow, scale) -> np.ndarray:
    """|T(t) + outflow(t) - T(0)| / scale, per conserved quantity."""
    return np.abs(totals + outflow - totals0) / scale


# ----------------------------------------------------------------------------- stops, compiles
class StopSignals:
    """While active, SIGINT and SIGTERM only set ``reason`` (the loop stops after the step);
    a second SIGINT raises KeyboardInterrupt at once. Handlers are installed from the main
    thread only (elsewhere the signals keep their handlers), and not over a handler marked
    ``stops_at_once`` (``hybrid validate``'s: there a signal ends the whole command, not
    one run of a study)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.reason = ""
        self._old = {}

    def _handle(self, signum, frame):
        if self.reason and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.reason = f"{signal.Signals(signum).name} received"

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for s in self.SIGNALS:
                if not getattr(signal.getsignal(s), "stops_at_once", False):
                    self._old[s] = signal.signal(s, self._handle)
        return self

    def __exit__(self, *exc):
        for s, h in self._old.items():
            signal.signal(s, h)


class CompileWatch:
    """Time spent compiling numba kernels (numba's "numba:compile" events, outermost ones
    only: loading from the on-disk cache is not an event), and ``announce()`` called once,
    when the first compilation starts."""

    def __init__(self, announce=None):
        from numba.core import event

        self.seconds = 0.0
        self.kernels = 0
        self._depth = 0
        self._announce = announce
        watch = self

        class _Listener(event.Listener):
            def on_start(self, ev):
                if watch._depth == 0:
                    watch._t0 = _time.perf_counter()
                    if watch.kernels == 0 and watch._announce is not None:
                        watch._announce()
                watch._depth += 1

            def on_end(self, ev):
                watch._depth -= 1
                if watch._depth == 0:
                    watch.seconds += _time.perf_counter() - watch._t0
                    watch.kernels += 1

        self._listener = _Listener()
        self._event = event

    def __enter__(self):
        self._event.register("numba:compile", self._listener)
        return self

    def __exit__(self, *exc):
        self._event.unregister("numba:compile", self._listener)


# ----------------------------------------------------------------------------- the loop
class RunLoop:
    """One run: the resolved case, scheme, state, clock, output and checkpoints.

    Fresh (``checkpoint=None``) or continuing a :class:`hybrid.io.checkpoint.Checkpoint`
    (state, scheme warm starts, clock and output bookkeeping restored), it advances with
    :meth:`run` until ``t_end`` or a stop."""

    def __init__(self, case: dict, *, out_dir=None, write=True, max_steps=None,
                 checkpoint=None, progress=False, comm=SERIAL):
        self.case = case
        self.comm = comm
        tcfg, ocfg = case["time"], case["output"]
        self.tcfg, self.ocfg = tcfg, ocfg
        self.law, self.scheme, state, self.exact = build(case, comm)
        self.integrator = get_integrator(tcfg["integrator"])
        self.t_end = float(tcfg["t_end"])
        self.max_steps = int(max_steps if max_steps is not None else tcfg["max_steps"])
        self.fixed_dt = float(tcfg["dt"])
        if tcfg["positivity_fallback"] == "first_order" and not self.scheme.FIRST_ORDER_FALLBACK:
            raise CaseError(f"time.positivity_fallback = 'first_order': scheme "
                            f"'{self.scheme.name}' has no first-order fallback (use 'none')")
        self.progress = progress and comm.root
        n_snap = int(ocfg["snapshots"])
        schedule = [self.t_end * k / n_snap for k in range(1, n_snap)] if n_snap > 1 else []
        self.fallbacks = 0
        self.dt_since = array("d")  # the time steps since the last checkpoint
        self.keep_dt = bool(write and ocfg["checkpoint"])
        if checkpoint is None:
            self.state = state
            self.t, self.step = 0.0, 0
            self.dt_before = None  # the checkpoint holding the time steps before dt_since
            self.totals0 = self.scheme.totals(state)
            self.absolute = comm.sum(drift_scale(self.scheme.extensive(state), self.law.dim))
            self.snap_times = schedule
        else:
            self._restore(checkpoint, state, schedule)
        self.writer = None
        self.run_dir = None
        self.checkpoint_file = None
        if write:
            self._open_output(out_dir, checkpoint)

    # -- set-up ------------------------------------------------------------------------
    def _restore(self, ck, state0, schedule):
        from hybrid.io.checkpoint import CheckpointError

        if set(ck.state) != set(state0) or any(
                np.asarray(ck.state[k]).dtype != np.asarray(state0[k]).dtype for k in state0):
            raise CheckpointError(f"checkpoint '{ck.path}': its state ({', '.join(sorted(ck.state))})"
                                  f" does not fit scheme '{self.scheme.name}' of the case "
                                  f"({', '.join(sorted(state0))})")
        whole = {k: (v if v.ndim else v[()]) if isinstance(v, np.ndarray) else v
                 for k, v in ((k, ck.state[k]) for k in state0)}  # the scheme's key order
        self.state = self.scheme.restrict(whole, ck.gid)
        try:
            self.scheme.restore_arrays(ck.scheme, self.state)
        except (KeyError, ValueError, IndexError) as e:
            raise CheckpointError(f"checkpoint '{ck.path}' does not fit the scheme "
                                  f"'{self.scheme.name}' ({type(e).__name__}: {e})") from None
        if self.t_end < ck.time:
            raise CaseError(f"time: 't_end' = {self.t_end!r} is before the checkpoint's time "
                            f"{ck.time!r}")
        self.t, self.step = ck.time, ck.step
        self.dt_before = ck.path
        self.totals0, self.absolute = ck.totals0, ck.drift_scale
        if float(ck.case["time"]["t_end"]) == self.t_end:
            self.snap_times = schedule[ck.next_output_index:]
        else:
            self.snap_times = [s for s in schedule if s > self.t * (1 + 1e-12)]

    def _open_output(self, out_dir, ck):
        from hybrid.io.checkpoint import FILE_NAME
        from hybrid.io.output import Resume, RunWriter
        from hybrid.io.toml_write import dumps

        run_dir = Path(out_dir if out_dir is not None else self.ocfg["dir"])
        if run_dir.exists() and not run_dir.is_dir():
            raise CaseError(f"output folder '{run_dir}' is a file, not a folder")
        resume = None
        if ck is not None and run_dir.resolve() == ck.path.parent.resolve():
            resume = Resume(ck.entries, ck.snapshot_counts, ck.step)
        self.run_dir = run_dir
        provenance = {"version": hybrid.__version__, "case": self.case["name"],
                      "title": self.case["title"], **self.scheme.provenance()}
        if self.comm.size > 1:
            from hybrid.mpi.output import PieceWriter

            self.writer = PieceWriter(self.comm, run_dir, resume=resume, provenance=provenance)
        else:
            self.writer = RunWriter(run_dir, resume=resume, provenance=provenance)
        if resume is None and self.comm.root:
            (run_dir / FILE_NAME).unlink(missing_ok=True)
        self.checkpoint_file = run_dir / FILE_NAME
        self.writer.write_text("case.toml", dumps(self.case))

    # -- output ------------------------------------------------------------------------
    def snapshot(self):
        """Snapshot the state, unless the last snapshot is of this time already (a final or
        stop snapshot after a scheduled one, a restart from a final checkpoint)."""
        done = self.writer.snapshots
        if not (done and done[-1][0] == self.t):
            write_snapshot(self.writer, self.t, self.step, self.scheme.snapshot(self.state))

    def write_checkpoint(self, wall_time):
        from hybrid.io.checkpoint import Checkpoint, write_checkpoint

        scheme = self.scheme
        state = {k: np.asarray(v) for k, v in scheme.checkpoint_state(self.state).items()}
        rows, gid = scheme.row_sets(state), scheme.global_ids(self.state)
        if self.comm.size > 1:  # one file of the whole state, keyed on global ids
            from hybrid.mpi.checkpoint import gather_state

            state, gid = gather_state(self.comm, state, rows, gid)
        if self.comm.root:
            resume = self.writer.resume_point(self.step)
            n_done = len(self._schedule()) - len(self.snap_times)
            ck = Checkpoint(
                case=self.case, time=self.t, step=self.step, dt=self._dt_history(),
                next_output_index=n_done,
                next_output_time=self.snap_times[0] if self.snap_times else self.t_end,
                totals0=self.totals0, drift_scale=self.absolute, state=state, rows=rows,
                gid=gid, scheme=scheme.checkpoint_arrays(self.state), entries=resume.entries,
                snapshot_counts=resume.counts, wall_time=wall_time)
            write_checkpoint(self.checkpoint_file, ck, self.run_dir)
        self.comm.barrier()  # the file is whole before any rank goes on
        self.dt_before, self.dt_since = self.checkpoint_file, array("d")
        self._last_checkpoint = _time.perf_counter()

    def _dt_history(self) -> np.ndarray:
        """Every accepted dt so far: those of the last checkpoint (read back from it, so that
        memory does not grow with the steps) and those since."""
        from hybrid.io.checkpoint import read_dt

        before = read_dt(self.dt_before) if self.dt_before is not None else np.empty(0)
        return np.concatenate([before, np.asarray(self.dt_since, dtype=np.float64)])

    def _schedule(self):
        n_snap = int(self.ocfg["snapshots"])
        return [self.t_end * k / n_snap for k in range(1, n_snap)] if n_snap > 1 else []

    # -- the guard ---------------------------------------------------------------------
    def _keep_last_good(self, new=None, t_new=None) -> str:
        """Write the last good state (snapshot and checkpoint) and, if given, the offending
        state ``new`` at ``t_new`` (outside the collection); return where they are."""
        if self.writer is None:
            return ""
        self.snapshot()
        if self.ocfg["checkpoint"]:
            self.write_checkpoint(0.0)
        where = f"; last good state (t = {self.t:.6g}, step {self.step}) written to {self.run_dir}"
        if new is not None:
            try:  # (the snapshot itself may fail: non-finite positions have no neighbours)
                snap = self.scheme.snapshot(new)
                parts = snap["parts"] if "parts" in snap else {"": snap}
                bad = []
                for part, kw in parts.items():
                    bad.append(self.writer.write_vtu(
                        self.run_dir / f"unphysical{'_' + part if part else ''}"
                                       f"_{self.step + 1:05d}.vtu", t_new, self.step + 1, **kw))
                where += f", the offending one to {' and '.join(map(str, bad))}"
            except Exception:  # noqa: BLE001 - a broken state need not be writable
                pass
        return where

    def _unphysical(self, new, dt, v):
        """Stop on the unphysical ``new`` state (``Violation`` v): one line naming time,
        step, region, index and position, after writing the last good and the offending state."""
        where = self._keep_last_good(new, self.t + dt)
        pos = ", ".join(f"{c:.6g}" for c in np.atleast_1d(v.position))
        raise self._everywhere(UnphysicalState(
            f"unphysical state at t = {self.t + dt:.6g} (step {self.step + 1}): {v.region} "
            f"{v.index} at x = ({pos}) has {v.what} = {v.value:.6g}{where}; {self._hint()}"))

    @staticmethod
    def _everywhere(error):
        """``error``, marked as raised by every rank alike (the guard's decisions are
        reductions over all ranks): the command prints it once, no abort."""
        error.collective = True
        return error

    def _hint(self):
        fallback = ("" if self.tcfg["positivity_fallback"] != "none" or
                    not self.scheme.FIRST_ORDER_FALLBACK else
                    ", or set time.positivity_fallback = 'first_order'")
        if self.fixed_dt > 0:
            try:
                cfl_dt = f" (time.cfl = {self.tcfg['cfl']} gives dt = " \
                         f"{self.scheme.max_dt(self.state, float(self.tcfg['cfl'])):.3g} here)"
            except Exception:
                cfl_dt = ""
            return (f"the time step is fixed by time.dt = {self.fixed_dt:.6g}: try a smaller "
                    f"time.dt, or time.dt = 0 for the CFL condition{cfl_dt}{fallback}")
        return f"try a smaller time.cfl (now {self.tcfg['cfl']}){fallback}"

    # -- stepping ----------------------------------------------------------------------
    def time_step(self) -> float:
        """The next dt: fixed or CFL, clipped to t_end and to the next snapshot time."""
        t, tcfg = self.t, self.tcfg
        dt = self.fixed_dt or self.scheme.max_dt(self.state, float(tcfg["cfl"]))
        floor = float(tcfg["dt_min"]) or 1e-12 * self.t_end
        if not (dt > floor and math.isfinite(dt)):
            where = self._keep_last_good()
            raise self._everywhere(UnphysicalState(f"time step collapsed at t = {t:.6g} (step {self.step}): dt = "
                                  f"{dt:.3g}, below time.dt_min = {floor:.3g}{where}; {self._hint()}"))
        dt = min(dt, self.t_end - t)
        st = self.snap_times
        if st and t + dt > st[0] and st[0] - t > 1e-12 * self.t_end:
            dt = st[0] - t
        return dt

    def advance(self, dt):
        """One accepted step of size dt (the first-order fallback if selected and needed)."""
        scheme, state, t = self.scheme, self.state, self.t
        scheme.prepare_step(state, t, dt)
        new = self.integrator(state, t, dt, scheme.rhs, scheme.after_stage)
        bad = scheme.unphysical(new)
        if bad is not None and self.tcfg["positivity_fallback"] == "first_order":
            with scheme.first_order():
                scheme.prepare_step(state, t, dt)
                new = self.integrator(state, t, dt, scheme.rhs, scheme.after_stage)
            self.fallbacks += 1
            bad = scheme.unphysical(new)
        if bad is not None:
            self._unphysical(new, dt, bad)
        if self.keep_dt:
            self.dt_since.append(dt)
        self.t = t + dt
        self.step += 1
        self.state = scheme.between_steps(new, self.t)

    def run(self, stop: StopSignals | None = None, compile_watch: CompileWatch | None = None) -> Result:
        names = self.law.conserved_names
        writer, ocfg = self.writer, self.ocfg
        if writer is not None and self.step == 0:
            self.snapshot()
            if ocfg["history"]:
                writer.history(0, 0.0, 0.0, self.totals0, names)
        every = int(ocfg["checkpoint_steps"]) if ocfg["checkpoint"] else 0
        every_s = float(ocfg["checkpoint_seconds"]) if ocfg["checkpoint"] else 0.0
        max_wall = float(self.tcfg["max_wall_time"])
        bar = None
        stopped = ""
        wall0 = self._last_checkpoint = _time.perf_counter()
        try:
            while self.t < self.t_end * (1 - 1e-14) and self.step < self.max_steps:
                dt = self.time_step()
                self.advance(dt)
                if writer is not None:
                    if ocfg["history"]:
                        writer.history(self.step, self.t, dt, self.scheme.totals(self.state), names)
                    st = self.snap_times
                    if st and self.t >= st[0] * (1 - 1e-12):
                        st.pop(0)
                        self.snapshot()
                now = _time.perf_counter()
                # what the clocks and signals decide, decided by all ranks at once
                due, signalled, late = self._any(
                    bool(every_s and now - self._last_checkpoint >= every_s),
                    bool(stop is not None and stop.reason), bool(max_wall and now - wall0 >= max_wall))
                if writer is not None and ((every and self.step % every == 0) or due):
                    self.write_checkpoint(now - wall0)
                if self.progress:
                    bar = self._progress(bar, dt)
                if signalled:
                    stopped = (stop.reason if stop is not None and stop.reason
                               else "a signal received by another MPI rank")
                    break
                if late:
                    stopped = f"time.max_wall_time = {max_wall:g} s reached"
                    break
        except (SolverError, KeyboardInterrupt):
            if writer is not None:
                writer.close()
            raise
        finally:
            if bar is not None:
                bar.close()
        wall = _time.perf_counter() - wall0
        if not stopped and self.t < self.t_end * (1 - 1e-14):
            stopped = f"step limit reached (max_steps = {self.max_steps})"
        return self._finish(wall, stopped, compile_watch)

    def _any(self, *flags) -> list[bool]:
        """Each flag or-ed over all ranks (one reduction; itself on one rank)."""
        if self.comm.size == 1:
            return list(flags)
        return [bool(v > 0) for v in self.comm.sum(np.array(flags, dtype=np.float64))]

    def _progress(self, bar, dt):
        """The progress bar, started after the first step (so that its rate, hence its ETA,
        does not include the first step's kernel compilation)."""
        if bar is None:
            from tqdm import tqdm

            return tqdm(total=self.t_end, initial=self.t, unit="t", file=sys.stderr, leave=False,
                        bar_format="{l_bar}{bar}| t={n:.4g}/{total:.4g} [{elapsed}<{remaining}]")
        bar.update(dt)
        return bar

    def _finish(self, wall, stopped, compile_watch) -> Result:
        scheme, state, law = self.scheme, self.state, self.law
        names = law.conserved_names
        totals = scheme.totals(state)
        outflow = scheme.total_outflow(state)
        scale = np.maximum(np.maximum(self.absolute, self.comm.sum(
            drift_scale(scheme.extensive(state), law.dim))), 1e-300)
        drift = conservation_drift(self.totals0, totals, outflow, scale)
        errors = scheme.l1_errors(state, self.exact, self.t) if self.exact is not None else {}
        diagnostics = scheme.diagnostics(state)
        W = scheme.primitive(state)
        compile_time = compile_watch.seconds if compile_watch is not None else 0.0
        result = Result(case=self.case, time=self.t, steps=self.step, wall_time=wall,
                        coords=scheme.points(state), fields=law.primitive_fields(W),
                        totals0=self.totals0, totals=totals, outflow=outflow, drift=drift,
                        errors=errors, diagnostics=diagnostics, run_dir=self.run_dir,
                        scheme=scheme, state=state,
                        stopped=stopped, compile_time=compile_time, fallbacks=self.fallbacks)
        if self.writer is not None:
            self.snapshot()
            if self.ocfg["checkpoint"]:
                self.write_checkpoint(wall)
                result.checkpoint = self.checkpoint_file
            self.writer.write_text("summary.json", json.dumps({
                "case": self.case["name"], "time": self.t, "steps": self.step,
                "wall_time": wall, "compile_time": compile_time, "stopped": stopped,
                "drift": dict(zip(names, drift.tolist())), "l1_errors": errors,
                "diagnostics": diagnostics,
            }, indent=2))
            self.writer.close()
        return result


def run_case(case, overrides=None, out_dir=None, write=True, progress=False,
             max_steps=None, restart=None, threads=None, announce=None) -> Result:
    """Run a case (path or dict) to ``time.t_end`` and return the result; ``Result.stopped``
    says whether and why it ended before (``max_steps``, ``time.max_wall_time``, a signal).

    restart  : a checkpoint file or run folder to continue from (``case`` is then ignored and
               may be None; ``overrides`` may change ``time.*`` and ``output.*`` keys); the
               output goes on in the checkpoint's folder unless ``out_dir`` names another
    threads  : numba threads (default: one below SERIAL_BELOW points, else all)
    announce : called with a message when numba starts compiling kernels (first run only)
    """
    from hybrid.mpi.comm import collective, world

    check_threads(threads)
    comm = world()
    announce = announce if comm.root else None
    t0 = _time.perf_counter()

    def compiling():  # the resolved case by then (``case`` is rebound below)
        scheme = case.get("scheme", {}) if isinstance(case, dict) else {}
        what = "/".join(str(scheme[k]) for k in ("name", "flux") if k in scheme)
        announce(f"compiling kernels{' for ' + what if what else ''}, first run only "
                 "(cached for later runs)")

    watch = CompileWatch(None if announce is None else compiling)
    with watch, StopSignals() as stop:
        with collective(comm):  # every rank sets up, or all stop with the first error
            ck = None
            if restart is not None:
                from hybrid.io.checkpoint import read_checkpoint

                ck = read_checkpoint(restart)
                case = restart_case(ck.case, overrides)
                if out_dir is None:
                    out_dir = ck.path.parent
            else:
                case = load_case(case, overrides)
            with kernel_threads(0, threads):  # set-up: one thread unless told (size unknown)
                loop = RunLoop(case, out_dir=out_dir, write=write, max_steps=max_steps,
                               checkpoint=ck, progress=progress, comm=comm)
        n_points = comm.sum(float(loop.scheme.extensive(loop.state).shape[0]))
        with kernel_threads(int(n_points), threads):
            result = loop.run(stop, watch)
    result.total_time = _time.perf_counter() - t0
    return result



def exact_for_run(run_dir):
    """The exact solution ``exact(x, t) -> dict of fields`` of a finished run, or None."""
    import tomllib

    with open(Path(run_dir) / "case.toml", "rb") as f:
        return exact_fields(tomllib.load(f))


def exact_fields(case: dict):
    """``exact(x, t) -> dict of fields`` of a resolved case, or None without an exact
    solution; x (M, k) points, padded with zeros to the case's dimension."""
    law = make_law(case)
    W_exact = exact_of(case, law)
    if W_exact is None:
        return None

    def exact(x, t):
        x = np.asarray(x, dtype=float)
        x = x[:, None] if x.ndim == 1 else x
        pts = np.zeros((x.shape[0], law.dim))
        k = min(law.dim, x.shape[1])
        pts[:, :k] = x[:, :k]
        return law.primitive_fields(W_exact(pts, t))

    return exact
