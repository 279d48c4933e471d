"""``paidvit config show CONFIG [--set key=value ...]`` and ``paidvit config ranges``."""

from __future__ import annotations

import argparse

from .cli_args import int_in
from .config import config_to_yaml, load_config
from .constants import MAX_LOCALIZE_REFINE, MAX_TTA


def add_set_argument(parser: argparse.ArgumentParser) -> None:
    """The ``--set key=value`` option shared by every command that reads a config."""
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config value by its dotted key, e.g. --set train.epochs=3 (repeatable)",
    )


def add_tta_argument(parser: argparse.ArgumentParser) -> None:
    """``--tta K``: the test-time rotation ensemble of pass 2 (docs/inference.md)."""
    parser.add_argument(
        "--tta",
        type=int_in(1, MAX_TTA),
        default=None,
        metavar="K",
        help="average the poses of K in-plane rotations of each crop, mapped back "
        "(1: none; default: the checkpoint's eval.tta, 1)",
    )


def add_refine_argument(parser: argparse.ArgumentParser) -> None:
    """``--refine N``: refinement steps of the detector-free localisation (docs/inference.md)."""
    parser.add_argument(
        "--refine",
        type=int_in(0, MAX_LOCALIZE_REFINE),
        default=None,
        metavar="N",
        help="refine the model's own boxes N times: pose on the crop, box of the projected "
        "keypoints (0: the mask head's box; default: the checkpoint's eval.localize_refine)",
    )


def _show(args: argparse.Namespace) -> int:
    from .models.pretrained import describe_init

    cfg = load_config(args.config, args.overrides)
    print(f"# {describe_init(cfg.model.backbone)}\n{config_to_yaml(cfg)}", end="")
    return 0


def _ranges(args: argparse.Namespace) -> int:
    from .config import Config
    from .config_bounds import range_table

    print(range_table(Config), end="")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("config", help="inspect configurations")
    sub = parser.add_subparsers(dest="config_command", metavar="ACTION")
    sub.required = True
    show = sub.add_parser("show", help="print the resolved configuration tree")
    show.add_argument(
        "config", nargs="?", help="YAML file under configs/ (default: schema defaults)"
    )
    add_set_argument(show)
    show.set_defaults(func=_show)
    ranges = sub.add_parser(
        "ranges", help="list every config key with its type, default and valid values"
    )
    ranges.set_defaults(func=_ranges)
