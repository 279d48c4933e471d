"""Image decoding (8/16-bit, grey/RGB), crop warping and input normalisation."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from paidvit.errors import UserError
from paidvit.geometry import apply_affine, crop_to_input_affine
from paidvit.inference import (
    InputSpec,
    list_images,
    make_inputs,
    read_image,
    to_gray_float,
    warp_crop,
)


def _ramp(h: int = 30, w: int = 40) -> np.ndarray:
    """A grey ramp in [0, 1] that is exact in 8 bits."""
    return (np.arange(h * w).reshape(h, w) % 256).astype(np.float32) / 255


@pytest.mark.parametrize("suffix, depth", [(".png", 8), (".png", 16), (".tif", 16), (".bmp", 8)])
@pytest.mark.parametrize("channels", [1, 3])
def test_read_image_bit_depths_and_channels(tmp_path, suffix, depth, channels):
    gray = _ramp()
    scale = 255 if depth == 8 else 65535
    raw = np.round(gray * scale).astype(np.uint8 if depth == 8 else np.uint16)
    if channels == 3:
        raw = np.repeat(raw[..., None], 3, axis=2)  # identical channels: grey is exact
    path = tmp_path / f"img{suffix}"
    assert cv2.imwrite(str(path), raw)
    out = read_image(path)
    assert out.dtype == np.float32 and out.shape == gray.shape
    np.testing.assert_allclose(out, gray, atol=1e-4 if channels == 1 else 2 / 255)


def test_colour_order_and_weights():
    rgb = np.zeros((2, 2, 3), np.uint8)
    rgb[..., 0] = 255  # pure red in RGB order
    red = to_gray_float(rgb, "rgb")
    blue = to_gray_float(rgb, "bgr")  # the same array read as BGR is pure blue
    np.testing.assert_allclose(red, 0.299, atol=2e-3)
    np.testing.assert_allclose(blue, 0.114, atol=2e-3)
    rgba = np.concatenate((rgb, np.full((2, 2, 1), 7, np.uint8)), axis=2)
    np.testing.assert_array_equal(to_gray_float(rgba), red)


def test_sixteen_bit_keeps_precision():
    raw = np.array([[0, 1, 65534, 65535]], np.uint16)
    out = to_gray_float(raw)
    assert out[0, 1] > 0 and out[0, 2] < 1 and out[0, 3] == 1


@pytest.mark.parametrize("bad", [np.zeros((2, 2, 2)), np.zeros(5), np.zeros((2, 2), np.int64)])
def test_bad_arrays_raise(bad):
    with pytest.raises(UserError):
        to_gray_float(bad)


def test_unreadable_and_missing_files(tmp_path):
    junk = tmp_path / "junk.jpg"
    junk.write_bytes(b"this is not a jpeg")
    with pytest.raises(UserError, match="junk.jpg: unreadable image"):
        read_image(junk)
    with pytest.raises(UserError, match="not found"):
        read_image(tmp_path / "nope.png")
    empty = tmp_path / "empty.png"
    empty.write_bytes(b"")
    with pytest.raises(UserError, match="unreadable image"):
        read_image(empty)


def test_list_images(tmp_path):
    for name in ("b.png", "a.JPG", "notes.txt"):
        (tmp_path / name).write_bytes(b"x")
    assert [p.name for p in list_images([tmp_path])] == ["a.JPG", "b.png"]
    with pytest.raises(UserError, match="no such file"):
        list_images([tmp_path / "missing"])
    (tmp_path / "sub").mkdir()
    with pytest.raises(UserError, match="no image files"):
        list_images([tmp_path / "sub"])


@pytest.mark.parametrize("side", [60.0, 300.0, 1150.0])  # no shrink, ×4 and ×8 area shrink
def test_warp_crop_puts_a_point_where_the_affine_says(side):
    """A bright blob's centroid lands at crop_to_input_affine(crop) of its image position."""
    h, w, out = 900, 1100, 64
    yy, xx = np.mgrid[0:h, 0:w]
    u0, v0 = 512.3, 433.7
    sigma = side / 30  # a few input pixels wide whatever the scale
    gray = np.exp(-((xx - u0) ** 2 + (yy - v0) ** 2) / (2 * sigma**2)).astype(np.float32)
    crop = torch.tensor([530.0, 420.0, side], dtype=torch.float64)
    patch = warp_crop(gray, crop, out)
    assert patch.shape == (out, out) and patch.dtype == np.float32
    ys, xs = np.mgrid[0:out, 0:out]
    centroid = np.array([(patch * xs).sum(), (patch * ys).sum()]) / patch.sum()
    want = apply_affine(
        crop_to_input_affine(crop, out), torch.tensor([u0, v0], dtype=torch.float64)
    )
    np.testing.assert_allclose(centroid, want.numpy(), atol=0.05)


def test_warp_crop_fills_outside_with_zero():
    gray = np.ones((100, 100), np.float32)
    patch = warp_crop(gray, torch.tensor([0.0, 49.5, 100.0]), 32)  # left half is outside
    assert patch[:, :14].max() == 0 and patch[:, 18:].min() == pytest.approx(1.0)


def test_make_inputs_normalises_three_identical_channels():
    spec = InputSpec(16, (0.1, 0.2, 0.3), (0.5, 0.25, 0.125))
    gray = np.full((40, 40), 0.6, np.float32)
    x = make_inputs([gray, gray], torch.tensor([[19.5, 19.5, 20.0]] * 2), spec)
    assert x.shape == (2, 3, 16, 16) and x.dtype == torch.float32
    want = (0.6 - torch.tensor(spec.mean)) / torch.tensor(spec.std)
    torch.testing.assert_close(x[1, :, 8, 8], want)
