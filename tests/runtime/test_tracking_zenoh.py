"""Tracker → zenoh → subscriber on 127.0.0.1 (explicit endpoints, multicast scouting off), the
``graspdb track`` and ``graspdb pose publish`` commands, and the import boundary."""

from __future__ import annotations

import subprocess
import sys
import threading
import time

import cv2
import numpy as np
import pytest
from service_fixtures import endpoint
from tracking_scenes import CAL, MAP, camera_at, errors, pose, render

from graspdb.cli import main
from graspdb.runtime.pose_message import parse_pose
from graspdb.runtime.session import open_session, pose_key
from graspdb.runtime.tracking.calibration import save_calibration
from graspdb.runtime.tracking.estimator import Estimator
from graspdb.runtime.tracking.marker_map import save_marker_map
from graspdb.runtime.tracking.tracker import Tracker

CUBE = pose([0.03, -0.02, 0.01], (5, -3, 40))
T_WC = camera_at(0.5, 40, 85, target=CUBE[:3, 3])


class Inbox:
    """A subscriber session listening on its own endpoint; collects parsed pose messages."""

    def __init__(self, key="graspdb/pose/**"):
        self.endpoint = endpoint()
        self.session = open_session(listen=[self.endpoint])
        self.messages, self.keys, self.cond = [], [], threading.Condition()
        self.sub = self.session.declare_subscriber(key, self._on)

    def _on(self, sample):
        with self.cond:
            self.keys.append(str(sample.key_expr))
            self.messages.append(parse_pose(sample.payload.to_bytes()))
            self.cond.notify_all()

    def wait(self, n: int, timeout: float = 5.0) -> list:
        with self.cond:
            self.cond.wait_for(lambda: len(self.messages) >= n, timeout)
            return list(self.messages)

    def close(self):
        self.sub.undeclare()
        self.session.close()


@pytest.fixture
def inbox():
    box = Inbox()
    yield box
    box.close()


def test_tracked_poses_arrive_and_parse(inbox):
    with open_session(connect=[inbox.endpoint]) as session:
        tracker = Tracker(Estimator(CAL, MAP, camera_to_world=T_WC), session)
        assert tracker.wait_for_subscribers(5.0)
        truth = []
        for k in range(5):
            T = CUBE.copy()
            T[0, 3] += 0.005 * k
            truth.append(T)
            tracker.process(render({"cube": T}, T_WC, seed=k), stamp=1000.0 + k / 30)
        got = inbox.wait(5)
        stats = tracker.stats()
        tracker.close()
    assert len(got) == 5 and set(inbox.keys) == {pose_key("cube")}
    for k, (msg, T) in enumerate(zip(got, truth)):
        assert msg.object == "cube" and msg.frame == "world" and msg.source == "aruco"
        assert msg.stamp == pytest.approx(1000.0 + k / 30)
        assert msg.reprojection_error_px < 0.5 and set(msg.markers) <= {0, 1, 2, 3, 4}
        t, r = errors(msg.position, msg.quaternion_xyzw, T)
        assert t < 1.0 and r < 0.5
    assert stats.frames == 5 and stats.published == {"cube": 5}
    assert stats.frame_ms["median"] > 0 and "published: cube 5" in stats.summary()


def test_frames_without_markers_publish_nothing(inbox):
    with open_session(connect=[inbox.endpoint]) as session:
        tracker = Tracker(Estimator(CAL, MAP, camera_to_world=T_WC), session)
        assert tracker.wait_for_subscribers(5.0)
        tracker.process(render({"cube": CUBE}, T_WC), stamp=1.0)  # proves the link works
        assert len(inbox.wait(1)) == 1
        blank = np.full((480, 640), 200, np.uint8)
        for k in range(5):
            tracker.process(blank, stamp=2.0 + k)
        tracker.process(render({"cube": CUBE}, T_WC, hidden=range(5)), stamp=8.0)
        time.sleep(0.5)
        stats = tracker.stats()
        tracker.close()
    assert len(inbox.messages) == 1 and inbox.messages[0].stamp == 1.0
    assert stats.frames == 7 and stats.frames_with_markers == 1


def test_graspdb_track_on_an_image_folder(tmp_path, inbox, capsys):
    frames = tmp_path / "frames"
    frames.mkdir()
    for k in range(3):
        cv2.imwrite(str(frames / f"{k}.png"), render({"cube": CUBE}, T_WC, seed=k))
    cv2.imwrite(str(frames / "3.png"), np.full((480, 640), 200, np.uint8))
    save_calibration(CAL, tmp_path / "cam.yaml")
    save_marker_map(MAP, tmp_path / "markers.yaml")
    (tmp_path / "ext.yaml").write_text(f"camera_to_world: {T_WC.tolist()}\n")
    rc = main(["track", "--camera", str(tmp_path / "cam.yaml"), "--markers",
               str(tmp_path / "markers.yaml"), "--source", str(frames), "--extrinsic",
               str(tmp_path / "ext.yaml"), "--connect", inbox.endpoint, "--wait", "5",
               "--rate", "50", "--print"])
    assert rc == 0
    got = inbox.wait(3)
    out = capsys.readouterr().out
    assert len(got) == 3 and "4 frames" in out and "published: cube 3" in out
    assert all(errors(m.position, m.quaternion_xyzw, CUBE)[0] < 1.0 for m in got)
    # each message names the frame it was measured in: its index and its file
    assert [(m.frame_index, m.image) for m in got] == [(k, f"{k}.png") for k in range(3)]
    with pytest.raises(SystemExit):
        main(["track", "--camera", str(tmp_path / "cam.yaml"), "--source", "0"])
    assert "--markers" in capsys.readouterr().err


def test_graspdb_track_says_so_when_nobody_subscribes(tmp_path, capsys):
    """Connected to a port where nobody listens, the poses go nowhere: a warning naming the
    keys, and exit status 1 (0 with --print, where printing them is the point)."""
    frames = tmp_path / "frames"
    frames.mkdir()
    cv2.imwrite(str(frames / "0.png"), render({"cube": CUBE}, T_WC))
    save_calibration(CAL, tmp_path / "cam.yaml")
    save_marker_map(MAP, tmp_path / "markers.yaml")
    argv = ["track", "--camera", str(tmp_path / "cam.yaml"), "--markers",
            str(tmp_path / "markers.yaml"), "--source", str(frames), "--connect", endpoint()]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert "nobody subscribed to graspdb/pose/cube" in err
    assert main(argv + ["--print"]) == 0


def test_graspdb_pose_publish_static_and_scripted(tmp_path, inbox, capsys):
    rc = main(["pose", "publish", "mug", "--position", "0.4", "-0.1", "0.82", "--quaternion",
               "0", "0", "0.3826834", "0.9238795", "--count", "3", "--rate", "50",
               "--connect", inbox.endpoint])
    assert rc == 0 and "published 3 pose(s) of 'mug'" in capsys.readouterr().out
    got = inbox.wait(3)
    assert len(got) == 3 and all(m.object == "mug" and m.frame == "world" for m in got)
    np.testing.assert_allclose(got[0].position, [0.4, -0.1, 0.82])
    np.testing.assert_allclose(got[0].quaternion_xyzw, [0, 0, 0.3826834, 0.9238795], atol=1e-6)
    assert got[0].stamp < got[2].stamp and abs(got[0].age()) < 5
    script = tmp_path / "path.txt"
    script.write_text("# x y z qx qy qz qw\n0 0 0.1 0 0 0 1\n0 0 0.2, 0 0 0 1\n")
    assert main(["pose", "publish", "mug", "--script", str(script), "--count", "4", "--rate",
                 "100", "--frame", "table", "--connect", inbox.endpoint]) == 0
    got = inbox.wait(7)[3:]
    assert [m.position[2] for m in got] == [0.1, 0.2, 0.1, 0.2]
    assert {m.frame for m in got} == {"table"}


def test_pose_publish_refuses_bad_poses_before_sending(tmp_path, capsys):
    assert main(["pose", "publish", "mug", "--position", "0", "0", "0", "--quaternion", "0",
                 "0", "0", "2"]) == 2
    assert "unit quaternion" in capsys.readouterr().err
    assert main(["pose", "publish", "my/mug", "--position", "0", "0", "0"]) == 2
    assert "key expression" in capsys.readouterr().err
    (tmp_path / "s.txt").write_text("1 2 3\n")
    assert main(["pose", "publish", "mug", "--script", str(tmp_path / "s.txt")]) == 2
    assert "line 1" in capsys.readouterr().err


def test_tracking_imports_no_casadi_or_torch():
    code = ("import sys; import graspdb.runtime.tracking.tracker, graspdb.runtime.tracking.estimator, "
            "graspdb.runtime.tracking.charuco, graspdb.runtime.tracking.sources, graspdb.runtime.tracking.synthetic, "
            "graspdb.cli_track; "
            "bad = [m for m in ('casadi', 'torch', 'sklearn') if m in sys.modules]; "
            "print(bad); sys.exit(1 if bad else 0)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr


@pytest.mark.parametrize("argv, needle", [
    (["track", "--rate", "0"], "argument --rate: 0 is out of range; valid: > 0"),
    (["track", "--rate", "-5"], "argument --rate: -5 is out of range"),
    (["track", "--rate", "nan"], "argument --rate: nan is out of range"),
    (["track", "--max-frames", "-1"], "argument --max-frames: -1 is out of range; valid: ≥ 1"),
    (["track", "--max-frames", "2.5"], "argument --max-frames: '2.5' is not an integer"),
    (["pose", "publish", "mug", "--rate", "0"], "argument --rate: 0 is out of range"),
    (["pose", "publish", "mug", "--count", "-3"], "argument --count: -3 is out of range"),
])
def test_nonsense_rates_and_counts_are_refused(argv, needle, capsys):
    """Accepted silently before (--max-frames -1 printed 'nan ms'; issue 16)."""
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2 and needle in capsys.readouterr().err
