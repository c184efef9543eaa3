"""Frame sources: image folders in natural order, video files, cameras; clear errors."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from graspdb.runtime.tracking import SourceError
from graspdb.runtime.tracking.sources import open_source


def _frame(value: int, shape=(48, 64)) -> np.ndarray:
    return np.full(shape, value, np.uint8)


def test_folder_in_natural_order_with_stamps(tmp_path):
    for i in (10, 2, 1):
        cv2.imwrite(str(tmp_path / f"frame{i}.png"), _frame(i * 10))
    (tmp_path / "notes.txt").write_text("not an image")
    src = open_source(tmp_path)
    frames = list(src)
    assert [f.name for f in frames] == ["frame1.png", "frame2.png", "frame10.png"]
    assert [int(f.image[0, 0]) for f in frames] == [10, 20, 100]
    assert [f.index for f in frames] == [0, 1, 2]
    assert all(b.stamp >= a.stamp for a, b in zip(frames, frames[1:]))
    assert "3 images" in src.description


def test_video_file(tmp_path):
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (64, 48))
    assert writer.isOpened()
    for v in (0, 100, 200, 250):
        writer.write(cv2.cvtColor(_frame(v), cv2.COLOR_GRAY2BGR))
    writer.release()
    src = open_source(str(path))
    frames = list(src)
    src.close()
    assert len(frames) == 4 and frames[0].image.shape == (48, 64, 3)
    assert abs(int(frames[2].image.mean()) - 200) < 4  # MJPG is lossy
    assert frames[0].media_time_s is not None


def test_errors_name_the_source_and_what_is_valid(tmp_path):
    with pytest.raises(SourceError, match="no such file or folder; valid: a camera index"):
        open_source(tmp_path / "missing")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(SourceError, match="no images in this folder; valid: files ending in "
                                          ".png"):
        open_source(empty)
    (tmp_path / "junk.mp4").write_bytes(b"\x00" * 1000)
    with pytest.raises(SourceError, match="cannot open this video|no frame could be decoded"):
        list(open_source(tmp_path / "junk.mp4"))
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "a.png").write_bytes(b"not a png")
    with pytest.raises(SourceError, match="a.png: OpenCV cannot read this image"):
        list(open_source(bad))
    with pytest.raises(SourceError, match="camera 57 cannot be opened"):
        open_source("57")
