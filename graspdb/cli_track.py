"""``graspdb track`` (ArUco tracking → zenoh poses), ``graspdb track calibrate`` (ChArUco) and
``graspdb pose publish`` (a static or scripted pose)."""

from __future__ import annotations

import argparse
import math
import sys
import time

from graspdb.cli_tls import add_tls_args, tls_from_args


def _number(lo: float, strict: bool, kind=float):
    """An argparse type: a finite number > lo (``strict``) or ≥ lo, else a clear error."""
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            what = "an integer" if kind is int else "a number"
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
        if not math.isfinite(value) or (value <= lo if strict else value < lo):
            raise argparse.ArgumentTypeError(f"{text} is out of range; valid: "
                                             f"{'>' if strict else '≥'} {lo:g}")
        return value
    return parse


_RATE, _FRAMES, _SECONDS = _number(0, True), _number(1, False, int), _number(0, False)


def _zenoh_args(p) -> None:
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)")
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="zenoh endpoint to listen on (repeatable)")
    p.add_argument("--zenoh-config", metavar="FILE", help="a zenoh JSON5 config file (base)")
    add_tls_args(p)


def add_track_parser(sub) -> None:
    t = sub.add_parser("track", help="track ArUco-marked objects and publish their poses",
                       description="Detect ArUco markers in frames, estimate each object's "
                                   "pose and publish it on graspdb/pose/<object>.")
    t.add_argument("--camera", metavar="CALIB", help="camera calibration (OpenCV YAML/XML)")
    t.add_argument("--markers", metavar="MAP", help="marker map (YAML), see docs/pose-message.md")
    t.add_argument("--source", help="camera index (0), video file or folder of images")
    t.add_argument("--extrinsic", metavar="FILE",
                   help="camera → world (YAML: camera_to_world as 4x4 or position + "
                        "quaternion_xyzw); without it poses are in the camera frame")
    t.add_argument("--frame", help="frame name in the messages (default: world with "
                                   "--extrinsic, camera without)")
    t.add_argument("--max-reprojection-error", type=_RATE, default=2.0, metavar="PX",
                   help="reject a pose whose RMS reprojection error exceeds this (px)")
    t.add_argument("--smoothing", type=float, metavar="ALPHA",
                   help="exponential smoothing weight of a new measurement, 0 < α ≤ 1; adds "
                        "(1 − α)/α frames of lag (default: off)")
    t.add_argument("--corner-refinement", default="edges",
                   help="edges (default), subpix, contour, apriltag, none")
    t.add_argument("--max-frames", type=_FRAMES, help="stop after this many frames (≥ 1)")
    t.add_argument("--rate", type=_RATE, metavar="HZ", help="pace a video or folder at HZ (> 0)")
    t.add_argument("--print", action="store_true", dest="print_poses",
                   help="print every published pose")
    t.add_argument("--wait", type=_SECONDS, default=0.0, metavar="S",
                   help="wait up to S s for subscribers before the first frame (replays)")
    _zenoh_args(t)
    t.set_defaults(func=_cmd_track, parser=t)
    ts = t.add_subparsers(dest="track_command")
    c = ts.add_parser("calibrate", help="calibrate a camera from ChArUco board images")
    c.add_argument("--images", required=True, metavar="DIR", help="folder of board images")
    c.add_argument("--board", required=True, metavar="COLSxROWS",
                   help="squares across x down, e.g. 7x5")
    c.add_argument("--square", type=float, required=True, metavar="M", help="square side, m")
    c.add_argument("--marker", type=float, required=True, metavar="M", help="marker side, m")
    c.add_argument("--dictionary", default="DICT_5X5_100", help="the board's ArUco dictionary")
    c.add_argument("--legacy", action="store_true",
                   help="board from OpenCV < 4.6 or calib.io with an even row count")
    c.add_argument("--fix-k3", action="store_true", help="keep k3 = 0 (few or frontal views)")
    c.add_argument("--out", required=True, metavar="CALIB", help="file to write (.yaml/.xml)")
    c.set_defaults(func=_cmd_calibrate)

    p = sub.add_parser("pose", help="object poses on zenoh (graspdb.pose/1)")
    ps = p.add_subparsers(dest="pose_command", required=True)
    pub = ps.add_parser("publish", help="publish a static or scripted pose")
    pub.add_argument("object", help="object name (graspdb/pose/<object>)")
    pub.add_argument("--position", nargs=3, type=float, metavar=("X", "Y", "Z"),
                     help="m, object origin in --frame")
    pub.add_argument("--quaternion", nargs=4, type=float, metavar=("X", "Y", "Z", "W"),
                     default=[0.0, 0.0, 0.0, 1.0], help="object → frame, unit (default 0 0 0 1)")
    pub.add_argument("--script", metavar="FILE",
                     help="poses to play in turn instead: one 'x y z qx qy qz qw' per line")
    pub.add_argument("--frame", default="world")
    pub.add_argument("--rate", type=_RATE, default=10.0, metavar="HZ")
    pub.add_argument("--count", type=_number(0, False, int), default=1,
                     help="messages to send (0: until Ctrl-C)")
    pub.add_argument("--wait", type=float, default=2.0, metavar="S",
                     help="wait up to S s for a subscriber before the first message")
    pub.add_argument("--source", default="graspdb pose publish", help="the message's source")
    _zenoh_args(pub)
    pub.set_defaults(func=_cmd_pose_publish)


def _cmd_track(args) -> int:
    from graspdb.runtime.session import open_session, pose_key
    from graspdb.runtime.tracking.calibration import load_calibration, load_extrinsic
    from graspdb.runtime.tracking.estimator import Estimator, EstimatorConfig
    from graspdb.runtime.tracking.marker_map import load_marker_map
    from graspdb.runtime.tracking.sources import open_source
    from graspdb.runtime.tracking.tracker import Tracker

    missing = [f"--{n}" for n in ("camera", "markers", "source") if getattr(args, n) is None]
    if missing:
        args.parser.error(f"the following arguments are required: {', '.join(missing)}")
    cal = load_calibration(args.camera)
    mm = load_marker_map(args.markers)
    T = load_extrinsic(args.extrinsic) if args.extrinsic else None
    frame = args.frame or ("world" if T is not None else "camera")
    config = EstimatorConfig(args.max_reprojection_error, args.smoothing,
                             corner_refinement=args.corner_refinement)
    est = Estimator(cal, mm, config, T)
    source = open_source(args.source)

    def show(frame_, e):
        for p in e.poses:
            print(f"{e.stamp:.3f} {p.object} position {[round(v, 4) for v in p.position]} "
                  f"quaternion {[round(v, 4) for v in p.quaternion_xyzw]} err "
                  f"{p.reprojection_error_px:.2f} px markers {list(p.markers)}", flush=True)
        for r in e.rejected:
            print(f"{e.stamp:.3f} {r.object} rejected: {r.reason}", flush=True)

    print(f"graspdb track: {source.description}; objects "
          f"{', '.join(o.name for o in mm.objects)}; poses in frame {frame!r}", flush=True)
    with open_session(args.listen, args.connect, args.zenoh_config,
                      tls=tls_from_args(args)[0]) as session:
        tracker = Tracker(est, session, frame=frame)
        if args.wait > 0 and not tracker.wait_for_subscribers(args.wait):
            print(f"graspdb track: not every object has a subscriber after {args.wait:g} s; "
                  "starting anyway", file=sys.stderr)
        try:
            tracker.run(source, args.max_frames, args.rate,
                        on_estimate=show if args.print_poses else None)
        except KeyboardInterrupt:
            pass
        finally:
            source.close()
            tracker.close()
        stats = tracker.stats()
        print(stats.summary())
    if stats.unheard:
        print(f"graspdb track: warning: nobody subscribed to "
              f"{', '.join(pose_key(o) for o in stats.unheard)} while its poses were "
              "published (no graspdb serve reached: check --connect / --listen)",
              file=sys.stderr)
        return 0 if args.print_poses else 1
    return 0


def _cmd_calibrate(args) -> int:
    import cv2

    from graspdb.errors import InvalidValueError
    from graspdb.runtime.tracking.calibration import save_calibration
    from graspdb.runtime.tracking.charuco import BoardSpec, calibrate_charuco_views
    from graspdb.runtime.tracking.sources import ImageFolder

    try:
        cols, rows = (int(v) for v in args.board.lower().split("x"))
    except ValueError:
        raise InvalidValueError("--board", args.board, "COLSxROWS, e.g. 7x5") from None
    spec = BoardSpec(cols, rows, args.square, args.marker, args.dictionary, args.legacy)
    frames = list(ImageFolder(args.images))
    res = calibrate_charuco_views([f.image for f in frames], spec, [f.name for f in frames],
                                  flags=cv2.CALIB_FIX_K3 if args.fix_k3 else 0)
    for v in res.views:
        print(f"  {v.name}: {v.corners} corners, {v.markers} markers, " +
              (f"RMS {v.rms_px:.3f} px" if v.used else f"skipped ({v.reason})"))
    cal = res.calibration
    save_calibration(cal, args.out)
    K = cal.camera_matrix
    print(f"{sum(v.used for v in res.views)} of {len(res.views)} views used; fx {K[0, 0]:.2f} "
          f"fy {K[1, 1]:.2f} cx {K[0, 2]:.2f} cy {K[1, 2]:.2f} px; distortion "
          f"{[round(float(d), 5) for d in cal.dist_coeffs]}; RMS reprojection error "
          f"{cal.rms_px:.3f} px -> {args.out}")
    return 0


def _script_poses(path) -> list[tuple[list[float], list[float]]]:
    from pathlib import Path

    from graspdb.errors import InvalidValueError

    p = Path(path)
    if not p.is_file():
        raise InvalidValueError("--script", str(p), "an existing file")
    rows = []
    for n, line in enumerate(p.read_text().splitlines(), 1):
        line = line.split("#", 1)[0].replace(",", " ").split()
        if not line:
            continue
        try:
            v = [float(x) for x in line]
        except ValueError:
            v = []
        if len(v) != 7:
            raise InvalidValueError(f"{p} line {n}", " ".join(line), "x y z qx qy qz qw")
        rows.append((v[:3], v[3:]))
    if not rows:
        raise InvalidValueError("--script", str(p), "at least one 'x y z qx qy qz qw' line")
    return rows


def _cmd_pose_publish(args) -> int:
    from graspdb.errors import InvalidValueError
    from graspdb.runtime.pose_message import make_pose
    from graspdb.runtime.session import open_session, pose_key
    from graspdb.runtime.tracking.tracker import wait_for_subscriber

    if args.script:
        poses = _script_poses(args.script)
    elif args.position is None:
        raise InvalidValueError("pose", "no --position", "--position X Y Z or --script FILE")
    else:
        poses = [(args.position, args.quaternion)]
    for pos, q in poses:  # refuse a bad pose before opening anything
        make_pose(args.object, pos, q, args.frame, 0.0, args.source)
    if not (args.rate > 0) or args.count < 0:
        raise InvalidValueError("--rate/--count", (args.rate, args.count), "rate > 0, count ≥ 0")
    with open_session(args.listen, args.connect, args.zenoh_config,
                      tls=tls_from_args(args)[0]) as session:
        pub = session.declare_publisher(pose_key(args.object))
        if not wait_for_subscriber(pub, args.wait):
            print(f"graspdb pose publish: no subscriber on {pose_key(args.object)} after "
                  f"{args.wait:g} s; publishing anyway", file=sys.stderr)
        sent, period, next_t = 0, 1.0 / args.rate, time.perf_counter()
        try:
            while args.count == 0 or sent < args.count:
                pos, q = poses[sent % len(poses)]
                msg = make_pose(args.object, pos, q, args.frame, source=args.source)
                pub.put(msg.to_json())
                sent += 1
                if args.count and sent >= args.count:
                    break
                next_t += period
                time.sleep(max(0.0, next_t - time.perf_counter()))
        except KeyboardInterrupt:
            pass
        time.sleep(0.05)  # let the last message leave before the session closes
        pub.undeclare()
    print(f"published {sent} pose(s) of {args.object!r} on {pose_key(args.object)} "
          f"(frame {args.frame!r})")
    return 0
