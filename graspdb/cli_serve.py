"""``graspdb serve`` (the real-time grasp service) and ``graspdb query`` (its client).

Both import only the light runtime (numpy, h5py, zenoh): never CasADi, torch or sklearn.
"""

from __future__ import annotations

import json
import logging
import math
import signal
import sys
import threading

from graspdb.cli_tls import add_tls_args, tls_from_args
from graspdb.errors import InvalidValueError

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


def _budget(text: str) -> float:
    """argparse type: a sampling budget in ms, 0..1000."""
    import argparse

    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not 0 <= v <= 1000:
        raise argparse.ArgumentTypeError(f"{text!r}: valid: a number of ms 0..1000")
    return v


def _workers(text: str) -> int:
    """argparse type: a number of sampling worker processes (1..MAX_SAMPLE_WORKERS)."""
    import argparse

    from graspdb.runtime.sampling_pool import MAX_SAMPLE_WORKERS

    try:
        v = int(text)
    except ValueError:
        v = 0
    if not 1 <= v <= MAX_SAMPLE_WORKERS:
        raise argparse.ArgumentTypeError(f"{text!r}: valid: a whole number of worker "
                                         f"processes 1..{MAX_SAMPLE_WORKERS}")
    return v


def add_serve_parser(sub) -> None:
    p = sub.add_parser("serve", help="serve verified grasps from grasp libraries over zenoh")
    p.add_argument("--libraries", required=True, help="folder of *.h5 grasp libraries")
    p.add_argument("--listen", action="append", metavar="ENDPOINT",
                   help=f"zenoh endpoint to listen on (repeatable; default {DEFAULT_ENDPOINT} "
                        "unless --config sets one)")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="zenoh endpoint to connect to (repeatable), e.g. a router")
    p.add_argument("--config", help="zenoh config file (JSON5); flags override it")
    p.add_argument("--multicast", action="store_true", help="enable multicast scouting")
    p.add_argument("--max-pose-age", type=float, default=0.5, metavar="S",
                   help="oldest tracked object pose used, s (default 0.5)")
    p.add_argument("--require-sim", action="store_true",
                   help="serve only grasps that held in the physics test in every direction "
                        "(graspdb validate); unvalidated libraries answer not_validated")
    p.add_argument("--sample-budget-ms", type=_budget, default=0.0, metavar="MS",
                   help="time per query with a palm pose to sample new grasps near it "
                        "(runtime/sampler.py; a query's sample_budget_ms overrides it; "
                        "default 0: stored grasps only)")
    p.add_argument("--sample-workers", type=_workers, default=None, metavar="N",
                   help="worker processes that sample (default: the CPUs less one, at least "
                        "1); each takes at most 4 queries at a time, a query that finds all "
                        "full gets its stored grasps at once")
    add_tls_args(p, serving=True)
    p.add_argument("--summary-interval", type=float, default=60.0, metavar="S",
                   help="seconds between INFO summaries (count, errors, p50/p99); 0: none")
    p.add_argument("--log-level", default="INFO",
                   choices=["DEBUG", "INFO", "WARNING", "ERROR"],
                   help="DEBUG logs one line per query")
    p.set_defaults(func=_cmd_serve)

    q = sub.add_parser("query", help="ask a running `graspdb serve` for grasps")
    q.add_argument("hand")
    q.add_argument("object")
    q.add_argument("--position", nargs=3, type=float, metavar=("X", "Y", "Z"),
                   help="object position in the world, m (else: the tracked pose)")
    q.add_argument("--quaternion", nargs=4, type=float, metavar=("X", "Y", "Z", "W"),
                   help="object orientation in the world (default identity with --position)")
    q.add_argument("--palm-position", nargs=3, type=float, metavar=("X", "Y", "Z"),
                   help="current palm position, m: prefer the grasp nearest to it")
    q.add_argument("--palm-quaternion", nargs=4, type=float, metavar=("X", "Y", "Z", "W"),
                   help="current palm orientation (needed with --palm-position)")
    q.add_argument("--plane", nargs=6, type=float, metavar=("PX", "PY", "PZ", "NX", "NY", "NZ"),
                   help="support plane (point m, normal) the hand must stay above")
    q.add_argument("--clearance", type=float, default=0.0, metavar="M",
                   help="margin above --plane, m")
    q.add_argument("--cone", nargs=4, type=float, metavar=("AX", "AY", "AZ", "DEG"),
                   help="approach cone: axis of the allowed palm normal and half-angle, deg")
    q.add_argument("-n", type=int, default=1, help="number of grasps (diverse clusters)")
    q.add_argument("--seed", type=int, help="draw among the feasible grasps reproducibly")
    q.add_argument("--sample-budget-ms", type=_budget, metavar="MS",
                   help="let the service sample new grasps near --palm-position for up to "
                        "this long (default: the service's --sample-budget-ms)")
    q.add_argument("--connect", action="append", metavar="ENDPOINT",
                   help=f"service endpoint (repeatable; default {DEFAULT_ENDPOINT})")
    q.add_argument("--config", help="zenoh config file (JSON5)")
    add_tls_args(q)
    q.add_argument("--timeout", type=float, default=2.0, help="seconds to wait for the reply")
    q.add_argument("--json", action="store_true", help="print the reply document")
    q.set_defaults(func=_cmd_query)


def _cmd_serve(args) -> int:
    from graspdb.runtime.library_index import load_folder
    from graspdb.runtime.service import GraspService

    logging.basicConfig(level=getattr(logging, args.log_level), stream=sys.stderr,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    if args.sample_budget_ms > 0:
        import importlib.util

        missing = []
        for module in ("scipy.spatial", "highspy"):  # the sampler's checks: qhull, HiGHS
            try:  # say so now, not on the first query
                found = importlib.util.find_spec(module) is not None
            except ModuleNotFoundError:
                found = False
            if not found:
                missing.append(module.split(".")[0])
        if missing:
            print(f"graspdb: error: --sample-budget-ms needs {' and '.join(missing)}, which "
                  "this installation lacks; install the 'sample' extra: "
                  "pip install 'graspdb[sample]'", file=sys.stderr)
            return 2
    index = load_folder(args.libraries)
    if not len(index):
        reasons = "".join(f"\n  {r}" for _, r in index.skipped) or " (no *.h5 files)"
        print(f"graspdb: error: no servable library in {args.libraries}{reasons}",
              file=sys.stderr)
        return 2
    from graspdb.runtime.session import listen_endpoints, make_config

    # the flags, else the config file's endpoints, else loopback: never zenoh's every-interface
    # default
    tls, access = tls_from_args(args)
    listen = listen_endpoints(make_config(args.listen or (), args.connect or (), args.config,
                                          multicast=args.multicast,
                                          default_listen=[DEFAULT_ENDPOINT], tls=tls))
    service = GraspService(index, listen=listen, connect=args.connect,
                           config_file=args.config, multicast=args.multicast,
                           max_pose_age_s=args.max_pose_age,
                           summary_interval_s=args.summary_interval,
                           require_sim=args.require_sim,
                           sample_budget_ms=args.sample_budget_ms,
                           sample_workers=args.sample_workers, tls=tls, access=access)
    done = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    with service:
        skipped = f", {len(index.skipped)} skipped" if index.skipped else ""
        print(f"graspdb serve: ready: {len(index)} libraries ({', '.join(index.known())})"
              f"{skipped}; listening on {', '.join(listen) or 'nothing (connect only)'}",
              flush=True)
        while not done.wait(0.5):  # wake up now and then: signals reach the main thread
            pass
    return 0


def _pose_arg(position, quaternion, name: str):
    if position is None:
        if quaternion is not None:
            raise InvalidValueError(f"--{name}quaternion", quaternion,
                                    f"given with --{name}position")
        return None
    return position, quaternion if quaternion is not None else [0.0, 0.0, 0.0, 1.0]


def _cmd_query(args) -> int:
    from graspdb.runtime.client import GraspClient

    obj_pose = _pose_arg(args.position, args.quaternion, "")
    if args.palm_position is not None and args.palm_quaternion is None:
        raise InvalidValueError("--palm-quaternion", None, "given with --palm-position")
    palm = _pose_arg(args.palm_position, args.palm_quaternion, "palm-")
    plane = None if args.plane is None else (args.plane[:3], args.plane[3:], args.clearance)
    cone = None if args.cone is None else (args.cone[:3], math.radians(args.cone[3]))
    with GraspClient(connect=args.connect or [DEFAULT_ENDPOINT], config_file=args.config,
                     tls=tls_from_args(args)[0]) as client:
        reply = client.request(args.hand, args.object, obj_pose, palm, plane, cone, args.n,
                               args.seed, timeout=args.timeout,
                               sample_budget_ms=args.sample_budget_ms)
    if args.json:
        print(json.dumps(dict(reply.document), indent=1))
        return 0
    p = reply.object_pose
    age = "" if p.age_s is None else f", {p.age_s * 1e3:.1f} ms old"
    removed = ", ".join(f"{k} removed {v}" for k, v in reply.removed.items())
    print(f"{reply.hand}/{reply.object}: {len(reply.grasps)} of {reply.n_feasible} feasible "
          f"({reply.n_stored} stored{'; ' + removed if removed else ''}), ranked by "
          f"{reply.ranking}; object pose from the {p.source}{age}; server "
          f"{reply.server_time_us:.0f} µs; frame {reply.frame}")
    f = lambda v: "[" + ", ".join(f"{x:+.4f}" for x in v) + "]"  # noqa: E731
    if reply.sampling is not None:
        s = reply.sampling
        print(f"sampling: {s['accepted']} accepted of {s['drawn']} drawn in "
              f"{s['elapsed_ms']:.1f} ms (budget {s['budget_ms']:g} ms); rejected "
              f"{dict(s['rejected']) or 'none'}")
    for g in reply.grasps:
        extra = "".join(f", {k} {v:.4g}" for k, v in (
            ("log-likelihood", g.log_likelihood), ("palm distance m", g.palm_distance),
            ("plane clearance m", g.plane_clearance),
            ("approach angle deg", None if g.approach_angle is None
             else math.degrees(g.approach_angle))) if v is not None)
        name = f"grasp {g.row}" if g.row is not None else \
            f"new grasp (checked at μ {g.check['mu']:g}, {g.check['weight_N']:g} N)"
        print(f"\n# {name} ({g.origin}), cluster {g.cluster}: Σ|τ| "
              f"{g.torque_objective:.4f} N·m, epsilon {g.epsilon:.4f}{extra}")
        print(f"  palm position m {f(g.palm_position)}  quaternion xyzw "
              f"{f(g.palm_quaternion_xyzw)}")
        print("  joints rad  " + ", ".join(f"{k} {v:+.3f}" for k, v in
                                          g.joint_positions.items()))
        for c in g.contacts:
            print(f"  {c.finger:8s} fingertip m {f(c.point)}  force N {f(c.force)}")
    return 0
