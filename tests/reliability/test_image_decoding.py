"""Images that decode to garbage are refused; header dimensions are checked before decoding.

OpenCV decodes a truncated or corrupt JPEG (and prints libjpeg's warning on stderr); the
cases below show that it does, and that paidvit's decoding refuses each one.
"""

from __future__ import annotations

import json
import shutil
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from paidvit.cli import main
from paidvit.constants import MAX_IMAGE_PIXELS
from paidvit.data import check_dataset
from paidvit.data.decoding import (
    decode_any,
    decode_gray,
    decode_gray_region,
    png_problem,
    read_header,
)
from paidvit.errors import UserError, one_line
from paidvit.inference.images import read_image
from tests.train.conftest import train_args

_REDUCED = {1: cv2.IMREAD_GRAYSCALE, 2: cv2.IMREAD_REDUCED_GRAYSCALE_2,
            4: cv2.IMREAD_REDUCED_GRAYSCALE_4, 8: cv2.IMREAD_REDUCED_GRAYSCALE_8}  # fmt: skip


def _picture(h: int = 200, w: int = 320, color: bool = False) -> np.ndarray:
    rng = np.random.default_rng(0)
    gray = cv2.GaussianBlur(rng.uniform(0, 255, (h, w)).astype(np.uint8), (0, 0), 2)
    return np.dstack([gray, np.roll(gray, 3, 0), np.roll(gray, 5, 1)]) if color else gray


def _jpeg(image: np.ndarray | None = None, params: tuple[int, ...] = ()) -> bytes:
    ok, buf = cv2.imencode(".jpg", _picture() if image is None else image, list(params))
    assert ok
    return buf.tobytes()


JPEG_KINDS = {
    "baseline": (),
    "progressive": (cv2.IMWRITE_JPEG_PROGRESSIVE, 1),
    "restart markers": (cv2.IMWRITE_JPEG_RST_INTERVAL, 3),
    "4:4:4": (cv2.IMWRITE_JPEG_SAMPLING_FACTOR, cv2.IMWRITE_JPEG_SAMPLING_FACTOR_444),
}
"""Encodings a region decode must handle like a whole decode (4:4:4 matters in colour)."""


def _chunk(kind: bytes, body: bytes) -> bytes:
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))


def _png(w: int, h: int, rows: bytes | None = None, extra: bytes = b"") -> bytes:
    """A grey 8-bit PNG; ``rows`` the raw filtered scan lines (default: ``h`` zero rows)."""
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)
    if rows is None:
        z = zlib.compressobj(9)
        line = bytes(w + 1)
        idat = b"".join(z.compress(line) for _ in range(h)) + z.flush()
    else:
        idat = zlib.compress(rows)
    return (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + extra + _chunk(b"IDAT", idat)
            + _chunk(b"IEND", b""))  # fmt: skip


def _flip(data: bytes, start: float, n: int, step: int) -> bytes:
    b = bytearray(data)
    i = int(len(b) * start)
    for k in range(i, i + n, step):
        b[k] ^= 0x5A
    return bytes(b)


def _with_sof_size(data: bytes, w: int, h: int) -> bytes:
    i = data.index(b"\xff\xc0") + 5
    return data[:i] + struct.pack(">HH", h, w) + data[i + 4 :]


def _tiff_header(w: int, h: int) -> bytes:
    """A little-endian TIFF whose only IFD claims a ``w × h`` 8-bit grey strip."""
    tags = [(256, 4, w), (257, 4, h), (258, 3, 8), (259, 3, 1), (262, 3, 1), (273, 4, 200),
            (277, 3, 1), (278, 4, h), (279, 4, w * h)]  # fmt: skip
    ifd = struct.pack("<H", len(tags))
    ifd += b"".join(struct.pack("<HHII", tag, kind, 1, value) for tag, kind, value in tags)
    return b"II*\x00" + struct.pack("<I", 8) + ifd + struct.pack("<I", 0) + bytes(64)


# --- JPEG -------------------------------------------------------------------------------

JPEG_DAMAGE = {
    "truncated after the header": lambda d: d[:600],
    "truncated at half": lambda d: d[: len(d) // 2],
    "end marker missing": lambda d: d[:-2],
    "corrupt body": lambda d: _flip(d, 0.5, 400, 7),
    "stray end marker in the body": lambda d: d[: len(d) // 2] + b"\xff\xd9" + d[len(d) // 2 :],
    "zeroed body": lambda d: d[: len(d) // 2] + bytes(500) + d[len(d) // 2 + 500 :],
}
"""Damage that libjpeg warns about. (A bit flip that still forms valid Huffman codes
decodes without any warning: JPEG has no checksum; docs/reliability.md says so.)"""


@pytest.mark.parametrize("case", sorted(JPEG_DAMAGE))
@pytest.mark.parametrize("reduction", [1, 2, 8])
def test_a_damaged_jpeg_is_refused_where_opencv_decodes_garbage(tmp_path, case, reduction):
    path = tmp_path / "img.jpg"
    path.write_bytes(JPEG_DAMAGE[case](_jpeg()))
    if case != "truncated after the header":
        assert cv2.imread(str(path), _REDUCED[reduction]) is not None  # the hazard
    with pytest.raises(UserError, match=r"img\.jpg: corrupt JPEG \(.+\)") as info:
        decode_gray(path, reduction)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("color", [False, True])
@pytest.mark.parametrize("shape", [(200, 320), (199, 317), (13, 7)])
def test_strict_jpeg_decoding_gives_opencvs_pixels(tmp_path, color, shape):
    path = tmp_path / "img.jpg"
    path.write_bytes(_jpeg(_picture(*shape, color=color)))
    for r, flags in _REDUCED.items():
        np.testing.assert_array_equal(decode_gray(path, r), cv2.imread(str(path), flags))


def test_the_region_decoder_is_built():
    """The C extension is what makes training decode only the crop (docs/data.md); a
    build without it falls back silently, so the suite insists on it."""
    from paidvit.data import decoding

    assert decoding.REGION_DECODING, "paidvit.data._jpeg_region was not built (libjpeg-dev?)"


@pytest.mark.parametrize("kind", sorted(JPEG_KINDS))
@pytest.mark.parametrize("color", [False, True])
@pytest.mark.parametrize("shape", [(200, 320), (199, 317), (13, 7)])
def test_a_region_decode_gives_the_whole_decodes_pixels(tmp_path, color, shape, kind):
    path = tmp_path / "img.jpg"
    path.write_bytes(_jpeg(_picture(*shape, color=color), JPEG_KINDS[kind]))
    rng = np.random.default_rng(1)
    for r in _REDUCED:
        whole = decode_gray(path, r)
        h, w = whole.shape
        for _ in range(6):
            x0, y0 = int(rng.integers(-5, w)), int(rng.integers(-5, h))
            x1, y1 = x0 + int(rng.integers(1, w + 5)), y0 + int(rng.integers(1, h + 5))
            pixels, (x, y) = decode_gray_region(path, r, (x0, y0, x1, y1))
            ph, pw = pixels.shape
            np.testing.assert_array_equal(pixels, whole[y : y + ph, x : x + pw])
            cx0, cy0, cx1, cy1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
            if cx1 > cx0 and cy1 > cy0:  # the clipped region is inside what came back
                assert x <= cx0 and x + pw >= cx1 and y <= cy0 and y + ph >= cy1
            if (x, y, pw, ph) != (0, 0, w, h):
                assert y == cy0 and ph == cy1 - cy0  # rows are exact, whole only if asked
            assert pixels.flags.writeable


def test_a_region_starts_at_an_imcu_column_and_its_own_row(tmp_path):
    big = cv2.resize(_picture(), (1920, 1200), interpolation=cv2.INTER_CUBIC)
    path = tmp_path / "big.jpg"
    path.write_bytes(_jpeg(big))
    pixels, (x, y) = decode_gray_region(path, 1, (803, 5, 864, 21))
    assert (x, y) == (800, 5) and pixels.shape[0] == 16 and 64 <= pixels.shape[1] < 1920


@pytest.mark.parametrize("case", sorted(JPEG_DAMAGE))
def test_damage_before_or_inside_the_region_is_refused(tmp_path, case):
    path = tmp_path / "img.jpg"
    path.write_bytes(JPEG_DAMAGE[case](_jpeg()))
    with pytest.raises(UserError, match=r"img\.jpg: corrupt JPEG \(.+\)") as info:
        decode_gray_region(path, 1, (100, 180, 140, 200))  # the bottom rows: damage above
    assert "\n" not in str(info.value)


def test_damage_below_the_region_does_not_change_its_pixels(tmp_path):
    """Rows below the region are not read (they cannot change its pixels): the region of
    a JPEG truncated at half decodes as the sound file's; the whole decode refuses it."""
    sound = _jpeg()
    path = tmp_path / "img.jpg"
    path.write_bytes(sound[: len(sound) // 2])
    pixels, (x, y) = decode_gray_region(path, 1, (40, 8, 80, 24))
    (tmp_path / "sound.jpg").write_bytes(sound)
    whole = decode_gray(tmp_path / "sound.jpg")
    np.testing.assert_array_equal(pixels, whole[y : y + 16, x : x + pixels.shape[1]])
    with pytest.raises(UserError, match="corrupt JPEG"):
        decode_gray(path)


def test_random_damage_is_refused_or_decoded_never_a_crash(tmp_path):
    """Fuzz the C extension's error path: bytes flipped, cut or inserted anywhere (header
    included) give a UserError or pixels of the requested shape, in this process."""
    sound = _jpeg()
    rng = np.random.default_rng(5)
    path = tmp_path / "img.jpg"
    outcomes = set()
    for _ in range(300):
        b = bytearray(sound)
        i = int(rng.integers(2, len(b)))
        kind = int(rng.integers(3))
        if kind == 0:
            b[i : i + 8] = rng.integers(0, 256, 8, dtype=np.uint8).tobytes()
        elif kind == 1:
            b = b[:i]
        else:
            b[i:i] = rng.integers(0, 256, 16, dtype=np.uint8).tobytes()
        path.write_bytes(bytes(b))
        r = int(rng.choice([1, 2, 4, 8]))
        try:
            pixels, _ = decode_gray_region(path, r, (3, 20 // r, 90 // r, 150 // r))
        except UserError as exc:
            assert "\n" not in str(exc)
            outcomes.add("refused")
        else:
            assert pixels.ndim == 2 and pixels.size > 0
            outcomes.add("decoded")
    assert outcomes == {"refused", "decoded"}


def test_other_formats_and_no_extension_give_the_whole_image(tmp_path, monkeypatch):
    from paidvit.data import decoding

    png = tmp_path / "img.png"
    cv2.imwrite(str(png), _picture())
    pixels, offset = decode_gray_region(png, 2, (10, 10, 20, 20))
    assert offset == (0, 0)
    np.testing.assert_array_equal(pixels, decode_gray(png, 2))
    jpg = tmp_path / "img.jpg"
    jpg.write_bytes(_jpeg())
    monkeypatch.setattr(decoding, "_jpeg_region", None)
    pixels, offset = decode_gray_region(jpg, 1, (10, 10, 20, 20))
    assert offset == (0, 0) and pixels.shape == (200, 320)


# --- PNG --------------------------------------------------------------------------------


def _png_cases() -> dict[str, bytes]:
    rows = b"".join(b"\x00" + bytes((x + y) % 256 for x in range(32)) for y in range(16))
    good = _png(32, 16, rows)
    text = _chunk(b"tEXt", b"Comment\x00hi")
    return {
        "truncated": good[: len(good) * 2 // 3],
        "IDAT CRC error": _flip(good, 0.6, 6, 3),
        "ancillary chunk CRC error": _png(32, 16, rows, extra=text[:-4] + b"\0\0\0\0"),
        "no IEND": good[:-12],
        "not enough image data": _png(32, 16, rows[: len(rows) // 2]),
        "broken zlib stream": _png(32, 16, rows)[:41] + b"\xff" * 20 + _png(32, 16, rows)[61:],
    }


@pytest.mark.parametrize("case", sorted(_png_cases()))
def test_a_damaged_png_is_refused(tmp_path, case):
    path = tmp_path / "mask.png"
    path.write_bytes(_png_cases()[case])
    with pytest.raises(UserError, match=r"mask\.png: (corrupt PNG|unreadable image)"):
        decode_gray(path)


def test_a_sound_png_passes(tmp_path):
    path = tmp_path / "ok.png"
    cv2.imwrite(str(path), _picture())
    assert png_problem(path.read_bytes()) is None
    np.testing.assert_array_equal(decode_gray(path), _picture())


# --- dimensions before decoding ----------------------------------------------------------


@pytest.mark.parametrize(
    "name, data, match",
    [
        ("jpeg.jpg", lambda: _with_sof_size(_jpeg(), 9000, 9000), "9000x9000 pixels; refusing"),
        ("jpeg.jpg", lambda: _with_sof_size(_jpeg(), 60000, 60000), "too large to decode"),
        ("png.png", lambda: _png(9000, 9000, rows=b""), "9000x9000 pixels; refusing"),
        ("tiff.tif", lambda: _tiff_header(40000, 40000), "too large to decode"),
        ("tiff.tif", lambda: _tiff_header(8200, 8200), "8200x8200 pixels; refusing"),
    ],
)
def test_huge_header_dimensions_are_refused_before_decoding(tmp_path, name, data, match):
    path = tmp_path / name
    path.write_bytes(data())
    with pytest.raises(UserError, match=match):
        read_header(path)
    with pytest.raises(UserError, match=match):
        decode_any(path)


def test_the_limit_is_the_constant():
    assert MAX_IMAGE_PIXELS == 8192 * 8192


def test_a_png_decompression_bomb_costs_no_memory(tmp_path):
    bomb = tmp_path / "bomb.png"
    bomb.write_bytes(_png(20000, 20000))  # 400 M pixels in about 390 KB
    assert bomb.stat().st_size < 600_000
    probe = (
        "import resource, sys\nfrom pathlib import Path\n"
        "from paidvit.data.decoding import decode_gray\nfrom paidvit.errors import UserError\n"
        "before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
        "try:\n    decode_gray(Path(sys.argv[1]))\nexcept UserError as exc:\n    print(exc)\n"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before)\n"
    )
    run = subprocess.run([sys.executable, "-c", probe, str(bomb)], capture_output=True,
                         text=True, timeout=120)  # fmt: skip
    message, grown_kib = run.stdout.strip().splitlines()
    assert "too large to decode" in message
    assert int(grown_kib) < 100_000, f"{int(grown_kib) / 1024:.0f} MiB"


# --- predict's input ----------------------------------------------------------------------


@pytest.mark.parametrize("values, ok", [((0.0, 1.0), True), ((0.0, 1.5), False),
                                        ((-0.1, 0.5), False), ((np.nan, 0.5), False)])  # fmt: skip
def test_a_float_tiff_must_hold_values_in_0_1(tmp_path, values, ok):
    image = np.full((20, 30), 0.5, np.float32)
    image[0, :2] = values
    path = tmp_path / "f.tif"
    assert cv2.imwrite(str(path), image)
    if ok:
        assert read_image(path).max() == 1.0
    else:
        with pytest.raises(UserError, match=r"f\.tif: a floating-point image must hold values"):
            read_image(path)


def test_predict_refuses_a_corrupt_jpeg(tmp_path):
    path = tmp_path / "in.jpg"
    path.write_bytes(JPEG_DAMAGE["corrupt body"](_jpeg()))
    with pytest.raises(UserError, match="corrupt JPEG"):
        read_image(path)


# --- data check and training --------------------------------------------------------------


@pytest.fixture(scope="module")
def damaged_root(speedplus_mini, tmp_path_factory):
    """speedplus_mini with a corrupt-body training image (entry 2) and a truncated mask
    (entry 4), both of the right size in their headers."""
    root = tmp_path_factory.mktemp("damaged") / "root"
    shutil.copytree(speedplus_mini, root)
    labels = json.loads((root / "synthetic" / "train.json").read_text())
    image = root / "synthetic" / "images" / labels[2]["filename"]
    image.write_bytes(JPEG_DAMAGE["corrupt body"](image.read_bytes()))
    mask = root / "synthetic" / "masks" / (Path(labels[4]["filename"]).stem + ".png")
    mask.write_bytes(mask.read_bytes()[:-40])
    return root


def test_data_check_reports_each_damaged_file(damaged_root):
    report = check_dataset(damaged_root, ["train"])
    found = {p.entry: p.message for p in report.problems}
    assert sorted(found) == [2, 4]
    assert "corrupt JPEG" in found[2] and "mask:" in found[4]
    header_only = check_dataset(damaged_root, ["train"], decode=False)
    assert header_only.ok  # what training's quick start-up check sees


def test_training_refuses_a_damaged_image_when_it_loads_it_and_skip_bad_skips_it(
    damaged_root, tmp_path, capsys
):
    args = train_args(damaged_root, tmp_path / "run", "--set", "train.max_steps=6")
    assert main(args) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln and not ln.startswith("train:")]
    assert len(err) == 1 and err[0].startswith("paidvit train: error: "), err
    assert (
        "corrupt JPEG" in err[0] and "synthetic/train entry 2" in err[0] and "--skip-bad" in err[0]
    )
    assert main([*train_args(damaged_root, tmp_path / "run2", "--set", "train.max_steps=1"),
                 "--skip-bad"]) == 0  # fmt: skip
    skipped = json.loads((tmp_path / "run2" / "skipped_samples.json").read_text())
    assert sorted(p["entry"] for p in skipped["skipped"]) == [2, 4]


def test_a_worker_raised_user_error_is_printed_as_its_one_line():
    wrapped = UserError(
        "Caught UserError in DataLoader worker process 0.\nOriginal Traceback (most recent "
        'call last):\n  File "x.py", line 1, in f\npaidvit.errors.UserError: a.jpg: corrupt JPEG'
    )
    assert one_line(wrapped) == "a.jpg: corrupt JPEG"
    assert one_line(UserError("plain\nmessage")) == "plain message"
