"""``graspdb build``: every library of a spec, incrementally, resumably, in parallel.

Per library (``<output>/<hand>_<object>.h5``), from what is on disk:

* final, with the same input hashes (builder/jobs.py) → **up to date**, not touched;
* a rebuild of a final library in progress (``NAME.h5.new``, same hashes), or the library
  itself still "building" with the same hashes → **resumed**: ``open(path, "a")`` replays the
  journal a killed run left, the recorded trial keys are skipped, the rest is run;
* no file → built in place (readers see it grow; ``state`` says when it is done);
* final with other hashes (or ``--force``) → **rebuilt** into ``NAME.h5.new``, which replaces
  the old file only once it is final, so a failed rebuild loses nothing;
* still building with other hashes → started again in place (nothing final is lost).

All libraries' units go to one executor (builder/executor.py); results come back as they
complete to this process, the only writer. When a library has all its trials, its grasps are
clustered (builder/clustering.py), its density fitted (builder/density_store.py), and it is
finalised. A library whose preparation or any unit fails is reported failed (it stays
"building": the next run resumes it); the others go on.
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from graspdb.builder.jobs import (LibraryJob, ResolvedObject, expand, input_hashes, library_spec,
                          make_task, refused_cells, resolve_hand, resolve_object, starts_for,
                          work_units)
from graspdb.builder.build_report import BuildReport, LibraryOutcome
from graspdb.builder.spec import BuildSpec
from graspdb.databases.records import NOT_ATTEMPTED
from graspdb.errors import GraspdbError


def _peek(path: Path):
    """(state, input hashes) of a library file; None if absent; "unreadable" if broken."""
    from graspdb.databases import GraspLibrary, LibraryError

    if not path.exists():
        return None
    try:
        with GraspLibrary.open(path) as lib:
            a = lib.attrs()
            return str(a["state"]), json.loads(a["input_hashes_json"])
    except (LibraryError, OSError, KeyError, ValueError):
        return "unreadable"


def _discard(path: Path) -> None:
    """Remove a leftover library (and its journal) unless another process writes it."""
    from graspdb.databases import GraspLibrary, LibraryError

    if path.exists():
        try:
            GraspLibrary.open(path, "a").close()
        except LibraryError:
            return
        Path(f"{path}.journal").unlink(missing_ok=True)
        path.unlink()


def _stats(lib, o: LibraryOutcome) -> None:
    from graspdb.builder.copies import distinct_count

    t = lib.trials()
    o.trials, o.verified = len(t), int(t.verified.sum())
    solved = t.status != NOT_ATTEMPTED  # a trial not attempted took no time
    o.not_attempted = int(np.sum(~solved))
    o.median_solve_s = (float(np.median((t.solve_time_s + t.attempts_time_s)[solved]))
                        if solved.any() else None)
    g = lib.grasps()
    o.distinct = distinct_count(g.palm_position, g.palm_quaternion_xyzw, g.joint_positions)
    summary = lib.summary()
    o.clusters = summary["n_clusters"]
    if "density" in summary["groups"]:
        k = lib.read_group("density")[1].get("n_components")
        o.density = f"density: {k} component(s)"
    else:
        o.density = "no density"


@dataclass(eq=False)
class _Active:
    job: LibraryJob
    hand: object
    lib: object  # GraspLibrary, mode "a"
    target: Path
    building: Path
    outcome: LibraryOutcome
    done: set
    units: list
    prep_s: float
    t_start: float = float("inf")
    left: int = 0


class _Build:
    def __init__(self, spec: BuildSpec, output: Path, force: bool, quiet: bool,
                 make_executor):
        self.spec, self.output, self.force, self.quiet = spec, output, force, quiet
        self.make_executor, self.executor = make_executor, None
        self.objects: dict = {}  # object label -> ResolvedObject or the exception
        self.active: dict[str, _Active] = {}
        self.bar = None

    def say(self, text: str, error: bool = False) -> None:
        if error or not self.quiet:
            (self.bar.write if self.bar is not None else print)(text, file=sys.stderr)

    def _object(self, job: LibraryJob):
        got = self.objects.get(job.obj.label)
        if got is None:
            try:
                got = resolve_object(job.obj)
            except Exception as exc:  # noqa: BLE001 - fails the libraries of this object
                got = exc
            self.objects[job.obj.label] = got
        if isinstance(got, Exception):
            raise got
        return got

    def _add_truth_mesh(self, job: LibraryJob, target: Path) -> None:
        """Store the object's mesh in a current library built before libraries held it, so
        that the service checks its samples on it (runtime/truth_checks.py): its file is
        the one the library was built from (the input hashes say so)."""
        from graspdb.databases import GraspLibrary
        from graspdb.objects.loading import load_object_file

        mesh = load_object_file(job.obj.file, scale=job.obj.scale,
                                viewpoint=job.obj.viewpoint).mesh
        if mesh is None:  # a point cloud: no mesh to store
            return
        with GraspLibrary.open(target, "a") as lib:
            lib.write_truth_mesh(*_mesh_arrays(mesh), str(job.obj.file))
        self.say(f"{job.name}: stored its object's mesh as /object/truth_mesh")

    def prepare(self, job: LibraryJob) -> LibraryOutcome | _Active:
        from graspdb.databases import GraspLibrary

        t0 = time.perf_counter()
        target = job.path(self.output)
        new = target.with_name(target.name + ".new")
        hand = resolve_hand(job.hand)
        hashes = input_hashes(job, hand)
        o = LibraryOutcome(job.name, str(target), "built",
                           refused_cells=[c.to_doc() for c in refused_cells(job, hand)])
        cur = _peek(target)
        if not self.force and cur == ("final", hashes):
            with GraspLibrary.open(target) as lib:
                _stats(lib, o)
                missing = job.obj.kind == "file" and not lib.has_truth_mesh()
            if missing:
                self._add_truth_mesh(job, target)
            _discard(new)  # a forced rebuild that died: the library is current anyway
            o.status, o.wall_s = "up-to-date", time.perf_counter() - t0
            self.say(f"{job.name}: up to date ({target})")
            return o
        nxt = None if self.force else _peek(new)
        if isinstance(nxt, tuple) and nxt[1] == hashes:  # a rebuild that was killed
            building, lib, o.status = new, GraspLibrary.open(new, "a"), "resumed"
        elif not self.force and cur == ("building", hashes):
            building, lib, o.status = target, GraspLibrary.open(target, "a"), "resumed"
        else:
            obj = self._object(job)
            building = new if isinstance(cur, tuple) and cur[0] == "final" else target
            if cur == "unreadable":
                target.rename(target.with_name(target.name + ".unreadable"))
                self.say(f"{job.name}: {target} is no readable library; moved it to "
                         f"{target.name}.unreadable", error=True)
            lib = GraspLibrary.create(building, hand, obj.surface, library_spec(job, hand),
                                      hashes, overwrite=True,
                                      file_to_object=obj.file_to_object,
                                      centre_of_mass=obj.centre_of_mass,
                                      centre_of_mass_source=obj.centre_of_mass_source,
                                      truth_mesh=_mesh_arrays(obj.truth_mesh),
                                      truth_mesh_source=str(job.obj.file or ""))
        try:
            if o.status == "resumed":
                from graspdb.objects.loading import load_object_file

                truth = None  # the stored surface, not a refit; the mesh from its file
                if job.obj.kind == "file":
                    truth = load_object_file(job.obj.file, scale=job.obj.scale,
                                             viewpoint=job.obj.viewpoint).mesh
                obj = ResolvedObject(lib.surface(), truth,
                                     centre_of_mass=tuple(lib.centre_of_mass()))
                if truth is not None and not lib.has_truth_mesh():
                    # a library begun before the truth mesh was stored: the service checks
                    # its samples on it (runtime/sample_check.py)
                    lib.write_truth_mesh(*_mesh_arrays(truth), str(job.obj.file))
            done = lib.completed_keys()
            task = make_task(job, hand, obj, hashes)
            for c in o.refused_cells:
                self.say(f"{job.name}: not solved: {c['reason']}")
            units = work_units(task, starts_for(job, hand, obj.surface), done)
        except BaseException:
            lib.close()
            raise
        if o.status == "resumed":
            self.say(f"{job.name}: resuming {building.name}, {len(done)} trials recorded")
        return _Active(job, hand, lib, target, building, o, set(done), units,
                       time.perf_counter() - t0, left=len(units))

    def submit(self, a: _Active) -> None:
        if self.executor is None:
            from tqdm import tqdm

            self.executor = self.make_executor()
            self.say(f"workers: {self.executor.description}")
            self.bar = tqdm(total=0, unit="trial", desc=self.spec.name, disable=self.quiet,
                            dynamic_ncols=True, file=sys.stderr)
        for u in a.units:
            try:
                self.executor.submit(u)
            except Exception as exc:  # noqa: BLE001 - e.g. a pool broken by a dead worker
                a.outcome.error = a.outcome.error or f"submitting: {exc!r}"
                a.left -= 1
        todo = sum(k not in a.done for u in a.units for k in u.keys)
        self.bar.total = (self.bar.total or 0) + todo
        self.bar.refresh()
        if a.left == 0:
            self.finish(a)

    def take(self, unit, result) -> None:
        a = self.active.get(result.library)
        if a is None:
            return
        a.left -= 1
        a.t_start = min(a.t_start, time.perf_counter() - result.seconds)
        a.outcome.worker_cpu_s += result.cpu_s
        if result.error is not None:
            first = a.outcome.error is None
            a.outcome.error = a.outcome.error or (f"start {result.start_index}: "
                                                  f"{result.error.strip().splitlines()[-1]}")
            if first:
                self.say(f"{a.job.name}: unit of start {result.start_index} failed:\n"
                         f"{result.error}", error=True)
        elif a.outcome.error is None:
            try:
                new = [(k, g) for k, g in result.grasps if k not in a.done]
                for k, g in new:
                    a.lib.append_trial(g.to_record(), k)
                    a.done.add(k)
                if self.bar is not None:
                    self.bar.update(len(new))
            except Exception as exc:  # noqa: BLE001 - fails this library only
                a.outcome.error = f"writing: {exc}"
        if a.left == 0:
            self.finish(a)

    def finish(self, a: _Active) -> None:
        from graspdb.builder.clustering import cluster_library
        from graspdb.builder.density_store import fit_and_store

        del self.active[a.job.name]
        o = a.outcome
        try:
            _stats(a.lib, o)
            if o.error is None:
                o.clusters = cluster_library(a.lib, a.hand).k
                o.density = fit_and_store(a.lib, a.hand).note
                a.lib.finalise()
                if a.building != a.target:
                    Path(f"{a.target}.journal").unlink(missing_ok=True)
                    os.replace(a.building, a.target)
                self.say(f"{a.job.name}: {o.verified} of {o.trials} trials verified, "
                         f"{o.clusters} cluster(s), {o.density} -> {a.target} (final)")
                if self.spec.validate:
                    _validate(a.target, o)
                    self.say(f"{a.job.name}: {o.validation}")
        except Exception as exc:  # noqa: BLE001
            o.error = f"finishing: {exc!r}"
        finally:
            try:  # closing commits the last journaled rows: a full disk fails it here
                a.lib.close()
            except OSError as exc:  # the rows stay in the journal for the next run
                o.error = o.error or f"closing: {exc.strerror or exc}"
        if o.error is not None:
            o.status = "failed"
            self.say(f"{a.job.name}: FAILED ({o.error}); its recorded trials are kept, the "
                     "next run resumes it", error=True)
        span = time.perf_counter() - a.t_start if np.isfinite(a.t_start) else 0.0
        o.wall_s = a.prep_s + span

    def drain(self, block: bool) -> None:
        while self.executor is not None and self.executor.pending:
            got = self.executor.next_result(timeout=None if block else 0)
            if got is None:
                return
            self.take(*got)

    def run(self) -> list[LibraryOutcome]:
        outcomes = {}
        try:
            for job in expand(self.spec):
                try:
                    a = self.prepare(job)
                except Exception as exc:  # noqa: BLE001 - this library fails, others go on
                    a = LibraryOutcome(job.name, str(job.path(self.output)), "failed",
                                       error=f"preparing: {type(exc).__name__}: {exc}")
                    self.say(f"{job.name}: FAILED ({a.error})", error=True)
                if isinstance(a, LibraryOutcome):
                    outcomes[job.name] = a
                    continue
                outcomes[job.name] = a.outcome
                self.active[job.name] = a
                if a.units:
                    self.submit(a)
                else:
                    a.t_start = time.perf_counter()
                    self.finish(a)
                self.drain(block=False)
            self.drain(block=True)
        finally:
            for a in list(self.active.values()):  # interrupted: keep what was recorded
                a.lib.close()
            if self.executor is not None:
                self.executor.close()
            if self.bar is not None:
                self.bar.close()
        return [outcomes[j.name] for j in expand(self.spec)]


def _validate(path: Path, o: LibraryOutcome) -> None:
    """The spec's ``validate``: the library's grasps held in MuJoCo (written to /physics).
    A hand that cannot be simulated, or a simulation that cannot be set up, is noted; the
    library, verified statically, stays built."""
    from graspdb.builder.physics.validate import validate_library

    try:
        r = validate_library(path)
    except Exception as exc:  # noqa: BLE001 - noted, the library itself is fine
        o.validation = f"not validated: {type(exc).__name__}: {exc}"
        return
    if r.not_simulable:
        o.validation = f"not validated: {r.not_simulable}"
        return
    if r.n_grasps == 0:  # no rate of nothing (and NaN is not JSON for the summary)
        o.validation = "validated: no verified grasp to hold"
        return
    s = r.summary()
    o.hold_designed, o.hold_all_axes = s["hold_rate_designed"], s["hold_rate_all6"]
    o.validation = (f"MuJoCo: {100 * o.hold_designed:.0f} % of {r.n_grasps} grasps hold the "
                    f"designed load, {100 * o.hold_all_axes:.0f} % all six axes (/physics)")


def build(spec: BuildSpec, output=None, workers: int | None = None,
          scheduler: str | None = None, force: bool = False, quiet: bool = False,
          executor_factory=None, dask_security=None) -> BuildReport:
    """Build every library of ``spec``; the report also goes to <output>/build-summary.json."""
    from graspdb.builder.executor import check_options, make_executor

    if executor_factory is None:
        check_options(workers, scheduler)  # before anything is written
    out = _output_folder(Path(output).resolve() if output is not None else spec.output)
    factory = executor_factory or (lambda: make_executor(workers, scheduler, dask_security))
    t0 = time.perf_counter()
    b = _Build(spec, out, force, quiet, factory)
    outcomes = b.run()
    backend = b.executor.description if b.executor is not None else "none (nothing to run)"
    report = BuildReport(spec.name, str(out), backend, time.perf_counter() - t0, outcomes)
    _write_summary(out / "build-summary.json", report)
    return report


class BuildError(GraspdbError):
    """The build cannot write where it was told (its output folder, its summary)."""


def _output_folder(out: Path) -> Path:
    """``out``, created and shown writable (a probe file made and removed), or BuildError
    naming the folder and the system's reason: a file in the way, a read-only or full
    file system, a missing permission."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".graspdb-write-probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise BuildError(f"output folder {out}: {exc.strerror or exc}; valid: a folder this "
                         "user can create and write (spec `output`, or --output)") from None
    return out


def _write_summary(path: Path, report) -> None:
    """The summary, written whole or not at all (a temporary file renamed over it)."""
    tmp = path.with_name(f"{path.name}.tmp-{os.getpid()}")
    try:
        tmp.write_text(json.dumps(report.to_dict(), indent=1, allow_nan=False))
        os.replace(tmp, path)
    except OSError as exc:
        why = exc.strerror or str(exc)
        raise BuildError(f"{path}: the build summary could not be written ({why}); the "
                         "libraries themselves are as the table says") from None
    finally:
        tmp.unlink(missing_ok=True)


def _mesh_arrays(mesh) -> tuple[np.ndarray, np.ndarray] | None:
    """(vertices (V, 3) m, faces (T, 3)) of a trimesh mesh, or None for no mesh."""
    if mesh is None:
        return None
    return np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64)
