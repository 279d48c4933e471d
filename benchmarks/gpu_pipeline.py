"""The data and training sections of the GPU check: ``paidvit synth`` and its EGL renderer,
the training loader's feed rate, 300 G3 steps with a SIGKILL and a resume, ONNX export.

The generated set (``ctx.state["data_root"]``) serves the loader and the training run;
when the generator cannot render (no EGL, no moderngl), :func:`drawn_dataset` writes a
SPEED+-layout set with OpenCV instead (the Tango wireframe and its filled outline as the
mask, on a dark background) so that the sections after it still run.
"""

from __future__ import annotations

import itertools
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from common import CONFIGS, REPO_ROOT

if TYPE_CHECKING:
    from gpu_sections import Context

_PROBE = """
import json, moderngl
out = []
for i in range(4):
    try:
        c = moderngl.create_standalone_context(backend="egl", require=330, device_index=i)
        out.append({k: c.info[k] for k in ("GL_VENDOR", "GL_RENDERER", "GL_VERSION")})
        c.release()
    except Exception as exc:
        out.append({"error": str(exc).splitlines()[0] if str(exc) else type(exc).__name__})
        break
print(json.dumps(out))
"""
"""Lists the EGL devices moderngl can open (device 0 is what ``paidvit synth`` uses)."""


def _env() -> dict[str, str]:
    src = str(REPO_ROOT / "src")
    path = os.environ.get("PYTHONPATH")
    return {**os.environ, "PYTHONPATH": f"{src}{os.pathsep}{path}" if path else src}


def _paidvit(args: list[str], timeout: float) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "paidvit", *args], capture_output=True, text=True,
                          timeout=timeout, env=_env(), check=False)  # fmt: skip


def drawn_dataset(root: Path, size: tuple[int, int], n_train: int, n_val: int) -> None:
    """A SPEED+-layout set drawn with OpenCV: uniform poses, the projected Tango wireframe on
    a dark, noisy background, masks = the filled convex hull of the projected keypoints
    (written by threads: OpenCV encodes without the GIL)."""
    from concurrent.futures import ThreadPoolExecutor

    import cv2
    import numpy as np
    import torch

    from paidvit import geometry
    from paidvit.constants import TANGO_KEYPOINTS_M, TANGO_WIREFRAME_EDGES
    from paidvit.files import write_image, write_json
    from paidvit.synth.camera import speedplus_camera
    from paidvit.synth.poses import UniformPoseSampler

    camera, rng = speedplus_camera(size), np.random.default_rng(0)
    (root / "synthetic" / "images").mkdir(parents=True, exist_ok=True)
    (root / "synthetic" / "masks").mkdir(exist_ok=True)
    write_json(root / "camera.json", camera.to_json())
    K, dist = torch.from_numpy(camera.K), torch.from_numpy(camera.dist)
    points = torch.tensor(TANGO_KEYPOINTS_M, dtype=torch.float64)
    background = rng.normal(20, 6, (size[1], size[0])).clip(0, 255).astype(np.uint8)
    poses = [UniformPoseSampler().sample(rng, camera) for _ in range(n_train + n_val)]

    def draw(i: int) -> dict[str, Any]:
        R, t = (torch.from_numpy(x) for x in poses[i])
        uv = geometry.project_points(points @ R.T + t, K, dist).numpy()
        image, mask = background.copy(), np.zeros_like(background)
        cv2.fillConvexPoly(mask, cv2.convexHull(uv.astype(np.int32)), 255)
        image[mask > 0] = 90
        for a, b in TANGO_WIREFRAME_EDGES:
            cv2.line(image, tuple(map(int, uv[a])), tuple(map(int, uv[b])), 220, 2)
        name = f"img{i:06d}.jpg"
        write_image(root / "synthetic" / "images" / name, image)
        write_image(root / "synthetic" / "masks" / f"img{i:06d}.png", mask)
        q, r = geometry.pose_to_speedplus_label(R, t)
        return {"filename": name, "q_vbs2tango_true": q.tolist(), "r_Vo2To_vbs_true": r.tolist()}

    with ThreadPoolExecutor(os.cpu_count() or 1) as pool:
        labels = list(pool.map(draw, range(n_train + n_val)))
    for split, part in (("train", labels[:n_train]), ("validation", labels[n_train:])):
        write_json(root / "synthetic" / f"{split}.json", part)


def _probe_egl(timeout: float) -> list[dict[str, str]]:
    proc = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True,
                          timeout=timeout, env=_env(), check=False)  # fmt: skip
    if proc.returncode != 0:
        return [{"error": (proc.stderr.strip().splitlines() or ["probe failed"])[-1]}]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def synth(ctx: Context, record: dict[str, Any]) -> None:
    """``paidvit synth`` of the check's set, timed, with the renderer it used."""
    plan, root = ctx.plan, ctx.work / "speedplus"
    record["egl_devices"] = devices = _probe_egl(60)
    renderer = devices[0].get("GL_RENDERER") if devices else None
    vendor = devices[0].get("GL_VENDOR", "") if devices else ""
    record["renderer"] = renderer
    record["vendor_egl"] = (
        bool(renderer)
        and "mesa" not in vendor.lower()
        and "llvmpipe" not in (renderer or "").lower()
    )
    w, h = plan.image_size
    args = ["synth", str(root), "--train", str(plan.n_train), "--val", str(plan.n_val),
            "--lightbox", "0", "--sunlamp", "0", "--size", f"{w}x{h}", "--workers",
            str(plan.synth_workers), "--no-sheet", "--quiet", "--overwrite"]  # fmt: skip
    start = time.perf_counter()
    proc = _paidvit(args, timeout=ctx.remaining())
    record["wall_s"] = round(time.perf_counter() - start, 1)
    match = re.search(r"in ([\d.]+) s with (\d+) worker\(s\): ([\d.]+) images/s", proc.stdout)
    if proc.returncode != 0 or match is None:
        tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        drawn_dataset(root, plan.image_size, plan.n_train, plan.n_val)
        ctx.state["data_root"] = str(root)
        record["fallback_data"] = "OpenCV-drawn wireframes (paidvit synth failed)"
        raise RuntimeError(f"paidvit synth exited with {proc.returncode}: {tail}")
    stages = proc.stdout.split("per image:")[-1].splitlines()[0].strip()
    record.update(images=plan.n_train + plan.n_val, size=f"{w}x{h}", workers=int(match[2]),
                  generator_s=float(match[1]), images_per_s=float(match[3]),
                  stages=stages)  # fmt: skip
    ctx.state["data_root"] = str(root)


def _g3_dataset(ctx: Context, on_device: bool):
    from paidvit.config import load_config
    from paidvit.data import PoseDataset, open_speedplus
    from paidvit.data.mask_index import MaskIndex, index_folder_in_root, write_mask_index
    from paidvit.models import backbone_mean_std

    cfg = load_config(CONFIGS / "g3.yaml", list(ctx.plan.overrides))
    root = open_speedplus(ctx.state["data_root"])
    records = root.split("train")
    folder = index_folder_in_root(root, "train")
    if not (folder / "index.json").is_file():
        write_mask_index(records, folder, workers=ctx.plan.loader_workers, progress=False)
    mean, std = backbone_mean_std(cfg.model.backbone)
    return PoseDataset(
        records, root.camera, data_cfg=cfg.data, augment_cfg=cfg.augment,
        img_size=cfg.model.backbone.img_size, patch_size=16, mean=mean, std=std, train=True,
        seed=0, mask_index=MaskIndex(folder), augment_on_device=on_device,
    )  # fmt: skip


def _feed_rate(ctx: Context, on_device: bool) -> dict[str, Any]:
    """Samples/s of the G3 training loader into device memory, augmentation included."""
    from gpu_model import sync
    from paidvit.data import build_loader

    plan = ctx.plan
    ds = _g3_dataset(ctx, on_device)
    loader = build_loader(ds, batch_size=plan.loader_batch, shuffle=True, seed=0,
                          num_workers=plan.loader_workers, drop_last=True)  # fmt: skip
    augment = ds.device_augment()
    warmup, timed, augment_s = 2 * plan.loader_workers, plan.loader_timed_batches, 0.0

    def batches():
        for epoch in itertools.count():
            loader.set_epoch(epoch)
            yield from loader

    for i, batch in enumerate(batches()):
        if i == warmup:
            sync(ctx.device)
            start = time.perf_counter()
        batch = batch.to(ctx.device, non_blocking=True)
        if augment is not None:
            t0 = time.perf_counter()
            batch = augment(batch)
            sync(ctx.device)
            augment_s += time.perf_counter() - t0 if i >= warmup else 0.0
        if i == warmup + timed - 1:
            break
    sync(ctx.device)
    elapsed = time.perf_counter() - start
    augment_ms = 1e3 * augment_s / timed if augment is not None else None
    return {"augment_device": "cuda" if on_device else "cpu", "workers": plan.loader_workers,
            "batch": plan.loader_batch, "samples_per_s": timed * plan.loader_batch / elapsed,
            "device_augment_ms_per_batch": augment_ms}  # fmt: skip


def loader(ctx: Context, record: dict[str, Any]) -> None:
    """The G3 loader with the host's cores, for ``augment_device`` cpu then cuda."""
    rows = record.setdefault("rows", [])
    for on_device in (False, True):
        rows.append(_feed_rate(ctx, on_device))


def _checkpoint_step(last: Path) -> int:
    """The step of ``last.pt`` (0 when it is missing or being replaced)."""
    import torch

    try:
        return int(torch.load(last, weights_only=True, map_location="cpu")["progress"]["step"])
    except (FileNotFoundError, EOFError, RuntimeError, KeyError):
        return 0


def _kill_after_checkpoint(args: list[str], run: Path, at_step: int, timeout: float) -> int:
    """Start ``paidvit ARGS``; SIGKILL it once a checkpoint at step ≥ ``at_step`` exists;
    returns the step of the checkpoint it left (what ``--resume`` continues from)."""
    last = run / "checkpoints" / "last.pt"
    proc = subprocess.Popen([sys.executable, "-m", "paidvit", *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, env=_env())  # fmt: skip
    deadline = time.monotonic() + timeout
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if last.is_file() and _checkpoint_step(last) >= at_step:
                proc.send_signal(signal.SIGKILL)
                break
            time.sleep(0.5)
    finally:
        if proc.poll() is None:
            proc.kill()
        _, err = proc.communicate()
    if proc.returncode != -signal.SIGKILL:
        raise RuntimeError(f"training ended with {proc.returncode} before step {at_step}: "
                           f"{(err.strip().splitlines() or ['no output'])[-1]}")  # fmt: skip
    return _checkpoint_step(last)


def _train_args(ctx: Context, run: Path) -> list[str]:
    plan = ctx.plan
    sets = [*plan.overrides, f"train.max_steps={plan.train_steps}", "train.epochs=100000",
            f"train.batch_size={plan.loader_batch}", "train.val_every_epochs=100000",
            f"train.ckpt_every_steps={plan.kill_after_step}",
            f"train.log_every_steps={plan.log_every_steps}",
            f"data.num_workers={plan.loader_workers}", "eval.domains=[validation]",
            f"train.device={plan.device}", "data.augment_device=cuda"]  # fmt: skip
    return ["train", "--config", str(CONFIGS / "g3.yaml"), "--data", ctx.state["data_root"],
            "--out", str(run), *[a for s in sets for a in ("--set", s)]]  # fmt: skip


def train(ctx: Context, record: dict[str, Any]) -> None:
    """G3 training on the generated set: SIGKILL after a checkpoint, resume, check the log."""
    run = ctx.work / "train-run"
    start = time.perf_counter()
    record["killed_at_step"] = _kill_after_checkpoint(
        _train_args(ctx, run), run, ctx.plan.kill_after_step, ctx.remaining()
    )
    resumed = _paidvit(["train", "--resume", str(run)], timeout=ctx.remaining())
    record["wall_s"] = round(time.perf_counter() - start, 1)
    if resumed.returncode != 0:
        tail = (resumed.stderr.strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"resume exited with {resumed.returncode}: {tail}")
    events = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    losses = [e["loss"] for e in events if e["event"] == "train"]
    end = next(e for e in events if e["event"] == "end")
    k = max(1, len(losses) // 5)
    peak = re.search(r"peak GPU memory ([\d.]+) GiB", resumed.stderr)
    record.update(
        final_step=end["step"], loss_first=sum(losses[:k]) / k, loss_last=sum(losses[-k:]) / k,
        nonfinite_total=end["nonfinite_total"], peak_memory_gib=float(peak[1]) if peak else None,
        resumes=json.loads((run / "run.json").read_text())["resumes"],
        images_per_s=[e["images_per_s"] for e in events if e["event"] == "train"][-1],
    )  # fmt: skip
    record["loss_falls"] = record["loss_last"] < record["loss_first"]
    record["ok"] = (record["loss_falls"] and record["nonfinite_total"] == 0
                    and record["final_step"] == ctx.plan.train_steps)  # fmt: skip
    ctx.state["train_run"] = str(run)
    if not record["ok"]:
        raise RuntimeError("training check failed (see loss_falls, nonfinite_total, final_step)")


def export(ctx: Context, record: dict[str, Any]) -> None:
    """ONNX export of the trained run's EMA weights and onnxruntime parity (batch 1 and 4)."""
    from paidvit.export import export_onnx
    from paidvit.export.parity import check_parity
    from paidvit.train.checkpoint import load_model_from_checkpoint

    model, _, _ = load_model_from_checkpoint(ctx.state["train_run"], use_ema=True)
    start = time.perf_counter()
    path = export_onnx(model, ctx.work / "g3.onnx")
    record["export_s"] = round(time.perf_counter() - start, 1)
    report = check_parity(path, model, raise_on_failure=False)
    record.update(parity_ok=report.ok, tolerance=report.tolerance,
                  max_abs={str(b): d for b, d in report.max_abs.items()},
                  onnx_mb=round(path.stat().st_size / 2**20, 1))  # fmt: skip
    if not report.ok:
        raise RuntimeError(report.summary())
