"""Domain decomposition of the cells: a graph partition of the face graph (METIS through
pymetis), every cell weighted by its number of faces (the faces carry the cost).

    owner = cell_owners(mesh, K)        (n_cells,) rank of every cell, the same on all ranks
    halo  = halo_layers(mesh, owned, 2) the cells within two faces of the owned ones

Two layers of halo cells give a rank everything its owned cells' fluxes read: a face
between an owned cell i and a halo cell j extrapolates from the limited gradient of j,
which reads the neighbours of j (the second layer).
"""
from __future__ import annotations

import numpy as np

from hybrid.errors import CaseError


def face_graph(mesh) -> tuple[np.ndarray, np.ndarray]:
    """CSR (xadj, adjncy) of the cells' face adjacency (periodic faces included)."""
    i, j = mesh.faces.i, mesh.faces.j
    a = np.concatenate([i, j])
    b = np.concatenate([j, i])
    order = np.lexsort((b, a))
    a, b = a[order], b[order]
    xadj = np.concatenate([[0], np.cumsum(np.bincount(a, minlength=mesh.n_cells))])
    return xadj.astype(np.int64), b.astype(np.int64)


def cell_owners(mesh, nparts: int, comm=None) -> np.ndarray:
    """The rank owning each cell: METIS's k-way partition of the face graph on rank 0,
    broadcast (so that every rank holds the same one)."""
    if nparts == 1:
        return np.zeros(mesh.n_cells, dtype=np.int64)
    if mesh.n_cells < nparts:
        raise CaseError(f"mesh: {mesh.n_cells} cells cannot be shared among {nparts} MPI ranks")
    owner = None
    if comm is None or comm.root:
        try:
            import pymetis
        except ImportError:
            raise CaseError("MPI runs partition the mesh with pymetis, which is not installed: "
                            "pip install \"hybrid[mpi]\"") from None
        xadj, adjncy = face_graph(mesh)
        weights = np.diff(xadj) + np.bincount(mesh.bcell, minlength=mesh.n_cells)
        opts = pymetis.Options(seed=1)
        _, parts = pymetis.part_graph(nparts, xadj=xadj, adjncy=adjncy,
                                      vweights=np.maximum(weights, 1), options=opts)
        owner = np.asarray(parts, dtype=np.int64)
        if np.bincount(owner, minlength=nparts).min() == 0:  # METIS left a part empty
            owner = np.minimum(np.arange(mesh.n_cells) * nparts // mesh.n_cells, nparts - 1)
    return comm.bcast(owner) if comm is not None else owner


def halo_layers(mesh, owned: np.ndarray, layers: int = 2) -> list[np.ndarray]:
    """The cells at face distance 1, 2, ... ``layers`` from the ``owned`` mask, each layer
    sorted by cell index."""
    xadj, adjncy = face_graph(mesh)
    seen = owned.copy()
    front = np.flatnonzero(owned)
    out = []
    for _ in range(layers):
        counts = xadj[front + 1] - xadj[front]
        idx = np.repeat(xadj[front], counts) + (np.arange(counts.sum())
                                               - np.repeat(np.cumsum(counts) - counts, counts))
        nb = np.unique(adjncy[idx])
        nb = nb[~seen[nb]]
        seen[nb] = True
        out.append(nb)
        front = nb
    return out
