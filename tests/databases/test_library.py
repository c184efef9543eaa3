"""Grasp libraries: round trip of real solver results, crash and resume, clusters, errors."""

import dataclasses
import json
import os
import pickle
import re
import shutil
import signal
import subprocess
import sys
from collections import Counter
from datetime import datetime
from pathlib import Path

import h5py
import numpy as np
import pytest

import graspdb
from graspdb.builder.program import TrialParams
from graspdb.builder.starts import paper_starts
from graspdb.builder.synth import run_trial
from graspdb.builder.verify import Verdict
from graspdb.databases import GraspLibrary, GraspTable, LibraryError, TrialTable
from graspdb.databases.schema import GRASP_COLUMNS, TRIAL_COLUMNS
from graspdb.hands import load_hand
from graspdb.hands.kinematics import hand_points
from graspdb.objects.gp import GPSurface, fibonacci_sphere
from graspdb.objects.gp_fit import GPFitOptions, fit_gp_surface
from graspdb.objects.registry import load_object
from graspdb.objects.superquadric import Superquadric

REPO = Path(__file__).resolve().parents[2]
SPEC = {"hand": "barrett", "object": "cylinder", "mu": [0.5], "weight_ratio": [0.44],
        "starts": 6, "options": {"compile": True, "nested": {"x": None}}}
HASHES = {"hand": "a" * 64, "object": "b" * 64}


def key(g) -> str:
    return f"mu={g.trial.mu}|w={g.trial.weight:.4f}|start={g.start.index}"


def same_json(a, b) -> bool:
    # NaN != NaN, so compare the exact text (floats print their exact repr)
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


@pytest.fixture(scope="module")
def barrett_trials():
    """Six real Barrett trials on the cylinder (μ 0.5), three verified and three failed by
    construction, so every count below holds on any CPU.

    Which starts converge differs between machines (IPOPT/MUMPS/BLAS round differently), so
    the verified ones are the first three of the paper's 12 starts that verify at ratio 0.22
    (that cell verifies about 90 % of its starts, bench/physics.py), and the failed ones carry
    a weight ratio of 1.2: 54 N against at most 3 × 15 N of finger force, which no solver
    outcome can balance.
    """
    hand, obj = load_hand("barrett"), load_object("cylinder")
    ok_trial = TrialParams(0.5, hand.weight_for_ratio(0.22))
    heavy = TrialParams(0.5, hand.weight_for_ratio(1.2))
    assert heavy.weight > len(hand.contacts) * hand.max_contact_force
    starts = paper_starts(obj.bounding_radius, palm_normal=hand.palm_normal, n=12)
    ok = []
    for s in starts:
        g = run_trial(hand, obj, ok_trial, s)
        if g.verified:
            ok.append(g)
            if len(ok) == 3:
                break
    assert len(ok) == 3, f"only {len(ok)} of 12 starts verified at μ 0.5, ratio 0.22"
    failed = [run_trial(hand, obj, heavy, s) for s in starts[:3]]
    assert not any(g.verified for g in failed)
    grasps = [ok[0], failed[0], ok[1], ok[2], failed[1], failed[2]]  # grasps[3] verifies
    return hand, obj, grasps


def cells(grasps) -> list[dict]:
    """The summary's cells, worked out from the trials themselves (sorted by μ, weight)."""
    out: dict = {}
    for g in grasps:
        c = out.setdefault((g.trial.mu, g.trial.weight), {
            "mu": g.trial.mu, "weight_N": g.trial.weight, "trials": 0, "verified": 0})
        c["trials"] += 1
        c["verified"] += int(g.verified)
    return [out[k] for k in sorted(out)]


@pytest.fixture
def library(tmp_path, barrett_trials) -> Path:
    hand, obj, grasps = barrett_trials
    path = tmp_path / "barrett_cylinder.h5"
    with GraspLibrary.create(path, hand, obj, SPEC, HASHES, mass_kg=0.3) as lib:
        assert [lib.append_trial(g.to_record(), key(g)) for g in grasps] == list(range(len(grasps)))
    return path


def test_every_trial_and_grasp_reads_back_exactly(library, barrett_trials):
    hand, obj, grasps = barrett_trials
    verified = [g for g in grasps if g.verified]
    with GraspLibrary.open(library) as lib:
        t, G = lib.trials(), lib.grasps()
        assert isinstance(t, TrialTable) and isinstance(G, GraspTable)
        assert len(lib) == len(t) == 6 and lib.n_grasps == len(G) == len(verified)
        eq = np.testing.assert_array_equal
        row = 0
        for i, g in enumerate(grasps):
            s = g.solution
            assert (t.key[i], t.start_index[i], t.start_label[i]) == (key(g), g.start.index,
                                                                     g.start.label)
            eq(t.initial_palm_position[i], g.start.position)
            eq(t.initial_palm_quaternion_xyzw[i], g.start.quaternion)
            assert (t.mu[i], t.weight[i], t.torque_length[i]) == (
                g.trial.mu, g.trial.weight, g.trial.torque_length)
            eq(t.gravity[i], g.trial.gravity)
            assert (t.status[i], t.success[i], t.iterations[i]) == (s.status, s.success,
                                                                    s.iterations)
            assert (t.solve_time_s[i], t.constraint_violation[i], t.normalised_objective[i]) == (
                s.solve_time, s.constraint_violation, s.objective)
            assert (t.attempts_time_s[i], t.attempts_iterations[i]) == (0.0, 0)
            eq(t.palm_position[i], s.position)
            eq(t.palm_quaternion_xyzw[i], s.quaternion)
            eq(t.joint_positions[i], g.joint_positions)
            assert t.verified[i] == g.verified
            assert t.failed_checks[i] == ",".join(g.verdict.failed)
            assert t.epsilon[i] == g.verdict.epsilon or np.isnan(g.verdict.epsilon)
            v = Verdict.from_dict(lib.verdict(i))
            assert isinstance(v, Verdict) and same_json(v.to_dict(), g.verdict.to_dict())
            assert lib.trial(i)["key"] == key(g)
            assert t.grasp[i] == (row if g.verified else -1)
            row += g.verified
        for j, g in enumerate(verified):
            assert G.trial[j] == grasps.index(g) and G.cluster[j] == -1
            eq(G.palm_position[j], g.solution.position)
            eq(G.palm_quaternion_xyzw[j], g.solution.quaternion)
            eq(G.joint_positions[j], g.joint_positions)
            eq(G.contact_points[j], g.contact_points)
            eq(G.contact_normals[j], g.contact_normals)
            eq(G.contact_forces[j], g.solution.forces)
            eq(G.joint_torques[j], g.joint_torques)
            assert (G.torque_objective[j], G.normalised_objective[j], G.epsilon[j]) == (
                g.torque_objective, g.solution.objective, g.verdict.epsilon)
            assert (G.mu[j], G.weight[j]) == (g.trial.mu, g.trial.weight)
            assert same_json(lib.grasp(j), g.to_dict())  # the very document the CLI prints
        assert G.joint_names == hand.joint_names
        assert G.finger_names == tuple(c.finger for c in hand.contacts)
        assert lib.completed_keys() == {key(g) for g in grasps}
        assert lib.spec() == SPEC and lib.input_hashes() == HASHES
        a = lib.attrs()
        assert (a["schema"], a["software_version"], a["frame"]) == (
            "graspdb.library/1", graspdb.__version__, "object")
        assert (a["hand"], a["object"], a["state"]) == ("barrett", "cylinder", "building")
        assert datetime.fromisoformat(a["created_utc"]).utcoffset().total_seconds() == 0
        summary = lib.summary()
        assert summary["n_trials"] == 6 and summary["n_grasps"] == len(verified)
        assert summary["failed_checks"] == dict(Counter(c for g in grasps for c in g.verdict.failed))
        assert summary["cells"] == cells(grasps)
        with pytest.raises(LibraryError, match=r"grasp row 3; valid: 0\.\.2"):
            lib.grasp(len(verified))
    with h5py.File(library) as f:
        assert f["object"].attrs["mass_kg"] == 0.3
        for table, columns in (("trials", TRIAL_COLUMNS), ("grasps", GRASP_COLUMNS)):
            for c in columns:
                ds = f[table][c.name]
                assert ds.maxshape[0] is None and ds.attrs["units"] == c.units
                assert ds.attrs.get("frame", "") == c.frame


def test_table_classes_follow_the_column_definitions():
    assert [f.name for f in dataclasses.fields(TrialTable)] == [c.name for c in TRIAL_COLUMNS]
    assert [f.name for f in dataclasses.fields(GraspTable)] == \
        ["joint_names", "finger_names"] + [c.name for c in GRASP_COLUMNS]


@pytest.mark.parametrize("name", ["barrett", "icub"])
def test_rebuilt_hand_has_identical_kinematics(tmp_path, name):
    hand = load_hand(name)
    path = tmp_path / f"{name}.h5"
    GraspLibrary.create(path, hand, load_object("sphere"), {}, {}).close()
    with GraspLibrary.open(path) as lib:
        rebuilt = lib.hand_model()
    assert rebuilt is not hand and rebuilt.to_dict() == hand.to_dict()
    assert rebuilt.description == hand.description
    np.testing.assert_array_equal(rebuilt.coupling[0], hand.coupling[0])
    np.testing.assert_array_equal(rebuilt.tau_max, hand.tau_max)
    lo, hi = hand.q_bounds
    rng = np.random.default_rng(1)
    for q in rng.uniform(lo, hi, size=(4, len(lo))):
        a, b = hand_points(hand, hand.theta(q)), hand_points(rebuilt, rebuilt.theta(q))
        for fa, fb in ((a.contact_points, b.contact_points), (a.pad_normals, b.pad_normals),
                       (a.contact_jacobians, b.contact_jacobians),
                       (a.sphere_centers, b.sphere_centers)):
            np.testing.assert_array_equal(np.array(fa), np.array(fb))


def test_rebuilt_superquadric_gives_identical_g(library):
    with GraspLibrary.open(library) as lib:
        s = lib.surface()
    truth = load_object("cylinder")
    assert isinstance(s, Superquadric) and s == truth
    p = np.random.default_rng(2).uniform(-0.1, 0.1, (200, 3))
    np.testing.assert_array_equal(s.g(p), truth.g(p))
    with h5py.File(library) as f:
        sq = f["object/superquadric"].attrs
        assert [sq[k] for k in ("a", "b", "c", "eps1", "eps2")] == [0.03, 0.03, 0.06, 0.2, 1.0]


GP_SNIPPET = '''\
import h5py
import numpy as np

with h5py.File(path, "r") as f:
    gp = f["object/gp"]
    X, alpha = gp["points"][:], gp["alpha"][:]  # (m, 3) m, (m,)
    lam, sigma, c, a = (gp.attrs[k] for k in ("lambda", "sigma", "centre", "axes"))

def g(p):  # p (N, 3) m, object frame: < 0 inside, 0 on the surface, > 0 outside
    k = lam ** 2 * np.exp(-((p[:, None, :] - X[None]) ** 2).sum(-1) / sigma ** 2)
    return np.sqrt((((p - c) / a) ** 2).sum(1) + 1e-12) - 1 + k @ alpha
'''


def readme_block(marker: str) -> str:
    text = (REPO / "databases" / "README.md").read_text()
    m = re.search(rf"<!-- {marker}:[^\n]*-->\n```python\n(.*?)```", text, re.S)
    assert m, f"no {marker} block in databases/README.md"
    return m.group(1)


def test_rebuilt_gp_gives_identical_g_and_h5py_alone_evaluates_it(tmp_path):
    gp = fit_gp_surface(fibonacci_sphere(600) * 0.04,
                        GPFitOptions(max_surface_points=40, lbfgs_iterations=10))
    path = tmp_path / "gp.h5"
    GraspLibrary.create(path, load_hand("barrett"), gp, {}, {}).close()
    with GraspLibrary.open(path) as lib:
        s = lib.surface()
        assert lib.summary()["object_kind"] == "gp"
    assert isinstance(s, GPSurface) and s.to_dict() == gp.to_dict()
    p = np.random.default_rng(3).uniform(-0.08, 0.08, (300, 3))
    np.testing.assert_array_equal(s.g(p), gp.g(p))
    assert readme_block("gp-snippet") == GP_SNIPPET
    ns = {"path": path}
    exec(GP_SNIPPET, ns)
    np.testing.assert_allclose(ns["g"](p), gp.g(p), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(ns["X"], gp.points)


H5PY_SNIPPET = '''\
import h5py

with h5py.File(path, "r") as f:  # path: a library file
    assert f.attrs["schema"] == "graspdb.library/1"
    joints = f["hand/joint_names"].asstr()[:]  # (J,) names of θ
    g = f["grasps"]  # one row per verified grasp, object frame
    position = g["palm_position"][:]  # (N, 3) m
    quaternion = g["palm_quaternion_xyzw"][:]  # (N, 4) x y z w
    theta = g["joint_positions"][:]  # (N, J) rad
    forces = g["contact_forces"][:]  # (N, F, 3) N, on the object
    best = g["epsilon"][:].argmax()  # the most robust grasp (Ferrari-Canny ε)
    print(position[best], quaternion[best], dict(zip(joints, theta[best])))
'''


def test_readme_h5py_snippet_reads_the_grasps(library, barrett_trials, capsys):
    assert readme_block("h5py-snippet") == H5PY_SNIPPET
    ns = {"path": str(library)}
    exec(H5PY_SNIPPET, ns)
    verified = [g for g in barrett_trials[2] if g.verified]
    best = max(verified, key=lambda g: g.verdict.epsilon)
    np.testing.assert_array_equal(ns["position"][ns["best"]], best.solution.position)
    np.testing.assert_array_equal(ns["forces"], [g.solution.forces for g in verified])
    assert list(ns["joints"]) == list(load_hand("barrett").joint_names)
    assert "bh_j11_joint" in capsys.readouterr().out


def test_reopened_library_resumes_and_refuses_duplicate_keys(library, barrett_trials):
    hand, obj, grasps = barrett_trials
    with GraspLibrary.open(library, "a") as lib:
        assert lib.completed_keys() == {key(g) for g in grasps}
        with pytest.raises(LibraryError, match=r"already in .* \(row 2\)"):
            lib.append_trial(grasps[2].to_record(), key(grasps[2]))
        with pytest.raises(LibraryError, match="open for writing by another process"):
            GraspLibrary.open(library, "a")
        reader = GraspLibrary.open(library)  # readers are welcome meanwhile
        assert lib.append_trial(grasps[3].to_record(), "again") == 6
        assert len(reader) == 6 and len(reader.trials()) == 6  # its snapshot
        assert len(lib.trials()) == 7  # reading through the writer checkpoints first
        assert len(reader.trials()) == 6
        reader.close()
        with pytest.raises(LibraryError, match="the library is closed"):
            reader.trials()
        with pytest.raises(LibraryError, match="grasp of hand 'icub'"):
            lib.append_trial(dataclasses.replace(grasps[0], hand="icub").to_record(), "other-hand")
        with pytest.raises(LibraryError, match="valid: a non-empty str"):
            lib.append_trial(grasps[0].to_record(), "")
    with GraspLibrary.open(library) as lib:
        t, G = lib.trials(), lib.grasps()
        assert len(t) == 7 and t.key[6] == "again" and len(set(t.key)) == 7
        assert t.grasp[6] == len(G) - 1 and G.trial[-1] == 6  # grasps[3] verified
        with pytest.raises(LibraryError, match="open read-only; open it with mode='a'"):
            lib.append_trial(grasps[0].to_record(), "x")
    assert not Path(f"{library}.journal").exists()


CHILD = '''\
import os, pickle, sys
from graspdb.databases import GraspLibrary
from graspdb.databases.journal import Journal

path, grasps_file, n, rows, stop = sys.argv[1:6]
grasps = pickle.loads(open(grasps_file, "rb").read())
if stop == "before-rename":  # die inside a checkpoint, its copy written, not renamed
    import graspdb.databases.library
    graspdb.databases.library.os.replace = lambda *a: os._exit(3)
if stop == "after-rename":  # die after the rename, before the journal is emptied
    Journal.reset = lambda self: os._exit(3)
lib = GraspLibrary.open(path, "a", checkpoint_rows=int(rows))
done = lib.completed_keys()
for i in range(int(n)):
    if f"trial-{i}" not in done:
        lib.append_trial(grasps[i % len(grasps)].to_record(), f"trial-{i}")
        print(f"trial-{i}", flush=True)
if stop == "exit":
    os._exit(0)  # no close: the rows since the last checkpoint are only in the journal
lib.finalise()
print("finalised", flush=True)
'''


def child(tmp_path, path, n, rows, stop):
    grasps_file = tmp_path / "grasps.pkl"
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    return subprocess.Popen([sys.executable, str(script), str(path), str(grasps_file), str(n),
                             str(rows), stop], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env)


def check_after_crash(path, returned: set[str], n_grasps_of) -> set[str]:
    """Every returned append is there, at most the one after it too, nothing twice."""
    with GraspLibrary.open(path) as before:  # the file itself is whole, before any recovery
        keys = list(before.trials().key)
    assert keys == [f"trial-{i}" for i in range(len(keys))]
    with GraspLibrary.open(path, "a") as lib:
        t, G = lib.trials(), lib.grasps()
        done = lib.completed_keys()
    assert len(t) == len(done) == len(set(t.key))
    assert returned <= done and len(done - returned) <= 1
    assert list(t.key) == [f"trial-{i}" for i in range(len(t))]  # in order, no gaps
    assert list(t.verified) == [n_grasps_of(i) for i in range(len(t))]
    assert np.array_equal(t.grasp[t.verified], np.arange(len(G)))
    assert np.array_equal(G.trial, np.flatnonzero(t.verified))
    assert not list(path.parent.glob(f"{path.name}.tmp-*"))
    return done


def test_killed_builder_loses_no_returned_trial(tmp_path, barrett_trials):
    """kill -9 at random moments (some inside checkpoints), and at two fixed points of a
    checkpoint; each time the reopened library has every trial whose append returned."""
    hand, obj, grasps = barrett_trials
    (tmp_path / "grasps.pkl").write_bytes(pickle.dumps(grasps))
    path = tmp_path / "lib.h5"
    GraspLibrary.create(path, hand, obj, SPEC, HASHES).close()
    n = 120

    def verified(i):
        return grasps[i % len(grasps)].verified

    rng = np.random.default_rng(4)
    done = set()  # what the library holds: appends that returned (printed), maybe one more
    for wait in rng.integers(2, 16, size=4):
        proc = child(tmp_path, path, n, 3, "finalise")
        printed = []
        while len(printed) < wait:
            line = proc.stdout.readline()
            assert line, proc.stderr.read()
            printed.append(line.strip())
        os.kill(proc.pid, signal.SIGKILL)
        printed += proc.stdout.read().split()  # lines it wrote before it died
        assert proc.wait() == -signal.SIGKILL and "finalised" not in printed
        done = check_after_crash(path, done | set(printed), verified)
    for stop in ("before-rename", "after-rename"):
        proc = child(tmp_path, path, n, 4, stop)
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 3, err
        if stop == "before-rename":
            assert list(tmp_path.glob("lib.h5.tmp-*"))  # the abandoned copy
        done = check_after_crash(path, done | set(out.split()), verified)
    with GraspLibrary.open(path) as lib:
        checkpointed = len(lib)
    proc = child(tmp_path, path, 100, 10 ** 6, "exit")  # dies with rows only in the journal
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0 and len(out.split()) == 100 - checkpointed, err
    with GraspLibrary.open(path) as lib:
        assert len(lib) == checkpointed  # the file alone lacks the journal's rows ...
    with open(f"{path}.journal", "ab") as j:
        j.write(b'{"row": 999, "trial": {"key": "torn')  # ... and a write cut short
    done = check_after_crash(path, done | set(out.split()), verified)  # ... replayed / dropped
    assert len(done) == 100
    proc = child(tmp_path, path, n, 4, "finalise")
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0 and out.split()[-1] == "finalised", err
    with GraspLibrary.open(path) as lib:
        t = lib.trials()
        assert list(t.key) == [f"trial-{i}" for i in range(n)]
        assert list(t.start_index) == [grasps[i % len(grasps)].start.index for i in range(n)]
        assert lib.attrs()["state"] == "final" and lib.n_grasps == int(t.verified.sum())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["child.py", "grasps.pkl", "lib.h5"]


def test_clusters_are_written_validated_and_replaced(library):
    with GraspLibrary.open(library) as lib:
        with pytest.raises(LibraryError, match="write_clusters has not been called"):
            lib.clusters()
    table = {"size": np.array([2, 1]), "mean_torque_objective": np.array([0.5, 0.25]),
             "normalised_quality": np.array([1.0, 0.5])}
    with GraspLibrary.open(library, "a") as lib:
        lib.write_clusters([0, 1, 0], [2, 1], table, {"method": "kmeans", "k": 2},
                           {"mean_torque_objective": "N·m"})
        bad = [(([0, 1], [0, 1], table), r"labels: shape \(2,\)"),
               (([0, 1, 0], [1, 1], table), "representative of cluster 0 .* is labelled 1"),
               (([0, 1, 5], [0, 1], table), r"range 0\.\.5; valid: -1\.\.1"),
               (([0, 1, 0], [0, 1], {"size": [3]}), r"column 'size': shape \(1,\)")]
        for args, message in bad:
            with pytest.raises(LibraryError, match=message):
                lib.write_clusters(*args)
        c = lib.clusters()  # untouched by the refused calls
        assert list(c.labels) == [0, 1, 0] and list(c.representative) == [2, 1]
        assert c.method == {"method": "kmeans", "k": 2} and c.n_grasps == 3 and len(c) == 2
        assert sorted(c.columns) == sorted(table)
        for name, col in table.items():
            np.testing.assert_array_equal(c.columns[name], col)
        assert list(lib.grasps().cluster) == [0, 1, 0]
        lib.write_clusters([0, 0, -1], [0], {"size": [2]})
    with GraspLibrary.open(library) as lib:
        c = lib.clusters()
        assert list(c.labels) == [0, 0, -1] and list(c.columns) == ["size"]
        assert lib.summary()["n_clusters"] == 1
        with pytest.raises(LibraryError, match="read-only"):
            lib.write_clusters([0, 0, 0], [0], {})
    with h5py.File(library) as f:
        assert f["clusters"].attrs["n_clusters"] == 1 and "representative" in f["clusters"]


def test_density_slot_stores_any_model_arrays(library):
    arrays = {"means": np.arange(12.0).reshape(4, 3), "weights": np.full(4, 0.25),
              "names": np.array(["a", "b", "c", "d"])}
    attrs = {"kernel": "gaussian", "bandwidth": 0.01, "scales": [1.0, 2.0], "fitted": True}
    with GraspLibrary.open(library, "a") as lib:
        lib.write_group("density", arrays, attrs)
        with pytest.raises(LibraryError, match="group name 'trials'"):
            lib.write_group("trials", {}, {})
        with pytest.raises(LibraryError, match="attribute 'bad'"):
            lib.write_group("density", {}, {"bad": {"a": 1}})
    with GraspLibrary.open(library) as lib:
        got, got_attrs = lib.read_group("density")
        assert lib.summary()["groups"] == ["density"]
        with pytest.raises(LibraryError, match="no group /kde; written groups: /density"):
            lib.read_group("kde")
    assert sorted(got) == sorted(arrays)
    for k, v in arrays.items():
        np.testing.assert_array_equal(got[k], v)
    assert got_attrs["kernel"] == "gaussian" and got_attrs["bandwidth"] == 0.01
    assert list(got_attrs["scales"]) == [1.0, 2.0] and got_attrs["fitted"]


def test_bad_files_and_paths_are_refused_with_the_reason(tmp_path, library, barrett_trials):
    hand, obj, _ = barrett_trials
    with pytest.raises(LibraryError, match="no such grasp library file"):
        GraspLibrary.open(tmp_path / "missing.h5")
    text = tmp_path / "notes.h5"
    text.write_text("not hdf5\n")
    with pytest.raises(LibraryError, match="not an HDF5 file; valid: .*'graspdb.library/1'"):
        GraspLibrary.open(text, "a")
    assert not Path(f"{text}.journal").exists()  # nothing was made beside it
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f.attrs["schema"] = "graspdb.library/0"
    with pytest.raises(LibraryError, match=r"schema 'graspdb.library/0'; valid: 'graspdb.library/1'"):
        GraspLibrary.open(other)
    with h5py.File(other, "w") as f:
        f.create_dataset("x", data=[1])
    with pytest.raises(LibraryError, match="schema None; valid"):
        GraspLibrary.open(other)
    cut = tmp_path / "cut.h5"
    shutil.copyfile(library, cut)
    with h5py.File(cut, "a") as f:
        del f["grasps"]
    with pytest.raises(LibraryError, match="missing group /grasps; a graspdb.library/1 file has"):
        GraspLibrary.open(cut)
    shutil.copyfile(library, cut)
    with h5py.File(cut, "a") as f:
        f["trials/mu"].resize(2, axis=0)
    with pytest.raises(LibraryError, match=r"/trials/mu has 2 rows but the file records n_trials = 6"):
        GraspLibrary.open(cut)
    with pytest.raises(LibraryError, match="mode 'w'; valid: 'r' .* or 'a'"):
        GraspLibrary.open(library, "w")
    before = library.read_bytes()
    with pytest.raises(LibraryError, match="exists; refusing to overwrite it"):
        GraspLibrary.create(library, hand, obj, {}, {})
    assert library.read_bytes() == before  # never lose data
    with pytest.raises(LibraryError, match="JSON-able"):
        GraspLibrary.create(tmp_path / "spec.h5", hand, obj, {"bad": object()}, {})
    assert not (tmp_path / "spec.h5").exists()
    with GraspLibrary.create(library, hand, obj, {"new": 1}, {}, overwrite=True) as lib:
        assert len(lib) == 0 and lib.spec() == {"new": 1}
    Path(f"{cut}.journal").write_text('{"journal": "graspdb.library-journal/1", "library_id": "x"}\n')
    shutil.copyfile(library, cut)
    with pytest.raises(LibraryError, match="journal of another library"):
        GraspLibrary.open(cut, "a")
    assert Path(f"{cut}.journal").exists()  # kept: it may hold someone's rows


def test_journal_drops_a_torn_line_and_appends_after_the_last_whole_one(tmp_path):
    from graspdb.databases.journal import Journal

    path = tmp_path / "lib.h5.journal"
    j = Journal(path)
    j.start("id-1")
    j.append({"row": 0, "trial": {"key": "a"}})
    with open(path, "ab") as f:
        f.write(b'{"row": 1, "tri')  # the writer died inside this write
    j.close()
    assert path.exists()  # it holds a row: kept
    j = Journal(path)
    assert j.load("id-1") == [{"row": 0, "trial": {"key": "a"}}]
    j.append({"row": 1, "trial": {"key": "b"}})
    j.close()
    j = Journal(path)
    assert [r["trial"]["key"] for r in j.load("id-1")] == ["a", "b"]
    j.reset()  # the rows went into the library file
    j.close()
    assert not path.exists()  # nothing left to keep


def test_a_large_gp_model_fits_in_the_file(tmp_path):
    rng = np.random.default_rng(5)
    m = 1000  # model_json of ~90 kB: more than an HDF5 object header's compact 64 kB
    points = np.vstack([fibonacci_sphere(m - 1) * 0.05, np.zeros((1, 3))])
    gp = GPSurface(points, rng.normal(size=m), 0.3, 0.02, np.zeros(3), np.full(3, 0.05),
                   np.r_[np.zeros(m - 1), -1.0], np.full(m, 0.01), name="big")
    path = tmp_path / "big.h5"
    GraspLibrary.create(path, load_hand("icub"), gp, {"starts": list(range(5000))}, {}).close()
    with GraspLibrary.open(path) as lib:
        assert len(lib.attrs()["spec_json"]) > 20000 and lib.spec()["starts"][-1] == 4999
        p = rng.uniform(-0.1, 0.1, (50, 3))
        np.testing.assert_array_equal(lib.surface().g(p), gp.g(p))
    with h5py.File(path) as f:
        assert f["object/gp/points"].shape == (m, 3) and len(f["object"].attrs["model_json"]) > 64e3


def test_the_centre_of_mass_is_stored_read_back_and_checked(tmp_path, library):
    """/object centre_of_mass_m round trips exactly with its source; a library written
    before it was recorded reads the origin (where its grasps were planned); a NaN or a
    point metres away is refused, on writing and on reading, saying what is valid."""
    hand, obj = load_hand("barrett"), load_object("cylinder")
    c = (0.0012, -0.0085, 0.0031)
    path = tmp_path / "com.h5"
    with GraspLibrary.create(path, hand, obj, SPEC, HASHES, centre_of_mass=c,
                             centre_of_mass_source="the mesh's volume") as lib:
        pass
    with GraspLibrary.open(path) as lib:
        assert lib.centre_of_mass().tolist() == list(c)
    with h5py.File(path) as f:
        assert f["object"].attrs["centre_of_mass_source"] == "the mesh's volume"
    with GraspLibrary.open(library) as lib:  # made without one
        assert lib.centre_of_mass().tolist() == [0.0, 0.0, 0.0]
    with pytest.raises(LibraryError, match="valid: a finite 3-vector"):
        GraspLibrary.create(tmp_path / "nan.h5", hand, obj, SPEC, HASHES,
                            centre_of_mass=(np.nan, 0.0, 0.0))
    for bad in ([0.0, 3.0, 0.0], [0.0, 0.0]):
        with h5py.File(path, "a") as f:
            f["object"].attrs["centre_of_mass_m"] = bad
        with GraspLibrary.open(path) as lib, pytest.raises(
                LibraryError, match=r"centre_of_mass_m.*valid: a finite 3-vector"):
            lib.centre_of_mass()


def test_the_truth_mesh_is_stored_read_back_replaced_and_checked(tmp_path, library):
    """/object/truth_mesh round trips exactly (vertices m, faces, its source), can be added
    to a library made without one (its trials kept), and a mesh whose indices, values or
    shapes are wrong is refused on writing and on reading, saying what is valid."""
    import trimesh

    hand, obj = load_hand("barrett"), load_object("cylinder")
    m = trimesh.creation.cylinder(radius=0.03, height=0.12, sections=32)
    path = tmp_path / "truth.h5"
    with GraspLibrary.create(path, hand, obj, SPEC, HASHES,
                             truth_mesh=(m.vertices, m.faces), truth_mesh_source="can.ply"):
        pass
    with GraspLibrary.open(path) as lib:
        V, F = lib.truth_mesh()
        assert lib.has_truth_mesh()
    np.testing.assert_array_equal(V, m.vertices)
    np.testing.assert_array_equal(F, m.faces)
    with h5py.File(path) as f:
        assert f["object/truth_mesh"].attrs["source"] == "can.ply"
        assert f["object/truth_mesh"].attrs["frame"] == "object"
    with GraspLibrary.open(library) as lib:  # made without one
        assert lib.truth_mesh() is None and not lib.has_truth_mesh()
        n = len(lib)
    box = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    with GraspLibrary.open(library, "a") as lib:
        lib.write_truth_mesh(box.vertices, box.faces, "box")
        lib.write_truth_mesh(m.vertices, m.faces, "cylinder")  # replaces the box
        with pytest.raises(LibraryError, match=r"vertex indices in \[0, "):
            lib.write_truth_mesh(m.vertices, m.faces + len(m.vertices))
    with GraspLibrary.open(library) as lib:
        assert len(lib) == n and lib.truth_mesh()[1].shape == m.faces.shape
    with pytest.raises(LibraryError, match="finite coordinates"):
        GraspLibrary.create(tmp_path / "nan.h5", hand, obj, SPEC, HASHES,
                            truth_mesh=(np.full((3, 3), np.nan), [[0, 1, 2]]))
    for name, bad, match in (("faces", np.array([[0, 1, 99]]), r"vertex indices in \[0, "),
                             ("vertices", np.zeros((5, 2)), r"\(V, 3\)")):
        with h5py.File(path, "a") as f:
            del f[f"object/truth_mesh/{name}"]
            f[f"object/truth_mesh/{name}"] = bad
        with GraspLibrary.open(path) as lib, pytest.raises(
                LibraryError, match=rf"truth_mesh.*{match}"):
            lib.truth_mesh()
