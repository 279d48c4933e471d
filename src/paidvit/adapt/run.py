"""One adaptation run: base checkpoint + a domain's unlabelled images → adapted checkpoint.

::

    RUN/checkpoints/last.pt   a normal paidvit checkpoint (raw weights = the adapted ones,
                              no EMA) with an ``adapted`` record; resumable

The ``adapted`` record (also in ``paidvit evaluate``'s ``meta.adapted`` and the HTML
report) says what was adapted and from what: the base checkpoint's path, SHA-256 and
step, the domain and root, the image file names, the box source, the adapted parameter
names and count, the objective's weights, the seed and the steps done. A run folder
holding a ``last.pt`` of the same request (same base file, domain, images, settings)
continues from its step (``--steps`` may grow); any other request is refused.
"""

from __future__ import annotations

import hashlib
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from tqdm.auto import tqdm

from ..config import Config, config_from_dict, config_to_dict
from ..data import collate_pose_batch, open_speedplus
from ..data.unlabelled import images_folder, list_domain_images
from ..errors import UserError
from ..files import FolderLock, check_output_dir, folder_is_empty, remove_temp_files
from ..files.lock import LOCK_NAME
from ..losses import PaidVitObjective
from .anchor import AnchoredObjective
from .data import adapt_dataset, base_crops, image_subset, step_keys
from .params import adapt_loss_config, select_parameters

logger = logging.getLogger(__name__)

ALLOWED_PREFIXES: tuple[str, ...] = ("adapt.", "augment.", "data.")
"""Config keys ``adapt --set`` may change: the model's own keys come with its weights."""


@dataclass
class AdaptRequest:
    """What ``paidvit adapt`` was asked: paths, ``--set`` overrides, run options."""

    checkpoint: Path
    data: Path
    out: Path
    overrides: list[str] = field(default_factory=list)
    device: str = "auto"
    progress: bool = True
    use_ema: bool = True


@dataclass
class AdaptResult:
    checkpoint: Path
    step: int
    record: dict[str, Any]


def file_sha256(path: Path) -> str:
    """Hex SHA-256 of a file's bytes (read in 1 MiB blocks)."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def adapt_config(stored: dict[str, Any], overrides: list[str], source: str) -> Config:
    """The base checkpoint's config with ``overrides`` (``adapt.*``, ``augment.*``,
    ``data.*`` only); :class:`UserError` for any other key."""
    for item in overrides:
        key = item.partition("=")[0].strip()
        if not key.startswith(ALLOWED_PREFIXES):
            raise UserError(f"--set {item}: adapt changes only adapt.*, augment.* and data.* "
                            "keys (the model's keys come with its weights)")  # fmt: skip
    return config_from_dict(stored, f"{source}: stored config", overrides)


def _identity(record: dict[str, Any]) -> dict[str, Any]:
    """The fields a resumed run must share with the run it continues."""
    keys = ("base_sha256", "domain", "images", "box_source", "params", "objective", "settings")
    return {k: record[k] for k in keys}


def _settings(cfg: Config) -> dict[str, Any]:
    a = cfg.adapt
    return {"batch_size": a.batch_size, "lr": a.lr, "seed": a.seed, "box_outline": a.box_outline}


def _resume_state(last: Path, record: dict[str, Any]) -> dict[str, Any] | None:
    """The checkpoint to continue from, or None for a fresh run (``RUN`` empty or absent)."""
    from ..train.checkpoint import load_checkpoint

    if not last.is_file():
        folder = last.parent.parent
        if not _fresh(folder):
            raise UserError(f"{folder}: not empty and not an adaptation run (no "
                            "checkpoints/last.pt); give an empty or new --out")  # fmt: skip
        return None
    ckpt = load_checkpoint(last)
    stored = ckpt.get("adapted")
    if not isinstance(stored, dict):
        raise UserError(f"{last}: not an adapted checkpoint; give an empty or new --out")
    old, new = _identity(stored), _identity(record)
    changed = [k for k in new if old.get(k) != new[k]]
    if changed:
        raise UserError(f"{last}: an adaptation with other {', '.join(changed)}; give an empty "
                        "or new --out to start another")  # fmt: skip
    return ckpt


def _fresh(folder: Path) -> bool:
    """Whether a run folder holds nothing of a run: absent, empty (a lock aside), or only
    an empty ``checkpoints/`` (a first checkpoint write killed, its temporary removed)."""
    if folder_is_empty(folder):
        return True
    entries = {e.name: e for e in folder.iterdir() if e.name != LOCK_NAME}
    checkpoints = entries.get("checkpoints")
    return (
        list(entries) == ["checkpoints"] and checkpoints.is_dir() and folder_is_empty(checkpoints)
    )


def _save(path: Path, model, cfg: Config, extra: dict, optimizer, step: int, record, metrics):
    from ..train.checkpoint import TrainProgress, atomic_save, git_sha, make_checkpoint

    ckpt = make_checkpoint(
        cfg_dict=config_to_dict(cfg), num_illum_targets=extra["num_illum_targets"], model=model,
        ema=None, optimizer=optimizer, scheduler=None, scaler=None,
        progress=TrainProgress(step=step), rng=None, metrics={"adapt": metrics}, sha=git_sha(),
    )  # fmt: skip
    ckpt["adapted"] = {**record, "steps": step}
    atomic_save(ckpt, path)


def _base(request: AdaptRequest):
    """``(model, cfg, extra, base path)`` of the base checkpoint with the adapt settings."""
    from ..eval.evaluation import checkpoint_file
    from ..train import load_model_from_checkpoint
    from ..train.checkpoint import load_checkpoint, require_model_keys
    from ..train.runtime import resolve_device

    path = checkpoint_file(request.checkpoint).resolve()
    stored = require_model_keys(load_checkpoint(path), path)
    if stored.get("adapted"):
        logger.info("%s is itself adapted (%s): adapting it further", path,
                    stored["adapted"].get("domain"))  # fmt: skip
    cfg = adapt_config(stored["config"], request.overrides, str(path))
    device = resolve_device(request.device)
    model, _, extra = load_model_from_checkpoint(path, use_ema=request.use_ema, device=device)
    return model, cfg, extra, path, device


def _crops(model, cfg: Config, root, device, progress: bool):
    """The domain's images (a subset with ``adapt.images``) and the base model's boxes."""
    from ..eval.boxes import label_free_source
    from ..eval.unlabelled import EvalSettings, predict_poses

    domain = cfg.adapt.domain
    images = image_subset(list_domain_images(root, domain), cfg.adapt.images, cfg.adapt.seed)
    names = {domain: [r.filename for r in images]}
    source_name = "file" if cfg.adapt.boxes_file else "mask"
    folders = {domain: str(images_folder(root, domain))}
    source = label_free_source(source_name, model, cfg, names, root.camera,
                               cfg.adapt.boxes_file, folders)  # fmt: skip
    settings = EvalSettings(device, cfg.eval.batch_size, progress=progress)
    poses = predict_poses(model, cfg, root.camera, domain, images, source, settings)
    return base_crops(images, poses)


def _record(cfg: Config, path: Path, extra: dict, root, crops, params: list[str], model) -> dict:
    sizes = dict(model.named_parameters())
    return {
        "base_checkpoint": str(path),
        "base_sha256": file_sha256(path),
        "base_step": (extra.get("progress") or {}).get("step"),
        "base_weights": extra["weights"],
        "domain": cfg.adapt.domain,
        "data": str(Path(root.root).resolve()),
        "images": [r.filename for r in crops.records],
        "box_source": crops.box_source,
        "params": params,
        "parameter_count": int(sum(sizes[n].numel() for n in params)),
        "objective": {
            "entropy": cfg.adapt.entropy,
            "ppc": cfg.adapt.ppc,
            "se2": cfg.adapt.se2,
            "consistency_scale": cfg.adapt.consistency_scale,
            "consistency_split": cfg.adapt.consistency_split,
            "anchor": cfg.adapt.anchor,
        },
        "settings": _settings(cfg),
    }


def _optimise(model, objective, dataset, optimizer, cfg: Config, device, start: int, bar):
    """Steps ``start`` … ``adapt.steps − 1``; yields ``(step done, terms)`` after each."""
    a = cfg.adapt
    for step in range(start, a.steps):
        keys = step_keys(step, a.batch_size, len(dataset), a.seed)
        batch = collate_pose_batch([dataset[k] for k in keys]).to(device)
        loss = objective(model, batch)
        if not torch.isfinite(loss.total):
            values = {n: float(v) for n, v in loss.terms.items()}
            raise UserError(f"adapt step {step}: the objective is not finite ({values}); "
                            "lower adapt.lr")  # fmt: skip
        optimizer.zero_grad(set_to_none=True)
        loss.total.backward()
        optimizer.step()
        terms = {n: float(v) for n, v in loss.terms.items()} | {"total": float(loss.total.detach())}
        bar.update(1)
        bar.set_postfix({n: f"{v:.4f}" for n, v in terms.items()}, refresh=False)
        yield step + 1, terms


def adapt(request: AdaptRequest) -> AdaptResult:
    """Adapt ``request.checkpoint`` to ``adapt.domain`` of ``request.data``; returns the
    adapted checkpoint (``RUN/checkpoints/last.pt``)."""
    out = check_output_dir(request.out)
    model, cfg, extra, path, device = _base(request)
    root = open_speedplus(request.data)
    loss_cfg = adapt_loss_config(cfg, model.mask_head is not None, str(path))
    crops = _crops(model, cfg, root, device, request.progress)
    params = select_parameters(model, cfg.adapt.params)
    record = _record(cfg, path, extra, root, crops, params, model)
    last = out / "checkpoints" / "last.pt"
    with FolderLock(out, "adaptation folder"):
        if last.parent.is_dir():
            remove_temp_files(last.parent, any_pid=True)
        resumed = _resume_state(last, record)
        return _run(model, cfg, extra, root, crops, record, last, resumed, loss_cfg, device,
                    request.progress)  # fmt: skip


def _run(model, cfg, extra, root, crops, record, last, resumed, loss_cfg, device, progress):
    """The optimisation of :func:`adapt` in the locked run folder."""
    # The anchor copies the base weights: before a resumed run loads its own.
    objective = AnchoredObjective(PaidVitObjective(loss_cfg, cfg.model), model, cfg.adapt.anchor)
    optimizer = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad],
                                  lr=cfg.adapt.lr, weight_decay=0.0)  # fmt: skip
    start = 0
    if resumed is not None:
        model.load_state_dict(resumed["model"])
        optimizer.load_state_dict(resumed["optimizer"])
        start = int(resumed["progress"]["step"])
        logger.info("resuming %s at step %d of %d", last, start, cfg.adapt.steps)
    cfg.adapt.checkpoint = record["base_checkpoint"]
    logger.info("adapting %d parameters (%d tensors) on %d %s images (%s boxes), %d steps",
                record["parameter_count"], len(record["params"]), len(crops.records),
                cfg.adapt.domain, crops.box_source, cfg.adapt.steps)  # fmt: skip
    model.eval()  # no patch masking or drop path: only the chosen affines change
    dataset = adapt_dataset(model, cfg, crops, root.camera)
    bar = tqdm(total=cfg.adapt.steps, initial=start, desc=f"adapt {cfg.adapt.domain}",
               unit="step", disable=not progress)  # fmt: skip
    step, terms = start, (resumed or {}).get("metrics", {}).get("adapt", {})
    try:
        for step, terms in _optimise(model, objective, dataset, optimizer, cfg, device, start, bar):
            if step % cfg.adapt.save_every == 0 and step < cfg.adapt.steps:
                _save(last, model, cfg, extra, optimizer, step, record, terms)
    except KeyboardInterrupt:
        _save(last, model, cfg, extra, optimizer, step, record, terms)
        logger.warning("interrupted at step %d: %s saved, the same command continues", step, last)
        raise
    finally:
        bar.close()
    _save(last, model, cfg, extra, optimizer, step, record, terms)
    return AdaptResult(last, step, {**record, "steps": step})
