"""Pass 1: mask → box mapping, the whole-image crop, localisation with an oracle mask."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from torch import nn

from paidvit.errors import UserError
from paidvit.geometry import box_iou
from paidvit.inference import InputSpec, MaskBoxSource, localize, mask_to_box, whole_image_crop

SPEC = InputSpec(64, (0.5, 0.5, 0.5), (0.25, 0.25, 0.25))


def test_whole_image_crop_is_centred_square_of_the_long_side():
    crop = whole_image_crop((1920, 1200))
    torch.testing.assert_close(crop, torch.tensor([959.5, 599.5, 1920.0], dtype=torch.float64))
    assert whole_image_crop((300, 500))[2] == 500


def _logits_with_rectangles(size: int, rects: list[tuple[int, int, int, int]]) -> torch.Tensor:
    """(1, 1, size, size) logits: +10 inside the given (r0, r1, c0, c1) blocks, −10 elsewhere."""
    m = torch.full((1, 1, size, size), -10.0)
    for r0, r1, c0, c1 in rects:
        m[..., r0:r1, c0:c1] = 10.0
    return m


def test_mask_to_box_maps_the_largest_component_back_to_the_image():
    crop = torch.tensor([[959.5, 599.5, 1920.0]], dtype=torch.float64)
    # Mask at the input resolution (no upsampling): one pixel = 30 image pixels.
    logits = _logits_with_rectangles(64, [(20, 30, 10, 26), (50, 52, 50, 52)])
    boxes, found = mask_to_box(logits, crop, (1920, 1200), out_size=64)
    assert bool(found[0])
    px = 1920 / 64
    x0, y0 = 959.5 - 960.0, 599.5 - 960.0  # continuous top-left of the crop square
    want = torch.tensor([x0 + 10 * px, y0 + 20 * px, x0 + 26 * px, y0 + 30 * px])
    torch.testing.assert_close(boxes[0], want.double(), atol=1e-9, rtol=0)


def test_mask_to_box_upsamples_and_clips_to_the_image():
    crop = torch.tensor([[99.5, 49.5, 200.0]], dtype=torch.float64)  # 200 × 100 image
    logits = _logits_with_rectangles(16, [(0, 16, 0, 16)])  # all target, also the padding
    boxes, found = mask_to_box(logits, crop, (200, 100), out_size=64)
    torch.testing.assert_close(boxes[0], torch.tensor([-0.5, -0.5, 199.5, 99.5]).double())


def test_empty_mask_is_not_found():
    crop = torch.tensor([[50.0, 50.0, 100.0]] * 2, dtype=torch.float64)
    logits = torch.cat((_logits_with_rectangles(8, []), _logits_with_rectangles(8, [(1, 3, 1, 3)])))
    boxes, found = mask_to_box(logits, crop, [(100, 100), (100, 100)], out_size=32)
    assert found.tolist() == [False, True]
    assert torch.isnan(boxes[0]).all() and torch.isfinite(boxes[1]).all()


class OracleModel(nn.Module):
    """Stands in for PaidViT: mask logits say "bright input pixel" at 1/4 resolution."""

    def __init__(self, with_mask_head: bool = True) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.ones(()))
        self.mask_head = nn.Identity() if with_mask_head else None

    def forward(self, image, with_mask=False, with_aux=False):
        gray = image[:, :1] * SPEC.std[0] + SPEC.mean[0]  # undo the normalisation
        small = F.avg_pool2d(gray, 4)  # (B, 1, 16, 16), like the 4× patch-grid mask
        logits = 40 * (small - 0.5) * self.weight if with_mask else None
        return SimpleNamespace(mask_logits=logits)


@pytest.mark.parametrize("size", [(1920, 1200), (640, 960)])
def test_localize_finds_a_bright_target(size):
    w, h = size
    rng = np.random.default_rng(0)
    images, truths = [], []
    for _ in range(3):
        bw, bh = rng.uniform(0.15, 0.4) * w, rng.uniform(0.15, 0.4) * h
        x1, y1 = rng.uniform(0, w - bw), rng.uniform(0, h - bh)
        gray = np.zeros((h, w), np.float32)
        gray[math.ceil(y1) : math.floor(y1 + bh), math.ceil(x1) : math.floor(x1 + bw)] = 1.0
        images.append(gray)
        truths.append([x1, y1, x1 + bw, y1 + bh])
    loc = localize(OracleModel(), images, SPEC)
    assert loc.found.all()
    iou = box_iou(loc.boxes, torch.tensor(truths, dtype=torch.float64))
    assert iou.min() > 0.85, iou  # a mask pixel is max(W, H)/16 image pixels here
    assert loc.crops.shape == (3, 3)


def test_localize_needs_a_mask_head():
    with pytest.raises(UserError, match="--bbox"):
        localize(OracleModel(with_mask_head=False), [np.zeros((10, 10), np.float32)], SPEC)


def test_mask_box_source_falls_back_to_the_whole_image():
    lit = np.zeros((120, 200), np.float32)
    lit[30:90, 50:150] = 1.0
    source = MaskBoxSource(OracleModel(), SPEC)
    boxes = source.boxes([None, None], [lit, np.zeros_like(lit)])
    assert box_iou(boxes[0], torch.tensor([50.0, 30.0, 150.0, 90.0]).double()) > 0.8
    torch.testing.assert_close(boxes[1], torch.tensor([-0.5, -0.5, 199.5, 119.5]).double())
    assert source.missed == 1


class TruePoseModel(OracleModel):
    """OracleModel whose pose head 'recovers' a fixed pose whatever the crop, recording the
    crops it was given (refinement: the box becomes that pose's keypoint box)."""

    def __init__(self, R: torch.Tensor, t: torch.Tensor) -> None:
        super().__init__()
        self.R, self.t, self.crops = R, t, []

    def forward(self, image, with_mask=False, with_aux=False):
        out = super().forward(image, with_mask=with_mask)
        out.pose = torch.zeros(image.shape[0], 9)
        out.pose_logvar = None
        return out

    def recover(self, pose, K, dist, crops):
        self.crops.append(crops.clone())
        B = pose.shape[0]
        return self.R.expand(B, 3, 3), self.t.expand(B, 3)


def _camera(w: int = 200, h: int = 120):
    from paidvit.data import Camera

    K = torch.tensor([[150.0, 0.0, w / 2 - 0.5], [0.0, 150.0, h / 2 - 0.5], [0, 0, 1]])
    return Camera(K.double(), torch.zeros(5, dtype=torch.float64), (w, h))


def test_keypoint_box_is_the_box_of_the_projected_body_points():
    from paidvit.constants import TANGO_KEYPOINTS_M
    from paidvit.inference.localization import keypoint_box

    cam = _camera()
    R, t = torch.eye(3, dtype=torch.float64)[None], torch.tensor([[0.1, -0.05, 8.0]]).double()
    pts = torch.tensor((*TANGO_KEYPOINTS_M, (0.0, 0.0, 0.0)), dtype=torch.float64) + t
    uv = pts[:, :2] / pts[:, 2:] * 150.0 + torch.tensor([99.5, 59.5]).double()  # pinhole
    want = torch.cat((uv.min(0).values, uv.max(0).values))
    torch.testing.assert_close(keypoint_box(R, t, cam)[0], want)


def test_refinement_replaces_the_mask_box_with_the_predicted_pose_box():
    from paidvit.geometry import crop_from_box
    from paidvit.inference.localization import keypoint_box

    cam = _camera()
    R, t = torch.eye(3, dtype=torch.float64), torch.tensor([0.2, 0.1, 9.0]).double()
    model = TruePoseModel(R, t)
    lit = np.zeros((120, 200), np.float32)
    lit[20:100, 30:170] = 1.0  # the mask finds a box far wider than the pose's
    images = [lit, np.zeros_like(lit)]  # the second: nothing found
    loc = localize(model, images, SPEC, refine=2, camera=cam, pad=1.3)
    want = keypoint_box(R[None], t[None], cam)[0]
    assert loc.found.tolist() == [True, False]
    assert torch.isnan(loc.mask_boxes[1]).all() and torch.isfinite(loc.mask_boxes[0]).all()
    torch.testing.assert_close(loc.boxes, torch.stack([want, want]))
    assert len(model.crops) == 2  # one forward per step, both images in it
    whole = torch.tensor([-0.5, -0.5, 199.5, 119.5]).double()
    start = torch.stack([loc.mask_boxes[0], whole])  # misses start from the whole image
    torch.testing.assert_close(model.crops[0], crop_from_box(start, 1.3))
    torch.testing.assert_close(model.crops[1], crop_from_box(torch.stack([want, want]), 1.3))
    source = MaskBoxSource(model, SPEC, refine=1, camera=cam)
    torch.testing.assert_close(source.boxes([None, None], images), torch.stack([want, want]))
    assert source.missed == 1
    with pytest.raises(ValueError, match="camera"):
        localize(model, images, SPEC, refine=1)


def test_predictor_refines_its_own_box_with_the_images_camera():
    from paidvit.inference import Predictor
    from paidvit.inference.localization import keypoint_box

    cam = _camera()
    R, t = torch.eye(3, dtype=torch.float64), torch.tensor([0.2, 0.1, 9.0]).double()
    lit = np.zeros((120, 200), np.float32)
    lit[20:100, 30:170] = 1.0
    result = Predictor(TruePoseModel(R, t), SPEC, refine=2).predict(lit, camera=cam)
    want = keypoint_box(R[None], t[None], cam)[0]
    np.testing.assert_allclose(result.box, want.numpy())
    assert result.box_source == "mask"
    plain = Predictor(TruePoseModel(R, t), SPEC).predict(lit, camera=cam)  # no refinement
    assert box_iou(torch.from_numpy(plain.box), torch.tensor([30.0, 20, 170, 100]).double()) > 0.8
