"""``graspdb report``: a grasp library as pictures and one self-contained HTML page.

From one library file it writes into a folder: ``gallery.png`` (one grasp per cluster, its
representative; without /clusters the lowest-Σ|τ| grasps, and the page says so),
``yield_vs_mu.png`` (paper Figs. 10, 15), ``quality.png`` (per-cluster columns, paper
Tables 2–3; only with /clusters), ``solve_times.png``, ``physics_failures.png`` (grasps
that let go in the MuJoCo hold test; only with a fresh /physics, see builder.report_physics)
and ``index.html`` tying them together. Several libraries get a subfolder each and an index linking them.
"""

from __future__ import annotations

import json
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import h5py
import numpy as np

import graspdb
from graspdb.builder import report_figures as figs
from graspdb.builder.report_html import esc, html_page, html_table, kv_table
from graspdb.builder.report_physics import physics_section, read_physics
from graspdb.builder.grasp_render import surface_mesh
from graspdb.databases import GraspLibrary
from graspdb.databases.records import NOT_ATTEMPTED
from graspdb.errors import GraspdbError

MAX_PANELS = 40  # gallery panels at most (one per cluster)
BEST_WITHOUT_CLUSTERS = 6
TOP_GRASPS = 10
#: written only when there is something to show
CONDITIONAL = ("quality.png", "physics_failures.png")
#: the paper's per-cluster figures first (Tables 2-3), any other stored column after them
PREFERRED = ("size", "mean_torque_objective", "min_torque_objective",
             "representative_torque_objective", "normalised_quality",
             "mean_normalised_objective", "mean_epsilon")


class ReportError(GraspdbError):
    """The report cannot be written (e.g. the output folder is a file)."""


@dataclass(frozen=True)
class ReportResult:
    """What one library's report wrote."""

    library: Path
    out_dir: Path
    index_html: Path
    files: tuple[Path, ...]  # every file written, index.html included
    hand: str
    object: str
    n_trials: int
    n_grasps: int
    n_clusters: int | None  # None: the library has no /clusters
    gallery_panels: int
    seconds: float
    hold_rate_designed: float | None = None  # None: no fresh /physics in the library


@dataclass(frozen=True)
class MultiReport:
    """Reports of several libraries, one subfolder each, and the index linking them."""

    index_html: Path
    reports: tuple[ReportResult, ...]


# --- one library -----------------------------------------------------------------------------
def _cluster_rows(lib: GraspLibrary, G, c):
    """Quality table: the stored /clusters columns, then figures computed from /grasps."""
    units = {}
    with h5py.File(lib.path, "r") as f:  # a library file is always complete and closed
        for k in c.columns:
            units[k] = str(f["clusters"][k].attrs.get("units", ""))
    stored = _ordered(c.columns)
    headers = (["cluster", "representative"] + [f"{k} ({units[k]})" if units[k] else k
                                                 for k in stored]
               + ["grasps (labels)", "Σ|τ| mean (N·m)", "Σ|τ| min (N·m)", "ε mean",
                  "representative Σ|τ| (N·m)", "representative ε"])
    labels = np.asarray(c.labels)
    rows = []
    for k, rep in enumerate(c.representative):
        sel = np.flatnonzero(labels == k)
        tau, eps = G.torque_objective[sel], G.epsilon[sel]
        rows.append([k, int(rep)] + [c.columns[n][k] for n in stored]
                    + [len(sel), float(tau.mean()) if len(sel) else float("nan"),
                       float(tau.min()) if len(sel) else float("nan"),
                       float(np.nanmean(eps)) if len(sel) else float("nan"),
                       float(G.torque_objective[rep]), float(G.epsilon[rep])])
    return headers, rows


def _ordered(columns) -> list[str]:
    return sorted(columns, key=lambda k: (PREFERRED.index(k) if k in PREFERRED
                                          else len(PREFERRED), k))


def _quality_columns(G, c) -> dict:
    """What quality.png shows: the stored columns, and ε per cluster when none is stored."""
    cols = {k: c.columns[k] for k in _ordered(c.columns)}
    if not any("epsilon" in k for k in cols):
        labels = np.asarray(c.labels)
        cols["mean ε (from /grasps)"] = np.array(
            [np.nanmean(G.epsilon[labels == k]) if (labels == k).any() else np.nan
             for k in range(len(c))])
    return cols


def _panels(G, c) -> tuple[list[figs.Panel], str]:
    """Gallery panels and a note for the page ('' when there is nothing to say)."""
    if c is not None:
        labels = np.asarray(c.labels)
        size = c.columns.get("size")
        panels = []
        for k, rep in enumerate(c.representative[:MAX_PANELS]):
            n = int(size[k]) if size is not None else int((labels == k).sum())
            panels.append(figs.Panel(int(rep), f"cluster {k} · {n} grasps\nΣ|τ| "
                                               f"{G.torque_objective[rep]:.3g} N·m · ε "
                                               f"{G.epsilon[rep]:.3g}"))
        note = (f"Showing the first {MAX_PANELS} of {len(c)} clusters." if len(c) > MAX_PANELS
                else "")
        return panels, note
    order = np.argsort(G.torque_objective, kind="stable")[:BEST_WITHOUT_CLUSTERS]
    panels = [figs.Panel(int(i), f"grasp {i} (trial {G.trial[i]})\nΣ|τ| "
                                 f"{G.torque_objective[i]:.3g} N·m · ε {G.epsilon[i]:.3g}")
              for i in order]
    return panels, (f"This library has no /clusters (not clustered yet): the gallery shows the "
                    f"{len(panels)} grasps of lowest torque objective Σ|τ| instead of one "
                    f"representative per cluster.")


def write_report(library, out_dir) -> ReportResult:
    """Write the report of the library file ``library`` into folder ``out_dir``."""
    t0 = time.perf_counter()
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ReportError(f"{out} is a file; valid: a folder (made if missing) for the report")
    with GraspLibrary.open(library, "r") as lib:  # LibraryError (a GraspdbError) if unusable
        out.mkdir(parents=True, exist_ok=True)
        s, attrs, spec, hashes = lib.summary(), lib.attrs(), lib.spec(), lib.input_hashes()
        T, G = lib.trials(), lib.grasps()
        hand, surface = lib.hand_model(), lib.surface()
        c = lib.clusters() if s["n_clusters"] is not None else None
        qual = _cluster_rows(lib, G, c) if c is not None else None
        phys = read_physics(lib)
    name = f"{s['hand']} on {s['object']}"
    written: dict[str, Path] = {}
    notes = []

    panels, note = _panels(G, c)
    if note:
        notes.append(note)
    if s["state"] != "final":
        notes.append(f"The library's state is {s['state']!r}: its build has not finished (or "
                     "was appended to since), so these figures are of what it holds now.")
    if c is not None and len(c) == 0:
        notes.append("/clusters holds no clusters.")
    if c is not None and c.n_grasps != len(G):
        notes.append(f"The clusters were made of the first {c.n_grasps} grasps; the library now "
                     f"holds {len(G)} (the newer ones are unclustered).")
    heading = (f"{name}: one representative grasp per cluster ({len(c)} clusters)" if c is not None
               else f"{name}: lowest-Σ|τ| grasps (not clustered)")
    tris = surface_mesh(surface)
    n_panels = figs.gallery(out / "gallery.png", panels, G, hand, tris,
                            surface.bounding_radius, heading)
    written["gallery"] = out / "gallery.png"

    per_finger = len(hand.contacts) * hand.max_contact_force
    figs.yield_vs_mu(out / "yield_vs_mu.png", T.mu, T.weight, T.verified,
                     lambda w: w / per_finger, f"{name}: verified grasps against μ")
    written["yield"] = out / "yield_vs_mu.png"
    if qual is not None and len(c):
        figs.quality_bars(out / "quality.png", list(range(len(c))), _quality_columns(G, c),
                          f"{name}: per-cluster quality (/clusters columns)")
        written["quality"] = out / "quality.png"
    solved = T.status != NOT_ATTEMPTED  # a trial not attempted has no solve time
    figs.solve_times(out / "solve_times.png", T.solve_time_s[solved], T.verified[solved],
                     f"{name}: IPOPT solve time per trial")
    written["solve_times"] = out / "solve_times.png"
    physics_html, fail_png = physics_section(Path(library), phys, G, hand, tris,
                                             surface.bounding_radius, out, name)
    if fail_png is not None:
        written["physics_failures"] = fail_png
    for stale in CONDITIONAL:  # an earlier report's image this library no longer has
        if out / stale not in written.values():
            (out / stale).unlink(missing_ok=True)

    body = _body(Path(library), s, attrs, spec, hashes, T, G, c, qual, notes, written, out,
                 physics_html)
    seconds = time.perf_counter() - t0
    body += (f"<p><small>Written {esc(datetime.now(timezone.utc).isoformat(timespec='seconds'))}"
             f" by graspdb {esc(graspdb.__version__)} in {seconds:.1f} s.</small></p>")
    index = out / "index.html"
    index.write_text(html_page(f"grasp library {name}", body), encoding="utf-8")
    return ReportResult(Path(library), out, index, tuple(written.values()) + (index,),
                        s["hand"], s["object"], s["n_trials"], s["n_grasps"],
                        None if c is None else len(c), n_panels, seconds,
                        None if phys.reason or not len(phys.held)
                        else float(phys.held[:, 0].mean()))


def _body(path, s, attrs, spec, hashes, T, G, c, qual, notes, written, out,
          physics_html: str) -> str:
    n, v = s["n_trials"], s["n_grasps"]
    rel = {k: p.relative_to(out).as_posix() for k, p in written.items()}
    parts = [f"<h1>Grasp library: {esc(s['hand'])} on {esc(s['object'])}</h1>"]
    parts += [f'<p class=note>{esc(x)}</p>' for x in notes]
    # the cells the build left out, and why (builder/strength_bound.py)
    parts += [f"<p class=note>not solved: {esc(c.get('reason', ''))}</p>"
              for c in spec.get("refused_cells", [])]
    parts.append(kv_table([
        ("file", path.name), ("hand", s["hand"]), ("object", f"{s['object']} ({s['object_kind']})"),
        ("schema", s["schema"]), ("state", s["state"]),
        ("software version", s["software_version"]), ("created (UTC)", s["created_utc"]),
        ("modified (UTC)", s["modified_utc"]), ("library id", attrs.get("library_id", "")),
        ("trials", n), ("not attempted (skip_dominated)", s["n_not_attempted"]),
        ("solver converged", int(T.success.sum())), ("verified grasps", v),
        ("verified", f"{100 * v / n:.1f} %" if n else "–"),
        ("median solve time", f"{s['solve_time_s_median'] * 1e3:.1f} ms"
         if s["solve_time_s_median"] is not None else "–"),
        ("clusters", "none (not clustered)" if s["n_clusters"] is None else s["n_clusters"]),
        ("other groups", ", ".join("/" + g for g in s["groups"]) or "–")]))
    parts.append("<details><summary>build spec (JSON)</summary><pre>"
                 f"{esc(json.dumps(spec, indent=2, sort_keys=True))}</pre></details>")
    parts.append("<details><summary>input hashes (sha256)</summary>"
                 + html_table(["input", "sha256"], sorted(hashes.items())) + "</details>")
    if c is not None:
        parts.append("<details><summary>clustering method</summary><pre>"
                     f"{esc(json.dumps(c.method, indent=2, sort_keys=True))}</pre></details>")

    parts.append("<h2>Gallery</h2>")
    parts.append(f'<img src="{esc(rel["gallery"])}" alt="gallery of grasps">')

    parts.append("<h2>Verified grasps against μ</h2>")
    parts.append(f'<img src="{esc(rel["yield"])}" alt="verified grasps against friction">')
    parts.append("<details><summary>per (μ, weight) cell</summary>" + html_table(
        ["μ", "weight (N)", "trials", "verified"],
        [(x["mu"], x["weight_N"], x["trials"], x["verified"]) for x in s["cells"]]) + "</details>")

    parts.append(physics_html)
    parts.append("<h2>Quality per cluster</h2>")
    if qual is None:
        parts.append("<p>No /clusters in this library.</p>")
    else:
        parts.append("<p>Stored columns of /clusters first, then figures computed here from "
                     "the /grasps rows of each cluster.</p>" + html_table(*qual, cls="quality"))
        if "quality" in rel:
            parts.append(f'<img src="{esc(rel["quality"])}" alt="per-cluster quality">')

    parts.append("<h2>Top grasps (lowest torque objective Σ|τ|)</h2>")
    top = np.argsort(G.torque_objective, kind="stable")[:TOP_GRASPS]
    parts.append(html_table(
        ["grasp", "trial", "cluster", "μ", "weight (N)", "Σ|τ| (N·m)", "Σ(τ/τmax)²", "ε",
         "palm position (m)", "palm quaternion xyzw"],
        [(int(i), int(G.trial[i]), int(G.cluster[i]), G.mu[i], G.weight[i],
          G.torque_objective[i], G.normalised_objective[i], G.epsilon[i],
          np.round(G.palm_position[i], 4), np.round(G.palm_quaternion_xyzw[i], 4)) for i in top]))

    parts.append("<h2>Solve times</h2>")
    parts.append(f'<img src="{esc(rel["solve_times"])}" alt="solve time histogram">')
    parts.append("<h2>Why trials were rejected</h2>")
    parts.append("<p>Failed verifier checks, counted over all trials (a trial can fail several):"
                 "</p>" + html_table(["check", "trials"], list(s["failed_checks"].items()))
                 if s["failed_checks"] else "<p>No trial failed a check.</p>")
    status = Counter(T.status.tolist())
    parts.append("<p>IPOPT status:</p>" + html_table(["status", "trials"], status.most_common()))
    if any(str(k).startswith("User_Requested_Stop") for k in status):
        # the only user stop of a trial's own solve is the stall rule (the first stage's
        # cap ends the first stage, whose status is not the trial's)
        parts.append("<p>User_Requested_Stop: stopped by the stall rule, never within its "
                     "violation of feasible by its iteration (builder/iterate_watch.py, "
                     "<code>solver.stall</code>).</p>")
    return "\n".join(parts)


# --- several libraries -----------------------------------------------------------------------
def write_reports(libraries: Sequence, out_dir) -> MultiReport:
    """One subfolder per library (named after its file) and an index.html linking them.
    Every library is opened first, so a missing or corrupt one fails before anything is
    written."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ReportError(f"{out} is a file; valid: a folder (made if missing) for the report")
    paths = [Path(p) for p in libraries]
    for p in paths:
        GraspLibrary.open(p, "r").close()
    names, used = [], Counter()
    for p in paths:
        used[p.stem] += 1
        names.append(p.stem if used[p.stem] == 1 else f"{p.stem}_{used[p.stem]}")
    reports = tuple(write_report(p, out / n) for p, n in zip(paths, names))
    rows = "".join(
        f'<tr><td><a href="{esc(n)}/index.html">{esc(r.library.name)}</a></td><td>{esc(r.hand)}'
        f"</td><td>{esc(r.object)}</td><td>{r.n_trials}</td><td>{r.n_grasps}</td><td>"
        f"{100 * r.n_grasps / r.n_trials if r.n_trials else 0:.1f} %</td><td>"
        f"{'–' if r.n_clusters is None else r.n_clusters}</td><td>"
        f"{'–' if r.hold_rate_designed is None else f'{100 * r.hold_rate_designed:.0f} %'}"
        "</td></tr>\n"
        for n, r in zip(names, reports))
    body = ("<h1>Grasp libraries</h1><table><thead><tr><th>library</th><th>hand</th>"
            "<th>object</th><th>trials</th><th>verified</th><th>verified %</th>"
            "<th>clusters</th><th>held in physics (designed)</th></tr></thead><tbody>\n"
            f"{rows}</tbody></table>")
    out.mkdir(parents=True, exist_ok=True)
    index = out / "index.html"
    index.write_text(html_page("grasp libraries", body), encoding="utf-8")
    return MultiReport(index, reports)
