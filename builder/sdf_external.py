"""The grid surrogate's CasADi functions: builder/sdf_tricubic.c, compiled once, called
from the SX grasp program (one call node per point; derivatives through jac_*).

A grid is copied into one of the library's slots (ctypes); slot k's functions are
``sdf<k>``. Programs of several objects can live in one process (builder.synth caches 16),
so slots are handed out per grid key, the least recently assigned reused first, and every
program re-asserts its slot before it evaluates (``prepare``).
"""

from __future__ import annotations

import ctypes
import threading
from collections import OrderedDict
from functools import lru_cache
from pathlib import Path

import numpy as np

from graspdb.builder.compiled import compiled_c_library, compiler
from graspdb.errors import SolverError

SOURCE = Path(__file__).with_name("sdf_tricubic.c")
_lock = threading.Lock()


@lru_cache(maxsize=1)
def library() -> tuple[Path, ctypes.CDLL, int]:
    """(path, loaded library, number of slots); compiled into the program cache on first use."""
    cc = compiler()
    if cc is None:
        raise SolverError("sdf_grid surfaces need a C compiler for their tricubic functions "
                          "(gcc or $CC; GRASPDB_COMPILE=0 turns compiling off): none found")
    path = compiled_c_library(SOURCE.read_bytes(), "sdf_tricubic", cc, libs=("-lm",))
    lib = _bind(path)
    return path, lib, int(lib.graspdb_sdf_slots())


def _bind(path) -> ctypes.CDLL:
    """A library with this C in it (the shared one, or a compiled program), loaded."""
    lib = ctypes.CDLL(str(path))
    lib.graspdb_sdf_set.argtypes = [ctypes.c_int, ctypes.c_int] + [
        ctypes.POINTER(ctypes.c_double)] * 3
    lib.graspdb_sdf_set.restype = ctypes.c_int
    return lib


_assigned: OrderedDict[str, int] = OrderedDict()  # grid key -> slot, oldest first
_loaded: dict[int, str] = {}  # slot -> key of the grid it holds


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


def slot_for(grid) -> int:
    """The slot assigned to ``grid`` (assigned now if it has none), holding its data."""
    _, lib, n_slots = library()
    key = grid.program_key()
    with _lock:
        if key in _assigned:
            _assigned.move_to_end(key)
            slot = _assigned[key]
        else:
            used = set(_assigned.values())
            free = [k for k in range(n_slots) if k not in used]
            slot = free[0] if free else _assigned.popitem(last=False)[1]
            _assigned[key] = slot
        if _loaded.get(slot) != key:
            _load(lib, slot, grid, key)
            _loaded[slot] = key
    return slot


def ensure(slot: int, grid) -> None:
    """Put ``grid`` back into ``slot`` if another grid took it meanwhile."""
    _, lib, _ = library()
    key = grid.program_key()
    with _lock:
        if _loaded.get(slot) != key:
            _load(lib, slot, grid, key)
            _loaded[slot] = key
            _assigned[key] = slot


def _load(lib, slot: int, grid, key: str) -> None:
    """Copy ``grid`` into ``slot`` of ``lib`` (the C keeps its own copy)."""
    c = np.ascontiguousarray(grid.coefficients.ravel(order="F"), float)
    o, h = (np.ascontiguousarray(v, float) for v in (grid.origin, grid.spacing))
    if lib.graspdb_sdf_set(slot, grid.n, _ptr(o), _ptr(h), _ptr(c)) != 0:
        raise SolverError(f"could not load the sdf_grid {key} into slot {slot} of {lib._name}")


_programs: dict[str, tuple[ctypes.CDLL, dict]] = {}  # compiled program → (handle, slot → key)


def program_loader(library_path, slot: int, grid):
    """A ``prepare()`` for a compiled program that has this C compiled in (its own copy of
    the slots): loads ``grid`` into the program's slot whenever it holds another."""
    key = grid.program_key()

    def prepare() -> None:
        with _lock:
            if str(library_path) not in _programs:
                _programs[str(library_path)] = (_bind(library_path), {})
            lib, loaded = _programs[str(library_path)]
            if loaded.get(slot) != key:
                _load(lib, slot, grid, key)
                loaded[slot] = key
        # the program's other functions (forces, constraint values) run in CasADi's VM and
        # call the shared library's slot of the same number
        ensure(slot, grid)
    return prepare


def surface_functions(grid, for_codegen: bool = False):
    """(g, (g, ∇g)) of an SX point for ``grid``, its slot, and a ``prepare()`` that
    re-asserts the slot (call it before evaluating anything built from them).

    ``for_codegen``: the functions of slot 0, whatever slot ``grid`` would get. A compiled
    program has its own copy of the slots (program_loader), so its code need not depend on
    the slot: one compiled program per hand then serves every object. (The returned
    prepare() is only right for the uncompiled program.)"""
    import casadi as ca

    path, _, _ = library()
    slot = slot_for(grid) if not for_codegen else 0
    f = ca.external(f"sdf{slot}", str(path))
    p = ca.SX.sym("p", 3)
    value = f(p)
    g = ca.Function("sdf_g", [p], [value])
    g_grad = ca.Function("sdf_g_grad", [p], [value, ca.gradient(value, p)])
    return g, g_grad, slot, lambda: ensure(slot, grid)
