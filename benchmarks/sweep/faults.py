"""Faulty copies of the files the commands read: labels, cameras, images, masks,
checkpoints, configs, CSV files. Each fault is ``(name, mutate)``; ``mutate`` changes a
copy in a case's folder and never the world."""

from __future__ import annotations

import json
import os
import zlib
from collections.abc import Callable
from pathlib import Path

Mutate = Callable[[Path], None]


def _edit_json(path: Path, edit: Callable[[object], object]) -> None:
    path.write_text(json.dumps(edit(json.loads(path.read_text())), allow_nan=True))


def _first(entries, **changes):
    entries[0].update(changes)
    return entries


def _replace(path: Path, text: str | bytes) -> None:
    path.unlink()
    path.write_bytes(text.encode() if isinstance(text, str) else text)


def _fifo(path: Path) -> None:
    path.unlink()
    os.mkfifo(path)


def _deep(n: int) -> str:
    return "[" * n + "]" * n


LABEL_FAULTS: list[tuple[str, Callable[[Path], None]]] = [
    ("label file: invalid JSON", lambda p: _replace(p, '[{"filename": "img')),
    ("label file: empty file", lambda p: _replace(p, "")),
    ("label file: not a list", lambda p: _replace(p, '{"filename": "img000001.jpg"}')),
    ("label file: nested 100000 deep", lambda p: _replace(p, _deep(100_000))),
    ("label file: a FIFO", _fifo),
    (
        "label entry: no quaternion",
        lambda p: _edit_json(
            p, lambda e: [{k: v for k, v in e[0].items() if not k.startswith("q_")}, *e[1:]]
        ),
    ),
    (
        "label entry: NaN quaternion",
        lambda p: _edit_json(p, lambda e: _first(e, q_vbs2tango_true=[float("nan"), 0, 0, 1])),
    ),
    (
        "label entry: zero quaternion",
        lambda p: _edit_json(p, lambda e: _first(e, q_vbs2tango_true=[0, 0, 0, 0])),
    ),
    (
        "label entry: quaternion 1e-300",
        lambda p: _edit_json(p, lambda e: _first(e, q_vbs2tango_true=[1e-300, 0, 0, 0])),
    ),
    (
        "label entry: 3-element quaternion",
        lambda p: _edit_json(p, lambda e: _first(e, q_vbs2tango_true=[1, 0, 0])),
    ),
    (
        "label entry: quaternion as text",
        lambda p: _edit_json(p, lambda e: _first(e, q_vbs2tango_true="1 0 0 0")),
    ),
    (
        "label entry: infinite position",
        lambda p: _edit_json(p, lambda e: _first(e, r_Vo2To_vbs_true=[0, 0, float("inf")])),
    ),
    (
        "label entry: target behind the camera",
        lambda p: _edit_json(p, lambda e: _first(e, r_Vo2To_vbs_true=[0, 0, -5.0])),
    ),
    (
        "label entry: target at the camera",
        lambda p: _edit_json(p, lambda e: _first(e, r_Vo2To_vbs_true=[0, 0, 0.0])),
    ),
    (
        "label entry: absolute filename",
        lambda p: _edit_json(p, lambda e: _first(e, filename="/etc/hostname")),
    ),
    (
        "label entry: filename escaping the root",
        lambda p: _edit_json(p, lambda e: _first(e, filename="../../camera.json")),
    ),
    (
        "label entry: image missing",
        lambda p: _edit_json(p, lambda e: _first(e, filename="no_such_image.jpg")),
    ),
    ("label entry: duplicate filename", lambda p: _edit_json(p, lambda e: [e[0], *e])),
    ("label entry: filename not text", lambda p: _edit_json(p, lambda e: _first(e, filename=7))),
]
"""Faults of a SPEED+ label file (the first entry is the one made faulty)."""


def _camera(edit: Callable[[dict], None]) -> Mutate:
    def mutate(path: Path) -> None:
        cam = json.loads(path.read_text())
        edit(cam)
        path.write_text(json.dumps(cam, allow_nan=True))

    return mutate


def _set(key, value):
    return lambda cam: cam.__setitem__(key, value)


def _k(i, j, value):
    return lambda cam: cam["cameraMatrix"][i].__setitem__(j, value)


CAMERA_FAULTS: list[tuple[str, Mutate]] = [
    ("camera.json: invalid JSON", lambda p: _replace(p, '{"Nu": 1920,')),
    ("camera.json: empty", lambda p: _replace(p, "")),
    ("camera.json: a FIFO", _fifo),
    ("camera.json: no cameraMatrix", _camera(lambda c: c.pop("cameraMatrix"))),
    ("camera.json: K[2][2] = 0", _camera(_k(2, 2, 0.0))),
    ("camera.json: NaN focal length", _camera(_k(0, 0, float("nan")))),
    ("camera.json: negative focal length", _camera(_k(1, 1, -500.0))),
    ("camera.json: fractional Nu", _camera(_set("Nu", 320.5))),
    ("camera.json: Nu = 0", _camera(_set("Nu", 0))),
    ("camera.json: 4 distortion coefficients", _camera(_set("distCoeffs", [0, 0, 0, 0]))),
    ("camera.json: infinite distortion", _camera(_set("distCoeffs", [float("inf"), 0, 0, 0, 0]))),
    ("camera.json: 2x3 matrix", _camera(_set("cameraMatrix", [[1, 0, 0], [0, 1, 0]]))),
]


def _png_bomb(width: int, height: int) -> bytes:
    """A valid PNG header announcing width × height (the body is a few bytes)."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        body = kind + data
        return len(data).to_bytes(4, "big") + body + zlib.crc32(body).to_bytes(4, "big")

    ihdr = width.to_bytes(4, "big") + height.to_bytes(4, "big") + bytes([8, 0, 0, 0, 0])
    idat = zlib.compress(b"\0" * 64)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", idat) + chunk(b"IEND", b"")


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _flip_body(path: Path) -> None:
    data = bytearray(path.read_bytes())
    middle = len(data) // 2
    for i in range(middle, min(middle + 400, len(data) - 2)):
        data[i] = 0xFF if data[i] != 0xFF else 0x00
    path.write_bytes(bytes(data))


def _jpeg_huge_header(path: Path) -> None:
    data = bytearray(path.read_bytes())
    sof = data.find(b"\xff\xc0")
    data[sof + 5 : sof + 9] = (60000).to_bytes(2, "big") + (60000).to_bytes(2, "big")
    path.write_bytes(bytes(data))


def _symlink(target: str) -> Mutate:
    def mutate(path: Path) -> None:
        path.unlink()
        path.symlink_to(target)

    return mutate


def _directory(path: Path) -> None:
    path.unlink()
    path.mkdir()


IMAGE_FAULTS: list[tuple[str, Mutate]] = [
    ("image: truncated JPEG", _truncate),
    ("image: corrupt JPEG body", _flip_body),
    ("image: zero bytes", lambda p: _replace(p, b"")),
    ("image: text named .jpg", lambda p: _replace(p, "not an image\n")),
    (
        "image: PNG bytes named .jpg, 60000x60000 header",
        lambda p: _replace(p, _png_bomb(60000, 60000)),
    ),
    ("image: JPEG header claiming 60000x60000", _jpeg_huge_header),
    ("image: a FIFO", _fifo),
    ("image: a folder", _directory),
    ("image: symlink to /dev/zero", _symlink("/dev/zero")),
    ("image: symlink loop", lambda p: (p.unlink(), p.symlink_to(p.name))),
]
"""Faults of one image file (the first image of the label file)."""

MASK_FAULTS: list[tuple[str, Mutate]] = [
    ("mask: truncated PNG", _truncate),
    ("mask: PNG bomb header 60000x60000", lambda p: _replace(p, _png_bomb(60000, 60000))),
    ("mask: wrong size (10x10)", lambda p: _replace(p, _png_bomb(10, 10))),
    ("mask: a FIFO", _fifo),
]
