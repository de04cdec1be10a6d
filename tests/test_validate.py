"""hybrid validate: the threshold table is well formed, checks compare as they say, a run
writes its report and the command's exit code says whether every threshold was met."""
from pathlib import Path

import pytest

import hybrid
from hybrid import validate as V
from hybrid.cli import main

SOURCES = ("target: ", "published: ", "exact: ", "reproduces: ")


def test_every_check_names_a_study_a_section_and_a_source():
    for c in V.CHECKS:
        assert c.study in V.STUDIES or f"{c.study}_full" in V.STUDIES, c
        assert c.section in V.SECTIONS, c
        assert c.source.startswith(SOURCES), c
        assert c.op in ("<=", ">=", "<", ">", "~"), c
    whats = [(c.section, c.what) for c in V.CHECKS]
    assert len(whats) == len(set(whats))  # one line per figure


def test_the_quick_set_and_the_full_set():
    quick = {s.name for s in V.selection(True)}
    full = {s.name for s in V.selection(False)}
    assert quick == {s.name for s in V.STUDIES.values() if s.quick}
    assert "fv_vortex_period" in full and "fv_vortex_period" not in quick
    for name in quick:  # the full set runs every quick study or its full twin
        assert name in full or f"{name}_full" in full


def test_also_adds_studies_to_the_quick_set_in_the_table_order():
    names = [s.name for s in V.selection(True, also=["ale_sedov", "fv_vortex_period"])]
    assert names == [n for n in V.STUDIES if V.STUDIES[n].quick or n in ("ale_sedov", "fv_vortex_period")]
    with pytest.raises(Exception, match="unknown study 'nope'"):
        V.selection(True, also=["nope"])


#: studies of the full set that .ci/run leaves out, and why (none is behind a README figure
#: that nothing in .ci/run checks)
NOT_IN_CI = {
    "ale_kh_full": "its 128^2 ratios: notebooks/kelvin_helmholtz.ipynb asserts them (run by .ci/run)",
    "ale_planar": "not a README figure (the shipped 2D/3D SPH-ALE tubes' ratio)",
    "ale_gresho": "not a README figure",
    "cases_full": "not a README figure (every shipped case run to its end; the default suite runs each a few steps)",
}


def test_ci_runs_every_study_behind_a_readme_figure():
    import re
    import shlex

    root = Path(__file__).resolve().parents[1]
    line = next(ln for ln in (root / ".ci" / "run").read_text().splitlines()
                if ln.startswith("hybrid validate"))
    args = shlex.split(re.search(r"\$\{HYBRID_VALIDATE:-(.*?)\}", line).group(1))
    assert args[0] == "--quick" and args[1] == "--also"
    ci = {s.name for s in V.selection(True, also=args[2:])}
    full = {s.name for s in V.selection(False)}
    assert full - ci == set(NOT_IN_CI)
    nb = (root / "notebooks" / "kelvin_helmholtz.ipynb").read_text()
    assert "k.study == \\\"ale_kh_full\\\"" in nb and "assert not failed" in nb


def test_jobs_default_to_one_process_per_core_and_ci_runs_one(monkeypatch, tmp_path):
    """Without --jobs the studies run in one process per core (the quick set in minutes);
    .ci/run asks for one process, so that its longest study has every core's threads."""
    import os
    import shlex

    seen = []
    monkeypatch.setattr(V, "_run_studies", lambda studies, ctx, log, jobs: seen.append(jobs) or {})
    main(["validate", "--only", "exact_sedov", "--out", str(tmp_path)])
    main(["validate", "--only", "exact_sedov", "--jobs", "1", "--out", str(tmp_path)])
    assert seen == [len(os.sched_getaffinity(0)), 1]
    root = Path(__file__).resolve().parents[1]
    line = next(ln for ln in (root / ".ci" / "run").read_text().splitlines()
                if ln.startswith("hybrid validate"))
    assert shlex.split(line.split("${")[0])[2:] == ["--jobs", "1"]


@pytest.mark.parametrize("op, limit, value, ok", [
    ("<=", 1.0, 1.0, True), ("<=", 1.0, 1.0 + 1e-12, False), (">=", 2.0, 1.9, False),
    ("<", 1.0, 1.0, False), (">", 0.0, 1e-300, True), ("~", (2.0, 0.01), 2.019, True),
    ("~", (2.0, 0.01), 2.0201, False), ("<=", 1.0, float("nan"), False), ("<=", 1.0, None, False)])
def test_check_comparisons(op, limit, value, ok):
    c = V.Check(V.SECTIONS[0], "x", "exact_sedov", "k", op, limit, "exact: x")
    assert c.passes(value) is ok


def test_a_run_writes_its_report_and_exit_codes(tmp_path, capsys, monkeypatch):
    code = main(["validate", "--only", "exact_sedov", "--out", str(tmp_path / "ok")])
    out = capsys.readouterr().out
    assert code == 0
    lines = [ln for ln in out.splitlines() if ln.startswith(("PASS", "FAIL"))]
    assert len(lines) == sum(c.study == "exact_sedov" for c in V.CHECKS) and all(
        ln.startswith("PASS") for ln in lines)
    report = (tmp_path / "ok" / "report.md").read_text()
    assert "Kamm & Timmes" in report and "| exact_sedov |" in report
    assert report.startswith(f"# hybrid {hybrid.__version__}: validation report (studies exact_sedov)")
    # a missed threshold makes the command exit 1 and says FAIL
    bad = V.Check(V.SECTIONS[0], "impossible", "exact_sedov", "alpha_3d", "<", 0.0, "exact: never")
    monkeypatch.setattr(V, "CHECKS", (*V.CHECKS, bad))
    assert main(["validate", "--only", "exact_sedov", "--out", str(tmp_path / "bad")]) == 1
    assert "FAIL  Exact solutions: impossible" in capsys.readouterr().out


def test_a_failing_study_fails_the_validation(tmp_path, monkeypatch):
    def broken(ctx):
        raise RuntimeError("boom")

    monkeypatch.setitem(V.STUDIES, "exact_sedov", V.Study("exact_sedov", broken, True, "broken"))
    r = V.run_validation(only=["exact_sedov"], out_dir=tmp_path, log=lambda m: None)
    assert not r["passed"] and "boom" in r["errors"]["exact_sedov"]
    assert all(not o.ok for o in r["outcomes"])


def test_unknown_study_is_a_one_line_error(tmp_path, capsys):
    assert main(["validate", "--only", "nope", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown study 'nope'" in err[0]


def _children(pid: int) -> list[int]:
    """The live (not zombie) processes whose parent is pid (Linux /proc)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        return (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_signal_ends_the_whole_validation(tmp_path, jobs):
    """SIGTERM during a study's run ends `hybrid validate` at once (exit 130, one line, no
    report), not only that run (which would hand the study a truncated result); with --jobs,
    its worker processes end with it."""
    import signal
    import subprocess
    import sys
    import time

    code = ("import sys; from hybrid.cli import main; "
            f"sys.exit(main(['validate', '--only', 'fv_drift', 'fv_vortex_short', '--jobs', '{jobs}', "
            f"'--out', {str(tmp_path)!r}]))")
    p = subprocess.Popen([sys.executable, "-c", code], stderr=subprocess.PIPE, text=True)
    line = p.stderr.readline()  # the studies have started
    assert line.startswith("validate: fv_drift" if jobs == 1 else "validate: 2 studies in 2 processes"), line
    workers = []
    for _ in range(300 if jobs == 2 else 0):  # wait for the two workers (spawned: up to 30 s)
        workers = [w for w in _children(p.pid) if b"spawn_main" in Path(f"/proc/{w}/cmdline").read_bytes()]
        if len(workers) == 2:
            break
        time.sleep(0.1)
    assert len(workers) == (2 if jobs == 2 else 0), workers
    time.sleep(1.0)
    p.send_signal(signal.SIGTERM)
    err = p.stderr.read().strip().splitlines()
    assert p.wait(timeout=60) == 130
    assert err[-1] == "hybrid: interrupted (SIGTERM received)", err
    assert not any("Traceback" in ln for ln in err), err
    assert not (tmp_path / "report.md").exists()
    time.sleep(0.5)
    assert not [w for w in workers if _alive(w)]


def test_jobs_give_the_same_values_and_figures_as_one_process(tmp_path):
    """--jobs 2 runs each study in a worker: the same values bit for bit, the figures listed
    in the table's order."""
    one = V.run_validation(only=["exact_sedov", "fv_sod", "fv_riemann"], out_dir=tmp_path / "1",
                           log=lambda m: None, jobs=1)
    two = V.run_validation(only=["exact_sedov", "fv_sod", "fv_riemann"], out_dir=tmp_path / "2",
                           log=lambda m: None, jobs=2)
    assert two["results"] == one["results"] and two["passed"] and one["passed"]
    r1, r2 = ((tmp_path / d / "report.md").read_text() for d in "12")
    figs = lambda r: [ln for ln in r.splitlines() if ln.startswith("![")]  # noqa: E731
    assert figs(r2) == figs(r1) and figs(r1)
    assert "All studies:" in r2 and "2 processes" in r2
