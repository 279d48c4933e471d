"""benchmarks/bench_stem.py end to end on one round: both tables, the docs section."""

from __future__ import annotations


def test_one_round_writes_the_stem_section(bench, tmp_path, monkeypatch, speedplus_mini):
    stem = bench("bench_stem")
    monkeypatch.setattr(stem, "RESULTS_DIR", tmp_path / "results")
    doc = tmp_path / "benchmarks.md"
    doc.write_text("# Benchmarks\n\n## Training\n\ntext\n")
    argv = ["--data", str(speedplus_mini), "--rounds", "1", "--warmup", "0", "--threads", "1",
            "--write-docs", "--doc", str(doc)]  # fmt: skip
    assert stem.main(argv) == 0
    section = (
        doc.read_text().split("<!-- bench:stem:start -->")[1].split("<!-- bench:stem:end -->")[0]
    )
    assert "| no grad |" in section and "| fwd+bwd |" in section
    assert "| 1 torch thread |" in section
    assert list((tmp_path / "results").glob("stem-*.json"))


def test_the_comparison_puts_timm_pools_back(bench):
    from timm.layers.pool2d_same import MaxPool2dSame

    from paidvit.config import BackboneConfig
    from paidvit.models.backbone import VitBackbone

    backbone = VitBackbone(BackboneConfig(name="vit_tiny_r_s16_p8_224", img_size=64))
    assert bench("bench_stem")._timm_pools(backbone) == 1
    assert isinstance(backbone.vit.patch_embed.backbone.pool, MaxPool2dSame)
