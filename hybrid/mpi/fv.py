"""The finite volumes of one MPI rank (docs/mpi.md).

A rank holds its owned cells (rows 0..n_owned-1, ascending global id) and two layers of
halo cells (``hybrid.mpi.partition``), on the local mesh of ``hybrid.mpi.submesh``; it
runs the serial ``FiniteVolume`` kernels on that mesh unchanged. Before every rate the
halo rows of w U are the owners' (``HaloPlan.exchange`` after every stage; the initial
state is set everywhere from the case). A face between two ranks is computed by both from
the same states in the same order, so both get the same flux bit for bit and the totals
change only through the global boundary. Every owned cell sees the stencil, the faces and
the summation order of the serial run, so the fields are the serial ones bit for bit.

Reductions: dt (a min, exact), the guard (any rank), totals, outflow and errors (float sums
over ranks, whose last bits depend on the rank count; no field reads them).
"""
from __future__ import annotations

import time

import numpy as np

from hybrid.errors import CaseError
from hybrid.mpi.halo import HaloPlan
from hybrid.mpi.partition import cell_owners, halo_layers
from hybrid.mpi.reduce import global_weighted_l1
from hybrid.mpi.submesh import submesh
from hybrid.schemes.base import Scheme, column_sums
from hybrid.schemes.fv import FiniteVolume, all_physical, build_mesh, fv_time_step


class DistributedFV(FiniteVolume):
    """``FiniteVolume`` on the cells of one rank (``from_case(case, law, comm)``)."""

    def __init__(self, mesh, law, comm, n_owned, halo_owner, global_boundary, **kw):
        super().__init__(mesh, law, **kw)
        if self.line is not None:
            raise CaseError("MPI runs of 1D meshes are not supported (a 1D run is fast on one "
                            "rank); run it without mpiexec")
        self.comm = comm
        self.n_owned = int(n_owned)
        self.gids = mesh.global_ids
        self.halo = HaloPlan.build(comm, self.gids, self.n_owned, halo_owner)
        # the outflow counts the global boundary faces of owned cells only
        owned = mesh.bcell[global_boundary] < self.n_owned
        self.counted_bfaces = np.ascontiguousarray(global_boundary[owned])
        self.compute_seconds = 0.0

    @classmethod
    def from_case(cls, case, law, comm, mesh=None):
        """This rank's share of the case's mesh (``mesh``: the whole mesh, if built
        already); ``global_rows`` are the rows of the whole mesh that its local rows are."""
        s = case["scheme"]
        mesh = build_mesh(case) if mesh is None else mesh
        owner = cell_owners(mesh, comm.size, comm)
        owned = owner == comm.rank
        layers = halo_layers(mesh, owned, 2)
        cells = np.concatenate([np.flatnonzero(owned), *layers])
        local, global_boundary = submesh(mesh, cells)
        scheme = cls(local, law, comm, int(owned.sum()), owner[cells[int(owned.sum()):]],
                     global_boundary, flux=s["flux"], order=s["order"], limiter=s["limiter"],
                     boundary=case["boundary"], venkatakrishnan_k=s["venkatakrishnan_k"],
                     variables=s["variables"], hancock=case["time"]["integrator"] == "hancock")
        scheme.global_rows = cells
        return scheme

    # -- the stage -------------------------------------------------------------------------
    def rhs(self, state, t, gradients=None, predicted=None):
        t0 = time.perf_counter()
        out = super().rhs(state, t, gradients, predicted)
        out["wU"][self.n_owned:] = 0.0  # halo rows are the owners' (after_stage)
        self.compute_seconds += time.perf_counter() - t0
        return out

    def after_stage(self, state, t):
        self.halo.exchange(state["wU"])

    def max_dt(self, state, cfl):
        n = self.n_owned
        W = self.cell_primitives(state)
        local = fv_time_step(W[:n], self.volumes[:n], self.perimeter[:n], self.params, cfl)
        return self.comm.min(local)

    # -- reductions and views of the owned cells ------------------------------------------
    def extensive(self, state):
        return state["wU"][:self.n_owned]

    def totals(self, state):
        return self.comm.sum(column_sums(state["wU"][:self.n_owned]))

    def total_outflow(self, state):
        return self.comm.sum(np.asarray(state["outflow"], dtype=np.float64))

    def points(self, state):
        return self.mesh.centroids[:self.n_owned]

    def weights(self, state):
        return self.volumes[:self.n_owned]

    def primitive(self, state):
        return self.cell_primitives(state)[:self.n_owned]

    def unphysical(self, state):
        """The guard over every rank's owned cells: the violation of the smallest global
        cell index (the one a serial run names), on every rank."""
        n = self.n_owned
        wU = np.ascontiguousarray(state["wU"][:n], dtype=np.float64)
        bad = not all_physical(wU, self.volumes[:n], self.params)
        if not self.comm.any(bad):
            return None
        v = None
        if bad:  # Scheme.unphysical over the owned rows (points, weights, primitive: owned)
            v = Scheme.unphysical(self, {"wU": wU, "outflow": state["outflow"]})
            if v is not None:
                v = v._replace(index=int(self.gids[v.index]))
        found = [w for w in self.comm.allgather(v) if w is not None]
        return min(found, key=lambda w: w.index)

    def l1_errors(self, state, exact, t):
        """sum_i w_i |f_i - f_exact_i| / sum_i w_i over all ranks' owned cells."""
        n = self.n_owned
        W = self.cell_primitives(state)[:n]
        We = (exact.cell_averages(self.mesh, t)[:n] if hasattr(exact, "cell_averages")
              else exact(self.mesh.centroids[:n], t))
        return global_weighted_l1(self.comm, W, We, self.volumes[:n], self.law.dim)

    def snapshot(self, state):
        """The owned cells (a piece of the snapshot), with their global ids."""
        n = self.n_owned
        W = self.cell_primitives(state)[:n]
        data = self.law.primitive_fields(W)
        data["volume"] = self.volumes[:n]
        data["global_id"] = self.gids[:n]
        nodes = self.mesh.cell_nodes[:n]
        used, conn = np.unique(nodes, return_inverse=True)
        return {"points": self.mesh.points[used],
                "cells": [(self.mesh.cell_type, conn.reshape(nodes.shape).astype(np.int64))],
                "cell_data": data, "point_data": None}

    # -- checkpoints: rows keyed on global ids ---------------------------------------------
    def point_sets(self, state):
        return {"points": self.n_owned}

    def row_sets(self, state):
        return {"wU": "points", "outflow": ""}

    def global_ids(self, state):
        return {"points": np.asarray(self.gids[:self.n_owned], dtype=np.int64)}

    def checkpoint_state(self, state):
        """The owned rows, and the outflow summed over ranks (``hybrid.mpi.checkpoint``)."""
        return {"wU": state["wU"][:self.n_owned], "outflow": self.total_outflow(state)}

    def restrict(self, state, gid):
        """This rank's rows (owned and halo) of a whole state keyed on global ids ``gid``;
        the outflow so far goes to rank 0 (the others start from zero)."""
        rows = np.searchsorted(gid["points"], self.gids)
        if not np.array_equal(gid["points"][np.minimum(rows, len(gid["points"]) - 1)], self.gids):
            raise CaseError("checkpoint: its cells' global ids do not cover this mesh")
        outflow = np.asarray(state["outflow"], dtype=np.float64)
        return {"wU": np.ascontiguousarray(state["wU"][rows]),
                "outflow": outflow if self.comm.root else np.zeros_like(outflow)}

    def provenance(self):
        return {**super().provenance(), "ranks": str(self.comm.size)}
