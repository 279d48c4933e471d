"""Every config file loads; unknown keys and wrong types fail naming the dotted key."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from paidvit.config import Config, config_from_dict, config_to_dict, flatten_tree, load_config
from paidvit.errors import UserError

CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs"
CONFIG_FILES = sorted(CONFIG_DIR.glob("*.yaml"))
MODEL_CARD = CONFIG_DIR.parent / "docs" / "model_card.md"


def _ladder_rows() -> list[tuple[str, str, dict]]:
    """``(config, parent, {dotted key: value})`` of the model card's key-by-key table."""
    text = MODEL_CARD.read_text().split("### The ladder, key by key", 1)[1]
    rows = []
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != 3 or not cells[0].startswith("`") or "yaml" not in cells[0]:
            continue
        pairs = re.findall(r"`([\w.]+): ([^`]+)`", cells[2])
        rows.append((cells[0].strip("`"), cells[1].strip("`"),
                     {k: yaml.safe_load(v) for k, v in pairs}))  # fmt: skip
    return rows


LADDER = _ladder_rows()


def test_there_are_configs():
    names = {p.stem for p in CONFIG_FILES}
    assert {"base", "g0", "g1", "g2", "g3", "tiny", "t1_raw_z", "t3_s_l"} <= names


@pytest.mark.parametrize("path", CONFIG_FILES, ids=lambda p: p.name)
def test_every_config_file_loads_and_round_trips(path):
    cfg = load_config(path)
    assert isinstance(cfg, Config)
    assert config_from_dict(config_to_dict(cfg)) == cfg


def test_the_model_card_lists_every_rung():
    assert [row[0] for row in LADDER] == [
        "g0.yaml", "g1.yaml", "g2.yaml", "g3.yaml", "g3_localize.yaml",
        "t0_s.yaml", "t1_raw_z.yaml", "t3_s_l.yaml",
    ]  # fmt: skip


@pytest.mark.parametrize(("config", "parent", "changes"), LADDER, ids=[r[0] for r in LADDER])
def test_each_rung_changes_exactly_the_keys_the_model_card_lists(config, parent, changes):
    child = flatten_tree(config_to_dict(load_config(CONFIG_DIR / config)))
    base = flatten_tree(config_to_dict(load_config(CONFIG_DIR / parent)))
    diff = {key: child[key] for key in child if child[key] != base[key]}
    assert diff == changes


def test_ablation_ladder_is_cumulative():
    g0, g1, g2, g3 = (load_config(CONFIG_DIR / f"g{i}.yaml") for i in range(4))
    assert not g0.model.mask_head and g0.loss.mask == 0 and not g0.model.idtd and not g0.model.nll
    assert g1.model.mask_head and g1.loss.mask > 0 and not g1.model.idtd
    assert (
        g2.model.idtd and g2.model.paup and g2.model.nll and g2.model.spm.p > 0 and g2.loss.orth > 0
    )
    assert g2.loss.ppc == 0 and not g2.model.illum_head
    assert g3.loss.ppc > 0 and g3.loss.se2 > 0 and g3.model.illum_head and g3.augment.fpm.p > 0
    for cfg in (g0, g1, g2, g3):  # one protocol
        assert cfg.train == g0.train and cfg.model.backbone == g0.model.backbone


def test_overrides_apply():
    cfg = load_config(CONFIG_DIR / "tiny.yaml", ["train.epochs=3", "model.spm.p=0.5"])
    assert cfg.train.epochs == 3 and cfg.model.spm.p == 0.5


@pytest.mark.parametrize(
    "override, key",
    [
        ("train.epochz=3", "train.epochz"),
        ("model.backbone.nam=x", "model.backbone.nam"),
        ("train.epochs=three", "train.epochs"),
        ("model.token_source=T9", "model.token_source"),
    ],
)
def test_bad_overrides_name_the_dotted_key(override, key):
    with pytest.raises(UserError, match=key.replace(".", r"\.")) as info:
        load_config(CONFIG_DIR / "g3.yaml", [override])
    assert "\n" not in str(info.value)


def test_unknown_key_in_a_file_names_file_and_key(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"_base_: {CONFIG_DIR / 'g0.yaml'}\nloss:\n  rott: 1.0\n")
    with pytest.raises(UserError, match=r"bad\.yaml.*loss\.rott"):
        load_config(bad)


def test_malformed_yaml_and_missing_file(tmp_path):
    bad = tmp_path / "broken.yaml"
    bad.write_text("model: [unclosed\n")
    with pytest.raises(UserError, match="broken.yaml"):
        load_config(bad)
    with pytest.raises(UserError, match="not found"):
        load_config(tmp_path / "nope.yaml")


def test_inconsistent_switches_are_rejected():
    with pytest.raises(UserError, match="loss.mask"):
        load_config(CONFIG_DIR / "g0.yaml", ["loss.mask=1.0"])
