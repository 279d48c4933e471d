"""The training loop: one optimizer update per batch, read top to bottom.

Per batch: LR from the step (warm-up then cosine) → forward under autocast (bf16 on GPU),
objective in float32 → backward (DDP all-reduces the gradients) → clip → one all-reduce
of the loss, the terms and two flags (non-finite gradient, stop requested) → update and
EMA, or skip the update when anything is non-finite. Every ``log_every_steps`` updates
rank 0 logs the means, every ``ckpt_every_steps`` updates and at each epoch end a
checkpoint is written, every ``val_every_epochs`` epochs, every ``val_every_steps``
updates (when set) and at the end the EMA weights are validated and the best checkpoint
kept by the validation score.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any

import torch
from torch import nn
from torch.nn.parallel import DistributedDataParallel

from ..config import Config, config_to_dict
from ..data.batch import PoseBatch
from ..errors import UserError
from ..files import OutputError
from ..losses import PaidVitObjective
from .checkpoint import TrainProgress, atomic_save, load_weights, make_checkpoint
from .data_setup import TrainData
from .distributed import DistEnv, all_gather_objects, all_reduce_sum, weights_in_sync
from .faults import NonFiniteGuard, StopRequest
from .optim import build_ema, build_optimizer, build_scheduler, scaled_lr
from .progress import ProgressBar
from .run_dir import MetricsLog, RunDir
from .runtime import AutocastForward, capture_rng_state, resolve_precision
from .validate import gather_predictions, predict_split, score_summary

logger = logging.getLogger(__name__)


@dataclass
class _Interval:
    """Sums over the updates since the last log line."""

    steps: int = 0
    loss: float = 0.0
    terms: dict[str, float] = field(default_factory=dict)
    start: float = field(default_factory=time.perf_counter)

    def add(self, loss: float, terms: dict[str, float]) -> None:
        self.steps += 1
        self.loss += loss
        for name, value in terms.items():
            self.terms[name] = self.terms.get(name, 0.0) + value


class Trainer:
    """Owns the model, EMA, optimizer, schedule and loaders of one process.

    Args:
        cfg: the resolved config. env: this process in the job. run: the run folder.
        model: the (unwrapped) PAID-ViT on ``env.device``. data: the loaders.
        num_illum_targets: stored in checkpoints to rebuild the model.
        sha: the git commit stored in checkpoints. show_progress: rank 0's progress bar.
    """

    def __init__(
        self,
        cfg: Config,
        env: DistEnv,
        run: RunDir,
        model: nn.Module,
        data: TrainData,
        num_illum_targets: int,
        sha: str | None,
        show_progress: bool = True,
    ) -> None:
        tc = cfg.train
        self.cfg, self.env, self.run, self.data, self.sha = cfg, env, run, data, sha
        self.show_progress = show_progress
        self.cfg_dict = config_to_dict(cfg)
        self.model, self.num_illum_targets = model, num_illum_targets
        self.ema = build_ema(model, tc)
        self.global_batch = tc.batch_size * env.world_size
        self.optimizer = build_optimizer(model, tc, scaled_lr(tc.base_lr, self.global_batch))
        planned = tc.epochs * data.steps_per_epoch
        self.total_steps = min(planned, tc.max_steps) if tc.max_steps else planned
        self.scheduler = build_scheduler(self.optimizer, tc, self.total_steps, data.steps_per_epoch)
        self.amp_dtype = resolve_precision(tc.precision, env.device)
        self.scaler = torch.amp.GradScaler(env.device.type, enabled=False)
        self.objective = PaidVitObjective(cfg.loss, cfg.model)
        self.net = self._wrap(model)
        self.progress = TrainProgress()
        self.metrics: dict[str, Any] = {}
        self._last_ckpt_step: int | None = None
        self.log = MetricsLog(run, enabled=False)  # the real one comes with fit()
        self.stop: StopRequest | None = None
        self.stopping = False

    def _wrap(self, model: nn.Module) -> nn.Module:
        """DDP, optionally ``torch.compile``, and autocast around the network's forward.

        Not ``static_graph``: DDP then leaves gradients unsynchronised when the output is
        a dataclass (pytorch/pytorch#106690), as ``PaidVitOutput`` is.
        """
        net = model
        if self.env.distributed:
            net = DistributedDataParallel(
                model,
                device_ids=[self.env.device.index] if self.env.device.type == "cuda" else None,
                find_unused_parameters=self.cfg.train.ddp_find_unused_parameters,
            )
        if self.cfg.train.compile:
            net = torch.compile(net)
        return AutocastForward(net, self.env.device, self.amp_dtype)

    # --- state -------------------------------------------------------------------------

    def load_state(self, ckpt: dict[str, Any]) -> None:
        """Continue from a checkpoint written by :meth:`save` (RNG states are restored by
        the caller just before the loop). The LR schedule is the current config's (the
        same as the checkpoint's unless ``--set`` changed its length, batch or world)."""
        load_weights(self.model, ckpt["model"], f"{self.run.last}: the model weights")
        if self.ema is not None and ckpt.get("ema") is not None:
            load_weights(self.ema.module, ckpt["ema"], f"{self.run.last}: the ema weights")
        self.optimizer.load_state_dict(ckpt["optimizer"])
        if ckpt.get("scheduler") != self.scheduler.state_dict():
            logger.warning(  # the schedule is a function of the step: rebuilt, not loaded
                "the LR schedule differs from the checkpoint's (changed epochs, max_steps, "
                "batch or world size?): continuing on the schedule of the current config"
            )
        if ckpt.get("scaler"):
            self.scaler.load_state_dict(ckpt["scaler"])
        self.progress = TrainProgress.from_dict(ckpt["progress"])
        self.metrics = dict(ckpt.get("metrics") or {})
        self._last_ckpt_step = self.progress.step

    def save(self, best: bool = False) -> None:
        """Write ``last.pt`` (and ``best.pt``) on rank 0; every rank must call it (RNG gather).

        A failed write (e.g. a full disk) is logged and leaves the previous file intact.
        """
        rng = all_gather_objects(self.env, capture_rng_state())
        if not self.env.is_main:
            return
        ckpt = make_checkpoint(
            cfg_dict=self.cfg_dict, num_illum_targets=self.num_illum_targets, model=self.model,
            ema=None if self.ema is None else self.ema.module, optimizer=self.optimizer,
            scheduler=self.scheduler, scaler=self.scaler, progress=self.progress, rng=rng,
            metrics=self.metrics, sha=self.sha,
        )  # fmt: skip
        for path in (self.run.last, self.run.best) if best else (self.run.last,):
            try:
                atomic_save(ckpt, path)
            except OutputError as exc:
                logger.error("%s; the previous file is intact, training goes on", exc)
                self.log.log(
                    "checkpoint_failed", self.progress.step, path=str(path), error=str(exc)
                )
                continue
            if path == self.run.last:
                self._last_ckpt_step = self.progress.step

    def last_good(self) -> str:
        if self._last_ckpt_step is None:
            return "none (no checkpoint written yet)"
        return f"{self.run.last} (step {self._last_ckpt_step})"

    # --- one update ----------------------------------------------------------------------

    def _step(self, batch: PoseBatch) -> tuple[bool, float, dict[str, float], bool]:
        """One batch → ``(finite, mean loss over ranks, mean terms, stop requested)``."""
        tc, p = self.cfg.train, self.progress
        batch = self.data.to_device(batch, self.env.device)  # and the device augmentation
        self.scheduler.step_update(p.step + 1)
        try:
            out = self.objective(self.net, batch)  # the network under autocast, losses in fp32
        except RuntimeError as exc:
            if "find_unused_parameters" not in str(exc):
                raise
            raise UserError(
                "DDP: some parameters receive no gradient in this config; set "
                "train.ddp_find_unused_parameters=true (or switch the unused heads off)"
            ) from None
        self.optimizer.zero_grad(set_to_none=True)
        self.scaler.scale(out.total).backward()
        self.scaler.unscale_(self.optimizer)
        max_norm = tc.clip_grad_norm if tc.clip_grad_norm > 0 else math.inf
        grad_norm = torch.nn.utils.clip_grad_norm_(self.model.parameters(), max_norm)
        names = sorted(out.terms)
        local = torch.stack([
            out.total.detach().float(), (~torch.isfinite(grad_norm)).float(),
            torch.tensor(float(self._stop_requested()), device=grad_norm.device),
            *(out.terms[n].float() for n in names),
        ])  # fmt: skip
        summed = all_reduce_sum(self.env, local).tolist()  # on the device: NCCL needs it
        loss, terms = summed[0] / self.env.world_size, summed[3:]
        finite = math.isfinite(loss) and summed[1] == 0
        if finite:
            self.scaler.step(self.optimizer)
            self.scaler.update()
            p.step += 1
            if self.ema is not None:
                self.ema.update(self.model, step=p.step)
        else:
            self.optimizer.zero_grad(set_to_none=True)
        mean_terms = {n: v / self.env.world_size for n, v in zip(names, terms, strict=True)}
        return finite, loss, mean_terms, summed[2] > 0

    def _stop_requested(self) -> bool:
        return self.stop is not None and self.stop.requested is not None

    # --- validation ----------------------------------------------------------------------

    def validate(self) -> float | None:
        """Validate the EMA (else raw) weights on every split; returns the main split's score."""
        model = self.ema.module if self.ema is not None else self.model
        summaries = {}
        for split in self.data.val:
            local = predict_split(
                model, split.loader, split.domain, split.entries, self.env.device, self.amp_dtype
            )
            pred = gather_predictions(self.env, local)
            if pred is None:
                continue
            summaries[split.domain] = summary = score_summary(pred)
            self.log.log("val", self.progress.step, split=split.domain, **summary)
            logger.info(
                "step %d %s: score %.4f  E_t %.3f m  E_R %.2f°  (%d images%s)",
                self.progress.step, split.domain, summary["score_mean"], summary["E_t_m_mean"],
                summary["E_R_deg_mean"], summary["count"],
                ", official thresholds" if summary["thresholds"] else "",
            )  # fmt: skip
        self.metrics = {"step": self.progress.step, "val": summaries}
        main = summaries.get(self.data.val[0].domain)
        return None if main is None else main["score_mean"]

    def _validate_and_save(self) -> None:
        score = self.validate()
        p = self.progress
        best = (
            score is not None
            and math.isfinite(score)
            and (p.best_score is None or score < p.best_score)
        )
        if best:
            p.best_score, p.best_step = score, p.step
        self.save(best=best)

    # --- the loop ------------------------------------------------------------------------

    def _log_interval(self, interval: _Interval, bar: ProgressBar) -> _Interval:
        p, n = self.progress, max(interval.steps, 1)
        elapsed = time.perf_counter() - interval.start
        lr = self.optimizer.param_groups[0]["lr"]
        record = {
            "epoch": p.epoch + p.batch_in_epoch / self.data.steps_per_epoch,
            "loss": interval.loss / n, "lr": lr,
            "images_per_s": interval.steps * self.global_batch / max(elapsed, 1e-9),
            "nonfinite_total": p.nonfinite_total,
            **{f"loss_{k}": v / n for k, v in interval.terms.items()},
        }  # fmt: skip
        self.log.log("train", p.step, **record)
        bar.postfix(loss=record["loss"], lr=lr, img_s=record["images_per_s"])
        return _Interval()

    def _run_epoch(self, bar: ProgressBar, guard: NonFiniteGuard) -> bool:
        """The rest of the current epoch; False when training must stop inside it."""
        tc, p = self.cfg.train, self.progress
        interval = _Interval()
        for batch in self.data.train_batches(p.epoch, p.batch_in_epoch):
            finite, loss, terms, stop = self._step(batch)
            p.batch_in_epoch += 1
            bar.update()
            if not finite:
                self.log.log("nonfinite", p.step, loss=loss, in_row=p.nonfinite_in_row + 1)
            guard.record(finite, loss)
            if finite:
                interval.add(loss, terms)
                if p.step % tc.log_every_steps == 0:
                    interval = self._log_interval(interval, bar)
            if stop:
                self.stopping = True
                return False
            if tc.max_steps is not None and p.step >= tc.max_steps:
                return False
            if finite and tc.val_every_steps and p.step % tc.val_every_steps == 0:
                self._validate_and_save()
            elif finite and p.step % tc.ckpt_every_steps == 0:
                self.save()
        p.epoch, p.batch_in_epoch = p.epoch + 1, 0
        return True

    def fit(self, log: MetricsLog) -> TrainProgress:
        """Train until ``train.epochs`` (or ``max_steps``, or a stop signal); returns progress."""
        tc, p = self.cfg.train, self.progress
        self.log, self.stop, self.stopping = log, StopRequest(), False
        guard = NonFiniteGuard(p, tc.max_nonfinite_in_row, self.last_good)
        bar = ProgressBar(
            total=self.total_steps,
            initial=p.epoch * self.data.steps_per_epoch + p.batch_in_epoch,
            enabled=self.env.is_main and self.show_progress,
        )
        self.model.train()
        try:
            while p.epoch < tc.epochs:
                completed = self._run_epoch(bar, guard)
                if not completed:
                    break
                validated = self.metrics.get("step") == p.step  # by val_every_steps
                if (p.epoch % tc.val_every_epochs == 0 or p.epoch == tc.epochs) and not validated:
                    self._validate_and_save()
                else:
                    self.save()
        finally:
            bar.close()
            self.stop.close()
        return self._finish(interrupted=self.stopping)

    def _finish(self, interrupted: bool) -> TrainProgress:
        p = self.progress
        if interrupted:
            logger.warning("stop requested: checkpoint at step %d in %s (it resumes from there)",
                           p.step, self.run.root)  # fmt: skip
            self.save()
        elif self.metrics.get("step") != p.step:
            self._validate_and_save()
        digests = weights_in_sync(self.env, self.model)
        self.log.log(
            "end", p.step, epoch=p.epoch, interrupted=interrupted, best_score=p.best_score,
            best_step=p.best_step, nonfinite_total=p.nonfinite_total, weights_digest=digests,
        )  # fmt: skip
        return p
