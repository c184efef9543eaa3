"""The report's physics section: hold rates of a library's /physics (``graspdb validate``)
per (μ, weight) cell and per load direction, and a gallery of the grasps that let go.

Read straight from the group, not through builder.physics, so a report never imports
MuJoCo. A library without /physics, or with one written for another number of grasps
(stale: grasps were appended since), gets a sentence saying so and how to fix it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from graspdb.builder import report_figures as figs
from graspdb.builder.report_html import esc, html_table, kv_table
from graspdb.databases import GraspLibrary
from graspdb.errors import GraspdbError

GROUP = "physics"
MAX_FAILURES = 10  # gallery panels of grasps that did not hold
DEEP = (0.001, 0.002)  # m: initial penetrations counted in the table


@dataclass(frozen=True)
class PhysicsSummary:
    """What the section shows; ``reason`` is set (and nothing else) when there is nothing."""

    reason: str = ""
    directions: tuple[str, ...] = ()
    held: np.ndarray | None = None  # (n, D) bool, column 0 the designed direction
    displacement: np.ndarray | None = None  # (n, D) m
    rotation: np.ndarray | None = None  # (n, D) rad
    initial_penetration: np.ndarray | None = None  # (n,) m
    setup: dict | None = None


def read_physics(lib: GraspLibrary) -> PhysicsSummary:
    """The library's /physics, or a summary whose ``reason`` says why there is none."""
    try:
        arrays, attrs = lib.read_group(GROUP)
    except GraspdbError:
        return PhysicsSummary(reason="This library has no /physics: its grasps were not "
                                     f"simulated. Run `graspdb validate {lib.path.name}` (or "
                                     "build with `validate: true`) to add hold rates.")
    n = lib.n_grasps
    if int(attrs.get("n_grasps", -1)) != n:
        return PhysicsSummary(reason=f"/physics was written for {attrs.get('n_grasps')} grasps "
                                     f"and the library now holds {n}: it is stale. Run "
                                     f"`graspdb validate {lib.path.name}` again.")
    try:
        setup = json.loads(str(attrs.get("setup_json", "{}")))
    except json.JSONDecodeError:
        setup = {}
    return PhysicsSummary("", tuple(str(d) for d in attrs["directions"]),
                          np.asarray(arrays["held"], bool), arrays["displacement_m"],
                          arrays["rotation_rad"], arrays["initial_penetration_m"], setup)


def cell_rows(p: PhysicsSummary, G) -> list[tuple]:
    """Per (μ, weight) cell: grasps, hold rate in the designed direction and in all six."""
    rows = []
    cells = sorted({(float(m), float(w)) for m, w in zip(G.mu, G.weight)})
    for mu, w in cells:
        sel = (G.mu == mu) & (G.weight == w)
        h = p.held[sel]
        rows.append((mu, w, int(sel.sum()), f"{100 * h[:, 0].mean():.0f} %",
                     f"{100 * h[:, 1:].all(axis=1).mean():.0f} %"))
    return rows


def failures(p: PhysicsSummary) -> np.ndarray:
    """Rows that did not hold in the designed direction, those that moved most first; then
    rows that held there but not in every axis direction."""
    designed = np.flatnonzero(~p.held[:, 0])
    designed = designed[np.argsort(-p.displacement[designed, 0], kind="stable")]
    axes = np.flatnonzero(p.held[:, 0] & ~p.held[:, 1:].all(axis=1))
    return np.concatenate([designed, axes]).astype(int)


def _panel(p: PhysicsSummary, i: int) -> figs.Panel:
    lost = [d for d, h in zip(p.directions, p.held[i]) if not h]
    k = int(np.argmax(p.displacement[i]))
    return figs.Panel(i, f"grasp {i}: let go along {', '.join(lost)}\nworst {p.directions[k]}:"
                         f" moved {p.displacement[i, k] * 1e3:.0f} mm, turned "
                         f"{np.degrees(p.rotation[i, k]):.0f}°")


def physics_section(lib_path: Path, p: PhysicsSummary, G, hand, tris, radius: float,
                    out: Path, name: str) -> tuple[str, Path | None]:
    """HTML of the section and the failure gallery written (None when none was drawn)."""
    parts = ["<h2>Physics: do the grasps hold?</h2>"]
    if p.reason:
        return "\n".join(parts + [f"<p class=note>{esc(p.reason)}</p>"]), None
    n = len(p.held)
    if n == 0:
        return "\n".join(parts + ["<p>/physics holds no grasps.</p>"]), None
    pen = p.initial_penetration
    parts.append("<p>MuJoCo hold test of every stored grasp (<code>graspdb validate</code>): the "
                 "hand from its description file, the object a free body at the trial's weight "
                 "and μ, the fingers closing under force control, then gravity along the "
                 "designed direction and each of ±x, ±y, ±z of the object frame.</p>")
    parts.append(kv_table(
        [("grasps simulated", n), ("held, designed direction", f"{100 * p.held[:, 0].mean():.0f} %"),
         ("held, all six axis directions", f"{100 * p.held[:, 1:].all(axis=1).mean():.0f} %")]
        + [(f"held, {d}", f"{100 * p.held[:, j].mean():.0f} %")
           for j, d in enumerate(p.directions)]
        + [("initial penetration median", f"{np.median(pen) * 1e3:.2f} mm")]
        + [(f"initial penetration > {t * 1e3:.0f} mm", f"{100 * np.mean(pen > t):.0f} %")
           for t in DEEP]
        + [("hand file", (p.setup or {}).get("hand_file", "–")),
           ("object mesh", (p.setup or {}).get("object_mesh", "–")),
           ("object pieces", pieces_text(p.setup or {}))]))
    parts.append("<h3>Hold rate per (μ, weight) cell</h3>" + html_table(
        ["μ", "weight (N)", "grasps", "held, designed", "held, all six"], cell_rows(p, G)))
    bad = failures(p)
    if not len(bad):
        parts.append("<p>Every grasp held in every direction: no failures to show.</p>")
        return "\n".join(parts), None
    shown = bad[:MAX_FAILURES]
    png = out / "physics_failures.png"
    figs.gallery(png, [_panel(p, int(i)) for i in shown], G, hand, tris, radius,
                 f"{name}: grasps that let go ({len(bad)} of {n}; {len(shown)} shown)")
    parts.append(f"<h3>Grasps that let go</h3><p>{len(bad)} of {n} grasps failed a direction; "
                 f"the first {len(shown)} are drawn: those that let go in the designed direction "
                 "(largest displacement first), then those that failed only an axis "
                 "direction.</p>")
    parts.append(f'<img src="{esc(png.relative_to(out).as_posix())}" alt="grasps that let go">')
    parts.append(html_table(
        ["grasp", "μ", "weight (N)", "let go along", "worst displacement (mm)",
         "worst rotation (°)", "initial penetration (mm)"],
        [(int(i), G.mu[i], G.weight[i],
          ", ".join(d for d, h in zip(p.directions, p.held[i]) if not h),
          p.displacement[i].max() * 1e3, np.degrees(p.rotation[i].max()), pen[i] * 1e3)
         for i in shown]))
    return "\n".join(parts), png


def pieces_text(setup: dict) -> str:
    """The object's convex pieces in MuJoCo and how far they bulge out of its mesh, from a
    /physics setup (or a validation summary: the same two keys)."""
    ex = setup.get("object_pieces_excess_m")
    if not isinstance(ex, dict):  # a /physics written before the excess was measured
        return str(setup.get("object_pieces", "–"))
    return (f"{setup.get('object_pieces', '?')} convex, their surface up to "
            f"{1e3 * float(ex['max']):.1f} mm outside the mesh (p99 {1e3 * float(ex['p99']):.1f} mm)")
