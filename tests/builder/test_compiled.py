"""The compiled-program cache: generated C built once, keyed by the code, then reused."""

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
