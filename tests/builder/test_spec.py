"""The build spec: YAML and TOML load alike; every error names the field and what is valid."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from graspdb.builder.spec import (PAPER_MU, PAPER_RATIOS, SpecError, default_spec, load_spec,
                          parse_spec)
from graspdb.errors import GraspdbError

REPO = Path(__file__).resolve().parents[2]
SIDECAR = REPO / "hands" / "sidecars" / "barrett_bh280.yaml"


def parse(doc: dict, base: Path = REPO):
    return parse_spec(doc, base, "spec.yaml")


def error(doc: dict, base: Path = REPO) -> str:
    with pytest.raises(SpecError) as info:
        parse(doc, base)
    assert isinstance(info.value, GraspdbError)
    return str(info.value)


BASE = {"hands": ["barrett"], "objects": ["cylinder"]}


def test_yaml_and_toml_give_the_same_spec(tmp_path):
    (tmp_path / "m.json").write_text("{}")
    (tmp_path / "n.yaml").write_text(
        "name: nightly\noutput: libs\nhands: [barrett, icub]\n"
        "objects:\n  - builtin: cylinder\n  - {superquadric: [0.03, 0.04, 0.05, 0.5, 1.0], "
        "name: box}\n  - {model: m.json}\n"
        "mu: [0.5, 0.9]\nweight_ratios: [0.22]\nstarts: {scheme: paper, count: 12}\n"
        "solver: {max_iter: 300, continuation: false, retry_cold: false, compile: true}\n")
    (tmp_path / "n.toml").write_text(
        'name = "nightly"\noutput = "libs"\nhands = ["barrett", "icub"]\n'
        'mu = [0.5, 0.9]\nweight_ratios = [0.22]\n'
        '[[objects]]\nbuiltin = "cylinder"\n'
        '[[objects]]\nsuperquadric = [0.03, 0.04, 0.05, 0.5, 1.0]\nname = "box"\n'
        '[[objects]]\nmodel = "m.json"\n'
        '[starts]\nscheme = "paper"\ncount = 12\n'
        '[solver]\nmax_iter = 300\ncontinuation = false\nretry_cold = false\ncompile = true\n')
    y, t = load_spec(tmp_path / "n.yaml"), load_spec(tmp_path / "n.toml")
    assert y.to_dict() | {"source": ""} == t.to_dict() | {"source": ""}
    assert [h.label for h in y.hands] == ["barrett", "icub"]
    assert [o.label for o in y.objects] == ["cylinder", "box", "m"]
    assert y.objects[2].model == tmp_path / "m.json"  # relative to the spec file
    assert y.output == tmp_path / "libs"
    assert y.mu == (0.5, 0.9) and y.weight_ratios == (0.22,) and y.weights is None
    assert y.starts.count == 12 and y.solver.program.max_iter == 300 and y.solver.compile is True
    assert not y.solver.continuation and not y.solver.retry_cold


def test_defaults_are_the_papers_experiment():
    s = parse(BASE)
    assert s.mu == PAPER_MU and s.weight_ratios == PAPER_RATIOS
    assert s.starts.scheme == "paper" and s.starts.count == 126
    assert s.solver.continuation and s.solver.retry_cold and s.solver.compile is None
    assert parse({**BASE, "weights": [9.9, 19.8]}).weights == (9.9, 19.8)


def test_builtin_default_spec(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    s = default_spec()
    assert [h.label for h in s.hands] == ["barrett", "icub"]
    assert [o.builtin for o in s.objects] == ["cylinder"]
    assert s.output == tmp_path / "graspdb-build"
    assert s.starts.count < 126


def test_hand_from_files(shared_data):
    urdf = shared_data / "hands" / "barrett_bh280_urdf" / "bh280.urdf"
    s = parse({**BASE, "hands": [{"file": str(urdf), "sidecar": "hands/sidecars/"
                                  "barrett_bh280.yaml"}]})
    h = s.hands[0]
    assert h.file == urdf and h.sidecar == SIDECAR and h.label == "barrett_bh280"


def _own_barrett(shared_data, tmp_path, sidecar_line: str) -> dict:
    """A hand entry "own": the shared Barrett URDF with the shipped sidecar plus one line."""
    sidecar = tmp_path / "barrett.yaml"
    sidecar.write_text(SIDECAR.read_text() + f"\n{sidecar_line}\n")
    return {"file": str(shared_data / "hands" / "barrett_bh280_urdf" / "bh280.urdf"),
            "sidecar": str(sidecar), "name": "own"}


def _shipped_allegro(shared_data) -> dict:
    return {"file": str(shared_data / "hands/wonik_allegro_mjcf/right_hand.xml"),
            "sidecar": str(REPO / "hands/sidecars/allegro_right.yaml"), "name": "allegro"}


def _margin_per_hand(name: str, **spec) -> dict:
    """{hand label: margins_for(job).<name>} of the jobs of BASE updated with ``spec``."""
    from graspdb.builder.jobs import expand, margins_for

    return {j.hand.label: getattr(margins_for(j), name)
            for j in expand(parse({**BASE, **spec}))}


def test_the_friction_margin_comes_from_the_hand_entry_the_spec_or_the_sidecar(
        shared_data, tmp_path):
    own = _own_barrett(shared_data, tmp_path, "friction_margin: 0.25")

    def friction(**spec):
        return _margin_per_hand("friction", **spec)

    # the sidecar's where the spec names none; a hand without one keeps the default
    assert friction(hands=[own, "barrett"]) == {"own": 0.25, "barrett": 0.1}
    # the spec's margins.friction, named, wins over the sidecar's
    assert friction(hands=[own, "barrett"], margins={"friction": 0.05}) == \
        {"own": 0.05, "barrett": 0.05}
    # and a hand entry's own wins over both
    assert friction(hands=[{**own, "friction_margin": 0.4}, {"builtin": "barrett",
                                                            "friction_margin": 0.0}],
                    margins={"friction": 0.05}) == {"own": 0.4, "barrett": 0.0}
    # the shipped Allegro sidecar plans with 0.3 (README "The friction margin")
    assert friction(hands=[_shipped_allegro(shared_data)]) == {"allegro": 0.3}
    msg = error({**BASE, "hands": [{"builtin": "barrett", "friction_margin": 0.95}]})
    assert "hands[0].friction_margin" in msg and "0 <= friction_margin <= 0.9" in msg


def test_all_loads_comes_from_the_hand_entry_the_spec_or_the_sidecar(shared_data, tmp_path):
    own = _own_barrett(shared_data, tmp_path, "all_loads: true")

    def all_loads(**spec):
        return _margin_per_hand("all_loads", **spec)

    # the sidecar's where the spec names none; a hand without one keeps the default (off)
    assert all_loads(hands=[own, "barrett"]) == {"own": True, "barrett": False}
    # the spec's margins.all_loads, named, wins over the sidecar's, even when it is false
    assert all_loads(hands=[own, "barrett"], margins={"all_loads": False}) == \
        {"own": False, "barrett": False}
    assert all_loads(hands=[own, "barrett"], margins={"all_loads": True}) == \
        {"own": True, "barrett": True}
    # and a hand entry's own wins over both
    assert all_loads(hands=[{**own, "all_loads": False}, {"builtin": "barrett",
                                                          "all_loads": True}],
                     margins={"all_loads": True}) == {"own": False, "barrett": True}
    # the shipped Allegro sidecar plans for every axis (README "Grasps that hold")
    assert all_loads(hands=[_shipped_allegro(shared_data)]) == {"allegro": True}


def test_unknown_hand_lists_the_valid_ones():
    msg = error({**BASE, "hands": ["barret"]})
    assert "hands[0]" in msg and "'barret'" in msg and "barrett, icub" in msg


def test_bad_mu_names_the_element_and_the_range():
    msg = error({**BASE, "mu": [0.5, -0.1]})
    assert "mu[1]" in msg and "-0.1" in msg and "0 < mu <= 5" in msg
    assert "repeats" in error({**BASE, "mu": [0.5, 0.5]})
    assert "a list of one or more numbers" in error({**BASE, "mu": 0.5})
    assert "mu[0]" in error({**BASE, "mu": ["0.5"]})


def test_weights_and_ratios():
    assert "one of weights (N) or weight_ratios" in error(
        {**BASE, "weights": [1.0], "weight_ratios": [0.2]})
    msg = error({**BASE, "weight_ratios": [1.5]})
    assert "weight_ratios[0]" in msg and "0 < ratio <= 1" in msg
    assert "weights[0]" in error({**BASE, "weights": [-2.0]})


def test_an_objects_own_mass_is_its_librarys_one_weight_and_is_recorded():
    from graspdb.builder.jobs import expand, input_hashes, library_spec, resolve_hand, weights_N
    from graspdb.builder.spec import STANDARD_GRAVITY

    s = parse({**BASE, "mu": [0.5, 0.9], "objects": ["cylinder", {"builtin": "cylinder",
                                                                  "name": "can", "mass": 0.349}]})
    plain, heavy = expand(s)
    hand = resolve_hand(plain.hand)
    assert weights_N(s, hand, plain.obj) == tuple(hand.weight_for_ratio(r) for r in PAPER_RATIOS)
    assert weights_N(s, hand, heavy.obj) == pytest.approx((0.349 * STANDARD_GRAVITY,))
    recorded = library_spec(heavy, hand)
    assert recorded["object"]["mass_kg"] == 0.349
    assert recorded["weights_N"] == pytest.approx([0.349 * 9.80665])
    # without a mass nothing new is recorded, so earlier libraries keep their input hashes
    assert "mass_kg" not in library_spec(plain, hand)["object"]
    assert input_hashes(plain, hand)["spec"] != input_hashes(heavy, hand)["spec"]
    for bad in (0, -1.0, 150, "heavy"):
        msg = error({**BASE, "objects": [{"builtin": "cylinder", "mass": bad}]})
        assert "objects[0].mass" in msg and "kg" in msg, msg


def test_unknown_keys_list_the_valid_ones():
    msg = error({**BASE, "muu": [0.5]})
    assert "muu: unknown key" in msg and "weight_ratios" in msg and "solver" in msg
    msg = error({**BASE, "solver": {"max_iters": 10}})
    assert "solver.max_iters: unknown key" in msg and "max_iter" in msg
    msg = error({**BASE, "objects": [{"builtin": "cylinder", "colour": "red"}]})
    assert "objects[0].colour: unknown key" in msg


def test_missing_files_are_named_with_their_field(tmp_path):
    msg = error({**BASE, "objects": ["cylinder", {"file": "nope.ply", "scale": 0.001}]},
                tmp_path)
    assert "objects[1].file" in msg and "nope.ply" in msg and str(tmp_path) in msg
    msg = error({**BASE, "hands": [{"file": "x.urdf", "sidecar": str(SIDECAR)}]})
    assert "hands[0].file" in msg and "no such file" in msg
    assert "hands[0].sidecar: missing" in error({**BASE, "hands": [{"file": "x.urdf"}]})
    with pytest.raises(SpecError, match="no such spec file"):
        load_spec(tmp_path / "absent.yaml")


def test_wrong_types_and_values():
    msg = error({**BASE, "objects": [{"file": "README.md", "scale": "mm"}]})
    assert "objects[0].scale" in msg and "'mm'" in msg and "> 0" in msg
    assert "objects[0].scale" in error({**BASE, "objects": [{"file": "README.md",
                                                             "scale": -1}]})
    msg = error({**BASE, "starts": {"count": 500}})
    assert "starts.count" in msg and "1..126" in msg
    assert "starts.count" in error({**BASE, "starts": {"count": True}})
    msg = error({**BASE, "starts": {"scheme": "random"}})
    assert "starts.scheme" in msg and "paper, facing" in msg
    msg = error({**BASE, "solver": {"continuation": "yes"}})
    assert "solver.continuation" in msg and "true or false" in msg
    msg = error({**BASE, "objects": [{"superquadric": [0.03, 0.04, 0.05, 3.0, 1.0]}]})
    assert "objects[0].superquadric" in msg and "eps1" in msg
    assert "objects[0].superquadric" in error({**BASE, "objects": [{"superquadric": [1, 2]}]})
    assert "objects[0].builtin" in error({**BASE, "objects": ["cube"]})
    assert "exactly one of them" in error({**BASE, "objects": [{"builtin": "cylinder",
                                                                "model": "m.json"}]})
    assert "scale, viewpoint and surface only with file" in error(
        {**BASE, "objects": [{"builtin": "cylinder", "scale": 2}]})
    assert "hands: missing or empty" in error({"objects": ["cylinder"]})
    assert "(top level)" in error([1, 2])


def test_duplicate_library_names_are_refused():
    msg = error({**BASE, "objects": ["cylinder", {"builtin": "cylinder"}]})
    assert "objects[1].name" in msg and "distinct names" in msg
    assert parse({**BASE, "objects": ["cylinder", {"builtin": "cylinder", "name": "c2"}]})
    assert "letters, digits" in error({**BASE, "objects": [{"builtin": "cylinder",
                                                            "name": "a b"}]})


def test_invalid_yaml_and_suffix(tmp_path):
    (tmp_path / "bad.yaml").write_text("hands: [barrett\n")
    with pytest.raises(SpecError, match="not valid YAML"):
        load_spec(tmp_path / "bad.yaml")
    (tmp_path / "bad.toml").write_text("hands = [\n")
    with pytest.raises(SpecError, match="not valid TOML"):
        load_spec(tmp_path / "bad.toml")
    (tmp_path / "spec.json").write_text("{}")
    with pytest.raises(SpecError, match=r"\.yaml, \.yml, \.toml"):
        load_spec(tmp_path / "spec.json")


def test_solver_hessian_auto_or_a_named_one_reaches_the_program_options():
    from graspdb.builder.jobs import expand, make_task, resolve_hand, resolve_object

    assert parse(BASE).solver.program.hessian is None  # auto: the surface kind's choice
    s = parse({**BASE, "solver": {"hessian": "limited-memory"}})
    assert s.solver.program.hessian == "limited-memory"
    job = expand(s)[0]
    task = make_task(job, resolve_hand(job.hand), resolve_object(job.obj), {})
    assert task.options.hessian == "limited-memory"
    msg = error({**BASE, "solver": {"hessian": "bfgs"}})
    assert "solver.hessian" in msg and "'bfgs'" in msg
    assert "auto, exact, limited-memory" in msg


def test_margins_and_a_hands_own_all_loads_reach_the_program_options():
    from graspdb.builder.jobs import expand, library_spec, make_task, resolve_hand, resolve_object
    from graspdb.builder.margins import Margins

    assert parse(BASE).margins == Margins()
    s = parse({**BASE, "hands": ["barrett", {"builtin": "icub", "all_loads": False}],
               "margins": {"friction": 0.2, "epsilon_min": 0.01, "min_normal_force_ratio": 0.1,
                           "link_clearance": 0.002, "all_loads": True}})
    jobs = {j.hand.label: j for j in expand(s)}
    for name, all_loads in (("barrett", True), ("icub", False)):
        job = jobs[name]
        hand = resolve_hand(job.hand)
        task = make_task(job, hand, resolve_object(job.obj), {})
        assert task.options.margins == Margins(  # the iCub has no real geometry to keep out
            0.2, 0.01, 0.1, link_clearance=0.002 if name == "barrett" else 0.0,
            all_loads=all_loads)
        assert library_spec(job, hand)["margins"]["all_loads"] is all_loads
    assert "margins.friction" in error({**BASE, "margins": {"friction": 1.5}})
    assert "margins.link_clearance" in error({**BASE, "margins": {"link_clearance": 0.5}})
    assert "margins.all_loads" in error({**BASE, "margins": {"all_loads": "yes"}})
    msg = error({**BASE, "margins": {"epsilon": 0.1}})
    assert "epsilon_min" in msg and "all_loads" in msg  # the valid keys
    assert "hands[0].builtin" in error({**BASE, "hands": [{"builtin": "shadow"}]})
    assert parse(BASE).validate is False and parse({**BASE, "validate": True}).validate
    assert "validate" in error({**BASE, "validate": "yes"})


def test_a_hands_own_retry_cold_and_skip_dominated_win_over_the_spec():
    from graspdb.builder.jobs import expand, library_spec, make_task, resolve_hand, resolve_object

    s = parse({**BASE, "hands": ["barrett", {"builtin": "icub", "retry_cold": False}],
               "solver": {"retry_cold": True}})
    for job in expand(s):
        hand = resolve_hand(job.hand)
        task = make_task(job, hand, resolve_object(job.obj), {})
        assert task.retry_cold is (job.hand.label == "barrett")
        assert library_spec(job, hand)["solver"]["retry_cold"] is task.retry_cold
    s = parse({**BASE, "hands": [{"builtin": "barrett", "retry_cold": True}],
               "solver": {"retry_cold": False}})
    assert make_task(expand(s)[0], resolve_hand(s.hands[0]), resolve_object(s.objects[0]),
                     {}).retry_cold
    s = parse({**BASE, "hands": ["barrett", {"builtin": "icub", "skip_dominated": True}]})
    assert {j.hand.label: make_task(j, resolve_hand(j.hand), resolve_object(j.obj),
                                    {}).skip_dominated for j in expand(s)} == \
        {"barrett": False, "icub": True}
    s = parse({**BASE, "solver": {"skip_dominated": True}})
    job = expand(s)[0]
    assert library_spec(job, resolve_hand(job.hand))["solver"]["skip_dominated"] is True
    assert "skip_dominated" not in library_spec(*[(j, resolve_hand(j.hand)) for j in
                                                  expand(parse(BASE))][0])["solver"]
    msg = error({**BASE, "hands": [{"builtin": "barrett", "retry_cold": "no"}]})
    assert "hands[0].retry_cold" in msg and "true or false" in msg
    assert "retry_cold" in error({**BASE, "hands": [{"builtin": "barrett", "retry": False}]})


def test_a_builtin_hand_without_the_shared_data_is_verified_without_real_geometry_and_says_so(
        monkeypatch):
    import graspdb.hands.real_geometry as rg
    from graspdb.builder.jobs import expand, hand_geometry_for, resolve_hand

    def missing():
        raise rg.SharedDataError("shared data folder not found; looked at /nowhere")

    monkeypatch.setattr(rg, "shared_data_root", missing)
    rg._from_file.cache_clear()
    job = expand(parse(BASE))[0]
    with pytest.warns(UserWarning, match="barrett: grasps verified without the real hand "
                                         "geometry .*looked at /nowhere"):
        assert hand_geometry_for(job.hand, resolve_hand(job.hand)) is None


def test_a_file_object_can_ask_for_the_grid_surface(shared_data, tmp_path):
    from graspdb.builder.jobs import resolve_object

    can = shared_data / "objects/ycb/005_tomato_soup_can/decimated_3k.ply"
    spec = parse({**BASE, "objects": [{"file": str(can), "surface": "grid", "name": "can"}]})
    entry = spec.objects[0]
    assert entry.surface == "grid" and parse({**BASE, "objects": [
        {"file": str(can)}]}).objects[0].surface == "auto"
    msg = error({**BASE, "objects": [{"file": str(can), "surface": "mesh"}]})
    assert "objects[0].surface" in msg and "'auto' or 'grid' or 'gp'" in msg
    assert "only with file" in error({**BASE, "objects": [{"builtin": "cylinder",
                                                           "surface": "grid"}]})
    obj = resolve_object(entry)  # the mesh's own signed distance, no GP fitted
    assert obj.surface.kind == "sdf_grid" and obj.truth_mesh is not None
    assert obj.surface.source["built_from"] == "mesh" and obj.surface.error["max_m"] < 3e-3
    assert obj.surface.name == "can"
    auto = resolve_object(parse({**BASE, "objects": [{"file": str(can)}]}).objects[0])
    assert auto.surface.kind == "sdf_grid"  # auto: a mesh gets the grid
    gp = resolve_object(parse({**BASE, "objects": [{"file": str(can), "surface": "gp"}]}
                              ).objects[0])
    assert gp.surface.kind == "gp" and gp.file_to_object is not None


def test_the_limited_memory_system_reaches_the_program_and_only_those_libraries_specs(
        shared_data, tmp_path):
    """``solver.lbfgs_system`` (default extended) goes to every program; a library records
    it only where its program's Hessian is limited-memory: a mesh's grid, a saved GP, or a
    spec that asks for it; a superquadric's (exact) spec stays as it was."""
    from graspdb.builder.jobs import expand, library_spec, make_task, resolve_hand, resolve_object

    can = shared_data / "objects/ycb/005_tomato_soup_can/decimated_3k.ply"
    sq_model = tmp_path / "sq.json"
    sq_model.write_text('{"kind": "superquadric", "params": [0.03, 0.03, 0.06, 1, 1]}')
    gp_model = tmp_path / "gp.json"
    gp_model.write_text('{"kind": "gp"}')
    objects = ["cylinder", {"file": str(can), "name": "can"}, {"model": str(gp_model)},
               {"model": str(sq_model)}]
    hand = resolve_hand(parse(BASE).hands[0])
    for doc, value in (({}, "extended"), ({"lbfgs_system": "sherman-morrison"},
                                          "sherman-morrison")):
        s = parse({**BASE, "objects": objects, "solver": doc})
        assert s.solver.program.lbfgs_system == value
        jobs = expand(s)
        recorded = [library_spec(j, hand)["solver"].get("lbfgs_system") for j in jobs]
        assert recorded == [None, value, value, None]
        task = make_task(jobs[0], hand, resolve_object(jobs[0].obj), {})
        assert task.options.lbfgs_system == value
    forced = parse({**BASE, "solver": {"hessian": "limited-memory"}})
    assert library_spec(expand(forced)[0], hand)["solver"]["lbfgs_system"] == "extended"
    msg = error({**BASE, "solver": {"lbfgs_system": "woodbury"}})
    assert "solver.lbfgs_system" in msg and "extended, sherman-morrison" in msg


def test_a_file_object_is_named_after_its_folder_when_the_file_name_is_generic(shared_data):
    can = shared_data / "objects/ycb/005_tomato_soup_can/decimated_3k.ply"
    assert parse({**BASE, "objects": [{"file": str(can)}]}).objects[0].label == \
        "005_tomato_soup_can"


def test_solver_presolve_smoothing_reaches_the_program_options_and_the_library_spec():
    from graspdb.builder.jobs import expand, library_spec, make_task, resolve_hand, resolve_object

    assert parse(BASE).solver.program.presolve_sigma == 1.0  # grids: the first stage on
    s = parse({**BASE, "solver": {"presolve_smoothing": 0}})
    job = expand(s)[0]
    hand = resolve_hand(job.hand)
    task = make_task(job, hand, resolve_object(job.obj), {})
    assert task.options.presolve_sigma == 0.0
    assert library_spec(job, hand)["solver"]["presolve_smoothing"] == 0.0
    msg = error({**BASE, "solver": {"presolve_smoothing": -1}})
    assert "solver.presolve_smoothing" in msg and "0 ≤ nodes ≤ 4" in msg


def test_presolve_unloaded_reaches_the_options_and_the_spec_of_a_library_with_weight_0():
    from graspdb.builder.jobs import expand, library_spec, make_task, resolve_hand, resolve_object

    assert parse(BASE).solver.program.presolve_unloaded is False
    for weights, recorded in [([0.0, 5.0], True), ([5.0], False)]:
        job = expand(parse({**BASE, "weights": weights,
                            "solver": {"presolve_unloaded": True}}))[0]
        hand = resolve_hand(job.hand)
        assert make_task(job, hand, resolve_object(job.obj), {}).options.presolve_unloaded
        # recorded only where a weight-0 cell makes it matter: other libraries keep hashes
        assert ("presolve_unloaded" in library_spec(job, hand)["solver"]) is recorded
    msg = error({**BASE, "solver": {"presolve_unloaded": "sometimes"}})
    assert "solver.presolve_unloaded" in msg


def test_the_first_stages_cap_and_the_stall_rule_reach_the_program_and_the_library_spec():
    from graspdb.builder.iterate_watch import Stall
    from graspdb.builder.jobs import expand, library_spec, make_task, resolve_hand, resolve_object

    s = parse({**BASE, "solver": {"presolve_max_iter": 150,
                                  "stall": {"after": 200, "violation": 1e-3}}})
    job = expand(s)[0]
    hand = resolve_hand(job.hand)
    task = make_task(job, hand, resolve_object(job.obj), {})
    assert task.options.presolve_max_iter == 150
    assert task.options.stall == Stall(200, 1e-3)
    recorded = library_spec(job, hand)["solver"]
    assert recorded["presolve_max_iter"] == 150
    assert recorded["stall"] == {"after": 200, "violation": 1e-3}
    off = parse({**BASE, "solver": {"stall": None, "presolve_max_iter": None}}).solver.program
    assert off.stall is None and off.presolve_max_iter is None
    assert parse({**BASE, "solver": {"stall": False}}).solver.program.stall is None
    # checkpoints: a list, kept in order of iteration and recorded as given
    steps = [{"after": 200, "violation": 0.01}, {"after": 100, "violation": 0.03}]
    two = parse({**BASE, "solver": {"stall": steps}}).solver.program.stall
    assert two == Stall(200, 0.01, earlier=((100, 0.03),))
    assert two.to_doc() == sorted(steps, key=lambda d: d["after"])
    # by default the surface kind's rule, recorded as such
    assert parse(BASE).solver.program.stall == "auto"
    assert library_spec(expand(parse(BASE))[0], hand)["solver"]["stall"] == "auto"
    for bad, words in [({"stall": {"after": 10}}, ("solver.stall.violation", "missing")),
                       ({"stall": {"after": 0, "violation": 1}}, ("solver.stall.after",
                                                                  "1..100000")),
                       ({"stall": {"after": 10, "violation": -1}}, ("solver.stall.violation",
                                                                    "> 0")),
                       ({"stall": {"after": 10, "violation": 1, "when": 3}},
                        ("solver.stall.when", "after, violation")),
                       ({"stall": 3}, ("solver.stall", '"auto", null or')),
                       ({"stall": "fast"}, ("solver.stall", '"auto", null or')),
                       ({"stall": [{"after": 100, "violation": 0.03}, 5]},
                        ("solver.stall[1]", "a list of those")),
                       ({"stall": [{"after": 100}]}, ("solver.stall[0].violation", "missing")),
                       ({"presolve_max_iter": 0}, ("solver.presolve_max_iter", "1..100000"))]:
        msg = error({**BASE, "solver": bad})
        assert all(w in msg for w in words), (bad, msg)


def test_the_link_clearance_is_kept_only_for_hands_with_real_geometry():
    """margins.link_clearance keeps the real links between the collision points out of the
    object; the iCub built-in has no description file, so its library is planned (and its
    spec stored) without it, the Barrett's with it."""
    from graspdb.builder.jobs import expand, library_spec, make_task, resolve_hand, resolve_object

    s = parse({**BASE, "hands": ["barrett", "icub"], "margins": {"link_clearance": 0.002}})
    for job in expand(s):
        hand = resolve_hand(job.hand)
        want = 0.002 if job.hand.label == "barrett" else 0.0
        assert library_spec(job, hand)["margins"]["link_clearance"] == want
        task = make_task(job, hand, resolve_object(job.obj), {})
        assert task.options.margins.link_clearance == want


def test_a_mesh_objects_weight_acts_at_its_volumes_centre_in_every_trial(shared_data):
    """The mug scan's centre of mass (≈ 8 mm off its frame's origin) reaches every trial of
    its library and is named in its spec (a new input: no library planned with the weight at
    the origin resumes); the built-in cylinder's stays at its centre."""
    from graspdb.builder.jobs import expand, library_spec, make_task, resolve_hand, resolve_object
    from graspdb.objects.mass import mesh_mass_properties

    mug = shared_data / "objects/ycb/025_mug/decimated_3k.ply"
    jobs = {j.obj.label: j for j in expand(parse(
        {**BASE, "objects": ["cylinder", {"file": str(mug), "surface": "grid"}]}))}
    hand = resolve_hand(jobs["cylinder"].hand)
    obj = resolve_object(jobs["025_mug"].obj)
    expected = mesh_mass_properties(obj.truth_mesh).centre_of_mass
    np.testing.assert_allclose(obj.centre_of_mass, expected, atol=1e-12)
    assert np.linalg.norm(expected) > 3e-3 and "uniform density" in obj.centre_of_mass_source
    task = make_task(jobs["025_mug"], hand, obj, {})
    assert {t.centre_of_mass for t in task.trials} == {tuple(obj.centre_of_mass)}
    assert library_spec(jobs["025_mug"], hand)["object"]["weight_at"] == "centre_of_mass"
    cyl = resolve_object(jobs["cylinder"].obj)
    assert cyl.centre_of_mass == (0.0, 0.0, 0.0)
    assert "weight_at" not in library_spec(jobs["cylinder"], hand)["object"]


def test_the_facing_start_scheme_is_read_and_gives_its_starts():
    from graspdb.builder.jobs import expand, resolve_hand, resolve_object, starts_for

    s = parse({**BASE, "starts": {"scheme": "facing", "count": 6, "standoff": 0.04}})
    assert (s.starts.scheme, s.starts.count, s.starts.standoff) == ("facing", 6, 0.04)
    job = expand(s)[0]
    starts = starts_for(job, resolve_hand(job.hand), resolve_object(job.obj).surface)
    assert len(starts) == 6 and all(st.label.startswith("facing/") for st in starts)
