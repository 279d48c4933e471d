"""``paidvit data check|show|cache``: validate a SPEED+ root, draw samples, build a crop cache."""

from __future__ import annotations

import argparse

from ..cli_args import MAX_SEED, MAX_WORKERS, int_in, number_in
from ..config_cli import add_set_argument

MAX_SHOW_SAMPLES = 256
"""Samples one ``data show`` grid draws (each is 3 tiles of 224+ px)."""


def _check(args: argparse.Namespace) -> int:
    from .checks import check_dataset

    report = check_dataset(args.root, args.splits or None, decode=not args.headers_only,
                           workers=args.workers)  # fmt: skip
    print(report.summary(max_problems=args.max_problems))
    if (args.write_index or args.write_thumbs) and report.entries:
        _write_indexes(args, report)  # (no usable camera.json or label file: nothing to index)
    return 0 if report.ok else 1


def _write_indexes(args: argparse.Namespace, report) -> None:
    """The mask and/or thumbnail index beside each checked split's label file (its good
    records only; an unwritable one is an OutputError: one line naming the file)."""
    from .checks import filter_records
    from .mask_index import index_folder_in_root, write_mask_index
    from .speedplus import open_speedplus
    from .thumb_index import thumb_folder_in_root, write_thumb_index

    root = open_speedplus(args.root)
    for split in report.entries:
        records = filter_records(root.read_split(split)[0], report)
        masks = sum(r.mask_path is not None for r in records)
        if args.write_index and masks:
            folder = index_folder_in_root(root, split)
            write_mask_index(records, folder, args.workers)
            print(f"mask index: {folder} ({masks} masks)")
        if args.write_thumbs and records:
            folder = thumb_folder_in_root(root, split)
            write_thumb_index(records, folder, root.camera.image_size, args.workers)
            print(f"thumbnail index: {folder} ({len(records)} images)")


def _show(args: argparse.Namespace) -> int:
    from ..config import load_config
    from ..files import IMAGE_SUFFIXES, check_output_file
    from ..models import VitBackbone, backbone_mean_std
    from .checks import prepare_records
    from .dataset import PoseDataset
    from .show import write_sample_grid
    from .speedplus import open_speedplus

    check_output_file(args.out, suffixes=IMAGE_SUFFIXES)  # before the work
    cfg = load_config(args.config, args.overrides)
    root = open_speedplus(args.root)
    records = prepare_records(root, args.split, skip_bad=args.skip_bad)
    mean, std = backbone_mean_std(cfg.model.backbone)
    patch = VitBackbone(cfg.model.backbone).patch_size
    dataset = PoseDataset(
        records, root.camera, data_cfg=cfg.data, augment_cfg=cfg.augment,
        img_size=cfg.model.backbone.img_size, patch_size=patch, mean=mean, std=std,
        train=not args.eval, seed=args.seed, rotation_target=cfg.model.rotation_target,
        depth_ref_m=cfg.model.depth_ref_m, cache=args.cache,
    )  # fmt: skip
    indices = [i % len(dataset) for i in range(args.n)]
    print(write_sample_grid(dataset, indices, args.out))
    return 0


def _cache(args: argparse.Namespace) -> int:
    from .cache import build_crop_cache

    out = build_crop_cache(
        args.root, args.out, splits=args.splits or None, size=args.size, region=args.region,
        workers=args.workers, skip_bad=args.skip_bad,
    )  # fmt: skip
    print(out)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("data", help="check a SPEED+ dataset, draw samples, cache crops")
    sub = parser.add_subparsers(dest="data_command", metavar="ACTION")
    sub.required = True

    check = sub.add_parser("check", help="validate images, masks and labels of a SPEED+ root")
    check.add_argument("root", help="SPEED+ root (with camera.json)")
    check.add_argument("--splits", nargs="*", help="splits to check (default: all present)")
    check.add_argument(
        "--headers-only",
        action="store_true",
        help="read image headers only (fast; misses truncated files, empty masks)",
    )
    check.add_argument(
        "--write-index",
        action="store_true",
        help="also write each split's mask index (boxes and run-length masks) beside its "
        "label file, so that training never decodes the PNG masks",
    )
    check.add_argument(
        "--write-thumbs",
        action="store_true",
        help="also write each split's thumbnail index (every image at 1/8, ≈ 36 KB per "
        "1920×1200 image) beside its label file: FPM partners without a second decode",
    )
    check.add_argument("--workers", type=int_in(1, MAX_WORKERS), default=4, help="reader threads")
    check.add_argument(
        "--max-problems", type=int_in(0, 10**6), default=50, help="problems to print"
    )
    check.set_defaults(func=_check)

    show = sub.add_parser("show", help="draw augmented crops with their labels into a grid")
    show.add_argument("root", help="SPEED+ root")
    show.add_argument("--config", help="YAML config (default: schema defaults, i.e. G3)")
    add_set_argument(show)
    show.add_argument("--split", default="train", help="split to draw from (default: train)")
    show.add_argument("--n", type=int_in(1, MAX_SHOW_SAMPLES), default=16, help="number of samples")
    show.add_argument("--seed", type=int_in(0, MAX_SEED), default=0)
    show.add_argument("--eval", action="store_true", help="test-time crops, no augmentation")
    show.add_argument("--cache", help="read from this crop cache")
    show.add_argument("--skip-bad", action="store_true", help="leave out samples with problems")
    show.add_argument("--out", required=True, help="output image (.png or .jpg)")
    show.set_defaults(func=_show)

    cache = sub.add_parser("cache", help="store each image's padded crop region for fast loading")
    cache.add_argument("root", help="SPEED+ root")
    cache.add_argument("--out", required=True, help="cache folder")
    cache.add_argument("--splits", nargs="*", help="splits to cache (default: all present)")
    cache.add_argument(
        "--size", type=int_in(16, 4096), default=512, help="stored region side in pixels"
    )
    cache.add_argument(
        "--region",
        type=number_in("paidvit.data.cache:REGION_RANGE"),
        default=2.5,
        help="region side as a multiple of the target box side, in [1, 20]",
    )
    cache.add_argument(
        "--workers", type=int_in(1, MAX_WORKERS), default=1, help="decoding processes"
    )
    cache.add_argument("--skip-bad", action="store_true", help="leave out samples with problems")
    cache.set_defaults(func=_cache)
