"""MUSCL reconstruction against exact references: LS gradients of linear fields, periodic
stencils against an unrolled (doubled) domain, limiter slopes against the 1D formulas,
the local max principle, the positivity fallback."""
import os

import numpy as np
import pytest
import skfem
from scipy.spatial import cKDTree

from hybrid.errors import CaseError
from hybrid.fluxes.reconstruction import (LIMITERS, build_stencil, extrapolated_ghost_map,
                                          face_values, get_limiter,
                                          ghost_points, least_squares_setup, limiter_factors,
                                          ls_gradient, muscl_face_states, reconstruct)
from hybrid.mesh import from_meshio, from_skfem, line
from test_mesh import MESHES, gmsh_cube_tets, random_tri

G = np.array([[1.5, -2.0, 0.7], [-0.3, 0.4, 2.2], [0.0, 1.0, -1.0]])   # rows: gradients of 3 fields
C = np.array([2.0, 5.0, -1.0])


def linear(x):
    """Three linear fields W_v = C_v + G_v . x at points x (N, dim): (N, 3)."""
    dim = x.shape[1]
    return C + x @ G[:, :dim].T


@pytest.fixture(scope="module")
def tri():
    return random_tri(seed=5, n=300)


@pytest.fixture(scope="module")
def tet():
    return gmsh_cube_tets(h=0.25)


@pytest.mark.parametrize("kind", ["tri", "tet"])
@pytest.mark.parametrize("q", [0.0, 2.0])
def test_ls_gradient_exact_for_linear_fields(kind, q, request):
    m = request.getfixturevalue(kind)
    st = build_stencil(m, weight_power=q)
    W = linear(m.centroids)
    exact = np.broadcast_to(G[:, :m.dim], (m.n_cells, 3, m.dim))
    # interior cells do not see the ghosts: any ghost values
    rng = np.random.default_rng(0)
    g = ls_gradient(st, W, rng.random((m.n_bfaces, 3)))
    inner = np.setdiff1d(np.arange(m.n_cells), m.bcell)
    assert inner.size > 0.3 * m.n_cells
    assert np.abs(g[inner] - exact[inner]).max() < 1e-10
    # all cells when the ghosts carry the linear values at the mirror points
    g = ls_gradient(st, W, linear(ghost_points(m)))
    assert np.abs(g - exact).max() < 1e-10
    # and then the unlimited face values are the exact values at the face centroids
    fs = face_values(st, W, g, positive=None)
    assert np.abs(fs.WL - linear(m.faces.x)).max() < 1e-11
    assert np.abs(fs.WR - linear(m.faces.x)).max() < 1e-11
    assert np.abs(fs.WB - linear(m.bx)).max() < 1e-11


@pytest.mark.parametrize("kind", ["quad", "right_tri", "tet"])
def test_extrapolated_ghosts_are_the_linear_field(kind, request):
    """Ghosts set to W_i + d . G_i by the gradient G_i they enter (``extrapolated_ghost_map``,
    the nonreflecting outlet's gradient ghosts), on two sides of the domain, reproduce a
    linear field at the mirror points, also at corner cells with two such faces (quads, tets), from the
    gradient with the ghosts at W_i: one sparse solve, no iteration. Only cells whose other
    neighbours barely span the normals keep the one-step extrapolation (none on the
    structured meshes); the other ghosts keep their values."""
    from hybrid.fluxes.reconstruction import MAX_GHOST_AMPLIFICATION
    from hybrid.mesh.builders import structured

    m = (request.getfixturevalue(kind) if kind == "tet" else
         structured("rectangle", [7, 5], [[0.0, 1.0], [0.0, 0.8]], "quad" if kind == "quad" else "tri"))
    st = build_stencil(m)
    W = linear(m.centroids)
    exact = linear(ghost_points(m))
    top = m.bx.max(axis=0)
    faces = np.nonzero((m.bx[:, 0] > top[0] - 1e-12) | (m.bx[:, 1] > top[1] - 1e-12))[0]
    assert np.bincount(m.bcell[faces]).max() == (1 if kind == "right_tri" else 2)  # quad corner: two
    Wg = exact.copy()
    Wg[faces] = W[m.bcell[faces]]
    G1 = ls_gradient(st, W, Wg)
    d = st.ghost_x[faces] - m.centroids[m.bcell[faces]]
    e1 = np.einsum("kvd,kd->kv", G1[m.bcell[faces]], d)
    R = extrapolated_ghost_map(st, faces)
    Wg[faces] += R @ e1
    kept = faces[np.asarray(abs(R).sum(axis=1)).ravel() == 1.0]  # blocks I (R is > 1 elsewhere)
    assert (kept.size == 0) if kind != "tet" else (kept.size < 0.5 * faces.size)
    assert abs(R).sum(axis=1).max() <= MAX_GHOST_AMPLIFICATION
    good = np.setdiff1d(np.arange(m.n_bfaces), kept)
    assert np.abs(Wg[good] - exact[good]).max() < 1e-11
    # the one-step extrapolation alone (what the ghosts were before) is not exact
    assert np.abs(W[m.bcell[faces]] + e1 - exact[faces]).max() > 1e-2


def test_ghost_points_are_mirror_images(tri):
    gx = ghost_points(tri)
    c = tri.centroids[tri.bcell]
    mid = 0.5 * (gx + c)
    n = tri.bA / np.linalg.norm(tri.bA, axis=1)[:, None]
    assert np.abs(np.einsum("bd,bd->b", mid - tri.bx, n)).max() < 1e-15   # midpoint on the face line
    t = np.c_[-n[:, 1], n[:, 0]]
    assert np.abs(np.einsum("bd,bd->b", gx - c, t)).max() < 1e-15       # displacement along n


def test_periodic_1d_gradient_is_wrapped_central_difference():
    n = 16
    m = line(n, 0.0, 2.0, periodic=True)
    W = np.random.default_rng(1).random((n, 2))
    g = ls_gradient(build_stencil(m), W)
    dx = 2.0 / n
    assert np.abs(g[:, :, 0] - (np.roll(W, -1, 0) - np.roll(W, 1, 0)) / (2 * dx)).max() < 1e-13
    fs = face_values(build_stencil(m), W, g, positive=None)
    k = m.n_faces - 1   # the periodic face x = 0 between cell 0 (i) and cell n-1 (j)
    assert np.allclose(fs.WL[k], W[0] - g[0, :, 0] * dx / 2, rtol=0, atol=1e-14)
    assert np.allclose(fs.WR[k], W[-1] + g[-1, :, 0] * dx / 2, rtol=0, atol=1e-14)


def test_periodic_2d_equals_unrolled_domain():
    """A doubly periodic mesh of [0,1]^2 sees the same stencils as the interior of the
    mesh of [0,2]x[0,1] made of two copies: gradients, limiters and face values coincide
    for random periodic data."""
    rng = np.random.default_rng(4)
    x = np.r_[0.0, np.sort(rng.uniform(0.05, 0.95, 6)), 1.0]
    y = np.r_[0.0, np.sort(rng.uniform(0.05, 0.95, 4)), 1.0]
    small = from_skfem(skfem.MeshTri.init_tensor(x, y), periodic=[0, 1])
    big = from_skfem(skfem.MeshTri.init_tensor(np.r_[x, 1.0 + x[1:]], y), periodic={0: 2.0, 1: 1.0})
    dist, match = cKDTree(small.centroids).query(np.mod(big.centroids, 1.0))
    assert dist.max() < 1e-12 and 2 * small.n_cells == big.n_cells
    W = 1.0 + rng.random((small.n_cells, 4))
    Wb = W[match]
    ss, sb = build_stencil(small), build_stencil(big)
    gs, gb = ls_gradient(ss, W), ls_gradient(sb, Wb)
    assert np.abs(gb - gs[match]).max() < 1e-11 * np.abs(gs).max()
    for name in ("minmod", "barth_jespersen", "venkatakrishnan"):
        lim = get_limiter(name)
        a_s, a_b = limiter_factors(lim, ss, W, None, gs), limiter_factors(lim, sb, Wb, None, gb)
        assert np.abs(a_b - a_s[match]).max() < 1e-10, name
    # face values: match faces by their centroid modulo the period (and the i-side cell)
    fs, fb = face_values(ss, W, gs), face_values(sb, Wb, gb)
    vs = {}
    for f in range(small.n_faces):
        vs[tuple(np.round(np.mod(small.faces.x[f], 1.0), 10)) + (small.faces.i[f],)] = (fs.WL[f], fs.WR[f])
    for f in range(big.n_faces):
        key = tuple(np.round(np.mod(big.faces.x[f], 1.0), 10))
        i, j = match[big.faces.i[f]], match[big.faces.j[f]]
        wl, wr = vs[key + (i,)] if key + (i,) in vs else vs[key + (j,)][::-1]
        assert np.allclose(fb.WL[f], wl, rtol=0, atol=1e-12) and np.allclose(fb.WR[f], wr, rtol=0, atol=1e-12)


def test_periodic_gradient_converges_on_vortex_meshes():
    """Smooth periodic field on the gmsh periodic meshes: the LS gradient error decreases
    at first order (LS on irregular triangles), and cells next to the periodic faces are
    no worse on average."""
    k = 2 * np.pi / 10.0
    err, edge_ratio = [], []
    for level in range(3):
        m = from_meshio(os.path.join(MESHES, f"vortex_periodic_tri_{level}.msh"))
        x, y = m.centroids.T
        W = np.c_[np.sin(k * x) * np.cos(k * y)]
        g = ls_gradient(build_stencil(m), W)[:, 0, :]
        ex = np.c_[k * np.cos(k * x) * np.cos(k * y), -k * np.sin(k * x) * np.sin(k * y)]
        e = np.linalg.norm(g - ex, axis=1)
        err.append(np.average(e, weights=m.volumes))
        per = np.unique(np.r_[m.faces.i, m.faces.j][np.tile(np.any(m.faces_shift != 0, axis=1), 2)])
        edge_ratio.append(e[per].mean() / e.mean())
    order = np.polyfit(np.log(np.array([1, 0.5, 0.25])), np.log(err), 1)[0]
    assert order > 0.9, err                            # measured 1.02 (gmsh 4.15 meshes)
    assert max(edge_ratio) < 1.5, edge_ratio           # measured <= 0.97


def _mm(a, b):
    return np.where(a * b > 0, np.sign(a) * np.minimum(np.abs(a), np.abs(b)), 0.0)


REF_1D = {
    "none": lambda Dm, Dp: 0.5 * (Dm + Dp),
    "minmod": _mm,
    "van_leer": lambda Dm, Dp: np.where(Dm * Dp > 0, 2 * Dm * Dp / np.where(Dm * Dp > 0, Dm + Dp, 1.0), 0.0),
    "mc": lambda Dm, Dp: _mm(_mm(0.5 * (Dm + Dp), 2 * Dm), 2 * Dp),
    "barth_jespersen": lambda Dm, Dp: _mm(_mm(0.5 * (Dm + Dp), 2 * Dm), 2 * Dp),
}


@pytest.mark.parametrize("name", list(REF_1D))
@pytest.mark.parametrize("periodic", [True, False])
def test_limiters_on_uniform_1d_mesh(name, periodic):
    """alpha * grad * dx equals the classical limited slope of the one-sided differences."""
    n, dx = 40, 0.5 / 40
    m = line(n, 1.0, 1.5, periodic=periodic)
    rng = np.random.default_rng(7)
    W = rng.normal(size=(n, 5))
    W[::7] = W[1::7]                       # some flat pairs: D = 0 exactly
    st = build_stencil(m)
    Wg = None if periodic else W[m.bcell] + rng.normal(size=(2, 5))
    if periodic:
        Wm, Wp = np.roll(W, 1, 0), np.roll(W, -1, 0)
    else:
        Wm = np.r_[Wg[:1], W[:-1]]
        Wp = np.r_[W[1:], Wg[1:]]
        assert np.allclose(ghost_points(m)[:, 0], [1.0 - dx / 2, 1.5 + dx / 2])
    g = ls_gradient(st, W, Wg)
    a = limiter_factors(get_limiter(name), st, W, Wg, g)
    assert np.all((a >= 0) & (a <= 1))
    ref = REF_1D[name](W - Wm, Wp - W)
    assert np.abs(a * g[:, :, 0] * dx - ref).max() < 1e-13 * np.abs(W).max()


def test_venkatakrishnan_on_uniform_1d_mesh():
    """phi(D+, D-) = (D+^2 + e2 + 2 D- D+)/(D+^2 + 2 D-^2 + D- D+ + e2), e2 = (K dx)^3,
    D- = grad dx/2 to each face, D+ = max/min of the neighbourhood minus W_i."""
    n, K = 30, 0.7
    dx = 1.0 / n
    m = line(n, periodic=True)
    W = np.random.default_rng(3).normal(size=(n, 2))
    st = build_stencil(m)
    g = ls_gradient(st, W)
    a = limiter_factors(get_limiter("venkatakrishnan", K=K), st, W, None, g)
    nb = np.stack([np.roll(W, 1, 0), W, np.roll(W, -1, 0)])
    e2 = (K * dx) ** 3
    ref = np.ones_like(W)
    for sgn in (-1.0, 1.0):
        dm = sgn * g[:, :, 0] * dx / 2
        dp = np.where(dm > 0, nb.max(0) - W, nb.min(0) - W)
        phi = (dp ** 2 + e2 + 2 * dm * dp) / (dp ** 2 + 2 * dm ** 2 + dm * dp + e2)
        ref = np.minimum(ref, np.where(dm != 0, np.minimum(phi, 1.0), 1.0))
    assert np.abs(a - ref).max() < 1e-14


@pytest.mark.parametrize("name", ["minmod", "van_leer", "mc"])
@pytest.mark.parametrize("kind", ["tri", "tet"])
def test_slope_ratio_limiters_keep_linear_fields(name, kind, request):
    m = request.getfixturevalue(kind)
    st = build_stencil(m)
    W = linear(m.centroids)
    Wg = linear(ghost_points(m))
    a = limiter_factors(get_limiter(name), st, W, Wg, ls_gradient(st, W, Wg))
    assert np.abs(a - 1.0).max() < 1e-10


@pytest.mark.parametrize("name,params", [("barth_jespersen", {}), ("venkatakrishnan", {"K": 0.0})])
@pytest.mark.parametrize("kind", ["tri", "tet"])
def test_bounded_limiters_obey_local_max_principle(name, params, kind, request):
    """Face values stay within [min, max] of the cell and its face neighbours (and ghosts)."""
    m = request.getfixturevalue(kind)
    rng = np.random.default_rng(11)
    W = rng.random((m.n_cells, 3)) ** 3
    Wg = rng.random((m.n_bfaces, 3)) ** 3
    st = build_stencil(m)
    fs = reconstruct(st, get_limiter(name, **params), W, Wg, positive=None)
    lo, hi = W.copy(), W.copy()
    for a, b in ((m.faces.i, m.faces.j), (m.faces.j, m.faces.i)):
        np.minimum.at(lo, a, W[b])
        np.maximum.at(hi, a, W[b])
    np.minimum.at(lo, m.bcell, Wg)
    np.maximum.at(hi, m.bcell, Wg)
    tol = 1e-14
    for Wf, c in ((fs.WL, m.faces.i), (fs.WR, m.faces.j), (fs.WB, m.bcell)):
        assert np.all(Wf >= lo[c] - tol) and np.all(Wf <= hi[c] + tol)
    assert fs.alpha.min() < 0.5                        # it did limit something


def test_positivity_fallback(tri):
    """Face sides whose extrapolated density or pressure is <= 0 get the cell value."""
    m = tri
    rng = np.random.default_rng(2)
    W = np.c_[np.exp(3 * rng.normal(size=m.n_cells)), rng.normal(size=(m.n_cells, 2)),
              np.exp(3 * rng.normal(size=m.n_cells))]
    st = build_stencil(m)
    g = ls_gradient(st, W, W[m.bcell])
    fs = face_values(st, W, g)                        # unlimited: many negative extrapolations
    nfall = 0
    for Wf, c, x in ((fs.WL, m.faces.i, m.faces.x), (fs.WR, m.faces.j, m.faces.x - m.faces_shift),
                     (fs.WB, m.bcell, m.bx)):
        ext = W[c] + np.einsum("fvd,fd->fv", g[c], x - m.centroids[c])
        bad = (ext[:, 0] <= 0) | (ext[:, -1] <= 0)
        nfall += np.count_nonzero(bad)
        ref = np.where(bad[:, None], W[c], ext)
        assert np.allclose(Wf, ref, rtol=1e-13, atol=1e-13)
        assert np.all(Wf[:, 0] > 0) and np.all(Wf[:, -1] > 0)
    assert nfall == fs.n_fallback and nfall > 20
    # no fallback asked: the same extrapolations, negative values kept
    assert face_values(st, W, g, positive=None).n_fallback == 0


def test_limiter_registry():
    assert set(LIMITERS) == {"none", "minmod", "van_leer", "mc", "barth_jespersen", "venkatakrishnan"}
    with pytest.raises(CaseError, match="limiter 'superbee' is unknown; choose one of: none, minmod, "
                                        "van_leer, mc, barth_jespersen, venkatakrishnan"):
        get_limiter("superbee")
    assert get_limiter("venkatakrishnan", K=0.3).K == 0.3
    assert get_limiter("venkatakrishnan").K == 5.0
    with pytest.raises(CaseError, match="takes no parameter K"):
        get_limiter("minmod", K=1.0)
    with pytest.raises(CaseError, match="K must be >= 0"):
        get_limiter("venkatakrishnan", K=-1.0)


def test_muscl_face_states_is_reconstruct(tri):
    """The scheme's entry point: same face states as reconstruct, K passed through."""
    rng = np.random.default_rng(9)
    W = 1.0 + rng.random((tri.n_cells, 4))
    Wg = 1.0 + rng.random((tri.n_bfaces, 4))
    st = least_squares_setup(tri)
    WL, WR, WB = muscl_face_states(tri, st, W, Wg, get_limiter("venkatakrishnan"), 0.5)
    fs = reconstruct(st, get_limiter("venkatakrishnan", K=0.5), W, Wg)
    assert np.array_equal(WL, fs.WL) and np.array_equal(WR, fs.WR) and np.array_equal(WB, fs.WB)
    fs5 = reconstruct(st, get_limiter("venkatakrishnan"), W, Wg)
    assert not np.array_equal(WL, fs5.WL)
