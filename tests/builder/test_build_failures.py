"""Builds that meet an operating-system error fail cleanly: a message and exit status 2 for
an output that cannot be written, a library marked failed (its trials kept, no temporary
file left, the summary written) for a disk that fills mid-build, and a rerun that resumes
exactly."""

from __future__ import annotations

import errno
import json
import shutil

import pytest
import yaml

from graspdb.builder.build import BuildError, build
from graspdb.builder.spec import load_spec
from graspdb.builder.spec_reader import SpecError
from graspdb.cli import main
from graspdb.databases import GraspLibrary

SPEC = {"name": "tiny", "hands": ["barrett"], "objects": ["cylinder"], "mu": [0.9],
        "weight_ratios": [0.22], "starts": {"count": 4}, "output": "libs"}


def _spec(tmp_path, **changes):
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump({**SPEC, **changes}))
    return path


@pytest.mark.parametrize("where", ["a file", "under a file"])
def test_an_output_that_cannot_be_a_folder_is_refused_with_exit_2(tmp_path, capsys, where):
    blocker = tmp_path / "blocker"
    blocker.write_text("not a folder")
    out = blocker if where == "a file" else blocker / "libs"
    assert main(["build", str(_spec(tmp_path)), "--output", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"output folder {out}" in err and "valid: a folder" in err
    assert "Traceback" not in err
    with pytest.raises(BuildError, match="output folder"):
        build(load_spec(_spec(tmp_path)), output=out, quiet=True)


def test_a_number_beyond_float_is_a_spec_error(tmp_path):
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump(SPEC).replace("- 0.9", "- " + "9" * 400))
    with pytest.raises(SpecError, match=r"mu\[0\].*400 characters"):
        load_spec(path)


def test_a_disk_that_fills_mid_build_fails_the_library_cleanly(tmp_path, monkeypatch):
    """Every copy the library makes to commit rows (databases/library.py) fails with ENOSPC
    after writing part of the file: the library is failed with the system's reason, the
    summary is written, no partial copy is left; the next run resumes and finishes it."""
    import graspdb.databases.library as library

    spec = load_spec(_spec(tmp_path))
    real = shutil.copyfile

    def full_disk(src, dst, *a, **kw):
        with open(dst, "wb") as f:
            f.write(b"\0" * 1024)  # a partial copy, as a filling disk leaves it
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(library.shutil, "copyfile", full_disk)
    monkeypatch.setattr(library.GraspLibrary, "__init__", _checkpoint_every_row(
        library.GraspLibrary.__init__))
    report = build(spec, workers=1, quiet=True)
    (o,) = report.libraries
    assert o.status == "failed" and "No space left" in o.error
    summary = json.loads((spec.output / "build-summary.json").read_text())
    assert summary["libraries"][0]["status"] == "failed"
    assert not list(spec.output.glob("*.tmp-*"))
    monkeypatch.setattr(library.shutil, "copyfile", real)
    again = build(spec, workers=1, quiet=True)
    assert [x.status for x in again.libraries] == ["resumed"] and again.ok
    with GraspLibrary.open(spec.output / "barrett_cylinder.h5") as lib:
        assert lib.attrs()["state"] == "final" and len(lib.trials()) == 4


def _checkpoint_every_row(init):
    """GraspLibrary.__init__ with checkpoint_rows=1: the first trial already commits."""
    def wrapped(self, path, mode, fsync, checkpoint_rows, *a, **kw):
        return init(self, path, mode, fsync, 1, *a, **kw)
    return wrapped


def test_a_summary_that_cannot_be_written_is_reported(tmp_path, monkeypatch):
    import graspdb.builder.build as b

    spec = load_spec(_spec(tmp_path))

    def full(self, *a, **kw):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(b.Path, "write_text", full)
    with pytest.raises(BuildError, match="build summary could not be written"):
        build(spec, workers=1, quiet=True)
    monkeypatch.undo()
    assert not list(spec.output.glob("build-summary.json*"))
    with GraspLibrary.open(spec.output / "barrett_cylinder.h5") as lib:
        assert lib.attrs()["state"] == "final"
