"""``paidvit config show CONFIG [--set key=value ...]`` and ``paidvit config ranges``."""

from __future__ import annotations

import argparse

from .config import config_to_yaml, load_config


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
