"""Writing a synthetic dataset in the exact SPEED+ layout (docs/conventions.md §3).

::

    OUT/camera.json
    OUT/synthetic/images/img000001.jpg ...   train.json  validation.json  masks/*.png
    OUT/lightbox/images/img000001.jpg ...    test.json   masks/*.png
    OUT/sunlamp/images/img000001.jpg ...     test.json   masks/*.png
    OUT/paidvit-manifest.json                every file synth writes, recorded before writing

``--overwrite`` (``overwrite=True``) removes exactly the files the manifest records, so
files added beside them survive, and a folder without synth's manifest (a real SPEED+
root) is never overwritten. Every file is written atomically (temporary file, rename).

Training images are ``img000001 … img<n_train>``, validation images continue the
numbering in the same ``synthetic/images`` folder; lightbox and sunlamp each start at
``img000001`` (file names repeat across domains, as in SPEED+). Label entries have the
real field names ``filename``, ``q_vbs2tango_true`` (wxyz) and ``r_Vo2To_vbs_true`` (m),
written by :func:`paidvit.geometry.pose_to_speedplus_label`.

Determinism: the pose and the appearance of image ``i`` of a split come from
``SeedSequence([seed, split id, i])`` only, so the bytes written are the same for any
number of workers.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch

from .. import geometry
from ..data.speedplus import SPLITS
from ..errors import UserError
from ..files import (
    MANIFEST_NAME,
    FolderLock,
    Manifest,
    check_output_dir,
    folder_is_empty,
    write_bytes,
    write_json,
)
from .camera import CameraModel, speedplus_camera, torch_threads
from .poses import PoseSampler, UniformPoseSampler
from .stats import DomainStats, ImageCounts, image_counts
from .visibility import keypoint_visibility

log = logging.getLogger(__name__)

SPLIT_DOMAINS: dict[str, str] = {
    "synthetic/train": "synthetic",
    "synthetic/validation": "synthetic",
    "lightbox": "lightbox",
    "sunlamp": "sunlamp",
}
"""Split → illumination domain, in generation order (also the split ids 0–3 of the RNG)."""
JPEG_QUALITY = 95
PNG_MASK_OPTIONS = [
    cv2.IMWRITE_PNG_COMPRESSION, 1,
    cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_RLE,
    cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE,
]  # fmt: skip
"""8-bit grayscale masks, run-length coded without row filters: 4× faster than the default
and smaller on binary masks."""
STAGES = ("pose", "render", "remap", "post", "stats", "encode", "write")
"""Per-image stages timed by the generator (render = GL passes and read-back)."""
MIN_SIZE_PX, MAX_SIZE_PX = 32, 8192


@dataclass(frozen=True)
class _Task:
    split: str
    index: int
    filename: str

    def __str__(self) -> str:
        return f"{self.split} image {self.filename}"


@dataclass(frozen=True)
class _Result:
    label: dict[str, Any]
    counts: ImageCounts
    seconds: dict[str, float]
    """Time per stage of this image (see :data:`STAGES`)."""


@dataclass(frozen=True)
class _Job:
    """What every worker needs (sent once per worker)."""

    root: Path
    camera: CameraModel
    seed: int
    sampler: Any


@dataclass
class SynthSummary:
    """What :func:`generate_dataset` did.

    Attributes:
        root: the dataset folder.
        size: ``(width, height)`` of the images.
        counts: images per split.
        seconds: wall time of the generation (rendering and writing).
        workers: worker processes used.
        domain_stats: per domain (``synthetic``, ``lightbox``, ``sunlamp``) statistics,
            see :mod:`paidvit.synth.stats`.
        stage_ms: mean milliseconds per image of each of :data:`STAGES`, as measured in
            the process that rendered it (with several workers they overlap in time).
    """

    root: Path
    size: tuple[int, int]
    counts: dict[str, int]
    seconds: float
    workers: int
    domain_stats: dict[str, DomainStats] = field(default_factory=dict)
    stage_ms: dict[str, float] = field(default_factory=dict)

    @property
    def images(self) -> int:
        return sum(self.counts.values())

    @property
    def images_per_second(self) -> float:
        return self.images / max(self.seconds, 1e-9)

    def format(self) -> str:
        """A human-readable multi-line report."""
        w, h = self.size
        split_text = ", ".join(f"{k} {v}" for k, v in self.counts.items())
        lines = [
            f"wrote {self.images} images ({split_text}) of {w}x{h} to {self.root}",
            f"in {self.seconds:.1f} s with {self.workers} worker(s): "
            f"{self.images_per_second:.1f} images/s",
            "per image: " + ", ".join(f"{k} {v:.1f}" for k, v in self.stage_ms.items()) + " ms",
            f"{'domain':<10} {'images':>6} {'mean int.':>9} {'saturated':>9} {'shadowed fg':>11} "
            f"{'contrast':>8} {'keypoints visible/seen':>22}",
        ]
        for name, s in self.domain_stats.items():
            lines.append(
                f"{name:<10} {s.images:>6} {s.mean_intensity:>9.3f} "
                f"{s.saturated_fraction:>9.4f} {s.shadowed_fraction:>11.3f} {s.contrast:>8.3f} "
                f"{s.keypoints_visible:>13.2f} / {s.keypoints_seen:<6.2f}"
            )
        return "\n".join(lines)


def _check_arguments(counts: dict[str, int], size: tuple[int, int], seed: int, workers: int):
    for split, n in counts.items():
        if not isinstance(n, int | np.integer) or n < 0:
            raise UserError(f"the number of {split} images must be a non-negative integer, got {n}")
    if sum(counts.values()) == 0:
        raise UserError("nothing to generate: every image count is 0")
    w, h = size
    if not all(isinstance(x, int | np.integer) and MIN_SIZE_PX <= x <= MAX_SIZE_PX for x in size):
        raise UserError(f"image size must be WxH with {MIN_SIZE_PX}..{MAX_SIZE_PX} px, got {w}x{h}")
    if not isinstance(seed, int | np.integer) or seed < 0:
        raise UserError(f"seed must be a non-negative integer, got {seed}")
    if not isinstance(workers, int | np.integer) or workers < 1:
        raise UserError(f"workers must be a positive integer, got {workers}")


SHEET_NAME = "contact_sheet.png"


def _planned(tasks: list[_Task]) -> tuple[list[str], list[str]]:
    """Every file (and folder) a generation of ``tasks`` writes, relative to OUT."""
    domains = sorted({f for f, _ in SPLITS.values()})
    files = ["camera.json", SHEET_NAME, *(f"{f}/{name}" for f, name in SPLITS.values())]
    for task in tasks:
        folder = SPLITS[task.split][0]
        files += [f"{folder}/images/{task.filename}",
                  f"{folder}/masks/{Path(task.filename).stem}.png"]  # fmt: skip
    dirs = [*domains, *(f"{d}/{sub}" for d in domains for sub in ("images", "masks"))]
    return files, dirs


def planned_files(n_train: int, n_val: int, n_lightbox: int, n_sunlamp: int):
    """``(files, folders)`` a generation of these counts writes, relative to OUT (what its
    manifest records)."""
    counts = dict(zip(SPLIT_DOMAINS, (n_train, n_val, n_lightbox, n_sunlamp), strict=True))
    return _planned(_tasks(counts))


def _prepare_out_dir(out: Path, overwrite: bool, tasks: list[_Task]) -> Manifest:
    """Claim OUT for this dataset; with ``overwrite`` first remove the files an earlier
    generation recorded in OUT's manifest, and nothing else. A folder synth did not
    write (a real SPEED+ root) is never overwritten. The caller holds OUT's lock."""
    manifest = Manifest.read(out)
    if manifest is None and not folder_is_empty(out):
        if (out / "camera.json").is_file():
            raise UserError(f"{out}: holds a dataset that paidvit synth did not write (no "
                            f"{MANIFEST_NAME}); it is never overwritten; choose another "
                            "OUT")  # fmt: skip
        raise UserError(f"{out}: folder is not empty and holds no dataset; choose another")
    if manifest is not None and manifest.tool == "synth" and manifest.files:
        if not overwrite:
            raise UserError(f"{out}: already holds a dataset; pass --overwrite to replace it")
        kept = manifest.clear()
        if kept:
            log.warning("%s: --overwrite kept %d file(s) synth did not write, e.g. %s", out,
                        len(kept), kept[0])  # fmt: skip
    manifest = Manifest.claim(out, "synth", what="synthetic dataset folder")
    files, dirs = _planned(tasks)
    manifest.add(files, dirs=dirs)
    try:
        for d in dirs:
            (out / d).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"{out}: cannot create the dataset folders: {exc.strerror}") from None
    return manifest


def _tasks(counts: dict[str, int]) -> list[_Task]:
    tasks = []
    for split, n in counts.items():
        first = counts["synthetic/train"] + 1 if split == "synthetic/validation" else 1
        tasks += [_Task(split, i, f"img{first + i:06d}.jpg") for i in range(n)]
    return tasks


def image_rngs(
    seed: int, split: str, index: int
) -> tuple[np.random.Generator, np.random.Generator]:
    """The (pose, appearance) generators of image ``index`` of ``split``."""
    split_id = list(SPLIT_DOMAINS).index(split)
    pose_seq, look_seq = np.random.SeedSequence([seed, split_id, index]).spawn(2)
    return np.random.default_rng(pose_seq), np.random.default_rng(look_seq)


def _render_task(job: _Job, renderers: dict[str, Any], task: _Task) -> _Result:
    """Render, encode and write one image and its mask; return its label, counts, timings."""
    from .renderer import TangoRenderer

    domain = SPLIT_DOMAINS[task.split]
    if domain not in renderers:
        renderers[domain] = TangoRenderer(camera=job.camera, domain=domain)
    renderer = renderers[domain]
    before = dict(renderer.timings)
    t0 = time.perf_counter()
    pose_rng, look_rng = image_rngs(job.seed, task.split, task.index)
    R, t = job.sampler.sample(pose_rng, job.camera)
    t1 = time.perf_counter()
    image, mask, unlit, *_ = renderer.render_detailed(R, t, look_rng)
    t2 = time.perf_counter()
    counts = image_counts(image, mask, unlit, *keypoint_visibility(R, t, job.camera))
    t3 = time.perf_counter()
    ok_img, jpg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    ok_mask, png = cv2.imencode(".png", mask, PNG_MASK_OPTIONS)
    if not (ok_img and ok_mask):
        raise RuntimeError(f"OpenCV could not encode {task.filename}")
    t4 = time.perf_counter()
    folder = job.root / SPLITS[task.split][0]
    write_bytes(folder / "images" / task.filename, jpg.tobytes(), durable=False)
    write_bytes(folder / "masks" / (Path(task.filename).stem + ".png"), png.tobytes(),
                durable=False)  # fmt: skip
    q, r = geometry.pose_to_speedplus_label(torch.from_numpy(R), torch.from_numpy(t))
    label = {
        "filename": task.filename,
        "q_vbs2tango_true": q.tolist(),
        "r_Vo2To_vbs_true": r.tolist(),
    }
    seconds = {k: renderer.timings[k] - before.get(k, 0.0) for k in ("render", "remap", "post")}
    seconds.update(pose=t1 - t0, stats=t3 - t2, encode=t4 - t3, write=time.perf_counter() - t4)
    return _Result(label, counts, seconds)


_WORKER: dict[str, Any] = {}


def _init_worker(job: _Job) -> None:
    from .renderer import configure_worker_threads

    configure_worker_threads()
    _WORKER["job"] = job
    _WORKER["renderers"] = {}


def _worker_task(task: _Task) -> _Result:
    return _render_task(_WORKER["job"], _WORKER["renderers"], task)


MAX_POOL_RESTARTS = 3
"""Renderer processes that may die (a crash in the GL driver) before generation gives up."""


def pool_results(
    work: Callable[[Any], Any],
    tasks: Sequence[Any],
    workers: int,
    initializer: Callable[..., None] | None = None,
    initargs: tuple = (),
) -> Iterator[Any]:
    """Yield ``work(task)`` for each task, in task order, from ``workers`` spawned processes.

    A process that dies (e.g. a crash inside the GL driver, which a
    ``multiprocessing.Pool`` would wait on forever) breaks the pool; a fresh pool then
    runs the tasks not yet yielded (an image depends only on its task, so the output is
    the same bytes). After :data:`MAX_POOL_RESTARTS` deaths: :class:`UserError`.
    ``initializer(*initargs)`` runs once in each process.
    """
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool

    done, restarts = 0, 0
    while done < len(tasks):
        rest = tasks[done:]
        chunk = max(1, min(8, len(rest) // (8 * workers)))
        executor = ProcessPoolExecutor(
            workers, mp_context=mp.get_context("spawn"), initializer=initializer,
            initargs=initargs,
        )  # fmt: skip
        try:
            for result in executor.map(work, rest, chunksize=chunk):
                yield result
                done += 1
        except BrokenProcessPool as exc:
            restarts += 1
            if restarts > MAX_POOL_RESTARTS:
                raise UserError(
                    f"synth: renderer processes died {restarts} times (last near {tasks[done]}); "
                    "run with --workers 1 to see the error in this process"
                ) from exc
            log.warning("a renderer process died near %s; restarting the pool for the %d "
                        "images left (same output)", tasks[done], len(tasks) - done)  # fmt: skip
        finally:
            executor.shutdown(wait=True, cancel_futures=True)


def _run(job: _Job, tasks: list[_Task], workers: int, progress: bool):
    """Yield ``(task, result)`` in task order, in-process or from spawned processes."""
    from tqdm import tqdm

    bar = tqdm(total=len(tasks), unit="img", desc="synth", disable=not progress)
    try:
        if workers == 1:
            renderers: dict[str, Any] = {}
            with torch_threads(1):  # the per-image geometry is many tiny torch ops
                for task in tasks:
                    yield task, _render_task(job, renderers, task)
                    bar.update()
            return
        results = pool_results(_worker_task, tasks, workers, _init_worker, (job,))
        for task, result in zip(tasks, results, strict=True):
            yield task, result
            bar.update()
    finally:
        bar.close()


def generate_dataset(
    out_dir: str | Path,
    *,
    n_train: int,
    n_val: int,
    n_lightbox: int,
    n_sunlamp: int,
    size: tuple[int, int] = (640, 400),
    seed: int = 0,
    workers: int = 1,
    progress: bool = True,
    pose_sampler: PoseSampler | None = None,
    overwrite: bool = False,
) -> SynthSummary:
    """Render a SPEED+-layout dataset into ``out_dir`` (see the module docstring).

    Args:
        out_dir: a new or empty folder (or one holding a dataset synth wrote, with ``overwrite``).
        n_train, n_val, n_lightbox, n_sunlamp: images per split (≥ 0).
        size: ``(width, height)``; the SPEED+ camera is scaled to it (``camera.json``).
        seed: the dataset seed; the output bytes depend only on it and the arguments.
        workers: processes (each with its own GL context); 1 renders in this process.
        progress: show a tqdm progress bar.
        pose_sampler: a :class:`~paidvit.synth.poses.PoseSampler` (default
            :class:`~paidvit.synth.poses.UniformPoseSampler`).
        overwrite: replace a dataset synth wrote in ``out_dir`` (only its recorded files).

    Returns:
        the :class:`SynthSummary` (counts, time, per-domain statistics).
    """
    counts = dict(zip(SPLIT_DOMAINS, (n_train, n_val, n_lightbox, n_sunlamp), strict=True))
    size = tuple(size)  # type: ignore[assignment]
    _check_arguments(counts, size, seed, workers)
    root = Path(out_dir)
    if os.path.lexists(root) and not root.is_dir():
        raise UserError(f"{root}: exists and is not a folder")
    check_output_dir(root, option="OUT")
    tasks = _tasks(counts)
    with FolderLock(root, "dataset folder"):
        _prepare_out_dir(root, overwrite, tasks)
        return _generate(root, counts, size, tasks, int(seed), workers, progress, pose_sampler)


def _generate(
    root: Path,
    counts: dict[str, int],
    size: tuple[int, int],
    tasks: list[_Task],
    seed: int,
    workers: int,
    progress: bool,
    pose_sampler: PoseSampler | None,
) -> SynthSummary:
    camera = speedplus_camera(size)
    write_json(root / "camera.json", camera.to_json())
    job = _Job(root, camera, seed, pose_sampler or UniformPoseSampler())
    labels: dict[str, list[dict]] = {split: [] for split in counts}
    per_domain: dict[str, list[ImageCounts]] = {}
    stage_s = dict.fromkeys(STAGES, 0.0)
    workers = min(workers, len(tasks))
    start = time.perf_counter()
    for task, result in _run(job, tasks, workers, progress):
        labels[task.split].append(result.label)
        per_domain.setdefault(SPLIT_DOMAINS[task.split], []).append(result.counts)
        for stage, seconds in result.seconds.items():
            stage_s[stage] += seconds
    for split, entries in labels.items():
        folder, label_file = SPLITS[split]
        write_json(root / folder / label_file, entries)
    seconds = time.perf_counter() - start
    return SynthSummary(
        root=root,
        size=size,
        counts=counts,
        seconds=seconds,
        workers=workers,  # type: ignore[arg-type]
        domain_stats={d: DomainStats.from_counts(c) for d, c in per_domain.items()},
        stage_ms={k: 1e3 * v / len(tasks) for k, v in stage_s.items()},
    )
