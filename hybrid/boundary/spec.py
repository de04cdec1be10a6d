"""The [boundary] table of a case: one meaning for cells and particles.

Each entry names a boundary (a mesh tag, a side of a box domain ``xmin ... zmax``, or a
body or container that particles need the shape of) and gives its condition, as a name or
as a table; ``default`` applies to every boundary not listed:

    transmissive                  zero gradient: the outside state is the inside one
    wall | {type = "wall", velocity = [..]}     slip wall, at rest or moving (a piston)
    {type = "inflow", rho, velocity, p}         prescribed outside state (supersonic inflow)
    {type = "characteristic", rho, velocity, p} far field: the Riemann invariants
                                  u_n -+ 2c/(gamma-1) leaving the domain come from inside, those
                                  entering from the far-field state, entropy and tangential
                                  velocity from the upwind side (subsonic inflow and outflow,
                                  non-reflecting for waves along the normal)
    {type = "nonreflecting", rho, velocity, p, sigma, length}   subsonic outlet (NSCBC): the
                                  inside state, its incoming wave set from the inside
                                  gradients with the transverse terms and a relaxation sigma
                                  towards p over the domain length (cells: the ghost; particles:
                                  the buffers, ``hybrid.boundary.openings``)
    periodic                      paired with the opposite side of its axis (both sides)

Finite volumes apply the condition through a ghost state on each boundary face; particles
through mirror or weak walls and through buffer particles beyond open sides, whose state is
the same ghost state (``hybrid.boundary.states``). A wall that is not a side of the box of
a particle domain gives its shape (``shape`` = circle | sphere | box | polygon | mesh, see
``hybrid.boundary.geometry``); finite volumes take their walls from the mesh.
"""
from __future__ import annotations

from hybrid.errors import CaseError
from hybrid.io.params import NUMBER, VECTOR, Param, fill_section, nonnegative, positive

SIDES = ("xmin", "xmax", "ymin", "ymax", "zmin", "zmax")
AXES = {"x": 0, "y": 1, "z": 2}
NAMED = ("transmissive", "wall", "periodic")
TABLES = ("wall", "inflow", "characteristic", "nonreflecting")

_STATE = {
    "rho": Param(None, NUMBER, "density", positive),
    "velocity": Param(None, VECTOR, "velocity (vector or its x component)"),
    "p": Param(None, NUMBER, "pressure", positive),
}

SHAPE = {
    "shape": Param("", str, "particle walls that are not box sides: circle | sphere | box | "
                   "polygon | mesh"),
    "fluid": Param("outside", str, "where the fluid is: outside the shape (a body) or inside "
                   "it (a container)"),
    "center": Param([0.0, 0.0, 0.0], list, "circle/sphere centre"),
    "radius": Param(0.0, NUMBER, "circle/sphere radius"),
    "lower": Param([0.0, 0.0, 0.0], list, "box shape: lower corner"),
    "upper": Param([0.0, 0.0, 0.0], list, "box shape: upper corner"),
    "points": Param([], list, "polygon shape: vertices [[x, y], ...] (counter-clockwise)"),
    "file": Param("", str, "mesh shape: a gmsh/meshio file of the surface (lines in 2D, "
                  "triangles in 3D), relative to the case file"),
}

PARAMS = {
    "wall": {"type": Param("wall", str),
             "velocity": Param([0.0], VECTOR, "wall velocity (a moving wall or piston)"),
             **SHAPE},
    "inflow": {"type": Param("inflow", str), **_STATE},
    "characteristic": {"type": Param("characteristic", str), **_STATE,
                       "relaxation": Param(1.0, NUMBER, "weight kappa in [0, 1] of the far field in "
                                           "the incoming invariant: 1 anchors the mean state (and "
                                           "reflects what leaves with a transverse structure, such as "
                                           "a vortex), 0 reflects nothing and anchors nothing",
                                           lambda v: None if 0.0 <= v <= 1.0 else "must be in [0, 1]")},
    "nonreflecting": {"type": Param("nonreflecting", str), **_STATE,
                      "sigma": Param(0.05, NUMBER, "relaxation sigma of the pressure towards p in the "
                                     "incoming wave, K = sigma (1 - M^2) c / length (0: none, the "
                                     "mean pressure is left free; more anchors it and reflects "
                                     "more of what leaves)", nonnegative),
                      "length": Param(None, NUMBER, "the domain's length L along the outlet's "
                                      "normal, in K", positive)},
}


def resolve_boundary(given) -> dict:
    """Validate a [boundary] table: every entry becomes a name or a filled table."""
    if not isinstance(given, dict):
        raise CaseError(f"boundary must be a table of name = condition, got {given!r}")
    out = {"default": "transmissive"}
    for tag, spec in given.items():
        where = f"boundary.{tag}"
        if isinstance(spec, str):
            if spec not in NAMED:
                raise CaseError(f"{where}: '{spec}' is not a boundary condition; choose one of: "
                                f"{', '.join(NAMED)}, or a table {{type = 'inflow' | "
                                "'characteristic' | 'nonreflecting', rho, velocity, p}")
            out[tag] = spec
        elif isinstance(spec, dict):
            kind = spec.get("type")
            if kind not in TABLES:
                raise CaseError(f"{where}: a table condition needs type = one of: {', '.join(TABLES)}")
            out[tag] = fill_section(where, spec, PARAMS[kind])
            if kind == "wall" and out[tag]["fluid"] not in ("outside", "inside"):
                raise CaseError(f"{where}: 'fluid' must be 'outside' or 'inside', got "
                                f"{out[tag]['fluid']!r}")
        else:
            raise CaseError(f"{where}: expected a condition name or table, got {spec!r}")
    if out["default"] == "periodic":
        raise CaseError("boundary.default: 'periodic' pairs two sides; name them, e.g. "
                        "xmin = 'periodic' and xmax = 'periodic'")
    return out


def kind(spec) -> str:
    """The condition name of an entry ('wall', 'inflow', ...)."""
    return spec if isinstance(spec, str) else spec["type"]


def condition(boundary: dict, tag: str):
    """The entry that applies to boundary ``tag`` (its own, else the default)."""
    return boundary.get(tag, boundary.get("default", "transmissive"))


def periodic_axes(boundary: dict, listed, dim: int, where: str) -> list[int]:
    """The periodic axes of a domain: those listed in ``where`` (mesh.periodic or
    particles.periodic) and those whose two sides are 'periodic' in [boundary] -- one
    mechanism, two spellings. A side marked periodic without its partner is an error."""
    axes = set()
    for ax in listed:
        if ax not in AXES or AXES[ax] >= dim:
            raise CaseError(f"{where}: '{ax}' is not an axis of a {dim}D domain")
        axes.add(AXES[ax])
    for name, a in AXES.items():
        lo, hi = f"{name}min", f"{name}max"
        marks = [kind(boundary[s]) == "periodic" if s in boundary else False for s in (lo, hi)]
        if any(marks) and a >= dim:
            raise CaseError(f"boundary.{lo if marks[0] else hi}: a {dim}D domain has no {name} axis")
        if marks[0] != marks[1]:
            raise CaseError(f"boundary.{lo if marks[0] else hi} = 'periodic' needs "
                            f"boundary.{hi if marks[0] else lo} = 'periodic' too")
        if marks[0]:
            axes.add(a)
        elif a in axes and any(s in boundary for s in (lo, hi)):
            s = lo if lo in boundary else hi
            raise CaseError(f"boundary.{s} = '{kind(boundary[s])}' contradicts the periodic "
                            f"axis '{name}' of {where}")
    return sorted(axes)
