"""GraspLibrary: one self-contained HDF5 file of grasps per (hand, object).

Crash safety (databases/README.md has the whole argument). HDF5 updates a file in place and
promises nothing about a file whose writer died mid-update, so the library never updates
``path`` in place: every change is made on a copy (``path.tmp-<pid>``) that is closed and
fsynced, then renamed over ``path`` (atomic). ``path`` is therefore always a complete, closed
HDF5 file. Between those checkpoints each appended trial goes to the journal
(databases/journal.py) before append_trial returns; reopening with mode "a" replays it.
"""

from __future__ import annotations

import json
import os
import shutil
import time
import uuid
from collections.abc import Mapping
from datetime import datetime, timezone
from pathlib import Path

import h5py

import graspdb
from graspdb.databases import groups, models
from graspdb.databases.journal import Journal
from graspdb.databases.reader import LibraryReader, open_checked
from graspdb.databases.records import TrialRecord, check_record
from graspdb.databases.rows import append_records, read_column
from graspdb.databases.schema import (FRAME, GRASP_COLUMNS, SCHEMA, TRIAL_COLUMNS, UNITS_NOTE,
                              LibraryError, create_table)
from graspdb.hands.model import HandModel
from graspdb.objects.base import ImplicitSurface


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def _fsync_path(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class GraspLibrary(LibraryReader):
    """Reader and writer of one library. Make one with ``create`` or ``open``; close it (or
    use ``with``): in mode "a" closing moves the journaled rows into the file."""

    def __init__(self, path: Path, mode: str, fsync: bool, checkpoint_rows: int,
                 checkpoint_interval_s: float):
        self.path, self.mode, self.fsync = path, mode, fsync
        self.checkpoint_rows, self.checkpoint_interval_s = checkpoint_rows, checkpoint_interval_s
        self._h5: h5py.File | None = None  # mode "r": the file, held open (a snapshot)
        self._journal: Journal | None = None
        self._pending: list[dict] = []  # journaled, not yet in the HDF5 file
        self._closed = False
        self._last_commit = time.monotonic()

    def _load(self, f: h5py.File) -> None:
        self.library_id = str(f.attrs["library_id"])
        self.hand_name = str(f.attrs["hand"])
        self.joint_names = tuple(f["hand/joint_names"].asstr()[...])
        self.finger_names = tuple(f["hand/finger_names"].asstr()[...])
        self._n_trials, self._n_grasps = int(f.attrs["n_trials"]), int(f.attrs["n_grasps"])
        self._keys = read_column(f["trials/key"]).tolist()
        self._key_set = set(self._keys)

    # --- making and opening --------------------------------------------------------------
    @classmethod
    def create(cls, path, hand: HandModel, surface: ImplicitSurface, spec: Mapping,
               input_hashes: Mapping[str, str], overwrite: bool = False, *,
               mass_kg: float | None = None, fsync: bool = True, checkpoint_rows: int = 256,
               checkpoint_interval_s: float = 60.0, file_to_object=None,
               centre_of_mass=None, centre_of_mass_source: str = "",
               truth_mesh=None, truth_mesh_source: str = "") -> GraspLibrary:
        """A new, empty library for ``hand`` on ``surface``, open for appending (mode "a").

        ``spec`` is the whole build spec (any JSON-able dict), ``input_hashes`` name → sha256
        of the inputs. An existing ``path`` is refused unless ``overwrite`` (then it and its
        journal are replaced). ``fsync=False`` still survives a killed process, not a power
        cut. Checkpoints come every ``checkpoint_rows`` trials (or 1/8 of the file, if more),
        or after ``checkpoint_interval_s`` seconds. ``file_to_object`` (4, 4), for an object
        read from a file: p_object = T @ p_file, stored in /object so grasps can be put back
        into the file's frame. ``centre_of_mass`` (3,) m, object frame: where the object's
        weight acts (objects/mass.py), stored in /object with ``centre_of_mass_source``.
        ``truth_mesh``: (vertices (V, 3) m, faces (T, 3)) in the object frame, the mesh the
        verifier checks the grasps against, stored as /object/truth_mesh.
        """
        path = Path(path)
        journal_path = Path(f"{path}.journal")
        if not overwrite:
            for p in (path, journal_path):
                if p.exists():
                    raise LibraryError(f"{p} exists; refusing to overwrite it (pass "
                                       "overwrite=True to replace the library)")
        if not path.parent.is_dir():
            raise LibraryError(f"{path}: folder {path.parent} does not exist")
        if not isinstance(hand, HandModel) or not isinstance(surface, ImplicitSurface):
            raise LibraryError(f"create needs a HandModel and an ImplicitSurface, got "
                               f"{type(hand).__name__} and {type(surface).__name__}")
        try:
            spec_json = json.dumps(dict(spec))
            hashes_json = json.dumps({str(k): str(v) for k, v in dict(input_hashes).items()})
        except (TypeError, ValueError) as exc:
            raise LibraryError(f"spec and input_hashes must be JSON-able dicts ({exc})") from exc
        tmp = path.with_name(f"{path.name}.tmp-{os.getpid()}")
        try:
            with h5py.File(tmp, "w") as f:
                f.attrs.update(
                    schema=SCHEMA, software_version=graspdb.__version__, created_utc=_now(),
                    modified_utc=_now(), library_id=uuid.uuid4().hex, spec_json=spec_json,
                    input_hashes_json=hashes_json, hand=hand.name,
                    object=str(surface.to_dict().get("name", surface.kind)), frame=FRAME,
                    units=UNITS_NOTE, state="building", n_trials=0, n_grasps=0)
                models.write_hand(f.create_group("hand"), hand)
                models.write_surface(f.create_group("object"), surface, mass_kg,
                                     file_to_object, centre_of_mass, centre_of_mass_source)
                if truth_mesh is not None:
                    models.write_truth_mesh(f["object"], *truth_mesh, truth_mesh_source)
                J, F = len(hand.joint_names), len(hand.contacts)
                create_table(f.create_group("trials"), TRIAL_COLUMNS, J, F)
                create_table(f.create_group("grasps"), GRASP_COLUMNS, J, F)
                library_id = f.attrs["library_id"]
            if fsync:
                _fsync_path(tmp)
            journal = Journal(journal_path, fsync)  # refuses while another writer holds it
            try:
                if overwrite:
                    os.replace(tmp, path)
                else:
                    os.link(tmp, path)  # unlike a rename, fails if path appeared meanwhile
            except FileExistsError:
                journal.close()
                raise LibraryError(f"{path} exists; refusing to overwrite it") from None
            except OSError:  # a file system without hard links: check, then rename
                if path.exists():
                    journal.close()
                    raise LibraryError(f"{path} exists; refusing to overwrite it") from None
                os.replace(tmp, path)
            journal.start(library_id)  # empties a replaced library's journal
            journal.close()
        finally:
            tmp.unlink(missing_ok=True)
        return cls.open(path, "a", fsync=fsync, checkpoint_rows=checkpoint_rows,
                        checkpoint_interval_s=checkpoint_interval_s)

    @classmethod
    def open(cls, path, mode: str = "r", *, fsync: bool = True, checkpoint_rows: int = 256,
             checkpoint_interval_s: float = 60.0) -> GraspLibrary:
        """Open for reading ("r", a snapshot of the last checkpoint) or appending ("a": takes
        the writer's lock, replays the journal a killed writer left, removes its copies)."""
        if mode not in ("r", "a"):
            raise LibraryError(f"mode {mode!r}; valid: 'r' (read) or 'a' (append)")
        lib = cls(Path(path), mode, fsync, checkpoint_rows, checkpoint_interval_s)
        if mode == "r":
            lib._h5 = open_checked(lib.path)
            lib._load(lib._h5)
            return lib
        open_checked(lib.path).close()  # refuse a non-library before making a journal by it
        lib._journal = Journal(Path(f"{lib.path}.journal"), fsync)
        try:
            with open_checked(lib.path) as f:  # under the lock: no other writer changes it now
                lib._load(f)
            lib._recover(lib._journal.load(lib.library_id))
        except BaseException:
            lib._journal.close()
            raise
        return lib

    def _recover(self, records: list[dict]) -> None:
        for stale in self.path.parent.glob(f"{self.path.name}.tmp-*"):
            stale.unlink()  # a checkpoint copy of a writer that died; we hold the lock
        for rec in records:
            row, key = rec["row"], rec["trial"]["key"]
            if row < self._n_trials:  # already checkpointed (killed before the reset)
                if self._keys[row] != key:
                    raise LibraryError(f"{self._journal.path}: row {row} is {key!r} there but "
                                       f"{self._keys[row]!r} in {self.path}")
                continue
            if row != self._n_trials + len(self._pending):
                raise LibraryError(f"{self._journal.path}: row {row} follows row "
                                   f"{self._n_trials + len(self._pending) - 1}")
            self._pending.append(rec)
            self._keys.append(key)
            self._key_set.add(key)
        if self._pending:
            self._commit()

    def close(self) -> None:
        """Mode "a": checkpoint the journaled rows, release the lock. Safe to call twice."""
        if self._closed:
            return
        self._closed = True
        if self._h5 is not None:
            self._h5.close()
        if self._journal is not None:
            try:
                self.checkpoint()
            finally:  # a failed checkpoint keeps the journal, and with it the rows
                self._journal.close()

    def finalise(self) -> None:
        """Checkpoint, mark the library complete (root attribute state = "final"), close."""
        self._writable()
        self._commit(state="final")
        self.close()

    def __enter__(self) -> GraspLibrary:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- writing -------------------------------------------------------------------------
    def _writable(self) -> None:
        if self._closed:
            raise LibraryError(f"{self.path}: the library is closed")
        if self.mode != "a":
            raise LibraryError(f"{self.path} is open read-only; open it with mode='a' to write")

    def append_trial(self, record: TrialRecord, key: str) -> int:
        """Record one trial (its grasp too, if verified) under a unique ``key``; returns its
        row in /trials. The record is checked against the column schema first (a bad one
        is refused and nothing is written). When this returns, the trial survives a kill
        of the process."""
        self._writable()
        if not isinstance(record, TrialRecord):
            raise LibraryError(f"append_trial takes a databases.records.TrialRecord, not "
                               f"{type(record).__name__} (the builder's trials give one by "
                               "to_record())")
        if not isinstance(key, str) or not key:
            raise LibraryError(f"trial key {key!r}; valid: a non-empty str")
        if key in self._key_set:
            raise LibraryError(f"trial key {key!r} is already in {self.path} (row "
                               f"{self._keys.index(key)}); skip completed_keys() on resume")
        if (record.hand, tuple(record.joint_names), tuple(record.finger_names)) != \
                (self.hand_name, self.joint_names, self.finger_names):
            raise LibraryError(f"grasp of hand {record.hand!r} (joints {record.joint_names}, "
                               f"fingers {record.finger_names}); this library is for "
                               f"{self.hand_name!r} ({self.joint_names}, {self.finger_names})")
        trial, grasp = check_record(record, len(self.joint_names), len(self.finger_names))
        row = self._n_trials + len(self._pending)
        grasp_row = self.n_grasps if grasp is not None else -1
        record = {"row": row, "trial": {"key": key, **trial, "grasp": grasp_row},
                  "grasp": None if grasp is None else {"trial": row, **grasp, "cluster": -1}}
        self._journal.append(record)  # the commit point: from here on the trial is safe
        self._pending.append(record)
        self._keys.append(key)
        self._key_set.add(key)
        if (len(self._pending) >= max(self.checkpoint_rows, self._n_trials // 8)
                or time.monotonic() - self._last_commit >= self.checkpoint_interval_s):
            self._commit()
        return row

    def checkpoint(self) -> None:
        """Move the journaled rows into the HDF5 file now (readers see them from then on)."""
        if self._journal is not None and self._pending:
            self._commit()

    def _commit(self, edit=None, state: str | None = None) -> None:
        """Apply the pending rows (and ``edit``) to a copy of the file, then rename it over."""
        trials = [r["trial"] for r in self._pending]
        new_grasps = [r["grasp"] for r in self._pending if r["grasp"] is not None]
        tmp = self.path.with_name(f"{self.path.name}.tmp-{os.getpid()}")
        try:  # the copy too: a disk that fills during it must not leave a partial copy
            shutil.copyfile(self.path, tmp)
            with h5py.File(tmp, "r+") as f:
                append_records(f["trials"], TRIAL_COLUMNS, trials)
                append_records(f["grasps"], GRASP_COLUMNS, new_grasps)
                f.attrs["n_trials"] = self._n_trials + len(trials)
                f.attrs["n_grasps"] = self._n_grasps + len(new_grasps)
                f.attrs["modified_utc"] = _now()
                if state or trials:
                    f.attrs["state"] = state or "building"
                if edit is not None:
                    edit(f)
            if self.fsync:
                _fsync_path(tmp)
            os.replace(tmp, self.path)
            if self.fsync:
                _fsync_path(self.path.parent)  # make the rename itself durable
        finally:
            tmp.unlink(missing_ok=True)
        self._n_trials += len(trials)
        self._n_grasps += len(new_grasps)
        self._pending = []
        self._journal.reset()
        self._last_commit = time.monotonic()

    def write_clusters(self, labels, representatives, table: Mapping, method: dict | None = None,
                       units: Mapping[str, str] | None = None) -> None:
        """Cluster of every grasp ((N,) int, -1 = none; into /grasps/cluster), the /grasps
        row of each cluster's representative (K,), a per-cluster table (name → (K,) array,
        e.g. size, mean_torque_objective, normalised_quality), and how (``method``, JSON).
        Replaces earlier clusters."""
        self._writable()
        self._commit(groups.cluster_writer(labels, representatives, table, method, units,
                                           self.n_grasps))

    def write_truth_mesh(self, vertices, faces, source: str = "") -> None:
        """Store (or replace) the object's truth mesh (/object/truth_mesh; ``create``'s
        ``truth_mesh``), e.g. in a library built before it was stored."""
        self._writable()
        # checked before the copy is made
        V, F = models.check_truth_mesh(vertices, faces, f"{self.path}: invalid truth mesh")
        self._commit(lambda f: models.write_truth_mesh(f["object"], V, F, source))

    def write_group(self, name: str, arrays: Mapping, attrs: Mapping | None = None) -> None:
        """Store a model's arrays and attributes as group ``/name`` (e.g. "density"),
        replacing it if present. Arrays: numeric or str; attributes: str, numbers or numeric
        arrays."""
        self._writable()
        self._commit(groups.group_writer(name, arrays, attrs))
