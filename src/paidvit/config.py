"""One typed configuration tree, loaded from YAML with dotted command-line overrides.

The schema is a tree of dataclasses (the defaults below are the full PAID-ViT, G3);
``configs/*.yaml`` files are short diffs on it. A file may name a parent with
``_base_: other.yaml`` (relative to itself). Merging and type checking are OmegaConf's
structured configs: an unknown key or a value of the wrong type fails with one line
naming the dotted key. Each field declares its valid values beside its default
(:mod:`paidvit.config_bounds`); they are checked whenever a config is loaded or rebuilt
from a checkpoint. Each component receives its own sub-config, never the root.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from itertools import chain
from pathlib import Path
from typing import Any, ClassVar

import yaml
from omegaconf import OmegaConf
from omegaconf.errors import InterpolationResolutionError, OmegaConfBaseException

from .config_bounds import (
    Interval,
    choice,
    each_of,
    field_problems,
    inner,
    order_problems,
    ranged,
    text,
    texts,
)
from .constants import DOMAINS, HIL_DOMAINS, MAX_LOCALIZE_REFINE, MAX_TTA, SPLIT_ALIASES
from .errors import UserError
from .files.yaml_safe import load_yaml

SPLIT_NAMES: tuple[str, ...] = (*DOMAINS, *SPLIT_ALIASES)
"""What ``data.*_split`` and ``eval.domains`` accept (canonical names and aliases)."""

# --- model -------------------------------------------------------------------------


@dataclass
class BackboneConfig:
    name: str = text("vit_base_patch16_224")
    """Any timm ViT with a CLS token (``num_prefix_tokens >= 1``)."""
    pretrained: bool = False
    """Load timm's pretrained weights from the Hugging Face hub (needs the network)."""
    weights: str | None = text(None)
    """A local weights file (.safetensors or .pth) for offline machines; wins over the hub."""
    img_size: int = ranged(224, ge=8, le=4096)
    """Input side, pixels (a multiple of the patch size)."""
    patch_size: int | None = ranged(None, ge=1, le=64)
    """The patch size instead of the timm model's own (None): on a hybrid, the patch
    embedding's stride over the CNN stem's features. A finer patch grid gives IoU-grade
    masks at a small input (docs/demo.md); pretrained weights of another patch size are
    resampled by timm where it can."""
    depth: int | None = ranged(None, ge=1, le=64)
    """The number of transformer blocks instead of the timm model's own (None)."""
    drop_path_rate: float = ranged(0.1, ge=0.0, lt=1.0)
    grad_checkpointing: bool = False


@dataclass
class SPMConfig:
    """Stochastic patch masking: Bernoulli(p) patches get ``+beta`` on log σ² (training only)."""

    p: float = ranged(0.15, ge=0.0, le=1.0)
    """Fraction of patches masked per image; 0 turns SPM off (needed when model.paup is off)."""
    beta: float = ranged(4.0, ge=0.0)
    """log σ² offset: a masked patch's PAUP weight is multiplied by exp(−β/2) ≈ 0.14."""


@dataclass
class PoseHeadConfig:
    hidden_dim: int = ranged(512, ge=1)
    blocks: int = ranged(2, ge=0)
    dropout: float = ranged(0.0, ge=0.0, lt=1.0)


@dataclass
class ModelConfig:
    backbone: BackboneConfig = field(default_factory=BackboneConfig)
    idtd: bool = True
    """Split tokens into structure and illumination streams (MLP_s, MLP_l)."""
    idtd_hidden_ratio: float = ranged(1.0, gt=0.0)
    paup: bool = True
    """Uncertainty-corrected attention pooling of the structure patches."""
    spm: SPMConfig = field(default_factory=SPMConfig)
    token_source: str = choice("T0-s", ("T0-s", "T1-raw-z", "T3-s+l"))
    """Pose descriptor: ``T0-s`` structure stream, ``T1-raw-z`` raw tokens, ``T3-s+l`` mixed."""
    pose_head: PoseHeadConfig = field(default_factory=PoseHeadConfig)
    nll: bool = True
    """Heteroscedastic regression: the pose head also predicts 9 log-variances."""
    mask_head: bool = True
    mask_channels: int = ranged(128, ge=2)
    """Channels of the mask head's first conv block (the second has half)."""
    illum_head: bool = True
    rotation_target: str = choice("apparent", ("apparent", "camera"))
    """``apparent`` (allocentric, docs/conventions.md §5) or ``camera`` (egocentric)."""
    depth_ref_m: float = ranged(1.0, gt=0.0)
    """D_ref of the crop-scaled depth reference Z_ref = f̄·D_ref/s (docs/conventions.md §5)."""


# --- data and augmentation ----------------------------------------------------------


@dataclass
class TransformConfig:
    """One photometric transform: applied with probability ``p``, strength in [low, high]."""

    ORDERED: ClassVar = (("low", "high"),)

    p: float = ranged(0.0, ge=0.0, le=1.0)
    low: float = ranged(0.0)
    high: float = ranged(0.0)
    """The strength ranges of each transform are declared in AugmentConfig."""


@dataclass
class FPMConfig:
    """Fourier amplitude mixing: low-frequency amplitude mixed with another image's."""

    p: float = ranged(0.5, ge=0.0, le=1.0)
    lambda_max: float = ranged(1.0, ge=0.0, le=1.0)
    window: float = ranged(0.1, ge=0.0, le=0.5)
    """Half-width of the mixed low-frequency square, as a fraction of the spectrum size."""
    extra_dir: str | None = text(None)
    """Optional folder of unlabeled images (e.g. lightbox/sunlamp) to take amplitudes from."""


def _transform(p: float, low: float, high: float, strength: Interval) -> Any:
    """A :class:`TransformConfig` field whose ``low`` and ``high`` lie in ``strength``."""
    return inner(lambda: TransformConfig(p, low, high), low=strength, high=strength)


@dataclass
class AugmentConfig:
    """Photometric augmentation of training crops (see paidvit.data.photometric)."""

    enabled: bool = True
    brightness: TransformConfig = _transform(0.5, -0.25, 0.25, Interval(-1.0, 1.0))
    contrast: TransformConfig = _transform(0.5, 0.6, 1.4, Interval(0.0, low_open=True))
    gamma: TransformConfig = _transform(0.3, 0.6, 1.6, Interval(0.0, low_open=True))
    gauss_noise: TransformConfig = _transform(0.3, 0.0, 0.06, Interval(0.0))
    iso_noise: TransformConfig = _transform(0.2, 0.0, 0.5, Interval(0.0))
    blur: TransformConfig = _transform(0.2, 0.3, 2.0, Interval(0.0, 50.0))
    motion_blur: TransformConfig = _transform(0.1, 3.0, 9.0, Interval(0.0, 255.0))
    flare: TransformConfig = _transform(0.2, 0.2, 1.0, Interval(0.0))
    erase: TransformConfig = _transform(0.2, 0.02, 0.15, Interval(0.0, 1.0))
    jpeg: TransformConfig = _transform(0.3, 30.0, 95.0, Interval(0.0, 100.0))
    fpm: FPMConfig = field(default_factory=FPMConfig)
    weak_scale: float = ranged(0.5, ge=0.0, le=1.0)
    """Weak view (paired views): probabilities × this, ranges pulled towards identity by it."""


@dataclass
class DataConfig:
    ORDERED: ClassVar = (("train_pad_min", "train_pad_max"), ("train_pad_max", "loose_pad_max"))

    root: str | None = text(None)
    train_split: str = choice("synthetic/train", SPLIT_NAMES)
    val_split: str = choice("synthetic/validation", SPLIT_NAMES)
    pad: float = ranged(1.2, ge=1.0, le=10.0)
    """Crop side / box side at test time."""
    train_pad_min: float = ranged(1.1, ge=1.0, le=10.0)
    train_pad_max: float = ranged(1.5, ge=1.0, le=10.0)
    """Training scale jitter: the pad is drawn uniformly in [min, max]."""
    jitter_shift: float = ranged(0.1, ge=0.0, le=1.0)
    """Training centre jitter: uniform ± this fraction of the box side on each axis."""
    paired_views: bool = True
    """Return a weak and a strong photometric view of one crop (needed by L_ppc)."""
    se2_view: bool = True
    """Return an in-plane rotated view with exact labels (needed by L_se2)."""
    se2_max_deg: float = ranged(180.0, ge=0.0, le=180.0)
    """The SE(2) view's angle is uniform in ± this many degrees."""
    wide_crop_prob: float = ranged(0.0, ge=0.0, le=1.0)
    """Fraction of training crops taken around the whole image (trains mask localisation)."""
    loose_crop_prob: float = ranged(0.0, ge=0.0, le=1.0)
    """Fraction of training crops that are *loose*: pad log-uniform in [``train_pad_max``,
    ``loose_pad_max``], centre shift ± ``loose_shift`` box sides. They train the pose and
    mask heads on the off-centre, too-wide crops a detector-free first pass gives, which
    the refinement of ``eval.localize_refine`` then tightens (docs/inference.md)."""
    loose_pad_max: float = ranged(3.0, ge=1.0, le=10.0)
    loose_shift: float = ranged(0.5, ge=0.0, le=2.0)
    reduced_decode: bool = True
    """Decode JPEGs at 1/2, 1/4 or 1/8 scale when every view's crop allows it."""
    region_decode: bool = True
    """Decode only the part of a JPEG that a sample's views read (libjpeg-turbo's crop and
    skip: the same pixels, fewer inverse DCTs; docs/data.md). False decodes whole images."""
    cache: str | None = text(None)
    """A crop cache folder written by ``paidvit data cache`` (None: read the raw images)."""
    num_workers: int = ranged(4, ge=0, le=256)
    """DataLoader worker processes per training process."""
    augment_device: str = choice("auto", ("auto", "cpu", "cuda"))
    """Where the photometric augmentation and FPM of training views run: ``cpu`` in the
    DataLoader workers (numpy/OpenCV, per sample); ``cuda`` batched with torch on the
    training device after the batch is moved there (on a CPU-only machine: on the CPU, in
    the training process); ``auto`` = ``cuda`` when training runs on a GPU, else ``cpu``."""
    mask_index: bool = True
    """Read mask boxes and mask targets from the split's mask index instead of decoding the
    PNGs (built into the user cache when missing or stale; see paidvit.data.mask_index)."""
    thumb_index: bool = True
    """Read FPM partner images from the training split's thumbnail index (each image
    decoded once at 1/8: ≈ 36 KB per 1920×1200 image, 1.7 GB for SPEED+'s training split)
    instead of decoding a second JPEG per sample; built into the user cache when missing
    or stale, only where FPM draws its partners from the raw training images (see
    paidvit.data.thumb_index)."""
    skip_bad: bool = False
    """Train without the samples ``paidvit data check`` reports (listed in the run folder)."""


# --- losses, training, evaluation ---------------------------------------------------


@dataclass
class LossConfig:
    """Weights of the terms of L (docs/conventions.md §7); a weight of 0 turns a term off."""

    ORDERED: ClassVar = (("nll_logvar_min", "nll_logvar_max"),)

    rot: float = ranged(1.0, ge=0.0)
    trans: float = ranged(1.0, ge=0.0)
    mid: float = ranged(1.0, ge=0.0)
    mask: float = ranged(1.0, ge=0.0)
    illum: float = ranged(1.0, ge=0.0)
    orth: float = ranged(1.0, ge=0.0)
    ppc: float = ranged(1.0, ge=0.0)
    se2: float = ranged(1.0, ge=0.0)
    entropy: float = ranged(0.0, ge=0.0)
    """L_ent, the mask head's per-pixel binary entropy on the plain view: label-free, off in
    training; ``paidvit adapt`` weighs it with ``adapt.entropy``."""
    trans_beta_m: float = ranged(0.05, ge=0.0)
    """Smooth-L1 transition of L_trans, metres."""
    mid_beta: float = ranged(0.05, ge=0.0)
    """Smooth-L1 transition of L_mid."""
    nll_logvar_min: float = ranged(-8.0, ge=-30.0, le=30.0)
    nll_logvar_max: float = ranged(8.0, ge=-30.0, le=30.0)
    """Clamp of the predicted log-variances in the NLL (the stabiliser)."""
    illum_beta: float = ranged(0.05, ge=0.0)
    """Smooth-L1 transition of L_illum (targets scaled to about [0, 1])."""
    kpt_beta: float = ranged(0.01, ge=0.0)
    """Smooth-L1 transition of L_ppc and L_se2, in crop sides (0.01 ≈ 2 px at 224 input)."""
    consistency_scale: str = choice("crop", ("crop", "teacher"))
    """The pixel unit of L_ppc and L_se2: the crop side (the paper's) or the teacher's
    keypoint spread (scale-free: ``paidvit adapt``'s, see ``adapt.consistency_scale``)."""
    consistency_split: bool = False
    """L_ppc and L_se2 with the student's rotation and translation compared one at a time
    (``paidvit adapt``'s default, see ``adapt.consistency_split``); False: the paper's
    joint keypoint disagreement."""
    consistency_fraction: float = ranged(0.5, gt=0.0, le=1.0)
    """Share of the batch (the first ⌈f·B⌉ samples) on which the strong and rotated views
    are run for L_ppc / L_se2; 1.0 uses every sample (≈3 forward passes per step)."""


@dataclass
class TrainConfig:
    epochs: int = ranged(90, ge=1)
    batch_size: int = ranged(24, ge=1)
    """Images per process (per GPU)."""
    base_lr: float = ranged(1e-4, gt=0.0)
    """At global batch 32; the LR is base_lr × √(global batch / 32)."""
    weight_decay: float = ranged(0.05, ge=0.0)
    warmup_epochs: float = ranged(3.0, ge=0.0)
    min_lr_ratio: float = ranged(0.01, ge=0.0, le=1.0)
    clip_grad_norm: float = ranged(1.0, ge=0.0)
    """Clip the gradient norm to this; 0 turns clipping off."""
    ema: bool = True
    ema_decay: float = ranged(0.9998, ge=0.0, lt=1.0)
    seed: int = ranged(42, ge=0, le=2**31 - 1)
    precision: str = choice("auto", ("auto", "fp32", "bf16"))
    """``auto`` (bf16 on GPU, fp32 on CPU), ``fp32`` or ``bf16``."""
    compile: bool = False
    device: str = text("auto", r"auto|cpu|mps|cuda(:\d+)?", "auto, cpu, mps, cuda or cuda:N")
    cpu_threads: int | None = ranged(None, ge=1)
    """torch threads of a CPU run; null: the cores left by the loader workers (at least 1).
    ``paidvit lab`` sets it to the faster of that and all cores, timed on the machine."""
    val_every_epochs: int = ranged(1, ge=1)
    val_every_steps: int | None = ranged(None, ge=1)
    """Also validate (and keep the best checkpoint) every this many steps (the lab's curve)."""
    ckpt_every_steps: int = ranged(500, ge=1)
    log_every_steps: int = ranged(20, ge=1)
    max_steps: int | None = ranged(None, ge=1)
    """Stop after this many optimizer steps (smoke runs, budgets)."""
    max_nonfinite_in_row: int = ranged(20, ge=1)
    """Stop (last good checkpoint intact) after this many non-finite steps in a row."""
    deterministic: bool = False
    """Deterministic kernels (bitwise-reproducible resume on CPU; slower on GPU)."""
    ddp_find_unused_parameters: bool = False
    """DDP: let some parameters get no gradient (e.g. a head built but its loss weight 0)."""


@dataclass
class EvalConfig:
    domains: list[str] = each_of(lambda: ["validation", "lightbox", "sunlamp"], SPLIT_NAMES)
    batch_size: int = ranged(32, ge=1)
    use_ema: bool = True
    tta: int = ranged(1, ge=1, le=MAX_TTA)
    """K of the test-time rotation ensemble of ``evaluate``, ``submit`` and ``predict`` when
    ``--tta`` is not given (1: none; docs/inference.md). Training validates without."""
    localize_refine: int = ranged(0, ge=0, le=MAX_LOCALIZE_REFINE)
    """Refinement steps of the detector-free localisation (``--boxes mask``, ``predict``
    without ``--bbox``): each predicts the pose on the crop around the box and takes the
    box of the projected keypoints (docs/inference.md). 0: the mask head's box alone."""


ADAPT_PARAMS: tuple[str, ...] = ("backbone.*norm*", "pose_head.*norm*", "mask_head.block?.1.*")
"""The default adapted parameters: the affine weights and biases of every normalisation
layer of the backbone (LayerNorm; the GroupNorm of a hybrid stem), the pose head
(LayerNorm) and the mask head (GroupNorm)."""


@dataclass
class AdaptConfig:
    """``paidvit adapt``: label-free refinement on a target domain (docs/adaptation.md).

    Minimises ``entropy · L_ent + ppc · L_ppc + se2 · L_se2`` on crops of the domain's
    unlabelled images over the parameters whose names match one of ``params``
    (fnmatch patterns); everything else stays as in the base checkpoint.
    """

    checkpoint: str | None = text(None)
    """The base checkpoint (``--checkpoint``)."""
    domain: str = choice("lightbox", HIL_DOMAINS)
    boxes_file: str | None = text(None)
    """A boxes file for the crops (``--boxes-file``); None: the base model's own boxes."""
    images: int | None = ranged(None, ge=1, le=10**7)
    """How many of the domain's images (a seeded random subset); None: all."""
    steps: int = ranged(1000, ge=1, le=10**7)
    batch_size: int = ranged(4, ge=1)
    save_every: int = ranged(50, ge=1)
    """Steps between the run's ``last.pt`` checkpoints (and at the end)."""
    lr: float = ranged(1e-4, gt=0.0)
    """AdamW's learning rate itself (constant; not scaled with the batch)."""
    seed: int = ranged(0, ge=0, le=2**31 - 1)
    entropy: float = ranged(1.0, ge=0.0)
    ppc: float = ranged(1.0, ge=0.0)
    se2: float = ranged(1.0, ge=0.0)
    anchor: float = ranged(1.0, ge=0.0)
    """Weight of L_anchor: the adapted model's translation outputs held to the frozen base
    model's on the same crops (:mod:`paidvit.adapt.anchor`)."""
    consistency_scale: str = choice("crop", ("crop", "teacher"))
    """The unit of the consistency terms: ``crop`` (the training's crop side) or
    ``teacher`` (the teacher's keypoint spread, under which predicting the target farther
    away lowers nothing; measured in docs/benchmarks.md: it does not stop the depth drift)."""
    consistency_split: bool = True
    """Compare the student's rotation and translation with the teacher's one at a time
    (``loss.consistency_split``): with no supervised term holding the depth, the joint
    form lets a wrong rotation be half-hidden by predicting the target farther away, and
    adaptation drifts the depth out (measured in docs/benchmarks.md)."""
    params: list[str] = texts(lambda: list(ADAPT_PARAMS), "parameter name pattern")
    box_outline: str = choice("ellipse", ("ellipse", "corners"))
    """The target outline the views' crops are drawn around, from the box alone:
    ``ellipse`` (the ellipse inscribed in the box) or ``corners`` (its four corners). Both
    give the box itself for the plain view; for the SE(2) view turned by θ the corners'
    box grows by up to √2 at 45° (a crop too wide for the target, which the training's
    tight mask outline never shows), the ellipse's only as the target's could."""


@dataclass
class Config:
    model: ModelConfig = field(default_factory=ModelConfig)
    data: DataConfig = field(default_factory=DataConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    adapt: AdaptConfig = field(default_factory=AdaptConfig)


# --- loading ------------------------------------------------------------------------

MAX_BASE_DEPTH = 32
"""Longest ``_base_`` chain a config file may have."""

Layer = tuple[str, dict[str, Any]]
"""One source of values: its name (a file, ``--set k=v``) and its nested mapping."""


def _base_path(path: Path, data: dict[str, Any]) -> Path | None:
    """The parent file a config file names with ``_base_`` (relative to the file), or None."""
    base = data.pop("_base_", None)
    if base is None:
        return None
    if not isinstance(base, str) or not base.strip() or "\0" in base:
        raise UserError(f"{path}: _base_ must name a YAML file, got {base!r}")
    target = path.parent / base
    if target.suffix not in (".yaml", ".yml"):
        raise UserError(f"{path}: _base_ {base!r} is not a .yaml file")
    return target


def _read_yaml_chain(path: Path, seen: tuple[Path, ...] = ()) -> list[Layer]:
    """The YAML file and its ``_base_`` ancestors, root first."""
    path = path.resolve()
    if path in seen:
        raise UserError(f"{path}: _base_ cycle")
    if len(seen) >= MAX_BASE_DEPTH:
        raise UserError(f"{path}: _base_ chain longer than {MAX_BASE_DEPTH} files")
    if not path.exists():
        raise UserError(f"config file not found: {path}")
    data = load_yaml(path, "config file") or {}  # bounded alias expansion, regular file
    if not isinstance(data, dict):
        raise UserError(f"{path}: a config file must hold a mapping at the top")
    base = _base_path(path, data)
    chain = _read_yaml_chain(base, (*seen, path)) if base is not None else []
    return [*chain, (str(path), data)]


def _omegaconf_message(exc: OmegaConfBaseException, source: str) -> str:
    key = getattr(exc, "full_key", None) or "?"
    msg = str(exc).splitlines()[0]
    if isinstance(exc, InterpolationResolutionError):
        return f"{source}: config key '{key}': {msg}"
    if "Key" in type(exc).__name__ or "not in" in msg:
        return f"{source}: unknown config key '{key}'"
    return f"{source}: bad value for '{key}': {msg}"


def _sets(layer: dict[str, Any], key: str) -> bool:
    node: Any = layer
    for name in key.split("."):
        if not isinstance(node, dict) or name not in node:
            return False
        node = node[name]
    return True


def _source_of(key: str, layers: list[Layer], default: str) -> str:
    """The last layer that sets ``key`` (where a bad value came from)."""
    return next((src for src, layer in reversed(layers) if _sets(layer, key)), default)


def validate_config(
    cfg: Config, layers: Sequence[Layer] = (), default_source: str = "config"
) -> None:
    """Check every field against its declared range (:mod:`paidvit.config_bounds`), the
    declared orderings, and the switches that need each other.

    Raises :class:`UserError` naming the source (the file or ``--set`` that gave the value)
    and the dotted key.
    """
    layers = list(layers)
    first = next(chain(field_problems(cfg), order_problems(cfg)), None)
    if first is not None:
        key, problem = first
        raise UserError(f"{_source_of(key, layers, default_source)}: config key '{key}' {problem}")
    needs = (
        (cfg.loss.mask > 0 and not cfg.model.mask_head, "loss.mask", "model.mask_head: true"),
        (cfg.loss.entropy > 0 and not cfg.model.mask_head, "loss.entropy",
         "model.mask_head: true"),
        (cfg.loss.illum > 0 and not (cfg.model.illum_head and cfg.model.idtd), "loss.illum",
         "model.illum_head and model.idtd"),
        (cfg.loss.orth > 0 and not cfg.model.idtd, "loss.orth", "model.idtd: true"),
        (cfg.loss.ppc > 0 and not cfg.data.paired_views, "loss.ppc", "data.paired_views: true"),
        (cfg.loss.se2 > 0 and not cfg.data.se2_view, "loss.se2", "data.se2_view: true"),
    )  # fmt: skip
    for broken, key, needed in needs:
        if broken:
            source = _source_of(key, layers, default_source)
            raise UserError(f"{source}: config key '{key}' > 0 needs {needed}")


def _build(layers: list[Layer], default_source: str) -> Config:
    """Schema defaults ← each layer in turn, type-checked, resolved and validated."""
    merged = OmegaConf.structured(Config)
    for source, layer in layers:
        try:
            merged = OmegaConf.merge(merged, layer)
        except OmegaConfBaseException as exc:
            raise UserError(_omegaconf_message(exc, source)) from None
    try:
        cfg: Config = OmegaConf.to_object(merged)  # type: ignore[assignment]
    except OmegaConfBaseException as exc:
        key = getattr(exc, "full_key", None) or "?"
        raise UserError(_omegaconf_message(exc, _source_of(key, layers, default_source))) from None
    validate_config(cfg, layers, default_source)
    return cfg


def _override_layer(item: str) -> Layer:
    """``key=value`` → a nested mapping; a value that is not valid YAML stays a string."""
    if "=" not in item:
        raise UserError(f"--set expects key=value, got {item!r}")
    try:
        layer = OmegaConf.to_container(OmegaConf.from_dotlist([item]))
    except OmegaConfBaseException as exc:
        raise UserError(_omegaconf_message(exc, f"--set {item}")) from None
    except yaml.YAMLError:  # e.g. a path starting with % or @
        key, _, value = item.partition("=")
        layer = value
        for name in reversed(key.split(".")):
            layer = {name: layer}
    return f"--set {item}", layer  # type: ignore[return-value]


def load_config(
    path: str | Path | None = None, overrides: list[str] | tuple[str, ...] = ()
) -> Config:
    """Load a config: schema defaults ← YAML chain ← ``key=value`` overrides.

    Raises :class:`UserError` naming the file (or ``--set``) and dotted key on an unknown
    key, a wrong type, a value outside its declared range or an invalid combination.
    """
    layers = _read_yaml_chain(Path(path)) if path is not None else []
    layers += [_override_layer(item) for item in overrides]
    return _build(layers, str(path) if path is not None else "config")


def config_to_dict(cfg: Config) -> dict[str, Any]:
    """Plain nested dict of a config (for checkpoints and run folders)."""
    return OmegaConf.to_container(OmegaConf.structured(cfg), resolve=True)  # type: ignore[return-value]


def config_from_dict(
    data: dict[str, Any], source: str = "stored config", overrides: Sequence[str] = ()
) -> Config:
    """Inverse of :func:`config_to_dict` (validated like a file; ``source`` names it),
    with ``key=value`` overrides on top."""
    if not isinstance(data, dict):
        raise UserError(f"{source}: the config must be a mapping")
    return _build([(source, data), *map(_override_layer, overrides)], source)


def flatten_tree(tree: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """A nested config mapping (:func:`config_to_dict`) as ``{dotted key: leaf value}``."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten_tree(value, f"{dotted}."))
        else:
            out[dotted] = value
    return out


def config_to_yaml(cfg: Config) -> str:
    return OmegaConf.to_yaml(OmegaConf.structured(cfg))
