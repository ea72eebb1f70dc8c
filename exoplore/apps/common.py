"""What every app shares: the component registries, start-up validation, the run dir, the tracker."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from exoplore.config import TrainConfig, validate
from exoplore.tracking import Tracker, sweep_group


def load_components() -> None:
    """Import the component families so their registries and config validators are filled."""
    import exoplore.mee  # noqa: F401
    import exoplore.pathology  # noqa: F401
    import exoplore.rewards  # noqa: F401


def prepare(cfg: DictConfig) -> TrainConfig:
    """Validate ``cfg`` (every range, every registry name), set the process-wide threads and
    return the typed config (:class:`~exoplore.config.TrainConfig`), the one conversion of the
    composed config that the library below takes.

    Raises :class:`~exoplore.config.ConfigError`; the apps print it as one line (exoplore/apps/cli.py).
    """
    import torch

    load_components()
    typed = validate(cfg)
    torch.set_num_threads(typed.torch_threads)
    return typed


def run_dir() -> Path:
    """This Hydra job's output directory."""
    return Path(HydraConfig.get().runtime.output_dir)


def track(cfg: DictConfig, out: Path, job_type: str, metrics: Mapping[str, Any]) -> None:
    """Log an app's result once (step 0, keys ``<job_type>/<name>``; None values left out) to the
    configured tracker (``logger`` group)."""
    with Tracker(
        cfg.logger, out, config=cfg, run_name=job_type, group=sweep_group(), job_type=job_type
    ) as tr:
        tr.log({f"{job_type}/{k}": v for k, v in metrics.items() if v is not None}, step=0)
