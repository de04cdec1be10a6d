"""Boundary conditions of finite-volume cells: a ghost state on every boundary face.

The boundary flux |A| g(n, W, W_g; 0) of a face with inside state W leaves the cell (it is
booked in ``outflow``); W_g is the outside state of the face's condition
(``hybrid.boundary.states``: transmissive, wall at rest or moving, inflow, characteristic
far field). Periodic faces are ordinary interior pairs made by ``hybrid.mesh``.
"""
from __future__ import annotations

import numpy as np

from hybrid.boundary.spec import condition, kind
from hybrid.boundary.states import (CHARACTERISTIC, CODES, COUPLED, INFLOW, TRANSMISSIVE,
                                    WALL, condition_row, ghost_state_row, ghost_states)
from hybrid.errors import CaseError

__all__ = ["boundary_arrays", "ghost_state_row", "ghost_states", "CODES", "TRANSMISSIVE",
           "WALL", "INFLOW", "CHARACTERISTIC", "COUPLED"]


def boundary_arrays(case_boundary: dict, btag: np.ndarray, tag_names: dict, law, periodic_tags=()):
    """Per-face type codes and data rows (inflow or far-field state, wall velocity) from the
    case's [boundary] table; a name the mesh does not have is an error."""
    known = set(tag_names) | set(periodic_tags) | {"default"}
    for tag in case_boundary:
        if tag not in known:
            raise CaseError(f"boundary.{tag}: the mesh has no boundary named '{tag}'; "
                            f"its boundaries are: {', '.join(sorted(tag_names)) or '(none)'}")
    nb = btag.shape[0]
    btype = np.zeros(nb, dtype=np.int64)
    data = np.zeros((nb, law.nvar + 2))
    for tag, code in tag_names.items():
        spec = condition(case_boundary, tag)
        mask = btag == code
        if kind(spec) == "periodic":
            if tag not in periodic_tags and mask.any():
                raise CaseError(f"boundary.{tag} = 'periodic': the mesh has no periodic partner "
                                f"for '{tag}' (periodic sides are paired by axis: xmin/xmax, ...)")
            continue
        try:
            btype[mask], data[mask] = condition_row(spec, law)
        except ValueError as e:
            raise CaseError(f"boundary.{tag}: {e}") from None
    return btype, data
