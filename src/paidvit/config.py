"""One typed configuration tree, loaded from YAML with dotted command-line overrides.

The schema is a tree of dataclasses (the defaults below are the full PAID-ViT, G3);
``configs/*.yaml`` files are short diffs on it. A file may name a parent with
``_base_: other.yaml`` (relative to itself). Merging and type checking are OmegaConf's
structured configs: an unknown key or a value of the wrong type fails with one line
naming the dotted key. Each component receives its own sub-config, never the root.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from .errors import UserError

# --- model -------------------------------------------------------------------------


@dataclass
class BackboneConfig:
    name: str = "vit_base_patch16_224"
    """Any timm ViT with a CLS token (``num_prefix_tokens >= 1``)."""
    pretrained: bool = False
    """Load timm's pretrained weights from the Hugging Face hub (needs the network)."""
    weights: str | None = None
    """A local weights file (.safetensors or .pth) for offline machines; wins over the hub."""
    img_size: int = 224
    drop_path_rate: float = 0.1
    grad_checkpointing: bool = False


@dataclass
class SPMConfig:
    """Stochastic patch masking: Bernoulli(p) patches get ``+beta`` on log σ² (training only)."""

    p: float = 0.15
    """Fraction of patches masked per image; 0 turns SPM off (needed when model.paup is off)."""
    beta: float = 4.0
    """log σ² offset: a masked patch's PAUP weight is multiplied by exp(−β/2) ≈ 0.14."""


@dataclass
class PoseHeadConfig:
    hidden_dim: int = 512
    blocks: int = 2
    dropout: float = 0.0


@dataclass
class ModelConfig:
    backbone: BackboneConfig = field(default_factory=BackboneConfig)
    idtd: bool = True
    """Split tokens into structure and illumination streams (MLP_s, MLP_l)."""
    idtd_hidden_ratio: float = 1.0
    paup: bool = True
    """Uncertainty-corrected attention pooling of the structure patches."""
    spm: SPMConfig = field(default_factory=SPMConfig)
    token_source: str = "T0-s"
    """Pose descriptor: ``T0-s`` structure stream, ``T1-raw-z`` raw tokens, ``T3-s+l`` mixed."""
    pose_head: PoseHeadConfig = field(default_factory=PoseHeadConfig)
    nll: bool = True
    """Heteroscedastic regression: the pose head also predicts 9 log-variances."""
    mask_head: bool = True
    mask_channels: int = 128
    """Channels of the mask head's first conv block (the second has half)."""
    illum_head: bool = True
    rotation_target: str = "apparent"
    """``apparent`` (allocentric, docs/conventions.md §5) or ``camera`` (egocentric)."""
    depth_ref_m: float = 1.0
    """D_ref of the crop-scaled depth reference Z_ref = f̄·D_ref/s (docs/conventions.md §5)."""


# --- data and augmentation ----------------------------------------------------------


@dataclass
class TransformConfig:
    """One photometric transform: applied with probability ``p``, strength in [low, high]."""

    p: float = 0.0
    low: float = 0.0
    high: float = 0.0


@dataclass
class FPMConfig:
    """Fourier amplitude mixing: low-frequency amplitude mixed with another image's."""

    p: float = 0.5
    lambda_max: float = 1.0
    window: float = 0.1
    """Half-width of the mixed low-frequency square, as a fraction of the spectrum size."""
    extra_dir: str | None = None
    """Optional folder of unlabeled images (e.g. lightbox/sunlamp) to take amplitudes from."""


@dataclass
class AugmentConfig:
    """Photometric augmentation of training crops (see paidvit.data.photometric)."""

    enabled: bool = True
    brightness: TransformConfig = field(default_factory=lambda: TransformConfig(0.5, -0.25, 0.25))
    contrast: TransformConfig = field(default_factory=lambda: TransformConfig(0.5, 0.6, 1.4))
    gamma: TransformConfig = field(default_factory=lambda: TransformConfig(0.3, 0.6, 1.6))
    gauss_noise: TransformConfig = field(default_factory=lambda: TransformConfig(0.3, 0.0, 0.06))
    iso_noise: TransformConfig = field(default_factory=lambda: TransformConfig(0.2, 0.0, 0.5))
    blur: TransformConfig = field(default_factory=lambda: TransformConfig(0.2, 0.3, 2.0))
    motion_blur: TransformConfig = field(default_factory=lambda: TransformConfig(0.1, 3.0, 9.0))
    flare: TransformConfig = field(default_factory=lambda: TransformConfig(0.2, 0.2, 1.0))
    erase: TransformConfig = field(default_factory=lambda: TransformConfig(0.2, 0.02, 0.15))
    jpeg: TransformConfig = field(default_factory=lambda: TransformConfig(0.3, 30.0, 95.0))
    fpm: FPMConfig = field(default_factory=FPMConfig)
    weak_scale: float = 0.5
    """Weak view (paired views): probabilities × this, ranges pulled towards identity by it."""


@dataclass
class DataConfig:
    root: str | None = None
    train_split: str = "synthetic/train"
    val_split: str = "synthetic/validation"
    pad: float = 1.2
    """Crop side / box side at test time."""
    train_pad_min: float = 1.1
    train_pad_max: float = 1.5
    """Training scale jitter: the pad is drawn uniformly in [min, max]."""
    jitter_shift: float = 0.1
    """Training centre jitter: uniform ± this fraction of the box side on each axis."""
    paired_views: bool = True
    """Return a weak and a strong photometric view of one crop (needed by L_ppc)."""
    se2_view: bool = True
    """Return an in-plane rotated view with exact labels (needed by L_se2)."""
    se2_max_deg: float = 180.0
    """The SE(2) view's angle is uniform in ± this many degrees."""
    wide_crop_prob: float = 0.0
    """Fraction of training crops taken around the whole image (trains mask localisation)."""
    reduced_decode: bool = True
    """Decode JPEGs at 1/2, 1/4 or 1/8 scale when every view's crop allows it."""
    cache: str | None = None
    """A crop cache folder written by ``paidvit data cache`` (None: read the raw images)."""
    num_workers: int = 4
    """DataLoader worker processes per training process."""
    skip_bad: bool = False
    """Train without the samples ``paidvit data check`` reports (listed in the run folder)."""


# --- losses, training, evaluation ---------------------------------------------------


@dataclass
class LossConfig:
    """Weights of the terms of L (docs/conventions.md §7); a weight of 0 turns a term off."""

    rot: float = 1.0
    trans: float = 1.0
    mid: float = 1.0
    mask: float = 1.0
    illum: float = 1.0
    orth: float = 1.0
    ppc: float = 1.0
    se2: float = 1.0
    trans_beta_m: float = 0.05
    """Smooth-L1 transition of L_trans, metres."""
    mid_beta: float = 0.05
    """Smooth-L1 transition of L_mid."""
    nll_logvar_min: float = -8.0
    nll_logvar_max: float = 8.0
    """Clamp of the predicted log-variances in the NLL (the stabiliser)."""
    illum_beta: float = 0.05
    """Smooth-L1 transition of L_illum (targets scaled to about [0, 1])."""
    kpt_beta: float = 0.01
    """Smooth-L1 transition of L_ppc and L_se2, in crop sides (0.01 ≈ 2 px at 224 input)."""
    consistency_fraction: float = 0.5
    """Share of the batch (the first ⌈f·B⌉ samples) on which the strong and rotated views
    are run for L_ppc / L_se2; 1.0 uses every sample (≈3 forward passes per step)."""


@dataclass
class TrainConfig:
    epochs: int = 90
    batch_size: int = 24
    """Images per process (per GPU)."""
    base_lr: float = 1e-4
    """At global batch 32; the LR is base_lr × √(global batch / 32)."""
    weight_decay: float = 0.05
    warmup_epochs: float = 3.0
    min_lr_ratio: float = 0.01
    clip_grad_norm: float = 1.0
    ema: bool = True
    ema_decay: float = 0.9998
    seed: int = 42
    precision: str = "auto"
    """``auto`` (bf16 on GPU, fp32 on CPU), ``fp32`` or ``bf16``."""
    compile: bool = False
    device: str = "auto"
    val_every_epochs: int = 1
    ckpt_every_steps: int = 500
    log_every_steps: int = 20
    max_steps: int | None = None
    """Stop after this many optimizer steps (smoke runs, budgets)."""
    max_nonfinite_in_row: int = 20
    """Stop (last good checkpoint intact) after this many non-finite steps in a row."""
    deterministic: bool = False
    """Deterministic kernels (bitwise-reproducible resume on CPU; slower on GPU)."""
    ddp_find_unused_parameters: bool = False
    """DDP: let some parameters get no gradient (e.g. a head built but its loss weight 0)."""


@dataclass
class EvalConfig:
    domains: list[str] = field(default_factory=lambda: ["validation", "lightbox", "sunlamp"])
    batch_size: int = 32
    use_ema: bool = True


@dataclass
class Config:
    model: ModelConfig = field(default_factory=ModelConfig)
    data: DataConfig = field(default_factory=DataConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)


# --- loading ------------------------------------------------------------------------

_CHOICES: dict[str, tuple[str, ...]] = {
    "model.token_source": ("T0-s", "T1-raw-z", "T3-s+l"),
    "model.rotation_target": ("apparent", "camera"),
    "train.precision": ("auto", "fp32", "bf16"),
}


def _read_yaml_chain(path: Path, seen: tuple[Path, ...] = ()) -> list[dict[str, Any]]:
    """The YAML file and its ``_base_`` ancestors, root first."""
    path = path.resolve()
    if path in seen:
        raise UserError(f"{path}: _base_ cycle")
    if not path.is_file():
        raise UserError(f"config file not found: {path}")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise UserError(f"{path}: malformed YAML: {exc}".replace("\n", " ")) from None
    if not isinstance(data, dict):
        raise UserError(f"{path}: a config file must hold a mapping at the top")
    base = data.pop("_base_", None)
    chain = _read_yaml_chain(path.parent / base, (*seen, path)) if base else []
    return [*chain, data]


def _omegaconf_message(exc: OmegaConfBaseException, source: str) -> str:
    key = getattr(exc, "full_key", None) or "?"
    msg = str(exc).splitlines()[0]
    if "Key" in type(exc).__name__ or "not in" in msg:
        return f"{source}: unknown config key '{key}'"
    return f"{source}: bad value for '{key}': {msg}"


def _validate(cfg: Config) -> None:
    for dotted, choices in _CHOICES.items():
        section, name = dotted.split(".")
        value = getattr(getattr(cfg, section), name)
        if value not in choices:
            raise UserError(f"config key '{dotted}' must be one of {list(choices)}, got {value!r}")
    if cfg.loss.mask > 0 and not cfg.model.mask_head:
        raise UserError("config key 'loss.mask' > 0 needs model.mask_head: true")
    if cfg.loss.illum > 0 and not (cfg.model.illum_head and cfg.model.idtd):
        raise UserError("config key 'loss.illum' > 0 needs model.illum_head and model.idtd")
    if cfg.loss.orth > 0 and not cfg.model.idtd:
        raise UserError("config key 'loss.orth' > 0 needs model.idtd: true")
    if cfg.loss.ppc > 0 and not cfg.data.paired_views:
        raise UserError("config key 'loss.ppc' > 0 needs data.paired_views: true")
    if cfg.loss.se2 > 0 and not cfg.data.se2_view:
        raise UserError("config key 'loss.se2' > 0 needs data.se2_view: true")
    if not 0.0 <= cfg.model.spm.p <= 1.0:
        raise UserError(f"config key 'model.spm.p' must be in [0, 1], got {cfg.model.spm.p}")
    if cfg.data.train_pad_min > cfg.data.train_pad_max:
        raise UserError("config keys 'data.train_pad_min' > 'data.train_pad_max'")


def load_config(
    path: str | Path | None = None, overrides: list[str] | tuple[str, ...] = ()
) -> Config:
    """Load a config: schema defaults ← YAML chain ← ``key=value`` overrides.

    Raises :class:`UserError` naming the file and dotted key on an unknown key, a wrong
    type or an invalid choice.
    """
    merged = OmegaConf.structured(Config)
    layers = _read_yaml_chain(Path(path)) if path is not None else []
    for layer in layers:
        try:
            merged = OmegaConf.merge(merged, layer)
        except OmegaConfBaseException as exc:
            raise UserError(_omegaconf_message(exc, str(path))) from None
    for item in overrides:
        if "=" not in item:
            raise UserError(f"--set expects key=value, got {item!r}")
        try:
            merged = OmegaConf.merge(merged, OmegaConf.from_dotlist([item]))
        except OmegaConfBaseException as exc:
            raise UserError(_omegaconf_message(exc, f"--set {item}")) from None
    cfg: Config = OmegaConf.to_object(merged)  # type: ignore[assignment]
    _validate(cfg)
    return cfg


def config_to_dict(cfg: Config) -> dict[str, Any]:
    """Plain nested dict of a config (for checkpoints and run folders)."""
    return OmegaConf.to_container(OmegaConf.structured(cfg), resolve=True)  # type: ignore[return-value]


def config_from_dict(data: dict[str, Any]) -> Config:
    """Inverse of :func:`config_to_dict` (validated like a file)."""
    try:
        merged = OmegaConf.merge(OmegaConf.structured(Config), data)
    except OmegaConfBaseException as exc:
        raise UserError(_omegaconf_message(exc, "stored config")) from None
    cfg: Config = OmegaConf.to_object(merged)  # type: ignore[assignment]
    _validate(cfg)
    return cfg


def config_to_yaml(cfg: Config) -> str:
    return OmegaConf.to_yaml(OmegaConf.structured(cfg))
