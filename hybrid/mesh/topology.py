"""Cell-centred finite-volume topology: cells, interior face pairs, tagged boundary faces.

An ``FVMesh`` is the finite-volume family of weighted points (docs/method.md, docs/schemes.md): cell i has
centroid x_i and weight w_i (its volume); every interior face is a pair (i, j) of a
``PairSet`` with area vector A_ij = |face| n_ij (n_ij the unit normal from i to j) and
interface point = face centroid. Boundary faces are flat arrays with the outward area
vector. Closed cells satisfy sum_faces A_out = 0 (checked by ``closure_defect``).

Builders live in ``hybrid.mesh.builders`` (scikit-fem, meshio/gmsh, uniform line) and
periodic pairing in ``hybrid.mesh.periodic``; all of them go through ``assemble``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hybrid.errors import CaseError
from hybrid.mesh.geometry import cell_geometry, face_geometry
from hybrid.mesh.ordering import morton_order
from hybrid.pairs import PairSet

#: topological dimension of each supported meshio cell type
CELL_DIM = {"line": 1, "triangle": 2, "quad": 2, "tetra": 3, "hexahedron": 3}

#: local faces of each meshio (= VTK = gmsh) cell type, vertices in cyclic order
LOCAL_FACES = {
    "line": np.array([[0], [1]]),
    "triangle": np.array([[0, 1], [1, 2], [2, 0]]),
    "quad": np.array([[0, 1], [1, 2], [2, 3], [3, 0]]),
    "tetra": np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]]),
    "hexahedron": np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4],
                            [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]),
}

#: names of the bounding-box planes, in the order of their integer tags 1..2*dim
BOX_PLANES = ("xmin", "xmax", "ymin", "ymax", "zmin", "zmax")

UNTAGGED = "untagged"


@dataclass
class FVMesh:
    """Finite-volume mesh as flat arrays (coordinates (N, dim), C-contiguous float64).

    centroids   (n_cells, dim)   cell centroids x_i
    volumes     (n_cells,)       cell volumes w_i (lengths in 1D, areas in 2D)
    faces       PairSet          interior faces: i, j (n_faces,), A (n_faces, dim) area
                                 vector from i to j, x (n_faces, dim) face centroid
                                 (seen from i for periodic faces)
    faces_shift (n_faces, dim)   periodic offset: cell j seen from i is at centroids[j] +
                                 faces_shift; zero for ordinary faces
    bcell       (n_bfaces,)      owner cell of each boundary face
    bA          (n_bfaces, dim)  outward area vector
    bx          (n_bfaces, dim)  face centroid
    btag        (n_bfaces,)      integer tag; names in ``tag_names`` (name -> tag)
    points      (n_points, dim)  vertices; ``cells`` = [(cell_type, (n_cells, nv) int64)],
                                 one meshio block in VTK node order, so that
                                 meshio.Mesh(points, cells) writes the mesh; the array
                                 alone is ``cell_nodes``
    global_ids  (n_cells,)       int64 global cell ids (arange for a single domain)
    source_cells (n_cells,)      index of each cell in the connectivity the mesh was built
                                 from (the cells are renumbered along the Morton curve)
    periodic    {axis: period}   axes made periodic by ``make_periodic``
    """

    dim: int
    centroids: np.ndarray
    volumes: np.ndarray
    faces: PairSet
    faces_shift: np.ndarray
    bcell: np.ndarray
    bA: np.ndarray
    bx: np.ndarray
    btag: np.ndarray
    tag_names: dict[str, int]
    points: np.ndarray
    cells: list
    cell_type: str
    global_ids: np.ndarray
    periodic: dict[int, float] = field(default_factory=dict)
    source_cells: np.ndarray | None = None

    @property
    def n_cells(self) -> int:
        return int(self.volumes.shape[0])

    @property
    def n_faces(self) -> int:
        return len(self.faces)

    @property
    def n_bfaces(self) -> int:
        return int(self.bcell.shape[0])

    @property
    def cell_nodes(self) -> np.ndarray:
        """(n_cells, nv) vertex indices of each cell (VTK order of ``cell_type``)."""
        return self.cells[0][1]

    @property
    def cell_sizes(self) -> np.ndarray:
        """h_i = w_i^(1/dim), a length scale per cell."""
        return self.volumes ** (1.0 / self.dim)

    def boundary_faces(self, name: str) -> np.ndarray:
        """Indices (into the boundary arrays) of the faces tagged ``name``."""
        if name not in self.tag_names:
            choices = ", ".join(sorted(self.tag_names)) or "(none)"
            raise CaseError(f"boundary '{name}' is not in the mesh; its boundaries are: {choices}")
        return np.flatnonzero(self.btag == self.tag_names[name])

    def edges_1d(self) -> np.ndarray:
        """(n_cells + 1,) increasing cell edges of a 1D mesh numbered left to right."""
        if self.dim != 1:
            raise CaseError(f"edges_1d: the mesh is {self.dim}D")
        x = self.points[self.cell_nodes, 0]
        lo, hi = x.min(axis=1), x.max(axis=1)
        if not (np.all(np.diff(lo) > 0) and np.allclose(lo[1:], hi[:-1], rtol=0, atol=0)):
            raise CaseError("edges_1d: cells are not contiguous and numbered left to right")
        return np.concatenate([lo[:1], hi])

    def closure_defect(self) -> np.ndarray:
        """(n_cells, dim) sum over each cell's faces of the outward area vector (0 for
        closed cells)."""
        s = np.zeros((self.n_cells, self.dim))
        np.add.at(s, self.faces.i, self.faces.A)
        np.add.at(s, self.faces.j, -self.faces.A)
        np.add.at(s, self.bcell, self.bA)
        return s

    def summary(self) -> str:
        tags = ", ".join(f"{k}:{np.count_nonzero(self.btag == v)}" for k, v in self.tag_names.items())
        per = "".join(f" periodic[{'xyz'[a]}]={L:g}" for a, L in self.periodic.items())
        return (f"FVMesh {self.dim}D {self.cell_type}: {self.n_cells} cells, {self.n_faces} "
                f"interior faces, {self.n_bfaces} boundary faces ({tags}){per}")


def faces_from_cells(cells: np.ndarray, cell_type: str):
    """Unique faces of a conforming mesh: (fnodes (nf, nfv), t2f (nc, nfpc), f2t (nf, 2)).

    f2t[f] = (owner, neighbour), neighbour = -1 on the boundary; a face shared by more
    than two cells raises CaseError.
    """
    loc = LOCAL_FACES[cell_type]
    nc = cells.shape[0]
    nfpc, nfv = loc.shape
    allf = cells[:, loc].reshape(nc * nfpc, nfv)
    keys = np.sort(allf, axis=1)
    _, first, inv = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    inv = inv.reshape(-1)
    nf = first.shape[0]
    fnodes = np.ascontiguousarray(allf[first])
    t2f = inv.reshape(nc, nfpc)
    count = np.bincount(inv, minlength=nf)
    if count.max() > 2:
        raise CaseError(f"mesh is not conforming: {int(np.sum(count > 2))} faces belong to more than two cells")
    order = np.argsort(inv, kind="stable")
    owner_cell = order // nfpc
    start = np.concatenate(([0], np.cumsum(count)[:-1]))
    f2t = np.full((nf, 2), -1, dtype=np.int64)
    f2t[:, 0] = owner_cell[start]
    two = count == 2
    f2t[two, 1] = owner_cell[start[two] + 1]
    return fnodes, t2f, f2t


def assemble(points, cells, cell_type, fnodes, t2f, f2t, geom_cells=None):
    """Build an untagged FVMesh from vertices and connectivity.

    points (npoints, dim); cells (nc, nv) in meshio order (output); fnodes (nf, nfv) face
    vertices in cyclic order; t2f (nc, nfpc); f2t (nf, 2) owner/neighbour (-1: boundary);
    geom_cells (nc, nv') vertices of each cell for the vertex mean (default ``cells``).
    In 2D and 3D the cells are renumbered along the Morton curve and the interior faces
    sorted by their cells (``hybrid.mesh.ordering``), for memory locality.
    Returns (mesh, bface) with bface (n_bfaces,) the face index of each boundary face.
    """
    dim = CELL_DIM[cell_type]
    points = np.ascontiguousarray(np.asarray(points, dtype=np.float64)[:, :dim])
    cells = np.ascontiguousarray(cells, dtype=np.int64)
    fnodes = np.ascontiguousarray(fnodes, dtype=np.int64)
    t2f = np.ascontiguousarray(t2f, dtype=np.int64)
    f2t = np.asarray(f2t, dtype=np.int64)
    gc = cells if geom_cells is None else np.ascontiguousarray(geom_cells, dtype=np.int64)
    perm = np.arange(cells.shape[0], dtype=np.int64)
    if dim >= 2:
        perm = morton_order(points[gc].mean(axis=1))
        new = np.empty_like(perm)
        new[perm] = np.arange(perm.shape[0])
        cells, gc, t2f = cells[perm], gc[perm], t2f[perm]
        f2t = np.where(f2t >= 0, new[np.maximum(f2t, 0)], -1)
    if cell_type in ("triangle", "tetra"):  # positive orientation for output (VTK convention)
        P = points[cells]
        flip = np.linalg.det(P[:, 1:, :] - P[:, :1, :]) < 0.0
        if np.any(flip):
            cells = cells.copy()
            cells[flip, 1], cells[flip, 2] = cells[flip, 2], cells[flip, 1].copy()
    A, X = face_geometry(points, fnodes)
    vol, cen = cell_geometry(points, gc, t2f, fnodes, X)
    if not np.all(vol > 0.0):
        raise CaseError(f"mesh has {int(np.sum(~(vol > 0)))} cells of zero volume")
    owner = f2t[:, 0]
    sgn = np.sign(np.einsum("fd,fd->f", A, X - cen[owner]))
    if np.any(sgn == 0.0):
        raise CaseError("mesh has degenerate faces (face centroid in the plane of its owner centroid)")
    A *= sgn[:, None]
    bface = np.flatnonzero(f2t[:, 1] < 0)
    inner = np.flatnonzero(f2t[:, 1] >= 0)
    if dim >= 2:  # interior faces by (lower cell, higher cell): the face loops walk the cells in order
        lo, hi = np.minimum(f2t[inner, 0], f2t[inner, 1]), np.maximum(f2t[inner, 0], f2t[inner, 1])
        inner = inner[np.lexsort((hi, lo))]
    nfi = int(inner.shape[0])
    faces = PairSet(i=np.ascontiguousarray(owner[inner]), j=np.ascontiguousarray(f2t[inner, 1]),
                    A=np.ascontiguousarray(A[inner]), x=np.ascontiguousarray(X[inner]))
    mesh = FVMesh(
        dim=dim, centroids=cen, volumes=vol, faces=faces,
        faces_shift=np.zeros((nfi, dim)),
        bcell=np.ascontiguousarray(owner[bface]), bA=np.ascontiguousarray(A[bface]),
        bx=np.ascontiguousarray(X[bface]), btag=np.zeros(bface.shape[0], dtype=np.int64),
        tag_names={}, points=points, cells=[(cell_type, cells)], cell_type=cell_type,
        global_ids=np.arange(cen.shape[0], dtype=np.int64), source_cells=perm,
    )
    return mesh, bface


def set_tags(mesh: FVMesh, btag: np.ndarray, tag_names: dict[str, int]) -> FVMesh:
    """Attach boundary tags (faces with tag 0 are named 'untagged'); returns ``mesh``."""
    btag = np.asarray(btag, dtype=np.int64)
    names = dict(tag_names)
    if np.any(btag == 0) and UNTAGGED not in names:
        names[UNTAGGED] = 0
    mesh.btag = btag
    mesh.tag_names = names
    return mesh


def tags_from_functions(bx: np.ndarray, functions: dict) -> tuple[np.ndarray, dict[str, int]]:
    """Tag faces by name -> f(x) -> bool mask, x the face centroids (n_bfaces, dim);
    the first matching name wins, tags 1, 2, ... in dict order."""
    btag = np.zeros(bx.shape[0], dtype=np.int64)
    names = {}
    for k, (name, fun) in enumerate(functions.items(), start=1):
        mask = np.asarray(fun(bx), dtype=bool).reshape(-1)
        if mask.shape[0] != bx.shape[0]:
            raise CaseError(f"boundary function '{name}' must return one bool per face centroid")
        btag[(btag == 0) & mask] = k
        names[name] = k
    return btag, names


def tags_box_planes(mesh: FVMesh, rtol: float = 1e-6) -> tuple[np.ndarray, dict[str, int]]:
    """Tag faces on the bounding-box planes xmin=1, xmax=2, ymin=3, ... (centroid within
    rtol * smallest cell size of the plane and normal along the axis)."""
    lo = mesh.points.min(axis=0)
    hi = mesh.points.max(axis=0)
    tol = rtol * float(mesh.cell_sizes.min())
    btag = np.zeros(mesh.n_bfaces, dtype=np.int64)
    names = {}
    area = np.linalg.norm(mesh.bA, axis=1)
    for ax in range(mesh.dim):
        nrm = mesh.bA[:, ax] / area
        for side, plane in ((0, lo[ax]), (1, hi[ax])):
            tag = 2 * ax + side + 1
            names[BOX_PLANES[tag - 1]] = tag
            on = (np.abs(mesh.bx[:, ax] - plane) <= tol) & (np.abs(nrm) > 1.0 - 1e-9)
            btag[(btag == 0) & on] = tag
    return btag, names
