"""The features of the Mach 3 step (``hybrid.studies.step``) on fields whose shocks are known."""
import numpy as np
import pytest

from hybrid.studies import step as S


def _front(y):
    """A Mach stem at x = 0.6 above the triple point (0.6, 0.78), a bow shock of slope 0.7
    below it."""
    return np.where(y >= 0.78, 0.6, 0.6 - 0.7 * (0.78 - y))


def _field(dx=1.0 / 160.0):
    g = np.arange(dx / 2, 3.0, dx)
    X, Y = np.meshgrid(g, np.arange(dx / 2, 1.0, dx), indexing="ij")
    keep = ~((X > 0.6) & (Y < 0.2))
    x, y = X[keep], Y[keep]
    rho = np.full(x.shape, 5.0)
    rho[(y < 0.25) & (x > 0.9)] = 1.2
    rho[(y < 0.25) & (x > 1.3)] = 3.6
    rho[(y > 0.95) & (x > 2.0)] = 1.1
    rho[(y > 0.95) & (x > 2.45)] = 3.0
    rho[x < _front(y)] = 1.4
    return np.stack([x, y], axis=1), rho, dx


def test_triple_point_of_two_straight_lines_is_their_crossing():
    ys = np.linspace(0.5, 1.0, 41)
    tx, ty = S.triple_point(ys, _front(ys))
    assert abs(tx - 0.6) <= 1e-12 and abs(ty - 0.78) <= 1e-12


def test_features_of_a_field_with_known_shocks_within_one_spacing():
    x, rho, dx = _field()
    f = S.features(x, rho)
    for key, exact in (("triple_x", 0.6), ("triple_y", 0.78), ("step_x", 1.3), ("top_x", 2.45)):
        assert f[key] == pytest.approx(exact, abs=dx), (key, f)


def test_compare_counts_in_the_runs_own_spacing():
    ref = dict.fromkeys(S.FEATURES, 1.0)
    r = {"n": 80, **dict.fromkeys(S.FEATURES, 1.0 + 2.0 / 80)}
    assert all(v == pytest.approx(2.0) for v in S.compare(r, ref).values())
