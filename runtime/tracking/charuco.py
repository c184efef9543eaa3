"""Camera calibration from ChArUco board images (cv2.aruco.CharucoDetector + cv2.calibrateCamera).

OpenCV 4.7+ dropped cv2.aruco.calibrateCameraCharuco: the board's chessboard corners are
detected per image (CharucoDetector.detectBoard), matched to board coordinates
(CharucoBoard.matchImagePoints) and all views go to cv2.calibrateCamera. A view needs at
least ``min_corners`` corners that are not collinear; others are skipped with the reason.

Boards printed by OpenCV < 4.6 or calib.io with an even number of rows use the legacy
pattern (``legacy=True``); a mismatch is silent in OpenCV (markers found, no corners), so a
set of views with markers but no corners is reported as such.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graspdb.errors import InvalidValueError
from graspdb.runtime.tracking.calibration import Calibration
from graspdb.runtime.tracking.marker_map import get_dictionary


@dataclass(frozen=True)
class BoardSpec:
    """A ChArUco board: squares across × down, lengths in m, the markers' dictionary."""

    squares_x: int
    squares_y: int
    square_length: float  # m
    marker_length: float  # m, < square_length
    dictionary: str = "DICT_5X5_100"
    legacy: bool = False

    def __post_init__(self):
        if not (isinstance(self.squares_x, int) and isinstance(self.squares_y, int)
                and self.squares_x >= 3 and self.squares_y >= 3):
            raise InvalidValueError("board size", f"{self.squares_x}x{self.squares_y}",
                                    "at least 3x3 squares")
        if not (0 < self.marker_length < self.square_length):
            raise InvalidValueError("board lengths", (self.square_length, self.marker_length),
                                    "0 < marker length < square length (m)")
        n = (self.squares_x * self.squares_y) // 2
        size = get_dictionary(self.dictionary).bytesList.shape[0]
        if n > size:
            raise InvalidValueError("board dictionary", self.dictionary,
                                    f"one with at least {n} markers for a "
                                    f"{self.squares_x}x{self.squares_y} board")

    def board(self):
        import cv2

        b = cv2.aruco.CharucoBoard((self.squares_x, self.squares_y), self.square_length,
                                   self.marker_length, get_dictionary(self.dictionary))
        b.setLegacyPattern(self.legacy)
        return b


@dataclass(frozen=True)
class ViewReport:
    name: str
    corners: int  # ChArUco corners found
    markers: int  # ArUco markers found
    used: bool
    reason: str = ""
    rms_px: float | None = None  # this view's reprojection error after calibration


@dataclass(frozen=True)
class CharucoCalibration:
    calibration: Calibration  # its rms_px: over every corner of every view used
    views: tuple[ViewReport, ...]


def _gray(image):
    import cv2

    return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image


def calibrate_charuco_views(images, spec: BoardSpec, names=None, min_corners: int = 6,
                            flags: int = 0) -> CharucoCalibration:
    """Calibrate from ChArUco images (arrays, all one size); ``flags``: cv2.CALIB_* options."""
    import cv2

    board = spec.board()
    detector = cv2.aruco.CharucoDetector(board)
    names = list(names) if names is not None else [f"image {i}" for i in range(len(images))]
    obj_all, img_all, used, reports, size = [], [], [], [], None
    for name, image in zip(names, images):
        gray = _gray(np.asarray(image))
        if size is None:
            size = (gray.shape[1], gray.shape[0])
        elif (gray.shape[1], gray.shape[0]) != size:
            raise InvalidValueError(f"size of {name}", f"{gray.shape[1]}x{gray.shape[0]}",
                                    f"{size[0]}x{size[1]} like the first image")
        ch_corners, ch_ids, _, m_ids = detector.detectBoard(gray)
        n = 0 if ch_ids is None else len(ch_ids)
        nm = 0 if m_ids is None else len(m_ids)
        if n < min_corners:
            why = f"{n} corners < {min_corners}" + (
                " (markers found but no corners: legacy pattern?)" if nm and not n else "")
            reports.append(ViewReport(name, n, nm, False, why))
            continue
        if board.checkCharucoCornersCollinear(ch_ids):
            reports.append(ViewReport(name, n, nm, False, "corners collinear"))
            continue
        obj, img = board.matchImagePoints(ch_corners, ch_ids)
        obj_all.append(obj.astype(np.float32))
        img_all.append(img.astype(np.float32))
        used.append(len(reports))
        reports.append(ViewReport(name, n, nm, True))
    if len(obj_all) < 3:
        raise InvalidValueError("ChArUco views", f"{len(obj_all)} usable of {len(reports)}",
                                "at least 3 views of the board at different angles; "
                                + "; ".join(f"{r.name}: {r.reason}" for r in reports if not r.used))
    rms, K, D, rvecs, tvecs = cv2.calibrateCamera(obj_all, img_all, size, None, None,
                                                  flags=flags)
    for k, i in enumerate(used):  # per-view RMS says which image to retake
        proj, _ = cv2.projectPoints(obj_all[k], rvecs[k], tvecs[k], K, D)
        d = proj.reshape(-1, 2) - img_all[k].reshape(-1, 2)
        e = float(np.sqrt(np.mean(np.sum(d * d, axis=1))))
        r = reports[i]
        reports[i] = ViewReport(r.name, r.corners, r.markers, True, "", e)
    cal = Calibration(np.asarray(K, dtype=float), np.asarray(D, dtype=float).ravel(), size,
                      float(rms))
    return CharucoCalibration(cal, tuple(reports))


def calibrate_charuco(images, spec: BoardSpec, **kwargs) -> Calibration:
    """The Calibration from ChArUco images; its ``rms_px`` is the RMS reprojection error."""
    return calibrate_charuco_views(images, spec, **kwargs).calibration
