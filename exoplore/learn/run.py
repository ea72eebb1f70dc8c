"""One training job: build the env and the tracker, train (or resume) in a run dir, export the
generator. ``train.py`` calls :func:`run`; sweeps and tests call it directly."""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import torch
from torchrl.envs import EnvBase

from exoplore.config import TrainConfig, config_dict, require_train_config
from exoplore.learn.resume import ResumePoint, find_resume
from exoplore.learn.trainer import FIND, Trainer
from exoplore.learn.training_env import make_training_env
from exoplore.tracking import Tracker, sweep_group

log = logging.getLogger("exoplore.learn.trainer")  # its lines read as the trainer's, as before


@dataclass(frozen=True)
class TrainResult:
    """What a training job leaves: the exported generator and its last iteration's metrics
    (empty when it had no iteration left to run)."""

    generator: Path
    metrics: dict[str, float]


def run(
    cfg: TrainConfig,
    run_dir: str | Path,
    env_factory: Callable[[TrainConfig], EnvBase] | None = None,
    progress: bool = True,
    resume: ResumePoint | None | object = FIND,
) -> TrainResult:
    """Train (or resume) a generator in ``run_dir`` and export it; returns the export's path and
    the last iteration's metrics.

    ``cfg`` is the typed root config (the app's :func:`exoplore.config.validate`).
    ``env_factory(cfg) -> env`` builds the batched env (default:
    :func:`exoplore.learn.training_env.make_training_env`, a fresh MCN).
    Metrics go to an :class:`exoplore.tracking.Tracker` built from ``cfg.logger``. The resume
    checks (:func:`exoplore.learn.resume.find_resume`) run first, before the env is built,
    unless the caller ran them and passes their ``resume``.
    """
    require_train_config(cfg, "run")
    if env_factory is None:
        env_factory = make_training_env
    run_dir = Path(run_dir)
    if resume is FIND:
        resume = find_resume(cfg, run_dir)
    torch.manual_seed(cfg.seed)  # the env may initialise its MCN when it is built
    env = env_factory(cfg)
    try:
        with Tracker(
            cfg.logger,
            run_dir,
            config=config_dict(cfg),
            run_name=cfg.experiment_name,
            group=sweep_group(),
            resume_step=0 if resume is None else resume.iteration,
        ) as tracker:
            trainer = Trainer(
                cfg, env, run_dir, tracker, progress=progress, resume=resume, env_factory=env_factory
            )
            try:
                metrics = trainer.train()
                path = trainer.export()
            finally:
                trainer.close(close_env=False)
    finally:
        env.close()
    log.info("exported the generator to %s", path)
    return TrainResult(path, metrics)
