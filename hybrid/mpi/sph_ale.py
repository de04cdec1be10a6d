"""SPH-ALE on one MPI rank (docs/mpi.md).

The particles are shared by boxes: a recursive coordinate bisection of the domain
(``hybrid.mpi.partition.rcb_boxes``) weighted by each particle's pair count. A rank holds
the particles of its box (owned) and every particle within ``HALO_SUPPORTS`` kernel supports
of it (halo), all in ascending global id, and runs the serial SPH-ALE on that set. An owned
particle's rate reads its neighbours' states, volumes, gradients and centroid terms, which
read their neighbours (volumes), and so on three supports deep: with neighbour lists in
index order (``hybrid.particles.neighbours``) and the rows in global-id order, every owned
particle sums what the serial run sums, in the same order, so the fields are the serial
ones bit for bit (one thread per rank: with more, the per-thread accumulators split the
sums differently).

    after every stage   the halo rows of x, w U (and w) are copied from their owners
    between steps       the particles move to the rank whose box holds them, the halo is
                        rebuilt; when the pair counts of the ranks differ by more than
                        ``REBALANCE_ABOVE`` (max / mean), the boxes are cut again

Supported: constant smoothing lengths; periodic sides; ghost walls (the wall impulse booked
by the rank owning each image's source) and weak walls (the fluxes of owned particles);
open sides (each rank books the crossings of its owned particles and creates the buffers
in its box, with the serial run's ids: ``_follow_changes``); the free-stream closure (solved
across ranks, ``hybrid.mpi.closure``: equal to the serial run to round-off, not bit for
bit); variable h (each rank solves its set's h: round-off, docs/mpi.md).
"""
from __future__ import annotations

import numpy as np

from hybrid.mpi.halo import HaloPlan
from hybrid.mpi.partition import box_distance, box_owner, rcb_boxes
from hybrid.boundary.openings import zone_depth
from hybrid.particles.population import FLUID, per_particle_keys
from hybrid.schemes.base import Violation, column_sums
from hybrid.schemes.sph_ale import SPHALE
from hybrid.ale import resolve_transport

#: the halo depth, in kernel supports (three are read; one more for the motion of a step)
HALO_SUPPORTS = 4.0
#: the load imbalance (max / mean pair count over ranks) above which the boxes are cut again
REBALANCE_ABOVE = 1.05
#: the per-particle arrays an integrator stage changes (copied to the halo after each stage)
STAGED = ("x", "wU", "w")
#: run-level arrays that each rank books for its owned particles (summed over ranks)
RANK_TOTALS = ("outflow", "booked", "wall_impulse", "counts")


class DistributedSPHALE(SPHALE):
    """``SPHALE`` on the particles of one rank (``from_case(case, law, comm)``)."""

    @classmethod
    def from_case(cls, case, law, comm):
        s = case["scheme"]
        s["transport"] = resolve_transport(s["transport"])
        scheme = cls(case, law, flux=s["flux"], order=s["order"], limiter=s["limiter"],
                     form=s["form"], volumes=s["volumes"], transport=s["transport"],
                     correction=s["correction"], hancock=case["time"]["integrator"] == "hancock",
                     reconstruction=s["reconstruction"], variables=s["variables"],
                     walls=s["walls"])
        scheme.setup_ranks(comm)
        return scheme

    def setup_ranks(self, comm):
        self.comm = comm
        self._created_keys = None  # order keys of the buffers created in the last step
        self.boxes = None
        self.owned = None
        self.halo = None
        self.rebalances = 0
        self.migrated = 0  # particles that moved to another rank's box (this rank's)
        self.imbalance = []  # (step time, max / mean pair count) after every step
        self.compute_seconds = 0.0
        self.migrate_seconds = 0.0  # in ``_share`` (sending particles to their new ranks)

    # -- the rank's particle set ------------------------------------------------------------
    def _domain(self):
        return self.box.lo, self.box.lo + self.box.length

    def _halo_width(self, state) -> float:
        return HALO_SUPPORTS * self.kernel.support * float(self.comm.max(np.max(state["h"])))

    def _cut(self, x_wrapped, weights):
        """New boxes from every rank's owned particles (gathered on every rank)."""
        parts = self.comm.allgather((x_wrapped, weights))
        x = np.concatenate([p[0] for p in parts])
        w = np.concatenate([p[1] for p in parts])
        lo, hi = self._domain()
        self.boxes = rcb_boxes(x, w, self.comm.size, lo, hi)
        self.rebalances += 1

    def _share(self, state, owned_rows, width):
        """The local state of every rank from the rows ``owned_rows`` of this rank's
        ``state`` (or of the whole state): each goes to the rank whose box holds it and to
        every rank within ``width`` of it; the received rows, sorted by global id, are this
        rank's new state, and ``self.owned`` marks the ones its box holds."""
        import time

        t0 = time.perf_counter()
        keys = per_particle_keys(state)
        xw = self.box.wrap(state["x"][owned_rows])
        owner = box_owner(xw, self.boxes)
        near = box_distance(xw, self.boxes, self.box.period) < width
        outgoing = []
        for q in range(self.comm.size):
            rows = owned_rows[near[:, q] | (owner == q)]
            outgoing.append({k: state[k][rows] for k in keys})
        incoming = self.comm.alltoall(outgoing)
        local = {k: np.concatenate([m[k] for m in incoming]) for k in keys}
        order = np.argsort(local["gid"], kind="stable")
        local = {k: np.ascontiguousarray(v[order]) for k, v in local.items()}
        new = dict(state, **local)
        mine = box_owner(self.box.wrap(new["x"]), self.boxes)
        self.owned = mine == self.comm.rank
        halo_rows = np.flatnonzero(~self.owned)
        self.halo = HaloPlan.of_rows(self.comm, new["gid"], np.flatnonzero(self.owned),
                                     halo_rows, mine[halo_rows])
        same = self._pop is not None and np.array_equal(self._pop["gid"], new["gid"])
        self._cfg = self._prim = None
        if not same:  # other particles in the rows: the neighbour candidates go
            self._pairs = self._images = None
        self._pop = new
        self.migrate_seconds += time.perf_counter() - t0
        return new

    def _localize(self, whole):
        """This rank's state from a whole state (every particle, on every rank)."""
        n = whole["x"].shape[0]
        if self.boxes is None:
            lo, hi = self._domain()
            self.boxes = rcb_boxes(self.box.wrap(whole["x"]), np.ones(n), self.comm.size, lo, hi)
        mine = np.arange(n)[self.comm.rank::self.comm.size]  # each rank hands out a share
        local = self._share(whole, mine, self._halo_width(whole))
        return self._rank_totals(local, whole)

    def _rank_totals(self, local, whole):
        """Run-level arrays that are sums over ranks (outflow, booked): rank 0's."""
        for key in RANK_TOTALS:
            if key in whole:
                v = np.asarray(whole[key])
                local[key] = v.copy() if self.comm.root else np.zeros_like(v)
        return local

    def initial_state(self, primitive_at):
        """The serial initial state (every rank builds it), then this rank's share."""
        return self._localize(super().initial_state(primitive_at))

    # -- stages and steps -------------------------------------------------------------------
    def rhs(self, state, t):
        import time

        t0 = time.perf_counter()
        out = super().rhs(state, t)
        halo = ~self.owned
        for key in STAGED:
            if key in out:
                out[key] = out[key].copy()  # (the transport field is cached by the scheme)
                out[key][halo] = 0.0  # the owners' (after_stage)
        self.compute_seconds += time.perf_counter() - t0
        return out

    def _close_pair_vectors(self, pi, pj, A, r, fixed, mu0, walls):
        """The free-stream closure solved across ranks (``hybrid.mpi.closure``): the owned
        rows are this rank's unknowns, the halo rows the owners' values."""
        from hybrid.mpi.closure import close_pair_vectors_across

        owned = np.zeros(r.shape[0], dtype=bool)
        owned[:self.owned.shape[0]] = self.owned
        return close_pair_vectors_across(self.comm, self.halo.exchange, owned, pi, pj, A, r,
                                         fixed, mu0, walls=walls)

    def after_stage(self, state, t):
        super().after_stage(state, t)
        for key in STAGED:
            if key in state:
                self.halo.exchange(state[key])

    def _counted_rows(self, state):
        """The owned particles: each receipt is booked by one rank (an image's receipts, from
        the particles within a support of it, all lie in the halo of its source's rank: the
        serial sum)."""
        return self.owned

    def _creates_here(self, x_new):
        return box_owner(self.box.wrap(x_new), self.boxes) == self.comm.rank

    def _zone_depth(self, x, h, fluid):
        return zone_depth(x, h, fluid & self.owned, self.bnd.sides, self.kernel.support,
                          reduce_max=self.comm.max)

    def _follow_changes(self, before, state):
        """After the open sides removed and created buffers (``SPHALE._update_buffers``,
        each rank those of its box): the owned rows of the new set, and the created
        particles' ids, those of the serial run: every rank's order keys of its new buffers
        (``plan_update``) gathered, sorted as the serial list, the ids given in that order
        from the run's next id (every rank takes part, one all-gather per step)."""
        start = int(before["next_gid"][0])
        created = np.flatnonzero(state["gid"] >= start)
        keys, self._created_keys = self._created_keys, None
        mine = keys if created.size else np.zeros((0, 4), dtype=np.int64)
        if mine.shape[0] != created.size:
            raise RuntimeError("created particles without their order keys")
        every = self.comm.allgather(mine)
        if state["gid"] is not before["gid"]:
            self.owned = np.isin(state["gid"], before["gid"][self.owned]) | (state["gid"] >= start)
        total = sum(k.shape[0] for k in every)
        if total:
            K = np.concatenate(every)
            place = np.empty(total, dtype=np.int64)
            place[np.lexsort(K.T[::-1])] = np.arange(total)  # the serial list's order
            first = sum(k.shape[0] for k in every[:self.comm.rank])
            gid = state["gid"].copy()
            gid[created] = start + place[first:first + created.size]
            state = dict(state, gid=gid, next_gid=np.array([start + total], dtype=np.int64))
        return state

    def between_steps(self, state, t):
        before = state
        state = self._follow_changes(before, super().between_steps(state, t))
        pairs = self._pair_counts(state)
        own = float(pairs[self.owned].sum())
        mean = self.comm.sum(own) / self.comm.size
        imbalance = self.comm.max(own) / max(mean, 1.0)
        self.imbalance.append((t, imbalance))
        owned_rows = np.flatnonzero(self.owned)
        self.migrated += int(np.count_nonzero(
            box_owner(self.box.wrap(state["x"][owned_rows]), self.boxes) != self.comm.rank))
        if imbalance > REBALANCE_ABOVE:
            self._cut(self.box.wrap(state["x"][owned_rows]), pairs[owned_rows].astype(float))
        return self._share(state, owned_rows, self._halo_width(state))

    def _pair_counts(self, state):
        """The number of neighbours of every local particle (the cost weight)."""
        cfg = self.configuration(state)
        return np.diff(cfg.geo.neighbours.offsets)[:cfg.n]

    def max_dt(self, state, cfl):
        cfg = self.configuration(state)
        s = self.signal_speed(state, self._primitive(state))
        local = float(np.min((cfg.geo.h[:cfg.n] / s)[self.owned]))
        return cfl * self.comm.min(local)

    # -- reductions and views of the owned particles -------------------------------------------
    def _owned_state(self, state):
        out = dict(state)
        for k in per_particle_keys(state):
            out[k] = state[k][self.owned]
        return out

    def extensive(self, state):
        return state["wU"][self.owned]

    def totals(self, state):
        return self.comm.sum(column_sums(state["wU"], self.owned & (state["kind"] == FLUID)))

    def total_outflow(self, state):
        return self.comm.sum(np.asarray(state["outflow"], dtype=np.float64))

    def points(self, state):
        return state["x"][self.owned]

    def weights(self, state):
        return super().weights(state)[self.owned]

    def primitive(self, state):
        return self._primitive(state)[self.owned].copy()

    def unphysical(self, state):
        """The guard over every rank's owned particles: a non-finite position or w U, then a
        non-positive volume, density or pressure; the one of the smallest global id, on
        every rank."""
        own = self.owned
        x, wU = state["x"][own], state["wU"][own]
        W, w = self._primitive(state)[own], SPHALE.weights(self, state)[own]
        checks = (("a non-finite x", ~np.isfinite(x).all(axis=1), x),
                  ("a non-finite wU", ~np.isfinite(wU).all(axis=1), wU),
                  ("volume", ~((w > 0) & np.isfinite(w)), w),
                  ("density", ~((W[:, 0] > 0) & np.isfinite(W[:, 0])), W[:, 0]),
                  ("pressure", ~((W[:, -1] > 0) & np.isfinite(W[:, -1])), W[:, -1]))
        v = None
        for what, bad, values in checks:
            if bad.any():
                i = int(np.argmax(bad))
                value = values[i] if values.ndim == 1 else values[i][~np.isfinite(values[i])][0]
                v = Violation("particle", int(state["gid"][own][i]), np.asarray(x[i]), what,
                              float(value))
                break
        if not self.comm.any(v is not None):
            return None
        found = [u for u in self.comm.allgather(v) if u is not None]
        return min(found, key=lambda u: u.index)

    def l1_errors(self, state, exact, t):
        from hybrid.mpi.reduce import global_weighted_l1

        m = self.scored(state) & self.owned
        x = self.box.wrap(state["x"])[m]
        return global_weighted_l1(self.comm, self._primitive(state)[m], exact(x, t),
                                  SPHALE.weights(self, state)[m], self.law.dim)

    def diagnostics(self, state):
        kind = state["kind"][self.owned]
        counts = self.comm.sum(np.asarray(state["counts"], dtype=np.float64))
        return {"fluid_particles": int(self.comm.sum(float((kind == 0).sum()))),
                "buffer_particles": int(self.comm.sum(float((kind != 0).sum()))),
                "created": int(counts[0]), "removed": int(counts[1]),
                "ranks": self.comm.size, "rebalances": self.rebalances,
                "migrated": int(self.comm.sum(float(self.migrated))),
                "max_imbalance": max((b for _, b in self.imbalance[1:]), default=1.0)}

    def snapshot(self, state):
        """The owned particles (a piece of the snapshot), fields as ``SPHALE.snapshot``."""
        own = self.owned
        cfg = self.configuration(state)
        data = self.law.primitive_fields(self._primitive(state)[own])
        data.update(volume=np.asarray(SPHALE.weights(self, state))[own],
                    mass=state["wU"][own, 0], smoothing_length=cfg.geo.h[:cfg.n][own],
                    frozen=(state["kind"][own] != 0).astype(np.int8),
                    kind=state["kind"][own].astype(np.int8),
                    gid=state["gid"][own].astype(np.int64))
        return {"points": self.box.wrap(state["x"][own]), "cells": None, "cell_data": None,
                "point_data": data}

    # -- checkpoints: rows keyed on global ids --------------------------------------------
    def point_sets(self, state):
        return {"points": int(self.owned.sum())}

    def row_sets(self, state):
        keys = set(per_particle_keys(state))
        return {k: "points" if k in keys else "" for k in state}

    def global_ids(self, state):
        return {"points": np.asarray(state["gid"][self.owned], dtype=np.int64)}

    def checkpoint_state(self, state):
        out = self._owned_state(state)
        for key in RANK_TOTALS:
            if key in out:
                total = self.comm.sum(np.asarray(out[key], dtype=np.float64))
                out[key] = np.asarray(total).astype(np.asarray(out[key]).dtype)
        return out

    def checkpoint_arrays(self, state):
        """The time the scheme last saw (the neighbour candidates are rebuilt on restart:
        neighbour lists in index order make them history-free)."""
        return {"t": np.float64(self._t)}

    def restore_arrays(self, arrays, state):
        self._t = float(arrays["t"])

    def restrict(self, state, gid):
        """This rank's share of a whole state keyed on global ids."""
        return self._localize(state)

    def provenance(self):
        return {**super().provenance(), "ranks": str(self.comm.size)}
