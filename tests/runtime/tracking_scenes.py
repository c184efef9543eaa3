"""Scenes for the tracking tests: a camera, a marker map and frames rendered from known poses.

(A module of its own, not conftest.py, so that test modules can import it.)
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from graspdb.runtime.tracking.calibration import check_calibration
from graspdb.runtime.tracking.marker_map import parse_marker_map
from graspdb.runtime.tracking.synthetic import cube_object, look_at, marker_placements, render_markers

DICT = "DICT_4X4_50"
# 640x480, 60° horizontal field of view, principal point at the image centre
CAL = check_calibration([[554.3, 0, 319.5], [0, 554.3, 239.5], [0, 0, 1]], np.zeros(5),
                        (640, 480))
CAL_DISTORTED = check_calibration(CAL.camera_matrix, [-0.18, 0.06, 0.0005, -0.0003, 0.0],
                                  (640, 480))
MAP_DOC = {"dictionary": DICT, "objects": [
    cube_object("cube", 0.08, 0.05, first_id=0),  # ids 0–4 on five faces of an 8 cm cube
    {"name": "plate", "markers": [  # two 4 cm markers side by side on one plane
        {"id": 10, "side": 0.04, "position": [-0.03, 0, 0]},
        {"id": 11, "side": 0.04, "position": [0.03, 0, 0]}]},
]}
MAP = parse_marker_map(MAP_DOC, "test map")


def pose(position, euler_xyz_deg=(0, 0, 0)) -> np.ndarray:
    """4x4 object → world from a position (m) and xyz Euler angles (degrees)."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", euler_xyz_deg, degrees=True).as_matrix()
    T[:3, 3] = position
    return T


def camera_at(distance: float, elevation_deg: float, azimuth_deg: float,
              target=(0.0, 0.0, 0.0)) -> np.ndarray:
    """4x4 camera → world for a camera ``distance`` m from ``target``, looking at it."""
    e, a = np.radians(elevation_deg), np.radians(azimuth_deg)
    eye = np.asarray(target) + distance * np.array(
        [np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    return look_at(eye, target, up=(0, 0, 1) if elevation_deg < 80 else (1, 0, 0))


def render(objects: dict, T_world_camera: np.ndarray, cal=CAL, marker_map=MAP, hidden=(),
           noise: float = 2.0, seed: int = 0) -> np.ndarray:
    """A frame of ``objects`` ({name: T_world_object}) seen from ``T_world_camera``."""
    T_cw = np.linalg.inv(T_world_camera)
    placements = [p for name, T in objects.items()
                  for p in marker_placements(marker_map, name, T_cw @ T, hidden)]
    return render_markers(cal, marker_map.dictionary, placements, margin=0.3, noise=noise,
                          rng=np.random.default_rng(seed))


def errors(estimated_position, estimated_quaternion, T_true: np.ndarray) -> tuple[float, float]:
    """(translation error mm, rotation error degrees) of a pose against the 4x4 truth."""
    dt = np.linalg.norm(np.asarray(estimated_position) - T_true[:3, 3]) * 1e3
    R = Rotation.from_quat(estimated_quaternion).as_matrix()
    dR = Rotation.from_matrix(R.T @ T_true[:3, :3]).magnitude()
    return float(dt), float(np.degrees(dR))
