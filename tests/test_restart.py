"""Checkpoint / restart: N steps + checkpoint + restart + N steps is bitwise 2N steps."""
import json

import h5py
import numpy as np
import pytest

from conftest import CASES
from hybrid.cli import main
from hybrid.errors import CaseError
from hybrid.io.checkpoint import CheckpointError, read_checkpoint
from hybrid.io.output import read_collection, read_history, read_snapshots, read_vtu
from hybrid.io.case import load_case
from hybrid.run import build, run_case

#: 2D Lagrangian SPH-ALE Sod on a 60 x 16 lattice (periodic in y): the particles move and
#: the reused pair candidates are rebuilt several times within the first 20 steps
SPH_ALE_2D = {"particles.count": [60, 16], "particles.bounds": [[0.0, 1.0], [0.0, 0.25]],
              "particles.smoothing": "constant", "output.snapshots": 3}


def restarted(case, overrides, tmp_path, n, threads=None):
    """(2n steps in one run, n steps + checkpoint + restart + n steps), both written."""
    full = run_case(case, overrides, out_dir=tmp_path / "full", max_steps=2 * n, threads=threads)
    half = run_case(case, overrides, out_dir=tmp_path / "half", max_steps=n, threads=threads)
    assert half.steps == n and half.stopped.startswith("step limit")
    again = run_case(None, restart=tmp_path / "half" / "checkpoint.h5", max_steps=2 * n,
                     threads=threads)
    return full, half, again


def assert_same_run(full, again, tmp_path):
    assert again.steps == full.steps and again.time == full.time
    assert set(again.state) == set(full.state)
    for k in full.state:
        assert np.array_equal(np.asarray(again.state[k]), np.asarray(full.state[k])), k
    # the history continues bit for bit (one row per step, none lost or doubled)
    names, rows = read_history(tmp_path / "full")
    names2, rows2 = read_history(tmp_path / "half")
    assert names == names2 and np.array_equal(rows, rows2)
    # and the final snapshots hold the same fields, in every part (a hybrid has two)
    parts = {e.name for e in read_collection(tmp_path / "full")}
    assert parts == {e.name for e in read_collection(tmp_path / "half")}
    for part in parts:
        last = read_vtu(read_snapshots(tmp_path / "full", part)[-1][1])
        last2 = read_vtu(read_snapshots(tmp_path / "half", part)[-1][1])
        for k, v in {**last.cell_data, **last.point_data}.items():
            assert np.array_equal(v, {**last2.cell_data, **last2.point_data}[k]), (part, k)


def test_fv_restart_is_bitwise(tmp_path):
    full, half, again = restarted(CASES / "sod_fv.toml", {"mesh.cells": [100]}, tmp_path, 20)
    assert_same_run(full, again, tmp_path)


def test_fv_restart_through_a_nonreflecting_outlet_is_bitwise(tmp_path):
    """The outlet's incoming-wave increments come from the state each stage (none stored):
    a vortex crossing it restarts bit for bit."""
    over = {"mesh.cells": [24, 24], "initial.center": [9.5, 5.0], "output.snapshots": 2}
    full, half, again = restarted(CASES / "channel_subsonic_fv.toml", over, tmp_path, 10)
    assert_same_run(full, again, tmp_path)


def test_fv_2d_restart_is_bitwise_on_2_threads(tmp_path):
    full, half, again = restarted(CASES / "sod_fv_2d.toml", {"output.snapshots": 4}, tmp_path,
                                  10, threads=2)
    assert_same_run(full, again, tmp_path)


@pytest.mark.parametrize("smoothing", ["constant", "variable"])
def test_sph_ale_2d_lagrangian_restart_is_bitwise_on_2_threads(tmp_path, smoothing):
    o = {**SPH_ALE_2D, "particles.smoothing": smoothing}
    full, half, again = restarted(CASES / "sod_sph_ale_2d.toml", o, tmp_path, 20, threads=2)
    sch = half.scheme
    x0 = build(load_case(CASES / "sod_sph_ale_2d.toml", o))[2]["x"]
    moved = np.abs(half.state["x"] - x0).max()
    assert moved > 0.1 / 60  # the particles moved a tenth of the spacing and more
    if smoothing == "constant":  # the candidates were rebuilt since the start
        assert sch._pairs.n_builds >= 2
    assert_same_run(full, again, tmp_path)
    ck = read_checkpoint(tmp_path / "half" / "checkpoint.h5")
    assert np.array_equal(ck.gid["points"], np.arange(full.state["x"].shape[0]))


def uniform_channel():
    """A uniform flow through a 2D channel (periodic in y) entering at x = 0 (inflow) and leaving
    at x = 1: Lagrangian particles are created at the inlet and removed past the outlet."""
    import tomllib

    with open(CASES / "sod_sph_ale_2d.toml", "rb") as f:
        case = tomllib.load(f)
    case.update(name="channel", initial={"type": "uniform", "rho": 1.0, "velocity": [2.0, 0.0],
                                         "p": 1.0},
                boundary={"xmin": {"type": "inflow", "rho": 1.0, "velocity": [2.0, 0.0], "p": 1.0},
                          "xmax": "transmissive", "ymin": "periodic", "ymax": "periodic"})
    case["particles"].update(count=[24, 8], bounds=[[0.0, 1.0], [0.0, 0.34]],
                             smoothing="constant", periodic=[])
    case["output"] = {"snapshots": 3}
    case["time"]["t_end"] = 1.0
    return case


def test_sph_ale_restart_with_particles_created_and_removed(tmp_path):
    full, half, again = restarted(uniform_channel(), {}, tmp_path, 30, threads=2)
    created, removed = half.state["counts"]
    assert created > 0 and removed > 0  # before the checkpoint
    assert_same_run(full, again, tmp_path)
    ck = read_checkpoint(tmp_path / "half")
    assert np.array_equal(ck.gid["points"], again.state["gid"])  # rows keyed on global ids
    assert ck.state["next_gid"][0] > ck.gid["points"].max()


def test_sph_ale_restart_with_ghost_walls(tmp_path):
    o = {"particles.count": [16, 16], "output.snapshots": 3, "time.max_steps": 100000}
    full, half, again = restarted(CASES / "closed_box_sph_ale_2d.toml", o, tmp_path, 15, threads=2)
    assert half.scheme._cfg.images > 0  # mirror images across the walls
    assert_same_run(full, again, tmp_path)


def test_classical_sph_restart_is_bitwise(tmp_path):
    full, half, again = restarted(CASES / "sod_sph.toml", {"particles.count": [200]}, tmp_path, 15)
    assert_same_run(full, again, tmp_path)


def test_hybrid_sod_restart_is_bitwise(tmp_path):
    """Cells and particles (buffers included) restart bit for bit: the rows of each region
    keyed on its own global ids, the equal-sized regions told apart."""
    o = {"mesh.cells": [200], "particles.count": [200], "output.snapshots": 3}
    full, half, again = restarted(CASES / "sod_hybrid.toml", o, tmp_path, 10)
    assert_same_run(full, again, tmp_path)
    ck = read_checkpoint(tmp_path / "half")
    n_cells, n_parts = full.state["c.wU"].shape[0], full.state["p.wU"].shape[0]
    assert ck.rows["c.wU"] == "cells" and ck.rows["p.wU"] == "particles"
    assert ck.rows["outflow"] == ck.rows["c.outflow"] == ck.rows["p.outflow"] == ""
    assert np.array_equal(ck.gid["cells"], np.arange(n_cells))
    assert np.array_equal(ck.gid["particles"], again.state["p.gid"]) and n_parts > 100


def test_hybrid_2d_restart_is_bitwise_on_2_threads(tmp_path):
    full, half, again = restarted(CASES / "vortex_hybrid_2d.toml", {"output.snapshots": 3},
                                  tmp_path, 10, threads=2)
    assert_same_run(full, again, tmp_path)


def test_restart_with_a_new_t_end_goes_on_from_the_checkpoint(tmp_path):
    o = {"mesh.cells": [60], "time.t_end": 0.05}
    first = run_case(CASES / "sod_fv.toml", o, out_dir=tmp_path / "r")
    assert not first.stopped
    ck = read_checkpoint(tmp_path / "r")
    assert ck.time == first.time and ck.step == first.steps and ck.dt.size == first.steps
    more = run_case(None, {"time.t_end": 0.1}, restart=tmp_path / "r")
    assert not more.stopped and abs(more.time - 0.1) < 1e-15 and more.steps > first.steps
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["steps"] == more.steps
    _, rows = read_history(tmp_path / "r")
    assert np.array_equal(rows[:, 0], np.arange(more.steps + 1))  # one row per step, in order


def test_restart_refuses_changes_outside_time_and_output(tmp_path):
    run_case(CASES / "sod_fv.toml", {"mesh.cells": [40], "time.t_end": 0.02}, out_dir=tmp_path)
    with pytest.raises(CaseError, match="restart can change only time"):
        run_case(None, {"scheme.flux": "hll"}, restart=tmp_path)
    with pytest.raises(CaseError, match="before the checkpoint"):
        run_case(None, {"time.t_end": 0.01}, restart=tmp_path)


def test_bad_checkpoints_are_one_line_errors(tmp_path, capsys):
    run_case(CASES / "sod_fv.toml", {"mesh.cells": [40], "time.t_end": 0.02}, out_dir=tmp_path / "r")
    good = (tmp_path / "r" / "checkpoint.h5").read_bytes()
    truncated = tmp_path / "truncated.h5"
    truncated.write_bytes(good[: len(good) // 2])
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["x"] = np.zeros(3)
    future = tmp_path / "future.h5"
    future.write_bytes(good)
    with h5py.File(future, "a") as f:
        f.attrs["format_version"] = 99
    for path, words in [(truncated, "not readable"), (other, "not a hybrid checkpoint"),
                        (future, "format version 99"), (tmp_path / "none.h5", "does not exist")]:
        with pytest.raises(CheckpointError, match=words):
            read_checkpoint(path)
        code = main(["run", "--restart", str(path), "--no-progress"])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and err[0].startswith("hybrid: error:"), err


def test_cli_restart_and_stop_codes(tmp_path, capsys):
    out = tmp_path / "r"
    code = main(["run", str(CASES / "sod_fv.toml"), "--out", str(out), "--no-progress",
                 "--set", "mesh.cells=[50]", "--set", "time.max_steps=5"])
    captured = capsys.readouterr()
    assert code == 4 and "STOPPED before t_end" in captured.out
    assert "--restart" in captured.err and "max_steps = 5" in captured.err
    code = main(["run", "--restart", str(out / "checkpoint.h5"), "--no-progress",
                 "--set", "time.max_steps=10000000"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert json.loads((out / "summary.json").read_text())["stopped"] == ""
