"""``graspdb build [SPEC]``: the nightly batch job (builder/build.py)."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path


def add_build_parser(sub) -> None:
    p = sub.add_parser(
        "build", help="build grasp libraries (HDF5) from a spec: incremental, resumable",
        description="Synthesise, verify, cluster and store the grasps of every (hand, object) "
                    "of SPEC, one HDF5 library each. Unchanged libraries are skipped, killed "
                    "builds resume, changed ones are rebuilt. Exit status 1 if a library "
                    "failed, 2 for an invalid spec.")
    p.add_argument("spec", nargs="?", help="build spec (.yaml, .yml or .toml); default: the "
                   "built-in one (iCub and Barrett on the paper's cylinder, 42 starts, "
                   "2 μ × 2 weights, into ./graspdb-build)")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes (default: the number of CPUs); with "
                        "--scheduler local-dask, the LocalCluster's workers")
    p.add_argument("--scheduler", metavar="ADDR|local-dask",
                   help="run on Dask: a scheduler address (tcp://host:port) or local-dask "
                        "(a LocalCluster); default: a local process pool")
    p.add_argument("--dask-ca", metavar="PEM", help="with a tls:// --scheduler: the CA of the "
                   "cluster's certificates (with --dask-cert and --dask-key; default: Dask's "
                   "own config, distributed.comm.tls)")
    p.add_argument("--dask-cert", metavar="PEM", help="this client's certificate for Dask")
    p.add_argument("--dask-key", metavar="PEM", help="the private key of --dask-cert")
    p.add_argument("--output", type=Path, help="output folder (default: the spec's `output`)")
    p.add_argument("--force", action="store_true",
                   help="rebuild every library, even those up to date")
    p.add_argument("--quiet", action="store_true", help="no progress bars or per-library "
                   "lines (the summary and errors are still printed)")
    p.set_defaults(func=_cmd_build)


def _cmd_build(args: argparse.Namespace) -> int:
    from graspdb.builder.build import build
    from graspdb.builder.spec import default_spec, load_spec

    spec = load_spec(args.spec) if args.spec else default_spec()
    tls_files = (args.dask_ca, args.dask_cert, args.dask_key)
    security = None
    if any(tls_files):
        from graspdb.builder.executor import DaskTls
        from graspdb.errors import InvalidValueError

        if not all(tls_files) or args.scheduler in (None, "local-dask"):
            raise InvalidValueError("--dask-ca/--dask-cert/--dask-key", tls_files, "all three, "
                                    "with --scheduler tls://host:port")
        security = DaskTls(*tls_files)
    report = build(spec, args.output, args.workers, args.scheduler, args.force, args.quiet,
                   dask_security=security)
    n = len(report.libraries)
    print(f"graspdb build {spec.name}: {n} librar{'y' if n == 1 else 'ies'} in {report.output}, "
          f"{report.wall_s:.1f} s ({report.backend})")
    print(report.table())
    for o in report.libraries:
        if o.error or o.density.startswith("no density"):
            print(f"  {o.name}: {o.error or o.density}")
    ready = [o for o in report.libraries if o.status != "failed"]
    if ready:
        print("report:" if len(ready) == 1 else "reports:")
        for o in ready:
            out = Path(report.output) / "report" / o.name
            print(f"  graspdb report {shlex.quote(_short(o.path))} --out "
                  f"{shlex.quote(_short(str(out)))}")
    if not report.ok:
        bad = sum(o.status == "failed" for o in report.libraries)
        print(f"graspdb build: {bad} of {n} librar{'y' if n == 1 else 'ies'} failed",
              file=sys.stderr)
        return 1
    return 0


def _short(path: str) -> str:
    """``path`` relative to the current directory when it is below it."""
    p = Path(path)
    try:
        return str(p.relative_to(Path.cwd()))
    except ValueError:
        return str(p)
