"""MPI runs (``mpiexec -n K hybrid run``) give the serial answer: every field bit for bit on
2 and 3 ranks (and on 4 and 8 oversubscribed ranks), conservation to round-off across ranks,
restart from any rank count to any other, one PVTU of per-rank pieces per snapshot, one-line
errors (and an error on one rank ends all ranks, no hang).

Needs the extra ``pip install ".[mpi]"`` (mpi4py, the Open MPI wheel, pymetis); without it
the module is skipped (``.ci/run`` installs it and runs this module after the default suite).
"""
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import CASES
from hybrid.io.checkpoint import read_checkpoint
from hybrid.io.output import read_collection, read_snapshots, read_vtu
from hybrid.run import drift_scale

pytest.importorskip("mpi4py", reason="the MPI extra is not installed: pip install \".[mpi]\"")
pytest.importorskip("pymetis", reason="the MPI extra is not installed: pip install \".[mpi]\"")
if shutil.which("mpiexec") is None:
    pytest.skip("no mpiexec on PATH (pip install \".[mpi]\" brings Open MPI's)",
                allow_module_level=True)

#: the Open MPI wheel refuses root without --allow-run-as-root; 2-core machines need
#: --oversubscribe for more ranks than cores
LAUNCH = ["mpiexec", *(["--allow-run-as-root"] if os.geteuid() == 0 else []), "--oversubscribe"]

#: (case, overrides): triangles from gmsh with walls and open ends (MUSCL-Hancock, adaptive
#: flux); periodic triangles (SSP-RK3, Venkatakrishnan); quads with characteristic far
#: fields and characteristic limiting; tetrahedra (3D Sod)
MESH_CASES = {
    "sod_tri": ("sod_fv_2d.toml", ["time.max_steps=120"]),
    "vortex_periodic": ("isentropic_vortex_fv.toml", ["time.max_steps=40"]),
    "channel_quads": ("channel_subsonic_fv.toml", ["time.max_steps=40", "mesh.element=quad",
                                                   "scheme.variables=characteristic"]),
    "sod_tets_3d": ("sod_fv_3d.toml", ["time.max_steps=12"]),
    # particles: Eulerian SPH-ALE (fixed particles), Lagrangian (particles migrate between
    # ranks), regularized transport with shifting (Kelvin-Helmholtz)
    "sedov_particles": ("sedov_sph_ale_2d.toml", ["time.max_steps=15"]),
    "sedov_lagrangian": ("sedov_sph_ale_2d.toml", ["time.max_steps=25",
                                                   "scheme.transport=lagrangian"]),
    "kh_particles": ("kelvin_helmholtz_sph_ale.toml", ["time.max_steps=40"]),
    # ghost walls on every side of a closed box, Lagrangian particles (no periodic axis)
    "box_walls": ("closed_box_sph_ale_2d.toml", ["time.max_steps=40"]),
    # open sides with moving particles: 1D Noh (an inflow creating particles, a wall), 2D
    # Sod (Lagrangian, frozen ends), constant h
    "noh_created": ("noh_sph_ale.toml", ["time.max_steps=200", "particles.smoothing=constant"]),
    "sod_2d_open": ("sod_sph_ale_2d.toml", ["time.max_steps=60", "particles.smoothing=constant"]),
    # hybrid: cells shared by ranks, the particle region whole on each; the vortex across
    # two interfaces (one through the periodic x axis) with SSP-RK2 and MUSCL-Hancock, and
    # 3D Sod across a tetrahedra / particle interface
    "vortex_hybrid": ("vortex_hybrid_2d.toml", ["time.max_steps=30"]),
    "vortex_hybrid_hancock": ("vortex_hybrid_2d.toml", ["time.max_steps=30",
                                                        "time.integrator=hancock"]),
    "sod_hybrid_3d": ("sod_hybrid_3d.toml", ["time.max_steps=10"]),
}
PARTICLE_CASES = ("sedov_particles", "sedov_lagrangian", "kh_particles", "box_walls",
                  "noh_created", "sod_2d_open")
HYBRID_CASES = ("vortex_hybrid", "vortex_hybrid_hancock", "sod_hybrid_3d")


def hybrid_run(ranks, args, cwd, timeout=300):
    """``hybrid run ARGS`` on ``ranks`` MPI ranks (0: without mpiexec); the process, done."""
    cmd = [sys.executable, "-m", "hybrid.cli", "run", "--no-progress", *args]
    if ranks:
        cmd = [*LAUNCH, "-n", str(ranks), *cmd]
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout)


def case_args(name, out):
    case, sets = MESH_CASES[name]
    return [str(CASES / case), "--out", str(out), *(a for s in sets for a in ("--set", s))]


def assert_bitwise(a, b):
    """Two checkpoints hold the same cells or particles (global ids; a hybrid run both)
    with the same w U (and positions, smoothing lengths, ...), bit for bit, after the same
    time steps; the outflow (a sum over ranks) agrees to round-off."""
    ca, cb = read_checkpoint(a), read_checkpoint(b)
    assert ca.step == cb.step and ca.time == cb.time
    assert np.array_equal(ca.dt, cb.dt)
    assert set(ca.gid) == set(cb.gid)
    for name in ca.gid:
        assert np.array_equal(ca.gid[name], cb.gid[name]), name
    for key, rows in ca.rows.items():
        if rows:
            assert np.array_equal(ca.state[key], cb.state[key]), key
    wU = np.concatenate([ca.state[k] for k in ("wU", "c.wU", "p.wU") if k in ca.state])
    scale = drift_scale(wU, wU.shape[1] - 2)  # the run summary's scale of each total
    assert np.all(np.abs(ca.state["outflow"] - cb.state["outflow"]) <= 1e-13 * scale)
    if "wall_impulse" in ca.state:  # per wall, booked by the rank of each image's source
        assert np.all(np.abs(ca.state["wall_impulse"] - cb.state["wall_impulse"]) <= 1e-13 * scale)


@pytest.fixture(scope="module")
def serial_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("serial")
    for name in MESH_CASES:
        p = hybrid_run(0, case_args(name, root / name), root)
        assert p.returncode == 4, p.stderr  # stopped at time.max_steps
    return root


#: (case, ranks) compared with the serial run: cells on 2 and 3 ranks; particles (one thread
#: per rank) on 2, 3 and 4; 4 and 8 oversubscribed ranks on this 2-core machine
SAME_AS_SERIAL = ([(n, k) for n in MESH_CASES if n not in PARTICLE_CASES + HYBRID_CASES
                   for k in (2, 3)]
                  + [("sedov_particles", 2), ("sedov_lagrangian", 3), ("kh_particles", 4),
                     ("box_walls", 3), ("noh_created", 3), ("sod_2d_open", 2)]
                  + [("vortex_hybrid", 2), ("vortex_hybrid", 3), ("vortex_hybrid_hancock", 3),
                     ("sod_hybrid_3d", 2)]
                  + [("vortex_periodic", 4), ("vortex_periodic", 8), ("kh_particles", 8)])


@pytest.mark.parametrize("name,ranks", SAME_AS_SERIAL)
def test_same_answer_as_serial(name, ranks, serial_runs, tmp_path):
    p = hybrid_run(ranks, case_args(name, tmp_path / "run"), tmp_path)
    assert p.returncode == 4, p.stderr
    assert p.stdout.count("conservation drift") == 1  # rank 0 reports, once
    assert_bitwise(serial_runs / name / "checkpoint.h5", tmp_path / "run" / "checkpoint.h5")
    drift = json.loads((tmp_path / "run" / "summary.json").read_text())["drift"]
    assert max(drift.values()) <= 1e-12, drift


@pytest.mark.parametrize("name,steps", [("kh_particles", (20, 30, 40)),
                                        ("vortex_hybrid", (15, 25, 30))])
def test_particles_restart_on_other_rank_counts(name, steps, serial_runs, tmp_path):
    """Kelvin-Helmholtz particles and the hybrid vortex (cells and particles): the first
    steps on 2 ranks, more on 3, the last on one process: the serial run bit for bit."""
    out = tmp_path / "run"
    for ranks, n, args in zip((2, 3, 0), steps, (case_args(name, out)[:3], ["--restart", str(out)],
                                                  ["--restart", str(out)])):
        p = hybrid_run(ranks, args + ["--set", f"time.max_steps={n}"], tmp_path)
        assert p.returncode == 4, p.stderr
    assert_bitwise(serial_runs / name / "checkpoint.h5", out / "checkpoint.h5")


def test_hybrid_snapshots_hold_each_cell_and_particle_once(serial_runs, tmp_path):
    """A hybrid run on 3 ranks writes two PVTUs per snapshot (cells, particles) of one piece
    per rank; together the pieces hold every cell and every particle once (by global id),
    with the serial snapshot's fields bit for bit."""
    p = hybrid_run(3, case_args("vortex_hybrid", tmp_path / "run"), tmp_path)
    assert p.returncode == 4, p.stderr
    snaps = {e.name: e.path for e in read_collection(tmp_path / "run")}
    serial = {e.name: e.path for e in read_collection(serial_runs / "vortex_hybrid")}
    assert set(snaps) == set(serial) == {"cells", "particles"}
    for part, key, where in (("cells", "global_id", "cell_data"), ("particles", "gid", "point_data")):
        s, s0 = read_vtu(snaps[part]), read_vtu(serial[part])
        data, data0 = getattr(s, where), getattr(s0, where)
        ids = data[key]
        n0 = next(iter(data0.values())).shape[0]
        assert np.array_equal(np.sort(ids), np.arange(n0)), part
        order = np.argsort(ids)
        for k, v in data0.items():
            assert np.array_equal(data[k][order], v), (part, k)


#: particle cases with the free-stream closure (solved across ranks: equal to serial to
#: round-off): Lagrangian Sedov; the subsonic channel (characteristic sides, the
#: nonreflecting outlet); the Mach 3 step (inflow, weak walls with the step's corner,
#: buffers created at the inlet); the Mach 3 cylinder (a curved weak wall)
ROUNDOFF_CASES = {
    "sedov_free_stream": ("sedov_sph_ale_2d.toml", ["time.max_steps=25",
                          "scheme.transport=lagrangian", "scheme.correction=free_stream"]),
    "channel_open_sides": ("channel_subsonic_sph_ale.toml", ["time.max_steps=20"]),
    "step_weak_walls": ("step_mach3_sph_ale.toml", ["time.max_steps=30"]),
    "cylinder_weak_wall": ("cylinder_mach3_sph_ale.toml", ["time.max_steps=30"]),
    # variable h: a particle at the edge of a rank's set lacks neighbours, asks for a wider
    # search, and the set's h are solved again from their last values (round-off)
    "sedov_variable_h": ("sedov_sph_ale_2d.toml", ["time.max_steps=20",
                         "scheme.transport=lagrangian", "particles.smoothing=variable"]),
    # Lagrangian particles through the open channel: created at the inlet and on the sides
    # of several ranks, their ids those of the serial run
    "channel_lagrangian": ("channel_subsonic_sph_ale.toml", ["time.max_steps=20",
                           "scheme.transport=lagrangian"]),
}


@pytest.mark.parametrize("name,ranks", [("sedov_free_stream", 2), ("sedov_free_stream", 3),
                                        ("channel_open_sides", 3), ("step_weak_walls", 3),
                                        ("cylinder_weak_wall", 2), ("sedov_variable_h", 2),
                                        ("channel_lagrangian", 4)])
def test_free_stream_closure_across_ranks(name, ranks, tmp_path):
    """The free-stream closure solved by one conjugate-gradient iteration across ranks
    (``hybrid.mpi.closure``): its dot products are sums over ranks, so the particles agree
    with the serial run to round-off, not bit for bit (variable h too: ROUNDOFF_CASES): every
    x, w U (and h) within 1e-12 of its
    column's largest magnitude, the same particles (global ids, buffers created at an inlet
    included), the same time steps to 1e-12; conservation to round-off."""
    case, sets = ROUNDOFF_CASES[name]
    runs = {}
    for k in (0, ranks):
        out = tmp_path / f"r{k}"
        args = [str(CASES / case), "--out", str(out), *(a for v in sets for a in ("--set", v))]
        p = hybrid_run(k, args, tmp_path)
        assert p.returncode == 4, p.stderr
        runs[k] = read_checkpoint(out / "checkpoint.h5")
        drift = json.loads((out / "summary.json").read_text())["drift"]
        assert max(drift.values()) <= 1e-12, drift
    a, b = runs[0], runs[ranks]
    assert a.step == b.step
    assert np.all(np.abs(a.dt - b.dt) <= 1e-12 * a.dt)
    assert np.array_equal(a.gid["points"], b.gid["points"])
    assert np.array_equal(a.state["kind"], b.state["kind"])
    dim = a.state["x"].shape[1]
    for key in ("x", "wU", "h"):
        scale = np.abs(a.state[key]).max(axis=0)
        if key == "wU":  # the momentum components share the largest momentum's magnitude
            scale[1:1 + dim] = np.linalg.norm(a.state[key][:, 1:1 + dim], axis=1).max()
        assert np.all(np.abs(a.state[key] - b.state[key]) <= 1e-12 * scale), key
    assert np.array_equal(a.state["counts"], b.state["counts"])  # created, removed


def test_gas_at_rest_in_a_curved_box_across_ranks(tmp_path):
    """Disordered particles at rest in a curved container with weak walls, on 2 ranks: the
    closure across ranks keeps the gas at rest to round-off (L1 against the rest state)."""
    p = hybrid_run(2, [str(CASES / "rest_curved_box_sph_ale_2d.toml"), "--out",
                       str(tmp_path / "run"), "--set", "time.max_steps=20"], tmp_path)
    assert p.returncode == 4, p.stderr
    errors = json.loads((tmp_path / "run" / "summary.json").read_text())["l1_errors"]
    assert max(errors.values()) <= 1e-12, errors


def test_particles_rebalance_as_they_move(tmp_path):
    """Kelvin-Helmholtz to t = 0.5 on 4 oversubscribed ranks: the shear carries particles
    across the ranks' boxes (migrations counted); the load imbalance, max / mean pair count
    over ranks after every step, stays <= 1.1; conservation to round-off."""
    args = [str(CASES / "kelvin_helmholtz_sph_ale.toml"), "--out", str(tmp_path / "run"),
            "--set", "time.t_end=0.5", "--set", "output.snapshots=1"]
    p = hybrid_run(4, args, tmp_path)
    assert p.returncode == 0, p.stderr
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    d = summary["diagnostics"]
    assert d["ranks"] == 4 and d["migrated"] > 1000, d
    assert d["max_imbalance"] <= 1.1, d
    assert max(summary["drift"].values()) <= 1e-12, summary["drift"]


def test_conservation_over_many_steps_across_ranks(tmp_path):
    """Periodic vortex, 400 steps on 3 ranks: mass, momentum and energy to round-off."""
    args = [str(CASES / "isentropic_vortex_fv.toml"), "--out", str(tmp_path / "run"),
            "--set", "time.max_steps=400", "--set", "output.snapshots=1"]
    p = hybrid_run(3, args, tmp_path)
    assert p.returncode == 4, p.stderr
    drift = json.loads((tmp_path / "run" / "summary.json").read_text())["drift"]
    assert max(drift.values()) <= 1e-12, drift


def test_restart_on_other_rank_counts(serial_runs, tmp_path):
    """60 steps on 2 ranks, 30 more on 3, the last 30 on one process: the serial 120 steps."""
    out = tmp_path / "run"
    steps = lambda n: ["--set", f"time.max_steps={n}"]  # noqa: E731
    p = hybrid_run(2, case_args("sod_tri", out)[:3] + steps(60), tmp_path)
    assert p.returncode == 4, p.stderr
    p = hybrid_run(3, ["--restart", str(out)] + steps(90), tmp_path)
    assert p.returncode == 4, p.stderr
    p = hybrid_run(0, ["--restart", str(out)] + steps(120), tmp_path)
    assert p.returncode == 4, p.stderr
    assert_bitwise(serial_runs / "sod_tri" / "checkpoint.h5", out / "checkpoint.h5")
    # the serial run can go on on 2 ranks as well
    again = tmp_path / "again"
    shutil.copytree(serial_runs / "sod_tri", again)
    p = hybrid_run(2, ["--restart", str(again)] + steps(130), tmp_path)
    p0 = hybrid_run(0, case_args("sod_tri", tmp_path / "s130")[:3] + steps(130), tmp_path)
    assert p.returncode == 4 and p0.returncode == 4, p.stderr + p0.stderr
    assert_bitwise(tmp_path / "s130" / "checkpoint.h5", again / "checkpoint.h5")


def test_snapshots_are_pvtu_of_rank_pieces(serial_runs, tmp_path):
    """Every snapshot is a PVTU naming one piece per rank; VTK reads it as the whole mesh,
    and its fields, put in global-id order, are the serial snapshot's bit for bit."""
    pv = pytest.importorskip("pyvista")
    p = hybrid_run(3, case_args("sod_tri", tmp_path / "run"), tmp_path)
    assert p.returncode == 4, p.stderr
    snaps = read_snapshots(tmp_path / "run")
    serial = read_snapshots(serial_runs / "sod_tri")
    assert [t for t, _ in snaps] == [t for t, _ in serial]
    last = snaps[-1][1]
    assert last.suffix == ".pvtu"
    assert sorted(q.name for q in last.parent.glob(last.stem + ".r*.vtu")) == [
        f"{last.stem}.r{q:05d}.vtu" for q in range(3)]
    grid = pv.read(last)
    s0 = read_vtu(serial[-1][1])
    assert grid.n_cells == s0.cell_data["density"].shape[0]
    s = read_vtu(last)
    order = np.argsort(s.cell_data["global_id"])
    for k, v in s0.cell_data.items():
        assert np.array_equal(s.cell_data[k][order], v), k
    assert len(read_collection(tmp_path / "run")) == len(snaps)


def test_bad_input_is_one_line_once(tmp_path):
    p = hybrid_run(2, [str(CASES / "sod_fv_2d.toml"), "--set", "scheme.limiter=nonsense",
                       "--out", str(tmp_path / "a")], tmp_path)
    assert p.returncode == 2
    lines = [ln for ln in p.stderr.splitlines() if ln.startswith("hybrid: error:")]
    assert len(lines) == 1 and "nonsense" in lines[0], p.stderr
    assert "Traceback" not in p.stderr


def test_bench_breakdown(tmp_path):
    """``hybrid bench --mpi`` on 2 ranks: per-rank compute / halo / wait / other, the
    2-rank speed-up and the model (timings are reported, not asserted: only that every
    rank reports its parts and that the halo volume is that of its halo cells)."""
    cmd = [*LAUNCH, "-n", "2", sys.executable, "-m", "hybrid.cli", "bench", "--mpi",
           "--size", "small", "--repeats", "1"]
    p = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    rows = [dict(kv.split("=") for kv in ln.split()) for ln in p.stdout.splitlines()
            if ln.startswith("rank=")]
    assert [r["rank"] for r in rows] == ["0", "1"]
    for r in rows:
        assert all(float(r[k]) >= 0.0 for k in ("compute", "halo", "wait", "step"))
        # every halo cell arrives once per exchange with its 4 float64 of w U
        assert float(r["bytes_per_exchange"]) == 32 * int(r["halo_cells"])
    assert "speedup=" in p.stdout and "cluster_efficiency=" in p.stdout


@pytest.mark.parametrize("case", ["sod_sph.toml", "sod_hybrid.toml", "sod_fv.toml"])
def test_unsupported_cases_say_they_run_serially(case, tmp_path):
    """Classical SPH, 1D meshes (FV and hybrid): one line."""
    p = hybrid_run(2, [str(CASES / case), "--out", str(tmp_path / "a")], tmp_path)
    assert p.returncode == 2
    lines = [ln for ln in p.stderr.splitlines() if ln.startswith("hybrid: error:")]
    assert len(lines) == 1 and ("MPI" in lines[0] or "mpiexec" in lines[0]), p.stderr


def test_guard_names_the_serial_cell(tmp_path):
    """A fixed dt far too large: on 2 ranks the guard stops after the same step as the serial
    run, naming the same cell, position and value, once (exit 3), and the offending state is
    a PVTU of both pieces."""
    args = lambda out: [str(CASES / "sod_fv_2d.toml"), "--out", str(tmp_path / out),  # noqa: E731
                        "--set", "time.dt=0.01"]
    p1, p2 = hybrid_run(0, args("serial"), tmp_path), hybrid_run(2, args("mpi"), tmp_path)
    assert p1.returncode == p2.returncode == 3, p2.stderr
    line = lambda p: [ln for ln in p.stderr.splitlines() if ln.startswith("hybrid: error:")]  # noqa: E731
    assert len(line(p2)) == 1
    assert line(p2)[0].split(";")[0] == line(p1)[0].split(";")[0]  # time, step, cell, value
    pvtu = tmp_path / "mpi" / "unphysical_00001.pvtu"
    assert pvtu.exists() and len(list(pvtu.parent.glob("unphysical_00001.r*.vtu"))) == 2


def test_error_on_one_rank_ends_all(tmp_path):
    """Rank 1 cannot write its piece of the third snapshot (a folder is in the way): it
    says so in one line and MPI_Abort ends every rank (exit code 2), no hang."""
    out = tmp_path / "run"
    cmd = [*LAUNCH, "-n", "2", sys.executable, "-m", "hybrid.cli", "run", "--no-progress",
           str(CASES / "sod_fv_2d.toml"), "--out", str(out), "--set", "output.snapshots=40",
           "--set", "time.t_end=0.4"]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    blocked = out / "snapshots" / "run_00003.r00001.vtu"
    deadline = time.monotonic() + 120
    while not (out / "snapshots" / "run_00000.pvtu").exists():
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.05)
    blocked.mkdir()
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 2, err
    # read from "hybrid: error:" on: Open MPI's forwarding of rank 1's stderr, interleaved with
    # its own MPI_Abort notice, can put a space or a stray byte before the line (seen in CI)
    lines = [ln[ln.index("hybrid: error:"):] for ln in err.splitlines() if "hybrid: error:" in ln]
    assert len(lines) == 1 and "snapshots/run_00003.r00001.vtu' Is a directory" in lines[0], err


def test_sigterm_stops_every_rank_with_a_checkpoint(tmp_path):
    """SIGTERM to one rank only (as a batch system signals the processes; mpiexec itself
    would kill the job): every rank stops after the same step, the checkpoint is written
    collectively, exit code 4; the restart on 3 ranks goes on."""
    out = tmp_path / "run"
    cmd = [*LAUNCH, "-n", "2", sys.executable, "-m", "hybrid.cli", "run", "--no-progress",
           str(CASES / "sod_fv_2d.toml"), "--out", str(out), "--set", "time.t_end=2.0"]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.monotonic() + 120
    while not ((out / "history.csv").exists() and
               (out / "history.csv").read_text().count("\n") > 20):
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.05)
    ranks = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True,
                           text=True).stdout.split()
    assert len(ranks) == 2
    os.kill(int(max(ranks, key=int)), signal.SIGTERM)
    stdout, err = proc.communicate(timeout=120)
    assert proc.returncode == 4, err
    assert "SIGTERM" in stdout or "another MPI rank" in stdout
    ck = read_checkpoint(out / "checkpoint.h5")
    assert 0.0 < ck.time < 2.0 and ck.state["wU"].shape[0] == 9372
    p = hybrid_run(3, ["--restart", str(out), "--set", f"time.max_steps={ck.step + 5}"], tmp_path)
    assert p.returncode == 4 and read_checkpoint(out / "checkpoint.h5").step == ck.step + 5
