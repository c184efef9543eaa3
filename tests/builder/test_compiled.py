"""The compiled-program cache: generated C built once, keyed by the code, then reused."""

import hashlib
import os
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

from graspdb.builder.compiled import compiled_nlp_library, compiler


@pytest.mark.skipif(compiler() is None, reason="no C compiler")
def test_a_program_is_compiled_once_and_gives_the_same_optimum(tmp_path, monkeypatch):
    monkeypatch.setenv("GRASPDB_CACHE", str(tmp_path))
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p")
    nlp = {"x": x, "p": p, "f": (x[0] - p) ** 2 + (x[1] - 2) ** 2, "g": x[0] + x[1]}
    opts = {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes"}}
    sx = ca.nlpsol("grasp", "ipopt", nlp, opts)
    lib = compiled_nlp_library(sx, compiler())
    assert lib.exists() and lib.parent == tmp_path / "nlp"
    stamp = lib.stat().st_mtime_ns
    assert compiled_nlp_library(sx, compiler()) == lib and lib.stat().st_mtime_ns == stamp
    comp = ca.nlpsol("grasp", "ipopt", str(lib), opts)
    for solver in (sx, comp):
        r = solver(x0=[0, 0], p=1.0, lbg=-np.inf, ubg=2.0)
        assert np.allclose(np.asarray(r["x"]).ravel(), [0.5, 1.5], atol=1e-6)


@pytest.mark.skipif(compiler() is None, reason="no C compiler")
def test_a_tampered_or_unrecorded_library_is_compiled_again_not_loaded(tmp_path, monkeypatch):
    from graspdb.builder.compiled import compiled_c_library

    monkeypatch.setenv("GRASPDB_CACHE", str(tmp_path))
    source = b"double twice(double x) { return 2 * x; }\n"
    lib = compiled_c_library(source, "twice", compiler())
    stamp = lib.with_name(lib.name + ".sha256")
    good = lib.read_bytes()
    assert stamp.read_text().strip() == hashlib.sha256(good).hexdigest()
    lib.write_bytes(good[:-16] + b"\0" * 16)  # swapped under its name
    assert compiled_c_library(source, "twice", compiler()) == lib
    assert hashlib.sha256(lib.read_bytes()).hexdigest() == stamp.read_text().strip()
    assert lib.read_bytes() != good[:-16] + b"\0" * 16
    stamp.unlink()  # a library nobody recorded (dropped into the cache)
    mtime = lib.stat().st_mtime_ns
    compiled_c_library(source, "twice", compiler())
    assert stamp.exists() and lib.stat().st_mtime_ns != mtime  # rebuilt, then recorded


def test_a_cache_others_may_write_is_refused(tmp_path, monkeypatch):
    from graspdb.builder.compiled import compiled_c_library
    from graspdb.errors import SolverError

    folder = tmp_path / "shared"
    (folder / "nlp").mkdir(parents=True)
    (folder / "nlp").chmod(0o777)
    monkeypatch.setenv("GRASPDB_CACHE", str(folder))
    with pytest.raises(SolverError, match="writable by group or others .mode 777.*chmod 700"):
        compiled_c_library(b"int one(void) { return 1; }\n", "one", compiler() or "cc")


_COMPILE_ONCE = """
import sys
from graspdb.builder.compiled import compiled_c_library
print(compiled_c_library(b"double thrice(double x) { return 3 * x; }\\n", "thrice", sys.argv[1]))
"""


@pytest.mark.skipif(compiler() is None or sys.platform == "win32",
                    reason="needs a C compiler and POSIX locks")
def test_processes_that_need_one_library_at_once_compile_it_once(tmp_path):
    """Four processes asking for the same library together: the compiler runs once (a
    wrapper logs each call and dawdles, so the four overlap), all four get the file."""
    log = tmp_path / "calls.log"
    wrapper = tmp_path / "slow-cc"
    wrapper.write_text(f"#!/bin/sh\necho called >> {log}\nsleep 1\nexec {compiler()} \"$@\"\n")
    wrapper.chmod(0o700)
    env = {**os.environ, "GRASPDB_CACHE": str(tmp_path / "cache")}
    procs = [subprocess.Popen([sys.executable, "-c", _COMPILE_ONCE, str(wrapper)], env=env,
                              stdout=subprocess.PIPE, text=True) for _ in range(4)]
    paths = {p.communicate(timeout=120)[0].strip() for p in procs}
    assert all(p.returncode == 0 for p in procs)
    assert len(paths) == 1 and os.path.exists(paths.pop())
    assert log.read_text().splitlines() == ["called"]
