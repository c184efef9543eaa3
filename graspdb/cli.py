"""The ``graspdb`` command line."""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter

import numpy as np

from graspdb.errors import GraspdbError, InvalidValueError
from graspdb.extras import missing_module_message


def _add_viewpoint(parser) -> None:
    parser.add_argument("--viewpoint", nargs=3, type=float, metavar=("X", "Y", "Z"),
                        help="camera position (file frame) of a single-view cloud; default: a "
                             ".pcd file's VIEWPOINT, else estimated from the cloud")


def _synth_parser(sub) -> None:
    from graspdb.objects.sdf_fit import FILE_SURFACES  # numpy only: the parser stays quick

    p = sub.add_parser("synth", help="synthesise and verify grasps from several starts")
    p.add_argument("--hand", default="icub", help="built-in hand: barrett, icub")
    p.add_argument("--hand-file", help="a hand's URDF or MJCF file (with --sidecar)")
    p.add_argument("--sidecar", help="the hand's grasp sidecar (YAML), see docs/adding-a-hand.md")
    p.add_argument("--object", default="cylinder",
                   help="built-in object: cylinder, sphere, box, ellipsoid")
    p.add_argument("--superquadric", nargs=5, type=float, metavar=("A", "B", "C", "E1", "E2"),
                   help="a custom superquadric instead: half-sizes (m) and exponents")
    p.add_argument("--object-file", help="a point cloud or mesh file: fit a GP surface to it "
                                         "(meshes also serve as the truth for the verifier)")
    p.add_argument("--object-model", help="a model saved by `graspdb object fit`")
    p.add_argument("--scale", type=float, default=1.0,
                   help="with --object-file: factor from file units to metres")
    p.add_argument("--surface", choices=FILE_SURFACES, default="auto",
                   help="with --object-file: the program's surface, a tricubic signed-"
                        "distance grid (of the mesh; of the GP for a cloud) or the fitted "
                        "GP; auto: the grid for a mesh, the GP for a cloud")
    _add_viewpoint(p)
    p.add_argument("--mu", type=float, default=0.5, help="friction coefficient (> 0)")
    w = p.add_mutually_exclusive_group()
    w.add_argument("--weight", type=float, help="object weight, N")
    w.add_argument("--weight-ratio", type=float, default=0.44,
                   help="weight / (fingers × max fingertip force), as in the paper")
    p.add_argument("--starts", type=int, default=20, help="number of starts, 1..126")
    p.add_argument("--all-loads", action=argparse.BooleanOptionalAction, default=None,
                   help="plan for the weight along ±x, ±y, ±z too (builder/margins.py; "
                        "default: the sidecar's all_loads, else off)")
    p.add_argument("--friction-margin", type=float,
                   help="m_μ: forces within μ(1 − m_μ), 0..0.9 (default: the sidecar's "
                        "friction_margin, else 0.1)")
    p.add_argument("--max-iter", type=int, default=600, help="IPOPT iteration limit")
    p.add_argument("--continuation", action="store_true",
                   help="solve each start first at μ 0.9 and a light weight, then warm-start "
                        "the requested trial from it (retrying from the start pose)")
    p.add_argument("--verified-only", action="store_true", help="print verified grasps only")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(func=_cmd_synth)


def _cmd_synth(args) -> int:
    from graspdb.builder.program import ProgramOptions, TrialParams
    from graspdb.builder.starts import paper_starts
    from graspdb.builder.strength_bound import refused
    from graspdb.builder.synth import sweep_cells, synthesize
    from graspdb.builder.verify import Tolerances
    from graspdb.hands.registry import resolve_hand
    from graspdb.objects.models import resolve_surface

    hand = resolve_hand(args.hand, args.hand_file, args.sidecar)
    truth, file_to_object = None, None
    obj, loaded = resolve_surface(builtin=args.object, superquadric=args.superquadric,
                                  model=args.object_model, file=args.object_file,
                                  scale=args.scale, viewpoint=args.viewpoint,
                                  surface=args.surface)
    if loaded is not None:
        from graspdb.objects.mesh_truth import MeshTruth

        truth = MeshTruth(loaded.mesh, loaded.source) if loaded.mesh is not None else None
        file_to_object = loaded.file_to_object
    if args.weight is not None:
        weight = args.weight
    else:
        weight = hand.weight_for_ratio(args.weight_ratio)
    from graspdb.objects.mass import object_centre_of_mass

    com, com_source = object_centre_of_mass(loaded)
    trial = TrialParams(mu=args.mu, weight=weight, centre_of_mass=tuple(map(float, com)))
    starts = paper_starts(obj.bounding_radius, palm_normal=hand.palm_normal, n=args.starts)
    # large GP expressions compile slowly; CasADi's VM evaluates them well enough
    from graspdb.builder.margins import Margins

    from graspdb.hands.real_geometry import hand_geometry
    from graspdb.hands.registry import description_file

    # the verifier checks the real hand (its description file) as a build does
    geometry = hand_geometry(hand, description_file(args.hand_file, args.sidecar))
    from graspdb.hands.sidecar import sidecar_margins

    # the hand's own where the command line does not say, as a build takes them
    # (builder/jobs.margins_for)
    side_friction, side_all_loads = sidecar_margins(args.sidecar)
    friction = side_friction if args.friction_margin is None else args.friction_margin
    all_loads = side_all_loads if args.all_loads is None else args.all_loads
    margins = Margins(**({} if friction is None else {"friction": friction}),
                      all_loads=bool(all_loads))
    options = ProgramOptions(max_iter=args.max_iter,
                             compile=obj.kind in ("superquadric", "sdf_grid"),
                             margins=margins.for_hand(geometry is not None))
    cut = refused(len(hand.contacts), hand.max_contact_force, trial.mu, trial.weight,
                  options.margins, Tolerances(margins=options.margins))
    if cut is not None:  # nothing to solve: say so before the first solve
        raise InvalidValueError("weight", f"{trial.weight:.3g} N", f"{cut.reason}; a lighter "
                                "weight, a higher μ, or --no-all-loads")
    if args.continuation:
        easy = TrialParams(mu=max(trial.mu, 0.9),
                           weight=min(trial.weight, hand.weight_for_ratio(0.22)),
                           centre_of_mass=trial.centre_of_mass)
        grasps = [sweep_cells(hand, obj, [easy, trial], s, True, True, options,
                              truth=truth, geometry=geometry)[1] for s in starts]
    else:
        grasps = synthesize(hand, obj, trial, starts, options, truth=truth,
                            geometry=geometry)
    shown = [g for g in grasps if g.verified or not args.verified_only]
    times = np.array([g.solution.solve_time + g.attempts_time for g in grasps])
    rejected = Counter(code for g in grasps for code in g.verdict.failed)
    summary = {"trials": len(grasps), "verified": sum(g.verified for g in grasps),
               "solver_success": sum(g.solution.success for g in grasps),
               "failed_checks": dict(rejected.most_common()),
               "median_solve_time_s": float(np.median(times)),
               "p90_solve_time_s": float(np.percentile(times, 90))}
    if args.json:
        doc = {"hand": hand.to_dict(),
               "object": {**_object_summary(obj), "file_to_object": None if file_to_object
                          is None else np.asarray(file_to_object).tolist(),
                          "centre_of_mass_m": list(trial.centre_of_mass),
                          "centre_of_mass_source": com_source},
               "trial": {"mu": trial.mu, "weight_N": trial.weight,
                         "gravity_object_frame": list(trial.gravity)},
               "margins": options.margins.to_dict(),
               "summary": summary, "grasps": [g.to_dict() for g in shown]}
        json.dump(doc, sys.stdout, indent=1)
        print()
        return 0
    print(f"graspdb synth: hand {hand.name}, object {_object_summary(obj)}, mu {trial.mu}, "
          f"weight {trial.weight:.3g} N, {len(grasps)} starts")
    for g in shown:
        _print_grasp(g)
    print(f"\n{summary['verified']} of {summary['trials']} starts gave a verified grasp "
          f"(IPOPT converged on {summary['solver_success']}); solve time median "
          f"{summary['median_solve_time_s'] * 1e3:.0f} ms, p90 "
          f"{summary['p90_solve_time_s'] * 1e3:.0f} ms")
    if rejected:
        print("failed checks among the rejected: "
              + ", ".join(f"{k} {v}" for k, v in rejected.most_common()))
    return 0


def _object_summary(obj) -> dict:
    """The object's parameters; a GP's arrays are summarised (they live in its model file)."""
    d = obj.to_dict()
    if d["kind"] == "gp":
        return {"kind": "gp", "name": d["name"], "frame": d["frame"],
                "training_points": len(d["points"]), "lambda": d["lambda"],
                "sigma": d["sigma"], "stats": d["stats"]}
    if d["kind"] == "sdf_grid":
        return {k: v for k, v in d.items() if k != "coefficients"}
    return d


def _object_parser(sub) -> None:
    p = sub.add_parser("object", help="object models: fit a GP surface to a cloud or mesh")
    osub = p.add_subparsers(dest="object_command", required=True)
    f = osub.add_parser("fit", help="fit a GP implicit surface and save it")
    f.add_argument("path", help="point cloud (.txt/.xyz/.ply/.pcd) or mesh (.ply/.obj/.stl)")
    f.add_argument("--out", required=True, help="model file to write (JSON)")
    f.add_argument("--scale", type=float, default=1.0, help="file units to metres")
    _add_viewpoint(f)
    f.set_defaults(func=_cmd_object_fit)
    sh = osub.add_parser("show", help="render a GP surface's zero level set to a PNG")
    sh.add_argument("path", help="a model file (from `object fit`) or a cloud / mesh file")
    sh.add_argument("--out", required=True, help="PNG to write")
    sh.add_argument("--scale", type=float, default=1.0, help="file units to metres")
    _add_viewpoint(sh)
    sh.set_defaults(func=_cmd_object_show)


def _cmd_object_fit(args) -> int:
    from graspdb.objects.models import gp_from_file, save_model

    gp, loaded = gp_from_file(args.path, args.scale, args.viewpoint)
    save_model(gp, args.out, loaded.file_to_object, loaded.source)
    st = gp.stats
    print(f"{args.path}: {loaded.kind}, {len(loaded.points)} points"
          + (f"; repairs: {'; '.join(loaded.repairs)}" if loaded.repairs else ""))
    print(f"GP: {st['training_points']} training points ({st['surface_points']} on the "
          f"surface), λ {gp.lam:.3g}, σ {gp.sigma * 1e3:.1f} mm, max posterior variance on the "
          f"cloud {st['max_variance_on_cloud']:.2g}, fit {st['fit_time_s']:.2f} s -> {args.out}")
    return 0


def _cmd_object_show(args) -> int:
    from graspdb.objects.models import gp_from_file, load_model
    from graspdb.objects.render import render_gp

    gp = load_model(args.path) if args.path.endswith(".json") else gp_from_file(
        args.path, args.scale, args.viewpoint)[0]
    if gp.kind != "gp":
        print(f"graspdb: error: {args.path} holds a {gp.kind}, not a GP model", file=sys.stderr)
        return 2
    info = render_gp(gp, args.out)
    print(f"{args.out}: {info['level_set_points']} level-set points, max posterior variance "
          f"{info['max_relative_variance']:.2g} λ²")
    return 0


def _fmt(v, digits=4) -> str:
    return "[" + ", ".join(f"{x:+.{digits}f}" for x in np.ravel(v)) + "]"


def _print_grasp(g) -> None:
    s, v = g.solution, g.verdict
    mark = "VERIFIED" if v.ok else "REJECTED: " + "; ".join(v.reasons)
    print(f"\n# start {g.start.index} ({g.start.label}): {mark}")
    print(f"  solver {s.status}, {s.iterations} iterations, {s.solve_time * 1e3:.1f} ms")
    print(f"  palm (object frame) position m {_fmt(s.position)}  quaternion xyzw "
          f"{_fmt(s.quaternion)}")
    print("  joints rad  " + ", ".join(f"{n} {x:+.3f}"
                                      for n, x in zip(g.joint_names, g.joint_positions)))
    for f, p, n, fo in zip(g.fingers, g.contact_points, g.contact_normals, s.forces):
        print(f"  {f:8s} contact m {_fmt(p)} normal {_fmt(n, 3)} force N {_fmt(fo, 3)}")
    print("  torques N·m " + ", ".join(f"{n} {x:+.4f}" for n, x in zip(g.joint_names,
                                                                      g.joint_torques) if x))
    print(f"  objective Σ|τ| {g.torque_objective:.4f} N·m, epsilon {v.epsilon:.4f}, "
          f"min clearance {v.min_clearance * 1e3:.2f} mm, "
          f"max contact distance {max(map(abs, v.contact_distance)) * 1e3:.3f} mm")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="graspdb", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    _synth_parser(sub)
    _object_parser(sub)
    # each module keeps its heavy imports inside its commands: `serve` must not load CasADi
    from graspdb import cli_build, cli_hand, cli_report, cli_serve, cli_track, cli_validate

    for register in (cli_hand.add_hand_parser, cli_build.add_build_parser,
                     cli_report.add_report_parser, cli_serve.add_serve_parser,
                     cli_track.add_track_parser, cli_validate.add_validate_parser):
        register(sub)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except GraspdbError as exc:
        print(f"graspdb: error: {exc}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as exc:  # an optional extra that is not installed
        message = missing_module_message(args.command, exc)
        if message is None:
            raise
        print(f"graspdb: error: {message}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
