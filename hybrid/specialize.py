"""Kernels compiled with compile-time constants: one cached copy of a template per set of
constants, so that a run compiles only the branches it takes.

``specialized(template, suffix, constants)`` compiles the plain Python function ``template``
with ``constants`` (numbers or jitted functions) added to its globals. numba freezes globals
as constants: branches on them (``if DIM == 2:``) are pruned before typing, and a jitted
function global is a direct call that LLVM may inline. Each copy is cached on disk next to
the template's source as ``<template>__<suffix>``.

Why globals, not arguments: a kernel taking a function argument misses numba's on-disk cache
in every new process (its index references function objects), and a run-time branch compiles
every branch (the 3D geometry in a 1D run; the characteristic limiter in a run without it).
Why the template itself, not a wrapper that inlines it: numba's inlining copies the callee's
IR block by block, which cost 1.2 s of the 1D finite-volume kernel's first compile.
"""
from __future__ import annotations

import types

from numba import njit

from hybrid.parallel import threaded


def specialized(template, suffix, constants, parallel=False, cache=True):
    """``template`` compiled with ``constants`` (a dict) as globals: a numba kernel named
    ``<template>__<suffix>``, cached on disk unless ``cache`` is false (``parallel``: a
    ``Threaded`` pair, see ``hybrid.parallel``)."""
    qualname = f"{template.__name__}__{suffix}"
    code = template.__code__.replace(co_name=qualname, co_qualname=qualname)
    scope = dict(template.__globals__)
    scope.update(constants)
    fn = types.FunctionType(code, scope, qualname, template.__defaults__)
    fn.__qualname__ = qualname
    fn.__module__ = template.__module__
    fn.__doc__ = template.__doc__
    return threaded(fn, cache=cache) if parallel else njit(cache=cache)(fn)
