"""Every config field declares its valid values, and each bound is enforced at load.

The edge values come from the declarations themselves (paidvit.config_bounds): for each
leaf of the schema, values just inside and just outside its range. A new field without a
declaration fails :func:`test_every_leaf_declares_its_range`.
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import pytest

from paidvit.config import Config, config_from_dict, config_to_dict, load_config, validate_config
from paidvit.config_bounds import (
    Choice,
    Interval,
    Leaf,
    Text,
    field_problems,
    get_dotted,
    order_problems,
    range_table,
    schema_leaves,
)
from paidvit.errors import UserError

REPO = Path(__file__).resolve().parents[2]
TINY = REPO / "configs" / "tiny.yaml"
LEAVES = list(schema_leaves(Config))
DECLARED = [leaf for leaf in LEAVES if leaf.base_type is not bool]


def _interval_edges(r: Interval, integer: bool) -> tuple[list, list]:
    inside: list = []
    outside: list = []
    for end, is_open, toward in ((r.low, r.low_open, math.inf), (r.high, r.high_open, -math.inf)):
        step = 1 if toward > 0 else -1
        if math.isinf(end):
            inside.append(-step * (10**9 if integer else 1e300))
        elif integer:
            first = math.floor(end) + step if is_open else end
            inside.append(int(first))
            outside.append(int(first) - step)
        else:
            inside.append(math.nextafter(end, toward) if is_open else end)
            outside.append(end if is_open else math.nextafter(end, -toward))
    if not integer:
        outside += [math.nan, math.inf, -math.inf]
    return inside, outside


def edge_values(leaf: Leaf) -> tuple[list, list]:
    """Values just inside and just outside ``leaf``'s declared range."""
    r = leaf.range
    if isinstance(r, Interval):
        inside, outside = _interval_edges(r, leaf.base_type is int)
    elif isinstance(r, Choice) and r.each:
        inside = [[o] for o in r.options] + [list(r.options), []]
        outside = [["bogus"], [r.options[0], "bogus"], [""]]
    elif isinstance(r, Choice):
        inside, outside = list(r.options), ["bogus", "", r.options[0] + " "]
    else:
        assert isinstance(r, Text)
        inside = [leaf.default if leaf.default is not None else "some/path"]
        outside = ["", "a\0b"] + (["%bogus%"] if r.pattern else [])
    (inside if leaf.optional else outside).append(None)
    return inside, outside


CASES = [
    pytest.param(leaf, value, ok, id=f"{leaf.key}={value!r}")
    for leaf in DECLARED
    for ok, values in zip((True, False), edge_values(leaf), strict=True)
    for value in values
]


def _set(cfg: Config, key: str, value: object) -> None:
    parent, _, name = key.rpartition(".")
    setattr(get_dotted(cfg, parent), name, value)


def _with(key: str, value: object) -> Config:
    cfg = Config()
    _set(cfg, key, value)
    return cfg


def test_every_leaf_declares_its_range():
    for leaf in DECLARED:
        assert leaf.range is not None, f"{leaf.key}: declare its range in paidvit.config"
        if leaf.base_type in (int, float):
            assert isinstance(leaf.range, Interval), leaf.key
        elif leaf.base_type is list:
            assert isinstance(leaf.range, Choice | Text) and leaf.range.each, leaf.key
        else:
            assert leaf.base_type is str and isinstance(leaf.range, Choice | Text), leaf.key
            assert not (isinstance(leaf.range, Choice) and leaf.range.each), leaf.key


def test_there_are_leaves_of_every_kind():
    kinds = {type(leaf.range) for leaf in DECLARED}
    assert kinds == {Interval, Choice, Text} and len(DECLARED) > 80


def test_defaults_and_every_config_file_are_inside_their_ranges():
    assert list(field_problems(Config())) == [] and list(order_problems(Config())) == []
    for leaf in DECLARED:
        inside, _ = edge_values(leaf)
        assert leaf.default is None or leaf.default in inside or leaf.range.contains(leaf.default)
    for path in sorted((REPO / "configs").glob("*.yaml")):
        validate_config(load_config(path))


@pytest.mark.parametrize("leaf, value, ok", CASES)
def test_each_bound_just_inside_passes_and_just_outside_fails(leaf, value, ok):
    problems = dict(field_problems(_with(leaf.key, value)))
    if ok:
        assert leaf.key not in problems, problems
    else:
        assert leaf.key in problems


def _set_text(value: object) -> str:
    if isinstance(value, list):
        return "[" + ",".join(value) + "]"
    if value == "":
        return "''"
    return "null" if value is None else repr(value) if isinstance(value, float) else str(value)


def _first_settable_outside(leaf: Leaf) -> str:
    for value in edge_values(leaf)[1]:
        if not (isinstance(value, str) and "\0" in value) and value != [""]:
            return _set_text(value)
    raise AssertionError(leaf.key)


SET_CASES = [
    pytest.param(leaf.key, _first_settable_outside(leaf), id=leaf.key) for leaf in DECLARED
]
"""One value per leaf through the loader (the edges themselves are covered above)."""


@pytest.mark.parametrize("key, value", SET_CASES)
def test_every_out_of_range_value_is_refused_through_set(key, value):
    with pytest.raises(UserError) as info:
        load_config(None, [f"{key}={value}"])
    message = str(info.value)
    assert f"'{key}'" in message and "\n" not in message and message.startswith("--set")


@pytest.mark.parametrize(
    "override",
    [
        "train.epochs=-5", "train.batch_size=0", "train.ckpt_every_steps=0",
        "train.log_every_steps=0", "train.val_every_epochs=0", "train.max_steps=0",
        "train.max_steps=-3", "data.pad=-1", "train.ema_decay=2", "model.depth_ref_m=0",
        "train.base_lr=nan", "train.base_lr=inf", "train.base_lr=-inf",
        "train.clip_grad_norm=nan", "augment.blur.p=1.5", "augment.fpm.p=2",
        "augment.contrast.low=-0.5", "augment.gauss_noise.low=-0.1", "augment.erase.high=3",
        "augment.jpeg.high=101", "eval.domains=[bogus]", "eval.domains=[validation,bogus]",
        "model.spm.p=1.01", "train.seed=-1", "data.num_workers=-1", "train.device=gpu",
        "loss.consistency_fraction=0",
    ],
)  # fmt: skip
def test_the_issues_examples_are_refused(override):
    key = override.split("=")[0]
    with pytest.raises(UserError, match=f"'{key}'"):
        load_config(TINY, [override])


def test_the_cli_gives_one_line_and_exit_2():
    run = subprocess.run(
        [sys.executable, "-m", "paidvit", "config", "show", str(TINY), "--set", "train.epochs=-5"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert run.returncode == 2 and run.stdout == ""
    assert run.stderr.strip().splitlines() == [
        "paidvit config: error: --set train.epochs=-5: config key 'train.epochs' must be an "
        "integer >= 1, got -5"
    ]


def _ordered_pairs(cls: type, prefix: str = "") -> list[tuple[str, str]]:
    pairs = [(f"{prefix}{a}", f"{prefix}{b}") for a, b in getattr(cls, "ORDERED", ())]
    for f in dataclasses.fields(cls):
        if f.default_factory is not dataclasses.MISSING:
            value = f.default_factory()
            if dataclasses.is_dataclass(value):
                pairs += _ordered_pairs(type(value), f"{prefix}{f.name}.")
    return pairs


def test_every_ordered_pair_is_checked():
    pairs = _ordered_pairs(Config)
    assert ("data.train_pad_min", "data.train_pad_max") in pairs
    assert ("data.train_pad_max", "data.loose_pad_max") in pairs
    assert ("augment.blur.low", "augment.blur.high") in pairs and len(pairs) == 13
    for low, high in pairs:
        cfg = Config()
        _set(cfg, low, get_dotted(cfg, high))  # equal: fine
        assert list(order_problems(cfg)) == [] and list(field_problems(cfg)) == []
        _set(cfg, low, math.nextafter(get_dotted(cfg, high), math.inf))  # just above
        assert list(field_problems(cfg)) == []
        assert [key for key, _ in order_problems(cfg)] == [low]


def test_a_swapped_range_names_both_keys():
    with pytest.raises(UserError, match=r"'augment\.gamma\.low' \(2\.0\).*'augment\.gamma\.high'"):
        load_config(TINY, ["augment.gamma.low=2.0"])
    with pytest.raises(UserError, match="nll_logvar_min"):
        load_config(TINY, ["loss.nll_logvar_min=9"])


def test_the_source_of_a_bad_value_is_named(tmp_path):
    child = tmp_path / "child.yaml"
    child.write_text(f"_base_: {TINY}\ntrain: {{epochs: 0}}\n")
    with pytest.raises(UserError, match=r"^.*child\.yaml: config key 'train\.epochs'"):
        load_config(child)
    with pytest.raises(UserError, match=r"^--set train\.epochs=0: "):
        load_config(child, ["train.epochs=0"])
    with pytest.raises(UserError, match=r"^--set train\.epochs=0: "):
        load_config(TINY, ["train.epochs=3", "train.epochs=0"])


def test_a_stored_config_is_checked_like_a_file():
    data = config_to_dict(load_config(TINY))
    data["train"]["ema_decay"] = 2.0
    with pytest.raises(UserError, match=r"^run\.pt: stored config: config key 'train\.ema_decay'"):
        config_from_dict(data, "run.pt: stored config")
    with pytest.raises(UserError, match="must be a mapping"):
        config_from_dict(["not", "a", "dict"])  # type: ignore[arg-type]


def test_train_refuses_a_config_changed_after_loading(tmp_path):
    from paidvit.train import train

    cfg = load_config(TINY)
    cfg.train.max_steps = 0
    with pytest.raises(UserError, match="train.max_steps"):
        train(cfg, tmp_path / "run")
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize(
    "base, match",
    [
        ("5", "_base_ must name a YAML file"),
        ("[a.yaml, b.yaml]", "_base_ must name a YAML file"),
        ("{x: 1}", "_base_ must name a YAML file"),
        ("''", "_base_ must name a YAML file"),
        ("/etc/passwd", "is not a .yaml file"),
        ("/dev/zero", "is not a .yaml file"),
        ("missing.yaml", "not found"),
        ("folder.yaml", "is a folder, not a config file"),
    ],
)
def test_unsafe_base_values_are_refused(tmp_path, base, match):
    (tmp_path / "folder.yaml").mkdir()
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"_base_: {base}\n")
    with pytest.raises(UserError, match=match) as info:
        load_config(bad)
    assert "\n" not in str(info.value)


def test_a_long_base_chain_is_refused(tmp_path):
    (tmp_path / "c0.yaml").write_text("train: {epochs: 1}\n")
    for i in range(1, 40):
        (tmp_path / f"c{i}.yaml").write_text(f"_base_: c{i - 1}.yaml\n")
    assert load_config(tmp_path / "c20.yaml").train.epochs == 1
    with pytest.raises(UserError, match="_base_ chain longer than"):
        load_config(tmp_path / "c39.yaml")


@pytest.mark.parametrize(
    "yaml_text, match",
    [
        ("train: {epochs: '${nope}'}", r"'train\.epochs': Interpolation key 'nope' not found"),
        ("train: {epochs: '${train.seed'}", r"train\.epochs"),
        ("train: {epochs: '${train.max_steps}', max_steps: '${train.epochs}'}", "train"),
        ("train: {device: '${oc.env:PAIDVIT_NO_SUCH_VARIABLE}'}", r"'train\.device'"),
        ("train: {epochs: '${train.base_lr}'}", r"train\.epochs"),
    ],
)
def test_broken_interpolations_are_one_line(tmp_path, yaml_text, match):
    bad = tmp_path / "interp.yaml"
    bad.write_text(yaml_text + "\n")
    with pytest.raises(UserError, match=match) as info:
        load_config(bad)
    assert "\n" not in str(info.value) and "interp.yaml" in str(info.value)


def test_a_valid_interpolation_still_works(tmp_path):
    ok = tmp_path / "ok.yaml"
    ok.write_text("train: {epochs: 7, val_every_epochs: '${train.epochs}'}\n")
    assert load_config(ok).train.val_every_epochs == 7


def test_ranges_command_lists_every_leaf():
    table = range_table(Config)
    for leaf in LEAVES:
        assert f"| `{leaf.key}` |" in table
    assert "| `train.epochs` | int | `90` | an integer >= 1 |" in table


def test_the_docs_table_is_the_schemas():
    doc = (REPO / "docs" / "reliability.md").read_text()
    begin, end = "<!-- config-ranges:begin -->\n", "<!-- config-ranges:end -->"
    table = doc[doc.index(begin) + len(begin) : doc.index(end)]
    assert table == range_table(Config), (
        "docs/reliability.md is stale: paste the output of `paidvit config ranges` between "
        "its config-ranges markers"
    )
