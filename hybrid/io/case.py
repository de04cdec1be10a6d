"""Case files: TOML, one master list of parameters, overrides, validation.

A case is a TOML file with a title, a description and a reference, and the sections
``physics``, ``mesh`` or ``particles``, ``initial``, ``scheme``, ``boundary``, ``time``,
``output``. Every key has a default in one of the tables below or in the registry entry
that a selector names (``initial.type``, ``scheme.name``); unknown keys, wrong types and
non-physical values raise :class:`hybrid.errors.CaseError` with a one-line message.
``resolve_case`` returns the full case with every default filled in, which is written
beside the output.
"""
from __future__ import annotations

import copy
import tomllib
from pathlib import Path
from typing import Any

from hybrid.errors import CaseError
# the parameter declarations live in hybrid.io.params; re-exported here for the modules
# that import them with the case machinery
from hybrid.io.params import (NUMBER, VECTOR, Param, axis_names, bounds_pairs,  # noqa: F401
                              cfl_range, check_value, fill_section, gamma_range, nonnegative,
                              numbers, one_of, positive, positive_integers)

#: time.integrator names (``hybrid.time.INTEGRATORS``; a test keeps the two equal)
INTEGRATORS = ("forward_euler", "hancock", "ssp_rk2", "ssp_rk3")
#: the sections a restart may change (the rest is the checkpoint's)
RESTART_SECTIONS = ("time", "output")

TOP = {
    "title": Param(None, str, "short name shown in plots and summaries"),
    "description": Param(None, str, "what the case is and what it checks"),
    "reference": Param(None, str, "where the set-up and its reference solution come from"),
}

SECTIONS: dict[str, dict[str, Param]] = {
    "physics": {
        "law": Param("euler", str, "conservation law", one_of("euler")),
        "dim": Param(1, int, "space dimension", one_of(1, 2, 3)),
        "gamma": Param(1.4, NUMBER, "ratio of specific heats", gamma_range),
    },
    "mesh": {
        "type": Param("line", str, "line | rectangle | box | file",
                      one_of("line", "rectangle", "box", "file")),
        "file": Param("", str, "gmsh .msh file (type = file), relative to the case file"),
        "cells": Param([100], (list, int), "cells per axis (line/rectangle/box)",
                       positive_integers),
        "bounds": Param([[0.0, 1.0]], list, "[[xmin, xmax], [ymin, ymax], ...]", bounds_pairs),
        "element": Param("tri", str, "rectangle/box elements: tri | quad | tet | hex",
                         one_of("tri", "quad", "tet", "hex")),
        "refine": Param(0, int, "uniform refinements (scikit-fem) after building", nonnegative),
        "periodic": Param([], list, "periodic axes, e.g. ['x', 'y']", axis_names),
    },
    "time": {
        "t_end": Param(None, NUMBER, "final time", positive),
        "cfl": Param(0.5, NUMBER, "CFL number, in (0, 1] unless check_cfl = false", positive),
        "check_cfl": Param(True, bool, "refuse a CFL number above 1 (false: allow it, for "
                           "experiments; the guard stops a run that blows up)"),
        "integrator": Param("ssp_rk2", str, "forward_euler | ssp_rk2 | ssp_rk3 | hancock",
                            one_of(*INTEGRATORS)),
        "max_steps": Param(10_000_000, int, "stop after this many steps (the run then ends "
                           "before t_end: exit code 4)", positive),
        "max_wall_time": Param(0.0, NUMBER, "stop cleanly (checkpoint, final snapshot, exit code"
                               " 4) after this many seconds of wall time (0: no limit)",
                               nonnegative),
        "dt": Param(0.0, NUMBER, "fixed time step (0: from the CFL condition)", nonnegative),
        "dt_min": Param(0.0, NUMBER, "the guard stops the run when the time step falls to this "
                        "(0: 1e-12 t_end)", nonnegative),
        "positivity_fallback": Param("none", str, "none | first_order: redo a step whose result "
                                     "is unphysical with the first-order scheme before the "
                                     "guard stops the run", one_of("none", "first_order")),
    },
    "output": {
        "dir": Param("", str, "run folder (default runs/<case name>)"),
        "snapshots": Param(10, int, "number of snapshots over [0, t_end] (final state always)",
                           nonnegative),
        "history": Param(True, bool, "write history.csv of conserved totals every step"),
        "checkpoint": Param(True, bool, "write checkpoint.h5 (hybrid run --restart) at the end, "
                            "when stopped, and every checkpoint_steps / checkpoint_seconds"),
        "checkpoint_steps": Param(0, int, "also checkpoint every this many steps (0: never)",
                                  nonnegative),
        "checkpoint_seconds": Param(1800.0, NUMBER, "also checkpoint every this many seconds of "
                                    "wall time (0: never)", nonnegative),
    },
}



def parse_override(text: str) -> tuple[list[str], Any]:
    """'section.key=value' -> (['section', 'key'], value); value parsed as TOML, else a string."""
    if "=" not in text:
        raise CaseError(f"--set '{text}': expected section.key=value")
    key, raw = text.split("=", 1)
    path = [k.strip() for k in key.strip().split(".")]
    if not all(path):
        raise CaseError(f"--set '{text}': empty key name")
    raw = raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return path, value


def apply_overrides(case: dict, overrides) -> dict:
    """Apply 'a.b.c=value' strings or {'a.b.c': value} pairs to a copy of the raw case."""
    case = copy.deepcopy(case)
    if not overrides:
        return case
    items = overrides.items() if isinstance(overrides, dict) else [parse_override(o) for o in overrides]
    for path, value in items:
        if isinstance(path, str):
            path = path.split(".")
        node = case
        for k in path[:-1]:
            node = node.setdefault(k, {})
            if not isinstance(node, dict):
                raise CaseError(f"--set {'.'.join(path)}: '{k}' is not a table")
        node[path[-1]] = value
    return case


def read_case_file(path) -> dict:
    """Read a TOML case; the folder of the file is remembered for relative mesh paths."""
    path = Path(path)
    if not path.exists():
        raise CaseError(f"case file '{path}' does not exist")
    if path.is_dir():
        raise CaseError(f"case file '{path}' is a folder; give a .toml case file in it")
    try:
        with open(path, "rb") as f:
            raw = tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise CaseError(f"case file '{path}': not valid TOML ({e})") from None
    except UnicodeDecodeError as e:
        raise CaseError(f"case file '{path}': not a text (UTF-8) file ({e.reason} at byte "
                        f"{e.start})") from None
    except OSError as e:
        raise CaseError(f"case file '{path}': cannot read it ({e.strerror or e})") from None
    raw.setdefault("_source", str(path.resolve()))
    raw.setdefault("name", path.stem)
    return raw


def resolve_case(raw: dict) -> dict:
    """Validate a raw case (from TOML, after overrides) and fill every default in."""
    from hybrid.initial import resolve_initial
    from hybrid.schemes import get_scheme

    raw = copy.deepcopy(raw)
    name = raw.pop("name", "case")
    source = raw.pop("_source", "")
    sections = set(SECTIONS) | {"initial", "scheme", "boundary", "particles", "coupling"}
    allowed = set(TOP) | sections
    unknown = sorted(set(raw) - allowed)
    if unknown:
        raise CaseError(f"case: unknown key '{unknown[0]}'; allowed: {', '.join(sorted(allowed))}")
    case: dict[str, Any] = {"name": name, "source": source}
    for key, p in TOP.items():
        if key not in raw:
            raise CaseError(f"case: missing key '{key}' ({p.doc})")
        check_value("case", key, raw[key], p)
        case[key] = raw[key]

    scheme_raw = raw.get("scheme", {})
    if not isinstance(scheme_raw, dict) or "name" not in scheme_raw:
        raise CaseError("scheme: missing key 'name' (e.g. name = 'fv')")
    scheme_cls = get_scheme(scheme_raw["name"])
    case["scheme"] = fill_section("scheme", scheme_raw, scheme_cls.PARAMS)

    for sec in ("physics", "time", "output"):
        case[sec] = fill_section(sec, raw.get(sec, {}), SECTIONS[sec])
    domain = scheme_cls.DOMAIN
    if domain == "hybrid":  # both regions, and their coupling (hybrid.coupling.regions)
        scheme_cls.resolve_regions(case, raw)
    else:
        if "coupling" in raw:
            raise CaseError(f"case: section [coupling] is for scheme.name = 'hybrid', not "
                            f"'{scheme_raw['name']}'")
        other = "particles" if domain == "mesh" else "mesh"
        if other in raw:
            raise CaseError(f"case: section [{other}] does not apply to scheme '{scheme_raw['name']}' "
                            f"(it uses [{domain}])")
        domain_params = SECTIONS["mesh"] if domain == "mesh" else scheme_cls.DOMAIN_PARAMS
        case[domain] = fill_section(domain, raw.get(domain, {}), domain_params)
    if "initial" not in raw:
        raise CaseError("case: missing section [initial]")
    case["initial"] = resolve_initial(raw["initial"])
    from hybrid.boundary.spec import resolve_boundary

    case["boundary"] = resolve_boundary(raw.get("boundary", {}))
    if not case["output"]["dir"]:
        case["output"]["dir"] = str(Path("runs") / name)
    if case["time"]["check_cfl"] and not case["time"]["cfl"] <= 1:
        raise CaseError(f"time: 'cfl' must be in (0, 1] (or set time.check_cfl = false), "
                        f"got {case['time']['cfl']!r}")
    return case


def load_case(case, overrides=None) -> dict:
    """Path or dict (+ overrides) -> resolved case dict. A dict may be a resolved case
    already (its file's path under ``source``)."""
    if isinstance(case, (str, Path)):
        raw = read_case_file(case)
    elif isinstance(case, dict):
        raw = copy.deepcopy(case)
        if "source" in raw and "_source" not in raw:
            raw["_source"] = raw.pop("source")
    else:
        raise CaseError(f"case must be a path or a dict, got {type(case).__name__}")
    return resolve_case(apply_overrides(raw, overrides))


def restart_case(case: dict, overrides=None) -> dict:
    """The case of a restart: a checkpoint's resolved case with overrides, which may change
    only the keys of RESTART_SECTIONS (t_end, cfl, max_wall_time, output, ...)."""
    items = (overrides.items() if isinstance(overrides, dict)
             else [parse_override(o) for o in overrides or []])
    for path, _ in items:
        path = path.split(".") if isinstance(path, str) else path
        if path[0] not in RESTART_SECTIONS:
            raise CaseError(f"--set {'.'.join(path)}: a restart can change only "
                            f"{' and '.join(s + '.*' for s in RESTART_SECTIONS)} keys "
                            "(the rest is the checkpoint's)")
    return load_case(case, overrides)


def case_path(case: dict, relative: str) -> Path:
    """A path named in a case, relative to the case file's folder (or the working dir)."""
    p = Path(relative)
    if not p.is_absolute() and case.get("source"):
        p = Path(case["source"]).parent / p
    return p
