"""``graspdb validate LIB [LIB ...]``: hold every stored grasp in MuJoCo (builder/physics)
and write the results into each library's /physics group."""

from __future__ import annotations

import json
import sys


def add_validate_parser(sub) -> None:
    p = sub.add_parser("validate", help="physics validation: hold each stored grasp in MuJoCo "
                                        "against its weight in 7 directions, store /physics")
    p.add_argument("libraries", nargs="+", metavar="LIB", help="grasp library file(s) (.h5)")
    p.add_argument("--control", choices=("compliance", "squeeze"), default="compliance",
                   help="finger control: the paper's eq. 17 up to the planned normal forces "
                        "(default) or a fixed 0.1 rad squeeze")
    p.add_argument("--sensing", choices=("tip", "finger"), default="tip",
                   help="what the force loop measures: the tip link's normal force on the "
                        "object (default; fingertip sensors) or that of every link the "
                        "finger's own joints move (joint-torque sensing)")
    p.add_argument("--track", action="store_true",
                   help="keep the force controller running while the load is on (default: "
                        "the servos hold the targets they settled at)")
    p.add_argument("--no-write", action="store_true", help="do not write /physics")
    p.add_argument("--json", action="store_true", help="print one JSON summary per library")
    p.set_defaults(func=_cmd_validate)


def _pct(x: float) -> str:
    return "—" if x != x else f"{100 * x:.0f} %"


def _cmd_validate(args) -> int:
    from graspdb.builder.physics.control import ControlSettings
    from graspdb.builder.physics.hold import HoldSettings
    from graspdb.builder.physics.validate import DEEP, validate_library
    from graspdb.builder.report_physics import pieces_text

    settings = HoldSettings(control=ControlSettings(mode=args.control, sensing=args.sensing),
                            track_during_hold=args.track)
    for path in args.libraries:
        r = validate_library(path, settings, write=not args.no_write)
        s = r.summary()
        if args.json:
            print(json.dumps(s))
            continue
        if r.not_simulable:
            print(f"{path}: {r.hand} on {r.object}, {r.n_grasps} grasps: not simulated — "
                  f"{r.not_simulable}")
            continue
        print(f"{path}: {r.hand} on {r.object}, {r.n_grasps} grasps; held against the designed "
              f"gravity {_pct(s['hold_rate_designed'])}, in all 6 axis directions "
              f"{_pct(s['hold_rate_all6'])}; initial penetration median "
              f"{1e3 * s['median_initial_penetration_m']:.2f} mm, "
              f"> {1e3 * DEEP:.0f} mm {_pct(s['share_penetration_over_2mm'])}; "
              f"{s['median_wall_s_per_grasp']:.2f} s per grasp"
              + ("" if args.no_write else " (written to /physics)"))
        if s["object_pieces_excess_m"] is not None:
            print(f"  object pieces: {pieces_text(s)}")
        sys.stdout.flush()
    return 0
