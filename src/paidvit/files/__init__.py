"""Files and processes: how paidvit reads its inputs and writes its outputs.

* :mod:`~paidvit.files.atomic` — every output through one write-to-temp-then-rename
  helper (:func:`atomic_output`, :func:`write_bytes`, :func:`write_text`,
  :func:`write_json`, :func:`write_image`); a failed write is an :class:`OutputError`
  naming the file.
* :mod:`~paidvit.files.paths` — :func:`regular_file` before opening any input (no FIFO,
  device or escape from the dataset root), :func:`check_output_file` and
  :func:`check_output_dir` before the work.
* :mod:`~paidvit.files.lock` — :class:`FolderLock`: one writer per run folder.
* :mod:`~paidvit.files.manifest` — :class:`Manifest`: what a tool wrote, the only files
  it ever deletes.
* :mod:`~paidvit.files.yaml_safe` — :func:`load_yaml` with bounded alias expansion.

Guarantees per command: docs/reliability.md.
"""

from .atomic import (
    IMAGE_SUFFIXES,
    OutputError,
    atomic_output,
    atomic_path,
    check_image_suffix,
    ensure_dir,
    preallocate,
    remove_temp_files,
    write_bytes,
    write_image,
    write_json,
    write_text,
)
from .lock import FolderLock
from .manifest import MANIFEST_NAME, Manifest, folder_is_empty
from .paths import (
    ALLOW_OUTSIDE_ROOT_ENV,
    check_output_dir,
    check_output_file,
    escaping_name,
    outside_root_allowed,
    read_json,
    regular_file,
)
from .yaml_safe import load_yaml

__all__ = [
    "ALLOW_OUTSIDE_ROOT_ENV",
    "IMAGE_SUFFIXES",
    "MANIFEST_NAME",
    "FolderLock",
    "Manifest",
    "OutputError",
    "atomic_output",
    "atomic_path",
    "check_image_suffix",
    "check_output_dir",
    "check_output_file",
    "ensure_dir",
    "escaping_name",
    "folder_is_empty",
    "load_yaml",
    "outside_root_allowed",
    "preallocate",
    "read_json",
    "regular_file",
    "remove_temp_files",
    "write_bytes",
    "write_image",
    "write_json",
    "write_text",
]
