"""Typed schemas of ``optimize.py`` and ``study.py`` (stored as ``optimize_schema`` / ``study_schema``).

Why: untyped, ``surrogate.epochs=abc`` composed fine and failed deep inside the fit. First in
each primary config's defaults list, the schema makes Hydra refuse an unknown key or a wrong
type at composition, naming the key; ranges of the fit settings are checked by
:class:`~exoplore.optimize.surrogate.FitConfig` (``check_settings``), the others in
``__post_init__`` here, all before any work. Defaults are the paper's (as in conf/*.yaml).
Free-form nodes: ``surrogate_loss`` and ``optimizer`` (registered components with their own
keyword arguments, checked by building them) and ``speeds`` (a list or ``{start, stop, num}``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING

from exoplore.config import check, check_seed


@dataclass
class SurrogateSchema:
    """The surrogate's architecture and fit settings (exoplore/optimize/surrogate.py)."""

    hidden: list[int] = field(default_factory=lambda: [256, 256])
    activations: list[str] = field(default_factory=lambda: ["gelu", "tanh"])
    epochs: int = 10_000
    lr_init: float = 0.1
    lr_end: float = 5e-4
    schedule: str = "exponential"
    batch_size: int | None = None
    val_fraction: float = 0.1
    patience: int | None = 2000
    eval_every: int = 10
    lambda_grad: float = 5e-2
    lambda_l1: float = 5e-4
    lambda_l2: float = 5e-4
    seed: int = 0
    device: str = "auto"


@dataclass
class SyntheticSchema:
    """The stand-in landscape of ``dataset.path=synthetic``."""

    n_samples: int = 20000
    seed: int = 42
    noise: float = 0.02
    outlier_fraction: float = 0.02
    nan_fraction: float = 0.01

    def __post_init__(self) -> None:
        check(self.n_samples >= 1, "dataset.synthetic.n_samples", self.n_samples, "an integer >= 1")
        check_seed("dataset.synthetic.seed", self.seed)
        for key in ("noise", "outlier_fraction", "nan_fraction"):
            value = getattr(self, key)
            check(value >= 0 and (key == "noise" or value < 1), f"dataset.synthetic.{key}", value,
                  ">= 0" if key == "noise" else "[0, 1)")


@dataclass
class DatasetSchema:
    path: str = MISSING  # a dataset dir written by sample.py, or "synthetic"
    synthetic: SyntheticSchema = field(default_factory=SyntheticSchema)


@dataclass
class FigureSchema:
    speed: float = 1.0
    speed_tol: float = 0.05
    lambda_grads: list[float] = field(default_factory=lambda: [0.1, 0.01])
    grid: int = 41

    def __post_init__(self) -> None:
        check(self.speed > 0, "figure.speed", self.speed, "> 0 m/s")
        check(self.speed_tol > 0, "figure.speed_tol", self.speed_tol, "> 0 m/s")
        check(all(v >= 0 for v in self.lambda_grads), "figure.lambda_grads", self.lambda_grads, "values >= 0")
        check(self.grid >= 2, "figure.grid", self.grid, "an integer >= 2")


@dataclass
class CommonSchema:
    """Keys optimize.py and study.py share."""

    surrogate_loss: Any = None  # the surrogate_loss group (a registered loss)
    surrogate: SurrogateSchema = field(default_factory=SurrogateSchema)
    optimizer: Any = field(default_factory=lambda: {"name": "slsqp", "n_starts": 8})
    gait: str = "free"
    lambda_1: float = 0.01
    lambda_2: float = 0.05
    seed: int = 0
    torch_threads: int = 1

    def __post_init__(self) -> None:
        check_seed("seed", self.seed)  # first: surrogate.seed and optimizer.seed default to ${seed}
        check_seed("surrogate.seed", self.surrogate.seed)
        if isinstance(self.optimizer, dict) and "seed" in self.optimizer:
            check_seed("optimizer.seed", self.optimizer["seed"])
        check(self.torch_threads >= 1, "torch_threads", self.torch_threads, "an integer >= 1")


@dataclass
class OptimizeAppConfig(CommonSchema):
    """Root of ``conf/optimize.yaml``."""

    dataset: DatasetSchema = field(default_factory=DatasetSchema)
    speeds: Any = field(default_factory=lambda: {"start": 0.6, "stop": 1.5, "num": 16})
    conditions: dict[str, float] = field(default_factory=dict)
    figure: FigureSchema = field(default_factory=FigureSchema)


@dataclass
class StudyAppConfig(CommonSchema):
    """Root of ``conf/study.yaml``."""

    datasets: Any = MISSING  # {preset: [dataset dir per seed, ...]}
    speeds_kmh: list[float] = field(default_factory=lambda: [2.0, 2.5, 3.0, 3.5])
    n_severities: int = 8
    severity_axis: str = "deviation"
    neutral: dict[str, float] = field(default_factory=dict)


def register_schemas() -> None:
    store = ConfigStore.instance()
    store.store(name="optimize_schema", node=OptimizeAppConfig)
    store.store(name="study_schema", node=StudyAppConfig)


register_schemas()
