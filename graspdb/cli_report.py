"""``graspdb report LIB [LIB ...] --out DIR``: a grasp library as images and an HTML page."""

from __future__ import annotations


def add_report_parser(sub) -> None:
    p = sub.add_parser("report", help="write a grasp library's report: gallery, yield, quality "
                                      "and solve-time plots, tied together by index.html")
    p.add_argument("libraries", nargs="+", metavar="LIB", help="grasp library file(s) (.h5)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="folder to write (made if missing); several libraries get a subfolder "
                        "each, named after the file, and an index.html linking them")
    p.set_defaults(func=_cmd_report)


def _cmd_report(args) -> int:
    from graspdb.builder.report import write_report, write_reports

    if len(args.libraries) == 1:
        r = write_report(args.libraries[0], args.out)
        clusters = "not clustered" if r.n_clusters is None else f"{r.n_clusters} clusters"
        print(f"{r.library}: {r.hand} on {r.object}, {r.n_trials} trials, {r.n_grasps} verified, "
              f"{clusters}; {len(r.files)} files in {r.seconds:.1f} s")
        print(f"report: {r.index_html}")
        return 0
    m = write_reports(args.libraries, args.out)
    for r in m.reports:
        print(f"{r.library}: {r.hand} on {r.object}, {r.n_trials} trials, {r.n_grasps} verified "
              f"-> {r.index_html}")
    print(f"report: {m.index_html}")
    return 0
