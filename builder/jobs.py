"""A build spec expanded into libraries (one per hand × object) and their work units.

A work unit is one start of one library taken through all of that library's (μ, weight)
cells by ``sweep_cells`` (easiest first; with continuation each cell starts from the last
verified grasp of this start): the scheme that gives the repo's best yields (README,
"Measured"). Each trial has a stable key, ``mu=<μ>|w=<weight N>|start=<paper start index>``
with Python's shortest round-trip repr of the floats, so a resumed build recognises what a
killed one recorded.

Whether a library on disk is current is decided by its input hashes (sha256): the hand (the
description and sidecar files, or a built-in's to_dict JSON, and the resolved model in both
cases), the object (the cloud/mesh/model file's bytes, or the surface's to_dict JSON) and
``spec``, the part of the spec that affects the library, paths left out (their files'
contents are hashed instead, so moving the files around rebuilds nothing).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from graspdb.builder.iterate_watch import Stall
from graspdb.builder.program import ProgramOptions, TrialParams
from graspdb.builder.spec import SCHEMA, STANDARD_GRAVITY, BuildSpec, HandEntry, ObjectEntry
from graspdb.builder.facing_starts import facing_starts
from graspdb.builder.starts import Start, paper_starts
from graspdb.builder.strength_bound import AxisLoadBound, refused
from graspdb.hands.model import HandModel
from graspdb.objects.base import ImplicitSurface

GRAVITY = (0.0, 0.0, -1.0)  # object frame, as in the paper


def trial_key(mu: float, weight: float, start_index: int) -> str:
    return f"mu={float(mu)!r}|w={float(weight)!r}|start={int(start_index)}"


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _sha_json(doc) -> str:
    return _sha(json.dumps(doc, sort_keys=True, separators=(",", ":")).encode())


@dataclass(frozen=True)
class LibraryJob:
    """One library to build: ``<hand>_<object>.h5`` in the output folder."""

    name: str
    hand: HandEntry
    obj: ObjectEntry
    spec: BuildSpec

    def path(self, output: Path) -> Path:
        return Path(output) / f"{self.name}.h5"


def expand(spec: BuildSpec) -> list[LibraryJob]:
    """Every (hand, object) pair, hands first, in the spec's order."""
    return [LibraryJob(f"{h.label}_{o.label}", h, o, spec)
            for h in spec.hands for o in spec.objects]


def resolve_hand(entry: HandEntry) -> HandModel:
    from graspdb.hands.registry import resolve_hand as resolve

    return resolve(entry.builtin, entry.file, entry.sidecar)


@dataclass(frozen=True, eq=False)
class ResolvedObject:
    surface: ImplicitSurface
    truth_mesh: object = None  # trimesh.Trimesh in the object frame when the file is a mesh
    file_to_object: np.ndarray | None = None  # (4, 4) p_object = T @ p_file, for a file
    # m, object frame: where the weight acts (objects/mass.py), and where that came from
    centre_of_mass: tuple[float, float, float] = (0.0, 0.0, 0.0)
    centre_of_mass_source: str = "the object frame's origin (the model's centre)"


def resolve_object(entry: ObjectEntry) -> ResolvedObject:
    """The object's surface (a GP is fitted here, for file objects) and its mesh truth."""
    from graspdb.objects.mass import object_centre_of_mass
    from graspdb.objects.models import resolve_surface

    surface, loaded = resolve_surface(
        builtin=entry.builtin, superquadric=entry.superquadric, model=entry.model,
        file=entry.file, scale=entry.scale, viewpoint=entry.viewpoint, surface=entry.surface,
        name=entry.label if entry.kind in ("file", "superquadric") else None)
    com, source = object_centre_of_mass(loaded)
    com = tuple(map(float, com))
    if loaded is None:
        return ResolvedObject(surface, centre_of_mass=com, centre_of_mass_source=source)
    return ResolvedObject(surface, loaded.mesh, loaded.file_to_object, com, source)


def weights_N(spec: BuildSpec, hand: HandModel, obj: ObjectEntry | None = None
              ) -> tuple[float, ...]:
    """The weights (N) of a library's cells: the object's own (its mass × g) where the spec
    gives it one, else the spec's weights, or its ratios of the hand's fingertip force."""
    if obj is not None and obj.mass is not None:
        return (float(obj.mass * STANDARD_GRAVITY),)
    if spec.weights is not None:
        return tuple(float(w) for w in spec.weights)
    return tuple(float(hand.weight_for_ratio(r)) for r in spec.weight_ratios)


def library_spec(job: LibraryJob, hand: HandModel) -> dict:
    """The per-library spec stored as the library's ``spec_json``."""
    s = job.spec
    h, o = job.hand, job.obj
    hand_doc = {"name": h.label, **({"builtin": h.builtin} if h.builtin else
                                    {"file": str(h.file), "sidecar": str(h.sidecar)})}
    obj_doc = {"name": o.label, "kind": o.kind}
    if o.mass is not None:  # only when given: the libraries built without one keep their hashes
        obj_doc["mass_kg"] = o.mass
    if o.kind == "file":
        # the weight acts at the volume's centre of mass (objects/mass.py), no longer at the
        # points' centroid: a new input, so that no library planned the old way is resumed
        obj_doc["weight_at"] = "centre_of_mass"
    if o.kind == "builtin":
        obj_doc["builtin"] = o.builtin
    elif o.kind == "superquadric":
        obj_doc["superquadric"] = list(o.superquadric)
    elif o.kind == "model":
        obj_doc["model"] = str(o.model)
    else:
        obj_doc.update(file=str(o.file), scale=o.scale,
                       viewpoint=None if o.viewpoint is None else list(o.viewpoint),
                       surface=o.surface)
    return {"schema": SCHEMA, "build": s.name, "library": job.name, "hand": hand_doc,
            "object": obj_doc, "mu": list(s.mu),
            "weights": None if s.weights is None else list(s.weights),
            "weight_ratios": None if s.weight_ratios is None else list(s.weight_ratios),
            "weights_N": list(weights_N(s, hand, o)), "gravity": list(GRAVITY),
            "starts": {"scheme": s.starts.scheme, "count": s.starts.count,
                       "standoff_m": s.starts.standoff},
            "solver": {"max_iter": s.solver.program.max_iter,
                       "continuation": s.solver.continuation,
                       "retry_cold": retry_cold_for(job),
                       # only when on: the libraries of before keep their hashes
                       **({"skip_dominated": True} if skip_dominated_for(job) else {}),
                       "compile": "auto" if s.solver.compile is None else s.solver.compile,
                       "hessian": s.solver.program.hessian or "auto",
                       "presolve_smoothing": s.solver.program.presolve_sigma,
                       # only for a library with a weight-0 cell, the one it changes: the
                       # others keep their hashes
                       **({"presolve_unloaded": s.solver.program.presolve_unloaded}
                          if 0.0 in weights_N(s, hand, o) else {}),
                       "presolve_max_iter": s.solver.program.presolve_max_iter,
                       "stall": s.solver.program.stall if not isinstance(
                           s.solver.program.stall, Stall) else
                       s.solver.program.stall.to_doc(),
                       # only where the program's Hessian is limited-memory (a grid or a GP):
                       # the superquadrics' libraries keep their hashes, their solves are the
                       # same
                       **({"lbfgs_system": s.solver.program.lbfgs_system}
                          if limited_memory(job) else {})},
            "margins": margins_for(job).to_dict(),
            "trial_key": "mu=<mu>|w=<weight N>|start=<paper start index>",
            # only when there are some: the libraries of before keep their hashes
            **({"refused_cells": [r.to_doc() for r in cut]}
               if (cut := refused_cells(job, hand)) else {})}


def limited_memory(job: LibraryJob) -> bool:
    """Whether ``job``'s program takes IPOPT's limited-memory Hessian: the spec says so, or
    it leaves the choice to the surface, which is a grid or a GP (a file's, or a saved
    model of that kind; builtins and superquadrics take the exact one)."""
    h = job.spec.solver.program.hessian
    if h is not None:
        return h == "limited-memory"
    if job.obj.kind == "model":
        try:
            kind = json.loads(job.obj.model.read_text()).get("kind")
        except (OSError, ValueError, AttributeError):
            return True  # unreadable: the build refuses it when it loads the model
        return kind != "superquadric"
    return job.obj.kind == "file"


def refused_cells(job: LibraryJob, hand: HandModel) -> tuple[AxisLoadBound, ...]:
    """The (μ, weight) cells no grasp of ``hand`` can meet (builder/strength_bound.py): a
    build records them in the library's spec and solves none of their trials."""
    from graspdb.builder.verify import Tolerances

    margins = margins_for(job)
    tol = Tolerances(margins=margins)
    cells = (refused(len(hand.contacts), hand.max_contact_force, float(m), w, margins, tol)
             for m in job.spec.mu for w in weights_N(job.spec, hand, job.obj))
    return tuple(c for c in cells if c is not None)


def input_hashes(job: LibraryJob, hand: HandModel) -> dict[str, str]:
    """name → sha256 of every input that shapes the library (no object fit needed)."""
    out = {"hand_model": _sha_json(hand.to_dict())}
    if job.hand.builtin is None:
        out["hand_file"] = _sha(job.hand.file.read_bytes())
        out["hand_sidecar"] = _sha(job.hand.sidecar.read_bytes())
    o = job.obj
    if o.kind in ("file", "model"):
        out["object_file"] = _sha(Path(o.file or o.model).read_bytes())
    else:
        out["object_model"] = _sha_json(resolve_object(o).surface.to_dict())
    section = library_spec(job, hand)
    for k in ("build", "library"):
        section.pop(k)
    section["hand"] = {k: v for k, v in section["hand"].items() if k not in ("file", "sidecar")}
    section["object"] = {k: v for k, v in section["object"].items() if k not in ("file", "model")}
    out["spec"] = _sha_json(section)
    return out


@dataclass(frozen=True, eq=False)
class LibraryTask:
    """What a worker needs for any unit of one library (picklable, no paths: a remote
    worker needs none of the spec's files). ``ident`` keys the worker's per-process cache."""

    library: str
    ident: str
    hand: dict  # HandModel.to_dict()
    surface: dict  # ImplicitSurface.to_dict()
    truth: tuple | None  # (vertices (V, 3), faces (T, 3)) of the mesh truth, or None
    options: ProgramOptions
    trials: tuple[TrialParams, ...]
    continuation: bool
    retry_cold: bool
    geometry: object = None  # hands.real_geometry.HandGeometry: the verifier's real hand
    skip_dominated: bool = False  # builder/synth.sweep_cells


def margins_for(job: LibraryJob):
    """The margins a library is planned and checked with: the spec's, with the hand entry's
    own ``all_loads`` and ``friction_margin`` where it gives them; where neither the entry
    nor the spec's ``margins`` names one of those, the hand sidecar's (``friction_margin``:
    how far that hand's model is from its real contacts; ``all_loads``: whether its grasps
    must hold the weight along every axis); and without the link clearance for a built-in
    that has no description file (Margins.for_hand; from the hand's name, so the stored
    spec does not depend on this machine's shared data)."""
    from graspdb.hands.real_geometry import NOT_DESCRIBED
    from graspdb.hands.sidecar import sidecar_margins

    h = job.hand
    described = h.builtin is None or h.builtin not in NOT_DESCRIBED
    m = job.spec.margins.for_hand(described)
    own = {"friction": h.friction_margin, "all_loads": h.all_loads}
    side = dict(zip(own, sidecar_margins(h.sidecar)))
    changes = {}
    for key, value in own.items():  # the entry's, else the sidecar's unless the spec names it
        if value is None and key not in job.spec.margins_named:
            value = side[key]
        if value is not None:
            changes[key] = value
    return dataclasses.replace(m, **changes)


def retry_cold_for(job: LibraryJob) -> bool:
    """Whether a failed warm solve of this library is retried from the start pose: the hand
    entry's own ``retry_cold``, else the spec's ``solver.retry_cold``."""
    own = job.hand.retry_cold
    return job.spec.solver.retry_cold if own is None else own


def skip_dominated_for(job: LibraryJob) -> bool:
    """Whether a start skips the cells harder than one it failed (builder/synth.sweep_cells):
    the hand entry's own ``skip_dominated``, else the spec's ``solver.skip_dominated``."""
    own = job.hand.skip_dominated
    return job.spec.solver.skip_dominated if own is None else own


def hand_geometry_for(entry: HandEntry, hand: HandModel):
    """The real geometry the verifier checks a library's grasps with (None for a built-in
    without a description file, the iCub)."""
    from graspdb.hands.real_geometry import SharedDataError, hand_geometry

    if entry.builtin is None:
        return hand_geometry(hand, entry.file)
    try:
        return hand_geometry(hand)
    except SharedDataError as exc:  # a machine without the shared data: say what is lost
        import warnings

        warnings.warn(f"{entry.label}: grasps verified without the real hand geometry ({exc})",
                      stacklevel=2)
        return None


@dataclass(frozen=True, eq=False)
class WorkUnit:
    task: LibraryTask
    start: Start
    keys: tuple[str, ...]  # one per task.trials entry


def make_task(job: LibraryJob, hand: HandModel, obj: ResolvedObject,
              hashes: dict[str, str]) -> LibraryTask:
    s = job.spec.solver
    # the GP program stays in the VM (its C would be ≈ 100 MB); the grid program is small
    compiled = (obj.surface.kind in ("superquadric", "sdf_grid") if s.compile is None
                else s.compile)
    cut = {(c.mu, c.weight) for c in refused_cells(job, hand)}
    trials = tuple(TrialParams(mu=float(m), weight=w, gravity=GRAVITY,
                               centre_of_mass=tuple(obj.centre_of_mass))
                   for m in job.spec.mu for w in weights_N(job.spec, hand, job.obj)
                   if (float(m), w) not in cut)
    truth = None
    if obj.truth_mesh is not None:
        truth = (np.asarray(obj.truth_mesh.vertices, float),
                 np.asarray(obj.truth_mesh.faces, np.int64))
    return LibraryTask(
        library=job.name, ident=f"{job.name}:{_sha_json(hashes)[:16]}", hand=hand.to_dict(),
        surface=obj.surface.to_dict(), truth=truth,
        options=dataclasses.replace(s.program, compile=compiled, margins=margins_for(job)),
        trials=trials, continuation=s.continuation, retry_cold=retry_cold_for(job),
        geometry=hand_geometry_for(job.hand, hand), skip_dominated=skip_dominated_for(job))


def starts_for(job: LibraryJob, hand: HandModel, surface: ImplicitSurface) -> list[Start]:
    st = job.spec.starts
    if st.scheme == "facing":
        return facing_starts(surface, st.standoff, palm_normal=hand.palm_normal, n=st.count)
    return paper_starts(surface.bounding_radius, st.standoff, palm_normal=hand.palm_normal,
                        n=st.count)


def work_units(task: LibraryTask, starts: list[Start], completed: set[str]) -> list[WorkUnit]:
    """One unit per start with a trial not yet in ``completed`` (a unit killed half-way is
    rerun whole: continuation needs its chain; the writer skips the recorded keys)."""
    units = []
    for s in starts:
        keys = tuple(trial_key(t.mu, t.weight, s.index) for t in task.trials)
        if not completed.issuperset(keys):
            units.append(WorkUnit(task, s, keys))
    return units
