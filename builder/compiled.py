"""Compile a CasADi NLP to C once and cache the shared library on disk.

The SX virtual machine spends most of an IPOPT iteration in the Lagrangian Hessian; the
same derivatives as generated C (gcc -O1) run about 1.8× faster per iteration (measured in
bench/solver_speed.py). The library is keyed by a hash of the generated code, so a changed
hand, object kind or option gets its own file, and concurrent workers never see a half-
written one (write to a temporary name, then rename). Workers that need the same library at
once take turns on a lock file beside it, so one compiles and the others load its result
(a fresh nightly's pool would otherwise run one 50–150 s compile per worker, all the same).

A shared library is code this process runs, so the cache is not trusted by name: each
library's sha256 is recorded next to it when it is compiled (``<name>.so.sha256``) and
checked before every load (a mismatch or a missing record: compiled again), and a cache
folder that another user owns or that group or others may write is refused.
"""

from __future__ import annotations

import contextlib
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
    if _trusted(target):
        return target
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp, f"{stem}.c")
        src.write_bytes(source)
        return _compile(target, [src], cc, ("-O2", *libs), stem)


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _stamp(target: Path) -> Path:
    return target.with_name(target.name + ".sha256")


def _check_folder(folder: Path) -> None:
    """Refuse a cache folder another user owns or that group or others may write: what it
    holds is loaded as code."""
    folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    st = folder.stat()
    if st.st_uid != os.getuid() or st.st_mode & 0o022:
        raise SolverError(f"program cache {folder} is owned by another user or writable by "
                          f"group or others (mode {st.st_mode & 0o777:o}); valid: a folder "
                          "of yours that only you may write (chmod 700), or set GRASPDB_CACHE")


def _trusted(target: Path) -> bool:
    """``target`` exists and is the very library compiled here (its recorded sha256)."""
    _check_folder(target.parent)
    try:
        return _stamp(target).read_text().strip() == _digest(target)
    except OSError:
        return False


def _compile(target: Path, sources: list[Path], cc: str, flags: tuple[str, ...],
             what: str) -> Path:
    """``target`` (named by its sources' hash) compiled from ``sources`` unless a verified
    copy exists: written under a temporary name, then renamed, so concurrent workers never
    see half; its sha256 recorded beside it."""
    if _trusted(target):
        return target
    with _turn(target):
        if _trusted(target):  # compiled by another process while this one waited
            return target
        partial = target.with_suffix(f".{os.getpid()}.tmp")
        proc = subprocess.run([cc, "-fPIC", "-shared", *map(str, sources), "-o",
                               str(partial), *flags], capture_output=True, text=True)
        if proc.returncode != 0:
            raise SolverError(f"compiling {what} failed: {proc.stderr[-2000:]}")
        stamp_tmp = _stamp(partial)
        stamp_tmp.write_text(_digest(partial) + "\n")
        os.replace(partial, target)
        os.replace(stamp_tmp, _stamp(target))
    return target


@contextlib.contextmanager
def _turn(target: Path):
    """Held while this process compiles ``target``: an exclusive lock on ``<name>.lock`` in
    the (checked, owner-only) cache folder, released when the process ends too. Where
    there is no fcntl (not POSIX), no lock: concurrent compiles then repeat the work,
    which the rename keeps harmless."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover (Windows)
        yield
        return
    fd = os.open(target.with_name(target.name + ".lock"), os.O_RDWR | os.O_CREAT, 0o600)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing releases the lock
