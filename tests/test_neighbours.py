"""Cell-linked-list neighbour search against brute force (seed §2.4).

The brute force uses the same floating-point operations (minimum image d - L floor(d/L + 1/2),
r^2 = d_0^2 + d_1^2 + d_2^2 summed in order, test r^2 < R^2), so the pair sets must be
identical, not merely close.
"""
import numpy as np
import pytest

from hybrid.errors import CaseError
from hybrid.particles.neighbours import Box, VerletList, filter_neighbours, find_neighbours


def brute_force(x, R, period, mode):
    """Dense boolean neighbour matrix (self excluded)."""
    d = x[:, None, :] - x[None, :, :]
    for a, L in enumerate(period):
        if L > 0:
            d[..., a] = d[..., a] - L * np.floor(d[..., a] / L + 0.5)
    r2 = d[..., 0] * d[..., 0]
    for a in range(1, x.shape[1]):
        r2 = r2 + d[..., a] * d[..., a]
    Rm = R[:, None] if mode == "gather" else np.maximum(R[:, None], R[None, :])
    M = r2 < Rm * Rm
    np.fill_diagonal(M, False)
    return M, d, np.sqrt(r2)


def as_matrix(nb, n):
    M = np.zeros((n, n), dtype=bool)
    rows = np.repeat(np.arange(n), nb.counts())
    M[rows, nb.index] = True
    assert np.all(np.diff(nb.offsets) >= 0)
    assert M.sum() == nb.index.size  # no duplicates
    return M


def clustered(rng, n, dim):
    """Three tight Gaussian blobs plus a uniform background in [0, 1)^dim."""
    nb = n // 4
    x = [rng.random((nb, dim))]
    for c in rng.random((3, dim)):
        x.append(c + 0.03 * rng.standard_normal((n // 4, dim)))
    x = np.concatenate(x)
    return x  # some points leave the unit box: open boxes take any extent


def radii(rng, x, variable):
    n, dim = x.shape
    base = 0.6 * (8.0 / n) ** (1.0 / dim)
    if not variable:
        return np.full(n, base)
    return base * rng.uniform(0.5, 1.5, n)


CASES = [
    (dim, dist, per, var)
    for dim in (1, 2, 3)
    for dist in ("random", "clustered")
    for per in (False, True)
    for var in (False, True)
]


@pytest.mark.parametrize("dim,dist,periodic,variable", CASES)
def test_against_brute_force(dim, dist, periodic, variable):
    rng = np.random.default_rng(CASES.index((dim, dist, periodic, variable)))
    n = 300
    x = rng.random((n, dim)) if dist == "random" else clustered(rng, n, dim)
    box = None
    period = np.zeros(dim)
    if periodic:
        box = Box.make(np.zeros(dim), np.ones(dim), True)
        x = box.wrap(x)
        period = box.period
    R = radii(rng, x, variable)
    for mode in ("gather", "symmetric"):
        nb = find_neighbours(x, R, box, mode)
        M, d, r = brute_force(x, R, period, mode)
        assert M.sum() > 2 * n  # the test has neighbours to find
        np.testing.assert_array_equal(as_matrix(nb, n), M)
    # unique pairs i < j of the symmetric list, with the minimum-image displacement
    pi, pj, dx, rr = nb.unique_pairs(x)
    iu, ju = np.nonzero(np.triu(M, 1))
    key = np.lexsort((pj, pi))
    np.testing.assert_array_equal(pi[key], iu)
    np.testing.assert_array_equal(pj[key], ju)
    np.testing.assert_array_equal(dx[key], d[iu, ju])
    np.testing.assert_array_equal(rr[key], r[iu, ju])


@pytest.mark.parametrize("L_over_R", [2.2, 3.3, 5.0])
def test_small_periodic_boxes(L_over_R):
    """1, 2 or 3 cells per periodic axis (2 cells: general minimum image), mixed axes."""
    rng = np.random.default_rng(7)
    x = rng.random((200, 3)) * [1.0, 2.0, 1.0]
    box = Box.make([0.0, 0.0, 0.0], [1.0, 2.0, 1.0], [True, False, True])
    R = rng.uniform(0.9, 1.0, 200) / L_over_R
    for mode in ("gather", "symmetric"):
        nb = find_neighbours(x, R, box, mode)
        M, _, _ = brute_force(x, R, box.period, mode)
        np.testing.assert_array_equal(as_matrix(nb, 200), M)


def test_positions_outside_periodic_box_are_wrapped():
    rng = np.random.default_rng(3)
    x = rng.random((300, 2))
    box = Box.make([0.0, 0.0], [1.0, 1.0], True)
    shifted = x + rng.integers(-2, 3, x.shape)
    nb = find_neighbours(shifted, 0.1, box)
    M, _, _ = brute_force(box.wrap(shifted), np.full(300, 0.1), box.period, "symmetric")
    np.testing.assert_array_equal(as_matrix(nb, 300), M)
    # points on the last ulp of the box and on its lower edge are neighbours through the wrap
    edge = np.array([[np.nextafter(1.0, 0.0), 0.5], [0.0, 0.5], [0.5, np.nextafter(1.0, 0.0)],
                     [0.5, 0.0], [0.999, 0.001], [0.001, 0.999]])
    nb = find_neighbours(edge, 0.1, box)
    M, _, _ = brute_force(edge, np.full(6, 0.1), box.period, "symmetric")
    assert M[0, 1] and M[2, 3] and M[4, 5]
    np.testing.assert_array_equal(as_matrix(nb, 6), M)


def test_verlet_list_reuse_and_rebuild():
    rng = np.random.default_rng(11)
    n, dim = 400, 2
    box = Box.make(np.zeros(dim), np.ones(dim), [True, False])
    x = rng.random((n, dim))
    h = 0.03 * rng.uniform(0.8, 1.2, n)
    R = 2.0 * h
    vl = VerletList(skin=0.2, box=box, mode="symmetric")
    margin = 0.2 * R.min()  # min_k (R0_k - R_k) for unchanged radii
    for step in range(6):
        nb = vl.update(x, R)
        M, _, _ = brute_force(x, R, box.period, "symmetric")
        np.testing.assert_array_equal(as_matrix(nb, n), M)
        assert vl.rebuilt == (step == 0)
        x = x + 0.2 * margin / 2 * rng.uniform(-1, 1, (n, dim)) / np.sqrt(dim)
    assert vl.n_builds == 1
    # a particle moving half the margin forces a rebuild
    x[0] += 0.5 * margin
    nb = vl.update(x, R)
    assert vl.rebuilt and vl.n_builds == 2
    np.testing.assert_array_equal(as_matrix(nb, n), brute_force(x, R, box.period, "symmetric")[0])
    # radii growing by less than the skin are served from the list, beyond it rebuild
    nb = vl.update(x, R * 1.15)
    assert not vl.rebuilt
    np.testing.assert_array_equal(
        as_matrix(nb, n), brute_force(x, R * 1.15, box.period, "symmetric")[0]
    )
    vl.update(x, R * 1.25)
    assert vl.rebuilt and vl.n_builds == 3
    # gather mode
    vg = VerletList(skin=0.3, box=box, mode="gather")
    vg.update(x, R)
    x2 = x + 0.01 * margin
    nb = vg.update(x2, R)
    assert not vg.rebuilt
    np.testing.assert_array_equal(as_matrix(nb, n), brute_force(x2, R, box.period, "gather")[0])


def test_verlet_list_kept_under_uniform_drift():
    """A uniform translation moves no particle relative to another: the list built before
    it stays exact (``displacement_spread`` bounds |d_i - d_j|, not 2 max |d|), while a
    drift that also shears by the margin rebuilds."""
    rng = np.random.default_rng(5)
    n, dim = 300, 2
    box = Box.make(np.zeros(dim), np.ones(dim), [True, True])
    x = rng.random((n, dim))
    R = np.full(n, 0.06)
    vl = VerletList(skin=0.2, box=box, mode="symmetric")
    vl.update(x, R)
    margin = 0.2 * 0.06
    for k in range(1, 4):
        xs = x + k * 2.0 * margin * np.array([1.0, 0.6])  # well past 2 max |d| < margin
        nb = vl.update(xs, R)
        assert not vl.rebuilt
        np.testing.assert_array_equal(as_matrix(nb, n), brute_force(xs, R, box.period, "symmetric")[0])
    sheared = x + np.outer(x[:, 1], [1.2 * margin, 0.0])  # relative displacements up to 1.2 margin
    nb = vl.update(sheared, R)
    assert vl.rebuilt and vl.n_builds == 2
    np.testing.assert_array_equal(as_matrix(nb, n), brute_force(sheared, R, box.period, "symmetric")[0])


def test_errors():
    x = np.random.default_rng(0).random((10, 2))
    box = Box.make([0, 0], [1, 1], True)
    with pytest.raises(CaseError, match="half the periodic box"):
        find_neighbours(x, 0.5, box)
    with pytest.raises(CaseError, match="unknown; choose one of"):
        find_neighbours(x, 0.1, None, mode="scatter")
    with pytest.raises(CaseError):
        find_neighbours(x, -0.1)
    with pytest.raises(CaseError):
        find_neighbours(x, 0.1, Box.make([0], [1], True))
    g = find_neighbours(x, 0.1, None, mode="gather")
    with pytest.raises(CaseError):
        g.unique_pairs(x)
    with pytest.raises(CaseError):
        filter_neighbours(x, 0.1, g, mode="symmetric")
