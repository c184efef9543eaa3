"""Frames rendered from known poses: ArUco markers and ChArUco boards warped into a camera image.

For tests and the bench, where the true pose is known. Each planar square is projected with
the camera's pinhole model and its image warped in with a homography (exact for a plane),
rendered at ``supersample``× resolution and area-averaged down, so edges are anti-aliased as
a real sensor integrates them. With distortion coefficients, the ideal image is then remapped
through the distortion model (pixel by pixel: cv2.undistortPoints of the output grid).
Markers get a white quiet zone (``margin`` × side on each edge) so they are detectable on any
background. Frames are 8-bit grayscale.
"""

from __future__ import annotations

import numpy as np

from graspdb.runtime.tracking.calibration import Calibration
from graspdb.runtime.tracking.marker_map import MarkerMap, get_dictionary

_CELL_PX = 24  # pixels per marker bit in the source image: sharp after any downscaling
_undistort_maps: dict = {}  # calibration bytes → (map_x, map_y)


def _project_ideal(cal: Calibration, points_cam: np.ndarray) -> np.ndarray:
    """(N, 2) pinhole pixels (no distortion) of (N, 3) camera-frame points."""
    p = points_cam @ np.asarray(cal.camera_matrix).T
    return p[:, :2] / p[:, 2:3]


def project(cal: Calibration, points_cam: np.ndarray) -> np.ndarray:
    """(N, 2) pixels of (N, 3) camera-frame points, with the camera's distortion."""
    import cv2

    pts = np.asarray(points_cam, dtype=float).reshape(-1, 1, 3)
    out, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), cal.camera_matrix, cal.dist_coeffs)
    return out.reshape(-1, 2)


def _composite(canvas: np.ndarray, image: np.ndarray, corners_px: np.ndarray, s: int) -> None:
    """Warp ``image`` (its outer corners TL, TR, BR, BL) onto ``corners_px`` of ``canvas``."""
    import cv2

    h, w = image.shape[:2]
    src = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]],
                   dtype=np.float32)
    dst = (corners_px * s + (s - 1) / 2).astype(np.float32)  # pixel centres at s× resolution
    x0, y0 = np.floor(dst.min(axis=0)).astype(int) - 1
    x1, y1 = np.ceil(dst.max(axis=0)).astype(int) + 2
    x0, y0 = max(x0, 0), max(y0, 0)
    x1, y1 = min(x1, canvas.shape[1]), min(y1, canvas.shape[0])
    if x1 <= x0 or y1 <= y0:
        return
    H = cv2.getPerspectiveTransform(src, dst - np.float32([x0, y0]))  # only the covered box
    size = (x1 - x0, y1 - y0)
    warped = cv2.warpPerspective(image.astype(np.float32), H, size, flags=cv2.INTER_LINEAR,
                                 borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    cover = cv2.warpPerspective(np.ones((h, w), np.float32), H, size, flags=cv2.INTER_LINEAR,
                                borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    roi = canvas[y0:y1, x0:x1]
    roi *= 1.0 - cover
    roi += warped  # premultiplied by coverage: edges blend with what is behind


def marker_image(dictionary: str, marker_id: int, margin: float = 0.25) -> np.ndarray:
    """The marker's image with a white quiet zone of ``margin`` × side on each edge."""
    import cv2

    d = get_dictionary(dictionary)
    side = (d.markerSize + 2) * _CELL_PX
    pad = int(round(margin * side))
    img = cv2.aruco.generateImageMarker(d, int(marker_id), side)
    return cv2.copyMakeBorder(img, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)


def marker_placements(marker_map: MarkerMap, obj: str, T_camera_object: np.ndarray,
                      hidden=()) -> list[tuple[int, float, np.ndarray]]:
    """(id, side m, T_camera_marker) for each marker of ``obj`` not in ``hidden``."""
    return [(m.id, m.side, T_camera_object @ m.to_object())
            for m in marker_map.object(obj).markers if m.id not in hidden]


def _facing(T: np.ndarray) -> bool:
    """The square's front (+z) faces the camera and it lies in front of it."""
    return float(T[:3, 2] @ -T[:3, 3]) > 0 and T[2, 3] > 0


def _finish(canvas: np.ndarray, cal: Calibration, s: int, noise: float, blur: float,
            rng) -> np.ndarray:
    import cv2

    h, w = canvas.shape[0] // s, canvas.shape[1] // s
    if np.any(np.asarray(cal.dist_coeffs) != 0):
        # distort before the pixels integrate light, at s× resolution, as a lens does
        key = (np.asarray(cal.camera_matrix).tobytes(), np.asarray(cal.dist_coeffs).tobytes(),
               w, h, s)
        if key not in _undistort_maps:  # each distorted pixel looks up its ideal position
            hs, ws = canvas.shape
            grid = np.stack(np.meshgrid(np.arange(ws), np.arange(hs)), -1).reshape(-1, 1, 2)
            low = (grid.astype(np.float64) - (s - 1) / 2) / s
            ideal = cv2.undistortPoints(low, cal.camera_matrix, cal.dist_coeffs,
                                        P=cal.camera_matrix).reshape(hs, ws, 2) * s + (s - 1) / 2
            _undistort_maps[key] = cv2.convertMaps(ideal[..., 0].astype(np.float32),
                                                   ideal[..., 1].astype(np.float32),
                                                   cv2.CV_16SC2)
        m1, m2 = _undistort_maps[key]
        canvas = cv2.remap(canvas, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    img = cv2.resize(canvas, (w, h), interpolation=cv2.INTER_AREA) if s > 1 else canvas
    if blur > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur)
    if noise > 0:
        img = img + (rng or np.random.default_rng(0)).normal(0, noise, img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def render_markers(cal: Calibration, dictionary: str, placements, size=None,
                   background: float = 200.0, margin: float = 0.25, supersample: int = 4,
                   noise: float = 0.0, blur: float = 0.0, rng=None) -> np.ndarray:
    """A (height, width) uint8 frame with each (id, side m, T_camera_marker 4x4) placement.

    Markers facing away or behind the camera are not drawn; nearer ones cover farther ones.
    ``noise`` is a Gaussian standard deviation in grey levels, ``blur`` a sigma in pixels.
    """
    w, h = size or cal.image_size or (640, 480)
    s = int(supersample)
    canvas = np.full((h * s, w * s), float(background), np.float32)
    ordered = sorted(placements, key=lambda p: -np.linalg.norm(p[2][:3, 3]))
    for marker_id, side, T in ordered:
        T = np.asarray(T, dtype=float)
        if not _facing(T):
            continue
        img = marker_image(dictionary, marker_id, margin)
        # the quiet zone is a whole number of pixels: size the square from the image itself
        a = side / 2 * img.shape[0] / (get_dictionary(dictionary).markerSize + 2) / _CELL_PX
        local = np.array([[-a, a, 0], [a, a, 0], [a, -a, 0], [-a, -a, 0]])
        corners = _project_ideal(cal, local @ T[:3, :3].T + T[:3, 3])
        _composite(canvas, img, corners, s)
    return _finish(canvas, cal, s, noise, blur, rng)


def render_board(cal: Calibration, board, T_camera_board: np.ndarray, size=None,
                 background: float = 120.0, px_per_square: int = 120, supersample: int = 2,
                 noise: float = 0.0, rng=None) -> np.ndarray:
    """A frame showing a cv2.aruco.CharucoBoard (board frame: origin at its top-left corner,
    x along the columns, y along the rows, z into the board) on a white sheet."""
    import cv2

    w, h = size or cal.image_size or (640, 480)
    s = int(supersample)
    cols, rows = board.getChessboardSize()
    sq = board.getSquareLength()
    pad = px_per_square // 2
    img = board.generateImage((cols * px_per_square, rows * px_per_square), marginSize=0)
    img = cv2.copyMakeBorder(img, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)
    m = pad / px_per_square * sq  # the white sheet's margin, m
    x0, y0, x1, y1 = -m, -m, cols * sq + m, rows * sq + m
    local = np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]])
    T = np.asarray(T_camera_board, dtype=float)
    canvas = np.full((h * s, w * s), float(background), np.float32)
    _composite(canvas, img, _project_ideal(cal, local @ T[:3, :3].T + T[:3, 3]), s)
    return _finish(canvas, cal, s, noise, 0.0, rng)


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """4x4 camera → world for a camera at ``eye`` (m) looking at ``target``; image x right,
    y down, z along the view, with ``up`` (world) pointing up in the image."""
    eye, target, up = (np.asarray(v, dtype=float) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:  # looking along `up`: any horizontal x will do
        x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = eye
    return T


_FACES = {  # face → marker axes (x, y, z) in the object frame; z is the face's outward normal
    "+x": ((0, 1, 0), (0, 0, 1), (1, 0, 0)), "-x": ((0, -1, 0), (0, 0, 1), (-1, 0, 0)),
    "+y": ((-1, 0, 0), (0, 0, 1), (0, 1, 0)), "-y": ((1, 0, 0), (0, 0, 1), (0, -1, 0)),
    "+z": ((1, 0, 0), (0, 1, 0), (0, 0, 1)), "-z": ((-1, 0, 0), (0, 1, 0), (0, 0, -1)),
}


def cube_object(name: str, edge: float, side: float, first_id: int = 0,
                faces=("+x", "-x", "+y", "-y", "+z")) -> dict:
    """A marker-map object entry: one marker of ``side`` (m) centred on each listed face of a
    cube of ``edge`` (m) around the object origin, ids from ``first_id``."""
    from graspdb.runtime.rotations import matrix_to_quat

    markers = []
    for k, f in enumerate(faces):
        R = np.column_stack(_FACES[f]).astype(float)
        q = matrix_to_quat(R[None])[0]
        markers.append({"id": first_id + k, "side": side,
                        "position": (R[:, 2] * edge / 2).tolist(),
                        "quaternion_xyzw": [float(v) for v in q]})
    return {"name": name, "markers": markers}
