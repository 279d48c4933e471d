"""The label-free listing of a domain's images (what ``submit`` predicts on)."""

from __future__ import annotations

import pytest

from paidvit.data import open_speedplus
from paidvit.data.unlabelled import list_domain_images
from paidvit.errors import UserError


def test_the_listing_is_the_images_folder_sorted_without_the_labels(broken_copy):
    folder = broken_copy / "lightbox" / "images"
    (broken_copy / "lightbox" / "test.json").unlink()  # never read
    (folder / "a_first.PNG").write_bytes((folder / "img000001.jpg").read_bytes())
    (folder / "notes.txt").write_text("not an image")
    (folder / ".hidden.jpg").write_bytes(b"")
    records = list_domain_images(open_speedplus(broken_copy), "lightbox")
    names = [r.filename for r in records]
    assert names == ["a_first.PNG", *sorted(p.name for p in folder.glob("img*.jpg"))]
    assert all(r.domain == "lightbox" and r.image_path == folder / r.filename for r in records)


@pytest.mark.parametrize("make", ["fifo", "folder", "broken link", "link loop", "device link"])
def test_an_image_named_entry_that_is_not_a_regular_file_is_refused(broken_copy, make):
    """Found by the reliability sweep: such an entry was silently left out of a submission."""
    import os

    path = broken_copy / "lightbox" / "images" / "img000001.jpg"
    path.unlink()
    makers = {
        "fifo": lambda: os.mkfifo(path),
        "folder": path.mkdir,
        "broken link": lambda: path.symlink_to("gone.jpg"),
        "link loop": lambda: path.symlink_to(path.name),
        "device link": lambda: path.symlink_to("/dev/zero"),
    }
    makers[make]()
    with pytest.raises(UserError, match="img000001.jpg"):
        list_domain_images(open_speedplus(broken_copy), "lightbox")


def test_missing_or_empty_folders_and_shared_folders_are_one_line_errors(broken_copy):
    root = open_speedplus(broken_copy)
    with pytest.raises(UserError, match="share .*synthetic/images.*lightbox, sunlamp"):
        list_domain_images(root, "validation")
    for path in (broken_copy / "sunlamp" / "images").iterdir():
        path.unlink()
    with pytest.raises(UserError, match=r"sunlamp/images: no images \(.jpg, .jpeg, .png\)"):
        list_domain_images(root, "sunlamp")
    (broken_copy / "sunlamp" / "images").rmdir()
    with pytest.raises(UserError, match="sunlamp/images: images folder not found"):
        list_domain_images(root, "sunlamp")
