"""Compile a CasADi NLP to C once and cache the shared library on disk.

The SX virtual machine spends most of an IPOPT iteration in the Lagrangian Hessian; the
same derivatives as generated C (gcc -O1) run about 1.8× faster per iteration (measured in
bench/solver_speed.py). The library is keyed by a hash of the generated code, so a changed
hand, object kind or option gets its own file, and concurrent workers never see a half-
written one (write to a temporary name, then rename).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from graspdb.errors import SolverError


def cache_dir() -> Path:
    root = os.environ.get("GRASPDB_CACHE") or Path.home() / ".cache" / "graspdb"
    return Path(root) / "nlp"


def compiler() -> str | None:
    """The C compiler to use, or None (then the program stays in CasADi's SX VM)."""
    if os.environ.get("GRASPDB_COMPILE", "1") == "0":
        return None
    return shutil.which(os.environ.get("CC", "gcc"))


def compiled_nlp_library(sx_solver, cc: str, extra_sources: tuple[bytes, ...] = ()) -> Path:
    """Shared library with the NLP functions of ``sx_solver``, compiled on first use, with
    ``extra_sources`` (C the program calls, e.g. builder/sdf_tricubic.c) compiled in."""
    with tempfile.TemporaryDirectory() as tmp:
        cwd = os.getcwd()
        os.chdir(tmp)  # CasADi writes the file into the working directory
        try:
            sx_solver.generate_dependencies("grasp_nlp.c")
        finally:
            os.chdir(cwd)
        source = Path(tmp, "grasp_nlp.c").read_bytes()
        h = hashlib.sha256(source)
        extras = []
        for k, extra in enumerate(extra_sources):
            h.update(extra)
            extras.append(Path(tmp, f"extra_{k}.c"))
            extras[-1].write_bytes(extra)
        target = cache_dir() / f"grasp_nlp_{h.hexdigest()[:20]}.so"
        return _compile(target, [Path(tmp, "grasp_nlp.c"), *extras], cc, ("-O1", "-lm"),
                        "the grasp program")


def compiled_c_library(source: bytes, stem: str, cc: str, libs: tuple[str, ...] = ()) -> Path:
    """Shared library of the C ``source``, compiled on first use and cached by its hash."""
    target = cache_dir() / f"{stem}_{hashlib.sha256(source).hexdigest()[:20]}.so"
    if target.exists():
        return target
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp, f"{stem}.c")
        src.write_bytes(source)
        return _compile(target, [src], cc, ("-O2", *libs), stem)


def _compile(target: Path, sources: list[Path], cc: str, flags: tuple[str, ...],
             what: str) -> Path:
    """``target`` (named by its sources' hash) compiled from ``sources`` unless it exists:
    written under a temporary name, then renamed, so concurrent workers never see half."""
    if target.exists():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    partial = target.with_suffix(f".{os.getpid()}.tmp")
    proc = subprocess.run([cc, "-fPIC", "-shared", *map(str, sources), "-o", str(partial),
                           *flags], capture_output=True, text=True)
    if proc.returncode != 0:
        raise SolverError(f"compiling {what} failed: {proc.stderr[-2000:]}")
    os.replace(partial, target)
    return target
