"""A camera.json that cannot be a pinhole camera is refused, naming the file and the key."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from paidvit.constants import SPEEDPLUS_CAMERA_MATRIX, SPEEDPLUS_DIST_COEFFS
from paidvit.data import check_dataset, read_camera
from paidvit.errors import UserError


def _camera(**change) -> dict:
    data = {"Nu": 1920, "Nv": 1200, "cameraMatrix": [list(r) for r in SPEEDPLUS_CAMERA_MATRIX],
            "distCoeffs": list(SPEEDPLUS_DIST_COEFFS)}  # fmt: skip
    data.update(change)
    return data


def _K(row: int, col: int, value: float) -> list[list[float]]:
    K = [list(r) for r in SPEEDPLUS_CAMERA_MATRIX]
    K[row][col] = value
    return K


BAD = {
    "K[2][2] = 0": (_camera(cameraMatrix=_K(2, 2, 0.0)), r"'cameraMatrix' must be \[\[fx, 0, cx\]"),
    "K[2][0] = 1": (_camera(cameraMatrix=_K(2, 0, 1.0)), r"'cameraMatrix' must be \[\[fx, 0, cx\]"),
    "skew": (_camera(cameraMatrix=_K(0, 1, 3.0)), r"'cameraMatrix' must be \[\[fx, 0, cx\]"),
    "fx = 0": (_camera(cameraMatrix=_K(0, 0, 0.0)), r"focal lengths fx, fy > 0, got 0"),
    "fy < 0": (_camera(cameraMatrix=_K(1, 1, -5.0)), r"focal lengths fx, fy > 0"),
    "fx NaN": (_camera(cameraMatrix=_K(0, 0, math.nan)), r"finite 3x3 matrix"),
    "cx outside": (_camera(cameraMatrix=_K(0, 2, 2500.0)), r"principal point \(2500, .*outside"),
    "cy negative": (_camera(cameraMatrix=_K(1, 2, -1.0)), r"principal point .*outside"),
    "2x2 matrix": (_camera(cameraMatrix=[[1, 0], [0, 1]]), r"finite 3x3 matrix"),
    "ragged matrix": (_camera(cameraMatrix=[[1, 0, 0], [0, 1], [0, 0, 1]]), r"bad 'cameraMatrix'"),
    "fractional Nu": (_camera(Nu=1920.5), r"'Nu' must be a whole number of pixels"),
    "Nu true": (_camera(Nu=True), r"'Nu' must be a whole number"),
    "Nu a string": (_camera(Nu="1920"), r"'Nu' must be a whole number"),
    "Nv zero": (_camera(Nv=0), r"'Nv' must be a whole number of pixels in 1\.\.65535, got 0"),
    "Nv huge": (_camera(Nv=10**6), r"'Nv' must be a whole number"),
    "Nu missing": ({k: v for k, v in _camera().items() if k != "Nu"}, r"missing key 'Nu'"),
    "4 coefficients": (_camera(distCoeffs=[0.1, 0.2, 0.0, 0.0]), r"'distCoeffs' must hold 5"),
    "NaN coefficient": (_camera(distCoeffs=[0.1, math.nan, 0, 0, 0]), r"'distCoeffs' must hold 5"),
    "inf coefficient": (_camera(distCoeffs=[0.1, 0, 0, 0, math.inf]), r"'distCoeffs' must hold 5"),
    "text coefficient": (_camera(distCoeffs=[0.1, "x", 0, 0, 0]), r"bad 'cameraMatrix' or 'dist"),
}


def _write(path: Path, data: dict) -> Path:
    path.write_text(json.dumps(data))  # NaN/inf as JSON's NaN/Infinity (Python reads them)
    return path


@pytest.mark.parametrize("case", sorted(BAD))
def test_an_impossible_camera_is_refused(tmp_path, case):
    data, message = BAD[case]
    path = _write(tmp_path / "camera.json", data)
    with pytest.raises(UserError, match=message) as info:
        read_camera(path)
    assert str(info.value).startswith(str(path)) and "\n" not in str(info.value)


@pytest.mark.parametrize("change", [{}, {"Nu": 1920.0}, {"cameraMatrix": _K(0, 2, 0.0)}])
def test_a_usable_camera_is_read(tmp_path, change):
    camera = read_camera(_write(tmp_path / "camera.json", _camera(**change)))
    assert camera.image_size == (1920, 1200) and camera.dist.shape == (5,)


def test_data_check_reports_the_camera(tmp_path):
    (tmp_path / "root").mkdir()
    _write(tmp_path / "root" / "camera.json", BAD["K[2][2] = 0"][0])
    report = check_dataset(tmp_path / "root")
    assert len(report.problems) == 1 and "must be [[fx, 0, cx]" in report.problems[0].message
