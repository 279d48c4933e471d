"""Grayscale baseline JPEG compression and decompression as batched torch operations.

What ``cv2.imencode(".jpg", quality=q)`` followed by ``cv2.imdecode`` does to a uint8
grayscale image (libjpeg-turbo, one component, no chroma), in the same integer
arithmetic: the image is padded to whole 8×8 blocks by repeating its last row and
column, level-shifted by −128 and transformed by libjpeg's accurate integer DCT
(``jpeg_fdct_islow``: the Loeffler–Ligtenberg–Moschytz factorisation with 13-bit
constants); each coefficient is divided by 8× the luminance quantisation table at quality
q (``jpeg_quality_scaling``, baseline entries in [1, 255]) and rounded half away from
zero; decoding multiplies back, runs the matching integer inverse DCT
(``jpeg_idct_islow``) and clamps ``x + 128`` to [0, 255]. Blocks are independent, so the
whole batch is a handful of elementwise integer operations.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

BLOCK = 8
_LUMINANCE = (
    16, 11, 10, 16, 24, 40, 51, 61, 12, 12, 14, 19, 26, 58, 60, 55,
    14, 13, 16, 24, 40, 57, 69, 56, 14, 17, 22, 29, 51, 87, 80, 62,
    18, 22, 37, 56, 68, 109, 103, 77, 24, 35, 55, 64, 81, 104, 113, 92,
    49, 64, 78, 87, 103, 121, 120, 101, 72, 92, 95, 98, 112, 100, 103, 99,
)  # fmt: skip
"""The JPEG standard's luminance quantisation table (Annex K), row-major 8×8."""

CONST_BITS, PASS1_BITS = 13, 2
_FIX = {  # round(c · 2**13) of libjpeg's jfdctint.c / jidctint.c
    "0_298631336": 2446, "0_390180644": 3196, "0_541196100": 4433, "0_765366865": 6270,
    "0_899976223": 7373, "1_175875602": 9633, "1_501321110": 12299, "1_847759065": 15137,
    "1_961570560": 16069, "2_053119869": 16819, "2_562915447": 20995, "3_072711026": 25172,
}  # fmt: skip


def quantisation_tables(quality: Tensor) -> Tensor:
    """libjpeg's baseline luminance tables ``(n, 8, 8)`` int64 for qualities ``(n,)``."""
    q = quality.to(torch.float64).round().clamp(1, 100)
    scale = torch.where(q < 50, torch.floor(5000 / q), 200 - 2 * q)  # (n,)
    base = torch.tensor(_LUMINANCE, dtype=torch.float64, device=quality.device).view(1, 8, 8)
    table = torch.floor((base * scale[:, None, None] + 50) / 100)
    return table.clamp(1, 255).to(torch.int64)


def _descale(x: Tensor, n: int) -> Tensor:
    """libjpeg's ``DESCALE``: ``x / 2**n`` rounded (half up), by an arithmetic shift."""
    return (x + (1 << (n - 1))) >> n


def _odd(t4: Tensor, t5: Tensor, t6: Tensor, t7: Tensor) -> tuple[Tensor, ...]:
    """The odd part shared by both DCTs (LL&M figure 8): four rotated sums."""
    f = _FIX
    z5 = (t4 + t5 + t6 + t7) * f["1_175875602"]
    z1, z2 = (t4 + t7) * -f["0_899976223"], (t5 + t6) * -f["2_562915447"]
    z3 = (t4 + t6) * -f["1_961570560"] + z5
    z4 = (t5 + t7) * -f["0_390180644"] + z5
    return (t4 * f["0_298631336"] + z1 + z3, t5 * f["2_053119869"] + z2 + z4,
            t6 * f["3_072711026"] + z2 + z3, t7 * f["1_501321110"] + z1 + z4)  # fmt: skip


def _fdct_1d(x: Tensor, even_shift: int | None, odd_shift: int) -> Tensor:
    """One pass of ``jpeg_fdct_islow`` along the last axis (8 values); ``even_shift`` None
    scales coefficients 0 and 4 up by ``PASS1_BITS`` (pass 1), else descales them."""
    d = x.unbind(-1)
    t0, t1, t2, t3 = d[0] + d[7], d[1] + d[6], d[2] + d[5], d[3] + d[4]
    t7, t6, t5, t4 = d[0] - d[7], d[1] - d[6], d[2] - d[5], d[3] - d[4]
    t10, t13, t11, t12 = t0 + t3, t0 - t3, t1 + t2, t1 - t2
    if even_shift is None:
        c0, c4 = (t10 + t11) << PASS1_BITS, (t10 - t11) << PASS1_BITS
    else:
        c0, c4 = _descale(t10 + t11, even_shift), _descale(t10 - t11, even_shift)
    z1 = (t12 + t13) * _FIX["0_541196100"]
    c2 = _descale(z1 + t13 * _FIX["0_765366865"], odd_shift)
    c6 = _descale(z1 - t12 * _FIX["1_847759065"], odd_shift)
    c7, c5, c3, c1 = (_descale(v, odd_shift) for v in _odd(t4, t5, t6, t7))
    return torch.stack((c0, c1, c2, c3, c4, c5, c6, c7), dim=-1)


def _idct_1d(c: Tensor, shift: int) -> Tensor:
    """One pass of ``jpeg_idct_islow`` along the last axis, outputs descaled by ``shift``."""
    d = c.unbind(-1)
    z1 = (d[2] + d[6]) * _FIX["0_541196100"]
    t2, t3 = z1 - d[6] * _FIX["1_847759065"], z1 + d[2] * _FIX["0_765366865"]
    t0, t1 = (d[0] + d[4]) << CONST_BITS, (d[0] - d[4]) << CONST_BITS
    t10, t13, t11, t12 = t0 + t3, t0 - t3, t1 + t2, t1 - t2
    o0, o1, o2, o3 = _odd(d[7], d[5], d[3], d[1])
    out = (t10 + o3, t11 + o2, t12 + o1, t13 + o0, t13 - o0, t12 - o1, t11 - o2, t10 - o3)
    return torch.stack([_descale(v, shift) for v in out], dim=-1)


def jpeg_roundtrip(pixels: Tensor, quality: Tensor) -> Tensor:
    """Compress and decompress grayscale images as libjpeg does.

    Args:
        pixels: ``(n, H, W)`` holding integer grey levels in [0, 255] (any dtype).
        quality: ``(n,)`` JPEG qualities (integers in [1, 100]).
    Returns:
        ``(n, H, W)`` float32, integer grey levels in [0, 255].
    """
    n, h, w = pixels.shape
    ph, pw = -h % BLOCK, -w % BLOCK
    x = pixels.to(torch.float32)
    if ph or pw:
        x = F.pad(x[:, None], (0, pw, 0, ph), mode="replicate")[:, 0]
    H, W = x.shape[-2:]
    blocks = x.to(torch.int64).view(n, H // BLOCK, BLOCK, W // BLOCK, BLOCK).transpose(2, 3) - 128
    rows = _fdct_1d(blocks, None, CONST_BITS - PASS1_BITS)  # (n, by, bx, 8, 8), rows done
    coef = _fdct_1d(rows.transpose(-1, -2), PASS1_BITS, CONST_BITS + PASS1_BITS).transpose(-1, -2)
    divisor = 8 * quantisation_tables(quality)[:, None, None]  # (n, 1, 1, 8, 8)
    quantised = torch.sign(coef) * ((coef.abs() + divisor // 2) // divisor)
    dequantised = quantised * (divisor // 8)
    cols = _idct_1d(dequantised.transpose(-1, -2), CONST_BITS - PASS1_BITS).transpose(-1, -2)
    out = _idct_1d(cols, CONST_BITS + PASS1_BITS + 3)  # (n, by, bx, 8, 8)
    out = (out + 128).clamp(0, 255).transpose(2, 3).reshape(n, H, W)[:, :h, :w]
    return out.to(torch.float32)
