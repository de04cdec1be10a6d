"""Fuzzed input: mutated case files, --set lines and paths either run or exit 2 with one line.

Property-based (hypothesis, derandomized: the same examples every run). Each example is a
``hybrid run`` in-process; sizes are capped (``time.max_steps`` = 3 given last) so that a run
is short. Allowed outcomes: 0 (done), 4 (stopped at the step cap), 2 (bad input) or 3 (the
guard) with exactly one ``hybrid: error:`` line on stderr; never a traceback, never exit 1
(an internal error). The default suite runs all EXAMPLES (about 20 s).
"""
import contextlib
import io
import string
import tomllib
from collections import Counter

from hypothesis import HealthCheck, given, settings, strategies as st

from conftest import CASES
from hybrid.cli import main
from hybrid.io.toml_write import dumps

EXAMPLES = 600
BASES = {name: (CASES / f"{name}.toml").read_text() for name in ("sod_fv", "sod_sph_ale")}
CAP = ["--set", "time.max_steps=3", "--no-progress"]

KEYS = sorted({f"{sec}.{key}" for text in BASES.values() for sec, table in tomllib.loads(text).items()
               if isinstance(table, dict) for key in table}
              | {"mesh.element", "mesh.type", "mesh.periodic", "time.dt",
                 "time.check_cfl", "time.positivity_fallback", "time.max_wall_time",
                 "output.checkpoint_steps", "particles.perturbation", "particles.kernel",
                 "initial.type", "initial.left.rho", "initial.right.p", "physics.law", "nope.key",
                 "scheme.nope", "time"})

scalars = st.one_of(
    st.integers(-3, 60), st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.floats(-2.0, 2.0), st.booleans(), st.text(string.printable, max_size=12),
    st.sampled_from(["hllc", "fv", "sph-ale", "riemann", "line", "hancock", "x", "", "first_order",
                     "variable", "constant", "minmod", "eulerian"]))
values = st.one_of(scalars, st.lists(scalars, max_size=3),
                   st.lists(st.lists(st.floats(-1, 2), max_size=3), max_size=3),
                   st.dictionaries(st.sampled_from(["rho", "u", "p", "type"]), scalars, max_size=3))


#: values that a user could mean, per key (most mutations pass validation, and run)
PLAUSIBLE = {
    "mesh.cells": [[10], [40], 25, [1]], "mesh.refine": [0, 1, -1],
    "particles.count": [[10], [40], 25, [3]],
    "scheme.flux": ["hllc", "hll", "rusanov", "roe", "exact"], "scheme.order": [1, 2],
    "scheme.limiter": ["minmod", "van_leer", "barth_jespersen", "mc", "none"],
    "time.integrator": ["ssp_rk2", "ssp_rk3", "forward_euler", "hancock"],
    "time.cfl": [0.1, 0.5, 1.0, 1.5], "time.t_end": [0.01, 0.2, 1e-9], "time.dt": [0.0, 1e-3],
    "output.snapshots": [0, 1, 3], "output.history": [True, False],
    "output.checkpoint_steps": [0, 1, 2], "time.positivity_fallback": ["none", "first_order"],
    "initial.x0": [0.1, 0.5, 0.9], "initial.left.rho": [1.0, 1e-6], "initial.right.p": [0.1, 10.0],
    "physics.gamma": [1.4, 5 / 3, 1.0001], "particles.smoothing": ["constant", "variable"],
    "particles.h_over_dx": [1.0, 1.3, 2.0], "particles.perturbation": [0.0, 0.1],
    "scheme.transport": ["lagrangian", "eulerian"], "scheme.form": ["weak", "renormalized"],
}


@st.composite
def mutated_case(draw):
    """TOML text of a shipped case with its tables mutated (keys set, removed, sections
    dropped) or its bytes damaged (truncated, garbage inserted, binary)."""
    text = BASES[draw(st.sampled_from(sorted(BASES)))]
    kind = draw(st.sampled_from(["keys", "keys", "keys", "one_key", "one_key", "truncate",
                                 "bytes", "binary"]))
    if kind == "truncate":
        return text.encode()[:draw(st.integers(0, len(text)))]
    if kind == "bytes":
        data = bytearray(text.encode())
        for _ in range(draw(st.integers(1, 4))):
            data[draw(st.integers(0, len(data) - 1))] = draw(st.integers(0, 255))
        return bytes(data)
    if kind == "binary":
        return draw(st.binary(min_size=1, max_size=200))
    case = tomllib.loads(text)
    for _ in range(1 if kind == "one_key" else draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["set", "set", "delete", "drop_section"]))
        path = draw(st.sampled_from(sorted(PLAUSIBLE) if kind == "one_key" else KEYS)).split(".")
        if op == "drop_section":
            case.pop(path[0], None)
            continue
        node = case
        for k in path[:-1]:
            node = node.setdefault(k, {}) if isinstance(node.get(k, {}), dict) else {}
        if op == "delete":
            node.pop(path[-1], None)
        elif kind == "one_key" and ".".join(path) in PLAUSIBLE:
            node[path[-1]] = draw(st.sampled_from(PLAUSIBLE[".".join(path)]))
        else:
            node[path[-1]] = draw(values)
    try:
        return dumps(case).encode()
    except (TypeError, ValueError):  # a value TOML cannot hold: write it as text instead
        return text.encode()


paths = st.sampled_from(["ok"] * 8 + ["missing", "folder", "out_is_file", "out_in_proc"])


plausible_set = st.sampled_from(sorted(PLAUSIBLE)).flatmap(
    lambda k: st.sampled_from(PLAUSIBLE[k]).map(lambda v: f"{k}={dumps({'v': v})[4:].strip()}"))
set_line = st.one_of(
    plausible_set, plausible_set,
    st.builds(lambda k, v: f"{k}={v}", st.sampled_from(KEYS),
              st.one_of(st.text(string.printable, max_size=15),
                        st.sampled_from(["[40.5]", "[0]", "1e400", "nan", "-1", "[[0,1]]", "{a=1}",
                                         "'hll'", "true", "[1,2,3]", "3", "0.5", "\"x\""]))),
    st.text(string.printable, max_size=20))

def run_cli(args):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main([str(a) for a in args])
        except SystemExit as e:  # argparse
            code = e.code
    return code, err.getvalue()


def check(tmp_path, data, k):
    case = tmp_path / f"case{k}.toml"
    case.write_bytes(data.draw(mutated_case()))
    sets = data.draw(st.sampled_from([0, 0, 1, 2, 3]).flatmap(
        lambda n: st.lists(set_line, min_size=n, max_size=n)))
    where = data.draw(paths)
    out = tmp_path / f"out{k}"
    target = {"missing": tmp_path / "nothere.toml", "folder": tmp_path}.get(where, case)
    if where == "out_is_file":
        out = case
    elif where == "out_in_proc":
        out = "/proc/hybrid_fuzz/out"
    args = ["run", target, "--out", out, *[a for s in sets for a in ("--set", s)], *CAP]
    code, err = run_cli(args)
    lines = [ln for ln in err.strip().splitlines() if ln and not ln.startswith("hybrid: compiling")]
    assert "Traceback" not in err, (args, err)
    assert code in (0, 2, 3, 4), (args, code, err)
    if code in (2, 3):
        assert len(lines) == 1 and lines[0].startswith("hybrid: error:"), (args, err)
    return code


def fuzz(tmp_path, examples):
    """Run ``examples`` fuzzed invocations; return the exit codes."""
    codes = []

    @settings(max_examples=examples, derandomize=True, deadline=None, database=None,
              suppress_health_check=list(HealthCheck))
    @given(data=st.data())
    def one(data):
        codes.append(check(tmp_path, data, len(codes)))

    one()
    counts = Counter(codes)
    print(f"{len(codes)} fuzzed runs, exit codes {dict(sorted(counts.items()))}")
    assert len(codes) >= examples
    assert counts[2] > 0 and counts[0] + counts[4] > 0  # both refused and accepted inputs
    return counts


def test_fuzzed_input_runs_or_is_one_line(tmp_path):
    fuzz(tmp_path, EXAMPLES)
