"""evaluate → submit → score on the mini synthetic set: the same numbers all the way, both
box sources side by side, and a submission that never reads the test labels."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from paidvit.cli import main
from paidvit.data import open_speedplus
from paidvit.eval.predictions import DomainPredictions, read_predictions_csv, write_predictions_csv
from paidvit.eval.runner import keypoint_boxes
from paidvit.eval.tables import read_table, results_table, write_tables

from .labels import write_random_checkpoint

HIL = ("lightbox", "sunlamp")


def test_evaluate_reports_oracle_and_own_boxes_side_by_side(evaluation):
    table = read_table(evaluation / "metrics.json")
    assert list(table["sources"]) == ["truth", "mask"]  # the model has a mask head
    assert table["sources"]["truth"].startswith("oracle boxes from the test labels")
    assert list(table["domains"]) == ["synthetic/validation", "lightbox", "sunlamp"]
    for by_source in table["domains"].values():
        assert list(by_source) == ["truth", "mask"]
        assert by_source["truth"]["count"] == by_source["mask"]["count"] == 6
        assert "box_iou" in by_source["mask"] and "box_iou" not in by_source["truth"]
    assert table["meta"]["weights"] == "ema"
    md = (evaluation / "metrics.md").read_text()
    for domain in ("synthetic/validation", "lightbox", "sunlamp"):
        assert f"| {domain} | truth | 6 |" in md and f"| {domain} | mask | 6 |" in md
    assert "Boxes: truth = oracle boxes from the test labels" in md


def test_predictions_file_reproduces_the_tables(evaluation):
    table = read_table(evaluation / "metrics.json")
    predictions = read_predictions_csv(evaluation / "predictions.csv")
    assert results_table(predictions)["domains"] == table["domains"]
    assert all(p.residual is not None and p.logvar is not None for p in predictions)  # G3: NLL


def test_submit_then_score_gives_the_evaluation_numbers_of_the_models_own_boxes(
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
        own = {k: v for k, v in evaluated[domain]["mask"].items() if k != "box_iou"}
        assert scored[domain]["submission"] == own  # exactly: every mean, median and count
        assert f"| {domain} | submission | 6 |" in printed
        assert printed.count(f"{own['thresholds_on']['S_pose']['mean']:.4f}") >= 2


def test_submit_never_reads_the_test_labels(tiny_checkpoint, speedplus_mini, tmp_path, capsys):
    unlabelled = tmp_path / "root"
    shutil.copytree(speedplus_mini, unlabelled)
    for domain in HIL:
        (unlabelled / domain / "test.json").unlink()
    argv = ["submit", "--checkpoint", str(tiny_checkpoint), "--no-progress"]
    assert main([*argv, "--data", str(unlabelled), "--out", str(tmp_path / "blind.csv")]) == 0
    assert (
        "lightbox 6, sunlamp 6 images (mask boxes; no label file read)" in capsys.readouterr().out
    )
    assert main([*argv, "--data", str(speedplus_mini), "--out", str(tmp_path / "full.csv")]) == 0
    blind = (tmp_path / "blind.csv").read_text()
    assert blind == (tmp_path / "full.csv").read_text()  # the labels change nothing
    names = sorted(p.name for p in (speedplus_mini / "lightbox" / "images").iterdir())
    lightbox = [line.split(",")[1] for line in blind.splitlines() if line.startswith("lightbox")]
    assert lightbox == names  # the images folder, sorted by name


def test_boxes_file_drives_submit_and_evaluate(tiny_checkpoint, speedplus_mini, tmp_path):
    root = open_speedplus(speedplus_mini)
    lines = []
    for domain in HIL:
        records = root.split(domain)
        for r, box in zip(records, keypoint_boxes(records, root).tolist(), strict=True):
            lines.append(f"{domain},{r.filename},{','.join(repr(v) for v in box)}")
    boxes = tmp_path / "boxes.csv"
    boxes.write_text("\n".join(lines) + "\n")
    argv = ["--checkpoint", str(tiny_checkpoint), "--data", str(speedplus_mini), "--no-progress"]
    assert (
        main(["submit", *argv, "--boxes-file", str(boxes), "--out", str(tmp_path / "s.csv")]) == 0
    )
    assert len((tmp_path / "s.csv").read_text().splitlines()) == 12
    out = tmp_path / "eval"
    argv += ["--domains", *HIL, "--no-report", "--out", str(out), "--boxes-file", str(boxes)]
    assert main(["evaluate", *argv]) == 0
    table = read_table(out / "metrics.json")
    assert list(table["sources"]) == ["truth", "file"] and str(boxes) in table["sources"]["file"]
    for domain in HIL:  # the keypoint boxes are the oracle's own keypoint boxes: IoU 1
        assert table["domains"][domain]["file"]["box_iou"]["median"] == pytest.approx(1.0)


def test_raw_weights_are_a_different_model(tiny_checkpoint, speedplus_mini, evaluation, tmp_path):
    argv = ["evaluate", "--checkpoint", str(tiny_checkpoint), "--data", str(speedplus_mini),
            "--domains", "lightbox", "--raw-weights", "--no-report", "--no-progress",
            "--out", str(tmp_path)]  # fmt: skip
    assert main(argv) == 0
    raw = read_table(tmp_path / "metrics.json")
    ema = read_table(evaluation / "metrics.json")
    assert raw["meta"]["weights"] == "model" and list(raw["domains"]) == ["lightbox"]
    raw_row, ema_row = raw["domains"]["lightbox"]["truth"], ema["domains"]["lightbox"]["truth"]
    assert raw_row["E_R_deg"] != ema_row["E_R_deg"]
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
        (["evaluate", "--checkpoint", "{ckpt}", "--data", "{root}", "--boxes", "file",
          "--out", "{tmp}/o"], "--boxes file and --boxes-file FILE go together"),
        (["submit", "--checkpoint", "{ckpt}", "--data", "{root}", "--boxes-file",
          "{tmp}/none.csv", "--out", "{tmp}/s.csv"], "none.csv: boxes file not found"),
        (["submit", "--predictions", "{truth_csv}", "--out", "{tmp}/s.csv"],
         "cropped around oracle (truth) boxes from the test labels"),
    ],
    ids=["no submission", "no checkpoint", "unknown domain", "submit without a source",
         "boxes file missing", "no such boxes file", "truth rows"],
)  # fmt: skip
def test_user_mistakes_are_one_line_and_exit_2(
    argv, message, tmp_path, speedplus_mini, tiny_checkpoint, capsys
):
    truth_csv = tmp_path / "truth.csv"
    ones = np.ones((6, 4)) / 2, np.ones((6, 3))
    write_predictions_csv(truth_csv, [DomainPredictions(
        "lightbox", [f"img{i}.jpg" for i in range(6)], np.arange(6), *ones, *ones)])  # fmt: skip
    fill = {"tmp": tmp_path, "root": speedplus_mini, "ckpt": tiny_checkpoint,
            "truth_csv": truth_csv}  # fmt: skip
    assert main([a.format(**fill) for a in argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and err[0].startswith(f"paidvit {argv[0]}: error:")


def test_mask_boxes_record_the_localisation(tiny_checkpoint, speedplus_mini, tmp_path):
    argv = ["evaluate", "--checkpoint", str(tiny_checkpoint), "--data", str(speedplus_mini),
            "--domains", "sunlamp", "--boxes", "mask", "--no-report", "--no-progress",
            "--out", str(tmp_path)]  # fmt: skip
    assert main(argv) == 0
    table = read_table(tmp_path / "metrics.json")
    assert list(table["sources"]) == ["mask"]
    iou = table["domains"]["sunlamp"]["mask"]["box_iou"]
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


def test_a_model_without_mask_head_has_only_oracle_boxes_unless_given_a_file(
    speedplus_mini, tmp_path, capsys
):
    g0 = write_random_checkpoint(tmp_path / "g0.pt", "configs/g0.yaml", seed=1)
    argv = ["--checkpoint", str(g0), "--data", str(speedplus_mini), "--no-progress"]
    out = tmp_path / "eval"
    assert main(["evaluate", *argv, "--domains", "lightbox", "--no-report", "--out", str(out)]) == 0
    assert list(read_table(out / "metrics.json")["sources"]) == ["truth"]
    capsys.readouterr()
    assert main(["evaluate", *argv, "--boxes", "mask", "--out", str(out)]) == 2
    assert "--boxes mask: this model has no mask head" in capsys.readouterr().err
    assert main(["submit", *argv, "--out", str(tmp_path / "s.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no mask head" in err[0] and "--boxes-file boxes.csv" in err[0]


def test_tta_in_evaluate_and_submit(tiny_checkpoint, speedplus_mini, evaluation, tmp_path):
    """``--tta 1`` is the default evaluation to the bit; ``--tta 4`` changes every box
    source's poses, is recorded in metrics.json, and drives submit the same way."""
    base = ["--checkpoint", str(tiny_checkpoint), "--data", str(speedplus_mini), "--no-progress"]
    runs = {}
    for k in (1, 4):
        out = tmp_path / f"tta{k}"
        assert main(["evaluate", *base, "--tta", str(k), "--no-report", "--out", str(out)]) == 0
        runs[k] = out
    default = (evaluation / "predictions.csv").read_bytes()
    assert (runs[1] / "predictions.csv").read_bytes() == default
    table = read_table(runs[4] / "metrics.json")
    assert table["meta"]["tta"] == 4 and read_table(runs[1] / "metrics.json")["meta"]["tta"] == 1
    plain = {(p.domain, p.box_source): p for p in read_predictions_csv(runs[1] / "predictions.csv")}
    for p in read_predictions_csv(runs[4] / "predictions.csv"):
        assert not np.allclose(p.q_pred, plain[p.domain, p.box_source].q_pred)
    submission = tmp_path / "tta4.csv"
    assert main(["submit", *base, "--tta", "4", "--out", str(submission)]) == 0
    from_eval = tmp_path / "from_eval.csv"
    assert main(["submit", "--predictions", str(runs[4] / "predictions.csv"), "--out",
                 str(from_eval)]) == 0  # fmt: skip
    assert submission.read_bytes() == from_eval.read_bytes()
    assert main(["evaluate", *base, "--tta", "0", "--out", str(tmp_path / "bad")]) == 2


def test_refine_in_evaluate_changes_only_the_mask_boxes(
    tiny_checkpoint, speedplus_mini, evaluation, tmp_path
):
    """``--refine 0`` is the default evaluation to the bit; ``--refine 1`` replaces the
    mask source's boxes by the projected-pose boxes, leaves the oracle rows alone, and
    is recorded in metrics.json."""
    base = ["--checkpoint", str(tiny_checkpoint), "--data", str(speedplus_mini), "--no-progress"]
    runs = {}
    for n in (0, 1):
        out = tmp_path / f"refine{n}"
        assert main(["evaluate", *base, "--refine", str(n), "--no-report", "--out", str(out)]) == 0
        runs[n] = out
    assert (runs[0] / "predictions.csv").read_bytes() == (
        evaluation / "predictions.csv"
    ).read_bytes()
    assert read_table(runs[1] / "metrics.json")["meta"]["localize_refine"] == 1
    plain = {(p.domain, p.box_source): p for p in read_predictions_csv(runs[0] / "predictions.csv")}
    changed = set()
    for p in read_predictions_csv(runs[1] / "predictions.csv"):
        before = plain[p.domain, p.box_source]
        same = np.array_equal(p.box_iou, before.box_iou) and np.array_equal(p.q_pred, before.q_pred)
        if p.box_source == "truth":
            assert same, p.domain
        elif not same:
            changed.add(p.domain)
    assert changed  # (a random model's pose box may be clipped to the whole image it started from)
    assert main(["evaluate", *base, "--refine", "11", "--out", str(tmp_path / "bad")]) == 2
