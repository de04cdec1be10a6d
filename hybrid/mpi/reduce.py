"""Reductions of figures over the owned points of every rank."""
from __future__ import annotations

import numpy as np


def global_weighted_l1(comm, W, We, w, dim) -> dict[str, float]:
    """sum_i w_i |f_i - f_exact_i| / sum_i w_i over every rank's rows (``weighted_l1`` of
    ``hybrid.schemes.base``, its sums taken over ranks)."""
    dv = np.linalg.norm(W[:, 1:1 + dim] - We[:, 1:1 + dim], axis=1)
    sums = comm.sum(np.array([(w * np.abs(W[:, 0] - We[:, 0])).sum(), (w * dv).sum(),
                              (w * np.abs(W[:, -1] - We[:, -1])).sum(), w.sum()]))
    return {"density": float(sums[0] / sums[3]), "velocity": float(sums[1] / sums[3]),
            "pressure": float(sums[2] / sums[3])}
