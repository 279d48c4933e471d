"""``paidvit adapt`` on the mini set: label-free, resumable, a normal checkpoint after."""

from __future__ import annotations

import fnmatch
import shutil
from pathlib import Path

import pytest
import torch

from paidvit.cli import main
from paidvit.config import ADAPT_PARAMS
from paidvit.eval.tables import read_table
from tests.inference.checkpoints import write_checkpoint

FAST = ("--images", "4", "--steps", "3", "--no-progress", "--set", "adapt.batch_size=2",
        "--set", "adapt.save_every=1")  # fmt: skip


@pytest.fixture(scope="module")
def base_ckpt(tmp_path_factory) -> Path:
    """A tiny G3 model (mask head, NLL) with random weights."""
    return write_checkpoint(tmp_path_factory.mktemp("base") / "base.pt", config="g3.yaml")


@pytest.fixture(scope="module")
def blind_root(speedplus_mini, tmp_path_factory) -> Path:
    """The mini set without any lightbox or sunlamp label file."""
    root = tmp_path_factory.mktemp("blind") / "root"
    shutil.copytree(speedplus_mini, root)
    for domain in ("lightbox", "sunlamp"):
        (root / domain / "test.json").unlink()
    return root


@pytest.fixture(scope="module")
def adapted(base_ckpt, blind_root, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("adapt") / "run"
    argv = ["adapt", "--checkpoint", str(base_ckpt), "--data", str(blind_root), "--domain",
            "lightbox", "--out", str(out), *FAST]  # fmt: skip
    assert main(argv) == 0
    return out


def _weights(path: Path) -> dict[str, torch.Tensor]:
    ckpt = torch.load(path, weights_only=True)
    return ckpt["ema"] if ckpt["ema"] is not None else ckpt["model"]


def test_adapts_only_the_chosen_parameters_without_labels(adapted, base_ckpt):
    ckpt = torch.load(adapted / "checkpoints" / "last.pt", weights_only=True)
    record = ckpt["adapted"]
    assert record["domain"] == "lightbox" and record["steps"] == 3 and len(record["images"]) == 4
    assert record["box_source"] == "mask" and record["base_checkpoint"] == str(base_ckpt)
    import hashlib

    assert record["base_sha256"] == hashlib.sha256(base_ckpt.read_bytes()).hexdigest()
    assert ckpt["ema"] is None and ckpt["config"]["adapt"]["checkpoint"] == str(base_ckpt)
    base, new = _weights(base_ckpt), ckpt["model"]
    changed = {k for k in base if not torch.equal(base[k], new[k])}
    chosen = {k for k in base if any(fnmatch.fnmatchcase(k, p) for p in ADAPT_PARAMS)}
    assert changed and changed <= chosen and set(record["params"]) == chosen
    assert record["parameter_count"] == sum(base[k].numel() for k in chosen)


def test_the_adapted_checkpoint_goes_through_every_command(adapted, speedplus_mini, tmp_path):
    ckpt = adapted / "checkpoints" / "last.pt"
    data = ["--data", str(speedplus_mini)]
    assert main(["evaluate", "--checkpoint", str(adapted), *data, "--domains", "lightbox",
                 "--no-gradcam", "--no-progress", "--workers", "0",
                 "--out", str(tmp_path / "eval")]) == 0  # fmt: skip
    meta = read_table(tmp_path / "eval" / "metrics.json")["meta"]
    assert meta["adapted"]["domain"] == "lightbox" and meta["adapted"]["images"] == 4
    page = (tmp_path / "eval" / "report" / "index.html").read_text()
    assert "Adapted checkpoint (paidvit adapt): 3 steps on 4 unlabelled lightbox images" in page
    assert main(["submit", "--checkpoint", str(ckpt), *data, "--no-progress",
                 "--out", str(tmp_path / "s.csv")]) == 0  # fmt: skip
    image = next((speedplus_mini / "lightbox" / "images").iterdir())
    assert main(["predict", str(image), "--checkpoint", str(ckpt), "--camera",
                 str(speedplus_mini / "camera.json"), "--no-overlay",
                 "--out", str(tmp_path / "pred")]) == 0  # fmt: skip
    assert main(["export", "--checkpoint", str(ckpt), "--out", str(tmp_path / "m.onnx")]) == 0


def test_an_interrupted_run_continues_to_the_same_weights(adapted, base_ckpt, blind_root, tmp_path):
    """Two steps, then the same command with --steps 3 continues from step 2 and ends with
    the weights of the uninterrupted run, to the bit."""
    out = tmp_path / "run"
    argv = ["adapt", "--checkpoint", str(base_ckpt), "--data", str(blind_root), "--domain",
            "lightbox", "--out", str(out), *FAST]  # fmt: skip
    assert main([*argv, "--steps", "2"]) == 0
    assert torch.load(out / "checkpoints" / "last.pt", weights_only=True)["adapted"]["steps"] == 2
    assert main(argv) == 0
    resumed = torch.load(out / "checkpoints" / "last.pt", weights_only=True)["model"]
    straight = torch.load(adapted / "checkpoints" / "last.pt", weights_only=True)["model"]
    assert all(torch.equal(resumed[k], straight[k]) for k in straight)
    code = main([*argv, "--set", "adapt.lr=0.01"])  # another request into the same folder
    assert code == 2


@pytest.mark.parametrize(
    "case, message",
    [
        ("g0", "no mask head, so the entropy term is unavailable; without it the objective is "
               "L_ppc (adapt.ppc=1.0) and L_se2 (adapt.se2=1.0)"),
        ("no_images", "no images (.jpg, .jpeg, .png)"),
        ("no_folder", "images folder not found"),
        ("model_key", "adapt changes only adapt.*, augment.* and data.* keys"),
        ("bad_pattern", "adapt.params: none of ['nothing.*'] matches a parameter"),
        ("not_empty", "not empty and not an adaptation run"),
    ],
)  # fmt: skip
def test_user_mistakes_are_one_line(case, message, base_ckpt, blind_root, tmp_path, capsys):
    ckpt, root, extra = base_ckpt, blind_root, []
    if case == "g0":
        ckpt = write_checkpoint(tmp_path / "g0.pt", config="g0.yaml")
    if case in ("no_images", "no_folder"):
        root = tmp_path / "root"
        shutil.copytree(blind_root, root)
        shutil.rmtree(root / "lightbox" / "images")
        if case == "no_images":
            (root / "lightbox" / "images").mkdir()
    extra = {"model_key": ["--set", "model.nll=false"],
             "bad_pattern": ["--set", "adapt.params=[nothing.*]"]}.get(case, [])  # fmt: skip
    out = tmp_path / "out"
    if case == "not_empty":
        out.mkdir()
        (out / "notes.txt").write_text("mine\n")
    argv = ["adapt", "--checkpoint", str(ckpt), "--data", str(root), "--domain", "lightbox",
            "--out", str(out), *FAST, *extra]  # fmt: skip
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize(
    "value, message",
    [("[]", "a non-empty list of parameter name patterns"),
     ("[backbone.*, '']", "a non-empty list of parameter name patterns"),
     ("7", "is not a ListConfig")],
)  # fmt: skip
def test_adapt_params_must_be_a_list_of_patterns(value, message):
    from paidvit.config import load_config
    from paidvit.errors import UserError

    with pytest.raises(UserError, match=rf"adapt\.params.*{message}"):
        load_config(None, [f"adapt.params={value}"])
