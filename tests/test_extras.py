"""The optional extras cover what each part imports: the core (numpy, h5py, pyyaml) and the
service's extra carry the library readers and the runtime, `track` the tracker, `build`
(with `physics` and `report`) the builder, the hands and the objects."""

from __future__ import annotations

import re
import sys
import tomllib
from importlib.metadata import packages_distributions
from pathlib import Path

import pytest
from source_imports import imports

REPO = Path(__file__).resolve().parents[1]
PROJECT = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]


def _name(req: str) -> str:
    return re.sub(r"[-_.]+", "-", re.match(r"[A-Za-z0-9_.-]+", req).group(0)).lower()


def distributions(*extras: str) -> set[str]:
    """The distributions the core and ``extras`` install (graspdb[...] references expanded)."""
    out, todo, seen = {_name(r) for r in PROJECT["dependencies"]}, list(extras), set()
    while todo:
        extra = todo.pop()
        if extra in seen:
            continue
        seen.add(extra)
        for req in PROJECT["optional-dependencies"][extra]:
            m = re.fullmatch(r"graspdb\[([a-z,]+)\]", req.replace(" ", ""))
            if m:
                todo += m.group(1).split(",")
            else:
                out.add(_name(req))
    return out


def third_party(paths) -> dict[str, str]:
    """Import name → the first file importing it, over ``paths`` (module level and lazy)."""
    found = {}
    for path in paths:
        for _, n in imports(path):
            root = n.split(".")[0]
            if root not in sys.stdlib_module_names and root != "graspdb":
                found.setdefault(root, str(path.relative_to(REPO)))
    return found


def _files(*globs: str, exclude: tuple[str, ...] = ()) -> list[Path]:
    files = {p for g in globs for p in REPO.glob(g)}
    return sorted(p for p in files if not any(p.match(x) for x in exclude))


PARTS = {  # part of the product → (its files, the extras a user installs for it)
    "libraries": (_files("databases/*.py"), ()),
    # sampling new grasps is the sample extra's (runtime/sampled_reply.py imports scipy
    # lazily, on a query that samples; the compiled repair's modules import numba, and are
    # imported only by a repair; the truth mesh's check, scipy and numba, only by a check)
    "service": (_files("runtime/*.py", "graspdb/cli_serve.py",
                       exclude=("sampled_reply.py", "repair_kernel.py", "surface_kernel.py",
                                "reach_kernel.py", "mesh_kernel.py", "truth_checks.py")),
                ("serve",)),
    "tracker": (_files("runtime/tracking/*.py", "graspdb/cli_track.py"), ("track",)),
    # the sampler's own modules and what it loads: the checks, a mesh library's surface
    # and its truth mesh
    # (a superquadric's module imports scipy too, and casadi only for the builder's program)
    # (and the real links' compiled refinement, hands/refine_kernel.py: numba)
    "sampler": (_files("runtime/*.py", "graspdb/quality.py", "objects/base.py",
                       "objects/sdf_grid.py", "objects/documents.py",
                       "objects/mesh_lookup.py", "hands/refine_kernel.py"), ("sample",)),
    # hands/refine_kernel.py is imported only where numba is installed (real_geometry
    # falls back to its numpy)
    "builder": (_files("hands/*.py", "objects/*.py", "builder/*.py", "graspdb/*.py",
                       exclude=("cli_serve.py", "cli_track.py", "cli_validate.py",
                                "refine_kernel.py")),
                ("build", "report")),
    "physics": (_files("builder/physics/*.py", "graspdb/cli_validate.py"), ("physics",)),
}


@pytest.mark.parametrize("part", sorted(PARTS))
def test_each_part_s_imports_are_in_its_extras(part):
    files, extras = PARTS[part]
    assert files, part
    dists = packages_distributions()
    have = distributions(*extras)
    missing = {}
    for module, where in third_party(files).items():
        names = {_name(d) for d in dists.get(module, [module])}
        if not names & have:
            missing[module] = (where, sorted(names))
    assert not missing, f"{part} (core + {extras}) lacks {missing}"


def test_the_core_is_small_and_all_holds_every_extra():
    assert distributions() == {"numpy", "h5py", "pyyaml"}
    extras = set(PROJECT["optional-dependencies"]) - {"all", "test"}
    assert distributions("all") == distributions(*extras)
    assert "pytest" in distributions("test") and distributions("all") <= distributions("test")
    # the service's install carries neither the solver nor torch nor OpenCV
    assert not distributions("serve") & {"casadi", "torch", "opencv-python-headless",
                                         "scipy", "trimesh", "scikit-learn", "mujoco"}


BLOCK = """
import importlib.abc, sys
BLOCKED = {blocked!r}
class Absent(importlib.abc.MetaPathFinder):  # as if these distributions were not installed
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
sys.meta_path.insert(0, Absent())
"""


def _run_without(blocked, argv):
    import subprocess

    code = BLOCK.format(blocked=tuple(blocked)) + (
        "from graspdb.cli import main\n"
        f"sys.exit(main({list(argv)!r}))\n")
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=REPO, timeout=120)


def test_without_the_build_extra_build_says_what_to_install_and_serve_still_parses():
    heavy = ("casadi", "scipy", "trimesh", "torch", "sklearn", "mujoco", "yourdfpy",
             "matplotlib", "cv2", "dask", "distributed", "tqdm")
    res = _run_without(heavy, ["synth", "--hand", "barrett", "--object", "cylinder"])
    assert res.returncode == 2, res.stderr[-2000:]
    assert "install the 'build' extra: pip install 'graspdb[build]'" in res.stderr
    assert "Traceback" not in res.stderr
    res = _run_without(heavy, ["serve", "--help"])
    assert res.returncode == 0 and "--libraries" in res.stdout, res.stderr[-2000:]
    res = _run_without(heavy + ("zenoh",), ["query", "barrett", "cylinder", "--connect",
                                           "tcp/127.0.0.1:1"])
    assert res.returncode == 2 and "'graspdb[serve]'" in res.stderr, res.stderr[-2000:]


def test_sampling_without_scipy_says_what_to_install(tmp_path):
    res = _run_without(("scipy",), ["serve", "--libraries", str(tmp_path),
                                    "--sample-budget-ms", "5"])
    assert res.returncode == 2 and "pip install 'graspdb[sample]'" in res.stderr, res.stderr
    assert "Traceback" not in res.stderr
