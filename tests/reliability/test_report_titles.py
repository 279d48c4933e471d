"""File names are text in the report's figures: ``$…$`` is not parsed as mathtext."""

from __future__ import annotations

import numpy as np
import pytest

from paidvit.constants import SPEEDPLUS_CAMERA_MATRIX, SPEEDPLUS_DIST_COEFFS
from paidvit.eval import figures

HOSTILE = ["$x^2$.jpg", r"$\frac{a}{$.jpg", "a$b$c$.jpg", r"$\unknowncommand$.jpg", "$$.jpg"]


@pytest.mark.parametrize("name", HOSTILE)
def test_a_mathtext_file_name_draws(tmp_path, name):
    title = f"lightbox · worst · {name}"
    overlay = figures.PoseOverlay(
        image=np.full((120, 160), 40, np.uint8), K=np.array(SPEEDPLUS_CAMERA_MATRIX) / 12,
        dist=np.array(SPEEDPLUS_DIST_COEFFS), R_gt=np.eye(3), t_gt=np.array([0.0, 0.0, 8.0]),
        R_pred=np.eye(3), t_pred=np.array([0.05, 0.0, 8.1]), title=title, E_R_deg=1.0,
        E_t_m=0.1,
    )  # fmt: skip
    figures.save_png(figures.overlay_figure(overlay), tmp_path / "overlay.png")
    maps = figures.TokenMaps(crop=np.zeros((32, 32), np.float32))
    figures.save_png(figures.token_maps_figure(maps, f"{title} (input crop)"), tmp_path / "m.png")
    assert (tmp_path / "overlay.png").stat().st_size > 0 and (tmp_path / "m.png").stat().st_size
