"""``graspdb build`` end to end, with real solves (Barrett on the paper's cylinder, compiled
program from the cache): round trip, determinism, Dask = local pool, incremental skip and
rebuild, a failing library, kill -9 and resume, the density slot."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml
from threadpoolctl import threadpool_limits

from graspdb.builder.build import build
from graspdb.builder.copies import distinct_count
from graspdb.builder.density_store import fit_and_store, grasp_features
from graspdb.builder.executor import Executor, solve_unit
from graspdb.builder.program import ProgramOptions, TrialParams
from graspdb.builder.spec import load_spec
from graspdb.builder.starts import paper_starts
from graspdb.builder.synth import run_trial, sweep_cells
from graspdb.databases import GraspLibrary, LibraryError
from graspdb.cli import main
from graspdb.hands import load_hand
from graspdb.hands.real_geometry import hand_geometry
from graspdb.objects.registry import load_object
from graspdb.runtime.density import read_density

TINY = {"name": "tiny", "hands": ["barrett"], "objects": ["cylinder"], "mu": [0.5, 0.9],
        "weight_ratios": [0.22], "starts": {"count": 5}, "output": "libs"}


def write_spec(folder: Path, **changes) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "spec.yaml"
    path.write_text(yaml.safe_dump({**TINY, **changes}))
    return path


def trials_by_key(path: Path) -> dict:
    with GraspLibrary.open(path) as lib:
        t = lib.trials()
        assert lib.attrs()["state"] == "final"
    assert len(set(t.key)) == len(t.key)
    return {k: (bool(v), p, q, j) for k, v, p, q, j in
            zip(t.key, t.verified, t.palm_position, t.palm_quaternion_xyzw, t.joint_positions)}


@pytest.fixture(scope="module")
def pool_build(tmp_path_factory):
    spec = load_spec(write_spec(tmp_path_factory.mktemp("pool")))
    report = build(spec, workers=2, quiet=True)
    return spec, report, spec.output / "barrett_cylinder.h5"


def test_library_round_trip_equals_run_trial(pool_build):
    spec, report, path = pool_build
    assert report.ok and [o.status for o in report.libraries] == ["built"]
    hand, cyl = load_hand("barrett"), load_object("cylinder")
    w = hand.weight_for_ratio(0.22)
    trials = [TrialParams(mu=0.5, weight=w), TrialParams(mu=0.9, weight=w)]
    starts = paper_starts(cyl.bounding_radius, palm_normal=hand.palm_normal, n=5)
    got = trials_by_key(path)
    assert sorted(got) == sorted(f"mu={t.mu!r}|w={w!r}|start={s.index}"
                                 for t in trials for s in starts)
    opts = ProgramOptions(max_iter=600, compile=True)
    # the workers solve on one BLAS/OpenMP thread; so must the reference, for equal bits
    geometry = hand_geometry(hand)  # the build verifies against the URDF's meshes too
    with threadpool_limits(limits=1):
        ref = {s.index: (sweep_cells(hand, cyl, trials, s, True, True, opts,
                                     geometry=geometry),
                         run_trial(hand, cyl, trials[1], s, opts, geometry=geometry))
               for s in starts}
    for s in starts:
        sweep, first = ref[s.index]
        for t, g in zip(trials, sweep):
            v, p, q, j = got[f"mu={t.mu!r}|w={w!r}|start={s.index}"]
            assert v == g.verified
            np.testing.assert_array_equal(p, g.solution.position)
            np.testing.assert_array_equal(q, g.solution.quaternion)
            np.testing.assert_array_equal(j, g.joint_positions)
        # μ 0.9: the sweep's first cell, solved from the start pose like a lone trial
        np.testing.assert_array_equal(got[f"mu=0.9|w={w!r}|start={s.index}"][1],
                                      first.solution.position)
    with GraspLibrary.open(path) as lib:
        g, c = lib.grasps(), lib.clusters()
        assert len(g) == sum(v[0] for v in got.values()) == report.libraries[0].verified
        # these cells verify 125 of 126 starts (README), so 0 of 10 is a regression
        assert len(g) > 0, "no verified grasp in 10 easy Barrett cylinder trials"
        # the report's distinct grasps: the verified rows less those that repeat another
        # (the same start verified in both cells, continued to the same point)
        repeats = sum(any(np.array_equal(g.palm_position[i], g.palm_position[k])
                          and np.array_equal(g.joint_positions[i], g.joint_positions[k])
                          for k in range(i)) for i in range(len(g)))
        assert report.libraries[0].distinct == len(g) - repeats
        assert "distinct" in report.table()
        assert len(c) >= 1 and c.columns["size"].sum() == len(g) and (g.cluster >= 0).all()
        assert c.columns["distinct"].sum() == report.libraries[0].distinct
        assert set(c.columns) >= {"size", "mean_torque_objective", "min_torque_objective",
                                  "mean_epsilon", "normalised_quality"}
        assert lib.spec()["mu"] == [0.5, 0.9] and set(lib.input_hashes()) >= {"spec",
                                                                              "hand_model"}
    summary = json.loads((spec.output / "build-summary.json").read_text())
    assert summary["ok"] and summary["libraries"][0]["trials"] == 10


def test_dask_local_cluster_gives_the_same_grasps(pool_build, tmp_path):
    spec, _, path = pool_build
    report = build(spec, output=tmp_path, workers=2, scheduler="local-dask", quiet=True)
    assert report.ok and "LocalCluster" in report.backend
    a, b = trials_by_key(path), trials_by_key(tmp_path / "barrett_cylinder.h5")
    assert sorted(a) == sorted(b)
    assert {k for k in a if a[k][0]} == {k for k in b if b[k][0]}
    for k in a:
        for x, y in zip(a[k][1:], b[k][1:]):
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-9)


def test_incremental_skip_and_rebuild(tmp_path, capsys):
    spec_path = write_spec(tmp_path, mu=[0.9], starts={"count": 3})
    lib = tmp_path / "libs" / "barrett_cylinder.h5"
    assert main(["build", str(spec_path), "--workers", "1", "--quiet"]) == 0
    stamp = lib.stat().st_mtime_ns
    capsys.readouterr()
    assert main(["build", str(spec_path), "--workers", "1", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "up-to-date" in out and "nothing to run" in out
    assert "graspdb report " in out and "barrett_cylinder.h5 --out " in out
    assert lib.stat().st_mtime_ns == stamp
    spec_path = write_spec(tmp_path, mu=[0.7], starts={"count": 3})  # a changed spec
    report = build(load_spec(spec_path), workers=1, quiet=True)
    assert [o.status for o in report.libraries] == ["built"]
    assert all(k.startswith("mu=0.7|") for k in trials_by_key(lib))
    assert sorted(p.name for p in lib.parent.iterdir()) == ["barrett_cylinder.h5",
                                                             "build-summary.json"]
    report = build(load_spec(spec_path), workers=1, quiet=True, force=True)
    assert [o.status for o in report.libraries] == ["built"] and len(trials_by_key(lib)) == 3


def test_a_failing_library_fails_the_build_not_the_others(tmp_path, capsys):
    (tmp_path / "broken.ply").write_text("ply\nformat ascii 1.0\nelement vertex 3\n"
                                         "end_header\n1 2\n")
    spec_path = write_spec(tmp_path, mu=[0.9], starts={"count": 2},
                           objects=["cylinder", {"file": "broken.ply"}])
    assert main(["build", str(spec_path), "--workers", "1", "--quiet"]) == 1
    captured = capsys.readouterr()
    assert "barrett_broken" in captured.err and "FAILED" in captured.err
    summary = json.loads((tmp_path / "libs" / "build-summary.json").read_text())
    status = {o["name"]: o["status"] for o in summary["libraries"]}
    assert status == {"barrett_cylinder": "built", "barrett_broken": "failed"}
    assert len(trials_by_key(tmp_path / "libs" / "barrett_cylinder.h5")) == 2


class _FailingFor(Executor):
    """In-process executor whose units of one library raise, as a worker's would."""

    def __init__(self, library: str):
        super().__init__()
        self.library, self.description = library, "threads (test)"
        self._pool = ThreadPoolExecutor(1)

    def _submit(self, unit):
        if unit.task.library == self.library:
            return self._pool.submit(lambda: 1 / 0)
        return self._pool.submit(solve_unit, unit)

    def close(self):
        self._pool.shutdown()


def test_a_unit_that_raises_fails_only_its_library(tmp_path):
    spec = load_spec(write_spec(tmp_path, mu=[0.9], starts={"count": 2},
                                objects=["cylinder", "sphere"]))
    report = build(spec, quiet=True, executor_factory=lambda: _FailingFor("barrett_sphere"))
    status = {o.name: (o.status, o.error) for o in report.libraries}
    assert status["barrett_cylinder"] == ("built", None) and not report.ok
    assert status["barrett_sphere"][0] == "failed"
    assert "ZeroDivisionError" in status["barrett_sphere"][1]
    with GraspLibrary.open(spec.output / "barrett_sphere.h5") as lib:
        assert lib.attrs()["state"] == "building"  # the next run resumes it
    report = build(spec, workers=1, quiet=True)
    assert [o.status for o in report.libraries] == ["up-to-date", "resumed"]


def test_kill_9_and_resume_loses_and_duplicates_nothing(tmp_path):
    # 126 trials (40–80 s of one worker's solving and checking, 2026-12-25): the kill after
    # the 6th journaled trial must land long before the library is finished and its journal
    # removed, even when this test process is starved on a loaded machine (60 trials, then
    # ~1.5 s, once finished before the kill); the resume solves the other ~120 on two
    spec_path = write_spec(tmp_path, mu=[0.9], starts={"count": 126})
    lib = tmp_path / "libs" / "barrett_cylinder.h5"
    journal = Path(f"{lib}.journal")
    cmd = [sys.executable, "-m", "graspdb.cli", "build", str(spec_path), "--workers", "1",
           "--quiet"]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 240
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if journal.exists() and journal.read_bytes().count(b"\n") >= 7:  # header + 6
                break
            time.sleep(0.01)
        assert proc.poll() is None, "the build ended before it could be killed"
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    lines = journal.read_bytes().split(b"\n")  # the last: empty, or a torn line
    before = {r["trial"]["key"]: r["trial"] for r in map(json.loads, filter(None, lines[1:-1]))}
    with GraspLibrary.open(lib) as killed:  # readable while half built
        assert killed.attrs()["state"] == "building"
        checkpointed = set(killed.trials().key)  # rows already moved into the file, if any
    assert len(set(before) | checkpointed) >= 6
    with h5py.File(lib) as f:
        assert f.attrs["schema"] == "graspdb.library/1"
    report = build(load_spec(spec_path), workers=2, quiet=True)
    assert [o.status for o in report.libraries] == ["resumed"]
    after = trials_by_key(lib)
    assert len(after) == 126 and set(before) | checkpointed <= set(after)
    for k, t in before.items():
        np.testing.assert_array_equal(after[k][1], t["palm_position"])
    assert not journal.exists()


def _children(pid: int) -> list[int]:
    """Processes whose parent is ``pid`` (from /proc)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")  # a zombie has ended; only its exit status is left


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")
def test_workers_end_with_a_killed_build(tmp_path):
    """kill -9 of the build alone (not its process group): its pool workers and the
    multiprocessing resource tracker end within seconds instead of computing on."""
    spec_path = write_spec(tmp_path, starts={"count": 126}, weight_ratios=[0.22, 0.44])
    journal = tmp_path / "libs" / "barrett_cylinder.h5.journal"
    proc = subprocess.Popen([sys.executable, "-m", "graspdb.cli", "build", str(spec_path),
                             "--workers", "2", "--quiet"], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and proc.poll() is None:
            if journal.exists() and journal.read_bytes().count(b"\n") >= 3:
                break
            time.sleep(0.05)
        kids = _children(proc.pid)
        assert proc.poll() is None and len(kids) >= 2, (proc.poll(), kids)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and any(map(_alive, kids)):
            time.sleep(0.1)
        assert not [k for k in kids if _alive(k)]
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def test_density_store_round_trip(pool_build, tmp_path):
    _, _, path = pool_build
    with GraspLibrary.open(path) as lib:
        density = read_density(lib)
        arrays, attrs = lib.read_group("density")
        feats = grasp_features(lib.grasps())
        distinct = distinct_count(*(getattr(lib.grasps(), c) for c in (
            "palm_position", "palm_quaternion_xyzw", "joint_positions")))
    # fitted to each distinct grasp once (the copies a start leaves in several cells)
    assert attrs["schema"] == "graspdb.density/1" and attrs["n_rows"] == len(feats)
    assert attrs["n_grasps"] == distinct <= len(feats)
    assert attrs["criterion"] == "bic" and density.weights.sum() == pytest.approx(1)
    assert density.means.shape[1] == feats.shape[1]
    assert np.all(np.isfinite(density.score_samples(feats)))
    hand, cyl = load_hand("barrett"), load_object("cylinder")
    # one verified grasp: the first start that gives one on this CPU (μ 0.9 at 9.9 N
    # verifies nearly every start, so none of 8 is a regression)
    g = next((g for s in paper_starts(cyl.bounding_radius, palm_normal=hand.palm_normal, n=8)
              if (g := run_trial(hand, cyl, TrialParams(0.9, 9.9), s)).verified), None)
    assert g is not None, "none of 8 starts verified μ 0.9, 9.9 N on the cylinder"
    with GraspLibrary.create(tmp_path / "one.h5", hand, cyl, {}, {}) as lib:
        lib.append_trial(g.to_record(), "only")
        outcome = fit_and_store(lib, hand)
        assert not outcome.stored and "at least 2" in outcome.note
        lib.append_trial(g.to_record(), "its copy")  # two rows, one grasp: still none
        outcome = fit_and_store(lib, hand)
        assert not outcome.stored and "1 distinct verified grasp(s) (2 rows)" in outcome.note
        with pytest.raises(LibraryError, match="no group /density"):
            lib.read_group("density")


def test_a_worker_makes_the_program_once_per_process(tmp_path):
    from graspdb.builder import executor, synth
    from graspdb.builder.jobs import (expand, input_hashes, make_task, resolve_hand, resolve_object,
                              starts_for, work_units)

    job = expand(load_spec(write_spec(tmp_path, mu=[0.9], starts={"count": 3})))[0]
    hand, obj = resolve_hand(job.hand), resolve_object(job.obj)
    task = make_task(job, hand, obj, input_hashes(job, hand))
    units = work_units(task, starts_for(job, hand, obj.surface), set())
    before = synth.program_for.cache_info().misses
    results = [solve_unit(u) for u in units]
    assert [r.error for r in results] == [None] * 3 and len(results[0].grasps) == 1
    assert synth.program_for.cache_info().misses - before <= 1
    assert executor._context(task)[0] is executor._context(task)[0]  # cached hand object
    done = {results[0].grasps[0][0]}
    assert len(work_units(task, starts_for(job, hand, obj.surface), done)) == 2


def test_dask_scheduler_address_and_bad_options(tmp_path):
    from distributed import LocalCluster

    from graspdb.errors import InvalidValueError

    spec = load_spec(write_spec(tmp_path, mu=[0.9], starts={"count": 2}))
    with pytest.raises(InvalidValueError, match="tls://host:port"):
        build(spec, scheduler="somewhere:8786", quiet=True)
    with pytest.raises(InvalidValueError, match="--workers"):
        build(spec, workers=0, quiet=True)
    assert not spec.output.exists()
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        report = build(spec, scheduler=cluster.scheduler_address, quiet=True)
    assert report.ok and cluster.scheduler_address in report.backend
    assert len(trials_by_key(spec.output / "barrett_cylinder.h5")) == 2


def test_a_tls_scheduler_takes_the_build_with_its_certificates_only(tmp_path):
    """A scheduler that speaks TLS only (its own CA): the build reaches it with the CA, a
    client certificate and key (DaskTls, the CLI's --dask-*), and without them is refused
    with what to give; the LocalCluster of local-dask speaks TLS on loopback by itself."""
    from distributed import LocalCluster
    from distributed.security import Security

    from graspdb.builder.executor import DaskExecutor, DaskTls, ExecutorError

    sec = Security.temporary()
    files = {}
    for name, text in (("ca", sec.tls_ca_file), ("cert", sec.tls_client_cert),
                       ("key", sec.tls_client_key)):
        files[name] = tmp_path / f"{name}.pem"
        files[name].write_text(text)
    spec = load_spec(write_spec(tmp_path, mu=[0.9], starts={"count": 2}))
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None, security=sec) as cluster:
        assert cluster.scheduler_address.startswith("tls://")
        with pytest.raises(ExecutorError, match="--dask-ca"):
            DaskExecutor(cluster.scheduler_address, 1)
        report = build(spec, scheduler=cluster.scheduler_address, quiet=True,
                       dask_security=DaskTls(*(str(files[k]) for k in ("ca", "cert", "key"))))
    assert report.ok and len(trials_by_key(spec.output / "barrett_cylinder.h5")) == 2
    local = DaskExecutor("local-dask", 1)
    try:
        assert local._cluster.scheduler_address.startswith("tls://127.0.0.1:")
    finally:
        local.close()


def test_validate_in_the_spec_holds_every_grasp_in_physics(tmp_path, shared_data):
    """``validate: true``: each library's grasps go through the MuJoCo hold test as it is
    finished; the rates reach the report and the summary, /physics the library; a hand that
    cannot be simulated (the iCub built-in) is noted, its library still built."""
    from graspdb.builder.physics.validate import read_validation

    # with the real geometry, the least normal force and the link clearance a Barrett start
    # verifies in about 40 % of these cells (4–5 of 12 per cell, 2026-12-21; 3 starts at μ 0.9
    # once gave none): none of 24 trials (a chance near 1e-5) is a regression, not rounding
    spec = load_spec(write_spec(tmp_path, hands=["barrett", "icub"], mu=[0.5, 0.9],
                                starts={"count": 12}, validate=True))
    report = build(spec, workers=1, quiet=True)
    assert report.ok
    out = {o.name: o for o in report.libraries}
    b, i = out["barrett_cylinder"], out["icub_cylinder"]
    assert b.verified > 0, "no verified grasp in 24 Barrett trials"
    arrays, attrs = read_validation(spec.output / "barrett_cylinder.h5")
    assert b.hold_designed == pytest.approx(float(np.mean(arrays["held"][:, 0])))
    assert b.hold_all_axes == pytest.approx(float(np.mean(arrays["held"][:, 1:].all(axis=1))))
    assert attrs["n_grasps"] == b.verified and "MuJoCo" in b.validation
    assert i.status == "built" and i.hold_designed is None and "not simulable" in i.validation
    assert "held -z" in report.table() and "icub_cylinder: not validated" in report.table()
    summary = json.loads((spec.output / "build-summary.json").read_text())
    assert summary["libraries"][0]["hold_designed"] == b.hold_designed


def test_the_summary_is_strict_json_when_a_figure_does_not_exist():
    """A library with no verified grasp has no median and no hold rate: null, not NaN
    (json.loads in other languages refuses NaN)."""
    from graspdb.builder.build_report import BuildReport, LibraryOutcome

    o = LibraryOutcome("allegro_box", "", "built", trials=42, verified=0,
                       median_solve_s=float("nan"), hold_designed=float("nan"),
                       validation="validated: no verified grasp to hold")
    doc = json.dumps(BuildReport("s", "out", "pool", 1.0, [o]).to_dict(), allow_nan=False)
    lib = json.loads(doc)["libraries"][0]
    assert lib["median_solve_s"] is None and lib["hold_designed"] is None
    assert lib["yield_pct"] == 0.0


def test_skip_dominated_stores_the_unsolved_cells_as_trials(tmp_path):
    # 1000 N is beyond the Barrett (3 × 15 N) at any μ: the μ 0.9 cell fails from every
    # start, so the μ 0.5 cell at 1000 N is not solved, and says so in the library
    doc = {**TINY, "hands": [{"builtin": "barrett", "skip_dominated": True}],
           "weights": [5.0, 1000.0], "starts": {"count": 2}}
    del doc["weight_ratios"]
    spec_path = tmp_path / "spec.yaml"
    spec_path.write_text(yaml.safe_dump(doc))
    report = build(load_spec(spec_path), workers=1, quiet=True)
    o = report.libraries[0]
    assert o.status == "built" and o.trials == 8
    with GraspLibrary.open(Path(o.path)) as lib:
        t = lib.trials()
        assert lib.spec()["solver"]["skip_dominated"] is True
        summary = lib.summary()
    n_skipped = int(np.sum(t.status == "Not_Attempted"))
    assert o.not_attempted == summary["n_not_attempted"] == n_skipped >= 2
    assert f"{n_skipped} of 8 trials not attempted" in report.table()
    solved = t.status != "Not_Attempted"  # the medians are of the trials solved
    assert summary["solve_time_s_median"] == pytest.approx(np.median(t.solve_time_s[solved]))
    assert o.median_solve_s == pytest.approx(
        np.median((t.solve_time_s + t.attempts_time_s)[solved]))
    rows = list(zip(t.start_index, t.mu, t.weight, t.status, t.verified, t.failed_checks,
                    t.solve_time_s))
    for s, m, w, status, ok, failed, seconds in rows:
        if w == 1000.0:
            assert not ok
        if m == 0.5 and w == 1000.0:  # dominated by the μ 0.9 cell at 1000 N, which failed
            assert status == "Not_Attempted"
        if status == "Not_Attempted":  # only ever after a failed cell at least as easy
            assert failed == "not_attempted" and seconds == 0.0 and not ok
            assert any(s2 == s and m2 >= m and w2 <= w and st2 != "Not_Attempted" and not ok2
                       for s2, m2, w2, st2, ok2, _, _ in rows)


def test_a_library_of_a_mesh_stores_the_mesh_its_grasps_were_verified_on(tmp_path):
    """A file object's library holds its mesh (/object/truth_mesh) in the object frame:
    the file's vertices through the library's file_to_object, its faces as they were; a
    library without it gets it on the next build."""
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=3, radius=0.035)
    m.apply_translation([0.01, 0.0, 0.02])  # the object frame's origin is the centre of mass
    m.export(tmp_path / "ball.ply")
    spec = load_spec(write_spec(tmp_path, objects=[{"file": "ball.ply"}], mu=[0.9],
                                starts={"count": 1}))
    build(spec, workers=1, quiet=True)
    with GraspLibrary.open(spec.output / "barrett_ball.h5") as lib:
        V, F = lib.truth_mesh()
        with h5py.File(lib.path) as f:
            T = np.asarray(f["object"].attrs["file_to_object"])
    # (the file holds float32 coordinates: within 1e-8 m of the mesh written)
    np.testing.assert_allclose(V, m.vertices @ T[:3, :3].T + T[:3, 3], atol=1e-8)
    np.testing.assert_array_equal(F, m.faces)
    assert np.linalg.norm(V.mean(axis=0)) < 1e-3
    # a current library made before libraries held their mesh gets it on the next build,
    # its trials and state as they were
    path = spec.output / "barrett_ball.h5"
    with h5py.File(path, "a") as f:
        del f["object/truth_mesh"]
    before = trials_by_key(path)
    report = build(spec, workers=1, quiet=True)
    assert [o.status for o in report.libraries] == ["up-to-date"]
    with GraspLibrary.open(path) as lib:
        np.testing.assert_array_equal(lib.truth_mesh()[1], m.faces)
    assert trials_by_key(path).keys() == before.keys()
