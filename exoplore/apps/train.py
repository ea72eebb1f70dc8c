"""``train.py``: train (or resume) a gait data generator in the Hydra run dir.

The schema is :class:`exoplore.config.TrainConfig` (``train_schema``): the library below the apps
reads the same typed groups, so it lives in exoplore/config.py. The run dir has one writer at
a time (exoplore/apps/runlock.py).
"""

from __future__ import annotations

import logging
from pathlib import Path

from omegaconf import DictConfig

from exoplore.apps.common import prepare, run_dir
from exoplore.apps.runlock import run_dir_lock
from exoplore.config import ConfigError, TrainConfig, check_batch, config_yaml

log = logging.getLogger(__name__)


def looks_like_path(value: str) -> bool:
    """A value meant as a path (``/x``, ``./x``, ``~/x``, ``a/b``): bare words are the trainer's keywords."""
    return "/" in value or value.startswith((".", "~"))


def check_resume(cfg: TrainConfig) -> None:
    """``resume=PATH`` names a checkpoint file, a folder of them or a run dir: checked before the
    env is built (the trainer would fail only after building it). Whether the checkpoints are
    valid is the trainer's check."""
    if cfg.resume and looks_like_path(cfg.resume):
        check_checkpoint_path("resume", cfg.resume)


def check_checkpoint_path(key: str, value: str) -> Path:
    """``value`` names a checkpoint file or a folder holding ckpt_<step>.pt files (itself or a
    sub-folder: a run dir's checkpoints/); a ConfigError naming ``key`` otherwise."""
    from exoplore.learn.checkpoint import list_checkpoints

    path = Path(value).expanduser()
    allowed = "a checkpoint file, a folder of ckpt_<step>.pt files or a run dir holding one"
    if not path.exists():
        raise ConfigError(f"{key}={value!r} does not exist; allowed: {allowed}")
    if not path.is_file() and not path.is_dir():
        raise ConfigError(f"{key}={value!r} is not a regular file or a directory; allowed: {allowed}")
    folders = [path, *(p for p in path.iterdir() if p.is_dir())] if path.is_dir() else []
    if path.is_dir() and not any(list_checkpoints(f) for f in folders):  # a run dir: <run>/checkpoints/
        raise ConfigError(f"{key}={value!r} holds no ckpt_<step>.pt file; allowed: {allowed}")
    return path


def check_init_from(cfg: TrainConfig) -> None:
    """``init_from=PATH``: a checkpoint the networks can come from, read now (the trainer would
    read it only after building the env and logging the config)."""
    if not cfg.init_from:
        return
    from exoplore.learn.resume import find_init

    check_checkpoint_path("init_from", cfg.init_from)
    find_init(cfg.init_from)  # a checkpoint that does not load: ConfigError naming init_from


def validate_train(cfg: DictConfig) -> TrainConfig:
    """Everything ``train.py`` checks before any work (before Hydra runs and in the task:
    :func:`exoplore.apps.cli.task`); returns the typed config, the one conversion of the
    composed config the library takes."""
    typed = prepare(cfg)
    check_batch(typed)
    check_resume(typed)
    check_init_from(typed)
    return typed


def work(_: DictConfig, cfg: TrainConfig) -> dict[str, float | str]:
    """The ``train.py`` task's work on the checked config (:func:`validate_train`): training;
    returns the last iteration's metrics and the exported generator's path (``generator``),
    what a sweeper reads of a job."""
    from exoplore.learn.resume import find_resume
    from exoplore.learn.run import run as train

    with run_dir_lock(run_dir()):  # one writer: before resume=fresh deletes or a resume reads
        resume = find_resume(cfg, run_dir())  # a refused resume is one line, before the config dump
        log.info("composed config:\n%s", config_yaml(cfg))
        result = train(cfg, run_dir(), resume=resume)
        return {**result.metrics, "generator": str(result.generator)}
