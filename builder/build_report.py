"""What ``graspdb build`` reports: one row per library, the table printed at the end, and
``<output>/build-summary.json`` (the same as JSON, for a nightly job's monitoring)."""

from __future__ import annotations

import math

from dataclasses import asdict, dataclass, field

STATUSES = ("up-to-date", "built", "resumed", "failed")


@dataclass
class LibraryOutcome:
    name: str
    path: str
    status: str  # one of STATUSES
    trials: int = 0
    verified: int = 0
    # distinct grasps among the verified (builder/copies.py: a start that holds in several
    # cells is stored once per cell, often as the same grasp)
    distinct: int | None = None
    median_solve_s: float | None = None  # per trial, retries included
    wall_s: float = 0.0
    worker_cpu_s: float = 0.0  # CPU time the workers spent on its units
    clusters: int | None = None
    density: str = ""
    error: str | None = None
    # with the spec's validate: the MuJoCo hold rates (builder/physics), or why there are none
    hold_designed: float | None = None
    hold_all_axes: float | None = None
    validation: str = ""
    # the (μ, weight) cells no grasp of the hand can meet, not solved (builder/strength_bound)
    refused_cells: list = field(default_factory=list)
    not_attempted: int = 0  # trials a start skipped (solver skip_dominated), in ``trials``

    @property
    def yield_pct(self) -> float | None:
        return 100.0 * self.verified / self.trials if self.trials else None


@dataclass
class BuildReport:
    spec: str
    output: str
    backend: str
    wall_s: float
    libraries: list[LibraryOutcome] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(o.status != "failed" for o in self.libraries)

    def to_dict(self) -> dict:
        """JSON-able, and strict JSON: a figure that does not exist is null, never NaN."""
        def plain(v):
            return None if isinstance(v, float) and not math.isfinite(v) else v

        return {"spec": self.spec, "output": self.output, "backend": self.backend,
                "wall_s": self.wall_s, "ok": self.ok,
                "libraries": [{k: plain(v) for k, v in {**asdict(o),
                                                        "yield_pct": o.yield_pct}.items()}
                              for o in self.libraries]}

    def table(self) -> str:
        held = any(o.validation for o in self.libraries)
        head = (f"{'library':24s} {'status':10s} {'trials':>7s} {'verified':>8s} "
                f"{'distinct':>8s} {'yield':>7s} {'median solve':>12s} {'wall':>8s} "
                f"{'clusters':>8s}"
                + (f" {'held -z':>7s} {'all 6':>6s}" if held else ""))
        lines = [head, "-" * len(head)]
        for o in self.libraries:
            y = "-" if o.yield_pct is None else f"{o.yield_pct:.1f} %"
            m = "-" if o.median_solve_s is None else f"{o.median_solve_s * 1e3:.0f} ms"
            c = "-" if o.clusters is None else str(o.clusters)
            d = "-" if o.distinct is None else str(o.distinct)
            row = (f"{o.name:24s} {o.status:10s} {o.trials:7d} {o.verified:8d} {d:>8s} "
                   f"{y:>7s} {m:>12s} {o.wall_s:7.1f}s {c:>8s}")
            if held:
                h = [("-" if v is None else f"{100 * v:.0f} %")
                     for v in (o.hold_designed, o.hold_all_axes)]
                row += f" {h[0]:>7s} {h[1]:>6s}"
            lines.append(row)
        notes = [f"{o.name}: {o.validation}" for o in self.libraries
                 if o.validation and o.hold_designed is None]
        notes += [f"{o.name}: not solved: {c['reason']}" for o in self.libraries
                  for c in o.refused_cells]
        notes += [f"{o.name}: {o.not_attempted} of {o.trials} trials not attempted (a start "
                  "had failed a cell at least as easy: solver skip_dominated)"
                  for o in self.libraries if o.not_attempted]
        return "\n".join(lines + notes)
