"""The interface every scheme implements (the time loop in ``hybrid.run`` sees only this).

State: a dict of arrays. Integrated keys are those ``rhs`` returns; for every scheme
``wU`` (N, nvar) is the extensive conserved state w_i U_i, and ``outflow`` (nvar,) the
time integral of what left through boundaries, so that ``totals + outflow`` is constant
to round-off (the conservation balance the summary reports).
"""
from __future__ import annotations

from contextlib import contextmanager
from typing import NamedTuple

import numpy as np

from hybrid.mpi.comm import SERIAL


class Violation(NamedTuple):
    """The first unphysical point of a state (``Scheme.unphysical``): its region ("cell",
    "particle"), index, position, what is wrong (e.g. "density", "non-finite wU") and value."""

    region: str
    index: int
    position: np.ndarray
    what: str
    value: float


class Scheme:
    name: str = ""
    DOMAIN: str = "mesh"  # or "particles": the case section that describes the points
    PARAMS: dict = {}
    DOMAIN_PARAMS: dict = {}
    #: True when sum_i w_i U_i changes only through boundaries (pair exchanges G_ji = -G_ij)
    CONSERVATIVE: bool = True
    #: True when ``first_order`` is implemented (time.positivity_fallback = 'first_order')
    FIRST_ORDER_FALLBACK: bool = False

    law = None
    #: the communicator its reductions go over (an MPI rank's scheme: ``hybrid.mpi``)
    comm = SERIAL

    @classmethod
    def from_case(cls, case: dict, law):
        raise NotImplementedError

    # -- state ---------------------------------------------------------------------
    def initial_state(self, primitive_at) -> dict:
        """``primitive_at(x) -> W`` gives the initial primitive states at points x."""
        raise NotImplementedError

    def rhs(self, state: dict, t: float) -> dict:
        raise NotImplementedError

    def prepare_step(self, state: dict, t: float, dt: float) -> None:
        """Called once before each step with its dt (default: nothing)."""

    def after_stage(self, state: dict, t: float) -> None:
        """Refresh derived arrays after an integrator stage (default: nothing)."""

    def between_steps(self, state: dict, t: float) -> dict:
        """Called after every accepted step with its end time; returns the state to go on
        with. Where the point set changes (particles created at inlets, removed at outlets,
        a coupling band), it happens here and only here, with what is created or removed
        booked in the state (default: the state unchanged)."""
        return state

    def max_dt(self, state: dict, cfl: float) -> float:
        raise NotImplementedError

    # -- views -----------------------------------------------------------------------
    def points(self, state: dict) -> np.ndarray:
        raise NotImplementedError

    def weights(self, state: dict) -> np.ndarray:
        raise NotImplementedError

    def primitive(self, state: dict) -> np.ndarray:
        U = state["wU"] / self.weights(state)[:, None]
        return self.law.cons_to_prim(U)

    def extensive(self, state: dict) -> np.ndarray:
        """w_i U_i (N, nvar) of every point the totals count."""
        return state["wU"]

    def totals(self, state: dict) -> np.ndarray:
        """sum_i w_i U_i (mass, momentum, energy)."""
        return column_sums(state["wU"])

    def total_outflow(self, state: dict) -> np.ndarray:
        """What has left through the boundaries so far (over all ranks)."""
        return np.asarray(state.get("outflow", np.zeros(self.law.nvar)), dtype=np.float64)

    def diagnostics(self, state: dict) -> dict:
        """Scheme-specific figures of a state for the run summary (default: none)."""
        return {}

    def snapshot(self, state: dict) -> dict:
        """Arguments of ``RunWriter.snapshot``: points, cells, cell_data, point_data."""
        raise NotImplementedError

    def l1_errors(self, state: dict, exact, t: float) -> dict[str, float]:
        """L1 errors against the exact solution, weighted by w (docs/errors.md)."""
        x = self.points(state)
        w = self.weights(state)
        W = self.primitive(state)
        We = exact(x, t)
        return weighted_l1(W, We, w, self.law.dim)

    def provenance(self) -> dict[str, str]:
        return {"scheme": self.name}

    # -- the guard (``hybrid.run``) -----------------------------------------------------
    def unphysical(self, state: dict) -> Violation | None:
        """The first point of ``state`` that is not physical, or None: a non-finite entry of
        any per-point float array (positions before anything is computed from them), then a
        non-positive or non-finite volume, density or pressure."""
        v = self.non_finite(state)
        return v if v is not None else self.non_positive(state)

    def _region(self) -> str:
        return "cell" if self.DOMAIN == "mesh" else "particle"

    def non_finite(self, state: dict) -> Violation | None:
        """The first row of a per-point float array of ``state`` with a non-finite entry."""
        n = int(state["wU"].shape[0])
        for key, a in state.items():
            a = np.asarray(a)
            if a.dtype.kind == "f" and a.ndim and a.shape[0] == n:
                rows = ~np.isfinite(a.reshape(n, -1)).all(axis=1)
                if rows.any():
                    i = int(np.argmax(rows))
                    row = a.reshape(n, -1)[i]
                    return Violation(self._region(), i, self._position(state, i),
                                     f"a non-finite {key}", float(row[~np.isfinite(row)][0]))
        return None

    def non_positive(self, state: dict) -> Violation | None:
        """The first point whose volume, density or pressure is not positive and finite."""
        region = self._region()
        W = self.primitive(state)
        checks = (("volume", np.asarray(self.weights(state))), ("density", W[:, 0]),
                  ("pressure", W[:, -1]))
        bad = np.stack([~((v > 0.0) & np.isfinite(v)) for _, v in checks])
        if not bad.any():
            return None
        i = int(np.argmax(bad.any(axis=0)))
        what, v = checks[int(np.argmax(bad[:, i]))]
        return Violation(region, i, self._position(state, i), what, float(v[i]))

    def _position(self, state, i) -> np.ndarray:
        x = state["x"] if "x" in state else self.points(state)
        return np.asarray(x[i], dtype=np.float64)

    @contextmanager
    def first_order(self):
        """Within the block, steps use the first-order scheme (the positivity fallback of
        time.positivity_fallback = 'first_order'); schemes that have it set
        FIRST_ORDER_FALLBACK and override this."""
        raise NotImplementedError(f"scheme '{self.name}' has no first-order fallback")
        yield

    # -- checkpoints (``hybrid.io.checkpoint``) ----------------------------------------
    def checkpoint_arrays(self, state: dict) -> dict[str, np.ndarray]:
        """What the next steps depend on beyond the state dict, as named arrays: warm
        starts (smoothing-length guesses, closure multipliers), reused neighbour candidates,
        caches whose reuse is history-dependent. Called between two steps; restoring them
        (``restore_arrays``) into a scheme built from the same case must make the run go on
        bit for bit. Default: nothing (the state dict is everything)."""
        return {}

    def restore_arrays(self, arrays: dict[str, np.ndarray], state: dict) -> None:
        """Install what ``checkpoint_arrays`` returned, for the restored ``state``
        (default: nothing)."""

    def checkpoint_state(self, state: dict) -> dict:
        """The state as a checkpoint stores it: the rows this process owns (an MPI rank's
        scheme drops its halo rows and sums the outflow over ranks; default: all of it)."""
        return state

    def restrict(self, state: dict, gid: dict[str, np.ndarray]) -> dict:
        """The rows of a checkpoint's whole ``state`` (keyed on global ids ``gid``) that this
        process holds (default: all of them)."""
        return state

    def point_sets(self, state: dict) -> dict[str, int]:
        """The point sets whose rows the state arrays index, name -> number of rows (a
        checkpoint stores a global id per row of each; default: one set, "points")."""
        return {"points": int(state["wU"].shape[0])}

    def row_sets(self, state: dict) -> dict[str, str]:
        """For each state key, the point set its rows index ("" for arrays that are not per
        point, such as ``outflow``): by default the set whose size is the array's length
        (schemes whose sets may have equal sizes, like a hybrid, override this)."""
        by_size = {n: name for name, n in self.point_sets(state).items()}
        return {k: by_size.get(np.shape(v)[0], "") if np.ndim(v) else "" for k, v in state.items()}

    def global_ids(self, state: dict) -> dict[str, np.ndarray]:
        """Global id of every row of each point set: the state's ``gid`` when it has one,
        else 0..n-1 (until points are created or removed)."""
        if "gid" in state:
            return {"points": np.asarray(state["gid"], dtype=np.int64)}
        return {name: np.arange(n, dtype=np.int64) for name, n in self.point_sets(state).items()}


def prefixed(prefix: str, arrays: dict) -> dict:
    """``arrays`` with every key prefixed (``unprefixed`` inverts): checkpoint groups."""
    return {prefix + k: v for k, v in arrays.items()}


def unprefixed(prefix: str, arrays: dict) -> dict:
    return {k[len(prefix):]: v for k, v in arrays.items() if k.startswith(prefix)}


def column_sums(a, rows=None) -> np.ndarray:
    """sum over rows of a (N, k) (or of a[rows]), per column, by pairwise summation (numpy's
    reduction along a contiguous axis): an error of O(log N) ulps, where the plain axis-0 sum
    of a C-ordered array accumulates row by row with O(N) ulps, which at 10^5 points would
    hide a conservation drift of 1e-12 behind round-off of the measurement itself."""
    a = a if rows is None else a[rows]
    return np.ascontiguousarray(a.T).sum(axis=1)


def weighted_l1(W, We, w, dim) -> dict[str, float]:
    """sum_i w_i |f_i - f_exact_i| / sum_i w_i for density, velocity (|.|) and pressure."""
    wsum = w.sum()
    dv = np.linalg.norm(W[:, 1:1 + dim] - We[:, 1:1 + dim], axis=1)
    return {
        "density": float((w * np.abs(W[:, 0] - We[:, 0])).sum() / wsum),
        "velocity": float((w * dv).sum() / wsum),
        "pressure": float((w * np.abs(W[:, -1] - We[:, -1])).sum() / wsum),
    }
