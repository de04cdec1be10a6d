"""The coupling layer of a hybrid run: buffer particles inside the cells, fed by the cells,
and the pairs through which the particle region and the cells exchange flux.

Design (the particle side owns the interface flux; Vila 1996, Chiron et al. 2018):

* Beyond its interface side the particle region has buffer particles, as beyond any open
  side (``hybrid.boundary.openings``), but inside the finite-volume region: each lies in a
  host cell c(b) and takes that cell's state, reconstructed at its position with the cell's
  limited gradient, W_b = W_c + grad W_c . (x_b - x_c) (or the cell mean).
* The pairs between fluid particles and buffers (the coupling pairs) are exchanged by the
  layer, with the particles' reconstruction along the pair and their flux, G_k = |A_k|
  g(n_k, W_i, W_b; 0). The fluid end loses G_k; the cells gain it, shared among the
  interface cells with the weights w_c(k) of linear interpolation, along the interface,
  at the pair's midpoint x_k (``interface_weights``):

      d(w_c U_c)/dt += sum_k w_c(k) G_k,   sum_c w_c(k) = 1,

  and the faces of the cells on the interface carry no flux: every G is added once with each
  sign, so mass, momentum and energy of cells + particles are conserved to round-off.
  Sharing by the midpoint (not by the buffer's cell) makes the tangential moment
  sum_k w_c(k) A_k (x_k - x_f) of a cell's pairs vanish on a lattice: otherwise the pairs
  that cross the interface obliquely add tangential flux that the cell's own faces already
  carry (measured 0.49 V_c per cell, a first-order error at the interface).
* Consistency (a uniform flow stays uniform) needs every node's vectors to close: each
  particle's sum_j A_ij = 0, and for each interface cell sum_k w_c(k) A_k + sum_f A_f = 0
  over its faces that carry flux. The free-stream closure of the particles
  (``close_pair_vectors``) is solved on the graph of particles and interface cells
  together, the coupling pairs split into (particle, cell) pairs of vectors w_c(k) A_k and
  the FV faces counting as fixed: A_kc += w_c(k) |A_k| (mu_i - mu_c); each split pair's flux
  is computed with its own closed vector.

Buffers in the cells are at rest (the cells are Eulerian), and so are the particles of a
hybrid run (transport 'eulerian'): moving particles would need creation and removal where
the flow crosses the interface, which is not available yet.
"""
from __future__ import annotations

import numpy as np

from hybrid.boundary.states import COUPLED
from hybrid.errors import CaseError
from hybrid.pairs.accumulate import scatter_pair_fluxes
from hybrid.particles.population import BUFFER


def locate_cells(mesh, x) -> np.ndarray:
    """The cell of the mesh containing each point (N, dim) (-1 outside): 1D by the cell edges,
    else the nearest centroids checked against the cells' faces (x - x_f) . A_f <= 0 for
    every face f of the cell (convex cells)."""
    x = np.asarray(x, dtype=float)
    if mesh.dim == 1:
        edges = mesh.edges_1d()
        k = np.searchsorted(edges, x[:, 0], side="right") - 1
        k[(x[:, 0] < edges[0]) | (x[:, 0] > edges[-1])] = -1
        return np.minimum(k, mesh.n_cells - 1)
    from scipy.spatial import cKDTree

    from hybrid.schemes.fv_fused import face_geometry

    g = face_geometry(mesh)
    f = mesh.faces
    nf = len(f)
    fx = np.concatenate([f.x, mesh.bx])
    fA = np.concatenate([f.A, mesh.bA])
    shift = np.concatenate([mesh.faces_shift, np.zeros_like(mesh.bx)])  # periodic faces
    tree = cKDTree(mesh.centroids)
    k = min(8, mesh.n_cells)
    _, cand = tree.query(x, k=k)
    cand = cand.reshape(x.shape[0], k)
    out = np.full(x.shape[0], -1, dtype=np.int64)
    for q in range(x.shape[0]):
        for c in cand[q]:
            ok = True
            for e in range(g.offsets[c], g.offsets[c + 1]):
                fi = g.face[e]
                s = -g.sign[e] if fi < nf else 1.0  # outward from c: +A on the owner side
                xf = fx[fi] - shift[fi] if s < 0 else fx[fi]  # the face as cell j sees it
                if s * float((x[q] - xf) @ fA[fi]) > 1e-12 * float(np.abs(fA[fi]).sum()):
                    ok = False
                    break
            if ok:
                out[q] = c
                break
    return out


class CouplingLayer:
    """Buffers of the particles' coupled side inside the cells: their host cells, their
    states, their receipts, and the closure over particles and host cells (module doc)."""

    def __init__(self, cells, particles, links, reconstruct=True):
        self.cells = cells
        self.particles = particles
        self.reconstruct = bool(reconstruct)
        sides = particles.bnd.sides
        by_tag = {s.tag: k for k, s in enumerate(sides)}
        # per link: (particle side index, interface faces of the cells, shift into the cells)
        self.links = []
        for ctag, pside, shift in links:
            k = by_tag.get(pside)
            if k is None or sides[k].code != COUPLED:
                raise CaseError(f"coupling: the particle region has no side {pside} on the interface")
            faces = cells.mesh.boundary_faces(ctag)
            if faces.size == 0:
                raise CaseError(f"coupling.interface: the mesh has no faces tagged '{ctag}'")
            self.links.append((k, faces, np.asarray(shift, dtype=float)))
        self.sides = np.array([k for k, _, _ in self.links], dtype=np.int8)
        self.interface_faces = np.concatenate([f for _, f, _ in self.links])
        self._host = None  # (gid array, rows, host cells)
        self._ghost_src = None
        self._pairs = None      # (configuration, coupling pairs)
        self._receipts = None   # (cell ends i, j, fluxes) of the last exchange
        self._cell_node = None  # closure node of each cell (-1: not on the interface)
        self.W_cells = None
        self.G_cells = None
        self.W_half = None
        # the interface face vector of each host cell: the cells' own closure is
        # sum_i A_ci = A_f(interface) (its other faces close with it)
        self.face_of_cell = np.zeros((cells.mesh.n_cells, cells.law.dim))
        np.add.at(self.face_of_cell, cells.mesh.bcell[self.interface_faces],
                  cells.mesh.bA[self.interface_faces])

    def _shift_of(self, side):
        """Shift (N, dim) into the cells' frame for particles of the given sides."""
        out = np.zeros((side.shape[0], self.cells.law.dim))
        for k, _, shift in self.links:
            out[side == k] = shift
        return out

    # -- buffers ---------------------------------------------------------------------
    def coupled_rows(self, pstate) -> np.ndarray:
        return np.flatnonzero((pstate["kind"] == BUFFER) & np.isin(pstate["side"], self.sides))

    def hosts(self, pstate):
        """The cell containing each coupled buffer (rows of ``coupled_rows``), whose
        reconstruction gives its state; cached per particle set."""
        rows = self.coupled_rows(pstate)
        key = pstate["gid"]
        if self._host is not None and self._host[0] is key and self._host[1].shape == rows.shape:
            return self._host[2]
        xb = pstate["x"][rows] + self._shift_of(pstate["side"][rows])
        c = locate_cells(self.cells.mesh, xb)
        if np.any(c < 0):
            k = rows[int(np.flatnonzero(c < 0)[0])]
            raise CaseError(f"coupling: the buffer particle at {np.round(pstate['x'][k], 6).tolist()} "
                            "lies in no cell: the finite-volume region must be at least two kernel "
                            "supports deep behind the interface")
        self._host = (key, rows, c)
        return c

    def cell_ghosts(self, pstate):
        """The ghost state of every interface face of the cells: the state of the fluid
        particle nearest to the mirror of the cell's centroid across the face (the cells'
        gradients and limiters see the particles as their neighbours)."""
        from scipy.spatial import cKDTree

        from hybrid.particles.population import FLUID
        from hybrid.physics.euler import extensive_to_primitive

        m = self.cells.mesh
        f = self.interface_faces
        key = pstate["gid"]
        if self._ghost_src is None or self._ghost_src[0] is not key:
            fluid = np.flatnonzero(pstate["kind"] == FLUID)
            tree = cKDTree(pstate["x"][fluid])
            src = []
            for _, faces, shift in self.links:
                xg = 2.0 * m.bx[faces] - m.centroids[m.bcell[faces]] - shift
                src.append(fluid[np.atleast_1d(tree.query(xg)[1])])
            self._ghost_src = (key, np.concatenate(src))
        src = self._ghost_src[1]
        w = pstate["w"][src] if "w" in pstate else self.particles.configuration(pstate).w[src]
        W = np.empty((src.size, pstate["wU"].shape[1]))
        extensive_to_primitive(np.ascontiguousarray(pstate["wU"][src]), np.ascontiguousarray(w),
                               self.cells.params, W)
        self.cells.W_inflow[f, :W.shape[1]] = W

    def set_cells(self, W, G=None, W_half=None):
        """The cell state (and limited gradients) of the current stage; with MUSCL-Hancock
        also the cells' states predicted half a step ahead (``W_half``), which the buffers
        take in the particles' predictor."""
        self.W_cells = W
        self.G_cells = G
        self.W_half = W_half

    def buffer_states(self, pstate, W, half=False):
        """W[b] <- the host cell's state at x_b for every coupled buffer b,
        W_c + grad W_c . (x_b - x_c); with ``half`` from the cells' predicted state W_c^{n+1/2}
        (the Hancock half step: a buffer is predicted as its host cell is)."""
        rows = self.coupled_rows(pstate)
        if rows.size == 0:
            return
        c = self.hosts(pstate)
        Wc = self.W_half if half else self.W_cells
        Wb = Wc[c].copy()
        if self.reconstruct and self.G_cells is not None:
            d = (pstate["x"][rows] + self._shift_of(pstate["side"][rows])
                 - self.cells.mesh.centroids[c])
            Wb += np.einsum("bva,ba->bv", self.G_cells[c], d)
            bad = ~((Wb[:, 0] > 0.0) & (Wb[:, -1] > 0.0))
            Wb[bad] = Wc[c[bad]]
        W[rows] = Wb

    def buffer_gradients(self, cfg, grad):
        """grad[b] <- the host cell's limited gradient for every coupled buffer b (the pair
        reconstruction from a buffer is then the cells' own, second order)."""
        if self.G_cells is None or not self.reconstruct:
            return
        view = {"kind": cfg.kind, "side": cfg.side, "gid": cfg.gid, "x": cfg.geo.x[:cfg.n]}
        rows = self.coupled_rows(view)
        if rows.size:
            grad[rows] = self.G_cells[self.hosts(view)]

    def view(self, cfg):
        """The configuration's rows as a state-like mapping (kind, side, gid, x)."""
        return {"kind": cfg.kind, "side": cfg.side, "gid": cfg.gid, "x": cfg.geo.x[:cfg.n]}

    # -- the coupling pairs ------------------------------------------------------------
    def interface_weights(self, xm, side):
        """(cells (K, S), w (K, S)) of points xm (K, dim) in the cells' frame on the
        interface of each one's particle side: the weights of linear interpolation between
        the interface faces' centroids along the interface (S = 1 in 1D, 2 in 2D, 3 in 3D),
        so that sum_c w_c = 1 and sum_c w_c (x_f(c) - x_m) = 0 tangentially; the nearest face
        beyond the outermost ones."""
        m = self.cells.mesh
        dim = self.cells.law.dim
        S = dim
        cells = np.zeros((xm.shape[0], S), dtype=np.int64)
        w = np.zeros((xm.shape[0], S))
        for k, faces, _ in self.links:
            mine = np.flatnonzero(side == k)
            if mine.size == 0:
                continue
            a = self.particles.bnd.sides[k].axis
            tang = [d for d in range(dim) if d != a]
            fc, fcell = m.bx[faces][:, tang], m.bcell[faces]
            # periodic copies of the faces along periodic tangential axes
            for d_i, d in enumerate(tang):
                if d in m.periodic:
                    L = float(m.points[:, d].max() - m.points[:, d].min())
                    sh = np.zeros(len(tang))
                    sh[d_i] = L
                    fc = np.concatenate([fc, fc - sh, fc + sh])
                    fcell = np.concatenate([fcell, fcell, fcell])
            t = xm[mine][:, tang]
            if dim == 1:
                cells[mine, 0] = fcell[0]
                w[mine, 0] = 1.0
            elif dim == 2:
                o = np.argsort(fc[:, 0])
                c, cc = fc[o, 0], fcell[o]
                u = np.clip(np.searchsorted(c, t[:, 0]), 1, c.size - 1)
                lam = np.clip((t[:, 0] - c[u - 1]) / (c[u] - c[u - 1]), 0.0, 1.0)
                cells[mine, 0], cells[mine, 1] = cc[u - 1], cc[u]
                w[mine, 0], w[mine, 1] = 1.0 - lam, lam
            else:
                from scipy.spatial import Delaunay, cKDTree

                tri = Delaunay(fc)
                simp = tri.find_simplex(t)
                inside = simp >= 0
                T = tri.transform[simp[inside]]
                b = np.einsum("kij,kj->ki", T[:, :2], t[inside] - T[:, 2])
                bary = np.column_stack([b, 1.0 - b.sum(axis=1)])
                cells[mine[inside]] = fcell[tri.simplices[simp[inside]]]
                w[mine[inside]] = bary
                out = mine[~inside]
                if out.size:
                    cells[out, 0] = fcell[cKDTree(fc).query(t[~inside])[1]]
                    w[out, 0] = 1.0
        return cells, w

    def coupling_pairs(self, cfg):
        """The pairs between a fluid particle and a coupled buffer, cached per configuration:
        (k: index in the configuration's unique pairs, i, j, dx, A (uncorrected), buffer_is_j,
        cells (K, S), w (K, S)): the flux of each is shared among the interface cells with
        the weights of its midpoint (``interface_weights``) instead of going to one cell,
        which keeps the cells' tangential flux consistent (the moment sum_k w A_k (x_k - x_f)
        of the pairs vanishes on a lattice)."""
        if self._pairs is not None and self._pairs[0] is cfg:
            return self._pairs[1]
        P = self.particles
        view = self.view(cfg)
        rows = self.coupled_rows(view)
        coupled = np.zeros(cfg.n_all, dtype=bool)
        coupled[rows] = True
        ps = P.pair_set(cfg)
        i, j, dx, _ = cfg.geo.neighbours.unique_pairs(cfg.geo.x)
        ci, cj = coupled[i], coupled[j]
        fi, fj = ~cfg.fixed[i], ~cfg.fixed[j]
        k = np.flatnonzero((ci & fj) | (cj & fi))
        bj = cj[k]
        b = np.where(bj, j[k], i[k])
        xm = cfg.geo.x[i[k]] - 0.5 * dx[k] + self._shift_of(cfg.side[b])
        cells, w = self.interface_weights(xm, cfg.side[b])
        out = {"k": k, "i": i[k], "j": j[k], "dx": np.ascontiguousarray(dx[k]),
               "A": np.ascontiguousarray(ps.A[k]), "buffer_is_j": bj, "cells": cells, "w": w,
               "A_closed": np.ascontiguousarray(ps.A[k])}
        self._pairs = (cfg, out)
        return out

    def closed(self, cfg, mu):
        """After the closure: the closed vectors of the split pairs (particle, cell c),
        w_c (A_k + |A_k| (mu_i - mu_j)) with the cell's node as the buffer end, and their
        sum over the cells, the closed vector of pair k as the particle sees it."""
        cp = self.coupling_pairs(cfg)
        if cp["k"].size == 0:
            return
        mu_c = mu[self._cell_node[cp["cells"]]]                       # (K, S, dim)
        bj = cp["buffer_is_j"][:, None, None]
        mu_i = np.where(bj, mu[cp["i"]][:, None, :], mu_c)
        mu_j = np.where(bj, mu_c, mu[cp["j"]][:, None, :])
        A = cp["A"][:, None, :]
        Asub = cp["w"][:, :, None] * (A + np.linalg.norm(A, axis=2)[:, :, None] * (mu_i - mu_j))
        cp["A_closed"] = np.ascontiguousarray(Asub.sum(axis=1))
        # the split pairs with a weight: their parent pair, closed vector, and cell ends
        # (the other end an index past the cells, which scatter_pair_fluxes skips)
        live = cp["w"] > 0.0
        lp, ls = np.nonzero(live)
        cells = cp["cells"][lp, ls]
        past = np.full(lp.size, self.cells.mesh.n_cells, dtype=np.int64)
        bj = cp["buffer_is_j"][lp]
        cp.update(live_pair=lp, A_live=np.ascontiguousarray(Asub[lp, ls]),
                  i_live=cp["i"][lp], j_live=cp["j"][lp],
                  cell_i=np.where(bj, past, cells), cell_j=np.where(bj, cells, past))

    def checkpoint_arrays(self, cfg) -> dict:
        """What the closure's last solve left here beyond its solution: the closure node of
        each cell (the rest of the layer is a function of the state, rebuilt after a
        restart)."""
        return {} if self._cell_node is None else {"cell_node": self._cell_node}

    def restore_arrays(self, arrays, cfg, mu) -> None:
        """Install ``checkpoint_arrays`` for the restored configuration ``cfg`` and, when
        ``cfg`` keeps the closure's multipliers, redo ``closed`` with that solve's full
        solution ``mu`` (interface cells included), as the solve did."""
        if "cell_node" in arrays:
            self._cell_node = arrays["cell_node"]
        if cfg.mu is not None and mu is not None:
            self.closed(cfg, mu)

    def exchange(self, cfg, W_all, grad, gc, v0_all, dU):
        """The fluxes of the coupling pairs: the states W_L, W_R of the particles'
        reconstruction along pair k (its closed vector; a buffer's end extrapolated by its
        cell's limited gradient as it is: limited once more along the pair, the round-off of
        a perturbed cloud in a free stream grew 2% a step), then per split pair (k, c)
        G_kc = |A_kc| g(n_kc, W_L, W_R; s_k): the fluid end loses sum_c G_kc (dU), cell c
        gains G_kc (kept for ``receipts_to_cells``)."""
        from hybrid.pairs.flux import pair_fluxes
        from hybrid.schemes.sph_ale import pair_states

        P = self.particles
        cp = self.coupling_pairs(cfg)
        K, nvar = cp["k"].size, W_all.shape[1]
        if K == 0:
            self._receipts = None
            return
        WL, WR, s = np.empty((K, nvar)), np.empty((K, nvar)), np.empty(K)
        along = np.ones(W_all.shape[0], dtype=np.bool_)
        if self.G_cells is not None and self.reconstruct:
            along[self.coupled_rows(self.view(cfg))] = False  # the cells' own reconstruction
        pair_states(cp["i"], cp["j"], cp["dx"], cp["A_closed"], W_all, grad, gc, P.centroid,
                    v0_all, P.lim, P.order, WL, WR, s, P.characteristic, P.params, P.positive,
                    along)
        lp = cp["live_pair"]
        G = np.empty((lp.size, nvar))
        pair_fluxes(P.flux_name, cp["A_live"], s[lp], WL[lp], WR[lp], P.params, G)
        scatter_pair_fluxes(cp["i_live"], cp["j_live"], G, dU, dU.shape[0])
        self._receipts = (cp["cell_i"], cp["cell_j"], G)

    def receipts_to_cells(self, pstate, dU_cells, rows=None):
        """Add what the coupling pairs delivered in the last particle rhs to the cells;
        ``rows``: the row of dU_cells of every cell of the layer's mesh, and past the last
        cell, ``dU_cells.shape[0]`` for cells not held there (an MPI rank's, ``hybrid.mpi.hybrid``)."""
        if self._receipts is not None:
            ci, cj, G = self._receipts
            if rows is not None:
                ci, cj = rows[ci], rows[cj]
            scatter_pair_fluxes(ci, cj, G, dU_cells, dU_cells.shape[0])

    # -- closure over particles and interface cells -----------------------------------
    def closure_graph(self, cfg, pi, pj, A, r, fixed):
        """The closure graph with the coupling pairs (fluid particle, coupled buffer) split
        into pairs (particle, interface cell c) of vectors w_c A_k (``coupling_pairs``); an
        interface cell is a free node whose residual is sum of its pairs' vectors minus its
        interface face vector A_f (its other faces close with it). Coupled buffers drop out
        (isolated, fixed). Returns (node of each configuration row, pi, pj, A, r, fixed)."""
        n0 = r.shape[0]
        nodes = np.arange(cfg.n_all, dtype=np.int64)
        cp = self.coupling_pairs(cfg)
        rows = self.coupled_rows(self.view(cfg))
        if rows.size == 0:
            return nodes, pi, pj, A, r, fixed
        coupled = np.zeros(n0, dtype=bool)
        coupled[rows] = True
        keep = ~(coupled[pi] | coupled[pj])
        used, local = np.unique(cp["cells"], return_inverse=True)
        self._cell_node = np.full(self.cells.mesh.n_cells, -1, dtype=np.int64)
        self._cell_node[used] = n0 + np.arange(used.size)
        cn = self._cell_node[cp["cells"]]                     # (K, S) cell nodes
        S = cn.shape[1]
        bj = np.repeat(cp["buffer_is_j"], S)
        fluid = np.repeat(np.where(cp["buffer_is_j"], cp["i"], cp["j"]), S)
        Asub = (cp["A"][:, None, :] * cp["w"][:, :, None]).reshape(-1, A.shape[1])
        sub_i = np.where(bj, fluid, cn.ravel())
        sub_j = np.where(bj, cn.ravel(), fluid)
        nz = cp["w"].ravel() > 0.0
        qi = np.concatenate([pi[keep], sub_i[nz]])
        qj = np.concatenate([pj[keep], sub_j[nz]])
        qA = np.concatenate([A[keep], Asub[nz]])
        m = n0 + used.size
        rr = np.zeros((m, r.shape[1]))
        rr[:n0] = r
        rr[rows] = 0.0
        contrib = np.zeros((m, r.shape[1]))
        np.add.at(contrib, qj[qj >= n0], -qA[qj >= n0])
        np.add.at(contrib, qi[qi >= n0], qA[qi >= n0])
        cell_rows = n0 + np.arange(used.size)
        rr[cell_rows] = contrib[cell_rows] - self.face_of_cell[used]
        fx = np.concatenate([fixed, np.zeros(used.size, dtype=bool)])
        fx[rows] = True
        return nodes, qi, qj, qA, rr, fx
