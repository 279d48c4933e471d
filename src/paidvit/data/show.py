"""Pictures of training samples: labels must visibly follow the pixels.

Each tile is one view of a sample as the model sees it (de-normalised), with the mask
target's outline (green), and, drawn from the *targets* through
:func:`~paidvit.geometry.recover_pose`, the Tango wireframe and keypoints (red) and the
body axes x, y, z (red, green, blue, 0.5 m).
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import torch

from ..constants import TANGO_KEYPOINTS_M, TANGO_WIREFRAME_EDGES
from ..files import IMAGE_SUFFIXES, check_output_file, write_image
from ..geometry import recover_pose
from .dataset import PoseDataset, View
from .views import points_in_input

_AXES_M = 0.5
_POINTS = torch.tensor(
    (*TANGO_KEYPOINTS_M, (0, 0, 0), (_AXES_M, 0, 0), (0, _AXES_M, 0), (0, 0, _AXES_M)),
    dtype=torch.float64,
)
_AXIS_COLOURS = ((0, 0, 255), (0, 200, 0), (255, 80, 0))  # BGR: x red, y green, z blue
_KIND_NAMES = {"plain": "plain", "weak": "weak", "rotated": "SE(2)"}


def _tile(view: View, dataset: PoseDataset, tile_px: int, label: str) -> np.ndarray:
    """One view drawn at ``tile_px`` pixels (BGR uint8)."""
    mean, std = dataset._mean[0, 0, 0], dataset._std[0, 0, 0]
    gray = np.clip((view["image"][0].numpy() * std + mean) * 255, 0, 255).astype(np.uint8)
    tile = cv2.cvtColor(cv2.resize(gray, (tile_px, tile_px), interpolation=cv2.INTER_NEAREST),
                        cv2.COLOR_GRAY2BGR)  # fmt: skip
    if bool(view["has_mask"]):
        mask = cv2.resize(view["mask"][0].numpy().astype(np.uint8), (tile_px, tile_px),
                          interpolation=cv2.INTER_NEAREST)  # fmt: skip
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        cv2.drawContours(tile, contours, -1, (0, 220, 0), 1)
    f64 = {k: v.double() for k, v in view.items() if v.is_floating_point()}
    R, t = recover_pose(f64["U"], f64["r6d"], f64["K"], f64["dist"], f64["crop"],
                        dataset.depth_ref_m, dataset.rotation_target)  # fmt: skip
    uv = points_in_input(_POINTS, R, t, f64["K"], f64["dist"], f64["crop"], dataset.img_size)
    px = ((uv + 0.5) * tile_px / dataset.img_size - 0.5).numpy()
    pts = [(int(round(x)), int(round(y))) for x, y in px]
    for i, j in TANGO_WIREFRAME_EDGES:
        cv2.line(tile, pts[i], pts[j], (60, 60, 255), 1, cv2.LINE_AA)
    for p in pts[:11]:
        cv2.circle(tile, p, 2, (0, 0, 255), -1, cv2.LINE_AA)
    for axis, colour in enumerate(_AXIS_COLOURS):
        cv2.arrowedLine(tile, pts[11], pts[12 + axis], colour, 2, cv2.LINE_AA, tipLength=0.15)
    cv2.putText(tile, label, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 255, 255), 1,
                cv2.LINE_AA)  # fmt: skip
    return tile


def sample_grid(dataset: PoseDataset, indices: list[int], tile_px: int = 224) -> np.ndarray:
    """A BGR grid of every view of the given samples: one row-block per sample."""
    tiles = []
    for index in indices:
        sample = dataset[index]
        for kind in ("plain", "weak", "rotated"):
            if sample[kind] is not None:
                label = f"{sample['filename']} {_KIND_NAMES[kind]}"
                tiles.append(_tile(sample[kind], dataset, tile_px, label))
    views = len(tiles) // max(len(indices), 1)
    cols = views * max(1, round(math.sqrt(len(indices) / views)))
    rows = -(-len(tiles) // cols)
    grid = np.full((rows * (tile_px + 2), cols * (tile_px + 2), 3), 40, np.uint8)
    for k, tile in enumerate(tiles):
        r, c = divmod(k, cols)
        grid[r * (tile_px + 2) : r * (tile_px + 2) + tile_px,
             c * (tile_px + 2) : c * (tile_px + 2) + tile_px] = tile  # fmt: skip
    return grid


def write_sample_grid(dataset: PoseDataset, indices: list[int], out: str | Path) -> Path:
    """Draw :func:`sample_grid` into an image file (PNG or JPEG by suffix), atomically."""
    check_output_file(out, suffixes=IMAGE_SUFFIXES)
    return write_image(out, sample_grid(dataset, indices, max(224, dataset.img_size)))
