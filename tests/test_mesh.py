"""FVMesh topology and geometry against exact references (closed cells, exact volumes and
centroids, box tags, periodic pairing, the shipped gmsh meshes)."""
import os

import numpy as np
import pytest
import skfem
from scipy.spatial import Delaunay

from hybrid.errors import CaseError
from hybrid.mesh import from_cells, from_meshio, from_skfem, line, make_periodic, structured

MESHES = os.path.join(os.path.dirname(__file__), os.pardir, "meshes")


def random_tri(seed=0, n=150):
    """Delaunay triangulation of the unit square with random boundary and interior points."""
    rng = np.random.default_rng(seed)
    s = rng.random((4, 10))
    pts = np.concatenate([
        [[0, 0], [1, 0], [1, 1], [0, 1]],
        np.c_[s[0], 0 * s[0]], np.c_[s[1], 1 + 0 * s[1]], np.c_[0 * s[2], s[2]], np.c_[1 + 0 * s[3], s[3]],
        0.02 + 0.96 * rng.random((n, 2))])
    return from_cells(pts, Delaunay(pts).simplices, "triangle")


def gmsh_cube_tets(h=0.3):
    """Unstructured gmsh tetrahedra of the unit cube."""
    import gmsh

    gmsh.initialize(interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.option.setNumber("General.NumThreads", 1)
        gmsh.model.occ.addBox(0, 0, 0, 1, 1, 1)
        gmsh.model.occ.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeMax", h)
        gmsh.model.mesh.generate(3)
        tags, xyz, _ = gmsh.model.mesh.getNodes()
        _, enodes = gmsh.model.mesh.getElementsByType(4)
    finally:
        gmsh.finalize()
    lut = np.zeros(int(tags.max()) + 1, dtype=np.int64)
    lut[tags.astype(np.int64)] = np.arange(tags.size)
    return from_cells(xyz.reshape(-1, 3), lut[enodes.astype(np.int64)].reshape(-1, 4), "tetra")


def jittered(m, amp, seed=1):
    """Move the interior nodes of a scikit-fem mesh by up to amp (boundary nodes fixed)."""
    rng = np.random.default_rng(seed)
    p = m.p.copy()
    inner = np.setdiff1d(np.arange(p.shape[1]), m.boundary_nodes())
    p[:, inner] += amp * (2 * rng.random((p.shape[0], inner.size)) - 1)
    return type(m)(p, m.t)


def affine(m, J, b):
    return type(m)(J @ m.p + np.asarray(b)[:, None], m.t)


def all_meshes():
    x = np.linspace(0, 1, 6)
    return {
        "line": line(7, -1.0, 2.0),
        "tri": random_tri(),
        "quad": from_skfem(jittered(skfem.MeshQuad.init_tensor(x, x), 0.05)),
        "tet": gmsh_cube_tets(),
        "hex": from_skfem(jittered(skfem.MeshHex.init_tensor(x, x, x), 0.05)),  # non-planar faces
        "tet_periodic": from_skfem(skfem.MeshTet.init_tensor(x, x, x), periodic=[0, 1, 2]),
        "vortex_0": from_meshio(os.path.join(MESHES, "vortex_periodic_tri_0.msh")),
    }


@pytest.fixture(scope="module")
def meshes():
    return all_meshes()


@pytest.mark.parametrize("kind", ["line", "tri", "quad", "tet", "hex", "tet_periodic", "vortex_0"])
def test_cells_are_closed(meshes, kind):
    """sum over the faces of each cell of the outward area vectors = 0."""
    m = meshes[kind]
    scale = np.abs(m.faces.A).max()
    assert np.abs(m.closure_defect()).max() <= 1e-14 * scale
    assert np.all(m.volumes > 0)
    assert m.global_ids.dtype == np.int64 and np.array_equal(m.global_ids, np.arange(m.n_cells))


@pytest.mark.parametrize("kind,volume", [("line", 3.0), ("tri", 1.0), ("quad", 1.0), ("tet", 1.0),
                                         ("hex", 1.0), ("tet_periodic", 1.0), ("vortex_0", 100.0)])
def test_total_volume(meshes, kind, volume):
    assert meshes[kind].volumes.sum() == pytest.approx(volume, rel=1e-13)


def test_first_moment_is_domain_centroid(meshes):
    """sum w_i x_i = |Omega| x_Omega: the cell centroids are exact (unit cube: (1/2, 1/2, 1/2))."""
    for kind in ("tri", "quad", "tet", "hex"):
        m = meshes[kind]
        assert np.allclose(m.volumes @ m.centroids, 0.5, rtol=0, atol=1e-14), kind


@pytest.mark.parametrize("cls,nsub", [(skfem.MeshTri, 2), (skfem.MeshTet, 6)])
def test_simplex_geometry_exact(cls, nsub):
    """Affine simplices: centroid = vertex mean, volume = |det(J)| / d! of the reference."""
    x = np.linspace(0, 1, 4)
    dim = 2 if cls is skfem.MeshTri else 3
    m = jittered(cls.init_tensor(*[x] * dim), 0.08)
    fm = from_skfem(m)
    P = m.p[:, m.t]                                   # (dim, nv, nc)
    E = P[:, 1:, :] - P[:, :1, :]                      # edge vectors
    vol = np.abs(np.linalg.det(np.moveaxis(E, 2, 0))) / (1 if dim == 1 else 2 if dim == 2 else 6)
    src = fm.source_cells                              # fm's cells in the input's numbering
    assert np.array_equal(np.sort(src), np.arange(m.t.shape[1]))
    assert np.allclose(fm.volumes, vol[src], rtol=1e-13, atol=0)
    assert np.allclose(fm.centroids, P.mean(axis=1).T[src], rtol=0, atol=1e-14)
    Q = fm.points[fm.cell_nodes]                       # output cells positively oriented
    assert np.all(np.linalg.det(Q[:, 1:, :] - Q[:, :1, :]) > 0)


@pytest.mark.parametrize("cls", [skfem.MeshQuad, skfem.MeshHex])
def test_parallelepiped_geometry_exact(cls):
    """Affine image of a tensor mesh: w = |det J| dx^d, centroid = J x_ref + b."""
    dim = 2 if cls is skfem.MeshQuad else 3
    x = np.linspace(0, 1, 5)
    J = np.array([[1.0, 0.3, 0.1], [0.2, 0.8, -0.2], [0.0, 0.1, 1.3]])[:dim, :dim]
    b = np.array([0.5, -1.0, 2.0])[:dim]
    ref = cls.init_tensor(*[x] * dim)
    fm = from_skfem(affine(ref, J, b))
    assert np.allclose(fm.volumes, abs(np.linalg.det(J)) * 0.25 ** dim, rtol=1e-13, atol=0)
    xref = ref.p[:, ref.t].mean(axis=1).T
    assert np.allclose(fm.centroids, (xref @ J.T + b)[fm.source_cells], rtol=0, atol=1e-14)


def test_quad_geometry_against_shoelace():
    """Non-parallelogram convex quad: area and centroid from the polygon (shoelace) formulas."""
    P = np.array([[0.0, 0.0], [2.0, 0.0], [1.5, 1.0], [0.2, 1.4]])
    fm = from_cells(P, [[0, 1, 2, 3]], "quad")
    x, y = P[:, 0], P[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cr = x * yn - xn * y
    area = cr.sum() / 2
    cen = np.array([((x + xn) * cr).sum(), ((y + yn) * cr).sum()]) / (6 * area)
    assert fm.volumes[0] == pytest.approx(area, rel=1e-15)
    assert np.allclose(fm.centroids[0], cen, rtol=0, atol=1e-15)
    # edge 1-2 has outward area vector (y2-y1, -(x2-x1)) for a counter-clockwise polygon
    k = np.flatnonzero(np.isclose(fm.bx[:, 0], 1.75))[0]
    assert np.allclose(fm.bA[k], [1.0, 0.5], rtol=0, atol=1e-15)


def test_hex_ordering_skfem_equals_meshio():
    """from_skfem (skfem hex order, skfem facets) == from_cells on the VTK-ordered cells."""
    x = np.linspace(0, 1, 4)
    m = jittered(skfem.MeshHex.init_tensor(x, x, x), 0.06, seed=3)
    a = from_skfem(m)
    b = from_cells(a.points, a.cell_nodes, "hexahedron")
    assert a.cells[0][0] == "hexahedron" and a.cells[0][1] is a.cell_nodes
    assert np.allclose(a.volumes, b.volumes, rtol=1e-14, atol=0)
    assert np.allclose(a.centroids, b.centroids, rtol=0, atol=1e-15)
    assert (a.n_faces, a.n_bfaces) == (b.n_faces, b.n_bfaces) == (54, 54)


@pytest.mark.parametrize("cls", [skfem.MeshTri, skfem.MeshQuad, skfem.MeshTet, skfem.MeshHex])
def test_box_plane_tags(cls):
    dim = 2 if cls in (skfem.MeshTri, skfem.MeshQuad) else 3
    n = (3, 4, 5)[:dim]
    L = np.array([2.0, 1.0, 0.5])[:dim]
    m = from_skfem(cls.init_tensor(*[np.linspace(0, L[a], n[a] + 1) for a in range(dim)]))
    names = ["xmin", "xmax", "ymin", "ymax", "zmin", "zmax"][:2 * dim]
    assert list(m.tag_names) == names
    per_face = 2 if cls is skfem.MeshTet else 1  # a square side of a hex cell = 2 tet faces
    for a in range(dim):
        side_area = np.prod(np.delete(L, a))
        for s, name in enumerate(names[2 * a:2 * a + 2]):
            k = m.boundary_faces(name)
            assert k.size == per_face * np.prod(np.delete(n, a))
            assert np.allclose(m.bx[k, a], s * L[a], rtol=0, atol=1e-15)
            assert np.allclose(m.bA[k].sum(axis=0), (2 * s - 1) * side_area * np.eye(dim)[a])
    assert np.sum([m.boundary_faces(nm).size for nm in names]) == m.n_bfaces


def test_skfem_boundaries_and_user_functions():
    m = skfem.MeshTri.init_tensor(np.linspace(0, 1, 5), np.linspace(0, 1, 3))
    fm = from_skfem(m.with_boundaries({"left": lambda x: x[0] == 0.0}))
    assert fm.tag_names == {"left": 1, "untagged": 0}
    assert fm.boundary_faces("left").size == 2
    assert fm.boundary_faces("untagged").size == fm.n_bfaces - 2
    fu = from_skfem(m, boundaries={"bottom": lambda x: x[:, 1] < 1e-12, "rest": lambda x: x[:, 1] > -1})
    assert fu.boundary_faces("bottom").size == 4 and fu.boundary_faces("rest").size == fu.n_bfaces - 4
    with pytest.raises(CaseError, match="boundary 'top' is not in the mesh; its boundaries are: bottom, rest"):
        fu.boundary_faces("top")


def test_line():
    m = line(4, 1.0, 3.0)
    assert np.allclose(m.volumes, 0.5) and np.allclose(m.centroids[:, 0], [1.25, 1.75, 2.25, 2.75])
    assert np.allclose(m.faces.A, 1.0) and np.allclose(m.faces.x[:, 0], [1.5, 2.0, 2.5])
    assert np.array_equal(m.centroids[m.faces.j, 0] > m.centroids[m.faces.i, 0], [True] * 3)
    assert np.allclose(m.bA[m.boundary_faces("xmin")], -1.0) and np.allclose(m.bA[m.boundary_faces("xmax")], 1.0)
    p = line(4, 1.0, 3.0, periodic=True)
    assert p.n_faces == 4 and p.n_bfaces == 0 and p.periodic == {0: 2.0}
    k = 3  # the new face: from the first cell (face at x = 1) to the last
    assert (p.faces.i[k], p.faces.j[k]) == (0, 3)
    assert np.allclose(p.faces.A[k], -1.0) and np.allclose(p.faces_shift[k], -2.0)
    assert np.allclose(p.faces_shift[:3], 0.0)


def test_periodic_pairing_2d():
    nx, ny, Lx = 6, 4, 3.0
    m = from_skfem(skfem.MeshTri.init_tensor(np.linspace(0, Lx, nx + 1), np.linspace(0, 1, ny + 1)))
    p = make_periodic(m, 0)
    assert p.n_faces == m.n_faces + ny
    assert p.n_bfaces == 2 * nx and set(p.tag_names) == {"ymin", "ymax"}
    new = slice(m.n_faces, None)
    assert np.allclose(p.faces_shift[new], [-Lx, 0.0]) and np.allclose(p.faces_shift[:m.n_faces], 0.0)
    assert np.allclose(p.faces.x[new, 0], 0.0) and np.allclose(p.faces.A[new], [-1.0 / ny, 0.0])
    # cell j seen from i is across the face, on the side A points to, one cell width away
    d = p.centroids[p.faces.j] + p.faces_shift - p.centroids[p.faces.i]
    assert np.all(np.einsum("fd,fd->f", d, p.faces.A) > 0)
    assert np.abs(d).max() < 2.0 / nx * Lx
    assert np.abs(p.closure_defect()).max() < 1e-15
    pp = make_periodic(p, 1)
    assert pp.n_bfaces == 0 and pp.periodic == {0: Lx, 1: 1.0} and pp.tag_names == {}


def test_periodic_rejects_non_matching_faces():
    rng = np.random.default_rng(2)
    p = np.c_[np.r_[0.0, 1, 1, 0, 0.5, 0.3, 0.7], np.r_[0.0, 0, 1, 1, 0.5, 0.7, 0.2]]
    p = np.r_[p, [[0.0, 0.37], [1.0, 0.61]], 0.1 + 0.8 * rng.random((5, 2))]
    m = from_cells(p, Delaunay(p).simplices, "triangle")
    with pytest.raises(CaseError, match="have no image"):
        make_periodic(m, 0)


def test_sod_tube_tri_mesh():
    m = from_meshio(os.path.join(MESHES, "sod_tube_tri.msh"))
    assert m.dim == 2 and m.cell_type == "triangle" and 8000 < m.n_cells < 12000
    assert m.volumes.sum() == pytest.approx(0.1, rel=1e-13)
    assert set(m.tag_names) == {"xmin", "xmax", "ymin", "ymax"}
    for name, ax, val, length in (("xmin", 0, 0.0, 0.1), ("xmax", 0, 1.0, 0.1),
                                  ("ymin", 1, 0.0, 1.0), ("ymax", 1, 0.1, 1.0)):
        k = m.boundary_faces(name)
        assert np.allclose(m.bx[k, ax], val, rtol=0, atol=1e-12)
        assert np.linalg.norm(m.bA[k], axis=1).sum() == pytest.approx(length, rel=1e-12)
    assert np.abs(m.closure_defect()).max() <= 1e-14 * np.abs(m.faces.A).max()


def test_sod_tube_tet_mesh():
    m = from_meshio(os.path.join(MESHES, "sod_tube_tet.msh"))
    assert m.dim == 3 and m.cell_type == "tetra" and 30000 < m.n_cells < 80000
    assert m.volumes.sum() == pytest.approx(0.01, rel=1e-12)
    area = {"xmin": 0.01, "xmax": 0.01, "ymin": 0.1, "ymax": 0.1, "zmin": 0.1, "zmax": 0.1}
    assert set(m.tag_names) == set(area)
    for name, a in area.items():
        k = m.boundary_faces(name)
        ax = "xyz".index(name[0])
        assert np.allclose(m.bx[k, ax], 0.0 if name.endswith("min") else (1.0, 0.1, 0.1)[ax], atol=1e-12)
        assert np.linalg.norm(m.bA[k], axis=1).sum() == pytest.approx(a, rel=1e-12)


def test_vortex_periodic_meshes_pair_all_boundary_faces():
    cells = []
    for k in range(4):
        m = from_meshio(os.path.join(MESHES, f"vortex_periodic_tri_{k}.msh"))
        assert m.n_bfaces == 0 and m.periodic == {0: 10.0, 1: 10.0}
        assert 2 * m.n_faces == 3 * m.n_cells          # every triangle edge is shared
        assert m.volumes.sum() == pytest.approx(100.0, rel=1e-13)
        shifted = np.any(m.faces_shift != 0, axis=1)
        n_side = 32 * 2 ** k                           # boundary segments per side
        assert np.count_nonzero(shifted) == 2 * n_side
        assert set(np.abs(m.faces_shift[shifted]).sum(axis=1)) == {10.0}
        cells.append(m.n_cells)
    assert 2000 < cells[0] < 3000
    assert np.all(np.diff(np.log2(cells)) > 1.9) and np.all(np.diff(np.log2(cells)) < 2.1)
    # without pairing the file still reads, with its four tagged sides
    m = from_meshio(os.path.join(MESHES, "vortex_periodic_tri_0.msh"), periodic=None)
    assert {n: m.boundary_faces(n).size for n in m.tag_names} == {s: 32 for s in ("xmin", "xmax", "ymin", "ymax")}


def test_from_meshio_physical_groups_in_memory():
    """gmsh-style physical groups (field_data + gmsh:physical) on quads (2D) and vertices (1D)."""
    import meshio

    x = np.linspace(0, 1, 4)
    X, Y = np.meshgrid(x, x, indexing="ij")
    pts = np.c_[X.ravel(), Y.ravel(), 0 * X.ravel()]
    idx = np.arange(16).reshape(4, 4)
    quads = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 4)
    left = np.c_[idx[0, :-1], idx[0, 1:]]
    m = meshio.Mesh(pts, [("line", left), ("quad", quads)],
                    cell_data={"gmsh:physical": [np.full(3, 7), np.full(9, 9)]},
                    field_data={"inlet": np.array([7, 1]), "fluid": np.array([9, 2])})
    fm = from_meshio(m)
    assert fm.cell_type == "quad" and fm.n_cells == 9 and fm.volumes.sum() == pytest.approx(1.0)
    assert fm.tag_names == {"inlet": 7, "untagged": 0}
    k = fm.boundary_faces("inlet")
    assert k.size == 3 and np.allclose(fm.bx[k, 0], 0.0) and np.allclose(fm.bA[k].sum(0), [-1.0, 0.0])
    m1 = meshio.Mesh(np.c_[np.linspace(0, 2, 5)], [("vertex", [[0], [4]]), ("line", np.c_[np.arange(4), np.arange(1, 5)])],
                     cell_data={"gmsh:physical": [np.array([1, 2]), np.full(4, 3)]},
                     field_data={"left": np.array([1, 0]), "right": np.array([2, 0]), "rod": np.array([3, 1])})
    f1 = from_meshio(m1)
    assert f1.tag_names == {"left": 1, "right": 2} and np.allclose(f1.volumes, 0.5)
    assert np.allclose(f1.bA[f1.boundary_faces("right")], 1.0)


@pytest.mark.parametrize("kind,element,n_cells", [("line", "tri", 12), ("rectangle", "tri", 2 * 3 * 2 * 4),
                                                  ("rectangle", "quad", 3 * 2 * 4), ("box", "tet", 2 * 3 * 2 * 6 * 8),
                                                  ("box", "hex", 2 * 3 * 2 * 8)])
def test_structured(kind, element, n_cells):
    """cells per axis x 2^(dim refine): (3, 2, 2) cells refined once."""
    bounds = [[0.0, 3.0], [-1.0, 1.0], [0.0, 0.5]]
    m = structured(kind, [3, 2, 2], bounds, element, refine=1 if kind != "line" else 2)
    dim = m.dim
    assert m.n_cells == n_cells
    assert m.volumes.sum() == pytest.approx(np.prod([b - a for a, b in bounds[:dim]]), rel=1e-13)
    assert set(m.tag_names) == {"xmin", "xmax", "ymin", "ymax", "zmin", "zmax"}.intersection(
        ["xmin", "xmax", "ymin", "ymax", "zmin", "zmax"][:2 * dim])
    with pytest.raises(CaseError, match="is not available"):
        structured("rectangle", [2, 2], bounds, "hex")


def test_edges_1d_and_idempotent_periodic():
    m = line(5, 0.0, 2.0)
    assert np.allclose(m.edges_1d(), np.linspace(0, 2, 6), rtol=0, atol=1e-15)
    p = make_periodic(m, 0)
    assert make_periodic(p, 0) is p and make_periodic(p, 0, 2.0) is p
    with pytest.raises(CaseError, match="already periodic"):
        make_periodic(p, 0, 1.0)
    v = from_meshio(os.path.join(MESHES, "vortex_periodic_tri_0.msh"))
    assert make_periodic(make_periodic(v, 0), 1) is v
    with pytest.raises(CaseError, match="edges_1d"):
        v.edges_1d()


@pytest.mark.parametrize("dim,bits", [(2, 31), (3, 21)])
def test_morton_order_interleaves_the_coordinate_bits(dim, bits):
    """The bit spread against a bit-by-bit reference (bit b of axis a goes to bit dim*b + a),
    and the order it gives on a 4 x 4 lattice: the Z curve."""
    from hybrid.mesh.ordering import _spread, morton_order

    v = np.random.default_rng(dim).integers(0, 2 ** bits, 500)
    ref = [sum(((int(x) >> b) & 1) << (dim * b) for b in range(bits)) for x in v]
    assert [int(s) for s in _spread(v, dim)] == ref
    grid = np.array([[i, j] for j in range(4) for i in range(4)], dtype=float)
    assert morton_order(grid).tolist() == [0, 1, 4, 5, 2, 3, 6, 7, 8, 9, 12, 13, 10, 11, 14, 15]
