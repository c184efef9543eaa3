"""`graspdb serve` in its own process, queried from this one (client API and `graspdb query`),
and the runtime's import lightness (no CasADi, torch or scikit-learn), each in a fresh
interpreter."""

from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from service_fixtures import endpoint

from graspdb.cli import main
from graspdb.runtime.client import GraspClient, ServiceError, query_document
from graspdb.runtime.library_index import load_folder
from graspdb.runtime.pose_message import make_pose
from graspdb.runtime.service import GraspService
from graspdb.runtime.session import pose_key

REPO = Path(__file__).resolve().parents[2]
HEAVY = ("casadi", "torch", "sklearn", "scipy", "trimesh", "graspdb.builder")


def _lines(stream, out: queue.Queue) -> None:
    for line in iter(stream.readline, ""):
        out.put(line)


@pytest.fixture(scope="module")
def server(library_dir):
    ep = endpoint()
    proc = subprocess.Popen(
        [sys.executable, "-m", "graspdb.cli", "serve", "--libraries", str(library_dir),
         "--listen", ep, "--summary-interval", "0.5", "--log-level", "DEBUG",
         "--max-pose-age", "2"], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=_lines, args=(proc.stdout, lines), daemon=True).start()
    err: list[str] = []
    threading.Thread(target=lambda: err.extend(iter(proc.stderr.readline, "")),
                     daemon=True).start()
    try:
        first = lines.get(timeout=60)
        assert first.startswith("graspdb serve: ready: 2 libraries"), (first, err)
        yield ep, proc, err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _request(client, *args, **kw):
    end = time.monotonic() + 10
    while True:  # the first queries may race the route between the two sessions
        try:
            return client.request(*args, **kw)
        except ServiceError as exc:
            if exc.code not in ("timeout", "no_service", "no_pose") or time.monotonic() > end:
                raise
            time.sleep(0.05)


def test_round_trip_across_two_processes(server, library_dir):
    ep, proc, err = server
    with GraspClient(connect=[ep]) as client:
        reply = _request(client, "barrett", "cylinder", ([0.1, 0.2, 0.3], [0, 0, 0, 1]), n=3,
                         approach_cone=([0, 0, -1], 2.0), timeout=0.5)
        # the same query answered in this process from the same files: which grasps pass
        # the cone depends on the solves, the service process must agree with it exactly
        doc = query_document(([0.1, 0.2, 0.3], [0, 0, 0, 1]), n=3,
                             approach_cone=([0, 0, -1], 2.0))
        local = json.loads(GraspService(load_folder(library_dir), summary_interval_s=0).handle(
            "graspdb/grasp/barrett/cylinder", json.dumps(doc))[1])
        assert [g.row for g in reply.grasps] == [g["row"] for g in local["grasps"]]
        assert len(reply.grasps) == min(3, reply.n_feasible) > 0
        clusters = {g.cluster for g in reply.grasps}
        assert len(clusters) == len(reply.grasps)  # one per cluster while clusters remain
        assert all(g.origin == "stored-verified" for g in reply.grasps)
        # a tracked pose published from this process reaches the service's subscriber
        pub = client.session.declare_publisher(pose_key("cylinder_b"))
        pub.put(make_pose("cylinder_b", [0, 0, 1], [0, 0, 0, 1], source="test").to_json())
        tracked = _request(client, "barrett", "cylinder_b", timeout=0.5)
        assert tracked.object_pose.source == "tracked" and tracked.object_pose.age_s < 2
        assert tracked.ranking == "epsilon"  # this library has no density
        pub.undeclare()
        with pytest.raises(ServiceError) as e:
            client.request_text("barrett", "cylinder", '{"schema": "graspdb.query/9"}')
        assert e.value.code == "schema"
        assert client.request("barrett", "cylinder", ([0, 0, 0], [0, 0, 0, 1])).grasps


def test_graspdb_query_command(server, capsys):
    ep, _, _ = server
    argv = ["query", "barrett", "cylinder", "--position", "0.4", "0", "0.8", "--plane", "0",
            "0", "0.7", "0", "0", "1", "--cone", "0", "0", "-1", "120", "-n", "2",
            "--connect", ep]
    assert main(argv + ["--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["schema"] == "graspdb.reply/1" and len(doc["grasps"]) == min(2, doc["n_feasible"])
    assert doc["n_feasible"] >= 1
    assert set(doc["removed"]) == {"support_plane", "approach_cone"}
    assert main(argv + ["--palm-position", "0.4", "0", "1.0", "--palm-quaternion", "1", "0",
                        "0", "0"]) == 0
    out = capsys.readouterr().out
    assert "ranked by palm_distance" in out and "fingertip m" in out and "force N" in out
    assert main(["query", "barrett", "teapot", "--position", "0", "0", "0", "--connect",
                 ep]) == 2
    assert "unknown hand/object 'barrett/teapot'" in capsys.readouterr().err


def test_the_server_logs_queries_and_summaries_and_stops_on_sigterm(server):
    ep, proc, err = server
    with GraspClient(connect=[ep]) as client:
        _request(client, "barrett", "cylinder", ([0, 0, 0], [0, 0, 0, 1]), timeout=0.5)
    time.sleep(1.2)  # at least one summary interval
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=20) == 0
    time.sleep(0.2)
    text = "".join(err)
    assert "loaded barrett/cylinder" in text and "DEBUG graspdb.service: query " in text
    assert "INFO graspdb.service: " in text and " queries (" in text and "p99" in text


def test_serve_without_a_servable_library_fails_clearly(tmp_path, capsys):
    (tmp_path / "x.h5").write_bytes(b"garbage")
    assert main(["serve", "--libraries", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "no servable library" in err and "not an HDF5 file" in err


@pytest.mark.parametrize("value", ["0", "65", "two", "1.5"])
def test_serve_refuses_a_bad_number_of_sampling_workers(tmp_path, capsys, value):
    with pytest.raises(SystemExit) as exc:
        main(["serve", "--libraries", str(tmp_path), "--sample-workers", value])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f"--sample-workers: {value!r}: valid: a whole number of worker processes 1..64" \
        in err


def test_a_service_starts_the_sampling_workers_it_is_given(index):
    from graspdb.errors import InvalidValueError

    svc = GraspService(index, summary_interval_s=0, sample_workers=2)
    svc._pool.start()  # no libraries to warm: the workers only start
    try:
        assert svc._pool.wait_ready(120) and len(svc._pool.pids) == 2
    finally:
        svc._pool.close()
    with pytest.raises(InvalidValueError, match=r"sampling workers: 0; valid: a whole "
                                                r"number 1\.\.64, or None"):
        GraspService(index, sample_workers=0)


def _fresh(code: str) -> list[str]:
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_serve_help_imports_nothing_heavy():
    code = ("import contextlib, io, json, sys\nfrom graspdb.cli import main\n"
            "for cmd in ('serve', 'query'):\n"
            "    with contextlib.redirect_stdout(io.StringIO()):\n"
            "        try:\n            main([cmd, '--help'])\n"
            "        except SystemExit:\n            pass\n"
            f"print(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))")
    assert _fresh(code) == []


def test_the_service_and_client_import_nothing_heavy(library_dir):
    code = ("import json, sys\nimport graspdb.runtime.service, graspdb.runtime.client\n"
            "from graspdb.runtime.library_index import load_folder\n"
            f"svc = graspdb.runtime.service.GraspService(load_folder({str(library_dir)!r}), "
            "summary_interval_s=0)\n"
            "ok, text = svc.handle('graspdb/grasp/barrett/cylinder', json.dumps({'schema': "
            "'graspdb.query/1', 'object_pose': {'position_m': [0, 0, 0], 'quaternion_xyzw': "
            "[0, 0, 0, 1]}, 'support_plane': {'point_m': [0, 0, -1], 'normal': [0, 0, 1]}}))\n"
            "assert ok, text\n"
            f"print(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))")
    assert _fresh(code) == []
