"""Names, columns and checks of the grasp-library format ``graspdb.library/1``.

The column tables below are the single definition of what /trials and /grasps hold: the
writer creates one resizable dataset per column, the readers build their tables from them,
and databases/README.md documents them. Shapes use the symbols J (revolute joints of the
hand, θ) and F (contact fingers).
"""

from __future__ import annotations

from dataclasses import dataclass

import h5py
import numpy as np

from graspdb.errors import GraspdbError

SCHEMA = "graspdb.library/1"
JOURNAL_SCHEMA = "graspdb.library-journal/1"
FRAME = "object"
UNITS_NOTE = ("SI: m, rad, N, N·m, s; quaternions x y z w (scalar last), palm frame -> "
              "object frame; the object frame has its origin at the centre of mass, axes "
              "along the principal axes")
REQUIRED_GROUPS = ("hand", "object", "trials", "grasps")
#: groups the library itself manages; write_group refuses them
RESERVED_GROUPS = REQUIRED_GROUPS + ("clusters",)
CHUNK_ROWS = 256
STR = h5py.string_dtype("utf-8")


class LibraryError(GraspdbError):
    """A grasp library that is missing, unreadable, of another schema, or misused."""


@dataclass(frozen=True)
class Column:
    """One per-row dataset: ``kind`` f8 | i8 | bool | str, ``shape`` per row (J, F symbolic)."""

    name: str
    kind: str
    shape: tuple = ()
    units: str = ""
    frame: str = ""  # "object" for spatial quantities, "" otherwise
    doc: str = ""

    def row_shape(self, J: int, F: int) -> tuple[int, ...]:
        return tuple({"J": J, "F": F}.get(s, s) for s in self.shape)

    @property
    def dtype(self):
        return STR if self.kind == "str" else np.dtype(self.kind)


TRIAL_COLUMNS = (
    Column("key", "str", doc="unique per trial, e.g. 'mu=0.5|w=19.8|start=17'; resume skips it"),
    Column("start_index", "i8", doc="index of the start pose (builder.starts)"),
    Column("start_label", "str", doc="e.g. 'diagonal/o5'"),
    Column("initial_palm_position", "f8", (3,), "m", FRAME, "start palm position"),
    Column("initial_palm_quaternion_xyzw", "f8", (4,), "1", FRAME, "start palm orientation"),
    Column("mu", "f8", (), "1", doc="friction coefficient"),
    Column("weight", "f8", (), "N", doc="object weight"),
    Column("gravity", "f8", (3,), "1", FRAME, "unit gravity direction"),
    Column("torque_length", "f8", (), "m", doc="wrench torque scale L"),
    Column("status", "str", doc="IPOPT return status"),
    Column("success", "bool", doc="IPOPT reported success"),
    Column("iterations", "i8", doc="IPOPT iterations of the reported solve"),
    Column("solve_time_s", "f8", (), "s", doc="wall clock of the reported IPOPT call"),
    Column("attempts_time_s", "f8", (), "s", doc="IPOPT time of earlier failed attempts"),
    Column("attempts_iterations", "i8", doc="their iterations"),
    Column("constraint_violation", "f8", doc="IPOPT's final constraint violation"),
    Column("normalised_objective", "f8", (), "1", doc="Σ(τ/τ_max)², the program's objective"),
    Column("palm_position", "f8", (3,), "m", FRAME, "solver's palm position (verified or not)"),
    Column("palm_quaternion_xyzw", "f8", (4,), "1", FRAME, "solver's palm orientation"),
    Column("joint_positions", "f8", ("J",), "rad", doc="solver's θ, every revolute joint"),
    Column("verified", "bool", doc="passed every check of builder.verify"),
    Column("failed_checks", "str", doc="comma-joined codes of failed checks, '' if verified"),
    Column("epsilon", "f8", (), "1", doc="Ferrari-Canny ε of unit primitive wrenches"),
    Column("verdict_json", "str", doc="the full Verdict (Python json: NaN/Infinity tokens)"),
    Column("grasp", "i8", doc="row in /grasps, -1 if not verified"),
)

GRASP_COLUMNS = (
    Column("trial", "i8", doc="row in /trials"),
    Column("palm_position", "f8", (3,), "m", FRAME, "palm frame origin"),
    Column("palm_quaternion_xyzw", "f8", (4,), "1", FRAME, "palm frame orientation"),
    Column("joint_positions", "f8", ("J",), "rad", doc="θ, names in /hand/joint_names"),
    Column("contact_points", "f8", ("F", 3), "m", FRAME, "fingertip contacts"),
    Column("contact_normals", "f8", ("F", 3), "1", FRAME, "outward surface normals"),
    Column("contact_forces", "f8", ("F", 3), "N", FRAME, "applied by the fingers on the object"),
    Column("joint_torques", "f8", ("J",), "N·m", doc="τ = Σ Jᵀ f"),
    Column("torque_objective", "f8", (), "N·m", doc="Σ|τ| (paper eq. 12)"),
    Column("normalised_objective", "f8", (), "1", doc="Σ(τ/τ_max)²"),
    Column("epsilon", "f8", (), "1", doc="Ferrari-Canny ε"),
    Column("mu", "f8", (), "1", doc="friction coefficient of the trial"),
    Column("weight", "f8", (), "N", doc="object weight of the trial"),
    Column("cluster", "i8", doc="cluster label, -1 until write_clusters"),
)

TABLE_COLUMNS = {"trials": TRIAL_COLUMNS, "grasps": GRASP_COLUMNS}


def create_table(group: h5py.Group, columns, J: int, F: int) -> None:
    """Empty, chunked, resizable datasets, one per column, with units/frame/doc attributes."""
    for c in columns:
        shape = c.row_shape(J, F)
        numeric = c.kind != "str"
        ds = group.create_dataset(
            c.name, shape=(0,) + shape, maxshape=(None,) + shape, dtype=c.dtype,
            chunks=(CHUNK_ROWS,) + shape,
            # gzip is in every HDF5 build, so plain h5py still reads the file
            compression="gzip" if numeric else None, shuffle=numeric)
        ds.attrs["units"] = c.units
        if c.frame:
            ds.attrs["frame"] = c.frame
        ds.attrs["description"] = c.doc


def check_library(f: h5py.File, path) -> None:
    """Refuse, with what is wrong and what is valid, a file that is not a readable library."""
    schema = f.attrs.get("schema")
    if isinstance(schema, bytes):
        schema = schema.decode()
    if schema != SCHEMA:
        raise LibraryError(f"{path}: schema {schema!r}; valid: {SCHEMA!r} "
                           "(a grasp library written by databases.GraspLibrary)")
    for name in REQUIRED_GROUPS:
        if not isinstance(f.get(name), h5py.Group):
            raise LibraryError(f"{path}: missing group /{name}; a {SCHEMA} file has "
                               + ", ".join(f"/{g}" for g in REQUIRED_GROUPS))
    for table, columns in TABLE_COLUMNS.items():
        n = int(f.attrs.get(f"n_{table}", -1))
        for c in columns:
            ds = f[table].get(c.name)
            if not isinstance(ds, h5py.Dataset):
                raise LibraryError(f"{path}: missing dataset /{table}/{c.name}")
            if ds.shape[0] != n:
                raise LibraryError(f"{path}: /{table}/{c.name} has {ds.shape[0]} rows but the "
                                   f"file records n_{table} = {n}; the file was edited "
                                   "outside GraspLibrary")
    check_storage(f, path)
    check_finite_grasps(f, path)


def check_finite_grasps(f: h5py.File, path) -> None:
    """Every numeric /grasps column finite: a stored grasp with NaN contact points would go
    out in replies as non-JSON (the writer checks every record; this catches a file edited
    outside GraspLibrary)."""
    for c in GRASP_COLUMNS:
        if c.kind != "f8":
            continue
        a = f["grasps"][c.name][...]
        bad = ~np.isfinite(a.reshape(len(a), -1)).all(axis=1) if len(a) else np.zeros(0, bool)
        if bad.any():
            raise LibraryError(f"{path}: /grasps/{c.name} holds NaN or infinity in "
                               f"{int(bad.sum())} row(s), the first {int(np.argmax(bad))}; "
                               "valid: finite numbers (the file was edited outside "
                               "GraspLibrary)")


def check_storage(f: h5py.File, path) -> None:
    """Refuse a file any of whose datasets keeps its bytes elsewhere: external storage or a
    virtual dataset would read whatever file it names (and hand its bytes to readers, the
    service's replies among them). Links to other files are refused too."""
    found = []

    def visit(name, link) -> None:
        if isinstance(link, h5py.ExternalLink):
            found.append(f"/{name} links to another file ({link.filename!r})")
            return
        if not isinstance(link, h5py.HardLink):
            return
        obj = f.get(name)
        if isinstance(obj, h5py.Dataset):
            if obj.external:
                found.append(f"/{name} uses external storage ({obj.external[0][0]!r})")
            elif obj.is_virtual:
                found.append(f"/{name} is a virtual dataset")

    f.visititems_links(visit)
    if found:
        raise LibraryError(f"{path}: {found[0]}" + (f" (and {len(found) - 1} more)"
                                                     if len(found) > 1 else "")
                           + "; valid: every dataset stored inside the library file")
