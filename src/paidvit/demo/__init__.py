"""The demo and the synthetic lab: the whole job on synthetic data in one command.

``paidvit demo`` (``make demo``) generates a synthetic SPEED+ set, trains the full
PAID-ViT (G3) with a recipe measured to learn inside minutes on a CPU, evaluates it on
validation, lightbox and sunlamp beside chance baselines and writes the HTML report;
``paidvit lab`` (``make lab``) trains on full-SO(3) data for a wall-clock budget,
resumably. On CUDA both run their GPU recipes.

Public API (imported lazily, so that ``paidvit --help`` does not load torch)::

    from paidvit.demo import RunOptions, run_demo, run_lab, format_result
    result = run_demo(RunOptions(out=Path("runs/demo")))
    print(format_result(result))
    chance_baselines(train_crops, test_crops, "lightbox")    # paidvit.demo.baselines

Modules: :mod:`~paidvit.demo.recipes` (recipes and datasets), :mod:`~paidvit.demo.pipeline`
(the phases), :mod:`~paidvit.demo.baselines`, :mod:`~paidvit.demo.evaluate`,
:mod:`~paidvit.demo.summary`, :mod:`~paidvit.demo.runs` (train/resume/reuse),
:mod:`~paidvit.demo.dataset`, :mod:`~paidvit.demo.budget`,
:mod:`~paidvit.demo.calibrate`, :mod:`~paidvit.demo.cli`.
"""

from __future__ import annotations

from ..lazy import lazy_exports

_EXPORTS: dict[str, str] = {
    "RECIPES": "recipes",
    "DatasetSpec": "recipes",
    "Recipe": "recipes",
    "RunOptions": "pipeline",
    "RunResult": "pipeline",
    "run_demo": "pipeline",
    "run_lab": "pipeline",
    "format_result": "summary",
    "chance_baselines": "baselines",
    "crop_targets": "baselines",
    "parse_duration_s": "budget",
}

__all__ = sorted(_EXPORTS)
__getattr__ = lazy_exports(__name__, _EXPORTS)
