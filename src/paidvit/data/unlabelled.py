"""The images of a domain, listed without its labels (docs/conventions.md §3).

What ``paidvit submit`` (and anything else that must not see test labels) predicts on:
every regular file directly in ``<domain>/images/`` whose suffix is ``.jpg``,
``.jpeg`` or ``.png`` (any case), hidden files (a leading ``.``) left out, sorted by file
name. The label file (``test.json``) is never opened, so the listing works on a root
without it. The synthetic splits share ``synthetic/images/`` (train and validation), so
only a domain with its own folder (lightbox, sunlamp) can be listed this way.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..errors import UserError
from ..files import regular_file
from .speedplus import SPLITS, SpeedPlusRoot, canonical_split

IMAGE_SUFFIXES: tuple[str, ...] = (".jpg", ".jpeg", ".png")
"""File suffixes (compared lower-case) of the images a label-free listing takes."""


@dataclass(frozen=True)
class ImageRecord:
    """One image of a domain, known only by its file (no label).

    Attributes:
        domain: the canonical split name (``"lightbox"``, ``"sunlamp"``).
        filename: the file name inside ``<domain>/images/``, as a submission names it.
        image_path: the file.
    """

    domain: str
    filename: str
    image_path: Path


def images_folder(root: SpeedPlusRoot, domain: str) -> Path:
    """``ROOT/<domain>/images``; raises :class:`UserError` for a domain that shares its folder."""
    name = canonical_split(domain)
    folder = SPLITS[name][0]
    if folder == "synthetic":
        raise UserError(
            f"{name}: the synthetic splits share {root.root / folder / 'images'}, so their "
            "images are known only from their label files; a label-free listing needs a domain "
            "with its own folder (lightbox, sunlamp)"
        )
    return root.root / folder / "images"


def list_domain_images(root: SpeedPlusRoot, domain: str) -> list[ImageRecord]:
    """Every image of ``domain`` in its images folder, sorted by name, without its labels.

    Raises :class:`UserError` when the folder is missing or holds no image.
    """
    folder = images_folder(root, domain)
    if not folder.is_dir():
        raise UserError(f"{folder}: images folder not found")
    # every image-named entry must be a regular file in the root: a FIFO, a folder or a
    # broken link named like an image was silently left out of the submission
    files = sorted(
        regular_file(p, "image", root=root.enclosing_root)
        for p in folder.iterdir()
        if p.suffix.lower() in IMAGE_SUFFIXES and not p.name.startswith(".")
    )
    if not files:
        raise UserError(f"{folder}: no images ({', '.join(IMAGE_SUFFIXES)})")
    name = canonical_split(domain)
    return [ImageRecord(name, p.name, p) for p in files]
