"""Object poses from one frame: ArUco detection, then one solvePnP per object over all its
visible markers, the RMS reprojection error, rejection above a threshold, optional smoothing.

Pose convention: object frame → world (position m, quaternion x y z w), through
T_world_object = T_camera_to_world · T_camera_object. An object none of whose markers is seen
gets no pose at all in that frame: nothing stale is ever returned as new.

Solvers: one visible marker → SOLVEPNP_IPPE_SQUARE in the marker's own frame (its two
solutions; the lower reprojection error wins), then marker → object; several → SOLVEPNP_SQPNP
(global, planar or not) on the 4 corners of every visible marker in the object frame, refined
by Levenberg–Marquardt (cv2.solvePnPRefineLM). Markers seen more than 70° off face-on, and
with 3 or more in view one that disagrees with the others, are left out while others remain
(``ObjectPose.dropped``). Corners come from runtime/tracking/corners.py by default.
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass

import numpy as np

from graspdb.errors import InvalidValueError, UnknownNameError
from graspdb.runtime.rotations import matrix_to_quat, quat_to_matrix
from graspdb.runtime.tracking.calibration import Calibration, rigid
from graspdb.runtime.tracking.corners import refine_corners
from graspdb.runtime.tracking.marker_map import MarkerMap, get_dictionary
from graspdb.runtime.tracking.smoothing import PoseSmoother

# corner refinement: OpenCV's methods, and "edges": SUBPIX then a line fit to each edge
# (runtime/tracking/corners.py says why: OpenCV's corners sit inside the true ones)
REFINEMENTS = {"none": "CORNER_REFINE_NONE", "subpix": "CORNER_REFINE_SUBPIX",
               "contour": "CORNER_REFINE_CONTOUR", "apriltag": "CORNER_REFINE_APRILTAG",
               "edges": "CORNER_REFINE_SUBPIX"}


@dataclass(frozen=True)
class EstimatorConfig:
    max_reprojection_error_px: float = 2.0  # RMS over the corners used; above: rejected
    smoothing: float | None = None  # α in (0, 1): weight of the new measurement; None: off
    smoothing_reset_s: float = 0.5  # a gap longer than this restarts the filter
    corner_refinement: str = "edges"  # edges, subpix, contour, apriltag, none
    # markers seen this far off their normal are left out while others are seen closer to
    # face-on: their corners are foreshortened to a few pixels and drag the pose (mm, °)
    max_view_angle_deg: float = 70.0

    def __post_init__(self):
        e = self.max_reprojection_error_px
        if not (isinstance(e, (int, float)) and np.isfinite(e) and e > 0):
            raise InvalidValueError("max reprojection error", e, "a number of pixels > 0")
        a = self.smoothing
        if a is not None and not (isinstance(a, (int, float)) and 0 < a <= 1):
            raise InvalidValueError("smoothing", a, "α in (0, 1] (1: no smoothing) or None")
        if self.corner_refinement not in REFINEMENTS:
            raise UnknownNameError("corner refinement", self.corner_refinement, REFINEMENTS)


@dataclass(frozen=True)
class ObjectPose:
    """One object's pose in a frame (object → world) and how it was measured."""

    object: str
    position: tuple[float, float, float]  # m, world
    quaternion_xyzw: tuple[float, float, float, float]  # object → world
    camera_position: tuple[float, float, float]  # m, the same pose in the camera frame
    camera_quaternion_xyzw: tuple[float, float, float, float]  # object → camera
    reprojection_error_px: float  # RMS over the 4 corners of each marker used (this frame)
    markers: tuple[int, ...]
    dropped: tuple[int, ...] = ()  # seen, but outvoted by the others (see _object_pose)
    smoothed: bool = False


@dataclass(frozen=True)
class Rejection:
    object: str
    markers: tuple[int, ...]
    reprojection_error_px: float
    reason: str


@dataclass(frozen=True)
class FrameEstimate:
    stamp: float  # s, the frame's time
    poses: tuple[ObjectPose, ...]
    rejected: tuple[Rejection, ...]
    detected_ids: tuple[int, ...]  # every marker found, mapped or not
    unknown_ids: tuple[int, ...]  # found but in no object of the marker map
    detect_s: float  # time in cv2.aruco detection
    pose_s: float  # time in solvePnP, reprojection and smoothing


def _transform(rvec, tvec) -> np.ndarray:
    import cv2

    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.asarray(rvec, dtype=float))[0]
    T[:3, 3] = np.ravel(tvec)
    return T


class Estimator:
    """Detects markers and estimates every mapped object's pose in a frame.

    Holds the smoothing state, so use one Estimator per camera stream.
    """

    def __init__(self, calibration: Calibration, marker_map: MarkerMap,
                 config: EstimatorConfig = EstimatorConfig(), camera_to_world=None):
        import cv2

        self.cal, self.map, self.config = calibration, marker_map, config
        self.camera_to_world = np.eye(4) if camera_to_world is None else \
            rigid(camera_to_world, "camera_to_world")
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = getattr(cv2.aruco, REFINEMENTS[config.corner_refinement])
        dictionary = get_dictionary(marker_map.dictionary)
        self._bits = dictionary.markerSize + 2  # cells across, black border included
        self._detector = cv2.aruco.ArucoDetector(dictionary, params)
        self._by_id = marker_map.by_id()
        self._index: dict[int, int] = {}  # marker id → row in this frame's detections
        self._smoother = None if config.smoothing in (None, 1) else \
            PoseSmoother(config.smoothing, config.smoothing_reset_s)

    def detect(self, image) -> tuple[np.ndarray, np.ndarray]:
        """(ids (N,), corners (N, 4, 2) pixels TL TR BR BL) of the markers in ``image``."""
        import cv2

        if image.ndim == 3:
            image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        size = self.cal.image_size
        if size is not None and (image.shape[1], image.shape[0]) != tuple(size):
            raise InvalidValueError("frame size", f"{image.shape[1]}x{image.shape[0]}",
                                    f"{size[0]}x{size[1]}, the size the camera was calibrated at")
        corners, ids, _ = self._detector.detectMarkers(image)
        if ids is None or len(ids) == 0:
            return np.zeros(0, int), np.zeros((0, 4, 2))
        corners = np.asarray(corners, dtype=float).reshape(-1, 4, 2)
        if self.config.corner_refinement == "edges":
            corners = refine_corners(image, corners, self._bits, self.cal.camera_matrix,
                                     self.cal.dist_coeffs)
        return ids.ravel().astype(int), corners

    def _solve(self, obj_pts: np.ndarray, img_pts: np.ndarray, single) -> np.ndarray:
        """T_camera_object from stacked (4N, 3) object points and (4N, 2) pixels."""
        import cv2

        K, D = self.cal.camera_matrix, self.cal.dist_coeffs
        if single is not None:  # IPPE_SQUARE wants the marker's own corners, in this order
            local = np.array([[-1, 1, 0], [1, 1, 0], [1, -1, 0], [-1, -1, 0]]) * single.side / 2
            n, rvecs, tvecs, errs = cv2.solvePnPGeneric(local, img_pts, K, D,
                                                        flags=cv2.SOLVEPNP_IPPE_SQUARE)
            best = int(np.argmin(np.ravel(errs))) if n > 1 else 0
            return _transform(rvecs[best], tvecs[best]) @ np.linalg.inv(single.to_object())
        ok, rvec, tvec = cv2.solvePnP(obj_pts, img_pts, K, D, flags=cv2.SOLVEPNP_SQPNP)
        if not ok:
            raise InvalidValueError("solvePnP", "no solution", "a well-conditioned view")
        rvec, tvec = cv2.solvePnPRefineLM(obj_pts, img_pts, K, D, rvec, tvec)
        return _transform(rvec, tvec)

    def _residuals(self, T: np.ndarray, obj_pts: np.ndarray, img_pts: np.ndarray) -> np.ndarray:
        """(N,) squared pixel distances between projected and detected corners."""
        import cv2

        rvec = cv2.Rodrigues(T[:3, :3])[0]
        proj, _ = cv2.projectPoints(obj_pts, rvec, T[:3, 3], self.cal.camera_matrix,
                                    self.cal.dist_coeffs)
        return np.sum((proj.reshape(-1, 2) - img_pts) ** 2, axis=1)

    def _fit(self, specs: list, image_corners: np.ndarray):
        """(T_camera_object, per-marker RMS px, overall RMS px) over ``specs``."""
        obj_pts = np.concatenate([m.corners() for m in specs])
        img_pts = image_corners[[self._index[m.id] for m in specs]].reshape(-1, 2)
        T = self._solve(obj_pts, img_pts, specs[0] if len(specs) == 1 else None)
        sq = self._residuals(T, obj_pts, img_pts)
        return T, np.sqrt(sq.reshape(-1, 4).mean(axis=1)), float(np.sqrt(sq.mean()))

    def _object_pose(self, specs: list, image_corners: np.ndarray):
        """(T_camera_object, RMS px, markers used, markers dropped) from the visible markers.

        With 3 or more markers and an RMS above a quarter of the limit, each marker is left
        out in turn: if the others then agree (RMS under half the limit) and the one left out
        misses by more than the limit, it is dropped (a bad detection at a grazing angle, a
        marker that moved on the object) and the search repeats while 3 remain. With 2 that
        disagree nobody can tell which is wrong, so the RMS decides acceptance.
        """
        limit = self.config.max_reprojection_error_px
        specs, dropped = list(specs), []
        oblique = [m for m in specs if self._view_angle(m, image_corners) >
                   self.config.max_view_angle_deg]
        if oblique and len(oblique) < len(specs):
            dropped = [m.id for m in oblique]
            specs = [m for m in specs if m not in oblique]
        T, _, rms = self._fit(specs, image_corners)
        while len(specs) >= 3 and rms > 0.25 * limit:
            best = None
            for k in range(len(specs)):
                rest = specs[:k] + specs[k + 1:]
                T_k, _, rms_k = self._fit(rest, image_corners)
                if best is None or rms_k < best[2]:
                    best = (k, T_k, rms_k)
            k, T_k, rms_k = best
            left_out = self._fit_residual(T_k, specs[k], image_corners)
            if not (rms_k < 0.5 * limit and left_out > limit):
                break
            dropped.append(specs.pop(k).id)
            T, rms = T_k, rms_k
        return T, rms, tuple(sorted(m.id for m in specs)), tuple(sorted(dropped))

    def _view_angle(self, spec, image_corners: np.ndarray) -> float:
        """Degrees between a marker's normal and the line of sight to it, from its own corners
        (IPPE: both of its ambiguous solutions tilt by about the same angle)."""
        img = image_corners[self._index[spec.id]].reshape(-1, 2)
        T = self._solve(None, img, spec) @ spec.to_object()  # marker → camera
        c = T[:3, 3]
        return float(np.degrees(np.arccos(np.clip(T[:3, 2] @ -c / np.linalg.norm(c), -1, 1))))

    def _fit_residual(self, T: np.ndarray, spec, image_corners: np.ndarray) -> float:
        """RMS px of one marker's corners under pose T."""
        img = image_corners[self._index[spec.id]].reshape(-1, 2)
        return float(np.sqrt(self._residuals(T, spec.corners(), img).mean()))

    def estimate(self, image, stamp: float | None = None) -> FrameEstimate:
        """Every mapped object's pose in ``image`` (seen at ``stamp``, s; default: now)."""
        stamp = time.time() if stamp is None else float(stamp)
        t0 = time.perf_counter()
        ids, corners = self.detect(image)
        t1 = time.perf_counter()
        counts = Counter(int(i) for i in ids)
        self._index = {int(i): k for k, i in enumerate(ids)}
        groups: dict[str, list] = {}
        repeated: dict[str, list[int]] = {}
        for mid in self._index:
            if mid in self._by_id:
                obj, spec = self._by_id[mid]
                if counts[mid] > 1:  # one id twice in view: which one is on the object?
                    repeated.setdefault(obj, []).append(mid)
                else:
                    groups.setdefault(obj, []).append(spec)
        poses, rejected = [], []
        for obj in repeated.keys() - groups.keys():
            rejected.append(Rejection(obj, tuple(sorted(repeated[obj])), float("nan"),
                                      "marker id seen more than once in the frame"))
        limit = self.config.max_reprojection_error_px
        for obj, specs in groups.items():
            try:
                T_co, err, used, dropped = self._object_pose(specs, corners)
            except (InvalidValueError, np.linalg.LinAlgError) as exc:
                rejected.append(Rejection(obj, tuple(sorted(m.id for m in specs)),
                                          float("nan"), f"no pose: {exc}"))
                continue
            if not np.isfinite(err) or err > limit or T_co[2, 3] <= 0:
                why = ("object behind the camera" if T_co[2, 3] <= 0 else
                       f"reprojection error {err:.2f} px > {limit:g} px")
                rejected.append(Rejection(obj, used, err, why))
                continue
            poses.append(self._pose(obj, T_co, err, used, dropped, stamp))
        return FrameEstimate(stamp, tuple(poses), tuple(rejected), tuple(int(i) for i in ids),
                             tuple(sorted({int(i) for i in ids} - self._by_id.keys())),
                             t1 - t0, time.perf_counter() - t1)

    def _pose(self, obj: str, T_co: np.ndarray, err: float, used, dropped,
              stamp: float) -> ObjectPose:
        T_wo = self.camera_to_world @ T_co
        p, q = T_wo[:3, 3], matrix_to_quat(T_wo[None, :3, :3])[0]
        smoothed = False
        if self._smoother is not None:
            p, q, smoothed = self._smoother.update(obj, p, q, stamp)
            # the camera-frame pose follows the smoothed world pose
            T_wo = np.eye(4)
            T_wo[:3, :3], T_wo[:3, 3] = quat_to_matrix(q[None])[0], p
            T_co = np.linalg.inv(self.camera_to_world) @ T_wo
        qc = matrix_to_quat(T_co[None, :3, :3])[0]
        return ObjectPose(obj, tuple(map(float, p)), tuple(map(float, q)),
                          tuple(map(float, T_co[:3, 3])), tuple(map(float, qc)), err, used,
                          dropped, smoothed)
