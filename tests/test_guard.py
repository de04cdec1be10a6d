"""The unphysical-state guard, the first-order fallback, safe stops and reproducibility."""
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import CASES, ROOT
from hybrid.cli import main
from hybrid.errors import UnphysicalState
from hybrid.io.checkpoint import read_checkpoint
from hybrid.io.output import read_snapshots, read_vtu
from hybrid.run import build, run_case
from hybrid.io.case import load_case

SOD = {"mesh.cells": [100]}


def test_unphysical_names_the_first_bad_cell_and_its_position():
    case = load_case(CASES / "sod_fv.toml", SOD)
    _, scheme, state, _ = build(case)
    assert scheme.unphysical(state) is None
    x = scheme.points(state)
    bad = {k: np.array(v) for k, v in state.items()}
    bad["wU"][37, 2] = -1.0  # negative total energy: negative pressure in cell 37
    bad["wU"][80, 0] = -1.0  # a later cell with a negative density is not the first
    v = scheme.unphysical(bad)
    assert (v.region, v.index, v.what) == ("cell", 37, "pressure") and v.value < 0
    assert np.array_equal(v.position, x[37])
    bad["wU"][12, 1] = np.nan
    v = scheme.unphysical(bad)
    assert (v.index, v.what) == (12, "a non-finite wU") and np.isnan(v.value)


def test_particle_guard_checks_positions_first():
    case = load_case(CASES / "sod_sph_ale.toml", {"particles.count": [100]})
    _, scheme, state, _ = build(case)
    bad = dict(state, x=np.array(state["x"]))
    bad["x"][5, 0] = np.inf
    v = scheme.unphysical(bad)
    assert (v.region, v.index, v.what) == ("particle", 5, "a non-finite x")


def test_hybrid_guard_names_the_region_and_its_own_index():
    case = load_case(CASES / "sod_hybrid.toml", {"mesh.cells": [100], "particles.count": [100]})
    _, scheme, state, _ = build(case)
    assert scheme.unphysical(state) is None
    bad = {k: np.array(v) if isinstance(v, np.ndarray) else v for k, v in state.items()}
    bad["p.wU"][7, 2] = -1.0  # a particle with a negative energy
    v = scheme.unphysical(bad)
    assert (v.region, v.index, v.what) == ("particle", 7, "pressure")
    assert np.array_equal(v.position, state["p.x"][7])
    bad["p.x"][3, 0] = np.nan  # non-finite entries come first, before any state is formed
    v = scheme.unphysical(bad)
    assert (v.region, v.index, v.what) == ("particle", 3, "a non-finite x")
    bad["c.wU"][20, 0] = -1.0  # then the cells come first
    v = scheme.unphysical(bad)
    assert (v.region, v.index, v.what) == ("cell", 20, "density")
    cells = {k[2:]: v for k, v in state.items() if k.startswith("c.")}
    assert np.array_equal(v.position, scheme.cells.points(cells)[20])


def test_hybrid_blow_up_stops_with_the_guard(tmp_path, capsys):
    out = tmp_path / "blow"
    code = main(["run", str(CASES / "sod_hybrid.toml"), "--out", str(out), "--no-progress",
                 "--set", "mesh.cells=[100]", "--set", "particles.count=[100]",
                 "--set", "time.check_cfl=false", "--set", "time.dt=0.05"])
    err = [ln for ln in capsys.readouterr().err.splitlines() if not ln.startswith("hybrid: comp")]
    assert code == 3 and len(err) == 1 and err[0].startswith("hybrid: error: unphysical state"), err
    m = re.search(r"\(step (\d+)\): (cell|particle) (\d+) at x", err[0])
    assert m and "try a smaller time.dt" in err[0], err[0]
    step = int(m.group(1))
    assert read_checkpoint(out).step == step - 1  # the last good state
    for part in ("cells", "particles"):  # and the offending one, both regions
        assert read_vtu(out / f"unphysical_{part}_{step:05d}.vtu").field_data["step"] == step


def test_particles_with_non_finite_positions_stop_with_the_guard(tmp_path, capsys):
    """A near-vacuum left state blows particles to x = nan in the first step; the offending
    state cannot be written (no neighbours for nan), yet the run stops with the guard's one
    line and keeps the last good state (found by the fuzz test: it raised from the k-d tree)."""
    out = tmp_path / "nan"
    code = main(["run", str(CASES / "sod_sph_ale.toml"), "--out", str(out), "--no-progress",
                 "--set", "initial.left.rho=1e-06", "--set", "time.integrator='ssp_rk3'",
                 "--set", "time.max_steps=3"])
    err = [ln for ln in capsys.readouterr().err.splitlines() if not ln.startswith("hybrid: comp")]
    assert code == 3 and len(err) == 1, err
    assert re.search(r"\(step 1\): particle \d+ at x = \(nan\) has a non-finite x", err[0]), err[0]
    assert read_checkpoint(out).step == 0


@pytest.mark.parametrize("setting, key", [("time.dt=0.05", "time.dt"),
                                          ("time.cfl=5", "time.cfl")])
def test_blow_up_stops_with_the_guard_and_keeps_the_last_good_state(tmp_path, capsys, setting, key):
    out = tmp_path / "blow"
    code = main(["run", str(CASES / "sod_fv.toml"), "--out", str(out), "--no-progress",
                 "--set", "mesh.cells=[100]", "--set", "time.check_cfl=false", "--set", setting])
    err = [ln for ln in capsys.readouterr().err.splitlines() if not ln.startswith("hybrid: comp")]
    assert code == 3 and len(err) == 1 and err[0].startswith("hybrid: error: unphysical state")
    line = err[0]
    m = re.search(r"at t = (\S+) \(step (\d+)\): cell (\d+) at x = \((\S+)\) has (\w+)", line)
    assert m, line
    assert f"try a smaller {key}" in line
    step = int(m.group(2))
    # the last good state: the final snapshot and the checkpoint are of step - 1
    ck = read_checkpoint(out)
    assert ck.step == step - 1 and ck.dt.size == step - 1
    last = read_vtu(read_snapshots(out)[-1][1])
    assert last.field_data["step"] == step - 1
    assert np.all(last.cell_data["density"] > 0) and np.all(last.cell_data["pressure"] > 0)
    bad = read_vtu(out / f"unphysical_{step:05d}.vtu")  # and the offending one
    assert bad.field_data["step"] == step
    cell = int(m.group(3))
    W = np.stack([bad.cell_data[k] for k in ("density", "pressure")], axis=1)[cell]
    assert not (np.all(np.isfinite(W)) and np.all(W > 0))
    assert float(m.group(4)) == pytest.approx((cell + 0.5) / 100, abs=1e-6)  # its centroid


def test_time_step_floor_stops_the_run(tmp_path):
    with pytest.raises(UnphysicalState, match="time step collapsed.*time.dt_min"):
        run_case(CASES / "sod_fv.toml", {**SOD, "time.dt_min": 1.0}, out_dir=tmp_path)


@pytest.mark.parametrize("name, overrides", [
    ("sod_fv", SOD), ("sod_fv_2d", {}),
    ("sod_sph_ale", {"particles.count": [100]}),
])
def test_first_order_block_is_the_order_1_scheme(name, overrides):
    """Inside ``first_order()`` the rates are those of the same scheme built with order 1."""
    state = run_case(CASES / f"{name}.toml", overrides, write=False, max_steps=5).state
    _, s2, _, _ = build(load_case(CASES / f"{name}.toml", overrides))
    _, s1, _, _ = build(load_case(CASES / f"{name}.toml", {**overrides, "scheme.order": 1}))
    dt = 0.5 * s2.max_dt(state, 0.5)
    for s in (s1, s2):
        s.prepare_step(state, 0.0, dt)
    ref = s1.rhs(state, 0.0)
    with s2.first_order():
        low = s2.rhs(state, 0.0)
    high = s2.rhs(state, 0.0)
    assert np.array_equal(low["wU"], ref["wU"])
    assert not np.array_equal(high["wU"], ref["wU"])  # and order 2 is back after the block


def test_fallback_is_tried_before_the_guard_stops(tmp_path):
    with pytest.raises(UnphysicalState) as e:
        run_case(CASES / "sod_fv.toml", {**SOD, "time.dt": 0.05,
                                         "time.positivity_fallback": "first_order"},
                 out_dir=tmp_path)
    assert "positivity_fallback" not in str(e.value)  # the hint no longer suggests it


def test_sigterm_finishes_the_step_and_writes_a_checkpoint(tmp_path):
    out = tmp_path / "stop"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.Popen([sys.executable, "-m", "hybrid.cli", "run", str(CASES / "sod_fv.toml"),
                          "--out", str(out), "--no-progress", "--set", "mesh.cells=[4000]",
                          "--set", "time.t_end=10"], env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE)
    while not (out / "history.csv").exists() or (out / "history.csv").stat().st_size < 2000:
        time.sleep(0.2)  # running (past the first steps)
        assert p.poll() is None, p.stderr.read()
    p.send_signal(signal.SIGTERM)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == 4, stderr
    assert "SIGTERM received" in stderr.decode() and "--restart" in stderr.decode()
    ck = read_checkpoint(out)
    assert 0 < ck.time < 10
    last = read_vtu(read_snapshots(out)[-1][1])
    assert last.field_data["TimeValue"] == ck.time and last.field_data["step"] == ck.step


def test_max_wall_time_stops_cleanly(tmp_path):
    r = run_case(CASES / "sod_fv.toml", {"mesh.cells": [2000], "time.t_end": 10.0,
                                         "time.max_wall_time": 0.5}, out_dir=tmp_path)
    assert r.stopped.startswith("time.max_wall_time") and r.time < 10.0
    assert read_checkpoint(tmp_path).step == r.steps


@pytest.mark.parametrize("threads", [1, 2])
def test_same_case_twice_gives_identical_output(tmp_path, threads):
    o = {"particles.count": [60, 16], "particles.bounds": [[0.0, 1.0], [0.0, 0.25]],
         "particles.smoothing": "constant", "time.t_end": 0.02, "output.snapshots": 2}
    for k in "ab":
        run_case(CASES / "sod_sph_ale_2d.toml", o, out_dir=tmp_path / k / "run", threads=threads)
    a, b = tmp_path / "a" / "run", tmp_path / "b" / "run"
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    for f in files:
        if f.name in ("summary.json", "checkpoint.h5"):
            continue  # wall times; the HDF5 file's own metadata (compared below)
        assert (a / f).read_bytes() == (b / f).read_bytes(), f
    ca, cb = read_checkpoint(a), read_checkpoint(b)
    for k in ca.state:
        assert np.array_equal(ca.state[k], cb.state[k])
    for k in ca.scheme:
        assert np.array_equal(ca.scheme[k], cb.scheme[k]), k
