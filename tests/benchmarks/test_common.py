"""The shared benchmark helpers: interleaved timing, the docs section, FLOP counting."""

from __future__ import annotations

import time

import pytest
import torch
import torch.nn.functional as F


def test_interleaved_timing_alternates_order_and_drops_warmup(bench) -> None:
    common = bench("common")
    calls: list[str] = []

    def fn(name: str, seconds: float):
        def run() -> None:
            calls.append(name)
            time.sleep(seconds)

        return run

    timings = common.time_interleaved(
        {"fast": fn("fast", 0.0), "slow": fn("slow", 0.02)}, warmup=2, repeats=3
    )
    assert calls == ["fast", "slow", "slow", "fast"] * 2 + ["fast", "slow"]
    assert [len(t.samples_s) for t in timings.values()] == [3, 3]
    assert timings["slow"].median_s >= 0.02 > timings["fast"].median_s
    assert timings["slow"].rate(10) == pytest.approx(10 / timings["slow"].median_s)


def test_replace_section_keeps_everything_outside_the_markers(bench) -> None:
    common = bench("common")
    head = "# Benchmarks\n\nintro of the document\n\n"
    others = "## Loader\n\n<!-- bench:data:start -->\n| 1 | 2 |\n<!-- bench:data:end -->\n"
    once = common.replace_section(head + others, "summary", "## Summary\n\nfirst")
    block = "<!-- bench:summary:start -->\n## Summary\n\nfirst\n<!-- bench:summary:end -->\n"
    assert once == head + block + "\n" + others
    twice = common.replace_section(once, "summary", "## Summary\n\nsecond\n")
    assert twice == once.replace("first", "second")
    assert common.replace_section(twice, "data", "| 3 |") == twice.replace("| 1 | 2 |", "| 3 |")
    assert common.replace_section("", "summary", "x") == (
        "<!-- bench:summary:start -->\nx\n<!-- bench:summary:end -->\n"
    )
    assert common.replace_section("# T\n", "s", "x") == (
        "# T\n\n<!-- bench:s:start -->\nx\n<!-- bench:s:end -->\n"
    )
    with pytest.raises(ValueError, match="unbalanced"):
        common.replace_section("<!-- bench:summary:start -->\n", "summary", "x")


def test_count_flops_includes_cpu_attention_forward_and_backward(bench) -> None:
    """torch's counter misses the CPU flash-attention kernels; ours adds them."""
    flops = bench("bench_flops")
    b, h, s, d = 2, 3, 5, 4
    q, k, v = (torch.randn(b, h, s, d, requires_grad=True) for _ in range(3))
    product = 2 * b * h * s * s * d  # one (s, d) @ (d, s) per head, 2 FLOPs per multiply-add
    forward = flops.count_flops(lambda: F.scaled_dot_product_attention(q, k, v))
    assert forward == 2 * product  # QKᵀ and softmax(·)V
    both = flops.count_flops(lambda: F.scaled_dot_product_attention(q, k, v).sum().backward())
    assert both == 2 * product + 5 * product  # backward: QKᵀ recomputed, then 4 gradients


def test_matmul_workload_counts_two_n_cubed_per_product(bench) -> None:
    flops = bench("bench_flops")
    run, n_flops = flops.matmul_workload(64, target_s=0.001)
    assert n_flops % (2 * 64**3) == 0 and n_flops >= 2 * 64**3
    assert flops.count_flops(run) == n_flops
