"""The hybrid scheme on one MPI rank (docs/mpi.md): the cells shared by ranks, the particle
region on every rank.

* **Cells**: as ``hybrid.mpi.fv`` (a METIS part, two halo layers, the serial kernels on the
  rank's mesh, the halo rows of w U copied after every stage).
* **Particles**: the whole particle region on every rank, advanced by the serial SPH-ALE
  (every rank computes the same particles from the same inputs). The region of a hybrid
  case is the band where particles are wanted, and its free-stream closure is one solve
  over all of it and the interface cells, whose dot products a shared region would sum in
  an order that depends on the rank count; keeping it whole keeps it the serial one.
* **The coupling layer** sees the whole mesh (its interface faces, host cells and weights
  are those of the serial run, in global cell rows). Per stage each rank hands it the state,
  limited gradient and Hancock prediction of the host cells it owns and receives the
  others' (one all-gather of the host cells' rows); it writes the interface ghosts of the
  rank's cells, and the coupling pairs' receipts go to the rank's owned cells in the serial
  pair order.

So every owned cell's rate and every particle's rate are the serial ones bit for bit; the
fields of a K-rank run equal the serial run's. Totals, outflow and errors are sums over
ranks (their last bits depend on the rank count); the particles count once (rank 0's).
Snapshots: each rank writes its owned cells and every K-th particle (rows rank, rank + K,
...), with their global ids.
"""
from __future__ import annotations

import numpy as np

from hybrid.mpi.fv import DistributedFV
from hybrid.schemes.fv import build_mesh
from hybrid.schemes.hybrid import CELLS, PARTS, Hybrid, _join, _sub


class CellsView:
    """The whole mesh as the coupling layer of a rank sees it: its geometry, the law, and
    the ghost states of every interface face (``CouplingLayer.cell_ghosts`` writes them)."""

    def __init__(self, mesh, law, ghost_columns):
        self.mesh = mesh
        self.law = law
        self.params = law.params
        self.W_inflow = np.zeros((mesh.bcell.shape[0], ghost_columns))


class DistributedHybrid(Hybrid):
    """``Hybrid`` on one rank: ``DistributedFV`` cells, the whole particle region."""

    def __init__(self, case, law, comm):
        self.comm = comm
        super().__init__(case, law)

    @classmethod
    def from_case(cls, case, law, comm):
        return cls(case, law, comm)

    def _build_cells(self, cells_case, law):
        mesh = build_mesh(cells_case)
        cells = DistributedFV.from_case(cells_case, law, self.comm, mesh=mesh)
        rows = cells.global_rows
        n = mesh.n_cells
        local = np.full(n, -1, dtype=np.int64)
        local[rows] = np.arange(rows.shape[0])
        # the rank's boundary faces that are global ones come first, in the global order
        # (``hybrid.mpi.submesh``): local boundary face k is global face _bface[k]
        self._bface = np.flatnonzero(local[mesh.bcell] >= 0)
        # global cell row -> its row among the owned cells; n_local (skipped) for the others
        # and for the layer's "no cell" index n
        self._owned_row = np.full(n + 1, rows.shape[0], dtype=np.int64)
        self._owned_row[rows[:cells.n_owned]] = np.arange(cells.n_owned)
        self._hosts = None  # (host cells of the layer, the owned ones, their local rows)
        return cells, CellsView(mesh, law, cells.W_inflow.shape[1])

    # -- the hand-over between the regions ---------------------------------------------
    def _cell_ghosts(self, ps):
        self.layer.cell_ghosts(ps)
        f = self.cells.coupled_faces  # local boundary faces of the interface (global ones)
        nvar = self.law.nvar
        self.cells.W_inflow[f, :nvar] = self.layer.cells.W_inflow[self._bface[f], :nvar]

    def _owned_hosts(self, ps):
        """(global rows, local rows) of the host cells of the layer's buffers that this rank
        owns (every owned cell before the particles exist)."""
        if ps is None:
            n = self.cells.n_owned
            return self.cells.global_rows[:n], np.arange(n)
        hosts = self.layer.hosts(ps)
        if self._hosts is None or self._hosts[0] is not hosts:
            used = np.unique(hosts)
            mine = used[self._owned_row[used] < self.cells.n_owned]
            self._hosts = (hosts, mine, self._owned_row[mine])
        return self._hosts[1], self._hosts[2]

    def _set_layer_cells(self, ps, W, G, Wh):
        """Each rank's owned host cells (state, gradient, prediction) gathered on every rank
        into arrays over the whole mesh (only the host rows are read); fresh arrays every
        stage (the particles cache their buffers' states by the identity of the cells')."""
        mine, rows = self._owned_hosts(ps)
        pick = lambda a: None if a is None else a[rows]  # noqa: E731
        parts = self.comm.allgather((mine, W[rows], pick(G), pick(Wh)))
        n = self.layer.cells.mesh.n_cells

        def whole(k, like):
            if like is None:
                return None
            out = np.zeros((n,) + like.shape[1:])
            for p in parts:
                out[p[0]] = p[k]
            return out

        self.layer.set_cells(whole(1, W), whole(2, G), whole(3, Wh))

    def _receipts_to_cells(self, ps, dU):
        self.layer.receipts_to_cells(ps, dU, rows=self._owned_row)

    # -- the stage ---------------------------------------------------------------------
    def after_stage(self, state, t):
        self.cells.after_stage(_sub(state, CELLS), t)
        super().after_stage(state, t)

    # -- views: the owned cells, and the particles on rank 0 --------------------------
    def _fluid(self, ps):
        return super()._fluid(ps) if self.comm.root else np.empty(0, dtype=np.int64)

    def total_outflow(self, state):
        return (self.cells.total_outflow(_sub(state, CELLS))
                + np.asarray(state[PARTS + "outflow"], dtype=np.float64))

    def diagnostics(self, state):
        return {**super().diagnostics(state), "ranks": int(self.comm.size)}

    def snapshot(self, state):
        """The owned cells, and every K-th particle from this rank's (K ranks), with their
        global ids."""
        snap = super().snapshot(state)
        parts = snap["parts"]
        ps = _sub(state, PARTS)
        rows = np.arange(self.comm.rank, ps["gid"].shape[0], self.comm.size)
        p = parts["particles"]
        data = {k: np.asarray(v)[rows] for k, v in p["point_data"].items()}
        data["gid"] = ps["gid"][rows]
        parts["particles"] = dict(p, points=np.asarray(p["points"])[rows], point_data=data)
        return snap

    # -- checkpoints: the cells' rows keyed on global ids, the particles of rank 0 --------
    def checkpoint_state(self, state):
        cs = self.cells.checkpoint_state(_sub(state, CELLS))
        ps = _sub(state, PARTS)
        if not self.comm.root:
            rows = self.particles.row_sets(ps)
            ps = {k: v[:0] if rows[k] else v for k, v in ps.items()}
        out = _join(cs, ps)
        out["outflow"] = cs["outflow"] + ps["outflow"]
        return out

    def global_ids(self, state):
        gid = super().global_ids(state)
        if not self.comm.root:
            gid["particles"] = gid["particles"][:0]
        return gid

    def restrict(self, state, gid):
        """This rank's cells (owned and halo) of a whole state, and all its particles."""
        cs = self.cells.restrict(_sub(state, CELLS), {"points": gid["cells"]})
        ps = _sub(state, PARTS)
        out = _join(cs, ps)
        out["outflow"] = cs["outflow"] + np.asarray(ps["outflow"], dtype=np.float64)
        return out

    def checkpoint_arrays(self, state):
        """As ``Hybrid.checkpoint_arrays`` without staging the cells (rank 0 alone calls this,
        and staging gathers from every rank): the run staged this state when it ended the
        step (``between_steps``) or wrote the snapshot before it."""
        return self._checkpoint_arrays(state)

    def provenance(self):
        return {**super().provenance(), "ranks": str(self.comm.size)}

