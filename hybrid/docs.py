"""The case-key reference (docs/case-keys.md), generated from the master parameter lists.

Every key a case may hold is declared once, as a :class:`hybrid.io.case.Param` with its
default and a one-line doc: the sections of ``hybrid.io.case``, the ``PARAMS`` of each
registered scheme, transport field and initial condition, and the particle set's
``DOMAIN_PARAMS``. This module walks those registries and writes them as Markdown, so the
reference cannot drift from the code:

    python -m hybrid.docs            # rewrite docs/case-keys.md
    python -m hybrid.docs --check    # exit 1 if docs/case-keys.md is not up to date

``undocumented()`` lists the keys declared without a doc (the test suite requires none).
"""
from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

#: keys that select a registry entry: documented by the entry's heading, not by a doc string
SELECTORS = ("type", "name")

DOCS = Path(__file__).resolve().parents[1] / "docs"
CASE_KEYS = DOCS / "case-keys.md"


def _kind(kind) -> str:
    kinds = kind if isinstance(kind, tuple) else (kind,)
    if int in kinds and float in kinds:  # an integer is accepted where a number is
        kinds = tuple(k for k in kinds if k is not int)
    names = {int: "integer", float: "number", str: "string", bool: "bool", list: "list",
             dict: "table"}
    return " or ".join(names.get(k, k.__name__) for k in kinds)


def _default(p) -> str:
    if p.default is None:
        return "**required**"
    if isinstance(p.default, bool):
        return f"`{str(p.default).lower()}`"
    if isinstance(p.default, str):
        return f'`"{p.default}"`'
    return f"`{p.default!r}`"


def _paragraph(doc) -> str:
    """The first paragraph of a docstring on one line ("the paper" for the code's "seed")."""
    text = " ".join((doc or "").strip().split("\n\n")[0].split())
    return re.sub(r"\bseed\b", "paper", re.sub(r"\bThe seed's\b", "The paper's", text))


def choices(p) -> tuple:
    """The accepted values of a key checked by ``hybrid.io.params.one_of`` (else ``()``)."""
    check = p.check
    if check is None or check.__qualname__ != "one_of.<locals>.check":
        return ()
    return tuple(check.__closure__[check.__code__.co_freevars.index("choices")].cell_contents)


def _names_all(doc: str, values) -> bool:
    """Whether every value is named in ``doc`` as a word of its own."""
    return all(re.search(rf"(?<![\w-]){re.escape(str(v))}(?![\w-])", doc) for v in values)


def _doc(p) -> str:
    """The key's doc, with its accepted values appended when the doc does not name them all."""
    doc = p.doc
    values = choices(p)
    if values and not _names_all(doc, values):
        doc = f"{doc} (one of {', '.join(f'`{v}`' for v in values)})"
    return doc


def _table(params: dict, skip=()) -> list[str]:
    if not [k for k in params if k not in skip]:
        return ["No parameters."]
    rows = ["| key | type | default | meaning |", "|---|---|---|---|"]
    for key, p in params.items():
        if key in skip:
            continue
        doc = _doc(p).replace("|", "\\|")
        rows.append(f"| `{key}` | {_kind(p.kind)} | {_default(p)} | {doc} |")
    return rows


def registries():
    """(section title, intro, params, skip) for every parameter list, in document order."""
    from hybrid.ale import TRANSPORTS
    from hybrid.boundary.spec import PARAMS as BOUNDARY_TABLES
    from hybrid.coupling.regions import COUPLING_PARAMS
    from hybrid.initial import INITIAL_CONDITIONS, RIEMANN_PARAMS, STATE_1D
    from hybrid.io.case import SECTIONS, TOP
    from hybrid.schemes import SCHEMES, get_scheme
    from hybrid.schemes.particle_base import PARTICLE_PARAMS

    out = [("Top level", "Free text shown in plots, summaries and `hybrid cases`.", TOP, ())]
    for sec in ("physics", "time", "output"):
        out.append((f"[{sec}]", "", SECTIONS[sec], ()))
    out.append(("[mesh]", "Finite-volume schemes (`scheme.name = \"fv\"`) and the cell region "
                "of `hybrid`.", SECTIONS["mesh"], ()))
    out.append(("[particles]", "Particle schemes (every `sph-*` scheme) and the particle "
                "region of `hybrid`.", PARTICLE_PARAMS, ()))
    for name in SCHEMES:
        cls = get_scheme(name)
        out.append((f'[scheme] name = "{name}"', _paragraph(cls.__doc__), cls.PARAMS, ("name",)))
    for name, cls in TRANSPORTS.items():
        out.append((f'scheme.transport = "{name}" (sph-ale)',
                    f"{_paragraph(cls.__doc__)} Written as a name or as a table "
                    f'`{{ type = "{name}", ... }}`.', cls.PARAMS, ("type",)))
    for name, ic in INITIAL_CONDITIONS.items():
        params = RIEMANN_PARAMS if name == "riemann" else ic.params
        out.append((f'[initial] type = "{name}"', _initial_intro(ic), params, ("type",)))
        if name == "riemann":
            out.append(("[initial.left], [initial.right] (riemann)",
                        "Each side's primitive state.", STATE_1D, ()))
    for kind, params in BOUNDARY_TABLES.items():
        out.append((f'[boundary] TAG = {{ type = "{kind}", ... }}', BOUNDARY_INTROS[kind],
                    params, ("type",)))
    out.append(("[coupling] (hybrid)", "The interface between the cell region and the particle "
                "region of `scheme.name = \"hybrid\"` ([coupling.md](coupling.md)).",
                COUPLING_PARAMS, ()))
    return out


#: what each table form of a [boundary] entry is ([boundaries.md](boundaries.md))
BOUNDARY_INTROS = {
    "wall": "A slip wall, at rest or moving; on a particle domain a wall that is not a side of "
            "the box gives its shape (`shape`).",
    "inflow": "A prescribed outside state (supersonic inflow).",
    "characteristic": "A far field: the incoming Riemann invariants from the far-field state, "
                      "the outgoing ones from inside (subsonic inflow and outflow).",
    "nonreflecting": "A subsonic outlet (NSCBC): the inside state with its incoming wave set "
                     "from the inside gradients (a cell's, or a particle's one-sided gradient "
                     "for its side's buffers), the transverse terms included, and relaxed "
                     "towards `p` by `sigma` ([boundaries.md](boundaries.md)).",
}


def _initial_intro(ic) -> str:
    first = _paragraph(ic.primitive.__doc__ or getattr(ic.exact, "__doc__", None))
    exact = "Has an exact solution (scored: L1 in the run summary)." if ic.exact else \
        "No exact solution (no L1 in the summary)."
    return f"{first} {exact}".strip()


def _choices() -> list[str]:
    from hybrid.fluxes import FLUXES
    from hybrid.fluxes.reconstruction import LIMITERS
    from hybrid.particles.kernels import KERNELS
    from hybrid.schemes.sph_ale import LIMITERS as PAIR_LIMITERS
    from hybrid.time import INTEGRATORS

    lines = ["## Named choices", "",
             "| key | choices |", "|---|---|",
             f"| `scheme.flux` | {', '.join(f'`{k}`' for k in FLUXES)} |",
             f"| `scheme.limiter` (fv) | {', '.join(f'`{k}`' for k in LIMITERS)} |",
             f"| `scheme.limiter` (sph-ale) | {', '.join(f'`{k}`' for k in PAIR_LIMITERS)} |",
             f"| `particles.kernel` | {', '.join(f'`{k}`' for k in KERNELS)} |",
             f"| `time.integrator` | {', '.join(f'`{k}`' for k in INTEGRATORS)} |",
             "| `boundary.TAG` | `transmissive`, `wall`, `periodic`, or a table of type `wall`, "
             "`inflow`, `characteristic` or `nonreflecting` |", ""]
    return lines


def case_keys_markdown() -> str:
    """The Markdown text of docs/case-keys.md."""
    lines = ["# Case keys", "",
             "<!-- generated by `python -m hybrid.docs` from the parameter lists in the code; "
             "do not edit by hand -->", "",
             "A case is a TOML file. Every key below has the default shown unless it is marked "
             "**required**; an unknown key, a wrong type or a non-physical value stops the run "
             "with one line naming the key (exit code 2). `hybrid run CASE --set "
             "section.key=value` overrides any key. The resolved case, with every default "
             "filled in, is written beside the output as `case.toml`. Which sections apply "
             "depends on the scheme: `[mesh]` for `fv`, `[particles]` for the particle "
             "schemes. What the keys mean in the equations: [schemes.md](schemes.md), "
             "[particles.md](particles.md), [fluxes.md](fluxes.md), [ale.md](ale.md), "
             "[time.md](time.md).", ""]
    for title, intro, params, skip in registries():
        lines += [f"## {title}", ""]
        if intro:
            lines += [intro, ""]
        lines += _table(params, skip) + [""]
    lines += _choices()
    return "\n".join(lines)


def undocumented() -> list[str]:
    """'section: key' of every declared key without a doc string (selectors excepted)."""
    return [f"{title}: {key}" for title, _, params, skip in registries()
            for key, p in params.items() if key not in skip and key not in SELECTORS
            and not p.doc.strip()]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hybrid.docs", description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true",
                    help="exit 1 if docs/case-keys.md differs from the generated text")
    a = ap.parse_args(argv)
    text = case_keys_markdown()
    if a.check:
        current = CASE_KEYS.read_text(encoding="utf-8") if CASE_KEYS.is_file() else ""
        if current != text:
            print(f"{CASE_KEYS} is out of date: run python -m hybrid.docs", file=sys.stderr)
            return 1
        return 0
    CASE_KEYS.parent.mkdir(parents=True, exist_ok=True)
    CASE_KEYS.write_text(text, encoding="utf-8")
    print(CASE_KEYS)
    return 0


if __name__ == "__main__":
    sys.exit(main())
