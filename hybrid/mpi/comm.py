"""The communicator of a run: reductions, halo messages and the one-line abort.

A one-process run uses ``SERIAL`` (identity reductions) and never imports mpi4py. Under
``mpiexec`` (an MPI launcher sets its world size in the environment) ``world()`` wraps
``mpi4py.MPI.COMM_WORLD``; mpi4py is the optional extra ``pip install "hybrid[mpi]"``.
"""
from __future__ import annotations

import os
import time
from contextlib import contextmanager

import numpy as np

from hybrid.errors import CaseError

#: environment variables by which MPI launchers (Open MPI; MPICH, Intel MPI and other PMI
#: launchers) tell a process the size of its world
SIZE_VARIABLES = ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE")


def launched_size() -> int:
    """The number of ranks the launcher started (1 outside mpiexec), from the environment."""
    for name in SIZE_VARIABLES:
        value = os.environ.get(name, "")
        if value.isdigit():
            return int(value)
    return 1


class SerialComm:
    """One process: every reduction is the identity."""

    rank = 0
    size = 1
    root = True

    def sum(self, a):
        return a

    def min(self, x):
        return x

    def max(self, x):
        return x

    def any(self, flag: bool) -> bool:
        return bool(flag)

    def barrier(self):
        pass

    def bcast(self, obj):
        return obj

    def gather(self, obj):
        return [obj]

    def allgather(self, obj):
        return [obj]


SERIAL = SerialComm()


class MPIComm:
    """``mpi4py`` COMM_WORLD: reductions over all ranks (sums of float arrays by
    ``MPI.SUM``: their value may differ from the serial sum in the last bits, which is why
    no field depends on one), halo messages, abort."""

    def __init__(self, comm):
        from mpi4py import MPI

        self.MPI = MPI
        self.comm = comm
        self.rank = comm.Get_rank()
        self.size = comm.Get_size()
        self.root = self.rank == 0
        self.reduce_seconds = 0.0  # time in sum / min / any (waiting for the slowest rank)

    def sum(self, a):
        t0 = time.perf_counter()
        a = np.asarray(a, dtype=np.float64)
        out = np.empty_like(a)
        self.comm.Allreduce(np.ascontiguousarray(a), out, op=self.MPI.SUM)
        self.reduce_seconds += time.perf_counter() - t0
        return out if out.ndim else float(out)

    def min(self, x):
        t0 = time.perf_counter()
        m = self.comm.allreduce(float(x), op=self.MPI.MIN)
        self.reduce_seconds += time.perf_counter() - t0
        return m

    def max(self, x):
        return self.comm.allreduce(float(x), op=self.MPI.MAX)

    def any(self, flag: bool) -> bool:
        t0 = time.perf_counter()
        out = bool(self.comm.allreduce(bool(flag), op=self.MPI.LOR))
        self.reduce_seconds += time.perf_counter() - t0
        return out

    def barrier(self):
        self.comm.Barrier()

    def bcast(self, obj):
        return self.comm.bcast(obj, root=0)

    def gather(self, obj):
        return self.comm.gather(obj, root=0)

    def allgather(self, obj):
        return self.comm.allgather(obj)

    def alltoall(self, objs):
        return self.comm.alltoall(objs)

    def abort(self, code: int):
        self.comm.Abort(code)


def world():
    """The run's communicator: ``SERIAL`` outside mpiexec, else COMM_WORLD (one line if
    mpi4py is missing)."""
    size = launched_size()
    if size <= 1:
        return SERIAL
    try:
        from mpi4py import MPI
    except ImportError:
        raise CaseError(f"this run was started on {size} MPI ranks but mpi4py is not "
                        "installed: pip install \"hybrid[mpi]\"") from None
    return MPIComm(MPI.COMM_WORLD)


@contextmanager
def collective(comm):
    """Within the block every rank does the same work (set-up): if any rank raises, every
    rank raises the first failing rank's error, marked ``collective`` (so that the command
    prints it once and every rank exits with its code, no abort needed)."""
    error = None
    try:
        yield
    except Exception as e:  # noqa: BLE001 - handed to every rank below
        error = e
    if comm.size == 1:
        if error is not None:
            raise error
        return
    errors = comm.allgather(None if error is None else _portable(error))
    first = next((e for e in errors if e is not None), None)
    if first is not None:
        first.collective = True
        raise first


def _portable(error):
    """``error``, or (if it cannot be pickled) a RuntimeError with its one-line text."""
    import pickle

    try:
        pickle.dumps(error)
        return error
    except Exception:  # noqa: BLE001
        return RuntimeError(f"{type(error).__name__}: {' '.join(str(error).split())}")


def report(line: str, code: int, error: BaseException) -> int:
    """Print ``line`` (stderr) for an error of a run: once (rank 0) if every rank has it
    (``collective``, the guard's stops), else on this rank, then end every rank
    (MPI_Abort with ``code``: no rank is left waiting). Returns ``code``."""
    import sys

    size = launched_size()
    if size <= 1 or getattr(error, "collective", False):
        if size <= 1 or _world_rank() == 0:
            print(line, file=sys.stderr, flush=True)
        return code
    print(line, file=sys.stderr, flush=True)
    from mpi4py import MPI

    MPI.COMM_WORLD.Abort(code)
    return code


def _world_rank() -> int:
    from mpi4py import MPI

    return MPI.COMM_WORLD.Get_rank()
