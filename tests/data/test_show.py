"""``paidvit data show``: a grid of augmented crops with labels drawn from the targets."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from paidvit.cli import main

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def test_show_draws_every_view_with_overlays(mini, tmp_path: Path) -> None:
    out = tmp_path / "grid.png"
    args = ["data", "show", str(mini.root), "--config", str(CONFIGS / "tiny.yaml"), "--n", "4",
            "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    grid = cv2.imread(str(out))
    tile = 224 + 2
    assert grid.shape[0] % tile == 0 and grid.shape[1] % tile == 0
    tiles = (grid.shape[0] // tile) * (grid.shape[1] // tile)
    assert tiles == 12  # 4 samples × (plain, weak, SE(2)) in G3
    b, g, r = grid[..., 0].astype(int), grid[..., 1].astype(int), grid[..., 2].astype(int)
    assert ((r > 200) & (g < 80) & (b < 80)).sum() > 100  # keypoints and x axis
    assert ((g > 180) & (r < 60) & (b < 60)).sum() > 100  # mask outline and y axis
    assert main([*args[:-2], "--out", str(tmp_path / "eval.png"), "--eval"]) == 0
    assert np.prod(cv2.imread(str(tmp_path / "eval.png")).shape[:2]) < grid.shape[0] * grid.shape[1]
