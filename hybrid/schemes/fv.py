"""Cell-centred finite volumes on unstructured meshes (docs/schemes.md).

    d(w_i U_i)/dt = - sum_faces |A_f| g(n_f, W_L, W_R; 0)

with W_L, W_R the cell values (first order) or MUSCL values extrapolated to the face
centroid from least-squares gradients of the primitive variables, limited
(``hybrid.fluxes.reconstruction``). Faces are a ``PairSet``: the same pair-flux kernel as
the particles. Boundary faces exchange flux with ghost states (``hybrid.boundary.fv``).
"""
from __future__ import annotations

from contextlib import contextmanager

import numpy as np
from numba import njit, prange

from hybrid.boundary.fv import COUPLED, boundary_arrays, ghost_states
from hybrid.boundary.states import NONREFLECTING, nonreflecting_increments
from hybrid.boundary.spec import periodic_axes
from hybrid.errors import CaseError
from hybrid.fluxes import get_flux
from hybrid.fluxes import reconstruction as rec
from hybrid.io.case import NUMBER, Param, case_path, nonnegative, one_of
from hybrid.fluxes.registry import flux_name
from hybrid.pairs import PairSet, accumulate_pair_fluxes
from hybrid.pairs.accumulate import chunk_bounds, chunk_count, gather_pair_fluxes
from hybrid.pairs.flux import unit_normal
from hybrid.parallel import threaded
from hybrid.schemes import fv_fused, fv_line
from hybrid.physics.euler import (cons_to_prim_row, extensive_to_primitive, max_signal_speed_array,
                                  primitive_time_derivative)
from hybrid.schemes.base import Scheme, weighted_l1

AXES = {"x": 0, "y": 1, "z": 2}
#: what the MUSCL limiter acts on (scheme.variables)
VARIABLES = ("primitive", "characteristic")


@njit(cache=True)
def fv_time_step(W, volumes, perimeter, params, cfl):
    """dt = cfl * min_i 2 w_i / (sum_f |A_f| (|v_i| + c_i))  (1D: cfl dx / (|v| + c))."""
    lam = max_signal_speed_array(W, params)
    dt = np.inf
    for i in range(W.shape[0]):
        d = 2.0 * volumes[i] / (perimeter[i] * lam[i])
        if d < dt:
            dt = d
    return cfl * dt


@threaded(cache=True)
def fv_time_step_blocks(W, volumes, perimeter, params, cfl, bounds):
    """``fv_time_step`` over the row blocks ``bounds`` in parallel."""
    nchunk = bounds.shape[0] - 1
    dts = np.full(nchunk, np.inf)
    for c in prange(nchunk):
        a = bounds[c]
        b = bounds[c + 1]
        if a < b:
            dts[c] = fv_time_step(W[a:b], volumes[a:b], perimeter[a:b], params, cfl)
    return dts.min()


@njit(cache=True)
def cell_perimeters(i, j, A, bcell, bA, n_cells):
    """sum over the faces of each cell of |A_f|."""
    out = np.zeros(n_cells)
    n = np.empty(A.shape[1])  # (unit_normal's normal, unused here)
    for k in range(i.shape[0]):
        a = unit_normal(A, k, n)
        out[i[k]] += a
        out[j[k]] += a
    for k in range(bcell.shape[0]):
        out[bcell[k]] += unit_normal(bA, k, n)
    return out


@njit(cache=True)
def all_physical(wU, volumes, params):
    """True if every entry of wU is finite and every volume, density and pressure > 0 and
    finite (the guard's question, ``Scheme.unphysical``, in one pass; W_i as
    ``extensive_to_primitive`` forms it, one row at a time)."""
    n, nvar = wU.shape
    row = np.empty((1, nvar))
    for i in range(n):
        if not (volumes[i] > 0.0 and np.isfinite(volumes[i])):
            return False
        iw = 1.0 / volumes[i]
        for v in range(nvar):
            if not np.isfinite(wU[i, v]):
                return False
            row[0, v] = wU[i, v] * iw
        cons_to_prim_row(row, 0, params, row, 0)
        if not (row[0, 0] > 0.0 and row[0, nvar - 1] > 0.0
                and np.isfinite(row[0, 0]) and np.isfinite(row[0, nvar - 1])):
            return False
    return True


def nb_faces_of(btype, code) -> np.ndarray:
    """Indices of the boundary faces of type ``code``."""
    return np.flatnonzero(np.asarray(btype) == code).astype(np.int64)


def build_mesh(case: dict):
    """The FVMesh a case describes ([mesh] section)."""
    from hybrid.mesh import builders

    m = case["mesh"]
    dim = case["physics"]["dim"]
    if m["type"] == "file":
        if not m["file"]:
            raise CaseError("mesh: type = 'file' needs mesh.file = 'path/to/mesh.msh'")
        path = case_path(case, m["file"])
        if not path.exists():
            raise CaseError(f"mesh.file '{m['file']}' does not exist (looked for {path})")
        mesh = builders.from_meshio(path)
    else:
        cells = m["cells"] if isinstance(m["cells"], list) else [m["cells"]]
        bounds = m["bounds"]
        if len(bounds) < dim or len(cells) < dim:
            raise CaseError(f"mesh: 'bounds' and 'cells' need {dim} entries for physics.dim = {dim}")
        holes = {tag: spec for tag, spec in case["boundary"].items()
                 if isinstance(spec, dict) and spec.get("type") == "wall" and spec.get("shape")}
        if holes:
            if m["type"] != "rectangle" or m["refine"]:
                raise CaseError("mesh: shaped walls in [boundary] are cut from a generated "
                                "mesh of type 'rectangle' only (no refine); use mesh.type = 'file'")
            from hybrid.mesh.holes import rectangle_with_holes

            mesh = rectangle_with_holes(cells[:dim], bounds[:dim], holes, m["element"])
        else:
            mesh = builders.structured(m["type"], cells[:dim], bounds[:dim], m["element"],
                                       m["refine"])
    if mesh.dim != dim:
        raise CaseError(f"mesh: the mesh is {mesh.dim}D but physics.dim = {dim}")
    for axis in periodic_axes(case["boundary"], m["periodic"], dim, "mesh.periodic"):
        mesh = builders.make_periodic(mesh, axis)
    return mesh


class FiniteVolume(Scheme):
    """Godunov-type cell-centred finite volumes, first order or MUSCL second order."""

    name = "fv"
    DOMAIN = "mesh"
    PARAMS = {
        "name": Param("fv", str),
        "flux": Param("adaptive", str, "numerical flux: adaptive (exact at strong jumps, HLLC "
                      "elsewhere) | exact | hllc | hll | rusanov | roe"),
        "order": Param(2, int, "1 (Godunov) or 2 (MUSCL)", one_of(1, 2)),
        "limiter": Param("barth_jespersen", str,
                         "minmod | van_leer | barth_jespersen | venkatakrishnan | none"),
        "venkatakrishnan_k": Param(5.0, NUMBER, "K of the Venkatakrishnan limiter", nonnegative),
        "variables": Param("primitive", str, "limiting of: primitive (rho, v, p) | "
                           "characteristic (Euler wave components along grad ln rho + grad ln p)",
                           one_of(*VARIABLES)),
    }

    def __init__(self, mesh, law, flux="adaptive", order=2, limiter="barth_jespersen",
                 boundary=None, venkatakrishnan_k=5.0, hancock=False, variables="primitive"):
        self.mesh = mesh
        self.law = law
        self.params = law.params
        self.flux_name = flux
        self.flux = get_flux(flux)
        self.order = order
        self.limiter_name = limiter
        if order == 2:
            K = {"K": float(venkatakrishnan_k)} if limiter == "venkatakrishnan" else {}
            self.limiter = rec.get_limiter(limiter, **K)
        self.hancock = hancock and order == 2
        if variables not in VARIABLES:
            raise CaseError(f"scheme.variables = '{variables}': expected one of {', '.join(VARIABLES)}")
        self.variables = variables
        self.characteristic = variables == "characteristic"
        if self.characteristic and law.name != "euler":
            raise CaseError(f"scheme.variables = 'characteristic' needs the Euler equations "
                            f"(physics '{law.name}' has no characteristic fields here)")
        self.dt = 0.0
        self.venkatakrishnan_k = float(venkatakrishnan_k)
        self.volumes = mesh.volumes
        nb = mesh.bcell.shape[0]
        self.btype, self.W_inflow = boundary_arrays(boundary or {}, mesh.btag, mesh.tag_names, law,
                                                    periodic_tags=[f"{'xyz'[a]}{e}" for a in mesh.periodic
                                                                 for e in ("min", "max")])
        # hybrid runs: the faces of the interface carry no flux (the particles' pairs with the
        # buffer particles in the cells do)
        self.coupled_faces = nb_faces_of(self.btype, COUPLED)
        # the boundary faces whose flux the outflow books (None: all; an MPI rank: the
        # global boundary faces of its owned cells, ``hybrid.mpi.fv``)
        self.counted_bfaces = None
        self.bpairs = PairSet(mesh.bcell, mesh.n_cells + np.arange(nb, dtype=np.int64), mesh.bA, mesh.bx)
        self.perimeter = cell_perimeters(mesh.faces.i, mesh.faces.j, mesh.faces.A,
                                         mesh.bcell, mesh.bA, mesh.n_cells)
        self.s_faces = np.zeros(len(mesh.faces))
        self.s_bfaces = np.zeros(nb)
        self.geometry = fv_fused.face_geometry(mesh)
        self.flux_registered = flux_name(flux)
        # nonreflecting faces: the distance along n from their cell's centroid to its ghost,
        # twice the centroid's distance to the face (``nonreflecting_increments``)
        self.nonreflecting = nb_faces_of(self.btype, NONREFLECTING)
        if self.nonreflecting.size and law.name != "euler":
            raise CaseError(f"boundary: 'nonreflecting' needs the Euler equations (physics "
                            f"'{law.name}' has no acoustic waves here)")
        n_b = mesh.bA / np.linalg.norm(mesh.bA, axis=1)[:, None]
        self.depth = 2.0 * np.abs(np.einsum("kd,kd->k", mesh.bx - mesh.centroids[mesh.bcell], n_b))
        self.line = (self._line_work() if mesh.dim == 1 and law.name == "euler"
                     and not self.nonreflecting.size else None)
        if order == 2 or self.line is not None:
            self.ls = rec.least_squares_setup(mesh)
            if self.nonreflecting.size:  # their gradient ghosts (``gradient_ghosts``)
                self.extrapolation = rec.extrapolated_ghost_map(self.ls, self.nonreflecting)
        self.positive = np.array([0, law.nvar - 1], dtype=np.int64)
        self.zero_gradients = (np.zeros((mesh.n_cells, law.nvar, law.dim)) if order == 1
                               else None)

    @classmethod
    def from_case(cls, case, law):
        s = case["scheme"]
        return cls(build_mesh(case), law, flux=s["flux"], order=s["order"], limiter=s["limiter"],
                   boundary=case["boundary"], venkatakrishnan_k=s["venkatakrishnan_k"],
                   variables=s["variables"],
                   hancock=case["time"]["integrator"] == "hancock")

    def prepare_step(self, state, t, dt):
        """MUSCL-Hancock needs dt for its half-step predictor."""
        self.dt = dt

    FIRST_ORDER_FALLBACK = True

    @contextmanager
    def first_order(self):
        """Godunov's first-order scheme (no reconstruction) within the block."""
        saved = self.order, self.hancock
        if self.zero_gradients is None:
            self.zero_gradients = np.zeros((self.mesh.n_cells, self.law.nvar, self.law.dim))
        self.order, self.hancock = 1, False
        try:
            yield
        finally:
            self.order, self.hancock = saved

    # -- state -------------------------------------------------------------------------
    def initial_state(self, primitive_at):
        W = primitive_at(self.mesh.centroids)
        U = self.law.prim_to_cons(W)
        return {"wU": U * self.volumes[:, None], "outflow": np.zeros(self.law.nvar)}

    def cell_primitives(self, state):
        wU = np.ascontiguousarray(state["wU"], dtype=np.float64)
        W = np.empty_like(wU)
        extensive_to_primitive(wU, self.volumes, self.params, W)
        return W

    def unphysical(self, state):
        """``Scheme.unphysical``, with one compiled pass for the usual answer (None)."""
        if (state["wU"].shape[0] != np.shape(state["outflow"])[0]
                and all_physical(np.ascontiguousarray(state["wU"], dtype=np.float64),
                                 self.volumes, self.params)):
            return None
        return super().unphysical(state)

    def face_states(self, W):
        """(W_L, W_R) on interior faces and the inside state on boundary faces (the
        general reconstruction path of ``reference_rhs``)."""
        f = self.mesh.faces
        if self.order == 1:
            self.set_incoming_waves(W, np.zeros((W.shape[0], W.shape[1], self.law.dim)))
            return W[f.i], W[f.j], W[self.mesh.bcell]
        if self.characteristic:  # the limited gradients of the characteristic components
            G, Wp = self._muscl(W, 0.5 * self.dt, self.hancock)
            self.set_incoming_waves(Wp, G)
            fs = rec.face_values(self.ls, Wp, G)
            return fs.WL, fs.WR, fs.WB
        ghosts = self.gradient_ghosts(W)
        grad = rec.ls_gradient(self.ls, W, ghosts)
        alpha = rec.limiter_factors(self.limiter, self.ls, W, ghosts, grad)
        if self.hancock:
            Wp = np.empty_like(W)
            primitive_time_derivative(W, grad * alpha[:, :, None], self.params, 0.5 * self.dt, Wp,
                                      np.zeros((0, self.law.dim)))
            W = Wp
        self.set_incoming_waves(W, grad * alpha[:, :, None])
        fs = rec.face_values(self.ls, W, grad, alpha)
        return fs.WL, fs.WR, fs.WB

    def gradient_ghosts(self, W):
        """The ghost states that the cells' gradients and limiters see: the conditions' outside
        states of the cell values, except on nonreflecting faces, where the ghost is the
        inside cell's value extrapolated linearly to the ghost point, W_i + d . grad W_i, by
        the least-squares gradient that this ghost enters (``extrapolated_ghost_map``), so
        that the outgoing waves reach the face with their slope."""
        bc = self.mesh.bcell
        Wg = np.empty((bc.shape[0], W.shape[1]))
        ghost_states(W[bc], self.mesh.bA, self.btype, self.W_inflow, self.params[0], Wg)
        nr = self.nonreflecting
        if nr.size:
            Wg[nr] = W[bc[nr]]
            G1 = rec.ls_gradient(self.ls, W, Wg)
            d = self.ls.ghost_x[nr] - self.mesh.centroids[bc[nr]]
            Wg[nr] = W[bc[nr]] + self.extrapolation @ np.einsum("kvd,kd->kv", G1[bc[nr]], d)
        return Wg

    def set_incoming_waves(self, W, G):
        """The incoming-wave increments of the nonreflecting faces from the cell states W and
        their limited gradients G (``nonreflecting_increments``; they sit in W_inflow)."""
        if self.nonreflecting.size:
            nonreflecting_increments(W, G, self.mesh.bcell, self.mesh.bA, self.depth, self.btype,
                                     self.W_inflow, self.params[0])

    def reference_rhs(self, state, t):
        """``rhs`` through the general pieces: ``reconstruction.face_values`` and the
        pair-flux interface ``hybrid.pairs.accumulate_pair_fluxes`` (tests compare)."""
        W = self.cell_primitives(state)
        WL, WR, Wb = self.face_states(W)
        Wg = np.empty_like(Wb)
        ghost_states(Wb, self.mesh.bA, self.btype, self.W_inflow, self.params[0], Wg)
        dU = np.zeros_like(state["wU"])
        accumulate_pair_fluxes(self.flux, self.mesh.faces, self.s_faces, WL, WR, self.params, dU)
        Gb = accumulate_pair_fluxes(self.flux, self.bpairs, self.s_bfaces, Wb, Wg, self.params, dU)
        if self.coupled_faces.size:  # take the interface fluxes back out
            np.add.at(dU, self.mesh.bcell[self.coupled_faces], Gb[self.coupled_faces])
            Gb[self.coupled_faces] = 0.0
        if self.counted_bfaces is not None:
            Gb = Gb[self.counted_bfaces]
        return {"wU": dU, "outflow": Gb.sum(axis=0)}

    def limited_gradients(self, W):
        """The limited least-squares gradients alpha_i grad W_i (n, nvar, dim) of the cell
        states W that the MUSCL faces use (zeros at first order)."""
        if self.order == 1:
            return np.zeros((W.shape[0], W.shape[1], self.law.dim))
        return self._muscl(W, 0.0, False)[0]

    def _muscl(self, W, half_dt, hancock):
        """(G, Wp): the limited gradients of W and, with ``hancock``, the states predicted
        half_dt ahead (``fv_fused.limited_gradients``)."""
        n, nvar = W.shape
        G = np.empty((n, nvar, self.law.dim))
        Wg = rec.ghost_rows(self.gradient_ghosts(W), nvar)
        st = self.ls
        kind, bounded, geo, eps2 = rec.limiter_arrays(self.limiter, st)
        Wp = np.empty_like(W)
        fv_fused.limited_gradients(kind, bounded, self.characteristic, st.offsets, st.nbr,
                                   st.wd, st.Minv, geo, W, Wg, eps2, self.params, half_dt,
                                   hancock, chunk_bounds(n, chunk_count(n, 16)), G, Wp)
        return G, Wp

    def rhs(self, state, t, gradients=None, predicted=None):
        """d(w U)/dt of every cell through the fused kernels of ``fv_fused``. ``gradients``:
        the ``limited_gradients`` of this state, where the caller has them already (a hybrid
        stage computes them for its buffer particles; without Hancock the faces then
        extrapolate from W itself, so the result is the same bit for bit); with Hancock,
        ``predicted`` the states ``_muscl`` predicted with them."""
        if self.flux_registered is None:
            return self.reference_rhs(state, t)
        W = self.cell_primitives(state)
        if self.line is not None:
            dU, outflow = self._line_rhs(W)
            return {"wU": dU, "outflow": outflow}
        n, nvar = W.shape
        if self.order == 2 and gradients is not None and not self.hancock:
            G, Wp = gradients, W
        elif self.order == 2 and gradients is not None and predicted is not None:
            G, Wp = gradients, predicted
        elif self.order == 2:
            G, Wp = self._muscl(W, 0.5 * self.dt, self.hancock)
        else:  # first order: zero gradients, cell values on the faces
            G = self.zero_gradients
            Wp = W
        self.set_incoming_waves(Wp, G)
        g = self.geometry
        F = np.empty((g.fi.shape[0] + g.bcell.shape[0], nvar))
        fv_fused.FACE_FLUXES[self.flux_registered](
            ((g.fi, g.fj, g.n, g.area, g.rL, g.rR),
             (g.bcell, g.bA, g.bn, g.barea, g.rB, self.btype, self.W_inflow),
             (Wp, G, self.positive, self.params, chunk_bounds(F.shape[0], chunk_count(F.shape[0], 16))),
             F))
        if self.coupled_faces.size:
            F[g.fi.shape[0] + self.coupled_faces] = 0.0
        dU = np.empty_like(W)
        gather_pair_fluxes(g.offsets, g.face, g.sign, F, dU)
        Fb = F[g.fi.shape[0]:]
        if self.counted_bfaces is not None:
            Fb = Fb[self.counted_bfaces]
        return {"wU": dU, "outflow": Fb.sum(axis=0)}

    def _line_work(self):
        """The work arrays of the 1D kernel (``fv_line``), allocated once; None if the
        flux is not registered."""
        if self.flux_registered is None:
            return None
        n, nb = self.mesh.n_cells, self.mesh.bcell.shape[0]
        rows = (np.empty(1), np.empty(3), np.empty(4), np.empty(4), np.empty(4), np.empty((4, 1)))
        # Wg with a row to read on a periodic line (``rec.stencil_value``)
        return (np.empty((max(nb, 1), 3)), np.empty((n, 3, 1)), np.empty((n, 3)), rows, np.empty((3, 3)))

    def _line_rhs(self, W):
        """d(w U)/dt of a 1D mesh through ``fv_line.LINE_RATES`` (one kernel call)."""
        st, g = self.ls, self.geometry
        if self.order == 2:
            kind, bounded, geo, eps2 = rec.limiter_arrays(self.limiter, st)
        else:
            kind, bounded, eps2 = -1, False, st.h
        dU = np.empty_like(W)
        outflow = np.empty(3)
        fv_line.LINE_RATES[self.flux_registered, bool(self.characteristic)](
            ((st.offsets, st.nbr, st.wd, st.Minv, st.d, st.r),
             (kind, bounded, self.characteristic, eps2),
             (g.fi, g.fj, g.n, g.area, g.rL, g.rR),
             (g.bcell, g.bA, g.bn, g.barea, g.rB, self.btype, self.W_inflow),
             (W, self.params, 0.5 * self.dt, self.hancock,
              fv_line.SCALAR_MODE.get(self.flux_registered, fv_line.ARRAY)),
             self.line, (dU, outflow)))
        return dU, outflow

    def max_dt(self, state, cfl):
        W = self.cell_primitives(state)
        n = W.shape[0]
        if self.line is not None:  # 1D: one serial pass (below the threads' threshold)
            return fv_time_step(W, self.volumes, self.perimeter, self.params, cfl)
        return fv_time_step_blocks(W, self.volumes, self.perimeter, self.params, cfl,
                                   chunk_bounds(n, chunk_count(n)))

    # -- views -----------------------------------------------------------------------
    def points(self, state):
        return self.mesh.centroids

    def weights(self, state):
        return self.volumes

    def primitive(self, state):
        return self.cell_primitives(state)

    def snapshot(self, state):
        W = self.cell_primitives(state)
        data = self.law.primitive_fields(W)
        data["volume"] = self.volumes
        return {"points": self.mesh.points, "cells": self.mesh.cells, "cell_data": data,
                "point_data": None}

    def l1_errors(self, state, exact, t):
        """1D: against exact cell averages (docs/errors.md); else exact at centroids."""
        W = self.cell_primitives(state)
        if self.law.dim == 1 and hasattr(exact, "riemann"):
            edges = self.mesh.edges_1d()
            av = exact.riemann.cell_averages(edges, t)
            We = np.zeros_like(W)
            We[:, 0], We[:, 1], We[:, -1] = av["density"], av["velocity"], av["pressure"]
        elif hasattr(exact, "cell_averages"):
            We = exact.cell_averages(self.mesh, t)
        else:
            We = exact(self.mesh.centroids, t)
        return weighted_l1(W, We, self.volumes, self.law.dim)

    def provenance(self):
        return {"scheme": self.name, "flux": self.flux_name, "order": str(self.order),
                "limiter": self.limiter_name if self.order == 2 else "none"}
