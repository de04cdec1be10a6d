"""The one registry of numerical fluxes, and one compiled kernel per flux for any pair kernel.

Adding a flux: write ``g(n, WL, WR, s, params, F)`` in its module and add one line to
``REGISTRY``; every pair kernel then has a compiled version for it.

Why one kernel per flux, not a flux argument or an index: a pair kernel body with a
single call site of the flux ``FLUX`` lets LLVM inline the flux into the pair loop; selecting the flux at run time inside the loop (an ``if kind == ...``
chain, or a called dispatcher) measured about 2x slower on the SPH-ALE exchange and 2.4x
on HLLC faces. Passing the flux as a function argument instead breaks numba's on-disk
cache: its index then references function objects, and a kernel compiled in a later
process with another function fails to re-save it ("underlying object has vanished").
So ``flux_kernels(body)`` compiles the template ``body(args)`` once per registered flux,
with the flux the compile-time global ``FLUX`` (``hybrid.specialize``): each kernel is cached
on disk next to ``body`` (named ``<body>__<flux>``, invalidated when the body's file changes)
and a run compiles only the flux it uses (numba compiles on first call).
"""
from __future__ import annotations

from types import MappingProxyType

from hybrid.fluxes.adaptive import adaptive
from hybrid.fluxes.central import central
from hybrid.fluxes.exact import exact
from hybrid.fluxes.hll import hll
from hybrid.fluxes.hllc import hllc
from hybrid.fluxes.roe import roe
from hybrid.fluxes.rusanov import rusanov
from hybrid.fluxes.scalar import advection_upwind, burgers_godunov
from hybrid.specialize import specialized

#: every numerical flux: name -> (jitted function, the law it is written for)
REGISTRY = MappingProxyType({
    "exact": (exact, "euler"),
    "hllc": (hllc, "euler"),
    "hll": (hll, "euler"),
    "roe": (roe, "euler"),
    "rusanov": (rusanov, "euler"),
    "adaptive": (adaptive, "euler"),
    "central": (central, "euler"),
    "advection_upwind": (advection_upwind, "advection"),
    "burgers_godunov": (burgers_godunov, "burgers"),
})


def flux_name(flux) -> str | None:
    """The registry name of a flux given by name or jitted function; None if unregistered."""
    if isinstance(flux, str):
        return flux if flux in REGISTRY else None
    for name, (f, _) in REGISTRY.items():
        if f is flux:
            return name
    return None


def flux_kernels(body, parallel=True):
    """{flux name: kernel} for every registered flux: the plain Python template
    ``body(args)`` (its arrays in one tuple ``args``, the flux called as the global ``FLUX``)
    compiled once per flux (see the module docstring); the kernels are ``parallel`` if asked
    (a ``prange`` in ``body``), each with its serial twin for one-thread runs
    (``hybrid.parallel.threaded``)."""
    return MappingProxyType({name: specialized(body, name, {"FLUX": flux}, parallel)
                             for name, (flux, _) in REGISTRY.items()})
