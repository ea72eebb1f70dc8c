"""Library side of the root Hydra apps: what ``train.py`` & co. call after composing a config."""

from __future__ import annotations

import logging
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from exoplore.config import ConfigError, validate

log = logging.getLogger(__name__)


def load_components() -> None:
    """Import the component families so their registries and config validators are filled."""
    import exoplore.mee  # noqa: F401
    import exoplore.pathology  # noqa: F401
    import exoplore.rewards  # noqa: F401


def prepare(cfg: DictConfig) -> None:
    """Validate ``cfg`` (every range, every registry name) and set the process-wide threads.

    Raises :class:`ConfigError`; the apps print it as one line (exoplore/cli.py).
    """
    import torch

    load_components()
    validate(cfg)
    torch.set_num_threads(cfg.torch_threads)


def looks_like_path(value: str) -> bool:
    """A value meant as a path (``/x``, ``./x``, ``~/x``, ``a/b``): bare words are the trainer's keywords."""
    return "/" in value or value.startswith((".", "~"))


def check_resume(cfg: DictConfig) -> None:
    """``resume=PATH`` names a checkpoint file, a folder of them or a run dir: checked before the
    env is built (the trainer would fail only after building it). Whether the checkpoints are
    valid is the trainer's check."""
    resume = cfg.get("resume")
    if not resume or not looks_like_path(str(resume)):
        return
    from exoplore.learn.checkpoint import list_checkpoints

    path = Path(str(resume)).expanduser()
    allowed = "a checkpoint file, a folder of ckpt_<step>.pt files or a run dir holding one"
    if not path.exists():
        raise ConfigError(f"resume={str(resume)!r} does not exist; allowed: {allowed}")
    folders = [path, *(p for p in path.iterdir() if p.is_dir())] if path.is_dir() else []
    if path.is_dir() and not any(list_checkpoints(f) for f in folders):  # a run dir: <run>/checkpoints/
        raise ConfigError(f"resume={str(resume)!r} holds no ckpt_<step>.pt file; allowed: {allowed}")


def validate_train(cfg: DictConfig) -> None:
    """Everything ``train.py`` checks before any work (also run by :func:`exoplore.cli.launch`)."""
    prepare(cfg)
    check_resume(cfg)


def run_dir() -> Path:
    """This Hydra job's output directory."""
    from hydra.core.hydra_config import HydraConfig

    return Path(HydraConfig.get().runtime.output_dir)


def run_train(cfg: DictConfig) -> Path:
    """Train (or resume) a gait data generator in the Hydra run dir; returns its export."""
    from exoplore.cli import run_checked

    return run_checked(lambda: validate_train(cfg), lambda _: _train(cfg))


def _train(cfg: DictConfig) -> Path:
    from exoplore.envs import make_env
    from exoplore.learn.resume import find_resume
    from exoplore.learn.trainer import run

    resume = find_resume(cfg, run_dir())  # a refused resume is one line, before the config dump
    log.info("composed config:\n%s", OmegaConf.to_yaml(cfg, resolve=True))
    return run(cfg, run_dir(), make_env, resume=resume)
