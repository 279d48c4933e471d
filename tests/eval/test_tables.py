"""Per-image predictions files and the per-domain tables (JSON and Markdown)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from paidvit.errors import UserError
from paidvit.eval.predictions import (
    DomainPredictions,
    read_predictions_csv,
    write_predictions_csv,
)
from paidvit.eval.tables import read_table, results_table, to_markdown, write_tables

from .labels import perturbed, random_labels

ROT_UNDER_DEG, TRANS_UNDER = 0.1, 1e-3
"""Errors just under the official thresholds (0.169°, 2.173e-3)."""


def _just_under(domain: str, n: int = 6) -> DomainPredictions:
    """Every image off by 0.1° about x and by 1e-3 relative along t: under both thresholds."""
    q_gt, t_gt = random_labels(n, seed=3)
    turn = Rotation.from_rotvec([np.deg2rad(ROT_UNDER_DEG), 0.0, 0.0])
    q_pred = (Rotation.from_quat(q_gt[:, [1, 2, 3, 0]]) * turn).as_quat()[:, [3, 0, 1, 2]]
    return DomainPredictions(
        domain=domain,
        filenames=[f"img{i:06d}.jpg" for i in range(n)],
        entries=np.arange(n),
        q_pred=q_pred,
        t_pred=t_gt * (1 + TRANS_UNDER),
        q_gt=q_gt,
        t_gt=t_gt,
    )


def test_thresholds_on_for_hil_off_for_synthetic_both_columns_present():
    lightbox, validation = _just_under("lightbox"), _just_under("synthetic/validation")
    table = {
        d: rows["truth"] for d, rows in results_table([validation, lightbox])["domains"].items()
    }
    expected_raw = np.deg2rad(ROT_UNDER_DEG) + TRANS_UNDER
    for row in table.values():
        assert row["thresholds_on"]["S_pose"]["mean"] == 0.0
        assert row["thresholds_off"]["S_pose"]["mean"] == pytest.approx(expected_raw, rel=1e-6)
        assert row["E_R_deg"]["median"] == pytest.approx(ROT_UNDER_DEG, rel=1e-6)
        assert row["count"] == 6
    assert table["lightbox"]["official_thresholds"]
    assert not table["synthetic/validation"]["official_thresholds"]
    md = to_markdown(results_table([validation, lightbox])).splitlines()
    val_row = next(line for line in md if line.startswith("| synthetic/validation | truth |"))
    lb_row = next(line for line in md if line.startswith("| lightbox | truth |"))
    assert val_row.endswith(f"| {expected_raw:.4f} | – | off |")  # no box IoU for oracle boxes
    assert lb_row.endswith("| 0.0000 | – | on |")


def test_box_sources_sit_side_by_side_in_every_table(label_predictions, tmp_path):
    own = [replace(p, box_source="mask", box_iou=np.full(len(p), 0.5), t_pred=p.t_pred * 1.1)
           for p in label_predictions]  # fmt: skip
    table = results_table([*label_predictions, *own])
    assert list(table["sources"]) == ["truth", "mask"]
    for by_source in table["domains"].values():
        assert list(by_source) == ["truth", "mask"]
        assert by_source["truth"]["E_t_m"] != by_source["mask"]["E_t_m"]
    lines = to_markdown(table).splitlines()
    assert lines[0].startswith("| domain | boxes | N |")
    first = [line.split(" | ")[:2] for line in lines[2:6]]
    assert first == [["| lightbox", "truth"], ["| lightbox", "mask"], ["| sunlamp", "truth"],
                     ["| sunlamp", "mask"]]  # fmt: skip
    assert lines[2].endswith("| – | on |") and lines[3].endswith("| 0.500 | on |")
    assert any(line.startswith("Boxes: truth = oracle boxes") for line in lines)
    on_off = [line for line in lines if line.startswith("| lightbox | mask |")]
    assert len(on_off) == 2  # the headline table and the thresholds on/off table
    back = read_predictions_csv(
        write_predictions_csv(tmp_path / "p.csv", [*label_predictions, *own])
    )
    assert results_table(back)["domains"] == table["domains"]  # empty cells for truth's box_iou


def test_tables_round_trip_through_json(tmp_path, label_predictions):
    table = results_table(label_predictions, meta={"checkpoint": "x.pt", "weights": "ema"})
    json_path, md_path = write_tables(table, tmp_path)
    assert read_table(json_path) == table
    assert md_path.read_text() == to_markdown(table)
    assert md_path.read_text().count("\n| lightbox |") == 2  # headline and on/off tables


def test_read_table_rejects_other_files(tmp_path):
    (tmp_path / "m.json").write_text("[1, 2]")
    with pytest.raises(UserError, match="not a paidvit metrics file"):
        read_table(tmp_path / "m.json")


def test_predictions_csv_round_trip_is_exact(tmp_path):
    rng = np.random.default_rng(1)
    parts = []
    for seed, domain in enumerate(("synthetic/validation", "lightbox")):
        p = perturbed(domain, *random_labels(7, seed), seed=seed)
        parts.append(
            replace(
                p,
                residual=rng.normal(size=(7, 9)),
                logvar=rng.normal(size=(7, 9)),
                box_iou=rng.uniform(size=7),
            )
        )
    path = write_predictions_csv(tmp_path / "predictions.csv", parts)
    back = read_predictions_csv(path)
    assert [p.domain for p in back] == ["synthetic/validation", "lightbox"]
    for got, want in zip(back, parts, strict=True):
        assert got.filenames == want.filenames
        for name in (
            "entries",
            "q_pred",
            "t_pred",
            "q_gt",
            "t_gt",
            "residual",
            "logvar",
            "box_iou",
        ):
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name))


def test_predictions_csv_without_optional_columns(tmp_path, label_predictions):
    back = read_predictions_csv(write_predictions_csv(tmp_path / "p.csv", label_predictions))
    assert all(p.residual is None and p.logvar is None and p.box_iou is None for p in back)
    header = (tmp_path / "p.csv").read_text().splitlines()[0].split(",")
    assert header[:4] == ["domain", "boxes", "filename", "entry"] and "score" in header


def test_predictions_csv_errors(tmp_path):
    (tmp_path / "other.csv").write_text("a,b\n1,2\n")
    with pytest.raises(UserError, match="not a paidvit predictions file"):
        read_predictions_csv(tmp_path / "other.csv")
    with pytest.raises(UserError, match="predictions file not found"):
        read_predictions_csv(tmp_path / "missing.csv")
