"""The mesh of one rank: its owned cells first, then its halo cells, with the faces among
them in the global order and, where a halo cell's face leads off the rank, a transmissive
boundary face in its place (so that every local cell is closed and has a least-squares
stencil; those cells' gradients are never read by an owned cell's flux).

Keeping the faces in the global order (and their sides) keeps every owned cell's faces and
stencil in the serial order: its gradients, limiters and flux sums are those of the serial
run bit for bit.
"""
from __future__ import annotations

import numpy as np

from hybrid.mesh.topology import FVMesh
from hybrid.pairs import PairSet

#: the boundary tag of the faces that lead off the rank (in no ``tag_names``: transmissive)
HALO_TAG = -1


def submesh(mesh: FVMesh, cells: np.ndarray) -> tuple[FVMesh, np.ndarray]:
    """The FVMesh of the global cells ``cells`` (local order), and the indices of its
    boundary faces that are global boundary faces (the others lead off the rank)."""
    n = mesh.n_cells
    local = np.full(n, -1, dtype=np.int64)
    local[cells] = np.arange(cells.shape[0])
    f = mesh.faces
    li, lj = local[f.i], local[f.j]
    inner = (li >= 0) & (lj >= 0)
    cut_i = (li >= 0) & (lj < 0)  # the face leads off the rank from its i side
    cut_j = (li < 0) & (lj >= 0)
    real = local[mesh.bcell] >= 0
    cut = np.flatnonzero(cut_i | cut_j)
    from_i = cut_i[cut]
    bcell = np.concatenate([local[mesh.bcell[real]], np.where(from_i, li[cut], lj[cut])])
    sign = np.where(from_i, 1.0, -1.0)[:, None]
    bA = np.concatenate([mesh.bA[real], sign * f.A[cut]])
    bx = np.concatenate([mesh.bx[real], f.x[cut] - np.where(from_i[:, None], 0.0,
                                                               mesh.faces_shift[cut])])
    btag = np.concatenate([mesh.btag[real], np.full(cut.shape[0], HALO_TAG, dtype=np.int64)])
    nodes = mesh.cell_nodes[cells]
    used, conn = np.unique(nodes, return_inverse=True)
    c = np.ascontiguousarray
    sub = FVMesh(
        dim=mesh.dim, centroids=c(mesh.centroids[cells]), volumes=c(mesh.volumes[cells]),
        faces=PairSet(i=c(li[inner]), j=c(lj[inner]), A=c(f.A[inner]), x=c(f.x[inner])),
        faces_shift=c(mesh.faces_shift[inner]), bcell=c(bcell), bA=c(bA), bx=c(bx),
        btag=c(btag), tag_names=dict(mesh.tag_names), points=c(mesh.points[used]),
        cells=[(mesh.cell_type, c(conn.reshape(nodes.shape).astype(np.int64)))],
        cell_type=mesh.cell_type, global_ids=c(mesh.global_ids[cells]),
        periodic=dict(mesh.periodic),
        source_cells=None if mesh.source_cells is None else c(mesh.source_cells[cells]))
    return sub, np.arange(int(real.sum()), dtype=np.int64)
