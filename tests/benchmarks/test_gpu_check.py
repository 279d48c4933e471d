"""The GPU check: its smoke run end to end on the CPU, and the runner's guards."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from paidvit.data import check_dataset
from tests.benchmarks.conftest import BENCH_DIR

OTHER = "## Model\n\n<!-- bench:model-tiny:start -->\nkept\n<!-- bench:model-tiny:end -->\n"


def _run(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(BENCH_DIR / "gpu_check.py"), *args], cwd=cwd,
                          capture_output=True, text=True, timeout=1500)  # fmt: skip


def test_smoke_run_end_to_end(tmp_path: Path) -> None:
    """Every section on the CPU (tiny model, 320×200 set): the plumbing, not the numbers."""
    doc = tmp_path / "benchmarks.md"
    doc.write_text("# Benchmarks\n\n<!-- bench:gpu-check:start -->\nnot yet measured\n"
                   "<!-- bench:gpu-check:end -->\n\n" + OTHER)  # fmt: skip
    proc = _run("--smoke", "--budget-s", "960", "--out", str(tmp_path),  # 4×: a loaded machine
                "--work", str(tmp_path / "work"), "--update-docs", "--doc", str(doc),
                cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    (path,) = tmp_path.glob("gpu-check-smoke-*.json")
    result = json.loads(path.read_text())
    sections = result["sections"]
    assert all(s["status"] == "ok" for s in sections.values()), {
        n: s.get("error") for n, s in sections.items()}  # fmt: skip
    rows = sections["steps"]["rows"]
    assert {(r["stage"], r["batch"], r["precision"]) for r in rows} == {
        (s, b, p) for s in ("g0", "g3") for b, p in ((2, "bf16"), (4, "bf16"), (2, "fp32"))
    }
    assert all(r["finite"] and r["images_per_s"] > 0 and r["tflop_per_step"] > 0 for r in rows)
    assert [(r["stage"], r["compile"]) for r in sections["compile"]["rows"]] == [
        ("g0", "eager"), ("g3", "eager")]  # fmt: skip
    assert sections["agreement"]["agrees"]
    assert sections["synth"]["images_per_s"] > 0 and sections["synth"]["renderer"]
    assert [r["augment_device"] for r in sections["loader"]["rows"]] == ["cpu", "cuda"]
    train = sections["train"]
    assert train["ok"] and 0 < train["killed_at_step"] < train["final_step"] == 6
    assert [r["step"] for r in train["resumes"]] == [train["killed_at_step"]]
    assert sections["export"]["parity_ok"]
    text = doc.read_text()
    assert "Smoke run on the CPU" in text and "not yet measured" not in text
    assert text.endswith("<!-- bench:gpu-check:end -->\n\n" + OTHER)


def _fake_sections(monkeypatch, bench) -> object:
    check, sections = bench("gpu_check"), bench("gpu_sections")

    def ok(ctx, record):
        record["value"] = 1
        ctx.state["made"] = True

    def broken(ctx, record):
        record["partial"] = "kept"
        raise ValueError("boom")

    def slow(ctx, record):
        record["started"] = True
        time.sleep(30)

    fakes = {
        "ok": sections.Section("ok", ok),
        "broken": sections.Section("broken", broken),
        "slow": sections.Section("slow", slow),
        "needs": sections.Section("needs", ok, needs=("missing",)),
        "after": sections.Section("after", ok, needs=("made",)),
        "hungry": sections.Section("hungry", ok, min_s=1000),
    }
    monkeypatch.setattr(check, "SECTIONS", fakes)
    return check


def test_failing_slow_and_unrunnable_sections_are_recorded_and_the_rest_run(
    monkeypatch, bench, tmp_path: Path
) -> None:
    check = _fake_sections(monkeypatch, bench)
    sections = bench("gpu_sections")
    plan = sections.Plan.smoke_plan()
    limits = tuple((n, 1.0 if n == "slow" else 60.0) for n in check.SECTIONS)
    ctx = sections.Context(sections.dataclasses.replace(plan, limits=limits), tmp_path)
    saved = []
    result = check.run_check(ctx, list(check.SECTIONS), 100.0, lambda r: saved.append(
        {n: s["status"] for n, s in r["sections"].items()}))  # fmt: skip
    status = {n: s["status"] for n, s in result["sections"].items()}
    assert status == {"ok": "ok", "broken": "error", "slow": "timeout", "needs": "skipped",
                      "after": "ok", "hungry": "skipped"}  # fmt: skip
    assert result["sections"]["broken"]["partial"] == "kept"
    assert "ValueError: boom" in result["sections"]["broken"]["error"]
    assert result["sections"]["slow"]["started"] and result["sections"]["slow"]["elapsed_s"] < 5
    assert "missing" in result["sections"]["needs"]["error"]
    assert "no time left" in result["sections"]["hungry"]["error"]
    assert [list(s) for s in saved] == [list(status)[: i + 1] for i in range(len(status))]


@pytest.mark.parametrize(
    ("name", "card", "tflops"),
    [("NVIDIA H100 80GB HBM3", "H100 SXM", 989.4), ("NVIDIA H100 PCIe", "H100 PCIe", 756.5),
     ("NVIDIA H100 NVL", "H100 NVL", 835.5), ("NVIDIA H200", "H200 SXM", 989.4),
     ("NVIDIA GH200 480GB", "GH200", 989.4), ("NVIDIA A100-SXM4-80GB", "A100", 312.0),
     ("NVIDIA L40S", "L40S", 362.05), ("NVIDIA L4", "L4", 121.0)],
)  # fmt: skip
def test_dense_bf16_peaks_by_device_name(bench, name: str, card: str, tflops: float) -> None:
    assert bench("gpu_model").bf16_peak(name) == (tflops, card)


def test_unknown_cards_and_no_gpu_are_said_so(bench) -> None:
    peak, why = bench("gpu_model").bf16_peak("Tesla V100-SXM2-16GB")
    assert peak is None and "unknown card" in why
    assert bench("gpu_model").bf16_peak(None) == (None, "no GPU")


@pytest.mark.skipif(torch.cuda.is_available(), reason="needs a machine without CUDA")
def test_full_run_without_cuda_is_refused_in_one_line(tmp_path: Path) -> None:
    proc = _run("--out", str(tmp_path), cwd=tmp_path)
    assert proc.returncode == 2 and "no CUDA device" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and not list(tmp_path.glob("*.json"))


def test_without_a_renderer_the_sections_after_synth_get_a_drawn_set(
    monkeypatch, bench, tmp_path: Path
) -> None:
    pipeline, sections = bench("gpu_pipeline"), bench("gpu_sections")
    failed = subprocess.CompletedProcess([], 1, "", "headless OpenGL is not available")
    monkeypatch.setattr(pipeline, "_paidvit", lambda args, timeout: failed)
    monkeypatch.setattr(pipeline, "_probe_egl", lambda timeout: [{"error": "no EGL device"}])
    plan = sections.dataclasses.replace(sections.Plan.smoke_plan(), n_train=6, n_val=2)
    ctx, record = sections.Context(plan, tmp_path), {}
    with pytest.raises(RuntimeError, match="synth exited with 1: headless OpenGL"):
        pipeline.synth(ctx, record)
    assert record["renderer"] is None and record["fallback_data"]
    report = check_dataset(ctx.state["data_root"])
    assert report.ok and report.entries == {"synthetic/train": 6, "synthetic/validation": 2}
