"""The boundaries of a particle domain, built from the case: walls (sides of the box and
shaped walls), open sides with their buffers, periodic axes; the initial particle set that
fills the fluid region.

The domain is the box ``particles.bounds``; each side is periodic, a wall or open
(``hybrid.boundary.spec``: the same [boundary] table as for cells). Walls that are not sides
(bodies, containers) give their shape. Particles fill the lattice cells of the box whose
centres lie in the fluid at least ``clearance`` spacings from every wall; open sides get
buffer layers beyond them (``hybrid.boundary.openings``).

Wall treatments (``scheme.walls``): ``ghost`` (mirror images; planar sides only) or ``weak``
(the boundary term of the weak form; any shape) -- see ``hybrid.boundary.walls``.
"""
from __future__ import annotations

import math

import numpy as np

from hybrid.boundary.geometry import AXIS_NAMES, shaped_wall, side_wall
from hybrid.boundary.openings import assign_sides, open_sides
from hybrid.boundary.spec import SIDES, condition, kind as cond_kind
from hybrid.boundary.states import CODES
from hybrid.errors import CaseError
from hybrid.particles.population import BUFFER, FLUID

WALL_METHODS = ("ghost", "weak")


class ParticleBoundaries:
    """Walls, open sides and periodic axes of a particle domain (see module doc).

    bounds (dim, 2); periodic (dim,) bool; cell (dim,) the lattice spacings; boundary the
    resolved [boundary] table; method 'ghost' | 'weak'."""

    def __init__(self, case, law, bounds, periodic, cell, method, clearance=0.25):
        self.dim = dim = law.dim
        self.bounds = np.asarray(bounds, dtype=float)
        self.periodic = np.asarray(periodic, dtype=bool)
        self.cell = np.asarray(cell, dtype=float)
        self.method = method
        self.clearance = float(clearance)
        boundary = case["boundary"]
        ds = 0.5 * float(np.min(self.cell))
        side_names = [f"{AXIS_NAMES[a]}{e}" for a in range(dim) for e in ("min", "max")]
        for tag in boundary:
            if tag == "default" or tag in side_names:
                continue
            if tag in SIDES:
                raise CaseError(f"boundary.{tag}: a {dim}D domain has no side '{tag}'")
            spec = boundary[tag]
            if cond_kind(spec) != "wall" or not isinstance(spec, dict) or not spec["shape"]:
                raise CaseError(f"boundary.{tag}: a particle domain has the sides "
                                f"{', '.join(side_names)}; any other boundary must be a wall "
                                "with a shape (e.g. {type = 'wall', shape = 'circle', ...})")
        self.walls = []
        wall_sides = set()
        for a in range(dim):
            if self.periodic[a]:
                continue
            for sign, name in ((-1, f"{AXIS_NAMES[a]}min"), (1, f"{AXIS_NAMES[a]}max")):
                spec = condition(boundary, name)
                if cond_kind(spec) == "wall":
                    vel = np.zeros(dim)
                    if isinstance(spec, dict):
                        if spec["shape"]:
                            raise CaseError(f"boundary.{name}: a side of the box is a plane; "
                                            "'shape' is for walls that are not sides")
                        v = np.atleast_1d(np.asarray(spec["velocity"], dtype=float))
                        if v.size > dim:
                            raise CaseError(f"boundary.{name}: velocity has more than {dim} components")
                        vel[:v.size] = v
                    wall_sides.add(name)
                    self.walls.append((name, a, sign, vel))
        self.wall_tags = wall_sides
        try:
            self.sides = open_sides(self.bounds, boundary, self.periodic, law, self.cell, wall_sides)
        except ValueError as e:
            raise CaseError(f"boundary: {e}") from None
        for s in self.sides:
            if s.code == 2 or s.code == 3:  # inflow, characteristic: the state must be physical
                if not (s.data[0] > 0 and s.data[dim + 1] > 0):  # rho, v (dim), p
                    raise CaseError(f"boundary.{s.tag}: the state needs rho > 0 and p > 0")
        self._case = case
        self._ds = ds
        self._built = {}
        self.shaped = []
        for tag, spec in boundary.items():
            if tag == "default" or tag in side_names:
                continue
            self.shaped.append(shaped_wall(tag, spec, dim, ds, case))
        if method == "ghost" and self.shaped:
            raise CaseError(f"boundary.{self.shaped[0].tag}: ghost walls mirror across planes "
                            "(the sides of the box); use scheme.walls = 'weak' for shaped walls")
        for wl in self.shaped:
            inside = np.all((wl.centroids >= self.bounds[:, 0] - 1e-12)
                            & (wl.centroids <= self.bounds[:, 1] + 1e-12), axis=1)
            if not inside.any():
                raise CaseError(f"boundary.{wl.tag}: the wall lies outside the domain "
                                f"particles.bounds = {self.bounds.tolist()}")

    # -- walls as geometry -----------------------------------------------------------
    def side_walls(self, depth):
        """The wall sides as ``Wall`` objects whose elements extend ``depth`` (dim,) into the
        buffer zones of adjacent open sides."""
        out = []
        for name, a, sign, vel in self.walls:
            ext = np.zeros(self.dim)
            for s in self.sides:
                if s.axis != a:
                    ext[s.axis] = max(ext[s.axis], depth)
            out.append(side_wall(name, a, sign, self.bounds, self._ds, vel, ext))
        return out

    def all_walls(self, depth=0.0):
        """The walls (sides, then shaped), built once per depth."""
        key = float(depth)
        if key not in self._built:
            self._built[key] = self.side_walls(depth) + self.shaped
        return self._built[key]

    @property
    def has_walls(self) -> bool:
        return bool(self.walls or self.shaped)

    def nearest_wall(self, x, t=0.0):
        """(distance (N,), unit normal out of the fluid (N, dim), wall velocity (N, dim)) of
        the nearest wall of each point at time t (distance inf where there is no wall)."""
        n, dim = x.shape
        d = np.full(n, np.inf)
        nrm = np.zeros((n, dim))
        vel = np.zeros((n, dim))
        for wl in self.all_walls():
            y = x - t * wl.velocity
            dk = wl.distance(y)
            closer = dk < d
            if closer.any():
                d[closer] = dk[closer]
                nrm[closer] = wl.normal_at(y[closer])
                vel[closer] = wl.velocity
        return d, nrm, vel

    def wall_distance(self, x, t=0.0) -> np.ndarray:
        """Signed distance (> 0 in the fluid) to the nearest wall at time t (inf: none)."""
        d = np.full(x.shape[0], np.inf)
        for wl in self.all_walls():
            d = np.minimum(d, wl.distance(x - t * wl.velocity))
        return d

    # -- the initial set -------------------------------------------------------------
    def initial_particles(self, counts, perturbation, seed, layers):
        """(x, kind, side): the lattice cells of the box in the fluid, perturbed by up to
        ``perturbation`` spacings (fluid only; none closer to a wall than the clearance),
        and ``layers`` buffer layers beyond every open side."""
        dim = self.dim
        axes = []
        for a in range(dim):
            lo, hi = self.bounds[a]
            if not hi > lo:
                raise CaseError(f"particles.bounds: axis {a} needs lo < hi, got {self.bounds[a].tolist()}")
            n = counts[a]
            k = np.arange(n)
            if not self.periodic[a]:
                lo_open = any(s.axis == a and s.sign < 0 for s in self.sides)
                hi_open = any(s.axis == a and s.sign > 0 for s in self.sides)
                k = np.arange(-layers if lo_open else 0, n + (layers if hi_open else 0))
            axes.append(lo + (k + 0.5) * (hi - lo) / n)
        g = np.meshgrid(*axes, indexing="ij")
        x = np.stack([c.ravel() for c in g], axis=1)
        side = assign_sides(x, self.sides)
        # a point beyond two open sides belongs to the deepest; points beyond a wall side
        # (the corner of an open side and a wall) are dropped
        for name, a, sign, _ in self.walls:
            c = self.bounds[a, 0] if sign < 0 else self.bounds[a, 1]
            inside = sign * (x[:, a] - c) < 0
            x, side = x[inside], side[inside]
        kind = np.where(side >= 0, BUFFER, FLUID).astype(np.int8)
        fluid = kind == FLUID
        if perturbation > 0.0:
            rng = np.random.default_rng(seed)
            shift = rng.uniform(-perturbation, perturbation, size=x.shape) * self.cell
            x[fluid] += shift[fluid]
        if self.shaped:
            dmin = self.clearance * float(np.min(self.cell))
            d = np.full(x.shape[0], np.inf)
            for wl in self.shaped:
                d = np.minimum(d, wl.distance(x))
            keep = d >= dmin
            x, kind, side = x[keep], kind[keep], side[keep]
        if not np.any(kind == FLUID):
            raise CaseError("particles: no particle lies in the fluid region (check the walls' "
                            "shapes against particles.bounds)")
        return np.ascontiguousarray(x), kind, side

    def check_inside(self, x, kind, t, where="particles"):
        """Raise if a fluid particle lies inside a wall (beyond a wall side, or inside a
        body / outside a container)."""
        if not self.has_walls:
            return
        fluid = kind == FLUID
        d = self.wall_distance(x[fluid], t)
        if np.any(d < 0.0):
            k = int(np.argmin(d))
            raise CaseError(f"{where}: a fluid particle lies inside a wall at "
                            f"{np.round(x[fluid][k], 6).tolist()} (distance {d[k]:.3g})")

    def describe(self) -> str:
        parts = [f"{n}: wall ({self.method})" for n, *_ in self.walls]
        parts += [f"{w.tag}: wall ({self.method}, shaped)" for w in self.shaped]
        names = {v: k for k, v in CODES.items()}
        parts += [f"{s.tag}: open ({names[s.code]})" for s in self.sides]
        return "; ".join(parts) if parts else "periodic"


def buffer_layers(kernel, eta, margin=0.1):
    """Buffer layers beyond an open side at the start: two kernel supports (``zone_depth``)."""
    return int(math.ceil(2.0 * (1.0 + margin) * kernel.support * eta)) + 1
