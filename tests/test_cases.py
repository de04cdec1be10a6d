"""Every shipped case resolves, runs a few steps, and writes output ParaView can open."""
import math

import meshio
import numpy as np
import pytest

from conftest import CASES
from hybrid.io.output import read_history
from hybrid.run import run_case

ALL_CASES = sorted(CASES.glob("*.toml"))


@pytest.mark.parametrize("path", ALL_CASES, ids=[p.stem for p in ALL_CASES])
def test_case_runs_a_few_steps(path, tmp_path):
    r = run_case(path, out_dir=tmp_path / path.stem, max_steps=3)
    assert r.steps == 3
    assert r.time > 0
    # a conservative scheme's totals balance the boundary fluxes to round-off after 3 steps
    if r.scheme.CONSERVATIVE:
        assert np.all(r.drift < 1e-12), r.drift
    run = tmp_path / path.stem
    assert (run / "case.toml").exists() and (run / "history.csv").exists()
    # history.csv holds the totals of every step: its first and last rows are the run's
    # initial and final totals, bit for bit (run_case itself stops on a non-physical state)
    names, rows = read_history(run)
    assert len(rows) == 4 and names[:3] == ["step", "time", "dt"]
    np.testing.assert_array_equal(rows[0, 3:], r.totals0)
    np.testing.assert_array_equal(rows[-1, 3:], r.totals)
    assert rows[-1, 1] == r.time
    pvd = list(run.glob("*.pvd"))
    assert len(pvd) == 1
    # the last snapshot of each part (one part, or the cells and the particles of a hybrid)
    last = {}
    for f in sorted((run / "snapshots").glob("*.vtu")):
        last[f.stem.rsplit("_", 1)[0]] = f
    rho = []
    for f in last.values():
        m = meshio.read(f)
        data = {**m.point_data, **{k: v[0] for k, v in m.cell_data.items()}}
        assert "density" in data and data["velocity"].shape[1] == 3
        keep = slice(None)
        if len(last) > 1 and "frozen" in data:  # a hybrid's fields are its cells and fluid particles
            keep = np.asarray(data["frozen"]) == 0
        rho.append(np.asarray(data["density"])[keep])
    rho = np.concatenate(rho)
    n = len(r.fields["density"])
    assert rho.shape[0] == n
    assert math.isclose(float(np.sum(rho)), float(np.sum(r.fields["density"])), rel_tol=1e-12)


@pytest.mark.parametrize("path", ALL_CASES, ids=lambda p: p.stem)
def test_a_resolved_case_resolves_to_itself(path):
    """load_case accepts the dict it returns (run_case(load_case(...)) works) and changes
    nothing in it."""
    from hybrid.io.case import load_case

    case = load_case(path)
    assert load_case(case) == case


def test_initial_exact_false_scores_no_error(tmp_path):
    """initial.exact = false (a uniform stream past an obstacle): the run reports no L1 error
    against the initial condition's exact solution; the same case with it true does."""
    from hybrid.errors import CaseError
    from hybrid.run import exact_fields
    from hybrid.io.case import load_case

    case = CASES / "step_mach3_fv.toml"
    assert load_case(case)["initial"]["exact"] is False
    off = run_case(case, write=False, max_steps=2)
    on = run_case(case, write=False, max_steps=2, overrides={"initial.exact": True})
    assert off.errors == {} and exact_fields(off.case) is None
    assert set(on.errors) >= {"density", "pressure"} and on.errors["density"] > 0.0
    with pytest.raises(CaseError, match="initial: 'exact' must be true/false, got 3"):
        load_case(case, {"initial.exact": 3})
