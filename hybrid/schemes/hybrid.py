"""The hybrid scheme: a finite-volume region and an SPH-ALE particle region in one run,
exchanging Godunov fluxes through the coupling layer (``hybrid.coupling.layer``).

A case with scheme.name = 'hybrid' has [mesh] (the cells), [particles], [scheme.cells] (the
FV parameters), [scheme.particles] (the SPH-ALE ones) and [coupling] (the interface,
``hybrid.coupling.regions``). One state dict holds both regions, the cells' arrays under
``c.`` keys and the particles' under ``p.`` keys; one integrator and one dt (the smaller of
the two CFL limits) advance them; per stage:

    cells:      W_c and limited gradients            -> the buffers' states
    particles:  the pair exchange, buffers included   -> rates of the particles, and what
                                                         the coupled buffers receive
    cells:      the face fluxes (none on the interface) + the buffers' receipts

Totals are the sums over cells and fluid particles; boundary fluxes of either region are
booked in ``outflow``; the coupling moves nothing out of the pair: conservation to
round-off over the whole domain.
"""
from __future__ import annotations

import numpy as np

from hybrid.coupling.layer import CouplingLayer
from hybrid.coupling.regions import COUPLING_PARAMS, check_tiling, split_case
from hybrid.errors import CaseError
from hybrid.io.case import SECTIONS, Param, fill_section
from hybrid.particles.population import FLUID
from hybrid.schemes.base import Scheme, column_sums, prefixed, unprefixed, weighted_l1
from hybrid.schemes.fv import FiniteVolume
from hybrid.schemes.sph_ale import SPHALE

CELLS, PARTS = "c.", "p."
LAYER = "layer/"  # checkpoint arrays of the coupling layer


def _sub(state, prefix):
    n = len(prefix)
    return {k[n:]: v for k, v in state.items() if k.startswith(prefix)}


def _join(cells, parts):
    out = {CELLS + k: v for k, v in cells.items()}
    out.update({PARTS + k: v for k, v in parts.items()})
    return out


class Hybrid(Scheme):
    """Finite volumes + SPH-ALE particles coupled through buffer particles in the cells;
    [scheme.cells] takes the keys of scheme 'fv', [scheme.particles] those of 'sph-ale'."""

    name = "hybrid"
    DOMAIN = "hybrid"
    PARAMS = {
        "name": Param("hybrid", str),
        "cells": Param({}, dict, "the finite-volume scheme's parameters (as scheme.name = 'fv')"),
        "particles": Param({}, dict, "the SPH-ALE scheme's parameters (as scheme.name = "
                           "'sph-ale'; here transport = 'eulerian' and correction = "
                           "'free_stream' by default: the closure over particles and cells "
                           "keeps a uniform flow uniform)"),
    }

    @staticmethod
    def resolve_regions(case, raw):
        """Fill [mesh], [particles], [coupling] and the two scheme tables of a hybrid case."""
        for sec in ("mesh", "particles"):
            if sec not in raw:
                raise CaseError(f"case: a hybrid case needs a [{sec}] section (its "
                                f"{'finite-volume' if sec == 'mesh' else 'particle'} region)")
        case["mesh"] = fill_section("mesh", raw["mesh"], SECTIONS["mesh"])
        case["particles"] = fill_section("particles", raw["particles"], SPHALE.DOMAIN_PARAMS)
        case["coupling"] = fill_section("coupling", raw.get("coupling", {}), COUPLING_PARAMS)
        sch = case["scheme"]
        sch["cells"] = fill_section("scheme.cells", {"name": "fv", **sch["cells"]},
                                    FiniteVolume.PARAMS)
        given = {"correction": "free_stream", "transport": "eulerian", **sch["particles"],
                 "name": "sph-ale"}
        sch["particles"] = fill_section("scheme.particles", given, SPHALE.PARAMS)
        for part in ("cells", "particles"):
            sch[part].pop("name")
        transport = sch["particles"]["transport"]
        if (transport if isinstance(transport, str) else transport.get("type")) != "eulerian":
            raise CaseError("scheme.particles.transport: hybrid runs use 'eulerian' particles "
                            "(moving particles next to the interface, created and removed where "
                            "the flow crosses it, are not available yet)")
        if sch["particles"]["correction"] != "free_stream":
            raise CaseError("scheme.particles.correction: a hybrid run needs 'free_stream' (the "
                            "closure over particles and cells keeps a uniform flow uniform)")

    def __init__(self, case, law):
        self.law = law
        self.params = law.params
        cells_case, parts_case, cp = split_case(case)
        self.coupling_cfg = cp
        try:
            self.cells, view = self._build_cells(cells_case, law)
        except CaseError as e:
            for ctag, _, _ in cp["links"]:
                if ctag and str(e).startswith(f"boundary.{ctag}: the mesh has no boundary"):
                    raise CaseError(f"coupling.interface = '{ctag}'" + str(e)[len(f"boundary.{ctag}"):]) from None
            raise
        self.particles = SPHALE.from_case(parts_case, law)
        # the particles fill their box exactly, as the cells fill theirs: without it a lattice's
        # gather volumes (1 / sum_j W_ij) fall short of dx^d by a constant factor (0.35% in
        # 1D at h = 1.3 dx) and a wave crossing both regions drifts in phase by that deficit
        self.particles.tiled_volume = float(np.prod(np.diff(self.particles.bounds, axis=1)))
        self.particles.ordered = False  # the cell-scan order (``SPHALE.ordered``)
        case["scheme"]["particles"]["transport"] = parts_case["scheme"]["transport"]
        check_tiling(view, self.particles, cp, law.dim)
        self.layer = CouplingLayer(view, self.particles, cp["links"], cp["reconstruct"])
        self.particles.coupling = self.layer
        self.dim = law.dim

    @classmethod
    def from_case(cls, case, law):
        return cls(case, law)

    def _build_cells(self, cells_case, law):
        """(the cells' scheme, the cells as the coupling layer sees them): here the same
        (an MPI rank's hybrid sees the whole mesh through its layer, ``hybrid.mpi.hybrid``)."""
        cells = FiniteVolume.from_case(cells_case, law)
        return cells, cells

    # -- the hand-over between the regions (an MPI rank's hybrid overrides these) ---------
    def _cell_ghosts(self, ps):
        """The interface faces' ghost states from the particles (``CouplingLayer.cell_ghosts``)."""
        self.layer.cell_ghosts(ps)

    def _set_layer_cells(self, ps, W, G, Wh):
        """The cells' stage (states, limited gradients, Hancock prediction) to the layer, for
        the particles ``ps`` (None: before the particles exist)."""
        self.layer.set_cells(W, G, Wh)

    def _receipts_to_cells(self, ps, dU):
        """What the coupling pairs delivered to the cells, added to their rates dU."""
        self.layer.receipts_to_cells(ps, dU)

    # -- state ---------------------------------------------------------------------------
    def initial_state(self, primitive_at):
        cs = self.cells.initial_state(primitive_at)
        self._set_layer_cells(None, self.cells.cell_primitives(cs), None, None)
        ps = self.particles.initial_state(primitive_at)
        self._cell_ghosts(ps)
        state = _join(cs, ps)
        state["outflow"] = np.zeros(self.law.nvar)
        return state

    def _stage_cells(self, state):
        """The cells' sub-state, with their primitive state and limited gradients handed to
        the coupling layer (the buffers' states)."""
        return self._stage_cells_and_gradients(state)[0]

    def _stage_cells_and_gradients(self, state, predict=False):
        """(cells' sub-state, their limited gradients or None, their Hancock prediction or
        None) after ``_stage_cells``'s hand-over: the gradients serve the buffers and then
        the cells' own faces; with ``predict`` (a MUSCL-Hancock rhs) also the cells' states
        half a step ahead, W + dt/2 W_t, which the buffers take in the particles' predictor."""
        cs = _sub(state, CELLS)
        ps = _sub(state, PARTS)
        self._cell_ghosts(ps)
        W = self.cells.cell_primitives(cs)
        Wh = None
        if predict and self.cells.hancock:
            G, Wh = self.cells._muscl(W, 0.5 * self.cells.dt, True)
        else:
            G = self.cells.limited_gradients(W) if self.layer.reconstruct else None
        self._set_layer_cells(ps, W, G, Wh)
        return cs, G, Wh

    def prepare_step(self, state, t, dt):
        self.cells.prepare_step(_sub(state, CELLS), t, dt)
        self.particles.prepare_step(_sub(state, PARTS), t, dt)

    def after_stage(self, state, t):
        self.particles.after_stage(_sub(state, PARTS), t)

    def rhs(self, state, t):
        cs, G, Wh = self._stage_cells_and_gradients(state, predict=True)
        ps = _sub(state, PARTS)
        rp = self.particles.rhs(ps, t)
        rc = self.cells.rhs(cs, t, gradients=G if self.cells.order == 2 else None, predicted=Wh)
        self._receipts_to_cells(ps, rc["wU"])
        out = _join(rc, rp)
        out["outflow"] = rc["outflow"] + rp["outflow"]
        return out

    def between_steps(self, state, t):
        self._stage_cells(state)
        ps = self.particles.between_steps(_sub(state, PARTS), t)
        new = {k: v for k, v in state.items() if not k.startswith(PARTS)}
        new.update({PARTS + k: v for k, v in ps.items()})
        new["outflow"] = new[CELLS + "outflow"] + new[PARTS + "outflow"]
        return new

    def max_dt(self, state, cfl):
        self._stage_cells(state)
        return min(self.cells.max_dt(_sub(state, CELLS), cfl),
                   self.particles.max_dt(_sub(state, PARTS), cfl))

    # -- views -----------------------------------------------------------------------------
    def _fluid(self, ps):
        return np.flatnonzero(ps["kind"] == FLUID)

    def points(self, state):
        ps = _sub(state, PARTS)
        return np.concatenate([self.cells.points(_sub(state, CELLS)),
                               self.particles.points(ps)[self._fluid(ps)]])

    def weights(self, state):
        ps = _sub(state, PARTS)
        return np.concatenate([self.cells.weights(_sub(state, CELLS)),
                               np.asarray(self.particles.weights(ps))[self._fluid(ps)]])

    def primitive(self, state):
        cs = self._stage_cells(state)
        ps = _sub(state, PARTS)
        return np.concatenate([self.cells.primitive(cs), self.particles.primitive(ps)[self._fluid(ps)]])

    def extensive(self, state):
        ps = _sub(state, PARTS)
        return np.concatenate([state[CELLS + "wU"], ps["wU"][self._fluid(ps)]])

    def totals(self, state):
        return (self.cells.totals(_sub(state, CELLS))
                + self.particles.totals(_sub(state, PARTS)))

    def region_totals(self, state) -> dict:
        return {"cells": self.cells.totals(_sub(state, CELLS)),
                "particles": self.particles.totals(_sub(state, PARTS))}

    def snapshot(self, state):
        """Two parts: the cells (cell data) and the particles (point data)."""
        self._stage_cells(state)
        return {"parts": {"cells": self.cells.snapshot(_sub(state, CELLS)),
                          "particles": self.particles.snapshot(_sub(state, PARTS))}}

    def l1_errors(self, state, exact, t):
        """L1 per region on its own measure (cells: exact cell averages in 1D; particles: as
        SPH-ALE, and on the cells' measure in 1D Riemann problems) and overall (the regions
        weighted by their volumes)."""
        cs, ps = _sub(state, CELLS), _sub(state, PARTS)
        self._stage_cells(state)
        ec = self.cells.l1_errors(cs, exact, t)
        mesh = self.layer.cells.mesh  # the whole mesh (an MPI rank's cells hold a part)
        ep = (self.particles.cell_average_l1(ps, exact, t)
              if self.dim == 1 and hasattr(exact, "riemann") else self.particles.l1_errors(ps, exact, t))
        vc = float(mesh.volumes.sum())
        m = self.particles.scored(ps)
        vp = float(np.asarray(self.particles.weights(ps))[m].sum())
        out = {k: (vc * ec[k] + vp * ep[k]) / (vc + vp) for k in ec}
        out.update({f"cells_{k}": v for k, v in ec.items()})
        out.update({f"particles_{k}": v for k, v in ep.items()})
        return out

    def diagnostics(self, state):
        d = self.particles.diagnostics(_sub(state, PARTS))
        d["cells"] = int(self.layer.cells.mesh.n_cells)
        return d

    # -- the guard and checkpoints --------------------------------------------------------
    def unphysical(self, state):
        """The first unphysical cell, else the first unphysical particle (buffers included;
        ``Scheme.unphysical``): both regions' non-finite entries are looked for before the
        particles' primitive state, which needs the cells (their buffers' states), is formed."""
        cs, ps = _sub(state, CELLS), _sub(state, PARTS)
        v = self.cells.unphysical(cs)
        if v is None:
            v = self.particles.non_finite(ps)
        if v is None:
            self._stage_cells(state)
            v = self.particles.non_positive(ps)
        return v

    def point_sets(self, state):
        return {"cells": int(state[CELLS + "wU"].shape[0]),
                "particles": int(state[PARTS + "wU"].shape[0])}

    def row_sets(self, state):
        """Keys ``c.*`` index the cells, ``p.*`` the particles (each region's own rule for
        which of its arrays are per point), the rest nothing."""
        rows = {k: "" for k in state}
        for prefix, region, name in ((CELLS, self.cells, "cells"),
                                     (PARTS, self.particles, "particles")):
            sub = _sub(state, prefix)
            rows.update({prefix + k: name if r else "" for k, r in region.row_sets(sub).items()})
        return rows

    def global_ids(self, state):
        (cells,) = self.cells.global_ids(_sub(state, CELLS)).values()
        (parts,) = self.particles.global_ids(_sub(state, PARTS)).values()
        return {"cells": cells, "particles": parts}

    def checkpoint_arrays(self, state):
        """Each region's warm starts under its prefix, and what the coupling layer keeps of
        the closure's last solve (``CouplingLayer.checkpoint_arrays``) under "layer/"; the
        particles' configuration is taken with the cells' state staged, as the next step
        does first."""
        self._stage_cells(state)
        return self._checkpoint_arrays(state)

    def _checkpoint_arrays(self, state):
        ps = _sub(state, PARTS)
        out = {**prefixed(CELLS, self.cells.checkpoint_arrays(_sub(state, CELLS))),
               **prefixed(PARTS, self.particles.checkpoint_arrays(ps))}
        cfg = self.particles.configuration(ps)
        return {**out, **prefixed(LAYER, self.layer.checkpoint_arrays(cfg))}

    def restore_arrays(self, arrays, state):
        ps = _sub(state, PARTS)
        self.cells.restore_arrays(unprefixed(CELLS, arrays), _sub(state, CELLS))
        self.particles.restore_arrays(unprefixed(PARTS, arrays), ps)
        self.layer.restore_arrays(unprefixed(LAYER, arrays), self.particles.configuration(ps),
                                  self.particles._mu)  # the closure's last full solution

    def provenance(self):
        p = {f"cells_{k}": v for k, v in self.cells.provenance().items()}
        p.update({f"particles_{k}": v for k, v in self.particles.provenance().items()})
        p["scheme"] = self.name
        return p
