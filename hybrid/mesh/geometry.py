"""Exact cell and face geometry of straight-sided meshes (numba kernels).

Faces are given by their vertex lists in cyclic order (a point in 1D, a segment in 2D,
a polygon in 3D); cells by their vertex lists and their faces (``t2f``).

Face (polygon with vertices a_0..a_{m-1}, vertex mean c):
    A = 1/2 sum_k (a_k - c) x (a_{k+1} - c)        (vector area, exact for any polygon)
    x = sum_k |A_k| (c + a_k + a_{k+1})/3 / sum_k |A_k|
A segment (a, b) in 2D has A = R(b - a) (rotation by -90 degrees), x = (a + b)/2; a point in
1D has A = 1, x = a. The raw A is oriented afterwards, from the owner cell outwards.

Cell: split into simplices from the cell's vertex mean r to each face (to the segment
(a, b) in 2D; to each fan triangle (c, a_k, a_{k+1}) of a 3D face), then
    w = sum |S|,   x_c = sum |S| centroid(S) / w.
This is exact for intervals, triangles, tetrahedra and for every cell that is star-shaped
with respect to r with planar faces (convex quads and hexes); for non-planar hex faces the
sub-simplices of neighbouring cells share the same face triangles, so the cells still tile
the domain exactly.

Both kernels are serial: they run once per mesh (55 ms for 160 000 quads), and their
parallel versions cost 4 s more CPU time to compile, on every first run.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from hybrid.specialize import specialized


def _face_geometry(points, fnodes):
    """Raw (unoriented) area vectors A (nf, dim) and centroids x (nf, dim) of faces
    given by vertex lists fnodes (nf, nfv) into points (npoints, dim); dim = DIM, a
    compile-time constant (``face_geometry``)."""
    nf, nfv = fnodes.shape
    dim = DIM  # noqa: F821 (a global of each compiled copy)
    A = np.zeros((nf, dim))
    X = np.zeros((nf, dim))
    for f in range(nf):
        if dim == 1:
            A[f, 0] = 1.0
            X[f, 0] = points[fnodes[f, 0], 0]
        elif dim == 2:
            a = fnodes[f, 0]
            b = fnodes[f, 1]
            A[f, 0] = points[b, 1] - points[a, 1]
            A[f, 1] = -(points[b, 0] - points[a, 0])
            X[f, 0] = 0.5 * (points[a, 0] + points[b, 0])
            X[f, 1] = 0.5 * (points[a, 1] + points[b, 1])
        elif nfv == 3:
            a = fnodes[f, 0]
            b = fnodes[f, 1]
            e = fnodes[f, 2]
            u0, u1, u2 = _difference(points, b, a)
            v0, v1, v2 = _difference(points, e, a)
            A[f, 0] = 0.5 * (u1 * v2 - u2 * v1)
            A[f, 1] = 0.5 * (u2 * v0 - u0 * v2)
            A[f, 2] = 0.5 * (u0 * v1 - u1 * v0)
            for d in range(3):
                X[f, d] = (points[a, d] + points[b, d] + points[e, d]) / 3.0
        else:
            c = np.zeros(3)
            for k in range(nfv):
                for d in range(3):
                    c[d] += points[fnodes[f, k], d]
            for d in range(3):
                c[d] /= nfv
            wsum = 0.0
            for k in range(nfv):
                a = fnodes[f, k]
                b = fnodes[f, (k + 1) % nfv]
                u0 = points[a, 0] - c[0]
                u1 = points[a, 1] - c[1]
                u2 = points[a, 2] - c[2]
                v0 = points[b, 0] - c[0]
                v1 = points[b, 1] - c[1]
                v2 = points[b, 2] - c[2]
                a0 = 0.5 * (u1 * v2 - u2 * v1)
                a1 = 0.5 * (u2 * v0 - u0 * v2)
                a2 = 0.5 * (u0 * v1 - u1 * v0)
                A[f, 0] += a0
                A[f, 1] += a1
                A[f, 2] += a2
                wk = np.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
                wsum += wk
                for d in range(3):
                    X[f, d] += wk * (c[d] + points[a, d] + points[b, d]) / 3.0
            for d in range(3):
                X[f, d] /= wsum
    return A, X


@njit(cache=True, inline="always")
def _difference(points, b, a):
    """points[b] - points[a] of 3D points, as three scalars (array arithmetic in the
    geometry kernels cost seconds of their first compile; the same numbers)."""
    return (points[b, 0] - points[a, 0], points[b, 1] - points[a, 1],
            points[b, 2] - points[a, 2])


def _cell_geometry(points, cnodes, t2f, fnodes, fx):
    """Volumes w (nc,) and centroids x (nc, dim) of cells with vertices cnodes (nc, nv),
    faces t2f (nc, nfpc) (face vertices fnodes, face centroids fx), by the simplex
    split described in the module docstring; dim = DIM, a compile-time constant."""
    nc, nv = cnodes.shape
    nfpc = t2f.shape[1]
    nfv = fnodes.shape[1]
    dim = DIM  # noqa: F821 (a global of each compiled copy)
    vol = np.zeros(nc)
    cen = np.zeros((nc, dim))
    r = np.zeros(dim)
    xc = np.zeros(dim)
    fc = np.zeros(3)
    for c in range(nc):
        for d in range(dim):
            r[d] = 0.0
            xc[d] = 0.0
        for k in range(nv):
            for d in range(dim):
                r[d] += points[cnodes[c, k], d]
        for d in range(dim):
            r[d] /= nv
        w = 0.0
        for lf in range(nfpc):
            f = t2f[c, lf]
            if dim == 1:
                s = abs(fx[f, 0] - r[0])
                w += s
                xc[0] += s * 0.5 * (r[0] + fx[f, 0])
            elif dim == 2:
                a = fnodes[f, 0]
                b = fnodes[f, 1]
                s = 0.5 * abs((points[a, 0] - r[0]) * (points[b, 1] - r[1])
                              - (points[a, 1] - r[1]) * (points[b, 0] - r[0]))
                w += s
                for d in range(2):
                    xc[d] += s * (r[d] + points[a, d] + points[b, d]) / 3.0
            else:
                ntri = 1 if nfv == 3 else nfv
                for d in range(3):
                    fc[d] = 0.0
                for k in range(nfv):
                    for d in range(3):
                        fc[d] += points[fnodes[f, k], d]
                for d in range(3):
                    fc[d] /= nfv
                for k in range(ntri):
                    # the tetrahedron (r, p0, p1, p2): the triangular face itself, or the
                    # face centroid fc and one edge (k, k + 1) of a polygonal face
                    b = fnodes[f, 1] if nfv == 3 else fnodes[f, k]
                    e = fnodes[f, 2] if nfv == 3 else fnodes[f, (k + 1) % nfv]
                    a = fnodes[f, 0]
                    if nfv == 3:
                        p00, p01, p02 = points[a, 0], points[a, 1], points[a, 2]
                    else:
                        p00, p01, p02 = fc[0], fc[1], fc[2]
                    u0, u1, u2 = p00 - r[0], p01 - r[1], p02 - r[2]
                    v0, v1, v2 = points[b, 0] - r[0], points[b, 1] - r[1], points[b, 2] - r[2]
                    z0, z1, z2 = points[e, 0] - r[0], points[e, 1] - r[1], points[e, 2] - r[2]
                    det = (u0 * (v1 * z2 - v2 * z1)
                           - u1 * (v0 * z2 - v2 * z0)
                           + u2 * (v0 * z1 - v1 * z0))
                    s = abs(det) / 6.0
                    w += s
                    xc[0] += s * (r[0] + p00 + points[b, 0] + points[e, 0]) / 4.0
                    xc[1] += s * (r[1] + p01 + points[b, 1] + points[e, 1]) / 4.0
                    xc[2] += s * (r[2] + p02 + points[b, 2] + points[e, 2]) / 4.0
        vol[c] = w
        for d in range(dim):
            cen[c, d] = xc[d] / w
    return vol, cen


#: the kernels of 1D, 2D and 3D meshes: a run compiles only its own dimension's branches
#: (the three in one kernel cost 1.5 s of every first run)
_FACE_GEOMETRY = {d: specialized(_face_geometry, f"{d}d", {"DIM": d}) for d in (1, 2, 3)}
_CELL_GEOMETRY = {d: specialized(_cell_geometry, f"{d}d", {"DIM": d}) for d in (1, 2, 3)}


def face_geometry(points, fnodes):
    """Raw area vectors and centroids of the faces (``_face_geometry``)."""
    return _FACE_GEOMETRY[points.shape[1]](points, fnodes)


def cell_geometry(points, cnodes, t2f, fnodes, fx):
    """Volumes and centroids of the cells (``_cell_geometry``)."""
    return _CELL_GEOMETRY[points.shape[1]](points, cnodes, t2f, fnodes, fx)
