"""Where the backbone's starting weights come from: random init, a local file, or timm's hub.

``model.backbone`` decides (docs/conventions.md §6):

* ``weights: PATH`` — a local ``.safetensors``/``.pth`` timm state dict (wins over the hub);
* ``pretrained: true`` — the timm pretrained weights of ``name`` (``arch.tag``; the paper's
  configs pin ``vit_base_patch16_224.augreg2_in21k_ft_in1k``), from the Hugging Face hub
  cache when they are there, else downloaded once;
* otherwise random init (timm's initialisation).

The hub is never waited on: with ``HF_HUB_OFFLINE=1``, or when its host does not answer
within :data:`HUB_PROBE_TIMEOUT_S`, a cache miss is one :class:`UserError` line naming
``model.backbone.weights=PATH`` and ``model.backbone.pretrained=false`` (without the
probe, huggingface_hub retries for about a minute before giving up).
"""

from __future__ import annotations

import logging
import os
import socket
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import replace
from pathlib import Path
from urllib.parse import urlparse

from ..config import BackboneConfig, ModelConfig
from ..errors import UserError

logger = logging.getLogger(__name__)

HUB_PROBE_TIMEOUT_S = 5.0
"""How long the hub's host may take to accept a connection before we call it unreachable."""
_HUB_FILES = ("model.safetensors", "pytorch_model.bin")
"""The files timm looks for in a hub repository, in its order."""
_PROXY_VARS = ("HTTPS_PROXY", "https_proxy", "ALL_PROXY", "all_proxy")
_ON = {"1", "ON", "YES", "TRUE"}


def _pretrained_cfg(name: str):
    import timm

    cfg = timm.get_pretrained_cfg(name)
    if cfg is None:
        raise UserError(f"config key 'model.backbone.name': unknown timm model {name!r}")
    return cfg


def weights_tag(name: str) -> str:
    """``arch.tag`` of the weights ``pretrained: true`` loads for ``name`` (tag added if absent)."""
    cfg = _pretrained_cfg(name)
    return f"{cfg.architecture}.{cfg.tag}" if cfg.tag else cfg.architecture


def _pretraining(tag: str) -> str:
    """What the weights of a timm tag were trained on, in words (the tag itself if unknown)."""
    if "in21k_ft_in1k" in tag or "in22k_ft_in1k" in tag:
        return "pretrained ImageNet weights (ImageNet-21k, fine-tuned on ImageNet-1k)"
    if "in1k" in tag or "in21k" in tag or "in22k" in tag:
        return f"pretrained ImageNet weights ({tag})"
    return f"pretrained weights ({tag})"


def describe_init(cfg: BackboneConfig) -> str:
    """One line: the backbone, where its weights come from, the input normalisation.

    Nothing is built or downloaded (for ``paidvit config show``).
    """
    from .backbone import backbone_mean_std

    mean, std = backbone_mean_std(cfg)
    if cfg.weights is not None:
        source = f"weights from the local file {cfg.weights}"
    elif cfg.pretrained:
        source = f"{_pretraining(_pretrained_cfg(cfg.name).tag or '')} from the timm hub"
    else:
        source = "random init (model.backbone.pretrained: false)"
    return (f"backbone: {cfg.name}, {source}; input mean {mean}, std {std} "
            f"(timm's pretrained_cfg of {weights_tag(cfg.name)})")  # fmt: skip


def _offline(name: str, reason: str) -> UserError:
    return UserError(
        f"model.backbone: cannot download the pretrained weights of {name} from the timm hub "
        f"({reason}); offline, set model.backbone.weights=PATH (a local .safetensors/.pth of "
        "them) or model.backbone.pretrained=false (random init)"
    )


def _hub_host() -> tuple[str, int]:
    """The host and port a hub download connects to first (the proxy when one is set)."""
    from huggingface_hub import constants

    proxy = next((os.environ[v] for v in _PROXY_VARS if os.environ.get(v)), None)
    url = urlparse(proxy if proxy else constants.ENDPOINT)
    return url.hostname or "huggingface.co", url.port or (443 if url.scheme == "https" else 80)


def _probe(host: str, port: int, timeout_s: float) -> str | None:
    """None when ``host:port`` accepts a TCP connection within ``timeout_s``, else why not."""

    def connect() -> None:
        socket.create_connection((host, port), timeout=timeout_s).close()

    pool = ThreadPoolExecutor(1)
    try:
        pool.submit(connect).result(timeout=timeout_s)
    except FutureTimeout:
        return f"{host} did not answer within {timeout_s:g} s"
    except OSError as exc:
        return f"{host} unreachable: {exc}"
    finally:
        pool.shutdown(wait=False)
    return None


def _cached(repo: str) -> Path | None:
    from huggingface_hub import try_to_load_from_cache

    for filename in _HUB_FILES:
        found = try_to_load_from_cache(repo, filename)
        if isinstance(found, str):
            return Path(found)
    return None


def _download(repo: str, name: str) -> Path:
    from huggingface_hub import hf_hub_download
    from huggingface_hub.errors import EntryNotFoundError

    for filename in _HUB_FILES:
        try:
            return Path(hf_hub_download(repo, filename))
        except EntryNotFoundError:
            continue
        except OSError as exc:  # includes huggingface_hub's HTTP errors
            raise _offline(name, str(exc).strip().splitlines()[0]) from None
    raise UserError(f"model.backbone: the hub repository {repo} holds no {' or '.join(_HUB_FILES)}")


def without_pretrained_weights(model_cfg: ModelConfig) -> ModelConfig:
    """``model_cfg`` with a random-init backbone: for models whose weights are loaded
    afterwards (a checkpoint, a resumed run), so that nothing is read or downloaded."""
    backbone = replace(model_cfg.backbone, pretrained=False, weights=None)
    return replace(model_cfg, backbone=backbone)


def resolve_weights(cfg: BackboneConfig) -> Path | None:
    """The local weights file to start from, or None for random init.

    Downloads hub weights missing from the cache (once). Raises :class:`UserError` for a
    missing local file, an unknown model, or hub weights that cannot be had offline.
    """
    if cfg.weights is not None:
        path = Path(cfg.weights).expanduser()
        if not path.is_file():
            raise UserError(f"config key 'model.backbone.weights': file not found: {path}")
        return path
    if not cfg.pretrained:
        return None
    from huggingface_hub import constants

    pretrained = _pretrained_cfg(cfg.name)
    name = weights_tag(cfg.name)
    repo = pretrained.hf_hub_id
    if not repo:
        raise UserError(f"model.backbone: timm has no hub weights for {name}; download them and "
                        "set model.backbone.weights=PATH")  # fmt: skip
    cached = _cached(repo)
    if cached is not None:
        return cached
    if constants.HF_HUB_OFFLINE or os.environ.get("HF_HUB_OFFLINE", "").upper() in _ON:
        raise _offline(name, "HF_HUB_OFFLINE is set and they are not in the local cache")
    problem = _probe(*_hub_host(), HUB_PROBE_TIMEOUT_S)
    if problem:
        raise _offline(name, problem)
    logger.info("downloading the %s weights from the timm hub", name)
    return _download(repo, name)
