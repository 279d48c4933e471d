"""evaluate → submit → score on the mini synthetic set: the same numbers all the way."""

from __future__ import annotations

import json

import pytest

from paidvit.cli import main
from paidvit.eval.predictions import read_predictions_csv, write_predictions_csv
from paidvit.eval.tables import read_table, results_table, write_tables

HIL = ("lightbox", "sunlamp")


def test_evaluate_writes_every_domain_and_prints_every_path(evaluation):
    table = read_table(evaluation / "metrics.json")
    assert list(table["domains"]) == ["synthetic/validation", "lightbox", "sunlamp"]
    assert [table["domains"][d]["count"] for d in table["domains"]] == [6, 6, 6]
    assert table["meta"]["weights"] == "ema"
    assert table["meta"]["box_source"] == "ground truth"
    md = (evaluation / "metrics.md").read_text()
    assert "| lightbox | 6 |" in md and "| synthetic/validation | 6 |" in md


def test_predictions_file_reproduces_the_tables(evaluation):
    table = read_table(evaluation / "metrics.json")
    predictions = read_predictions_csv(evaluation / "predictions.csv")
    assert results_table(predictions)["domains"] == table["domains"]
    assert all(p.residual is not None and p.logvar is not None for p in predictions)  # G3: NLL


def test_submit_then_score_gives_the_evaluation_numbers(
    evaluation, tiny_checkpoint, speedplus_mini, tmp_path, capsys
):
    submission = tmp_path / "submission.csv"
    argv = ["submit", "--checkpoint", str(tiny_checkpoint), "--data", str(speedplus_mini),
            "--out", str(submission), "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    from_predictions = tmp_path / "from_predictions.csv"
    argv = ["submit", "--predictions", str(evaluation / "predictions.csv"), "--out",
            str(from_predictions)]  # fmt: skip
    assert main(argv) == 0
    assert submission.read_bytes() == from_predictions.read_bytes()
    assert len(submission.read_text().splitlines()) == 12  # 6 lightbox + 6 sunlamp, no header
    capsys.readouterr()
    argv = ["score", "--submission", str(submission), "--data", str(speedplus_mini), "--out",
            str(tmp_path / "score")]  # fmt: skip
    assert main(argv) == 0
    printed = capsys.readouterr().out
    scored = json.loads((tmp_path / "score" / "score.json").read_text())["domains"]
    evaluated = read_table(evaluation / "metrics.json")["domains"]
    assert list(scored) == list(HIL)
    for domain in HIL:
        assert scored[domain] == evaluated[domain]  # exactly: every mean, median and count
        assert f"| {domain} | 6 |" in printed
        assert printed.count(f"{evaluated[domain]['thresholds_on']['S_pose']['mean']:.4f}") >= 2


def test_raw_weights_are_a_different_model(tiny_checkpoint, speedplus_mini, evaluation, tmp_path):
    argv = ["evaluate", "--checkpoint", str(tiny_checkpoint), "--data", str(speedplus_mini),
            "--domains", "lightbox", "--raw-weights", "--no-report", "--no-progress",
            "--out", str(tmp_path)]  # fmt: skip
    assert main(argv) == 0
    raw = read_table(tmp_path / "metrics.json")
    ema = read_table(evaluation / "metrics.json")
    assert raw["meta"]["weights"] == "model" and list(raw["domains"]) == ["lightbox"]
    assert raw["domains"]["lightbox"]["E_R_deg"] != ema["domains"]["lightbox"]["E_R_deg"]
    assert not (tmp_path / "report").exists()


@pytest.mark.parametrize(
    "argv, message",
    [
        (["score", "--submission", "{tmp}/none.csv", "--data", "{root}"],
         "submission file not found"),
        (["evaluate", "--checkpoint", "{tmp}/none.pt", "--data", "{root}", "--out", "{tmp}/o"],
         "checkpoint not found"),
        (["evaluate", "--checkpoint", "{ckpt}", "--data", "{root}", "--domains", "moon",
          "--out", "{tmp}/o"], "unknown split 'moon'"),
        (["submit", "--data", "{root}", "--out", "{tmp}/s.csv"], "submit needs --checkpoint"),
    ],
    ids=["no submission", "no checkpoint", "unknown domain", "submit without a source"],
)  # fmt: skip
def test_user_mistakes_are_one_line_and_exit_2(
    argv, message, tmp_path, speedplus_mini, tiny_checkpoint, capsys
):
    fill = {"tmp": tmp_path, "root": speedplus_mini, "ckpt": tiny_checkpoint}
    assert main([a.format(**fill) for a in argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and err[0].startswith(f"paidvit {argv[0]}: error:")


def test_mask_boxes_record_the_localisation(tiny_checkpoint, speedplus_mini, tmp_path):
    argv = ["evaluate", "--checkpoint", str(tiny_checkpoint), "--data", str(speedplus_mini),
            "--domains", "sunlamp", "--boxes", "mask", "--no-report", "--no-progress",
            "--out", str(tmp_path)]  # fmt: skip
    assert main(argv) == 0
    table = read_table(tmp_path / "metrics.json")
    assert table["meta"]["box_source"].startswith("predicted (mask")
    iou = table["domains"]["sunlamp"]["box_iou"]
    assert 0.0 <= iou["median"] <= 1.0 and 0.0 <= iou["mean"] <= 1.0
    (pred,) = read_predictions_csv(tmp_path / "predictions.csv")
    assert pred.box_iou is not None and len(pred.box_iou) == 6


def test_report_command_rebuilds_from_the_recorded_checkpoint_and_data(evaluation, tmp_path):
    """``paidvit report`` on an evaluation folder (here cut down to lightbox, for speed)."""
    table = read_table(evaluation / "metrics.json")
    lightbox = [p for p in read_predictions_csv(evaluation / "predictions.csv")
                if p.domain == "lightbox"]  # fmt: skip
    write_tables(results_table(lightbox, table["meta"]), tmp_path)
    write_predictions_csv(tmp_path / "predictions.csv", lightbox)
    argv = ["report", "--eval", str(tmp_path), "--no-gradcam", "--no-progress"]
    assert main(argv) == 0
    html = (tmp_path / "report" / "index.html").read_text(encoding="utf-8")
    assert table["meta"]["checkpoint"] in html
    assert 'src="figures/lightbox_worst_maps.png"' in html
    overlays = sorted(p.name for p in (tmp_path / "report" / "figures").glob("*_overlay.png"))
    assert overlays == [f"lightbox_{kind}_overlay.png" for kind in ("best", "median", "worst")]
