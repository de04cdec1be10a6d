"""Kelvin-Helmholtz growth against McNally, Lyra & Passy (2012)'s reference mode amplitude.
The reference is the authors' khmode_rev0.txt, stored as
hybrid/studies/data/mcnally2012_kh.csv (source and checksum in its header); the comparison is
``hybrid.studies.sph_ale.kh_compare`` and ``python -m hybrid.studies.sph_ale --kh`` prints it.
"""
import numpy as np
import pytest

from conftest import CASES
from hybrid.studies import sph_ale as study


def test_reference_loads_with_the_papers_normalisation():
    ref = study.kh_reference()
    t, M, gci = ref["t"], ref["M"], ref["gci"]
    assert t.shape == M.shape == gci.shape == (76,)
    assert np.allclose(t, 0.02 * np.arange(76), atol=1e-12)  # 0 ... 1.5 every 0.02
    assert M[0] == pytest.approx(0.01, rel=1e-10)            # seeded v_y = 0.01 sin(4 pi x)
    assert np.all(gci >= 0) and np.all(gci < 1e-5 * M)       # GCI <= 8e-7 of M
    # the published curve: a transient dip to 0.0081 near t = 0.18, then growth to 0.148
    assert M.min() == pytest.approx(0.0081439, rel=1e-4)
    assert M[-1] == pytest.approx(0.14794632, rel=1e-7)


def test_our_amplitude_has_the_references_units():
    """kh_mode_amplitude of the case's initial state is the reference's M(0) = 0.01."""
    from hybrid.io.case import load_case
    from hybrid.run import build

    case = load_case(CASES / "kelvin_helmholtz_sph_ale.toml", {"particles.count": [16, 16]})
    _, scheme, state, _ = build(case)
    assert study.kh_mode_amplitude(scheme, state) == pytest.approx(study.kh_reference()["M"][0],
                                                                 rel=1e-9)


def test_compare_measures_ratio_and_rate_against_the_reference():
    """A curve growing like the reference times exp(0.4 t), sampled every 0.05: its ratio to
    the reference at t = 0.5, 1, 1.5 (sample times of both) is exp(0.4 t) to round-off, and its
    growth rate, fitted on its own samples, is the reference's (fitted on the 0.02 grid) plus
    0.4 up to the coarser sampling of the same curve (measured 4.6e-4)."""
    ref = study.kh_reference()
    t = np.round(np.arange(0.0, 1.5 + 1e-9, 0.05), 6)
    M = np.exp(np.interp(t, ref["t"], np.log(ref["M"]))) * np.exp(0.4 * t)
    c = study.kh_compare(list(zip(t, M)))
    np.testing.assert_allclose(c["ratio"], np.exp(0.4 * np.array([0.5, 1.0, 1.5])), rtol=1e-13)
    assert c["rate"] == pytest.approx(c["rate_ref"] + 0.4, abs=2e-3)
    late = study.kh_compare([(0.0, 0.01), (2.0, 0.04)], times=(2.0,), window=(0.0, 2.0))
    assert np.isnan(late["M_ref"][0])                        # no reference past t = 1.5
    assert late["rate"] == pytest.approx(np.log(4.0) / 2.0, rel=1e-12)


@pytest.mark.slow
def test_growth_converges_towards_the_reference():
    """cases/kelvin_helmholtz_sph_ale.toml at 64^2 and 128^2 to t = 1.5 (a few minutes).
    Measured (2026-12-13): M/M_ref = 0.78, 0.42, 0.22 at t = 0.5, 1.0, 1.5 and growth rate
    1.31 at 64^2; 0.89, 0.71, 0.58 and 2.20 at 128^2; the reference's rate is 2.66 over
    0.5 <= t <= 1.5. Not agreement yet: the property asserted is convergence, i.e. the
    finer run is closer to the reference at every compared time and in growth rate."""
    c = {}
    for n in (64, 128):
        r = study.kelvin_helmholtz(n, t_end=1.5, every=0.05)
        assert np.all(r["drift"] < 1e-12)
        c[n] = study.kh_compare(r["curve"], times=(0.5, 1.0, 1.5))
    err = {n: np.abs(np.log(np.asarray(c[n]["ratio"]))) for n in c}
    assert np.all(err[128] < err[64]), c
    assert abs(c[128]["rate"] - c[128]["rate_ref"]) < abs(c[64]["rate"] - c[64]["rate_ref"]), c
