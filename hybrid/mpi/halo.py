"""Halo exchange: the rows of the cells (or points) a rank holds but does not own are copied
from their owners before every stage.

    plan = HaloPlan.build(comm, gids, n_owned, owner_of_halo)
    plan.exchange(a)      a[halo rows] <- the owners' rows, for any (n_local, ...) array

The plan is set up once with one all-to-all of global ids: every rank tells each owner which
of its rows it holds as halo, sorted by global id; the messages are then plain arrays of
rows (non-blocking sends and receives). ``seconds`` is the time spent in exchanges,
``wait_seconds`` the part of it spent waiting for the neighbours' rows (``Waitall``);
``bytes`` and ``messages`` count what this rank received.
"""
from __future__ import annotations

import time

import numpy as np


class HaloPlan:
    def __init__(self, comm, send: dict[int, np.ndarray], recv: dict[int, np.ndarray]):
        self.comm = comm
        self.send = send  # rank -> local rows to send
        self.recv = recv  # rank -> local rows to fill
        self.seconds = 0.0
        self.wait_seconds = 0.0
        self.exchanges = 0
        self.messages = 0
        self.bytes = 0

    @classmethod
    def build(cls, comm, gids: np.ndarray, n_owned: int, halo_owner: np.ndarray) -> "HaloPlan":
        """Rows ordered owned first: gids (n_local,) global ids of the local rows (owned
        ascending, then the halo), halo_owner (n_local - n_owned,) the rank owning each halo
        row."""
        n = gids.shape[0]
        return cls.of_rows(comm, gids, np.arange(n_owned), np.arange(n_owned, n), halo_owner)

    @classmethod
    def of_rows(cls, comm, gids, owned_rows, halo_rows, halo_owner) -> "HaloPlan":
        """Any row order: ``owned_rows`` (ascending global id) and ``halo_rows`` index the
        local rows, ``halo_owner`` the rank owning each halo row."""
        recv, asks = {}, [np.empty(0, dtype=np.int64)] * comm.size
        for q in np.unique(halo_owner):
            rows = halo_rows[halo_owner == q]
            rows = rows[np.argsort(gids[rows], kind="stable")]
            recv[int(q)] = rows
            asks[int(q)] = gids[rows]
        asked = comm.alltoall(asks)
        owned = gids[owned_rows]  # ascending
        send = {q: owned_rows[np.searchsorted(owned, want)].astype(np.int64)
                for q, want in enumerate(asked) if len(want)}
        return cls(comm, send, recv)

    def exchange(self, a: np.ndarray) -> None:
        """a[recv rows] <- the owners' rows, in place."""
        t0 = time.perf_counter()
        MPI = self.comm.MPI
        comm = self.comm.comm
        requests, buffers = [], []
        for q, rows in self.recv.items():
            buf = np.empty((rows.shape[0],) + a.shape[1:], dtype=a.dtype)
            buffers.append((rows, buf))
            requests.append(comm.Irecv(buf, source=q, tag=7))
            self.bytes += buf.nbytes
        sent = []
        for q, rows in self.send.items():
            buf = np.ascontiguousarray(a[rows])
            sent.append(buf)
            requests.append(comm.Isend(buf, dest=q, tag=7))
        t1 = time.perf_counter()
        MPI.Request.Waitall(requests)
        self.wait_seconds += time.perf_counter() - t1
        for rows, buf in buffers:
            a[rows] = buf
        self.exchanges += 1
        self.messages += len(self.recv)
        self.seconds += time.perf_counter() - t0
