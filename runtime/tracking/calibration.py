"""Camera calibration files (OpenCV FileStorage YAML/XML/JSON, or ROS camera_info YAML) and the
camera → world extrinsic.

A calibration file holds the pinhole camera matrix K (pixels), the distortion coefficients
(OpenCV's model: k1 k2 p1 p2 [k3 [k4 k5 k6 [s1 s2 s3 s4 [τx τy]]]]) and the image size it
was made for. Accepted key names: ``camera_matrix`` / ``K`` / ``cameraMatrix``,
``distortion_coefficients`` / ``dist_coeffs`` / ``distCoeffs`` / ``D``, ``image_width`` and
``image_height``. Pixel coordinates are OpenCV's (origin at the centre of the top-left pixel).

The extrinsic is camera → world: it maps a point from the camera frame (x right, y down,
z along the optical axis) into the world frame, so that T_world_object = T_extrinsic ·
T_camera_object. See ``load_extrinsic`` for its format.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from graspdb.errors import GraspdbError, shown
from graspdb.validation import unit_quaternion
from graspdb.runtime.rotations import quat_to_matrix
from graspdb.runtime.tracking import TrackingFileError

K_KEYS = ("camera_matrix", "K", "cameraMatrix")
MAX_PIXELS = 1e6  # px: focal length and principal point of any real sensor are below this
MAX_DISTORTION = 1e3  # a rational model's coefficients reach tens on fisheye-like lenses
D_KEYS = ("distortion_coefficients", "dist_coeffs", "distCoeffs", "D")
W_KEYS, H_KEYS = ("image_width",), ("image_height",)
_DIST_LENGTHS = (4, 5, 8, 12, 14)  # what cv2.solvePnP / projectPoints accept
_RIGID_TOLERANCE = 1e-3  # |RᵀR − I|: a hand-typed matrix with 4 decimals passes (then SVD)


@dataclass(frozen=True, eq=False)
class Calibration:
    """A pinhole camera with OpenCV distortion."""

    camera_matrix: np.ndarray  # (3, 3), pixels
    dist_coeffs: np.ndarray  # (n,), n in 4, 5, 8, 12, 14; dimensionless
    image_size: tuple[int, int] | None = None  # (width, height), pixels
    rms_px: float | None = None  # RMS reprojection error of the calibration, if computed

    @property
    def focal(self) -> tuple[float, float]:
        return float(self.camera_matrix[0, 0]), float(self.camera_matrix[1, 1])


def check_calibration(K, D, image_size=None, source: str = "<calibration>") -> Calibration:
    """Validated arrays as a Calibration; TrackingFileError names the field at fault."""
    K = np.asarray(K, dtype=float)
    if K.size == 9:
        K = K.reshape(3, 3)
    if K.shape != (3, 3):
        raise TrackingFileError(f"{source}: camera matrix has shape {K.shape}; valid: 3x3")
    if not np.all(np.isfinite(K)):
        raise TrackingFileError(f"{source}: camera matrix holds NaN or infinite values: "
                                f"{K.tolist()}")
    if K[0, 0] <= 0 or K[1, 1] <= 0 or np.any(K[1:, 0] != 0) or K[2, 1] != 0 or K[2, 2] != 1:
        raise TrackingFileError(f"{source}: camera matrix {K.tolist()} is not a pinhole matrix; "
                                "valid: [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0")
    # a real camera's focal length and principal point are pixels: a value like 1.8e308
    # (what a stray letter parses to) is a broken file, not a lens
    if K[0, 0] > MAX_PIXELS or K[1, 1] > MAX_PIXELS or np.any(np.abs(K[:2, 1:]) > MAX_PIXELS):
        raise TrackingFileError(f"{source}: camera matrix {K.tolist()} has values beyond "
                                f"{MAX_PIXELS:g} px; valid: fx, fy in (0, {MAX_PIXELS:g}], "
                                f"|s|, |cx|, |cy| <= {MAX_PIXELS:g}")
    D = np.asarray(D, dtype=float).ravel()
    if D.size not in _DIST_LENGTHS:
        raise TrackingFileError(f"{source}: {D.size} distortion coefficients; valid: "
                                f"{', '.join(map(str, _DIST_LENGTHS))} (OpenCV's model)")
    if not np.all(np.isfinite(D)):
        raise TrackingFileError(f"{source}: distortion coefficients hold NaN or infinite "
                                f"values: {D.tolist()}")
    if np.any(np.abs(D) > MAX_DISTORTION):
        raise TrackingFileError(f"{source}: distortion coefficients {D.tolist()} beyond "
                                f"±{MAX_DISTORTION:g}; valid: OpenCV's model, whose "
                                "coefficients are of order 1 for real lenses")
    if image_size is not None:
        w, h = image_size
        if not (float(w).is_integer() and float(h).is_integer() and w > 0 and h > 0):
            raise TrackingFileError(f"{source}: image size {w}x{h}; valid: positive integers")
        w, h = image_size = (int(w), int(h))
        if not (0 <= K[0, 2] < w and 0 <= K[1, 2] < h):
            raise TrackingFileError(f"{source}: principal point ({K[0, 2]}, {K[1, 2]}) lies "
                                    f"outside the {w}x{h} image; wrong image size or matrix?")
    return Calibration(K, D, image_size)


def _node_array(node, where: str) -> np.ndarray:
    """A FileNode as an array: an opencv-matrix, a ROS {rows, cols, data} map or a sequence."""
    if node.isMap():
        if node.getNode("dt").isNone() and not node.getNode("data").isNone():
            data = node.getNode("data")  # ROS camera_info: no dtype tag
            values = np.array([data.at(i).real() for i in range(data.size())])
            rows, cols = node.getNode("rows"), node.getNode("cols")
            if not rows.isNone() and not cols.isNone() and \
                    int(rows.real()) * int(cols.real()) == values.size:
                values = values.reshape(int(rows.real()), int(cols.real()))
            return values
        try:
            return np.asarray(node.mat(), dtype=float)
        except Exception as exc:  # cv2.error: a map that is no matrix
            raise TrackingFileError(f"{where}: not a matrix ({exc})") from exc
    if node.isSeq():
        rows = [node.at(i) for i in range(node.size())]
        if rows and all(r.isSeq() for r in rows):
            values = [[r.at(j).real() for j in range(r.size())] for r in rows]
            if len({len(v) for v in values}) != 1:
                raise TrackingFileError(f"{where}: rows of different lengths "
                                        f"{[len(v) for v in values]}; valid: a matrix")
            return np.array(values)
        if all(r.isReal() or r.isInt() for r in rows):
            return np.array([r.real() for r in rows])
    if node.isReal() or node.isInt():
        return np.array([node.real()])
    raise TrackingFileError(f"{where}: expected a matrix or a list of numbers")


def _plain_array(value, where: str) -> np.ndarray:
    """A parsed-YAML value as an array: a ROS {rows, cols, data} map, nested lists, a number."""
    try:
        if isinstance(value, dict) and "data" in value:
            a = np.asarray(value["data"], dtype=float)
            shape = (value.get("rows"), value.get("cols"))
            if all(isinstance(n, int) and not isinstance(n, bool) for n in shape) \
                    and shape[0] * shape[1] == a.size:
                a = a.reshape(shape)
            return a
        return np.atleast_1d(np.asarray(value, dtype=float))
    except (TypeError, ValueError, OverflowError) as exc:  # ragged, text, a 400-digit number
        raise TrackingFileError(f"{where}: expected a matrix or a list of finite numbers, "
                                f"got {shown(value)} ({exc})") from None


def _fields(path: Path) -> dict:
    """Top-level key → array (or the TrackingFileError its value raises, for later)."""
    out: dict = {}
    try:
        fs = _open_storage(path)
    except TrackingFileError as storage_error:
        # OpenCV's YAML parser is strict (block-style lists, no tabs); a plain YAML file,
        # as ROS and hand-written files are, is read by PyYAML instead
        if path.read_bytes()[:16].lstrip().startswith((b"%YAML", b"<?xml")):
            raise
        try:
            doc = yaml.safe_load(path.read_text())
        except (yaml.YAMLError, UnicodeDecodeError):
            raise storage_error from None
        if not isinstance(doc, dict):
            raise storage_error from None
        for k, v in doc.items():
            if isinstance(v, str):  # camera_name, distortion_model: listed, never numbers
                out[str(k)] = TrackingFileError(f"{path}: {k}: a string ({v!r}), not numbers")
                continue
            try:
                out[str(k)] = _plain_array(v, f"{path}: {k}")
            except TrackingFileError as exc:
                out[str(k)] = exc
        return out
    try:
        for k in fs.root().keys():
            node = fs.getNode(k)
            if node.isString():
                out[k] = TrackingFileError(f"{path}: {k}: a string ({node.string()!r}), not "
                                           "numbers")
                continue
            try:
                out[k] = _node_array(node, f"{path}: {k}")
            except TrackingFileError as exc:
                out[k] = exc
    finally:
        fs.release()
    return out


def _first(fields: dict, keys, what: str, source: str, required: bool = True):
    for k in keys:
        if k in fields:
            if isinstance(fields[k], TrackingFileError):
                raise fields[k]
            return k, fields[k]
    if required:
        raise TrackingFileError(f"{source}: no {what}; found keys {list(fields)}; valid names: "
                                f"{', '.join(keys)}")
    return None, None


def _open_storage(path: Path, mode: str = "r"):
    import cv2

    flag = cv2.FILE_STORAGE_READ if mode == "r" else cv2.FILE_STORAGE_WRITE
    try:
        fs = cv2.FileStorage(str(path), flag)
        ok = fs.isOpened()
    except Exception as exc:  # OpenCV's parser raises (SystemError / cv2.error) on garbage
        detail = str(exc.__cause__ or exc).strip().splitlines()[-1]
        detail = detail.split("error: ", 1)[-1][:200]  # drop OpenCV's source-file prefix
        raise TrackingFileError(f"{path}: not a readable OpenCV YAML/XML/JSON file "
                                f"({detail})") from exc
    if not ok:
        raise TrackingFileError(f"{path}: cannot be opened as an OpenCV YAML/XML/JSON file")
    return fs


def load_calibration(path) -> Calibration:
    """The Calibration in an OpenCV (or ROS camera_info) YAML / XML / JSON file."""
    path = Path(path)
    if not path.is_file():
        raise TrackingFileError(f"{path}: no such calibration file")
    fields = _fields(path)
    kk, K = _first(fields, K_KEYS, "camera matrix", str(path))
    dk, D = _first(fields, D_KEYS, "distortion coefficients", str(path))
    wk, w = _first(fields, W_KEYS, "image width", str(path), required=False)
    hk, h = _first(fields, H_KEYS, "image height", str(path), required=False)
    if (wk is None) != (hk is None):
        raise TrackingFileError(f"{path}: image_width and image_height come together; "
                                f"found keys {list(fields)}")
    size = None if wk is None else (float(w.ravel()[0]), float(h.ravel()[0]))
    _, rms = _first(fields, ("rms_reprojection_error_px",), "", str(path), required=False)
    cal = check_calibration(K, D, size, f"{path} ({kk}, {dk})")
    return Calibration(cal.camera_matrix, cal.dist_coeffs, cal.image_size,
                       None if rms is None else float(rms.ravel()[0]))


def save_calibration(cal: Calibration, path) -> None:
    """Write ``cal`` as OpenCV FileStorage (format from the suffix: .yaml/.yml, .xml, .json)."""
    path = Path(path)
    if path.suffix.lower() not in (".yaml", ".yml", ".xml", ".json"):
        raise TrackingFileError(f"{path}: calibration files end in .yaml, .yml, .xml or .json")
    fs = _open_storage(path, "w")
    fs.write("camera_matrix", np.asarray(cal.camera_matrix, dtype=float))
    fs.write("distortion_coefficients", np.asarray(cal.dist_coeffs, dtype=float).reshape(1, -1))
    if cal.image_size is not None:
        fs.write("image_width", int(cal.image_size[0]))
        fs.write("image_height", int(cal.image_size[1]))
    if cal.rms_px is not None:
        fs.write("rms_reprojection_error_px", float(cal.rms_px))
    fs.release()


def rigid(T, where: str) -> np.ndarray:
    """A 4x4 rigid transform (rotation re-orthonormalised); TrackingFileError otherwise."""
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise TrackingFileError(f"{where}: expected a 4x4 matrix of finite numbers, got "
                                f"shape {T.shape}")
    R = T[:3, :3]
    if not np.allclose(T[3], [0, 0, 0, 1]) or \
            np.abs(R.T @ R - np.eye(3)).max() > _RIGID_TOLERANCE or np.linalg.det(R) < 0:
        raise TrackingFileError(f"{where}: not a rigid transform (rotation block orthonormal "
                                f"within {_RIGID_TOLERANCE}, det +1, last row 0 0 0 1)")
    u, _, vt = np.linalg.svd(R)
    out = T.copy()
    out[:3, :3] = u @ vt
    return out


def parse_extrinsic(doc, where: str = "<extrinsic>") -> np.ndarray:
    """4x4 camera → world from ``{camera_to_world: …}`` or its content: a 4x4 nested list, or
    ``{position: [x, y, z] (m), quaternion_xyzw: [x, y, z, w]}``."""
    if isinstance(doc, dict) and "camera_to_world" in doc:
        doc, where = doc["camera_to_world"], where + ": camera_to_world"
    if isinstance(doc, (list, tuple, np.ndarray)):
        try:
            return rigid(np.asarray(doc, dtype=float), where)
        except (TypeError, ValueError) as exc:
            raise TrackingFileError(f"{where}: expected a 4x4 list of numbers ({exc})") from exc
    if not isinstance(doc, dict) or "position" not in doc or "quaternion_xyzw" not in doc:
        raise TrackingFileError(f"{where}: expected camera_to_world as a 4x4 matrix or as "
                                f"position [x, y, z] (m) + quaternion_xyzw [x, y, z, w]")
    p = np.asarray(doc["position"], dtype=float).ravel()
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise TrackingFileError(f"{where}: position: expected 3 finite numbers (m), got "
                                f"{doc['position']!r}")
    try:
        q = unit_quaternion(list(np.asarray(doc["quaternion_xyzw"], dtype=float).ravel()),
                            f"{where}: quaternion_xyzw")
    except GraspdbError as exc:
        raise TrackingFileError(str(exc)) from exc
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = quat_to_matrix(np.asarray([q]))[0], p
    return T


def load_extrinsic(path) -> np.ndarray:
    """4x4 camera → world from a YAML/JSON file (``camera_to_world`` as in parse_extrinsic) or
    from an OpenCV FileStorage file holding a 4x4 ``camera_to_world`` matrix."""
    path = Path(path)
    if not path.is_file():
        raise TrackingFileError(f"{path}: no such extrinsic file")
    head = path.read_bytes()[:64].lstrip()
    if head.startswith(b"%YAML") or head.startswith(b"<?xml"):  # written by cv2.FileStorage
        fields = _fields(path)
        _, T = _first(fields, ("camera_to_world",), "camera_to_world matrix", str(path))
        return rigid(T, f"{path}: camera_to_world")
    try:
        doc = yaml.safe_load(path.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise TrackingFileError(f"{path}: not valid YAML/JSON ({exc})") from exc
    return parse_extrinsic(doc, str(path))
