"""The report's example cases: best, median and worst image of a domain, with their maps.

A domain's images are ranked by their official score under the domain's protocol
(:meth:`DomainPredictions.scores`). For each chosen image the model is run once more on
its test crop (the ground-truth-box crop of :func:`paidvit.eval.runner.eval_dataset`) to
read the PAUP attention α and patch log σ², the predicted mask and the Grad-CAM of the
pose output; the overlay uses the full image and the poses of the predictions file.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..config import Config
from ..data import SpeedPlusRoot
from ..geometry import quat_to_rotmat
from ..models import PaidViT, backbone_mean_std
from .figures import PoseOverlay, TokenMaps
from .gradcam import pose_gradcam
from .predictions import DomainPredictions
from .runner import eval_dataset

CASE_KINDS: tuple[str, ...] = ("best", "median", "worst")


@dataclass
class Case:
    """One example image: which domain and rank, its overlay and its token maps."""

    domain: str
    kind: str
    filename: str
    overlay: PoseOverlay
    maps: TokenMaps


def select_cases(pred: DomainPredictions) -> dict[str, int]:
    """Rows of the best, median and worst image by the domain's official score (stable ties)."""
    order = np.argsort(pred.scores().score, kind="stable")
    return {"best": int(order[0]), "median": int(order[len(order) // 2]), "worst": int(order[-1])}


def _rotmat(q_wxyz: np.ndarray) -> np.ndarray:
    return quat_to_rotmat(torch.as_tensor(q_wxyz, dtype=torch.float64)).numpy()


@torch.no_grad()
def _model_maps(model: PaidViT, image: torch.Tensor) -> list[dict[str, np.ndarray | None]]:
    """Per crop of ``image (B, 3, S, S)``: α and log σ² on the patch grid, mask probability."""
    out = model(image, with_mask=True, with_aux=False)
    grid = model.grid_size

    def on_grid(x: torch.Tensor | None, i: int) -> np.ndarray | None:
        return None if x is None else x[i].reshape(grid).float().cpu().numpy()  # (gh, gw)

    masks = None if out.mask_logits is None else torch.sigmoid(out.mask_logits[:, 0]).cpu()
    return [
        {"alpha": on_grid(out.alpha, i), "patch_logvar": on_grid(out.patch_logvar, i),
         "mask": None if masks is None else masks[i].numpy()}
        for i in range(image.shape[0])
    ]  # fmt: skip


def _overlay(pred: DomainPredictions, row: int, kind: str, image: np.ndarray, root) -> PoseOverlay:
    errors = pred.scores()
    return PoseOverlay(
        image=image, K=root.camera.K.numpy(), dist=root.camera.dist.numpy(),
        R_gt=_rotmat(pred.q_gt[row]), t_gt=pred.t_gt[row],
        R_pred=_rotmat(pred.q_pred[row]), t_pred=pred.t_pred[row],
        title=f"{pred.domain} · {kind} · {pred.filenames[row]}",
        E_R_deg=float(errors.E_R_deg[row]), E_t_m=float(errors.E_t_m[row]),
    )  # fmt: skip


def collect_cases(
    model: PaidViT,
    cfg: Config,
    root: SpeedPlusRoot,
    pred: DomainPredictions,
    device: torch.device,
    gradcam: bool = True,
) -> list[Case]:
    """The best, median and worst case of ``pred``'s domain, with overlays and token maps."""
    from ..data.images import read_gray

    records = root.split(pred.domain)
    position = {r.entry: i for i, r in enumerate(records)}
    dataset = eval_dataset(model, cfg, records, root)
    mean, std = backbone_mean_std(cfg.model.backbone)
    chosen = select_cases(pred)
    indices = [position[int(pred.entries[row])] for row in chosen.values()]
    views = [dataset[i]["plain"] for i in indices]
    image = torch.stack([v["image"] for v in views]).to(device)  # (3, 3, S, S)
    was_training = model.training
    model.eval()
    try:
        found = _model_maps(model, image)
        cams = pose_gradcam(model, image) if gradcam else [None] * len(views)
    finally:
        model.train(was_training)
    cases = []
    for (kind, row), index, view, maps, cam in zip(
        chosen.items(), indices, views, found, cams, strict=True
    ):
        token_maps = TokenMaps(
            crop=(view["image"][0].numpy() * std[0] + mean[0]).clip(0.0, 1.0),  # (S, S)
            alpha=maps["alpha"], patch_logvar=maps["patch_logvar"], gradcam=cam,
            mask_pred=maps["mask"],
            mask_true=view["mask"][0].numpy() if bool(view["has_mask"]) else None,
        )  # fmt: skip
        full = read_gray(records[index].image_path).pixels
        overlay = _overlay(pred, row, kind, full, root)
        cases.append(Case(pred.domain, kind, pred.filenames[row], overlay, token_maps))
    return cases
