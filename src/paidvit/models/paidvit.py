"""The PAID-ViT model: one class whose variants (G0–G3, T0-s/T1-raw-z/T3-s+l) are config switches.

Pipeline (docs/conventions.md §6): crop ``(B, 3, H, W)`` → timm ViT → tokens
``(B, 1+N, C)`` (CLS first) → IDTD streams ``S = MLP_s``, ``l = MLP_l`` → PAUP pooling
of the chosen token source → ``z_pose`` → pose head ``(B, 9) = [Ux, Uy, Uz, r6d]`` →
:func:`output_to_pose`.
A part that is switched off is ``None``, never a different class:

* ``idtd: false`` → no streams; the pose reads the raw tokens (``token_source: T1-raw-z``).
* ``paup: false`` → ``z_pose`` is the CLS descriptor of the token source ``(B, C)``
  (G0/G1: the raw CLS token, FastPose-style); with PAUP it is
  ``concat(cls, PAUP(cls, patches))`` ``(B, 2C)``.
* token source (with IDTD): ``T0-s`` the structure stream ``S``; ``T1-raw-z`` the raw
  backbone tokens; ``T3-s+l`` the token-wise sum ``S + l`` of both streams.

In eval mode the forward computes only the backbone, the streams the pose needs, PAUP
and the pose head; the mask head runs when asked (``with_mask``), the illumination head
and the stream tokens for L_orth when ``with_aux`` (both default to ``self.training``).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from ..config import ModelConfig
from ..errors import UserError
from ..geometry import RotationTarget, recover_pose
from .backbone import VitBackbone
from .heads import POSE_DIM, IllumHead, MaskHead, PoseHead
from .idtd import PAUP, StochasticPatchMasking, TokenStreams


@dataclass
class PaidVitOutput:
    """What :meth:`PaidViT.forward` returns, the same type in train and eval.

    Attributes:
        pose: ``(B, 9)`` ``[Ux, Uy, Uz, r6d(6)]`` crop-relative targets (docs/conventions.md §5).
        z_pose: ``(B, D)`` the pose descriptor (D = C without PAUP, 2C with it).
        pose_logvar: ``(B, 9)`` predicted log-variances of ``pose`` (``nll: true``) or None.
        alpha: ``(B, N)`` PAUP weights actually used (after SPM in training) or None.
        patch_logvar: ``(B, N)`` predicted patch log σ² (before SPM) or None.
        mask_logits: ``(n, 1, 4gh, 4gw)`` coarse mask logits, or None when not computed.
        illum: ``(n, K)`` illumination predictions ``Φ_illum(l_cls)`` or None.
        tokens_s, tokens_l: ``(n, 1+N, C)`` structure / illumination streams (CLS first),
            returned with ``with_aux`` for L_orth, else None.

    ``n`` is B unless the forward was asked for ``aux_count`` (then the first n images).
    """

    pose: Tensor
    z_pose: Tensor
    pose_logvar: Tensor | None = None
    alpha: Tensor | None = None
    patch_logvar: Tensor | None = None
    mask_logits: Tensor | None = None
    illum: Tensor | None = None
    tokens_s: Tensor | None = None
    tokens_l: Tensor | None = None

    @property
    def U(self) -> Tensor:
        """``(B, 3)`` ``(Ux, Uy, Uz)``."""
        return self.pose[:, :3]

    @property
    def r6d(self) -> Tensor:
        """``(B, 6)`` the 6D rotation (first two columns, unnormalised)."""
        return self.pose[:, 3:POSE_DIM]


def output_to_pose(
    pose: Tensor,
    K: Tensor,
    dist: Tensor | None,
    crop: Tensor,
    rotation_target: RotationTarget = "apparent",
    depth_ref_m: float = 1.0,
) -> tuple[Tensor, Tensor]:
    """Pose-head output ``(B, 9)`` → ``(R_cam_obj (B, 3, 3), t_cam_obj (B, 3) metres)``.

    The parameter-free recovery :func:`paidvit.geometry.recover_pose` (Gram–Schmidt, no
    SVD): the same function in the losses, evaluation and the exported graph.
    ``K (B, 3, 3)``, ``dist (B, 5)`` or None, ``crop (B, 3)`` = (cx, cy, s) full-image pixels.
    """
    return recover_pose(
        pose[..., :3], pose[..., 3:POSE_DIM], K, dist, crop, depth_ref_m, rotation_target
    )


def check_model_config(cfg: ModelConfig, num_illum_targets: int) -> None:
    """Raise :class:`UserError` naming the key when the switches contradict each other."""
    if not cfg.idtd and cfg.token_source != "T1-raw-z":
        raise UserError(
            f"config key 'model.token_source' is {cfg.token_source!r} but model.idtd is false: "
            "without IDTD the pose reads the raw tokens, set it to 'T1-raw-z'"
        )
    if cfg.spm.p > 0 and not cfg.paup:
        raise UserError("config key 'model.spm.p' > 0 needs model.paup: true (SPM acts on PAUP)")
    if cfg.illum_head and not cfg.idtd:
        raise UserError("config key 'model.illum_head' needs model.idtd: true (it reads l_cls)")
    if cfg.illum_head and num_illum_targets < 1:
        raise UserError("model.illum_head is on but the data provide no illumination targets")


class PaidViT(nn.Module):
    """PAID-ViT; build it with :func:`build_model`.

    Attributes:
        img_size: input side H = W. grid_size: ``(gh, gw)`` patch grid, N = gh·gw.
        patch_size: effective stride in input pixels. mask_size: ``(4gh, 4gw)``.
        token_source, rotation_target, depth_ref_m: from the config.
    """

    def __init__(self, cfg: ModelConfig, num_illum_targets: int = 0) -> None:
        super().__init__()
        check_model_config(cfg, num_illum_targets)
        self.token_source = cfg.token_source
        self.rotation_target: RotationTarget = cfg.rotation_target  # type: ignore[assignment]
        self.depth_ref_m = cfg.depth_ref_m
        self.backbone = VitBackbone(cfg.backbone)
        C = self.backbone.embed_dim
        self.streams = TokenStreams(C, cfg.idtd_hidden_ratio) if cfg.idtd else None
        spm = StochasticPatchMasking(cfg.spm.p, cfg.spm.beta) if cfg.spm.p > 0 else None
        self.paup = PAUP(C, spm) if cfg.paup else None
        head = cfg.pose_head
        in_dim = 2 * C if cfg.paup else C
        self.pose_head = PoseHead(in_dim, head.hidden_dim, head.blocks, head.dropout, cfg.nll)
        self.mask_head = MaskHead(C, cfg.mask_channels, self.grid_size) if cfg.mask_head else None
        self.illum_head = IllumHead(C, num_illum_targets) if cfg.illum_head else None
        self.num_illum_targets = num_illum_targets if cfg.illum_head else 0

    @property
    def img_size(self) -> int:
        return self.backbone.img_size

    @property
    def grid_size(self) -> tuple[int, int]:
        return self.backbone.grid_size

    @property
    def patch_size(self) -> int:
        return self.backbone.patch_size

    @property
    def mask_size(self) -> tuple[int, int]:
        return (4 * self.grid_size[0], 4 * self.grid_size[1])

    def _streams(self, tokens: Tensor, aux: int) -> tuple[Tensor | None, Tensor | None]:
        """The IDTD streams ``(S, l)`` this call needs, None otherwise.

        A stream the pose reads is computed on all B images ``(B, 1+N, C)``; one needed
        only for the auxiliary outputs on the first ``aux`` images ``(aux, 1+N, C)``.
        """
        if self.streams is None:
            return None, None
        S = l = None
        if self.token_source != "T1-raw-z":
            S = self.streams.structure(tokens)
        elif aux:
            S = self.streams.structure(tokens[:aux])
        if self.token_source == "T3-s+l":
            l = self.streams.illumination(tokens)
        elif aux:
            l = self.streams.illumination(tokens[:aux])
        return S, l

    def _source(self, tokens: Tensor, S: Tensor | None, l: Tensor | None) -> Tensor:
        """The pose token source ``(B, 1+N, C)``."""
        if self.token_source == "T0-s" and S is not None:
            return S
        if self.token_source == "T3-s+l" and S is not None and l is not None:
            return S + l
        return tokens

    def forward(
        self,
        image: Tensor,
        with_mask: bool | None = None,
        with_aux: bool | None = None,
        aux_count: int | None = None,
    ) -> PaidVitOutput:
        """``image (B, 3, H, W)`` normalised crops → :class:`PaidVitOutput`.

        ``with_mask`` / ``with_aux`` (default: ``self.training``) ask for the mask head and
        for the illumination head plus stream tokens; the pose never depends on them.
        ``aux_count`` computes those on the first ``aux_count`` images only (default all
        B), e.g. on the plain view of a batch of concatenated views.
        """
        B = image.shape[0]
        with_mask = self.training if with_mask is None else with_mask
        with_aux = self.training if with_aux is None else with_aux
        n = B if aux_count is None else min(aux_count, B)
        tokens = self.backbone.forward_tokens(image)  # (B, 1+N, C)
        S, l = self._streams(tokens, n if with_aux else 0)
        source = self._source(tokens, S, l)  # (B, 1+N, C)
        alpha = patch_logvar = None
        z_pose = source[:, 0]  # (B, C)
        if self.paup is not None:
            pooled, alpha, patch_logvar = self.paup(source[:, 0], source[:, 1:])
            z_pose = torch.cat((z_pose, pooled), dim=-1)  # (B, 2C)
        pose, pose_logvar = self.pose_head(z_pose)
        out = PaidVitOutput(pose, z_pose, pose_logvar, alpha, patch_logvar)
        if with_mask and self.mask_head is not None:
            out.mask_logits = self.mask_head(tokens[:n, 1:])  # (n, 1, 4gh, 4gw)
        if with_aux and S is not None and l is not None:
            out.tokens_s, out.tokens_l = S[:n], l[:n]
            out.illum = None if self.illum_head is None else self.illum_head(l[:n, 0])
        return out

    def recover(
        self, pose: Tensor, K: Tensor, dist: Tensor | None, crop: Tensor
    ) -> tuple[Tensor, Tensor]:
        """:func:`output_to_pose` with this model's rotation target and depth reference."""
        return output_to_pose(pose, K, dist, crop, self.rotation_target, self.depth_ref_m)


def build_model(model_cfg: ModelConfig, num_illum_targets: int = 0) -> PaidViT:
    """The PAID-ViT described by ``model_cfg`` (``num_illum_targets`` = K of L_illum)."""
    return PaidViT(model_cfg, num_illum_targets)
