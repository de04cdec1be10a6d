"""The measures of the Mach 3 cylinder study (hybrid.studies.cylinder): the stand-off
distance read from a field whose shock position is known, and the Richardson extrapolation
of a known power law. The runs themselves are checked by ``hybrid validate`` (fv_cylinder)."""
import numpy as np
import pytest

from hybrid.io.case import load_case
from hybrid.studies import cylinder as C


class _Field:
    """A stand-in scheme: points on a lattice and a density that rises linearly over three
    spacings centred on x = xs (so linear between any two points across the mid-jump), from
    the free stream upstream to the normal-shock density downstream."""

    def __init__(self, xs, spacing, rho_inf, rho2):
        g = np.arange(-3.0, -1.0, spacing) + 0.5 * spacing
        X, Y = np.meshgrid(g, np.arange(0.0, 0.5, spacing) + 0.5 * spacing, indexing="ij")
        self.x = np.column_stack([X.ravel(), Y.ravel()])
        s = np.clip((self.x[:, 0] - xs) / (3.0 * spacing) + 0.5, 0.0, 1.0)
        self.W = np.zeros((self.x.shape[0], 4))
        self.W[:, 0] = rho_inf + s * (rho2 - rho_inf)
        self.W[:, 3] = 1.0

    def primitive(self, state):
        return self.W

    def points(self, state):
        return self.x


def test_standoff_reads_the_mid_jump():
    case = load_case(C.CASES / "cylinder_mach3_fv.toml")
    g, M2 = 1.4, 9.0
    rho2 = 1.4 * (g + 1) * M2 / ((g - 1) * M2 + 2)
    for xs in (-1.65, -1.7123):
        f = _Field(xs, 0.025, 1.4, rho2)
        assert C.standoff(f, {}, case, 0.025) == pytest.approx(-1.0 - xs, abs=1e-9)


def test_standoff_uses_the_inflow_state():
    """The shipped case starts from the stream; the measure reads the Mach number from the
    inflow side, so a run started from rest measures the same shock."""
    case = load_case(C.CASES / "cylinder_mach3_fv.toml", {"initial.velocity": [0.0, 0.0]})
    f = _Field(-1.65, 0.025, 1.4, 1.4 * 2.4 * 9.0 / (0.4 * 9.0 + 2))
    assert C.standoff(f, {}, case, 0.025) == pytest.approx(0.65, abs=1e-9)


def test_richardson_recovers_a_power_law():
    f = [0.65 + 0.3 * h ** 1.5 for h in (0.4, 0.2, 0.1)]
    lim, p = C.richardson(*f)
    assert lim == pytest.approx(0.65, abs=1e-12)
    assert p == pytest.approx(1.5, abs=1e-12)


def test_richardson_refuses_non_monotone_values():
    assert np.isnan(C.richardson(0.70, 0.69, 0.695)[0])


def test_billig_m3():
    assert C.BILLIG_M3 == pytest.approx(0.6485, abs=1e-4)
