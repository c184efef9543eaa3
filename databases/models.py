"""The hand and the object inside a library: stored as JSON and as plain arrays, rebuilt.

``model_json`` holds the exact model (HandModel.to_dict, surface.to_dict): the library
rebuilds the hand and g from it alone. The same content is also laid out as datasets and
attributes, so that a reader with h5py alone has joint names, limits and the GP's arrays.
"""

from __future__ import annotations

import json

import h5py
import numpy as np

from graspdb.databases.schema import FRAME, STR, LibraryError
from graspdb.errors import GraspdbError
from graspdb.hands.model import HandModel
from graspdb.objects.base import ImplicitSurface
from graspdb.objects.documents import surface_from_dict
from graspdb.objects.mesh_lookup import MAX_FACES, check_mesh

#: entries of a surface's to_dict that are per-point arrays: datasets, not attributes
ARRAY_KEYS = {"gp": {"points": "m", "alpha": "1", "labels": "1", "noise": "1"},
              "sdf_grid": {"coefficients": "m"}}
#: arrays too large for an attribute: kept out of model_json, read back from their dataset
LARGE_KEYS = {"sdf_grid": ("coefficients",)}
MAX_SURFACE_ARRAY = 128 ** 3  # values: objects.sdf_fit.MAX_N nodes per axis


def _strings(group: h5py.Group, name: str, values, doc: str) -> None:
    ds = group.create_dataset(name, data=np.array(list(values), dtype=object), dtype=STR)
    ds.attrs["description"] = doc


def write_hand(group: h5py.Group, hand: HandModel) -> None:
    group.attrs["model_json"] = json.dumps(hand.to_dict())
    group.attrs["name"] = hand.name
    group.attrs["description"] = hand.description
    group.attrs["palm_link"] = hand.palm_link
    group.attrs["max_contact_force_N"] = hand.max_contact_force
    _strings(group, "joint_names", hand.joint_names, "θ: every revolute joint, in order")
    _strings(group, "finger_names", (c.finger for c in hand.contacts), "contact fingers")
    _strings(group, "dof_names", hand.dof_names, "independent coordinates q")
    for name, values, units in (
            ("joint_lower", [j.lower for j in hand.revolute_joints], "rad"),
            ("joint_upper", [j.upper for j in hand.revolute_joints], "rad"),
            ("tau_max", hand.tau_max, "N·m")):
        group.create_dataset(name, data=np.asarray(values, float)).attrs["units"] = units


def read_hand(group: h5py.Group, path) -> HandModel:
    try:
        return HandModel.from_dict(json.loads(group.attrs["model_json"]),
                              str(group.attrs.get("description", "")))
    except (KeyError, TypeError, ValueError, GraspdbError) as exc:
        raise LibraryError(f"{path}: /hand model_json is not a valid hand model ({exc})") from exc


def write_surface(group: h5py.Group, surface: ImplicitSurface, mass_kg: float | None,
                  file_to_object=None, centre_of_mass=None, centre_of_mass_source: str = ""
                  ) -> None:
    d = surface.to_dict()
    kind = d.get("kind", surface.kind)
    large = LARGE_KEYS.get(kind, ())
    group.attrs["model_json"] = json.dumps({k: v for k, v in d.items() if k not in large})
    group.attrs["kind"] = kind
    group.attrs["name"] = str(d.get("name", ""))
    group.attrs["frame"] = FRAME
    group.attrs["params"] = np.asarray(surface.params, float)  # the grasp program's vector
    group.attrs["bounding_radius_m"] = float(surface.bounding_radius)
    if file_to_object is not None:
        T = np.asarray(file_to_object, float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise LibraryError(f"invalid file_to_object of shape {T.shape}; valid: a finite "
                               "4x4 transform")
        group.attrs["file_to_object"] = T
        group.attrs["file_to_object_description"] = (
            "p_object = T @ p_file (homogeneous): the object frame of every grasp from the "
            "coordinates of the file the object was read from")
    if centre_of_mass is not None:
        c = np.asarray(centre_of_mass, float)
        check_centre_of_mass(c, "centre_of_mass")
        group.attrs["centre_of_mass_m"] = c
        group.attrs["centre_of_mass_source"] = str(centre_of_mass_source)
    if mass_kg is not None:
        if not (np.isfinite(mass_kg) and mass_kg > 0):
            raise LibraryError(f"invalid mass_kg: {mass_kg!r}; valid: a finite mass > 0 kg")
        group.attrs["mass_kg"] = float(mass_kg)
    # the kind's own entries, laid out for h5py-only readers (e.g. /object/gp/points)
    sub = group.create_group(kind)
    arrays = ARRAY_KEYS.get(kind, {})
    for k, v in d.items():
        if k in ("kind", "name", "frame"):
            continue
        if k in arrays:
            a = np.asarray(v, float)
            if kind == "sdf_grid" and k == "coefficients":
                a = a.reshape((int(d["n"]),) * 3)  # [i, j, k]: x, y, z node indices
            sub.create_dataset(k, data=a, compression="gzip" if a.size > 4096 else None
                               ).attrs["units"] = arrays[k]
        elif isinstance(v, dict) or v is None:
            sub.attrs[f"{k}_json"] = json.dumps(v)
        else:
            try:
                sub.attrs[k] = v
            except TypeError:  # not an HDF5 type (mixed lists, ...): model_json has it anyway
                sub.attrs[f"{k}_json"] = json.dumps(v)


TRUTH_MESH = "truth_mesh"  # /object/truth_mesh: the mesh the verifier judged the grasps on


def write_truth_mesh(group: h5py.Group, vertices, faces, source: str = "") -> None:
    """The object's mesh (vertices (V, 3) m, faces (T, 3), object frame) as
    ``/object/truth_mesh``, replacing one there: the service checks its samples on it as
    the verifier checked the stored grasps (runtime/sample_check.py)."""
    V, F = check_truth_mesh(vertices, faces, "invalid truth mesh")
    if TRUTH_MESH in group:
        del group[TRUTH_MESH]
    sub = group.create_group(TRUTH_MESH)
    sub.attrs.update(frame=FRAME, source=str(source), description=(
        "the triangle mesh the offline verifier checked every grasp against (its truth), "
        "in the object frame: vertices (V, 3) m, faces (T, 3) vertex indices, wound outward"))
    sub.create_dataset("vertices", data=V, compression="gzip").attrs["units"] = "m"
    sub.create_dataset("faces", data=F.astype(np.int32 if len(V) < 2 ** 31 else np.int64),
                       compression="gzip").attrs["units"] = "1"


def check_truth_mesh(vertices, faces, where: str) -> tuple[np.ndarray, np.ndarray]:
    """objects.mesh_lookup.check_mesh's arrays, or a LibraryError that says ``where``."""
    try:
        return check_mesh(vertices, faces, "truth mesh")
    except GraspdbError as exc:
        raise LibraryError(f"{where}: {exc}") from exc


def read_truth_mesh(group: h5py.Group, path) -> tuple[np.ndarray, np.ndarray] | None:
    """(vertices (V, 3) m, faces (T, 3)) of ``/object/truth_mesh``, or None where the
    library has none (a superquadric's, a point cloud's, or one written before it was
    stored)."""
    sub = group.get(TRUTH_MESH)
    if sub is None:
        return None
    where = f"{path}: /object/{TRUTH_MESH}"
    if not isinstance(sub, h5py.Group) or not all(
            isinstance(sub.get(k), h5py.Dataset) for k in ("vertices", "faces")):
        raise LibraryError(f"{where}: needs datasets vertices (V, 3) and faces (T, 3)")
    V, F = sub["vertices"], sub["faces"]
    # read nothing a file merely claims to hold
    if V.ndim != 2 or F.ndim != 2 or V.shape[0] > 3 * MAX_FACES or F.shape[0] > MAX_FACES:
        raise LibraryError(f"{where}: shapes {V.shape} and {F.shape}; valid: (V, 3) vertices "
                           f"and (T, 3) faces, T ≤ {MAX_FACES}")
    return check_truth_mesh(V[...], F[...], where)


def check_centre_of_mass(c: np.ndarray, where: str) -> np.ndarray:
    """``c`` if it is a centre of mass a library may hold: (3,) finite, within 1 m of the
    object origin (the largest object graspdb loads is 1 m across)."""
    if c.shape != (3,) or not np.all(np.isfinite(c)) or float(np.linalg.norm(c)) > 1.0:
        raise LibraryError(f"invalid {where}: {c.tolist()}; valid: a finite 3-vector (m, "
                           "object frame) within 1 m of the origin")
    return c


def read_centre_of_mass(group: h5py.Group, path) -> np.ndarray:
    """(3,) m, object frame: where the library's object's weight acts; the origin for a
    library written before it was recorded (its grasps were planned so)."""
    if "centre_of_mass_m" not in group.attrs:
        return np.zeros(3)
    try:
        c = np.asarray(group.attrs["centre_of_mass_m"], float)
    except (TypeError, ValueError) as exc:
        raise LibraryError(f"{path}: /object centre_of_mass_m is not numeric ({exc})") from exc
    return check_centre_of_mass(c, f"{path}: /object centre_of_mass_m").copy()


def read_surface(group: h5py.Group, path) -> ImplicitSurface:
    try:
        d = json.loads(group.attrs["model_json"])
        for k in LARGE_KEYS.get(d.get("kind"), ()):
            ds = group.get(f"{d['kind']}/{k}")
            if not isinstance(ds, h5py.Dataset):
                raise LibraryError(f"/object/{d['kind']}/{k} is missing")
            if ds.size > MAX_SURFACE_ARRAY:  # read nothing a file merely claims to hold
                raise LibraryError(f"/object/{d['kind']}/{k} holds {ds.size} values; valid: "
                                   f"at most {MAX_SURFACE_ARRAY}")
            d[k] = ds[...].ravel()
        return surface_from_dict(d)
    except LibraryError as exc:
        raise LibraryError(f"{path}: /object: {exc}") from exc
    except (KeyError, TypeError, ValueError, GraspdbError) as exc:
        raise LibraryError(f"{path}: /object model_json is not a valid surface ({exc})") from exc
