"""Initial conditions, by name (``initial.type`` in a case).

Each entry declares its parameters (validated like every case key), builds primitive
states W (N, nvar) at points x (N, dim), and, when the problem has one, returns its
exact solution ``exact(x, t) -> W`` used for scoring and plots.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from hybrid.errors import CaseError
from hybrid.io.params import NUMBER, VECTOR, Param, fill_section, nonnegative, numbers, positive

AXES = {"x": 0, "y": 1, "z": 2}

STATE_1D = {
    "rho": Param(None, NUMBER, "density", positive),
    "u": Param(0.0, NUMBER, "velocity along the axis"),
    "p": Param(None, NUMBER, "pressure", positive),
}


@dataclass(frozen=True)
class InitialCondition:
    params: dict[str, Param]
    primitive: Callable  # (x, cfg, law) -> W
    exact: Callable | None = None  # (cfg, law) -> exact(x, t) -> W
    resolve: Callable | None = None  # (where, given) -> filled cfg, for nested tables


def _vector(value, dim, where):
    v = np.zeros(dim)
    value = np.atleast_1d(np.asarray(value, dtype=float))
    if value.size > dim:
        raise CaseError(f"{where}: vector {value.tolist()} has more than {dim} components")
    v[: value.size] = value
    return v


def _axis(cfg, law, where="initial"):
    a = AXES.get(cfg["axis"])
    if a is None or a >= law.dim:
        raise CaseError(f"{where}: 'axis' must be one of {list(AXES)[: law.dim]}, got {cfg['axis']!r}")
    return a


# --- Riemann problem (shock tubes) --------------------------------------------------

def _riemann_resolve(where, given):
    cfg = fill_section(where, given, RIEMANN_PARAMS)
    for side in ("left", "right"):
        cfg[side] = fill_section(f"{where}.{side}", cfg[side], STATE_1D)
    return cfg


def _riemann_primitive(x, cfg, law):
    a = _axis(cfg, law)
    W = np.zeros((x.shape[0], law.nvar))
    left = x[:, a] < cfg["x0"]
    for mask, s in ((left, cfg["left"]), (~left, cfg["right"])):
        W[mask, 0] = s["rho"]
        W[mask, 1 + a] = s["u"]
        W[mask, -1] = s["p"]
    return W


def _riemann_exact(cfg, law):
    from hybrid.exact import RiemannProblem

    a = _axis(cfg, law)
    L, R = cfg["left"], cfg["right"]
    rp = RiemannProblem(left=(L["rho"], L["u"], L["p"]), right=(R["rho"], R["u"], R["p"]),
                        gamma=law.gamma, x0=cfg["x0"])

    def exact(x, t):
        sol = rp.solution(np.asarray(x)[:, a], t)
        W = np.zeros((x.shape[0], law.nvar))
        W[:, 0] = sol["density"]
        W[:, 1 + a] = sol["velocity"]
        W[:, -1] = sol["pressure"]
        return W

    exact.riemann = rp
    exact.axis = a
    return exact


RIEMANN_PARAMS = {
    "type": Param("riemann", str),
    "x0": Param(0.5, NUMBER, "position of the initial discontinuity"),
    "axis": Param("x", str, "direction of the tube: x, y or z"),
    "left": Param(None, dict, "left state {rho, u, p}"),
    "right": Param(None, dict, "right state {rho, u, p}"),
}

# --- uniform flow ---------------------------------------------------------------------

UNIFORM_PARAMS = {
    "type": Param("uniform", str),
    "rho": Param(1.0, NUMBER, "density", positive),
    "velocity": Param([0.0], VECTOR, "velocity vector"),
    "p": Param(1.0, NUMBER, "pressure", positive),
}


def _uniform_primitive(x, cfg, law):
    W = np.zeros((x.shape[0], law.nvar))
    W[:, 0] = cfg["rho"]
    W[:, 1:-1] = _vector(cfg["velocity"], law.dim, "initial.velocity")
    W[:, -1] = cfg["p"]
    return W


def _uniform_exact(cfg, law):
    return lambda x, t: _uniform_primitive(np.asarray(x), cfg, law)


# --- isentropic vortex -----------------------------------------------------------------

VORTEX_PARAMS = {
    "type": Param("isentropic_vortex", str),
    "beta": Param(5.0, NUMBER, "vortex strength", nonnegative),
    "center": Param([5.0, 5.0], list, "initial centre", numbers),
    "velocity": Param([1.0, 1.0], VECTOR, "free-stream velocity"),
    "rho": Param(1.0, NUMBER, "free-stream density", positive),
    "p": Param(1.0, NUMBER, "free-stream pressure", positive),
    "period": Param([10.0, 10.0], list, "periodic box lengths (for the exact solution)", numbers),
}


def _vortex(cfg, law):
    from hybrid.exact import IsentropicVortex

    if law.dim != 2:
        raise CaseError("initial: the isentropic vortex needs physics.dim = 2")
    return IsentropicVortex(beta=cfg["beta"], center=tuple(cfg["center"]),
                            velocity=tuple(cfg["velocity"]), rho_inf=cfg["rho"],
                            p_inf=cfg["p"], period=tuple(cfg["period"]), gamma=law.gamma)


def _vortex_exact(cfg, law):
    v = _vortex(cfg, law)
    return lambda x, t: v.primitive(np.asarray(x), t)


def _vortex_primitive(x, cfg, law):
    return _vortex(cfg, law).primitive(x, 0.0)


# --- small-amplitude acoustic wave ------------------------------------------------------

SOUND_WAVE_PARAMS = {
    "type": Param("sound_wave", str),
    "rho": Param(1.0, NUMBER, "background density", positive),
    "p": Param(1.0, NUMBER, "background pressure", positive),
    "velocity": Param([0.0], VECTOR, "background velocity"),
    "amplitude": Param(1e-6, NUMBER, "relative density amplitude A", nonnegative),
    "wavenumber": Param([1.0], VECTOR, "wave vector k (cycles per unit length)"),
    "phase": Param(0.0, NUMBER, "phase (radians)"),
}


def _sound_wave(cfg, law):
    """Linear acoustic wave travelling along k: with phi = 2 pi (k.x - |k| (c0 + V.n) t) + phase,
    rho = rho0 (1 + A sin phi), v = V + c0 A sin(phi) n, p = p0 + rho0 c0^2 A sin phi
    (n = k/|k|, c0^2 = gamma p0 / rho0): the linearized Euler solution, exact to O(A^2)."""
    k = _vector(cfg["wavenumber"], law.dim, "initial.wavenumber")
    V = _vector(cfg["velocity"], law.dim, "initial.velocity")
    kn = float(np.linalg.norm(k))
    if kn == 0.0:
        raise CaseError("initial.wavenumber: the wave vector must not be zero")
    n = k / kn
    rho0, p0, A = cfg["rho"], cfg["p"], cfg["amplitude"]
    c0 = float(np.sqrt(law.gamma * p0 / rho0))

    def exact(x, t):
        x = np.asarray(x, dtype=float)
        phi = 2.0 * np.pi * (x @ k - kn * (c0 + V @ n) * t) + cfg["phase"]
        sn = A * np.sin(phi)
        W = np.zeros((x.shape[0], law.nvar))
        W[:, 0] = rho0 * (1.0 + sn)
        W[:, 1:-1] = V[None, :] + c0 * sn[:, None] * n[None, :]
        W[:, -1] = p0 + rho0 * c0 * c0 * sn
        return W

    exact.period = 1.0 / (kn * (c0 + V @ n)) if c0 + V @ n != 0.0 else np.inf
    return exact


def _sound_wave_primitive(x, cfg, law):
    return _sound_wave(cfg, law)(x, 0.0)


# --- Gresho-Chan vortex -----------------------------------------------------------------

GRESHO_PARAMS = {
    "type": Param("gresho", str),
    "center": Param([0.5, 0.5], list, "vortex centre", numbers),
    "rho": Param(1.0, NUMBER, "density", positive),
    "p0": Param(5.0, NUMBER, "pressure at the centre", positive),
    "velocity": Param([0.0, 0.0], VECTOR, "uniform advection velocity"),
    "period": Param([1.0, 1.0], list, "periodic box lengths (for the exact solution)", numbers),
}


def _gresho(cfg, law):
    """Gresho & Chan, Int. J. Numer. Meth. Fluids 11 (1990) 621; Liska & Wendroff, SIAM J.
    Sci. Comput. 25 (2003) 995: v_phi = 5r (r < 0.2), 2 - 5r (0.2 <= r < 0.4), 0 beyond;
    p = p0 + 12.5 r^2 (r < 0.2), p0 + 4 - 4 ln 0.2 + 12.5 r^2 - 20 r + 4 ln r (r < 0.4),
    p0 - 2 + 4 ln 2 beyond; uniform density. A steady solution (advected with 'velocity')."""
    if law.dim != 2:
        raise CaseError("initial: the Gresho vortex needs physics.dim = 2")
    c = _vector(cfg["center"], 2, "initial.center")
    V = _vector(cfg["velocity"], 2, "initial.velocity")
    L = _vector(cfg["period"], 2, "initial.period")
    p0 = cfg["p0"]

    def exact(x, t):
        d = np.asarray(x, dtype=float)[:, :2] - c - V * t
        d -= L * np.round(d / L)
        r = np.hypot(d[:, 0], d[:, 1])
        inner, ring = r < 0.2, (r >= 0.2) & (r < 0.4)
        vphi = np.where(inner, 5.0 * r, np.where(ring, 2.0 - 5.0 * r, 0.0))
        rr = np.maximum(r, 1e-300)
        p = np.where(inner, p0 + 12.5 * r * r,
                     np.where(ring, p0 + 4.0 - 4.0 * np.log(0.2) + 12.5 * r * r - 20.0 * r
                              + 4.0 * np.log(np.where(ring, rr, 1.0)),
                              p0 - 2.0 + 4.0 * np.log(2.0)))
        W = np.zeros((d.shape[0], law.nvar))
        W[:, 0] = cfg["rho"]
        W[:, 1] = V[0] - vphi * d[:, 1] / rr
        W[:, 2] = V[1] + vphi * d[:, 0] / rr
        W[:, 3] = p
        return W

    return exact


def _gresho_primitive(x, cfg, law):
    return _gresho(cfg, law)(x, 0.0)


# --- Kelvin-Helmholtz instability (McNally, Lyra & Passy 2012) ----------------------------

KH_PARAMS = {
    "type": Param("kelvin_helmholtz", str),
    "rho1": Param(1.0, NUMBER, "density of the outer layers", positive),
    "rho2": Param(2.0, NUMBER, "density of the inner layer", positive),
    "u1": Param(0.5, NUMBER, "x velocity of the outer layers"),
    "u2": Param(-0.5, NUMBER, "x velocity of the inner layer"),
    "smoothing": Param(0.025, NUMBER, "L: width of the smoothed interfaces", positive),
    "p": Param(2.5, NUMBER, "uniform pressure", positive),
    "amplitude": Param(0.01, NUMBER, "v_y = amplitude sin(4 pi x)"),
}


def _kh_primitive(x, cfg, law):
    """McNally, Lyra & Passy, ApJS 201 (2012) 18, eqs. (1)-(4) on [0, 1]^2 (periodic), with
    rho_m = (rho1 - rho2)/2, u_m = (u1 - u2)/2 and interfaces at y = 1/4 and 3/4."""
    if law.dim != 2:
        raise CaseError("initial: the Kelvin-Helmholtz set-up needs physics.dim = 2")
    y = np.mod(x[:, 1], 1.0)
    L = cfg["smoothing"]
    r1, r2, u1, u2 = cfg["rho1"], cfg["rho2"], cfg["u1"], cfg["u2"]
    rm, um = 0.5 * (r1 - r2), 0.5 * (u1 - u2)
    b1, b2, b3 = y < 0.25, (y >= 0.25) & (y < 0.5), (y >= 0.5) & (y < 0.75)
    e1 = np.exp(np.minimum((y - 0.25) / L, 0.0))
    e2 = np.exp(np.minimum((0.25 - y) / L, 0.0))
    e3 = np.exp(np.minimum((y - 0.75) / L, 0.0))
    e4 = np.exp(np.minimum((0.75 - y) / L, 0.0))
    rho = np.where(b1, r1 - rm * e1, np.where(b2, r2 + rm * e2, np.where(b3, r2 + rm * e3, r1 - rm * e4)))
    u = np.where(b1, u1 - um * e1, np.where(b2, u2 + um * e2, np.where(b3, u2 + um * e3, u1 - um * e4)))
    W = np.zeros((x.shape[0], law.nvar))
    W[:, 0] = rho
    W[:, 1] = u
    W[:, 2] = cfg["amplitude"] * np.sin(4.0 * np.pi * x[:, 0])
    W[:, 3] = cfg["p"]
    return W


# --- Sedov-Taylor blast wave -------------------------------------------------------------

SEDOV_PARAMS = {
    "type": Param("sedov", str),
    "energy": Param(1.0, NUMBER, "blast energy E (per unit length in 2D)", positive),
    "rho": Param(1.0, NUMBER, "ambient density", positive),
    "p": Param(1e-5, NUMBER, "ambient pressure (tiny)", positive),
    "center": Param([0.0, 0.0, 0.0], list, "centre of the deposit", numbers),
    "width": Param(0.02, NUMBER, "sigma of the Gaussian energy deposit", positive),
    "period": Param([0.0, 0.0, 0.0], list, "periodic box lengths: distances to the centre are "
                    "minimum images along each axis with a length > 0 (0: not periodic)", numbers),
}


def _sedov_blast(cfg, law):
    from hybrid.exact.sedov import SedovTaylor

    d = law.dim
    period = cfg.get("period", [0.0])  # absent from the case files of runs before the key
    if min(period) < 0.0:
        raise CaseError(f"initial.period: box lengths are >= 0 (0: not periodic), got {period}")
    return SedovTaylor(energy=cfg["energy"], rho0=cfg["rho"], p0=cfg["p"], gamma=law.gamma,
                       dim=d, center=_vector(cfg["center"][:d], d, "initial.center"),
                       period=_vector(period[:d], d, "initial.period"))


def _sedov_primitive(x, cfg, law):
    """Ambient (rho, 0, p) plus the energy E deposited as a Gaussian of width sigma:
    p = p_amb + (gamma - 1) E exp(-r^2/sigma^2) / (pi sigma^2)^(d/2), whose integral is E.
    The shock radius is R(t) = xi_0 (E t^2 / rho)^(1/(d+2)) (Sedov 1959, Taylor 1950)."""
    d = law.dim
    r2 = (_sedov_blast(cfg, law).displacement(x) ** 2).sum(axis=1)
    s2 = cfg["width"] ** 2
    W = np.zeros((x.shape[0], law.nvar))
    W[:, 0] = cfg["rho"]
    W[:, -1] = cfg["p"] + (law.gamma - 1.0) * cfg["energy"] * np.exp(-r2 / s2) / (np.pi * s2) ** (d / 2)
    return W


def _sedov_exact(cfg, law):
    """The self-similar point blast of the same energy (``hybrid.exact.sedov``); the Gaussian
    deposit of width sigma differs from it only while R(t) is not much larger than sigma."""
    blast = _sedov_blast(cfg, law)

    def exact(x, t):
        return blast.primitive(np.asarray(x, dtype=float), t)

    exact.sedov = blast
    return exact


# --- gas driven against a wall: piston, Noh ------------------------------------------------

WALL_SHOCK_PARAMS = {
    "type": Param("piston", str),
    "rho": Param(1.0, NUMBER, "density of the gas", positive),
    "p": Param(1.0, NUMBER, "pressure of the gas", positive),
    "speed": Param(None, NUMBER, "piston speed into the gas / speed of the gas onto the wall", positive),
    "wall": Param(0.0, NUMBER, "position of the wall at t = 0 (the lower side of the tube)"),
    "axis": Param("x", str, "direction of the tube: x, y or z"),
}


def _wall_shock(cfg, law, noh):
    from hybrid.exact.shock_wall import noh_solution, piston_solution

    a = _axis(cfg, law)

    def exact(x, t):
        args = (np.asarray(x)[:, a], t, cfg["rho"], cfg["p"], cfg["speed"], law.gamma, cfg["wall"])
        rho, u, p = noh_solution(*args) if noh else piston_solution(*args)
        W = np.zeros((np.shape(x)[0], law.nvar))
        W[:, 0], W[:, 1 + a], W[:, -1] = rho, u, p
        return W

    return exact


def _wall_shock_primitive(noh):
    def primitive(x, cfg, law):
        a = _axis(cfg, law)
        W = np.zeros((x.shape[0], law.nvar))
        W[:, 0], W[:, -1] = cfg["rho"], cfg["p"]
        if noh:
            W[:, 1 + a] = -cfg["speed"]
        return W

    primitive.__doc__ = ("Planar Noh: gas (rho, p) at -speed along the axis onto a wall at rest "
                         "at its lower side." if noh else
                         "Piston: gas (rho, p) at rest, a wall entering it from the lower side "
                         "at speed (the case's moving wall).")
    return primitive


# --- acoustic pulse ----------------------------------------------------------------------

PULSE_PARAMS = {
    "type": Param("acoustic_pulse", str),
    "rho": Param(1.0, NUMBER, "background density", positive),
    "p": Param(1.0, NUMBER, "background pressure", positive),
    "amplitude": Param(1e-3, NUMBER, "relative pressure amplitude A", nonnegative),
    "center": Param(0.25, NUMBER, "initial centre x_c"),
    "width": Param(0.1, NUMBER, "half-width sigma of the pulse (cos^2 profile on |x - x_c| < sigma)",
                   positive),
    "direction": Param(1, int, "+1: travels to +x, -1: to -x"),
}


def _pulse(cfg, law):
    """A simple acoustic wave along x: p' = A p0 cos^2(pi (x - x_c - d c0 t) / (2 sigma)) on
    |x - x_c - d c0 t| < sigma, u' = d p' / (rho0 c0), rho' = p' / c0^2 (the linearized Euler
    solution, exact to O(A^2)); d = direction."""
    rho0, p0, A = cfg["rho"], cfg["p"], cfg["amplitude"]
    c0 = float(np.sqrt(law.gamma * p0 / rho0))
    d = 1.0 if cfg["direction"] >= 0 else -1.0

    def exact(x, t):
        s = np.asarray(x, dtype=float)[:, 0] - cfg["center"] - d * c0 * t
        f = np.where(np.abs(s) < cfg["width"], np.cos(0.5 * np.pi * s / cfg["width"]) ** 2, 0.0)
        dp = A * p0 * f
        W = np.zeros((np.shape(x)[0], law.nvar))
        W[:, 0] = rho0 + dp / c0 ** 2
        W[:, 1] = d * dp / (rho0 * c0)
        W[:, -1] = p0 + dp
        return W

    exact.speed = c0
    return exact


INITIAL_CONDITIONS: dict[str, InitialCondition] = {
    "riemann": InitialCondition(RIEMANN_PARAMS, _riemann_primitive, _riemann_exact, _riemann_resolve),
    "uniform": InitialCondition(UNIFORM_PARAMS, _uniform_primitive, _uniform_exact),
    "isentropic_vortex": InitialCondition(VORTEX_PARAMS, _vortex_primitive, _vortex_exact),
    "sound_wave": InitialCondition(SOUND_WAVE_PARAMS, _sound_wave_primitive, _sound_wave),
    "gresho": InitialCondition(GRESHO_PARAMS, _gresho_primitive, _gresho),
    "kelvin_helmholtz": InitialCondition(KH_PARAMS, _kh_primitive),
    "sedov": InitialCondition(SEDOV_PARAMS, _sedov_primitive, _sedov_exact),
    "acoustic_pulse": InitialCondition(PULSE_PARAMS, lambda x, cfg, law: _pulse(cfg, law)(x, 0.0),
                                       _pulse),
    # gas at rest, a wall entering it from the lower side at initial.speed (the case's wall)
    "piston": InitialCondition(WALL_SHOCK_PARAMS, _wall_shock_primitive(False),
                               lambda cfg, law: _wall_shock(cfg, law, False)),
    # gas at -initial.speed onto a wall at rest at the lower side (planar Noh)
    "noh": InitialCondition({**WALL_SHOCK_PARAMS, "type": Param("noh", str)},
                            _wall_shock_primitive(True), lambda cfg, law: _wall_shock(cfg, law, True)),
}


#: initial.exact, taken by every initial condition that has an exact solution
EXACT = Param(True, bool, "compare the run with this initial condition's exact solution (L1 "
              "errors, exact curves); false where walls or obstacles make it not the case's "
              "solution (a cylinder in a uniform stream, a blast in a closed box)")
for _ic in INITIAL_CONDITIONS.values():
    if _ic.exact is not None:
        _ic.params["exact"] = EXACT


def has_exact(case: dict) -> bool:
    """Whether a resolved case is scored against an exact solution: its initial condition has
    one, and the case does not say it is not its solution (initial.exact = false)."""
    return get_initial(case["initial"]["type"]).exact is not None and case["initial"].get("exact", True)


def exact_of(case: dict, law):
    """exact(x, t) -> W of a resolved case, or None (``has_exact``)."""
    return get_initial(case["initial"]["type"]).exact(case["initial"], law) if has_exact(case) else None


def get_initial(name: str) -> InitialCondition:
    try:
        return INITIAL_CONDITIONS[name]
    except (KeyError, TypeError):  # TypeError: not a name at all (a list, a table)
        raise CaseError(
            f"initial.type '{name}' is unknown; choose one of: {', '.join(sorted(INITIAL_CONDITIONS))}"
        ) from None


def resolve_initial(given: dict) -> dict:
    if not isinstance(given, dict) or "type" not in given:
        raise CaseError(f"initial: missing key 'type'; choose one of: {', '.join(sorted(INITIAL_CONDITIONS))}")
    ic = get_initial(given["type"])
    if ic.resolve is not None:
        return ic.resolve("initial", given)
    return fill_section("initial", given, ic.params)
