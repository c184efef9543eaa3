"""The built wheel: one import name (graspdb) and its subpackages, importable outside the
repository, with nothing else at the top of site-packages."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SUBPACKAGES = ("graspdb.hands", "graspdb.objects", "graspdb.databases", "graspdb.runtime",
               "graspdb.runtime.tracking", "graspdb.builder", "graspdb.builder.physics")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    # from a copy of the sources: setuptools writes build/ and *.egg-info next to them
    src = out / "src"
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns(
        ".git", ".venv", "build", "dist", "*.egg-info", "__pycache__", "graspdb-build",
        ".pytest_cache", "out"))
    res = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet",
                          "--wheel-dir", str(out), str(src)],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    (path,) = out.glob("graspdb-*.whl")
    return path


def test_wheel_holds_only_graspdb(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/")[0] for n in names}
    assert top == {"graspdb", next(t for t in top if t.endswith(".dist-info"))}, top
    for pkg in SUBPACKAGES:
        assert pkg.replace(".", "/") + "/__init__.py" in names, pkg
    # the data the code opens by path next to itself
    for data in ("graspdb/builder/default_spec.yaml", "graspdb/builder/sdf_tricubic.c",
                 "graspdb/hands/sidecars/allegro_right.yaml"):
        assert data in names, data


def test_wheel_imports_in_a_fresh_venv(wheel, tmp_path):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True,
                   timeout=120)
    py = venv / "bin" / "python"
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()"
                                "['purelib'])"], capture_output=True, text=True, check=True
                               ).stdout.strip())
    before = set(os.listdir(site))
    # the outer pip installs into the fresh venv (which has none of its own)
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--quiet",
                    "--no-deps", "--no-index", str(wheel)], check=True, timeout=300)
    added = set(os.listdir(site)) - before
    assert {a for a in added if not a.endswith(".dist-info")} == {"graspdb"}, added
    assert (venv / "bin" / "graspdb").is_file()  # the console script
    # dependencies from this environment (PYTHONPATH: its .pth files, such as the
    # editable install's finder, are not run), the working folder away from the repository
    paths = sysconfig.get_paths()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(dict.fromkeys([paths["purelib"],
                                                                    paths["platlib"]])))
    code = ("import graspdb, " + ", ".join(SUBPACKAGES) + "\n"
            "from graspdb.databases import GraspLibrary\n"
            "from graspdb.hands import load_hand\n"
            "from graspdb.builder.spec import default_spec\n"
            "default_spec(); load_hand('barrett')\n"
            "print(graspdb.__file__)\n"
            "import importlib.util\n"
            "print([m for m in ('hands', 'objects', 'builder', 'runtime', 'databases')"
            " if importlib.util.find_spec(m) is not None])\n")
    res = subprocess.run([str(py), "-c", code], capture_output=True, text=True, cwd=tmp_path,
                         env=env, timeout=300)
    assert res.returncode == 0, (env["PYTHONPATH"], res.stderr[-3000:])
    where, stray = res.stdout.strip().splitlines()[-2:]
    assert Path(where).is_relative_to(site), where
    assert stray == "[]", stray
