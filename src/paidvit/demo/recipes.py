"""The demo and lab recipes: which config, which synthetic data, how long.

A recipe is data, not code: the training config is a YAML file under ``configs/`` (the
G3 family, so every loss term is on), the dataset is a :class:`DatasetSpec` for
:func:`paidvit.synth.generate_dataset`, and the budget is a step count (the demo, so
its result is the same on every machine) or a wall-clock budget (the lab). The numbers
were found by measurement; ``docs/demo.md`` records every experiment behind them.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

from ..errors import UserError

PoseDistribution = Literal["corridor", "uniform"]

CONFIG_DIR = Path(__file__).resolve().parents[3] / "configs"
"""The repository's ``configs/`` folder (the package is installed in editable mode)."""


@dataclass(frozen=True)
class DatasetSpec:
    """A synthetic SPEED+-layout dataset: split sizes, image size, seed and pose sampler.

    Attributes:
        n_train, n_val, n_lightbox, n_sunlamp: images per split.
        size: ``(width, height)`` pixels; the SPEED+ camera is scaled to it.
        seed: the generator seed (the bytes depend only on the spec).
        poses: ``corridor`` (:class:`~paidvit.synth.CorridorPoseSampler`: an attitude cone
            around the solar-panel side facing the camera, limited roll about the line of
            sight, 3–10 m) or ``uniform`` (full SO(3), 2–10 m).
        cone_deg, roll_deg: the corridor's cone half-angle and roll range (±), degrees;
            None keeps the sampler's default (30°, ±180°).
    """

    n_train: int
    n_val: int
    n_lightbox: int
    n_sunlamp: int
    size: tuple[int, int] = (640, 400)
    seed: int = 0
    poses: PoseDistribution = "corridor"
    cone_deg: float | None = None
    roll_deg: float | None = None

    def pose_sampler(self):
        """The :class:`~paidvit.synth.PoseSampler` of ``poses``."""
        from ..synth import CorridorPoseSampler, UniformPoseSampler

        if self.poses == "uniform":
            return UniformPoseSampler()
        limits = {"cone_deg": self.cone_deg, "roll_deg": self.roll_deg}
        return CorridorPoseSampler(**{k: v for k, v in limits.items() if v is not None})

    def describe_poses(self) -> str:
        """One line for the screen and the report."""
        if self.poses == "corridor":
            s = self.pose_sampler()
            near, far = s.distance_m
            return (
                f"approach corridor: attitude within {s.cone_deg:g}° of the nominal "
                f"(solar panels towards the camera), roll ±{s.roll_deg:g}° about the line of "
                f"sight, {near:g}–{far:g} m — NOT full SO(3)"
            )
        s = self.pose_sampler()
        near, far = s.distance_m
        return f"full SO(3) attitudes, {near:g}–{far:g} m"

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["size"] = list(self.size)
        return data


@dataclass(frozen=True)
class Recipe:
    """What ``paidvit demo`` / ``paidvit lab`` run on one kind of device.

    Attributes:
        name: e.g. ``demo-cpu``. config: the YAML file name under ``configs/``.
        dataset: the synthetic data. steps: optimizer steps (None: from the budget).
        budget_s: default wall-clock training budget (lab), seconds.
        overrides: extra ``key=value`` config overrides.
        claim: what a run of this recipe shows (printed and written to the report).
    """

    name: str
    config: str
    dataset: DatasetSpec
    steps: int | None = None
    budget_s: float | None = None
    overrides: tuple[str, ...] = field(default_factory=tuple)
    claim: str = ""

    def config_path(self) -> Path:
        """The recipe's config file; UserError when the repository's configs/ is absent."""
        path = CONFIG_DIR / self.config
        if not path.is_file():
            raise UserError(
                f"{path}: recipe config not found (the demo runs from a source checkout "
                "installed with `pip install -e .`; pass --config FILE otherwise)"
            )
        return path


DEMO_CPU = Recipe(
    name="demo-cpu",
    config="demo_cpu.yaml",
    dataset=DatasetSpec(n_train=3000, n_val=200, n_lightbox=200, n_sunlamp=200, roll_deg=45.0),
    steps=800,
    claim=(
        "the full PAID-ViT objective (G3, every loss term on) learns attitude and position "
        "from pixels within minutes on a CPU, restricted to an approach corridor; it does not "
        "show full-SO(3) accuracy, which needs the lab's budget or a GPU"
    ),
)
DEMO_GPU = Recipe(
    name="demo-gpu",
    config="demo_gpu.yaml",
    dataset=DatasetSpec(n_train=20000, n_val=500, n_lightbox=500, n_sunlamp=500, poses="uniform"),
    steps=6000,
    claim="the full PAID-ViT (G3) on full-SO(3) synthetic data, ~10 minutes on one GPU",
)
LAB_CPU = Recipe(
    name="lab-cpu",
    config="lab_cpu.yaml",
    dataset=DatasetSpec(n_train=20000, n_val=500, n_lightbox=500, n_sunlamp=500, poses="uniform"),
    budget_s=2 * 3600.0,
    claim="the full PAID-ViT (G3) on full-SO(3) synthetic data for a wall-clock budget",
)
LAB_GPU = Recipe(
    name="lab-gpu",
    config="lab_gpu.yaml",
    dataset=DatasetSpec(
        n_train=60000, n_val=1000, n_lightbox=1000, n_sunlamp=1000, poses="uniform"
    ),
    budget_s=1800.0,
    claim="the full PAID-ViT (G3) on full-SO(3) synthetic data for a wall-clock budget",
)

RECIPES: dict[str, Recipe] = {r.name: r for r in (DEMO_CPU, DEMO_GPU, LAB_CPU, LAB_GPU)}


def recipe_for(kind: Literal["demo", "lab"], device_type: str) -> Recipe:
    """The recipe of ``kind`` for a device type (``cuda`` → the GPU recipe, else CPU)."""
    return RECIPES[f"{kind}-{'gpu' if device_type == 'cuda' else 'cpu'}"]
