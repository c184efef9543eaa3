"""Saved object models: `graspdb object fit` writes one, synth and load_model read it back."""

import json

import numpy as np
import pytest

from graspdb.cli import main
from graspdb.objects.models import ObjectModelError, load_model, save_model
from graspdb.objects.superquadric import cylinder


def test_object_fit_cli_writes_a_model_that_rebuilds_g(shared_data, tmp_path, capsys):
    src = shared_data / "objects/pointclouds/find-superquadric/box.xyzrgb.txt"
    out = tmp_path / "box.json"
    assert main(["object", "fit", str(src), "--out", str(out)]) == 0
    assert "training points" in capsys.readouterr().out
    gp = load_model(out)
    doc = json.loads(out.read_text())
    assert gp.kind == "gp" and len(doc["file_to_object"]) == 4
    p = np.random.default_rng(0).normal(size=(20, 3)) * 0.05
    again = load_model(out)
    assert np.array_equal(gp.g(p), again.g(p))
    assert main(["synth", "--hand", "barrett", "--object-model", str(out), "--starts", "1",
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["object"]["kind"] == "gp"


def test_superquadric_models_round_trip(tmp_path):
    save_model(cylinder(), tmp_path / "c.json")
    back = load_model(tmp_path / "c.json")
    assert np.array_equal(back.params, cylinder().params)


@pytest.mark.parametrize("text, needle", [("not json", "not a readable"),
                                          ('{"schema": "other"}', "valid: "),
                                          ('{"schema": "graspdb.object-model/1", "surface": '
                                           '{"kind": "nurbs"}}', "unknown surface kind")])
def test_bad_model_files_get_clear_errors(tmp_path, text, needle):
    f = tmp_path / "m.json"
    f.write_text(text)
    with pytest.raises(ObjectModelError, match=needle):
        load_model(f)


def test_cli_reports_a_millimetre_mesh_instead_of_a_traceback(shared_data, capsys):
    assert main(["object", "fit", str(shared_data / "objects/misc/duck/duck.obj"),
                 "--out", "/dev/null"]) == 2
    assert "not in metres" in capsys.readouterr().err


def test_a_banana_mesh_gives_a_gp_without_a_phantom_solid(shared_data):
    """The banana's box centre lies outside the banana: labelled inside (the paper's single
    inside point) it grew a phantom solid, a fifth of the level set > 3 mm off the mesh."""
    import trimesh

    from graspdb.objects.mesh_truth import MeshTruth
    from graspdb.objects.models import gp_from_file
    from graspdb.objects.surface_error import surface_error

    gp, loaded = gp_from_file(shared_data / "objects/ycb/011_banana/decimated_3k.ply")
    assert not loaded.mesh.contains(gp.centre[None])[0]  # (by 1 mm: under the hollow side)
    q = trimesh.sample.sample_surface_even(loaded.mesh, 1000, seed=1)[0]
    e = surface_error(gp, q, MeshTruth(loaded.mesh).signed_distance, gp.centre, gp.axes,
                      n=1000)
    assert e.truth_to_model_mean < 1e-3 and e.model_to_truth_mean < 1e-3
    assert e.model_far_fraction < 0.02 and e.model_to_truth_max < 6e-3
