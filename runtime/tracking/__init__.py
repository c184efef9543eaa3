"""Marker-based object tracking: OpenCV ArUco markers → object poses on ``graspdb/pose/<object>``.

calibration (camera model and camera → world extrinsic files), charuco (calibrating from board
images), marker_map (which marker sits where on which object), estimator (detection and
multi-marker solvePnP), sources (camera, video, image folder), tracker (the loop that
publishes), synthetic (frames rendered from known poses, for tests and the bench).
Imports OpenCV and numpy; never casadi or torch.
"""

from __future__ import annotations

from graspdb.errors import GraspdbError


class TrackingFileError(GraspdbError):
    """A calibration, extrinsic or marker-map file that is missing or malformed.

    The message names the file, the field at fault, what was found and what is valid.
    """


class SourceError(GraspdbError):
    """A frame source (camera index, video file, image folder) that cannot be read."""
