"""The two-pass localisation plugged into the evaluation runner as its box source."""

from __future__ import annotations

import numpy as np
import torch

from paidvit.data import open_speedplus
from paidvit.eval.runner import EvalSettings, predict_domain
from paidvit.inference import InputSpec, MaskBoxSource
from paidvit.train.checkpoint import load_model_from_checkpoint


def test_predicted_boxes_in_the_evaluation_runner(tiny_ckpt, speedplus_mini):
    model, cfg, _ = load_model_from_checkpoint(tiny_ckpt)
    root = open_speedplus(speedplus_mini)
    source = MaskBoxSource(model, InputSpec.from_model_config(cfg.model))
    settings = EvalSettings(device=torch.device("cpu"), batch_size=4, progress=False)
    pred = predict_domain(model, cfg, root, "lightbox", settings, source)
    n = len(root.split("lightbox"))
    assert len(pred) == n and source.missed == 0
    # The fixture's mask head marks everything: the predicted box is the whole image, so
    # its IoU with the true box is the true box's share of the image.
    assert pred.box_iou is not None and ((pred.box_iou > 0) & (pred.box_iou < 0.5)).all()
    scores = pred.scores()
    assert np.isfinite(scores.E_t_m).all() and np.isfinite(scores.E_R_deg).all()
