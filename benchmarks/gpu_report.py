"""The Markdown of a GPU-check result (the ``bench:gpu-check`` section of docs/benchmarks.md)."""

from __future__ import annotations

from typing import Any

COMMAND = "make gpu-check"


def _fmt(value: Any, unit: str = "") -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        value = f"{value:.3g}" if abs(value) < 100 else f"{value:,.0f}".replace(",", " ")
    return f"{value}{unit}"


def _header(result: dict[str, Any]) -> list[str]:
    env = result["sections"].get("environment", {})
    peak = env.get("bf16_peak_tflops")
    card = f"{env.get('card')}, dense bf16 peak {_fmt(peak)} TFLOP/s" if peak else env.get("card")
    where = f"{env['gpu']} ({card}; driver {_fmt(env.get('driver'))})" if env.get("gpu") else (
        "no GPU")  # fmt: skip
    kind = "**Smoke run on the CPU** (tiny model; plumbing only, not GPU figures): " if result[
        "smoke"] else ""  # fmt: skip
    return [
        f"{kind}{where}; torch {_fmt(env.get('torch'))}, "
        f"CUDA {_fmt(env.get('cuda'))}, cuDNN {_fmt(env.get('cudnn'))}, Python "
        f"{_fmt(env.get('python'))}, {_fmt(env.get('host_cores'))} host cores; git "
        f"{result.get('git')}; {result.get('elapsed_s')} s of a {result['budget_s']:.0f} s "
        f"budget; a {env.get('matmul', 'matmul')} product ran at "
        f"{_fmt(env.get('matmul_tflops'))} TFLOP/s.",
        "",
    ]


def _steps(result: dict[str, Any]) -> list[str]:
    rows = [r for name in ("steps", "compile") for r in result["sections"].get(name, {}).get(
        "rows", []) if "error" not in r]  # fmt: skip
    if not rows:
        return []
    lines = ["| stage | batch | precision | torch.compile | step ms | images/s | peak GiB | "
             "TFLOP/step | TFLOP/s | MFU (dense bf16) |", "| --- " * 10 + "|"]  # fmt: skip
    for r in rows:
        mfu = f"{100 * r['mfu']:.1f} %" if r.get("mfu") is not None else "–"
        lines.append(f"| {r['stage'].upper()} | {r['batch']} | {r['precision']} | "
                     f"{r['compile'] or 'no'} | {_fmt(r['step_ms'])} | {_fmt(r['images_per_s'])} | "
                     f"{_fmt(r.get('peak_memory_gib'))} | {_fmt(r.get('tflop_per_step'))} | "
                     f"{_fmt(r.get('tflops'))} | {mfu} |")  # fmt: skip
    return [*lines, ""]


def _sentences(result: dict[str, Any]) -> list[str]:
    s = result["sections"]
    out = []
    if s.get("agreement", {}).get("status") == "ok":
        a = s["agreement"]
        verdict = "agrees" if a["agrees"] else "DOES NOT AGREE"
        out.append(f"**bf16 vs fp32** (G3, batch {a['batch']}, one fixed batch): loss "
                   f"{a['total_fp32']:.5g} vs {a['total_bf16']:.5g} (relative difference "
                   f"{a['total_rel_diff']:.2e}), gradient cosine {a['grad_cosine']:.5f}: "
                   f"{verdict} (goal: < 2 % and > 0.99).")  # fmt: skip
    if "renderer" in s.get("synth", {}):
        y = s["synth"]
        rate = f"{_fmt(y['images_per_s'])} images/s ({y['size']}, {y['workers']} workers)" if (
            "images_per_s" in y) else f"failed; {y.get('fallback_data')}"  # fmt: skip
        egl = "the vendor's EGL" if y.get("vendor_egl") else "the fallback"
        out.append(f"**paidvit synth**: {rate}, rendered with {egl}: {y['renderer']}.")
    memory = "GPU" if s.get("environment", {}).get("gpu") else "CPU"
    for r in s.get("loader", {}).get("rows", []):
        aug = f", device augmentation {r['device_augment_ms_per_batch']} ms/batch" if r[
            "device_augment_ms_per_batch"] is not None else ""  # fmt: skip
        out.append(f"**Loader** (G3, `data.augment_device: {r['augment_device']}`, "
                   f"{r['workers']} workers, batch {r['batch']}): {_fmt(r['samples_per_s'])} "
                   f"samples/s into {memory} memory{aug}.")  # fmt: skip
    if "final_step" in s.get("train", {}):
        t = s["train"]
        verdict = "ok" if t["ok"] else "FAILED"
        out.append(f"**Training** (G3 on the generated set, random init): {t['final_step']} "
                   f"steps, SIGKILL after the checkpoint of step {t['killed_at_step']}, resumed; "
                   f"loss {t['loss_first']:.4g} → {t['loss_last']:.4g}, {t['nonfinite_total']} "
                   f"non-finite steps, {_fmt(t['images_per_s'])} images/s, peak "
                   f"{_fmt(t['peak_memory_gib'])} GiB: {verdict}.")  # fmt: skip
    if "parity_ok" in s.get("export", {}):
        e = s["export"]
        worst = max(v for d in e["max_abs"].values() for v in d.values())
        out.append(f"**Export** of the trained checkpoint: {e['onnx_mb']} MB in "
                   f"{e['export_s']} s; onnxruntime parity {'ok' if e['parity_ok'] else 'FAILED'} "
                   f"(max |Δ| {worst:.2e} ≤ {e['tolerance']:g}).")  # fmt: skip
    return [line for sentence in out for line in (sentence, "")]


def _problems(result: dict[str, Any]) -> list[str]:
    bad = {n: s for n, s in result["sections"].items() if s["status"] != "ok"}
    if not bad:
        return ["Every section ok.", ""]
    lines = ["| section | status | why |", "| --- | --- | --- |"]
    lines += [f"| {n} | {s['status']} | {s.get('error', '').replace('|', '/')} |"
              for n, s in bad.items()]  # fmt: skip
    return [*lines, ""]


def render_markdown(result: dict[str, Any]) -> str:
    """The docs section of one result (as written to the JSON)."""
    lines = [*_header(result), *_steps(result), *_sentences(result), *_problems(result)]
    lines.append(f"Command: `{COMMAND}` (`python benchmarks/gpu_check.py --update-docs`).")
    return "\n".join(lines)
