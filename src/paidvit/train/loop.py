"""``train()``: one function from a config and a dataset to a run folder, on any world size.

It joins the torchrun job (or runs alone), checks the dataset, builds the model (the same
initial weights on every rank, from ``train.seed``), continues from ``RUN_DIR`` when
resuming — weights, EMA, optimizer, schedule, step, position inside the epoch and every
rank's RNG states — trains, and tears the process group down with a barrier first.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from ..config import Config, ModelConfig, config_to_yaml, validate_config
from ..data import ILLUM_TARGET_NAMES
from ..errors import UserError
from ..files import FolderLock
from ..models import build_model, count_parameters, resolve_weights, without_pretrained_weights
from .checkpoint import TrainProgress, git_sha, load_checkpoint, model_config_changes
from .data_setup import build_train_data
from .distributed import DistEnv, broadcast_object, init_distributed, teardown
from .run_dir import MetricsLog, RunDir, lock_run_dir, prepare_run_dir, write_run_info
from .runtime import restore_rng_state, seed_everything, set_deterministic
from .trainer import Trainer

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrainResult:
    """How a call to :func:`train` ended: its progress, and whether a signal stopped it."""

    progress: TrainProgress
    interrupted: bool
    run_dir: Path


def _restore_rng(env: DistEnv, ckpt: dict[str, Any], seed: int) -> None:
    """This rank's RNG states from the checkpoint; fresh seeds if the world size changed."""
    states = ckpt.get("rng") or []
    if len(states) == env.world_size:
        restore_rng_state(states[env.rank])
        return
    if env.is_main:
        logger.warning(
            "resuming on %d processes a run checkpointed on %d: the data order and random "
            "augmentations of the rest of this epoch differ from an uninterrupted run",
            env.world_size, len(states),
        )  # fmt: skip
    seed_everything(seed + 1000 * env.rank + ckpt["progress"]["step"])


def _model_config(cfg: Config, env: DistEnv, resume: bool) -> ModelConfig:
    """What to build: on a resume a random-init backbone (the checkpoint has the weights);
    otherwise the config's, its pretrained weights fetched on rank 0 first (every rank
    then finds them in the cache), or the one-line offline error on every rank."""
    if resume:
        return without_pretrained_weights(cfg.model)
    problem = None
    if env.is_main:
        try:
            resolve_weights(cfg.model.backbone)
        except UserError as exc:
            problem = str(exc)
    problem = broadcast_object(env, problem)
    if problem:
        raise UserError(problem)
    return cfg.model


def _build_trainer(
    cfg: Config, env: DistEnv, run: RunDir, sha: str | None, progress: bool, resume: bool
) -> Trainer:
    model_cfg = _model_config(cfg, env, resume)
    seed_everything(cfg.train.seed)  # identical initial weights on every rank
    model = build_model(model_cfg, len(ILLUM_TARGET_NAMES)).to(env.device)
    if env.is_main:
        logger.info(
            "model %s: %.2f M trainable parameters on %s (world size %d)",
            cfg.model.backbone.name, count_parameters(model) / 1e6, env.device, env.world_size,
        )  # fmt: skip
    data = build_train_data(cfg, env, run.root, model.patch_size, cfg.data.skip_bad)
    return Trainer(cfg, env, run, model, data, len(ILLUM_TARGET_NAMES), sha, progress)


def train(
    cfg: Config, out_dir: str | Path, *, resume: bool = False, progress: bool = True
) -> TrainResult:
    """Train ``cfg`` on ``cfg.data.root`` into ``out_dir``; continue it when ``resume``.

    ``progress``: rank 0's progress bar (off: only the log lines and metrics.jsonl).

    A broken dataset is refused unless ``cfg.data.skip_bad``, which leaves the bad
    entries out and lists them in the run folder.

    Works alone or under torchrun (every rank calls it). Raises :class:`UserError` for a
    bad run folder or dataset, and :class:`~paidvit.train.faults.TrainingDiverged` after
    ``train.max_nonfinite_in_row`` non-finite steps in a row.
    """
    validate_config(cfg)  # also what a caller changed after loading
    if cfg.data.root is None:
        raise UserError("no dataset: pass --data ROOT (or set data.root)")
    run = RunDir(Path(out_dir))
    env = init_distributed(cfg.train.device)
    clean, lock = False, None
    try:
        lock = _prepare_run_dir(env, run, resume)
        result = _train(cfg, env, run, resume, progress)
        clean = True
        return result
    except UserError:
        clean = True  # raised on every rank at the same point (shared decisions)
        raise
    finally:
        teardown(env, synchronise=clean)
        if lock is not None:
            lock.release()


def _prepare_run_dir(env: DistEnv, run: RunDir, resume: bool) -> FolderLock | None:
    """Rank 0 takes the run folder's lock, checks the folder (and for a fresh start clears
    what an earlier attempt wrote); all ranks share the verdict. Returns rank 0's lock."""
    problem, lock = None, None
    if env.is_main:
        try:
            lock = lock_run_dir(run)
            prepare_run_dir(run, resume)
        except BaseException as exc:
            if lock is not None:
                lock.release()
                lock = None
            if not isinstance(exc, UserError):
                raise
            problem = str(exc)
    problem = broadcast_object(env, problem)
    if problem:
        raise UserError(problem)
    return lock


def _train(cfg: Config, env: DistEnv, run: RunDir, resume: bool, progress: bool) -> TrainResult:
    set_deterministic(cfg.train.deterministic)
    if env.device.type == "cpu" and cfg.train.cpu_threads is not None:
        torch.set_num_threads(cfg.train.cpu_threads)
    ckpt = load_checkpoint(run.last) if resume else None
    changes = model_config_changes(ckpt["config"], cfg) if ckpt is not None else []
    if changes:
        raise UserError(f"{run.last}: --resume cannot change the model ({'; '.join(changes)}); "
                        "start a new run for another model")  # fmt: skip
    sha = git_sha() if env.is_main else None
    trainer = _build_trainer(cfg, env, run, sha, progress, resume=ckpt is not None)
    resumed_at = None if ckpt is None else ckpt["progress"]["step"]
    if env.is_main:
        write_run_info(run, config_to_yaml(cfg), env.world_size, sha, resumed_at)
    seed_everything(cfg.train.seed + env.rank)
    if ckpt is not None:
        trainer.load_state(ckpt)
        _restore_rng(env, ckpt, cfg.train.seed)
        if env.is_main:
            logger.info("resuming %s at step %d", run.root, resumed_at)
        del ckpt
    log = MetricsLog(run, enabled=env.is_main, resume_step=resumed_at)
    try:
        progress = trainer.fit(log)
        return TrainResult(progress, trainer.stopping, run.root)
    finally:
        log.close()
        if env.device.type == "cuda" and env.is_main:
            peak = torch.cuda.max_memory_allocated(env.device) / 2**30
            logger.info("peak GPU memory %.2f GiB", peak)
