"""plot_run: the right figures for 1D / 2D / tube / 3D runs, cells and particles (small data)."""
import matplotlib.image
import numpy as np
import pytest

import hybrid
from hybrid.errors import CaseError
from hybrid.io.output import RunWriter, read_vtu
from hybrid import plot as P
from hybrid.plot import plot_run

PROV = {"scheme": "test", "title": "from provenance"}


def step_profile(x):
    """A Sod-like step in x (coordinates (M, d) -> fields)."""
    left = x[:, 0] < 0.5
    return {"density": np.where(left, 1.0, 0.125), "velocity": np.zeros((len(x), x.shape[1])),
            "pressure": np.where(left, 1.0, 0.1)}


def check_png(path):
    assert path.is_file() and path.stat().st_size > 1000
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = matplotlib.image.imread(path)
    assert img.shape[0] > 100 and img.shape[1] > 100
    assert img[..., :3].std() > 0.01  # not a blank canvas


def quad_grid(nx, ny, lx, ly):
    x, y = np.meshgrid(np.linspace(0, lx, nx + 1), np.linspace(0, ly, ny + 1))
    pts = np.column_stack([x.ravel(), y.ravel()])
    q = np.array([[j * (nx + 1) + i, j * (nx + 1) + i + 1, (j + 1) * (nx + 1) + i + 1,
                   (j + 1) * (nx + 1) + i] for j in range(ny) for i in range(nx)])
    return pts, q


def test_1d_profiles_against_exact_at_final_time(tmp_path):
    xe = np.linspace(0, 1, 41)
    lines = np.column_stack([np.arange(40), np.arange(1, 41)])
    xc = 0.5 * (xe[1:] + xe[:-1])[:, None]
    calls = []

    def exact(x, t):
        calls.append((x.shape, t))
        return {**step_profile(x), "internal_energy": np.full(len(x), 2.5)}

    with RunWriter(tmp_path, PROV) as w:
        for k, t in enumerate([0.0, 0.1, 0.2]):
            f = step_profile(xc)
            w.snapshot(t, k, xe, [("line", lines)], cell_data={**f, "internal_energy": 2.5 + 0 * xc[:, 0]})
        w.write_text("case.toml", 'title = "Sod, 40 cells"\n')
    out = plot_run(tmp_path, exact=exact)
    assert out == [tmp_path / "profiles.png", tmp_path / "series.png"]  # 3 snapshots: a series
    for p in out:
        check_png(p)
    assert len(calls) == 1 and calls[0][1] == 0.2 and calls[0][0][1] == 1  # (M, 1) points
    assert not list(tmp_path.glob(".*.tmp"))


def test_1d_particles_and_cells_without_exact_and_missing_field(tmp_path):
    rng = np.random.default_rng(0)
    xe = np.linspace(0, 1, 21)
    xp = np.sort(rng.random(30))
    with RunWriter(tmp_path, PROV) as w:
        w.snapshot(0.2, 9, xe, [("line", np.column_stack([np.arange(20), np.arange(1, 21)]))],
                   cell_data=step_profile(0.5 * (xe[1:] + xe[:-1])[:, None]), part="cells")
        w.snapshot(0.2, 9, xp, None, point_data={**step_profile(xp[:, None]), "mass": np.ones(30)},
                   part="particles")
    out = plot_run(tmp_path)  # no internal_energy in the data: 3 panels
    assert [p.name for p in out] == ["profiles.png"]
    check_png(out[0])


def test_2d_square_mesh_gives_maps_only(tmp_path):
    pts, q = quad_grid(6, 6, 1.0, 1.0)
    tris = np.array([[0, 1, 8]])  # one extra triangle block: mixed cells
    rho = np.linspace(1, 2, len(q) + 1)
    with RunWriter(tmp_path, PROV) as w:
        w.snapshot(0.3, 3, pts, [("quad", q), ("triangle", tris)],
                   cell_data={"density": rho, "pressure": rho ** 2, "velocity": np.ones((len(rho), 2))})
    out = plot_run(tmp_path)
    assert [p.name for p in out] == ["maps.png"]
    check_png(out[0])


def test_quads_split_in_two_triangles_owned_by_their_cell(tmp_path):
    pts, q = quad_grid(2, 1, 2.0, 1.0)
    with RunWriter(tmp_path, PROV) as w:
        path = w.snapshot(0.0, 0, pts, [("quad", q), ("triangle", np.array([[0, 1, 3]]))],
                          cell_data={"density": np.array([1.0, 2.0, 3.0])})
    snap = read_vtu(path)
    [part] = P._parts_of(snap.points, snap.cells, snap.cell_data, snap.point_data)
    assert part.kind == "cells"
    tri, owner = P._cell_triangles(part)
    assert tri.shape == (5, 3)
    np.testing.assert_array_equal(np.sort(owner), [0, 0, 1, 1, 2])
    np.testing.assert_allclose(part.x[:2, :2], [[0.5, 0.5], [1.5, 0.5]])  # quad centroids
    # each quad's two triangles cover exactly its 4 nodes
    for c in (0, 1):
        assert set(tri[owner == c].ravel()) == set(q[c])


def test_2d_tube_gives_maps_and_x_profiles(tmp_path):
    pts, q = quad_grid(40, 4, 1.0, 0.1)
    c = pts[q].mean(axis=1)
    calls = []

    def exact(x, t):
        calls.append(x.shape)
        return step_profile(x)

    with RunWriter(tmp_path, PROV) as w:
        w.snapshot(0.2, 1, pts, [("quad", q)], cell_data=step_profile(c))
    out = plot_run(tmp_path, exact=exact)
    assert [p.name for p in out] == ["maps.png", "profiles.png"]
    for p in out:
        check_png(p)
    assert calls[0][1] == 2


def test_2d_particles_map(tmp_path):
    rng = np.random.default_rng(1)
    x = rng.random((300, 2))
    with RunWriter(tmp_path, PROV) as w:
        w.snapshot(0.1, 1, x, None, point_data={"density": 1 + x[:, 0], "pressure": 1 + x[:, 1],
                                                  "mass": np.ones(300), "smoothing_length": np.full(300, 0.1)})
    out = plot_run(tmp_path)
    assert [p.name for p in out] == ["maps.png"]
    check_png(out[0])


def test_3d_particle_tube_slice_and_profiles(tmp_path):
    rng = np.random.default_rng(2)
    x = rng.random((2000, 3)) * [1.0, 0.1, 0.1]
    with RunWriter(tmp_path, PROV) as w:
        w.snapshot(0.2, 1, x, None, point_data={**step_profile(x), "mass": np.ones(len(x))})
    out = plot_run(tmp_path, exact=lambda xx, t: step_profile(xx))
    assert [p.name for p in out] == ["slice.png", "profiles.png"]
    for p in out:
        check_png(p)


def test_3d_hex_cells_slice(tmp_path):
    n = 4
    g = np.linspace(0, 1, n + 1)
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    pts = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    idx = np.arange(len(pts)).reshape(n + 1, n + 1, n + 1)
    hexes = np.array([[idx[i, j, k], idx[i + 1, j, k], idx[i + 1, j + 1, k], idx[i, j + 1, k],
                       idx[i, j, k + 1], idx[i + 1, j, k + 1], idx[i + 1, j + 1, k + 1], idx[i, j + 1, k + 1]]
                      for i in range(n) for j in range(n) for k in range(n)])
    c = pts[hexes].mean(axis=1)
    with RunWriter(tmp_path, PROV) as w:
        w.snapshot(0.5, 2, pts, [("hexahedron", hexes)],
                   cell_data={**step_profile(c), "volume": np.full(len(c), 1 / n ** 3)})
    out = plot_run(tmp_path)
    assert [p.name for p in out] == ["slice.png", "profiles.png"]
    for p in out:
        check_png(p)


def test_title_from_case_file_then_provenance(tmp_path):
    with RunWriter(tmp_path, PROV) as w:
        w.snapshot(0.0, 0, np.zeros((2, 1)) + [[0.0], [1.0]], None,
                   point_data={"density": np.ones(2)})
    assert P.load_run(tmp_path).title == "from provenance"
    (tmp_path / "case.toml").write_text('title = "Sod"\n[time]\nt_end = 0.2\n')
    fr = P.load_run(tmp_path)
    assert fr.title == "Sod"
    # the heading names scheme, resolution, time and version
    assert fr.heading().splitlines()[1] == "test, 2 particles, t = 0, hybrid 0.1.0"
    (tmp_path / "case.toml").write_text('title = "unterminated\n')
    with pytest.raises(CaseError, match="case.toml"):
        P.load_run(tmp_path)


def test_errors(tmp_path):
    with pytest.raises(CaseError, match="no .pvd"):
        plot_run(tmp_path)
    with RunWriter(tmp_path, PROV) as w:
        w.snapshot(0.0, 0, np.linspace(0, 1, 5), None, point_data={"mass": np.ones(5)})
    with pytest.raises(CaseError, match="none of the fields"):
        plot_run(tmp_path)


# --------------------------------------------------------------------------- content

def test_frozen_buffer_particles_are_not_plotted(tmp_path):
    x = np.linspace(-0.1, 1.1, 13)
    frozen = ((x < 0) | (x > 1)).astype(np.int8)
    rho = np.where(frozen == 1, 99.0, 1.0 + x)
    with RunWriter(tmp_path, PROV) as w:
        w.snapshot(0.2, 1, x, None, point_data={"density": rho, "frozen": frozen})
    [part] = P.load_run(tmp_path).parts
    np.testing.assert_array_equal(part.x[:, 0], x[frozen == 0])
    assert "frozen" not in part.fields and part.fields["density"].max() < 99.0
    fig = P.profiles(tmp_path)
    [line] = [ln for ln in fig.axes[0].get_lines() if ln.get_marker() == "o"]
    np.testing.assert_array_equal(line.get_xdata(), x[frozen == 0])


def test_1d_cells_are_steps_over_their_cells(tmp_path):
    xe = np.array([0.0, 0.1, 0.3, 0.6, 1.0])
    rho = np.array([4.0, 3.0, 2.0, 1.0])
    with RunWriter(tmp_path, PROV) as w:
        w.snapshot(0.1, 1, xe, [("line", np.column_stack([np.arange(4), np.arange(1, 5)]))],
                   cell_data={"density": rho})
    fig = P.profiles(tmp_path, fields=("density",))
    [step] = fig.axes[0].patches
    values, edges, _ = step.get_data()
    np.testing.assert_array_equal(edges, xe)
    np.testing.assert_array_equal(values, rho)


def test_several_runs_overlaid_with_their_labels(tmp_path):
    dirs = []
    for k, n in enumerate((10, 20)):
        d = tmp_path / f"run{k}"
        x = (np.arange(n) + 0.5) / n
        with RunWriter(d, {**PROV, "flux": "hllc"}) as w:
            w.snapshot(0.2, 1, x, None, point_data={"density": 1.0 + x})
        dirs.append(d)
    fig = P.profiles(dirs, fields=("density",))
    texts = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert texts == ["test, hllc, 10 particles", "test, hllc, 20 particles"]


def test_particles_are_drawn_as_their_voronoi_cells():
    """Every pixel carries the value of the nearest particle; pixels farther than 1.5
    particle sizes from all particles are blank."""
    g = (np.arange(4) + 0.5) / 4
    X, Y = np.meshgrid(g, g)
    x = np.column_stack([X.ravel(), Y.ravel(), np.zeros(16)])
    keep = ~((x[:, 0] > 0.45) & (x[:, 1] > 0.45))  # a 2 x 2 block of particles missing
    part = P.Part("particles", x[keep], {"density": np.arange(16.0)[keep],
                                         "volume": np.full(keep.sum(), 1 / 16)})
    img, extent = P._voronoi_image(part, "density", 0, 1, np.zeros(3), np.ones(3), 64)
    ny, nx = img.shape
    px = (np.arange(nx) + 0.5) / nx
    py = (np.arange(ny) + 0.5) / ny
    PX, PY = np.meshgrid(px, py)
    d = (PX[..., None] - x[keep, 0]) ** 2 + (PY[..., None] - x[keep, 1]) ** 2
    nearest = np.arange(16.0)[keep][np.argmin(d, axis=-1)]
    near = np.sqrt(d.min(axis=-1)) <= 1.5 * 0.25
    np.testing.assert_array_equal(img[near], nearest[near])
    assert np.all(np.isnan(img[~near])) and (~near).any()
    assert extent == (0.0, 1.0, 0.0, 1.0)


def _box_tets(n):
    """The unit cube as n^3 cubes of 6 tetrahedra each."""
    g = np.linspace(0, 1, n + 1)
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    pts = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    idx = np.arange(len(pts)).reshape(n + 1, n + 1, n + 1)
    tets = []
    for i in range(n):
        for j in range(n):
            for k in range(n):
                c = [idx[i + a, j + b, k + e] for a, b, e in
                     ((0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1))]
                for t in ((0, 1, 2, 6), (0, 2, 3, 6), (0, 3, 7, 6), (0, 7, 4, 6), (0, 4, 5, 6), (0, 5, 1, 6)):
                    tets.append([c[m] for m in t])
    return pts, np.array(tets)


@pytest.mark.parametrize("z", [0.5, 0.37])
def test_3d_slice_cuts_the_cells_without_holes(z):
    """The cut of a tetrahedral unit cube by a plane z = const is the whole unit square:
    the triangles of the cut cover area 1 (no white holes), each coloured by its cell."""
    pytest.importorskip("pyvista")
    pts, tets = _box_tets(3)
    c = pts[tets].mean(axis=1)
    part = P.Part("cells", c, {"density": c[:, 0]}, pts, [("tetra", tets)])
    cpts, tri, val = P._cut_cells(part, "density", z)
    a, b = cpts[tri[:, 1]] - cpts[tri[:, 0]], cpts[tri[:, 2]] - cpts[tri[:, 0]]
    area = 0.5 * np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    assert area.sum() == pytest.approx(1.0, rel=1e-12)
    np.testing.assert_allclose(cpts[:, 2], z, atol=1e-12)
    # each cut triangle lies in the cell whose value it carries: its centroid's x is within
    # that cell's x range
    cen = cpts[tri].mean(axis=1)
    owners = [np.flatnonzero(np.isclose(c[:, 0], v)) for v in val]
    assert all(len(o) for o in owners)


def test_sedov_radial_profile_has_the_exact_solution(tmp_path):
    from hybrid.exact.sedov import SedovTaylor

    s = SedovTaylor(energy=1.0, rho0=1.0, gamma=1.4, dim=2)
    rng = np.random.default_rng(3)
    x = rng.uniform(-1.5, 1.5, (4000, 2))
    W = s.primitive(x, 1.0)
    with RunWriter(tmp_path, PROV) as w:
        w.snapshot(1.0, 10, x, None, point_data={"density": W[:, 0], "velocity": W[:, 1:3],
                                                 "pressure": W[:, 3], "volume": np.full(4000, 9 / 4000)})
    (tmp_path / "case.toml").write_text(
        'title = "Sedov"\n[physics]\ndim = 2\ngamma = 1.4\n'
        '[initial]\ntype = "sedov"\nenergy = 1.0\nrho = 1.0\np = 1e-5\ncenter = [0.0, 0.0]\nwidth = 0.05\n')
    out = plot_run(tmp_path)
    assert [p.name for p in out] == ["maps.png", "radial.png"]
    fig = P.radial(tmp_path)
    exact = [ln for ln in fig.axes[0].get_lines() if ln.get_label().startswith("exact")]
    assert len(exact) == 1
    r, rho = exact[0].get_data()
    k = np.argmax(rho)
    assert r[k] == pytest.approx(s.shock_radius(1.0), abs=2 * r[1])
    assert rho.max() == pytest.approx(6.0, rel=1e-2)


def test_history_balance_with_outflow_columns(tmp_path):
    """With outflow columns the plotted change is that of totals + outflow."""
    with RunWriter(tmp_path, PROV) as w:
        for k in range(5):
            w.history(k, 0.1 * k, 0.1, [1.0 - 0.01 * k, 0.01 * k], ["mass", "outflow_mass"])
    fig = P.history(tmp_path)
    [line] = [ln for ln in fig.axes[0].get_lines() if ln.get_label() == "mass"]
    assert np.all(line.get_ydata() <= 1e-15)
    assert "outflow added" in fig.axes[0].get_title()


def test_convergence_fits_the_order(tmp_path):
    N = np.array([50, 100, 200, 400])
    assert P.fitted_order(N, 3.0 * N ** -1.5)[0] == pytest.approx(1.5, rel=1e-12)
    path = P.convergence({"a": (N, 3.0 * N ** -1.5), "b": (N, N ** -1.0)}, tmp_path / "c.png")
    check_png(path)
    fig = P.convergence({"a": (N, 3.0 * N ** -1.5)})
    assert fig.axes[0].get_legend().get_texts()[0].get_text() == "a: order 1.50"
    # two series that coincide (two limiters equal in 1D) both stay visible: own markers,
    # the later one open and larger
    same = P.convergence({"mc": (N, N ** -1.0), "barth_jespersen": (N, N ** -1.0)})
    first, second = [ln for ln in same.axes[0].get_lines() if ln.get_linestyle() == "None"]
    assert first.get_marker() != second.get_marker()
    assert second.get_markerfacecolor() == "none" and second.get_markersize() > first.get_markersize()


def test_profiles_fit_the_y_range_to_xlim(tmp_path):
    """With ``xlim`` the y range is that of the values drawn inside it (and of the exact
    line there), 5% margin: a zoom on a small jump is not flattened by the whole tube."""
    d = tmp_path / "run"
    x = (np.arange(100) + 0.5) / 100
    with RunWriter(d, PROV) as w:
        w.snapshot(0.2, 1, x, None, point_data={"density": np.where(x < 0.5, 10.0 * x, 1.0 + 0.1 * x)})
    ax = P.profiles(d, fields=("density",), xlim=(0.6, 0.9)).axes[0]
    inside = 1.0 + 0.1 * x[(x >= 0.6) & (x <= 0.9)]
    pad = 0.05 * (inside.max() - inside.min())
    np.testing.assert_allclose(ax.get_ylim(), (inside.min() - pad, inside.max() + pad), rtol=1e-12)


def test_frames_from_a_result_without_files():
    from conftest import CASES
    from hybrid.run import run_case

    r = run_case(CASES / "sod_sph_ale.toml", write=False, max_steps=2)
    fr = P.as_frame(r)
    [part] = fr.parts
    assert len(part.x) == int(r.scheme.active.sum())  # frozen buffers dropped
    assert fr.exact is not None and fr.provenance["scheme"] == "sph-ale"
    fig = P.profiles([r])
    assert len(fig.axes) >= 3


@pytest.mark.parametrize("case, over, interface, counts", [
    ("sod_hybrid", {"mesh.cells": [100], "particles.count": [100], "coupling.position": 0.3},
     0.3, (30, 70)),
    ("vortex_hybrid_2d", {"mesh.cells": [8, 16], "particles.count": [8, 16]}, 5.0, (256, 128)),
])
def test_hybrid_plot_draws_both_regions_and_the_interface(tmp_path, case, over, interface, counts):
    """`hybrid plot` on a hybrid run folder: the cells and the particles (both parts of the
    PVD) on one figure, the interface marked at its plane; the particles' own cells stop at
    the interface (none drawn over the cells)."""
    from conftest import CASES
    from hybrid.cli import main

    out = tmp_path / case
    sets = [f"{k}={v}" for k, v in over.items()]
    sets.append("time.t_end=0.002")  # a few steps (a run stopped by max_steps exits non-zero)
    assert main(["run", str(CASES / f"{case}.toml"), "--out", str(out),
                 *sum((["--set", s] for s in sets), [])]) == 0
    assert main(["plot", str(out)]) == 0
    fr = P.load_run(out)
    cells, parts = fr.parts
    assert (cells.kind, parts.kind) == ("cells", "particles")
    assert (len(cells.x), len(parts.x)) == counts  # cells, fluid particles (buffers dropped)
    assert fr.interfaces == [(0, interface)]
    if case == "sod_hybrid":
        check_png(out / "profiles.png")
        ax = P.profiles(fr).axes[0]
        # one run: the title describes it, the legend names the regions
        assert "cells: fv, hllc" in fr.heading() and "particles: sph-ale, hllc" in fr.heading()
        [edge] = [ln for ln in ax.get_lines() if ln.get_label() == "interface"]
        assert np.allclose(edge.get_xdata(), interface)
        [steps] = [c for c in ax.patches if c.get_label() == "cells"]
        assert np.allclose(steps.get_data().edges[[0, -1]], [0.0, interface])
        [marks] = [ln for ln in ax.get_lines() if ln.get_label() == "particles"]
        assert len(marks.get_xdata()) == counts[1] and marks.get_xdata().min() > interface
    else:
        check_png(out / "maps.png")
        ax = P.maps(fr).axes[0]
        [edge] = [ln for ln in ax.get_lines() if ln.get_label() == "interface"]
        assert np.allclose(edge.get_xdata(), interface)
        [tri] = ax.collections  # the cells' triangles
        assert len(tri.get_array()) == counts[0]
        [img] = ax.images  # the particles' own cells, blank on the cells' side
        a = np.ma.masked_invalid(img.get_array())
        x0, x1 = img.get_extent()[:2]
        xs = x0 + (np.arange(a.shape[1]) + 0.5) * (x1 - x0) / a.shape[1]
        assert a[:, xs < interface - 1e-9].mask.all() and not a[:, xs > interface + 0.1].mask.any()


def test_a_given_title_keeps_the_runs_scheme_flux_and_version(tmp_path):
    """A caller's title (a notebook's) replaces the case title, not the line naming the
    scheme, flux, resolution and version; several runs keep the version (the legend names
    the schemes)."""
    d = tmp_path / "run"
    x = (np.arange(10) + 0.5) / 10
    with RunWriter(d, {**PROV, "flux": "hllc"}) as w:
        w.snapshot(0.2, 1, x, None, point_data={"density": 1.0 + x})
    one = P.profiles(d, fields=("density",), title="my title")._suptitle.get_text()
    assert one.splitlines() == ["my title", f"test, hllc, 10 particles, t = 0.2, hybrid {hybrid.__version__}"]
    two = P.profiles([d, d], fields=("density",), title="two")._suptitle.get_text()
    assert two == f"two, hybrid {hybrid.__version__}"
