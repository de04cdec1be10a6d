"""A checkpoint of an MPI run is the file of a serial run: every rank's owned rows gathered on
rank 0 and sorted by global id, so that a run on any number of ranks (one included) reads
it back (``Scheme.restrict`` picks each rank's rows by global id)."""
from __future__ import annotations

import numpy as np


def gather_state(comm, state: dict, rows: dict[str, str], gid: dict[str, np.ndarray]):
    """(state, gid) of the whole run on rank 0, rows sorted by global id; (None, None) on the
    other ranks. Arrays that are not per point (rows "") are rank 0's."""
    parts = comm.gather((state, gid))
    if not comm.root:
        return None, None
    order = {}
    whole_gid = {}
    for name in gid:
        ids = np.concatenate([g[name] for _, g in parts])
        order[name] = np.argsort(ids, kind="stable")
        whole_gid[name] = ids[order[name]]
    whole = {}
    for key, value in state.items():
        name = rows.get(key, "")
        if name:
            whole[key] = np.concatenate([np.asarray(s[key]) for s, _ in parts])[order[name]]
        else:
            whole[key] = value
    return whole, whole_gid
