"""Fixtures shared by the whole suite."""

from __future__ import annotations

import os
from pathlib import Path

# OpenMP threads that spin while waiting make every test many times slower when the
# cores are shared (a DDP test's two ranks, a loader worker beside the main process).
# Set before torch is first imported, so libgomp reads it; an explicit setting wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
# No test may touch the network: a model built from a paper config (pretrained ImageNet
# weights) without model.backbone.pretrained=false or a local weights file fails at once
# with paidvit's one-line offline message instead of waiting on the hub. Inherited by the
# subprocesses the CLI tests start.
os.environ["HF_HUB_OFFLINE"] = "1"

import pytest  # noqa: E402  (after the environment above)


@pytest.fixture
def empty_hub_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An empty Hugging Face cache for this process (a test never sees the user's)."""
    from huggingface_hub import constants

    cache = tmp_path / "hub-cache"
    cache.mkdir()
    monkeypatch.setattr(constants, "HF_HUB_CACHE", str(cache))
    return cache


SPEEDPLUS_MINI_SIZE = (320, 200)
SPEEDPLUS_MINI_COUNTS = {"n_train": 12, "n_val": 6, "n_lightbox": 6, "n_sunlamp": 6}
SPEEDPLUS_MINI_SEED = 0


@pytest.fixture(scope="session", autouse=True)
def _private_user_cache(tmp_path_factory: pytest.TempPathFactory) -> None:
    """The user cache (mask indexes built by training) in a session folder, never ~/.cache;
    subprocesses inherit it."""
    os.environ["XDG_CACHE_HOME"] = str(tmp_path_factory.mktemp("xdg-cache"))


@pytest.fixture(scope="session")
def speedplus_mini(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Root of a tiny synthetic SPEED+ dataset, generated once per test session.

    The exact SPEED+ layout (``camera.json``, ``synthetic/{train,validation}.json``,
    ``lightbox/test.json``, ``sunlamp/test.json``, grayscale JPEGs, PNG masks in every
    domain) at 320×200 with the SPEED+ camera scaled to it: train 12, validation 6,
    lightbox 6, sunlamp 6 images, seed 0. Shared by every test: treat it as read-only.
    """
    from paidvit.synth import generate_dataset

    root = tmp_path_factory.mktemp("speedplus-mini")
    generate_dataset(
        root,
        size=SPEEDPLUS_MINI_SIZE,
        seed=SPEEDPLUS_MINI_SEED,
        workers=1,
        progress=False,
        **SPEEDPLUS_MINI_COUNTS,
    )
    return root
