"""benchmarks/bench_shift.py: stage switches, the docs section, the tiny setting end to end."""

from __future__ import annotations

import json

from paidvit.config import load_config
from paidvit.demo.recipes import CONFIG_DIR
from paidvit.demo.runs import flat_config

STAGE_KEYS = ("model.idtd", "model.paup", "model.nll", "model.mask_head", "loss.ppc", "loss.se2")


def test_g0_switches_turn_the_lab_config_into_g0_and_keep_the_budget(bench):
    shift = bench("bench_shift")
    assert shift.stage_switches("g3") == ()
    lab = CONFIG_DIR / "lab_cpu.yaml"
    g0, g3 = load_config(lab, shift.stage_switches("g0")), load_config(lab)
    reference = flat_config(load_config(CONFIG_DIR / "g0.yaml"))
    flat0, flat3 = flat_config(g0), flat_config(g3)
    assert all(flat0[k] == reference[k] for k in STAGE_KEYS)
    assert any(flat3[k] != reference[k] for k in STAGE_KEYS)
    assert g0.train == g3.train and g0.model.backbone == g3.model.backbone  # one budget


def test_tiny_setting_end_to_end_writes_json_and_the_docs_section(bench, tmp_path):
    shift = bench("bench_shift")
    doc = tmp_path / "benchmarks.md"
    doc.write_text("# Benchmarks\n\n## Other\n\ntext\n")
    argv = ["--out", str(tmp_path / "out"), "--tiny", "--device", "cpu", "--workers", "1",
            "--write-docs", "--doc", str(doc)]  # fmt: skip
    assert shift.main(argv) == 0
    result = json.loads((tmp_path / "out" / "shift.json").read_text())
    assert [(r["stage"], r["seed"]) for r in result["rows"]] == [("G0", 0), ("G3", 0)]
    assert result["pending"] == []
    for row in result["rows"]:
        assert set(row["domains"]) == set(shift.DOMAINS)
    text = doc.read_text()
    assert "<!-- bench:shift:start -->" in text and "## Other" in text
    assert "| G3 | 0 |" in text and "2 optimizer steps × batch 4" in text
    assert set(result["chance"]) == set(shift.DOMAINS)
    assert "| chance: mean target | – |" in text and "| G0 | 1 |" in text  # seed summary


def _row(stage, seed, e_r_median, score):
    domain = {"E_R_deg_median": e_r_median, "E_t_m_mean": 0.5, "score": score}
    return {"stage": stage, "seed": seed, "domains": dict.fromkeys(("synthetic/validation",
            "lightbox", "sunlamp"), domain)}  # fmt: skip


def test_seed_statistics_are_the_mean_and_sample_sd_per_stage(bench):
    shift = bench("bench_shift")
    rows = [_row("G0", 0, 20.0, 0.4), _row("G3", 0, 10.0, 0.2), _row("G0", 1, 30.0, 0.6)]
    stats = shift.seed_statistics(rows)
    g0, g3 = stats["G0"]["lightbox"], stats["G3"]["sunlamp"]
    assert g0["seeds"] == 2 and g0["E_R_deg_median_mean"] == 25.0
    assert abs(g0["E_R_deg_median_sd"] - 50**0.5) < 1e-12  # sample SD of (20, 30)
    assert abs(g0["score_mean"] - 0.5) < 1e-12 and g0["E_t_m_mean_sd"] == 0.0
    assert g3["seeds"] == 1 and g3["E_R_deg_median_sd"] == 0.0 and g3["score_mean"] == 0.2


def test_rerender_hil_replaces_only_the_hil_splits(bench, tmp_path):
    from paidvit.demo.dataset import ensure_dataset
    from paidvit.demo.recipes import DatasetSpec

    shift = bench("bench_shift")
    spec = DatasetSpec(n_train=2, n_val=1, n_lightbox=2, n_sunlamp=1, size=(160, 100))
    root = ensure_dataset(tmp_path / "data", spec, workers=1, progress=False)
    lightbox = root / "lightbox" / "images" / "img000001.jpg"
    train = root / "synthetic" / "images" / "img000001.jpg"
    original, train_bytes = lightbox.read_bytes(), train.read_bytes()
    lightbox.write_bytes(b"stale")
    train.touch()
    mtime = train.stat().st_mtime_ns
    shift.rerender_hil(root, spec, workers=1)
    assert lightbox.read_bytes() == original  # the same generator renders the same bytes
    assert train.read_bytes() == train_bytes and train.stat().st_mtime_ns == mtime
    assert len(list((root / "sunlamp" / "masks").iterdir())) == 1
