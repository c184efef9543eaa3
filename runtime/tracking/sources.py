"""Frames from a camera index, a video file or a folder of images, with clear errors.

``open_source("0")`` opens camera 0 (cv2.VideoCapture); a file opens as a video (whatever
OpenCV's FFmpeg backend decodes); a folder yields its images in natural order (frame2 before
frame10). Every frame is stamped with the wall-clock time it was read (s, Unix epoch): for a
camera that is when it was seen, give or take the driver's buffering; a file has no true
capture time, so replaying one stamps its frames as they are replayed.
"""

from __future__ import annotations

import re
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from graspdb.runtime.tracking import SourceError

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".webp")
_CAMERA_RETRIES = 30  # consecutive failed reads before a camera counts as gone


@dataclass(frozen=True, eq=False)
class Frame:
    image: np.ndarray  # uint8, BGR (h, w, 3) or grayscale (h, w)
    stamp: float  # s, Unix epoch, when it was read
    index: int  # 0, 1, … in this source
    name: str  # file name, or "camera 0"
    media_time_s: float | None = None  # position in a video file, s


def _natural(path: Path):
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", path.name)]


class ImageFolder:
    """The images of a folder, in natural order; an unreadable image is an error."""

    def __init__(self, folder):
        self.folder = Path(folder)
        self.paths = sorted((p for p in self.folder.iterdir()
                             if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES), key=_natural)
        if not self.paths:
            raise SourceError(f"{self.folder}: no images in this folder; valid: files ending in "
                              f"{', '.join(IMAGE_SUFFIXES)}")
        self.description = f"{len(self.paths)} images in {self.folder}"

    def __iter__(self) -> Iterator[Frame]:
        import cv2

        for i, p in enumerate(self.paths):
            img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
            if img is None:
                raise SourceError(f"{p}: OpenCV cannot read this image (corrupt or not an image)")
            if img.dtype != np.uint8:  # 16-bit PNGs and the like: scale to 8 bits
                img = cv2.convertScaleAbs(img, alpha=255.0 / max(float(img.max()), 1.0))
            if img.ndim == 3 and img.shape[2] == 4:
                img = cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
            yield Frame(img, time.time(), i, p.name)

    def close(self) -> None:
        pass


class Capture:
    """A camera (by index) or a video file through cv2.VideoCapture."""

    def __init__(self, target, name: str):
        import cv2

        self.name, self.is_camera = name, isinstance(target, int)
        self._cap = cv2.VideoCapture(target)
        if not self._cap.isOpened():
            self._cap.release()
            if self.is_camera:
                raise SourceError(f"camera {target} cannot be opened (no such device, or it is "
                                  "in use); valid: the index of a connected camera (0, 1, …)")
            raise SourceError(f"{target}: OpenCV cannot open this video (unknown format or "
                              "codec); valid: a video FFmpeg decodes, or a folder of images")
        w = int(self._cap.get(cv2.CAP_PROP_FRAME_WIDTH))
        h = int(self._cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        self.description = f"{name} ({w}x{h})"

    def __iter__(self) -> Iterator[Frame]:
        import cv2

        i, failures = 0, 0
        while self._cap.isOpened():
            ok, img = self._cap.read()
            stamp = time.time()
            if not ok or img is None:
                if not self.is_camera:
                    break  # end of the file
                failures += 1
                if failures >= _CAMERA_RETRIES:
                    raise SourceError(f"{self.name}: {failures} reads in a row failed "
                                      "(camera unplugged?)")
                continue
            failures = 0
            pos = None if self.is_camera else self._cap.get(cv2.CAP_PROP_POS_MSEC) / 1e3
            yield Frame(img, stamp, i, self.name, pos)
            i += 1
        if i == 0 and not self.is_camera:
            raise SourceError(f"{self.name}: no frame could be decoded")

    def close(self) -> None:
        self._cap.release()


def open_source(spec):
    """A frame source from a camera index (int or digits), a video file or an image folder."""
    if isinstance(spec, int) or (isinstance(spec, str) and spec.strip().isdigit()):
        index = int(spec)
        return Capture(index, f"camera {index}")
    path = Path(str(spec))
    if path.is_dir():
        return ImageFolder(path)
    if path.is_file():
        return Capture(str(path), str(path))
    raise SourceError(f"{spec}: no such file or folder; valid: a camera index (0, 1, …), a "
                      "video file, or a folder of images")
