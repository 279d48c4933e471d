"""Latency of the test-time rotation ensemble (``--tta K``) per K: pass 2 of the pipeline.

Usage::

    .venv/bin/python benchmarks/bench_tta.py [--settings tiny full] [--ks 1 2 4 8]
        [--batch 1 8] [--threads N] [--repeats R] [--write-docs]
    .venv/bin/python benchmarks/bench_tta.py --members CKPT --data ROOT [--k 16]
        [--images 64] [--write-docs]

Times :func:`paidvit.inference.estimate_poses` (crop resampling + one forward of the B·K
turned crops + float64 recovery, mapping back and averaging) of a random-init G3 model
(NLL, so the σ combination is included) on B crops of a 1920×1200 grey image, for every
K, interleaved in one process (see ``common``); reports the median milliseconds per
call and the ratio to K = 1. Pass 1 (localisation) does not depend on K and is not
timed. ``--write-docs`` replaces the ``bench:tta`` section of ``docs/benchmarks.md``.

``--members``: how good each member of a K-member ensemble is on its own, for a trained
checkpoint: on the first ``--images`` images of synthetic validation (oracle test crops),
the median rotation and translation error of every member's mapped-back pose (member j
turned by 360°·j/K) and of the combined pose. A member is only as good as the model's
equivariance at its angle; this shows where that ends. Section ``bench:tta-members``.
"""

from __future__ import annotations

import argparse
import logging

from common import (  # first: it sets OMP_WAIT_POLICY=PASSIVE before torch loads
    REPO_ROOT,
    SETTINGS,
    build_stage_model,
    load_average,
    machine_info,
    ratio,
    replace_section,
    set_threads,
    time_interleaved,
)

# isort: split
import numpy as np
import torch

logger = logging.getLogger(__name__)
DOCS = REPO_ROOT / "docs" / "benchmarks.md"
W, H = 1920, 1200


def measure(setting_name: str, ks: list[int], batch: int, repeats: int) -> list[dict]:
    """Rows ``{setting, backbone, batch, k, ms, ratio}`` of one setting and batch size."""
    from paidvit.inference import InputSpec, default_camera, estimate_poses

    setting = SETTINGS[setting_name]
    model, cfg = build_stage_model(setting, "g3")
    model.eval()
    spec = InputSpec.from_model_config(cfg.model)
    rng = np.random.default_rng(0)
    images = [rng.random((H, W), dtype=np.float32) for _ in range(batch)]
    boxes = torch.tensor([[800.0, 450.0, 1100.0, 700.0]] * batch, dtype=torch.float64)
    cam = default_camera()

    def run(k: int):
        with torch.inference_mode():
            return estimate_poses(model, images, boxes, cam.K[None], cam.dist[None], spec,
                                  pad=cfg.data.pad, tta=k)  # fmt: skip

    timings = time_interleaved({k: (lambda k=k: run(k)) for k in ks},
                               warmup=setting.warmup, repeats=repeats)  # fmt: skip
    base = timings[ks[0]].median_s
    backbone = f"{cfg.model.backbone.name} @ {cfg.model.backbone.img_size}"
    return [
        {"setting": setting_name, "backbone": backbone, "batch": batch, "k": k,
         "ms": 1e3 * t.median_s, "ratio": ratio(t.median_s, base)}
        for k, t in timings.items()
    ]  # fmt: skip


def member_errors(checkpoint: str, data: str, k: int, count: int) -> list[dict]:
    """Rows ``{member, angle_deg, E_R_median, E_t_median}`` (the last row: the ensemble)."""
    from paidvit.data import build_loader, open_speedplus
    from paidvit.eval.runner import eval_dataset, rotation_ensemble
    from paidvit.geometry import (
        rotmat_to_quat,
        se2_rotate_crop,
        se2_rotate_pose,
    )
    from paidvit.inference.tta import combine_members, tta_angles
    from paidvit.metrics import rotation_error_rad
    from paidvit.train import load_model_from_checkpoint

    model, cfg, _ = load_model_from_checkpoint(checkpoint)
    root = open_speedplus(data)
    records = root.split("synthetic/validation")[:count]
    loader = build_loader(eval_dataset(model, cfg, records, root), batch_size=count,
                          shuffle=False, num_workers=0, seed=0)  # fmt: skip
    view = next(iter(loader)).plain
    with torch.inference_mode():
        out = model(rotation_ensemble(cfg, k).inputs(view.image), with_mask=False, with_aux=False)
    B = view.image.shape[0]
    K, dist, crops = view.K.double(), view.dist.double(), view.crop.double()
    theta = tta_angles(k).expand(B, k)
    Kn, dn = K[:, None].expand(B, k, 3, 3), dist[:, None].expand(B, k, 5)
    rolled = se2_rotate_crop(Kn, crops[:, None].expand(B, k, 3), theta)
    R, t = se2_rotate_pose(*model.recover(out.pose.double().view(B, k, 9), Kn, dn, rolled), -theta)
    combined = combine_members(model, out.pose.double(), None, K, dist, crops)
    q_gt, t_gt = rotmat_to_quat(view.R_cam_obj.double()), view.t_cam_obj.double()

    def row(name, angle, R_, t_):
        e_r = np.median(np.rad2deg(rotation_error_rad(rotmat_to_quat(R_).numpy(), q_gt.numpy())))
        return {"member": name, "angle_deg": angle, "E_R_median": float(e_r),
                "E_t_median": float((t_ - t_gt).norm(dim=-1).median())}  # fmt: skip

    rows = [row(str(j), 360.0 * j / k, R[:, j], t[:, j]) for j in range(k)]
    return [*rows, row(f"ensemble of {k}", None, combined.R_cam_obj, combined.t_cam_obj)]


def members_markdown(rows: list[dict], args, command: str) -> str:
    lines = [f"`{args.members}` on the first {args.images} synthetic/validation images of "
             f"`{args.data}` (oracle test crops), K = {args.k}; load average {load_average()}.",
             "", "| member | turn (°) | E_R median (°) | E_t median (m) |",
             "| --- | --- | --- | --- |"]  # fmt: skip
    for r in rows:
        angle = "–" if r["angle_deg"] is None else f"{r['angle_deg']:.1f}"
        lines.append(f"| {r['member']} | {angle} | {r['E_R_median']:.2f} | {r['E_t_median']:.3f} |")
    return "\n".join([*lines, "", f"Command: `{command}`"])


def markdown(info: dict, rows: list[dict], command: str) -> str:
    load_end = load_average()
    lines = [
        f"{info['date_utc']}, CPU {info['cpu']}, {info['torch_threads']} torch threads "
        f"(OpenMP wait policy {info['omp_wait_policy']}), torch {info['torch']}, git "
        f"{info['git']}; load average (1, 5, 15 min) {info['load_average_start']} at the "
        f"start and {load_end} at the end.",
        "",
        "| backbone | batch | K | pass 2 ms | ratio to K = 1 |",
        "| --- | --- | --- | --- | --- |",
    ]
    lines += [f"| {r['backbone']} | {r['batch']} | {r['k']} | {r['ms']:.1f} | {r['ratio']:.2f} |"
              for r in rows]  # fmt: skip
    lines += ["", f"Command: `{command}`"]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--settings", nargs="+", default=["tiny"], choices=sorted(SETTINGS))
    parser.add_argument("--ks", nargs="+", type=int, default=[1, 2, 4, 8])
    parser.add_argument("--batch", nargs="+", type=int, default=[1, 8])
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--write-docs", action="store_true")
    parser.add_argument("--members", metavar="CKPT", help="per-member errors of this checkpoint")
    parser.add_argument("--data", metavar="ROOT", help="with --members: the SPEED+ root")
    parser.add_argument("--k", type=int, default=16, help="with --members: the ensemble size")
    parser.add_argument("--images", type=int, default=64, help="with --members: images")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if args.members:
        command = (f"python benchmarks/bench_tta.py --members {args.members} --data {args.data} "
                   f"--k {args.k} --images {args.images} --write-docs")  # fmt: skip
        text = members_markdown(member_errors(args.members, args.data, args.k, args.images),
                                args, command)  # fmt: skip
        print(text)
        if args.write_docs:
            DOCS.write_text(replace_section(DOCS.read_text(), "tta-members", text))
        return
    info = machine_info(set_threads(args.threads))
    ks = [1, *[k for k in args.ks if k != 1]]
    rows = [row for s in args.settings for b in args.batch
            for row in measure(s, ks, b, args.repeats)]  # fmt: skip
    command = "python benchmarks/bench_tta.py " + " ".join(
        ["--settings", *args.settings, "--ks", *map(str, ks), "--batch", *map(str, args.batch),
         "--repeats", str(args.repeats), "--write-docs"]
    )  # fmt: skip
    text = markdown(info, rows, command)
    print(text)
    if args.write_docs:
        DOCS.write_text(replace_section(DOCS.read_text(), "tta", text))


if __name__ == "__main__":
    main()
