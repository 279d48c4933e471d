"""A contact sheet of any SPEED+-layout root: per domain a row of labelled samples.

Each thumbnail shows the image with the mask outline (green, where the domain has masks),
the Tango wireframe and the 11 keypoints projected with the label pose through the
camera's distortion (red), and the body origin (yellow cross). A glance shows whether
images, masks, labels and ``camera.json`` agree.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from .. import geometry
from ..constants import TANGO_KEYPOINTS_M, TANGO_WIREFRAME_EDGES
from ..data.speedplus import SampleRecord, SpeedPlusRoot, open_speedplus
from ..errors import UserError
from ..files import IMAGE_SUFFIXES, check_output_file, regular_file, write_image

SHEET_ROWS: tuple[tuple[str, str], ...] = (
    ("synthetic/train", "synthetic"),
    ("lightbox", "lightbox"),
    ("sunlamp", "sunlamp"),
)
"""(split, row title): validation looks like train, so it gets no row."""
GAP_PX = 4
MASK_BGR, KEYPOINT_BGR, ORIGIN_BGR = (80, 220, 80), (60, 60, 255), (0, 220, 255)


def _projected_keypoints(root: SpeedPlusRoot, record: SampleRecord) -> np.ndarray:
    """``(12, 2)`` distorted pixels of the 11 keypoints and the body origin."""
    R, t = geometry.speedplus_label_to_pose(
        torch.tensor(record.q_wxyz, dtype=torch.float64),
        torch.tensor(record.t_cam_obj_m, dtype=torch.float64),
    )
    x_obj = torch.tensor((*TANGO_KEYPOINTS_M, (0.0, 0.0, 0.0)), dtype=torch.float64)
    x_cam = x_obj @ R.T + t
    return geometry.project_points(x_cam, root.camera.K, root.camera.dist).numpy()


def _thumbnail(root: SpeedPlusRoot, record: SampleRecord, width: int) -> np.ndarray:
    """``(h, width, 3)`` uint8 BGR thumbnail with the overlays."""
    import cv2

    image = cv2.imread(
        str(regular_file(record.image_path, "image", root=root.enclosing_root)),
        cv2.IMREAD_GRAYSCALE,
    )
    if image is None:
        raise UserError(f"{record.image_path}: cannot read the image")
    scale = width / image.shape[1]
    height = max(1, round(image.shape[0] * scale))
    thumb = cv2.cvtColor(
        cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA), cv2.COLOR_GRAY2BGR
    )
    if record.mask_path is not None:
        mask = cv2.imread(
            str(regular_file(record.mask_path, "mask", root=root.enclosing_root)),
            cv2.IMREAD_GRAYSCALE,
        )
        if mask is not None:
            small = cv2.resize(mask, (width, height), interpolation=cv2.INTER_AREA)
            contours, _ = cv2.findContours(
                (small >= 128).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE
            )
            cv2.drawContours(thumb, contours, -1, MASK_BGR, 1, cv2.LINE_AA)
    uv = (_projected_keypoints(root, record) + 0.5) * scale - 0.5  # (12, 2) thumbnail px
    pts = np.round(uv * 16).astype(np.int32)  # 4 fractional bits for sub-pixel drawing
    for i, j in TANGO_WIREFRAME_EDGES:
        cv2.line(thumb, tuple(pts[i]), tuple(pts[j]), KEYPOINT_BGR, 1, cv2.LINE_AA, 4)
    for p in pts[:11]:
        cv2.circle(thumb, tuple(p), 2 * 16, KEYPOINT_BGR, -1, cv2.LINE_AA, 4)
    cv2.drawMarker(thumb, tuple(np.round(uv[11]).astype(int)), ORIGIN_BGR, cv2.MARKER_CROSS, 8)
    return thumb


def _pick(records: list[SampleRecord], n: int) -> list[SampleRecord]:
    """``n`` records spread evenly over the split (deterministic)."""
    if len(records) <= n:
        return records
    return [records[int(i)] for i in np.linspace(0, len(records) - 1, n).round()]


def _row(root: SpeedPlusRoot, records: list[SampleRecord], title: str, n: int, width: int):
    import cv2

    thumbs = [_thumbnail(root, r, width) for r in records]
    h = thumbs[0].shape[0]
    row = np.full((h, n * width + (n - 1) * GAP_PX, 3), 32, np.uint8)
    for k, thumb in enumerate(thumbs):
        x = k * (width + GAP_PX)
        row[:, x : x + width] = thumb[:h]
    cv2.putText(
        row, title, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 1, cv2.LINE_AA
    )
    return row


def draw_contact_sheet(
    root: str | Path, out_png: str | Path | None = None, n_per_domain: int = 4, width: int = 320
) -> Path:
    """Draw the sheet of ``root`` (any SPEED+ layout) to ``out_png`` (ROOT/contact_sheet.png).

    Rows: synthetic (train), lightbox, sunlamp — those whose label file exists and is
    non-empty; ``n_per_domain`` thumbnails of ``width`` pixels each. Returns the path.
    """
    import cv2

    if n_per_domain < 1:
        raise UserError(f"the number of samples per domain must be positive, got {n_per_domain}")
    out = Path(out_png) if out_png is not None else Path(root) / "contact_sheet.png"
    check_output_file(out, suffixes=IMAGE_SUFFIXES)
    ds = open_speedplus(root)
    rows = []
    for split, title in SHEET_ROWS:
        if ds.label_file(split).is_file():
            records = _pick(ds.split(split), n_per_domain)
            if records:
                rows.append(_row(ds, records, title, n_per_domain, width))
    if not rows:
        raise UserError(f"{root}: no labelled images to draw")
    width_px = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, GAP_PX), (0, width_px - r.shape[1]), (0, 0))) for r in rows]
    return write_image(out, np.concatenate(rows)[:-GAP_PX], [cv2.IMWRITE_PNG_COMPRESSION, 9])
