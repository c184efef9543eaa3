"""ArUco tracking: pose accuracy on rendered frames, detection + pose time, smoothing lag, and
(with --libraries) frame → grasp reply through the service on 127.0.0.1.

    python bench/tracking.py [--views 12] [--frames 200] [--libraries DIR --hand barrett
                             --object cylinder] [--json OUT]

Accuracy: frames rendered by runtime/tracking/synthetic.py (anti-aliased, 2 grey levels of
noise) from a 640x480 camera with a 60° field of view, for three objects: "tag" (one 5 cm
marker), "plate" (two 4 cm markers 6 cm apart) and "cube" (5 cm markers on five faces of an
8 cm cube). Distance: camera to object origin (m); angle: between the camera's line of sight
and the marker plane's normal (tag, plate) or the cube's top face normal, each over --views
azimuths. Errors: object-origin position (mm) and rotation angle (degrees) against the truth;
"found": views with an accepted pose. Both the default corner refinement ("edges") and
OpenCV's CORNER_REFINE_SUBPIX are shown.

Time: Estimator.estimate per frame (ArUco detection + corner refinement, then solvePnP and
reprojection for every object), cube and plate in view, 640x480 and 1280x720 (same field of
view), median and p99 of --frames calls; and a frame without markers. OpenCV's own threads
are on (cv2.getNumThreads()); on a busy machine the p99 catches scheduler ticks, so the load
average is printed.

Smoothing: the cube moves at 0.15 m/s, 30 frames/s; the lag is the mean of (true − smoothed)
along the motion divided by the distance per frame, against (1 − α)/α; and the spread of a
still cube's position at 1 m with and without smoothing.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # runtime/ from a checkout

from graspdb.runtime.tracking.calibration import check_calibration  # noqa: E402
from graspdb.runtime.tracking.estimator import Estimator, EstimatorConfig  # noqa: E402
from graspdb.runtime.tracking.marker_map import parse_marker_map  # noqa: E402
from graspdb.runtime.tracking.smoothing import lag_frames  # noqa: E402
from graspdb.runtime.tracking.synthetic import (cube_object, look_at, marker_placements,  # noqa: E402
                                        render_markers)

DICT = "DICT_4X4_50"
MAP = parse_marker_map({"dictionary": DICT, "objects": [
    {"name": "tag", "markers": [{"id": 20, "side": 0.05}]},
    {"name": "plate", "markers": [{"id": 10, "side": 0.04, "position": [-0.03, 0, 0]},
                                  {"id": 11, "side": 0.04, "position": [0.03, 0, 0]}]},
    cube_object("cube", 0.08, 0.05, first_id=0)]})


def camera(width: int, height: int):
    f = (width / 2) / np.tan(np.radians(30))  # 60° horizontal field of view
    return check_calibration([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1]],
                             np.zeros(5), (width, height))


def view(distance: float, angle_deg: float, azimuth_deg: float, target) -> np.ndarray:
    """Camera → world: ``distance`` from target, ``angle_deg`` off the world z axis."""
    e, a = np.radians(90 - angle_deg), np.radians(azimuth_deg)
    eye = np.asarray(target) + distance * np.array([np.cos(e) * np.cos(a),
                                                    np.cos(e) * np.sin(a), np.sin(e)])
    return look_at(eye, target, up=(0, 0, 1) if angle_deg > 10 else (1, 0, 0))


def frame(cal, objects: dict, T_wc, seed=0, noise=2.0):
    T_cw = np.linalg.inv(T_wc)
    placements = [p for name, T in objects.items()
                  for p in marker_placements(MAP, name, T_cw @ T)]
    return render_markers(cal, DICT, placements, margin=0.3, noise=noise,
                          rng=np.random.default_rng(seed))


def errors(p, T):
    dt = np.linalg.norm(np.asarray(p.position) - T[:3, 3]) * 1e3
    R = Rotation.from_quat(p.quaternion_xyzw).as_matrix()
    return dt, np.degrees(Rotation.from_matrix(R.T @ T[:3, :3]).magnitude())


def accuracy(views: int, refinements) -> list[dict]:
    cal, rows = camera(640, 480), []
    T_obj = np.eye(4)
    T_obj[:3, :3] = Rotation.from_euler("z", 25, degrees=True).as_matrix()
    for obj in ("tag", "plate", "cube"):
        for ref in refinements:
            for d in (0.3, 0.5, 0.75, 1.0, 1.5):
                for ang in (0, 20, 40, 60):
                    errs, found = [], 0
                    for k in range(views):
                        T_wc = view(d, ang, 360 * k / views + 7, T_obj[:3, 3])
                        img = frame(cal, {obj: T_obj}, T_wc, seed=k)
                        est = Estimator(cal, MAP, EstimatorConfig(corner_refinement=ref), T_wc)
                        poses = [p for p in est.estimate(img, 0.0).poses if p.object == obj]
                        if poses:
                            found += 1
                            errs.append(errors(poses[0], T_obj))
                    e = np.array(errs) if errs else np.full((1, 2), np.nan)
                    rows.append({"object": obj, "refinement": ref, "distance_m": d,
                                 "angle_deg": ang, "found": found, "views": views,
                                 "t_median_mm": float(np.median(e[:, 0])),
                                 "t_max_mm": float(np.max(e[:, 0])),
                                 "r_median_deg": float(np.median(e[:, 1])),
                                 "r_max_deg": float(np.max(e[:, 1]))})
    return rows


def timing(n_frames: int, refinements) -> list[dict]:
    rows = []
    for w, h in ((640, 480), (1280, 720)):
        cal = camera(w, h)
        T_wc = view(0.6, 40, 70, [0, 0, 0])
        cube, plate = np.eye(4), np.eye(4)
        plate[:3, 3] = [0.05, -0.15, 0.0]
        scenes = {"cube+plate": [frame(cal, {"cube": cube, "plate": plate}, T_wc, seed=s)
                                 for s in range(8)],
                  "no markers": [frame(cal, {}, T_wc, seed=s) for s in range(8)]}
        for ref in refinements:
            est = Estimator(cal, MAP, EstimatorConfig(corner_refinement=ref), T_wc)
            for name, imgs in scenes.items():
                for img in imgs[:3]:
                    est.estimate(img, 0.0)  # warm-up
                det, pose, total = [], [], []
                for i in range(n_frames):
                    t0 = time.perf_counter()
                    r = est.estimate(imgs[i % len(imgs)], 0.0)
                    total.append(time.perf_counter() - t0)
                    det.append(r.detect_s)
                    pose.append(r.pose_s)
                ms = lambda v, q: float(np.percentile(np.asarray(v) * 1e3, q))  # noqa: E731
                rows.append({"size": f"{w}x{h}", "scene": name, "refinement": ref,
                             "detect_median_ms": ms(det, 50), "detect_p99_ms": ms(det, 99),
                             "pose_median_ms": ms(pose, 50), "pose_p99_ms": ms(pose, 99),
                             "total_median_ms": ms(total, 50), "total_p99_ms": ms(total, 99)})
    return rows


def smoothing() -> dict:
    cal, fps, speed = camera(640, 480), 30.0, 0.15
    T_wc = view(0.6, 40, 70, [0, 0, 0])
    out = {"lag": [], "still": []}
    for alpha in (None, 0.8, 0.5, 0.3):
        est = Estimator(cal, MAP, EstimatorConfig(smoothing=alpha), T_wc)
        lags = []
        for k in range(60):
            T = np.eye(4)
            T[0, 3] = -0.045 + speed * k / fps
            p = [p for p in est.estimate(frame(cal, {"cube": T}, T_wc, seed=k), k / fps).poses
                 if p.object == "cube"]
            if p and k >= 20:  # after the filter has settled
                lags.append((T[0, 3] - p[0].position[0]) / (speed / fps))
        out["lag"].append({"alpha": alpha, "measured_frames": float(np.mean(lags)),
                           "stated_frames": 0.0 if alpha is None else lag_frames(alpha),
                           "measured_ms": float(np.mean(lags)) / fps * 1e3})
    T_far = view(1.0, 40, 70, [0, 0, 0])
    for alpha in (None, 0.5, 0.3):
        est = Estimator(cal, MAP, EstimatorConfig(smoothing=alpha), T_far)
        pos = np.array([[p.position for p in est.estimate(
            frame(cal, {"cube": np.eye(4)}, T_far, seed=k, noise=4.0), k / fps).poses][0]
            for k in range(60)])[10:]
        out["still"].append({"alpha": alpha, "std_mm": (pos.std(axis=0) * 1e3).tolist()})
    return out


def end_to_end(libraries: str, hand: str, obj: str, n: int) -> dict:
    """Frame handed to the tracker → a client's reply carrying that frame's pose."""
    from graspdb.runtime.client import GraspClient, ServiceError
    from graspdb.runtime.service import GraspService
    from graspdb.runtime.session import open_session
    from graspdb.runtime.tracking.tracker import Tracker

    mm = parse_marker_map({"dictionary": DICT, "objects": [cube_object(obj, 0.08, 0.05)]})
    cal = camera(640, 480)
    T_wc = view(0.55, 45, 70, [0.45, -0.05, 0.8])
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        ep = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    lat, rtt = [], []
    with GraspService(libraries, listen=[ep], summary_interval_s=0, max_pose_age_s=5.0), \
            open_session(connect=[ep]) as ts, GraspClient(connect=[ep]) as client:
        tracker = Tracker(Estimator(cal, mm, camera_to_world=T_wc), ts)
        tracker.wait_for_subscribers(5.0)
        T_cw = np.linalg.inv(T_wc)
        for k in range(n + 3):
            T = np.eye(4)
            T[:3, 3] = [0.45, -0.05 + 0.002 * (k % 10), 0.8]
            img = render_markers(cal, DICT, marker_placements(mm, obj, T_cw @ T), margin=0.3,
                                 noise=2.0, rng=np.random.default_rng(k))
            stamp = time.time()
            t0 = time.perf_counter()
            tracker.process(img, stamp)
            while True:
                t1 = time.perf_counter()
                if t1 - t0 > 10:
                    raise RuntimeError("the tracked pose never reached the service")
                try:
                    r = client.request(hand, obj, n=1, timeout=1.0)
                except ServiceError as exc:
                    if exc.code != "no_pose":
                        raise
                    continue
                if r.object_pose.stamp == stamp:
                    break
            t2 = time.perf_counter()
            if k >= 3:  # the first ones set up routes
                lat.append(t2 - t0)
                rtt.append(t2 - t1)
        tracker.close()
    ms = lambda v, q: float(np.percentile(np.asarray(v) * 1e3, q))  # noqa: E731
    return {"frames": n, "frame_to_reply_median_ms": ms(lat, 50),
            "frame_to_reply_p99_ms": ms(lat, 99), "last_request_median_ms": ms(rtt, 50)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--views", type=int, default=12, help="azimuths per distance and angle")
    ap.add_argument("--frames", type=int, default=200, help="timed frames per case")
    ap.add_argument("--libraries", help="a folder of grasp libraries: also time end to end")
    ap.add_argument("--hand", default="barrett")
    ap.add_argument("--object", default="cylinder")
    ap.add_argument("--json", help="write every figure here")
    args = ap.parse_args()
    import cv2

    print(f"OpenCV {cv2.__version__}, {cv2.getNumThreads()} OpenCV threads, "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}")
    refs = ("edges", "subpix")
    out = {"accuracy": accuracy(args.views, refs)}
    print("\npose accuracy (translation mm, rotation °: median / max over views)")
    print(f"{'object':6s} {'corners':7s} {'dist m':>6s} {'angle':>5s} {'found':>7s} "
          f"{'t med':>7s} {'t max':>7s} {'r med':>6s} {'r max':>6s}")
    for r in out["accuracy"]:
        print(f"{r['object']:6s} {r['refinement']:7s} {r['distance_m']:6.2f} {r['angle_deg']:5d} "
              f"{r['found']:3d}/{r['views']:<3d} {r['t_median_mm']:7.2f} {r['t_max_mm']:7.2f} "
              f"{r['r_median_deg']:6.2f} {r['r_max_deg']:6.2f}")
    out["timing"] = timing(args.frames, refs)
    print(f"\nEstimator.estimate per frame, ms (median / p99 of {args.frames})")
    for r in out["timing"]:
        print(f"{r['size']:9s} {r['scene']:11s} {r['refinement']:7s} detect "
              f"{r['detect_median_ms']:6.2f} / {r['detect_p99_ms']:6.2f}  pose "
              f"{r['pose_median_ms']:5.2f} / {r['pose_p99_ms']:5.2f}  total "
              f"{r['total_median_ms']:6.2f} / {r['total_p99_ms']:6.2f}")
    out["smoothing"] = smoothing()
    print("\nsmoothing lag behind a cube at 0.15 m/s, 30 frames/s")
    for r in out["smoothing"]["lag"]:
        print(f"  alpha {str(r['alpha']):4s}: {r['measured_frames']:5.2f} frames measured "
              f"({r['measured_ms']:5.1f} ms), {r['stated_frames']:.2f} stated")
    print("still cube at 1 m, 4 grey levels of noise: position std mm (x, y, z)")
    for r in out["smoothing"]["still"]:
        print(f"  alpha {str(r['alpha']):4s}: {np.round(r['std_mm'], 3).tolist()}")
    if args.libraries:
        out["end_to_end"] = end_to_end(args.libraries, args.hand, args.object, 50)
        e = out["end_to_end"]
        print(f"\nframe → grasp reply through the service (127.0.0.1, {e['frames']} frames): "
              f"median {e['frame_to_reply_median_ms']:.2f} ms, p99 "
              f"{e['frame_to_reply_p99_ms']:.2f} ms (the final request alone "
              f"{e['last_request_median_ms']:.2f} ms)")
    print(f"\nload average at the end {os.getloadavg()[0]:.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
