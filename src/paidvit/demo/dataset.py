"""The demo's synthetic dataset: generated once per :class:`DatasetSpec`, then reused.

``ROOT/demo_dataset.json`` records the spec a dataset was generated from; a later run
with the same spec reuses the folder (the generator's output depends only on the spec),
and a different spec regenerates it.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

from ..files import Manifest, write_json
from .recipes import DatasetSpec

logger = logging.getLogger(__name__)

STAMP_NAME = "demo_dataset.json"


def dataset_matches(root: Path, spec: DatasetSpec) -> bool:
    """Whether ``root`` holds a complete dataset generated from ``spec``."""
    stamp = root / STAMP_NAME
    if not stamp.is_file() or not (root / "camera.json").is_file():
        return False
    try:
        return json.loads(stamp.read_bytes()) == spec.to_dict()
    except (ValueError, RecursionError):  # torn or foreign stamp: regenerate
        return False


def _adopt_legacy(root: Path) -> None:
    """A dataset an older paidvit's demo generated (its stamp, no synth manifest): record
    the files that generation wrote, so that a new spec replaces them and nothing else."""
    from ..synth.dataset import planned_files

    if Manifest.read(root) is not None or not (root / STAMP_NAME).is_file():
        return
    try:
        old = json.loads((root / STAMP_NAME).read_bytes())
        counts = [int(old[k]) for k in ("n_train", "n_val", "n_lightbox", "n_sunlamp")]
    except (ValueError, KeyError, TypeError, RecursionError):
        return  # not our stamp after all: synth will refuse the folder
    files, dirs = planned_files(*counts)
    Manifest.claim(root, "synth", adopt=True).add([*files, STAMP_NAME], dirs=dirs)
    logger.info("%s: recorded the files of the earlier demo dataset in its manifest", root)


def ensure_dataset(root: str | Path, spec: DatasetSpec, *, workers: int, progress: bool) -> Path:
    """Generate ``spec`` into ``root`` unless it is already there; returns ``root``.

    The stamp is written last, so an interrupted generation is redone, not reused.
    """
    from ..synth import generate_dataset

    root = Path(root)
    if dataset_matches(root, spec):
        logger.info("reusing the synthetic dataset in %s", root)
        return root
    _adopt_legacy(root)
    (root / STAMP_NAME).unlink(missing_ok=True)
    summary = generate_dataset(
        root,
        n_train=spec.n_train,
        n_val=spec.n_val,
        n_lightbox=spec.n_lightbox,
        n_sunlamp=spec.n_sunlamp,
        size=spec.size,
        seed=spec.seed,
        workers=workers,
        progress=progress,
        pose_sampler=spec.pose_sampler(),
        overwrite=(root / "camera.json").is_file(),
    )
    logger.info("%s", summary.format().splitlines()[1])
    Manifest.claim(root, "synth").add([STAMP_NAME])  # replaced with the dataset
    write_json(root / STAMP_NAME, spec.to_dict())
    return root
