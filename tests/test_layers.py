"""Layers point one way: errors → hands, objects → databases → runtime → builder → CLI.

Read from the source (every import, module-level or inside a function), so a lazy import
that runs the wrong way fails here as well as one at the top of a module.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from source_imports import imports

REPO = Path(__file__).resolve().parents[1]
#: the bottom modules (graspdb/<name>.py), which every layer may import
_BASE = {"errors", "validation", "quality", "balance", "lp", "processes", "mesh_distance"}
#: subpackage → the graspdb subpackages (and bottom modules) it may import
ALLOWED = {
    "hands": _BASE | {"hands"},
    "objects": _BASE | {"objects"},
    "databases": _BASE | {"hands", "objects", "databases"},
    "runtime": _BASE | {"hands", "objects", "databases", "runtime"},
    "builder": _BASE | {"hands", "objects", "databases", "runtime", "builder"},
}
BOTTOM = {"errors": set(), "validation": {"errors"}, "quality": {"lp"},
          "balance": {"lp", "quality"}, "lp": set(),
          "processes": set(),
          "mesh_distance": {"errors", "validation"}}  # what the bottom modules may import


def _targets(path: Path):
    for line, name in imports(path):
        parts = name.split(".")
        if parts[0] in ALLOWED:  # the pre-namespace spelling: a second copy of every module
            yield line, name, "a top-level import; valid: graspdb." + name
        elif parts[0] == "graspdb" and len(parts) > 1:
            yield line, name, parts[1]


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_a_layer_imports_only_those_below_it(package):
    bad = []
    for path in sorted((REPO / package).rglob("*.py")):
        for line, name, target in _targets(path):
            if target not in ALLOWED[package]:
                bad.append(f"{path.relative_to(REPO)}:{line} imports {name} ({target})")
    assert not bad, f"{package} may import {sorted(ALLOWED[package])}:\n" + "\n".join(bad)


def test_the_bottom_imports_nothing_of_graspdb():
    for name, allowed in BOTTOM.items():
        found = [n for _, n, t in _targets(REPO / "graspdb" / f"{name}.py") if t not in allowed]
        assert found == [], (name, found)


def test_tests_and_benches_use_the_namespace():
    bad = [f"{p.relative_to(REPO)}:{line} {name}"
           for folder in ("tests", "bench") for p in sorted((REPO / folder).rglob("*.py"))
           for line, name, target in _targets(p) if target.startswith("a top-level")]
    assert not bad, bad


def test_a_layer_rule_violation_is_caught(tmp_path):
    """The check itself: a module that imports upwards is reported."""
    p = tmp_path / "m.py"
    p.write_text("def f():\n    from graspdb.builder.synth import run_trial\nimport hands\n")
    assert sorted((n, t) for _, n, t in _targets(p)) == [
        ("graspdb.builder.synth", "builder"), ("hands", "a top-level import; valid: "
                                                        "graspdb.hands")]


# the sample extra's compiled kernels: numba (which loads scipy) is imported by them, and
# they only by a query that samples (runtime/repair.py, runtime/sample_check.py,
# runtime/truth_checks.py lazily)
SAMPLE_ONLY = ("repair_kernel", "surface_kernel", "reach_kernel", "mesh_kernel")


def test_the_runtime_loads_nothing_heavy():
    heavy = ("graspdb.builder", "scipy", "trimesh", "casadi", "torch", "sklearn", "mujoco",
             "numba")
    code = ("import json, sys, pkgutil, importlib, graspdb.runtime\n"
            "for m in pkgutil.iter_modules(graspdb.runtime.__path__):\n"
            f"    if m.name not in {SAMPLE_ONLY!r}:\n"
            "        importlib.import_module('graspdb.runtime.' + m.name)\n"
            "import graspdb.databases\n"
            f"print(json.dumps([m for m in {heavy!r} if m in sys.modules]))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, cwd=REPO)
    assert out.returncode == 0, out.stderr[-2000:]
    assert json.loads(out.stdout.splitlines()[-1]) == []
