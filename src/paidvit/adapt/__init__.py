"""``paidvit adapt``: label-free refinement of a trained model on a target domain.

On the unlabelled images of one domain (lightbox or sunlamp; the label file is never
opened), cropped around the base model's own two-pass boxes (or a boxes file), update a
small named set of parameters (the normalisation affines by default) by minimising the
mask head's per-pixel entropy plus the PPC and SE(2) consistency between views of the
same crop (docs/adaptation.md). The result is a normal checkpoint with an ``adapted``
record (:mod:`.run`).

* :func:`adapt` / :class:`AdaptRequest` — one run (:mod:`.run`);
* :func:`select_parameters`, :func:`adapt_loss_config` — what is updated, what is
  minimised (:mod:`.params`);
* :func:`adapt_dataset`, :class:`BoxOutlineSource` — the unlabelled views (:mod:`.data`);
* :func:`adapted_summary`, :func:`describe_adapted` — the record for tables and reports.

Names are imported lazily, so ``paidvit --help`` does not pay for torch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..lazy import lazy_exports

_EXPORTS: dict[str, str] = {
    "BoxOutlineSource": "data",
    "adapt_dataset": "data",
    "image_subset": "data",
    "step_keys": "data",
    "adapt_loss_config": "params",
    "select_parameters": "params",
    "adapted_summary": "record",
    "describe_adapted": "record",
    "AdaptRequest": "run",
    "AdaptResult": "run",
    "adapt": "run",
}
__all__ = [
    "AdaptRequest", "AdaptResult", "BoxOutlineSource", "adapt", "adapt_dataset",
    "adapt_loss_config", "adapted_summary", "describe_adapted", "image_subset",
    "select_parameters", "step_keys",
]  # fmt: skip

if TYPE_CHECKING:  # static names for IDEs and type checkers
    from .data import BoxOutlineSource, adapt_dataset, image_subset, step_keys
    from .params import adapt_loss_config, select_parameters
    from .record import adapted_summary, describe_adapted
    from .run import AdaptRequest, AdaptResult, adapt


__getattr__ = lazy_exports(__name__, _EXPORTS)
