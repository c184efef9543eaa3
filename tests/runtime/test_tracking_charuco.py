"""ChArUco calibration from rendered board images recovers the camera that rendered them."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from graspdb.cli import main
from graspdb.errors import InvalidValueError
from graspdb.runtime.tracking.calibration import check_calibration, load_calibration
from graspdb.runtime.tracking.charuco import BoardSpec, calibrate_charuco, calibrate_charuco_views
from graspdb.runtime.tracking.synthetic import render_board

TRUE = check_calibration([[612.0, 0, 324.0], [0, 608.0, 236.0], [0, 0, 1]],
                         [-0.12, 0.04, 0.0, 0.0, 0.0], (640, 480))
SPEC = BoardSpec(7, 5, 0.04, 0.03, "DICT_5X5_100")


def _views(n: int = 10, seed: int = 0) -> list[np.ndarray]:
    """The board tilted up to ±35° at 0.45–0.7 m, anywhere near the image centre."""
    rng = np.random.default_rng(seed)
    board, (w, h) = SPEC.board(), (7 * 0.04, 5 * 0.04)
    images = []
    for _ in range(n):
        R = Rotation.from_euler("xyz", [rng.uniform(-35, 35), rng.uniform(-35, 35),
                                        rng.uniform(-20, 20)], degrees=True).as_matrix()
        T = np.eye(4)
        T[:3, :3] = R
        centre = [rng.uniform(-0.05, 0.05), rng.uniform(-0.04, 0.04), rng.uniform(0.45, 0.7)]
        T[:3, 3] = centre - R @ [w / 2, h / 2, 0]
        images.append(render_board(TRUE, board, T, noise=1.5, rng=rng))
    return images


@pytest.fixture(scope="module")
def views():
    return _views()


def test_focal_length_and_principal_point_recovered(views):
    cal = calibrate_charuco(views, SPEC)
    fx, fy = cal.focal
    assert fx == pytest.approx(612.0, rel=0.01) and fy == pytest.approx(608.0, rel=0.01)
    np.testing.assert_allclose(cal.camera_matrix[:2, 2], [324.0, 236.0], atol=3.0)
    assert cal.dist_coeffs[0] == pytest.approx(-0.12, abs=0.04)
    assert cal.rms_px < 0.3 and cal.image_size == (640, 480)


def test_views_without_the_board_are_skipped_and_too_few_refused(views):
    blank = np.full((480, 640), 128, np.uint8)
    res = calibrate_charuco_views(views[:4] + [blank], SPEC, names=list("abcde"))
    assert [v.used for v in res.views] == [True] * 4 + [False]
    assert res.views[4].reason == "0 corners < 6" and all(v.rms_px < 0.3 for v in res.views[:4])
    with pytest.raises(InvalidValueError, match="at least 3 views"):
        calibrate_charuco(views[:2] + [blank], SPEC)
    with pytest.raises(InvalidValueError, match="like the first image"):
        calibrate_charuco([views[0], cv2.resize(views[1], (320, 240))], SPEC)
    with pytest.raises(InvalidValueError, match="0 < marker length < square length"):
        BoardSpec(7, 5, 0.03, 0.04)


def test_cli_calibrate_writes_a_readable_file(tmp_path, views, capsys):
    folder = tmp_path / "board"
    folder.mkdir()
    for i, img in enumerate(views[:6]):
        cv2.imwrite(str(folder / f"view{i}.png"), img)
    out = tmp_path / "cam.yaml"
    assert main(["track", "calibrate", "--images", str(folder), "--board", "7x5", "--square",
                 "0.04", "--marker", "0.03", "--dictionary", "DICT_5X5_100",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "6 of 6 views used" in text and "RMS reprojection error" in text
    cal = load_calibration(out)
    assert cal.focal[0] == pytest.approx(612.0, rel=0.02) and cal.rms_px < 0.3
    assert main(["track", "calibrate", "--images", str(folder), "--board", "7by5", "--square",
                 "0.04", "--marker", "0.03", "--out", str(out)]) == 2
    assert "COLSxROWS" in capsys.readouterr().err
