"""The ``hybrid`` command: run, list and plot cases, and benchmark (a thin wrapper of the API).

    hybrid run CASE.toml [--out DIR] [--set section.key=value ...] [--threads N] [--no-progress]
    hybrid run --restart RUN_DIR/checkpoint.h5 [--set time.t_end=...] [--threads N]
    hybrid cases [--dir DIR]
    hybrid plot RUN_DIR
    hybrid bench [NAME ...]
    mpiexec -n K hybrid bench --mpi [fv2d | sph_ale2d] [--size small] [--threads N]
    mpiexec -n K hybrid run CASE.toml ...   (finite-volume cases; the extra hybrid[mpi])
    hybrid validate [--quick] [--also STUDY ...] [--out DIR] [--only STUDY ...] [--jobs N]
    hybrid --version

Exit codes: 0 done; 2 bad input (one line ``hybrid: error: ...``: case, override, path,
checkpoint); 3 the run cannot go on (the guard: an unphysical state or a collapsed time
step); 4 stopped before t_end (SIGINT/SIGTERM, time.max_steps, time.max_wall_time: a
checkpoint to continue from is written); 130 interrupted at once (a second Ctrl-C, or
SIGINT/SIGTERM during ``hybrid validate``); 1 an
internal error (one line; HYBRID_DEBUG=1 shows the traceback). Only this module prints and exits.
"""
from __future__ import annotations

import argparse
import os
import sys
import tomllib
from pathlib import Path

import hybrid
from hybrid.errors import CaseError, HybridError
from hybrid.io.cases import cases_dirs, find_case


def one_line(e: Exception) -> str:
    return " ".join(str(e).split())


def cmd_run(args) -> int:
    from hybrid.run import run_case

    if (args.case is None) == (args.restart is None):
        raise CaseError("run: give a case file, or --restart CHECKPOINT (not both)")
    path = find_case(args.case) if args.case is not None else None
    result = run_case(path, overrides=args.set, out_dir=args.out, progress=not args.no_progress,
                      restart=args.restart, threads=args.threads, announce=note)
    if result.scheme is not None and not result.scheme.comm.root:
        return 4 if result.stopped else 0  # rank 0 reports an MPI run
    print(result.summary())
    if result.stopped:
        again = f"; continue with: hybrid run --restart {result.checkpoint}" if result.checkpoint else ""
        print(f"hybrid: stopped before t_end at t = {result.time:.6g}: {result.stopped}{again}",
              file=sys.stderr)
        return 4
    return 0


def note(message: str) -> None:
    """A progress note on stderr (e.g. that kernels are being compiled)."""
    print(f"hybrid: {message}", file=sys.stderr, flush=True)


def cmd_cases(args) -> int:
    dirs = [Path(args.dir)] if args.dir else cases_dirs()
    found = []
    for d in dirs:
        for f in sorted(d.glob("*.toml")):
            with open(f, "rb") as fh:
                try:
                    title = tomllib.load(fh).get("title", "")
                except tomllib.TOMLDecodeError:
                    title = "(not valid TOML)"
            found.append((f.stem, title))
    if not found:
        raise CaseError(f"no case files found in {', '.join(map(str, dirs)) or './cases'}")
    width = max(len(n) for n, _ in found)
    for n, t in found:
        print(f"{n:<{width}}  {t}")
    return 0


def cmd_plot(args) -> int:
    from hybrid.plot import plot_run
    from hybrid.run import exact_for_run

    run_dir = Path(args.run_dir)
    if not (run_dir / "case.toml").exists():
        raise CaseError(f"'{run_dir}' is not a run folder (no case.toml in it)")
    for p in plot_run(run_dir, exact=exact_for_run(run_dir)):
        print(p)
    return 0


def cmd_bench(args) -> int:
    from hybrid.bench import run_benchmarks

    if args.mpi:
        from hybrid.mpi.bench import NAMES, bench_mpi, report

        for name in args.names or ["fv2d"]:
            if name not in NAMES:
                raise CaseError(f"bench --mpi: benchmark '{name}' is unknown; choose one of: "
                                f"{', '.join(NAMES)}")
            r = bench_mpi(name, repeats=args.repeats, size=args.size, threads=args.threads or 1)
            if r is not None:
                print(report(r), flush=True)
        return 0
    run_benchmarks(args.names, repeats=args.repeats, size=args.size)
    return 0


def cmd_validate(args) -> int:
    from hybrid.validate import checked_list, run_validation

    result = run_validation(quick=args.quick, out_dir=args.out, only=args.only, also=args.also,
                            jobs=args.jobs, log=lambda m: print(m, file=sys.stderr, flush=True))
    print(checked_list(result))
    print(f"report: {result['report']}")
    return 0 if result["passed"] else 1


class Parser(argparse.ArgumentParser):
    """argparse, with its usage errors on one line (exit code 2)."""

    def error(self, message):
        print(f"hybrid: error: {message} (see '{self.prog} --help')", file=sys.stderr)
        sys.exit(2)


def parser() -> argparse.ArgumentParser:
    ap = Parser(prog="hybrid", description=__doc__.split("\n\n")[0])
    ap.add_argument("--version", action="version", version=f"hybrid {hybrid.__version__}")
    sub = ap.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a case file")
    r.add_argument("case", nargs="?", help="case file (or the name of a shipped case)")
    r.add_argument("--restart", metavar="CHECKPOINT",
                   help="continue from a checkpoint (checkpoint.h5, or its run folder); --set "
                        "may change time.* and output.* keys, e.g. time.t_end")
    r.add_argument("--threads", type=int, metavar="N",
                   help="numba threads (default: 1 below 20000 points, else all cores)")
    r.add_argument("--out", help="run folder (default: output.dir of the case, runs/<name>)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a case key, e.g. --set initial.left.p=1000 (repeatable)")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    r.set_defaults(func=cmd_run)
    c = sub.add_parser("cases", help="list the shipped cases")
    c.add_argument("--dir", help="folder of case files")
    c.set_defaults(func=cmd_cases)
    p = sub.add_parser("plot", help="plot a run folder to PNG")
    p.add_argument("run_dir")
    p.set_defaults(func=cmd_plot)
    b = sub.add_parser("bench", help="benchmarks (medians of several runs)")
    b.add_argument("names", nargs="*", help="benchmarks to run (default: all)")
    b.add_argument("--repeats", type=int, default=5)
    b.add_argument("--size", choices=("small", "full"), default="full")
    b.add_argument("--mpi", action="store_true",
                   help="under mpiexec: the per-rank breakdown of an MPI finite-volume step")
    b.add_argument("--threads", type=int, metavar="N", help="numba threads per rank (--mpi; default 1)")
    b.set_defaults(func=cmd_bench)
    v = sub.add_parser("validate", help="run the validation set, write a report, exit 1 on a missed threshold")
    v.add_argument("--quick", action="store_true", help="the quick set (minutes; what CI always runs)")
    v.add_argument("--out", default="runs/validate", help="report folder (default: runs/validate)")
    v.add_argument("--only", nargs="+", metavar="STUDY", help="run only these studies")
    v.add_argument("--also", nargs="+", metavar="STUDY", help="add these studies to the quick set "
                   "(.ci/run: the full set's studies behind README figures)")
    v.add_argument("--jobs", type=int, metavar="N",
                   help="run the studies in N processes (default: one per core; .ci/run: 1, so "
                        "that its longest study has every core's threads)")
    v.set_defaults(func=cmd_validate)
    return ap


def main(argv=None) -> int:
    from hybrid.mpi.comm import report

    args = parser().parse_args(argv)
    try:
        return args.func(args)
    except CaseError as e:
        return report(f"hybrid: error: {one_line(e)}", 2, e)
    except HybridError as e:
        return report(f"hybrid: error: {one_line(e)}", 3, e)
    except BrokenPipeError:  # output piped into e.g. `head`
        sys.stdout = open(os.devnull, "w")
        return 0
    except OSError as e:  # the file system refused (permissions, full disk, not a folder)
        name = f" '{e.filename}'" if e.filename else ""
        return report(f"hybrid: error:{name} {one_line(e.strerror or e)}", 2, e)
    except UnicodeError as e:
        return report(f"hybrid: error: not text (UTF-8): {one_line(e)}", 2, e)
    except KeyboardInterrupt as e:
        return report(f"hybrid: interrupted ({e})" if str(e) else "hybrid: interrupted", 130, e)
    except Exception as e:  # a bug: still one line, the traceback on request
        if os.environ.get("HYBRID_DEBUG"):
            raise
        return report(f"hybrid: internal error: {type(e).__name__}: {one_line(e)} (please "
                      "report it; HYBRID_DEBUG=1 shows the traceback)", 1, e)


if __name__ == "__main__":
    sys.exit(main())
