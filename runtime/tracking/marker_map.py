"""The marker map: which ArUco marker is glued where on which object (YAML).

    dictionary: DICT_4X4_50          # an OpenCV predefined dictionary
    objects:
      - name: box                    # a key-expression chunk: the pose goes to graspdb/pose/box
        side: 0.05                   # optional default side length for its markers, m
        markers:
          - id: 0
            side: 0.05               # m, the black square's edge (not the white margin)
            position: [0, 0, 0.04]   # m, marker centre in the object frame
            quaternion_xyzw: [0, 0, 0, 1]   # marker frame → object frame

A marker's frame is OpenCV's: origin at the centre of the black square, x to the right and y
up as the marker is printed, z out of the printed face (towards whoever looks at it). Every
problem is reported with the file and the field (``objects[1].markers[0].id``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from graspdb.errors import GraspdbError
from graspdb.validation import unit_quaternion
from graspdb.runtime.rotations import quat_to_matrix
from graspdb.runtime.session import check_name
from graspdb.runtime.tracking import TrackingFileError

SCHEMA = "graspdb.markers/1"
_TOP = {"schema", "dictionary", "objects"}
_OBJECT = {"name", "side", "markers"}
_MARKER = {"id", "side", "position", "quaternion_xyzw"}


def dictionary_names() -> list[str]:
    """Names of OpenCV's predefined ArUco / AprilTag dictionaries (``DICT_4X4_50`` …)."""
    import cv2

    return sorted(n for n in dir(cv2.aruco) if n.startswith("DICT_"))


def get_dictionary(name: str):
    """The cv2.aruco.Dictionary called ``name``; TrackingFileError lists the valid names."""
    import cv2

    if not isinstance(name, str) or name not in dictionary_names():
        raise TrackingFileError(f"unknown ArUco dictionary {name!r}; valid: "
                                f"{', '.join(dictionary_names())}")
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))


@dataclass(frozen=True)
class MarkerSpec:
    """One square marker on an object: id, side (m), pose marker frame → object frame."""

    id: int
    side: float  # m
    position: tuple[float, float, float]  # m, object frame
    quaternion_xyzw: tuple[float, float, float, float]  # marker → object

    def corners(self) -> np.ndarray:
        """(4, 3) corners in the object frame (m), in the order ArUco detects them:
        top-left, top-right, bottom-right, bottom-left of the printed marker."""
        h = self.side / 2
        local = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]])
        R = quat_to_matrix(np.asarray([self.quaternion_xyzw]))[0]
        return local @ R.T + np.asarray(self.position)

    def to_object(self) -> np.ndarray:
        """4x4 transform marker frame → object frame."""
        T = np.eye(4)
        T[:3, :3] = quat_to_matrix(np.asarray([self.quaternion_xyzw]))[0]
        T[:3, 3] = self.position
        return T


@dataclass(frozen=True)
class ObjectMarkers:
    name: str
    markers: tuple[MarkerSpec, ...]


@dataclass(frozen=True)
class MarkerMap:
    dictionary: str
    objects: tuple[ObjectMarkers, ...]

    def by_id(self) -> dict[int, tuple[str, MarkerSpec]]:
        """Marker id → (object name, marker)."""
        return {m.id: (o.name, m) for o in self.objects for m in o.markers}

    def object(self, name: str) -> ObjectMarkers:
        for o in self.objects:
            if o.name == name:
                return o
        raise TrackingFileError(f"no object {name!r} in the marker map; valid: "
                                f"{', '.join(o.name for o in self.objects)}")

    def to_dict(self) -> dict:
        return {"schema": SCHEMA, "dictionary": self.dictionary, "objects": [
            {"name": o.name, "markers": [
                {"id": m.id, "side": m.side, "position": list(m.position),
                 "quaternion_xyzw": list(m.quaternion_xyzw)} for m in o.markers]}
            for o in self.objects]}


def _number(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise TrackingFileError(f"{where}: expected a finite number, got {value!r}")
    return float(value)


def _side(value, where: str) -> float:
    side = _number(value, where)
    if side <= 0 or side > 2.0:  # metres: a 2 m marker is a unit mistake (mm?), not a marker
        raise TrackingFileError(f"{where}: a side length in metres, 0 < side ≤ 2, got {value!r}")
    return side


def _vector(value, n: int, where: str) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise TrackingFileError(f"{where}: expected a list of {n} numbers, got {value!r}")
    return tuple(_number(v, where) for v in value)


def _unknown(doc: dict, valid: set, where: str) -> None:
    extra = sorted(map(str, set(doc) - valid))
    if extra:
        raise TrackingFileError(f"{where}unknown key(s) {extra}; valid: {', '.join(sorted(valid))}")


def _marker(doc, default_side, n_ids: int, dictionary: str, where: str) -> MarkerSpec:
    if not isinstance(doc, dict):
        raise TrackingFileError(f"{where}: expected a mapping with id, side, position, "
                                f"quaternion_xyzw, got {doc!r}")
    _unknown(doc, _MARKER, where + ".")
    mid = doc.get("id")
    if isinstance(mid, bool) or not isinstance(mid, int) or not 0 <= mid < n_ids:
        raise TrackingFileError(f"{where}.id: an integer 0..{n_ids - 1} ({dictionary} has "
                                f"{n_ids} markers), got {mid!r}")
    if "side" not in doc and default_side is None:
        raise TrackingFileError(f"{where}.side: missing (the marker's side length, m; or give "
                                f"the object a default side)")
    side = _side(doc.get("side", default_side), where + ".side")
    position = _vector(doc.get("position", [0, 0, 0]), 3, where + ".position")
    q = _vector(doc.get("quaternion_xyzw", [0, 0, 0, 1]), 4, where + ".quaternion_xyzw")
    try:
        q = unit_quaternion(q, where + ".quaternion_xyzw")
    except GraspdbError as exc:
        raise TrackingFileError(str(exc)) from exc
    return MarkerSpec(mid, side, position, q)


def parse_marker_map(doc, source: str = "<marker map>") -> MarkerMap:
    """A MarkerMap from a parsed YAML document; every message names the field at fault."""
    w = f"{source}: "
    if not isinstance(doc, dict):
        raise TrackingFileError(f"{w}expected a mapping with dictionary and objects, got "
                                f"{type(doc).__name__}")
    _unknown(doc, _TOP, w)
    if doc.get("schema", SCHEMA) != SCHEMA:
        raise TrackingFileError(f"{w}schema: {doc['schema']!r}; valid: {SCHEMA!r}")
    if "dictionary" not in doc:
        raise TrackingFileError(f"{w}dictionary: missing; valid: {', '.join(dictionary_names())}")
    try:
        n_ids = get_dictionary(doc["dictionary"]).bytesList.shape[0]
    except TrackingFileError as exc:
        raise TrackingFileError(f"{w}dictionary: {exc}") from exc
    objects_doc = doc.get("objects")
    if not isinstance(objects_doc, list) or not objects_doc:
        raise TrackingFileError(f"{w}objects: expected a non-empty list, got {objects_doc!r}")
    objects, seen_ids, seen_names = [], {}, set()
    for i, od in enumerate(objects_doc):
        where = f"{w}objects[{i}]"
        if not isinstance(od, dict):
            raise TrackingFileError(f"{where}: expected a mapping with name and markers")
        _unknown(od, _OBJECT, where + ".")
        try:
            name = check_name("object", od.get("name"))
        except GraspdbError as exc:
            raise TrackingFileError(f"{where}.name: {exc}") from exc
        if name in seen_names:
            raise TrackingFileError(f"{where}.name: object {name!r} is listed twice")
        seen_names.add(name)
        default_side = _side(od["side"], where + ".side") if "side" in od else None
        mdocs = od.get("markers")
        if not isinstance(mdocs, list) or not mdocs:
            raise TrackingFileError(f"{where}.markers: expected a non-empty list, got {mdocs!r}")
        markers = []
        for j, md in enumerate(mdocs):
            m = _marker(md, default_side, n_ids, doc["dictionary"], f"{where}.markers[{j}]")
            if m.id in seen_ids:  # one id, one place: otherwise a detection is ambiguous
                raise TrackingFileError(f"{where}.markers[{j}].id: marker {m.id} is already "
                                        f"used by {seen_ids[m.id]}; ids must be unique")
            seen_ids[m.id] = f"object {name!r}"
            markers.append(m)
        objects.append(ObjectMarkers(name, tuple(markers)))
    return MarkerMap(doc["dictionary"], tuple(objects))


def load_marker_map(path) -> MarkerMap:
    path = Path(path)
    if not path.is_file():
        raise TrackingFileError(f"{path}: no such marker map file")
    try:
        doc = yaml.safe_load(path.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise TrackingFileError(f"{path}: not valid YAML ({exc})") from exc
    return parse_marker_map(doc, str(path))


def save_marker_map(marker_map: MarkerMap, path) -> None:
    Path(path).write_text(yaml.safe_dump(marker_map.to_dict(), sort_keys=False))
