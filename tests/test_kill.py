"""Kill test: a run SIGKILLed at random moments never leaves a truncated VTU / PVD / HDF5 / CSV,
and restarting from its last checkpoint (or from scratch, if it had none yet) each time ends
in the same final state, history and snapshots as an uninterrupted run.

The default suite kills KILLS (20) times, about 30 s of kills.
"""
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from conftest import CASES, ROOT
from hybrid.io.checkpoint import read_checkpoint
from hybrid.io.output import read_collection, read_history, read_snapshots, read_vtu

KILLS = 20
#: each kill lands DELAY seconds after its run started (uniform; ~1.3 s of each go to
#: starting Python and loading the kernels, so a run advances ~0.3 s between kills)
DELAY = (0.3, 2.2)
#: about 8200 steps of ~2 ms with the output (the 1D kernel, one thread), a snapshot every
#: ~400 steps and a checkpoint every 20: an uninterrupted run (~18 s here) outlasts what the
#: killed runs advance in all (~20 x 0.3 s), so that every kill lands on a live process
SETTINGS = ["mesh.cells=[15000]", "output.snapshots=20", "output.checkpoint_steps=20",
            "output.checkpoint_seconds=0"]


def hybrid_run(args):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen([sys.executable, "-m", "hybrid.cli", "run", *map(str, args),
                             "--no-progress"], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)


def command(out):
    sets = [a for s in SETTINGS for a in ("--set", s)]
    if (out / "checkpoint.h5").exists():
        return ["--restart", out / "checkpoint.h5"]
    return [CASES / "sod_fv.toml", "--out", out, *sets]


def assert_complete(out: Path):
    """Every file the run lists or names is whole (temporary .*.tmp files may be left)."""
    if not out.exists():
        return
    if list(out.glob("*.pvd")):
        for e in read_collection(out):
            read_vtu(e.path)  # parses the XML and inflates every array
    for p in (out / "snapshots").glob("*.vtu") if (out / "snapshots").exists() else []:
        read_vtu(p)
    if (out / "checkpoint.h5").exists():
        read_checkpoint(out)
    if (out / "history.csv").exists():
        text = (out / "history.csv").read_text()
        assert text.endswith("\n"), "torn last history row"
        rows = [ln.split(",") for ln in text.splitlines()]
        assert len({len(r) for r in rows}) == 1
        steps = [int(r[0]) for r in rows[1:]]
        assert steps == list(range(len(steps)))


def killed_and_restarted(tmp_path, kills, seed):
    rng = random.Random(seed)
    out = tmp_path / "killed"
    hits = restarts = 0
    leftovers = set()
    t0 = time.perf_counter()
    for _ in range(kills):
        restarts += (out / "checkpoint.h5").exists()
        p = hybrid_run(command(out))
        time.sleep(rng.uniform(*DELAY))
        p.send_signal(signal.SIGKILL)
        p.wait()
        hits += p.returncode == -signal.SIGKILL
        assert_complete(out)
        if out.exists():  # kills during a write leave a temporary file (the next run removes it)
            leftovers |= {p.name.split(".")[1] + "." + p.name.split(".")[2]
                          for p in out.rglob(".*.tmp*")}
    print(f"{kills} kills in {time.perf_counter() - t0:.1f} s, {restarts} restarts from a "
          f"checkpoint, kills during the writing of: {', '.join(sorted(leftovers))}")
    p = hybrid_run(command(out))
    _, err = p.communicate(timeout=600)
    assert p.returncode == 0, err.decode()
    return out, hits


def run_kill_test(tmp_path, kills, seed):
    ref = tmp_path / "ref"
    p = hybrid_run([CASES / "sod_fv.toml", "--out", ref,
                    *[a for s in SETTINGS for a in ("--set", s)]])
    assert p.wait(timeout=600) == 0, p.stderr.read().decode()
    out, hits = killed_and_restarted(tmp_path, kills, seed)
    assert hits == kills  # every kill hit a live process
    names, rows = read_history(ref)
    names2, rows2 = read_history(out)
    assert names == names2 and np.array_equal(rows, rows2)
    a, b = read_snapshots(ref), read_snapshots(out)
    assert [t for t, _ in a] == [t for t, _ in b]
    for (_, pa), (_, pb) in zip(a, b):
        sa, sb = read_vtu(pa), read_vtu(pb)
        for k, v in sa.cell_data.items():
            assert np.array_equal(v, sb.cell_data[k]), (pa.name, k)
    ca, cb = read_checkpoint(ref), read_checkpoint(out)
    assert ca.step == cb.step and np.array_equal(ca.state["wU"], cb.state["wU"])
    assert np.array_equal(ca.dt, cb.dt)


def test_killed_runs_restart_to_the_same_result(tmp_path):
    run_kill_test(tmp_path, KILLS, seed=2)
