"""Two-process DDP on CPU (gloo) through torchrun: identical weights, metrics logged once."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from paidvit.train.checkpoint import load_checkpoint
from paidvit.train.optim import scaled_lr

from .conftest import subprocess_env, train_args


@pytest.mark.ddp
def test_two_gloo_processes_end_with_identical_weights_and_log_once(tmp_path, speedplus_mini):
    run = tmp_path / "run"
    torchrun = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2"]
    proc = subprocess.run(
        [*torchrun, "-m", "paidvit", *train_args(speedplus_mini, run)],
        capture_output=True, text=True, env=subprocess_env(), timeout=300, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]

    records = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    steps = [r["step"] for r in records if r["event"] == "train"]
    assert steps == [1, 2, 3, 4, 5, 6], "2 epochs × 3 batches per rank, each logged once"
    vals = [r for r in records if r["event"] == "val"]
    assert [(r["step"], r["count"]) for r in vals] == [(3, 6), (6, 6)], "each image once"
    (end,) = [r for r in records if r["event"] == "end"]
    digests = end["weights_digest"]
    assert len(digests) == 2 and digests[0] == digests[1], "ranks end with identical weights"

    info = json.loads((run / "run.json").read_text())
    assert info["world_size"] == 2
    ckpt = load_checkpoint(run)
    assert len(ckpt["rng"]) == 2, "every rank's RNG state is stored"
    assert ckpt["rng"][0]["torch"].tolist() != ckpt["rng"][1]["torch"].tolist()
    lr = max(group["initial_lr"] for group in ckpt["optimizer"]["param_groups"])
    assert lr == pytest.approx(scaled_lr(2e-4, 2 * 2)), "LR scaled by the global batch"
    assert "Traceback" not in proc.stderr
