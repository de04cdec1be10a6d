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


# ----------------------------------------------------------------------------- particles
def rcb_boxes(x: np.ndarray, weights: np.ndarray, nparts: int, lo, hi) -> np.ndarray:
    """Recursive coordinate bisection of the box [lo, hi) into ``nparts`` boxes (nparts, 2,
    dim) holding equal shares of ``weights`` of the points x (N, dim): a box of k parts is
    cut across its longest side, at the midpoint between the two points where the weight
    to the left reaches k_left / k of the box's (k_left = k // 2). Deterministic: every
    rank computes the same boxes from the same points."""
    dim = x.shape[1]
    boxes = np.empty((nparts, 2, dim))

    def split(rows, blo, bhi, first, k):
        if k == 1:
            boxes[first, 0], boxes[first, 1] = blo, bhi
            return
        axis = int(np.argmax(bhi - blo))
        order = rows[np.argsort(x[rows, axis], kind="stable")]
        c = np.cumsum(weights[order])
        kl = k // 2
        m = int(np.searchsorted(c, c[-1] * kl / k)) if c.size else 0
        m = min(max(m, 1), max(order.size - 1, 1))
        if order.size >= 2:
            cut = 0.5 * (x[order[m - 1], axis] + x[order[m], axis])
        else:
            cut = 0.5 * (blo[axis] + bhi[axis])
        left_hi, right_lo = bhi.copy(), blo.copy()
        left_hi[axis] = right_lo[axis] = cut
        left = x[order, axis] < cut
        split(order[left], blo, left_hi, first, kl)
        split(order[~left], right_lo, bhi, first + kl, k - kl)

    split(np.arange(x.shape[0]), np.asarray(lo, dtype=float), np.asarray(hi, dtype=float), 0,
          nparts)
    return boxes


def box_owner(x: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """The box holding each point (lo <= x < hi on every axis; points wrapped into the
    domain first). Points on no box (outside the domain) go to the nearest box."""
    inside = np.all((x[:, None, :] >= boxes[None, :, 0]) & (x[:, None, :] < boxes[None, :, 1]),
                    axis=2)
    owner = np.argmax(inside, axis=1)
    lost = ~inside.any(axis=1)
    if lost.any():
        d = box_distance(x[lost], boxes, np.zeros(x.shape[1]))
        owner[lost] = np.argmin(d, axis=1)
    return owner.astype(np.int64)


def box_distance(x: np.ndarray, boxes: np.ndarray, period: np.ndarray) -> np.ndarray:
    """(N, nboxes) distance of every point to every box (minimum image on the axes where
    ``period`` > 0)."""
    lo, hi = boxes[None, :, 0], boxes[None, :, 1]
    p = x[:, None, :]
    d = np.maximum(np.maximum(lo - p, p - hi), 0.0)
    per = period > 0
    if per.any():
        L = period[None, None, :]
        # the distance to the box from the nearest periodic image of the point
        alt = np.minimum(np.maximum(np.maximum(lo - (p + L), (p + L) - hi), 0.0),
                         np.maximum(np.maximum(lo - (p - L), (p - L) - hi), 0.0))
        d = np.where(per[None, None, :], np.minimum(d, alt), d)
    return np.sqrt((d * d).sum(axis=2))
