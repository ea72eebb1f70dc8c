"""The training env: the gait env of a config with a fresh MCN from its ``mcn`` group."""

from __future__ import annotations

import functools
from typing import Any

from omegaconf import DictConfig, OmegaConf

from exoplore.config import MCNConfig
from exoplore.envs import GaitEnv, make_env
from exoplore.learn.mcn import make_mcn


def make_training_env(cfg: Any, **kwargs: Any) -> GaitEnv:
    """``make_env(cfg, **kwargs)`` with an untrained MCN of ``cfg.mcn``'s widths (schema
    defaults when the config has no ``mcn`` group)."""
    node = cfg.get("mcn") if isinstance(cfg, (dict, DictConfig)) else getattr(cfg, "mcn", None)
    if isinstance(node, DictConfig):
        node = OmegaConf.to_container(node, resolve=True)
    mcn_cfg = node if isinstance(node, MCNConfig) else MCNConfig(**dict(node or {}))
    return make_env(cfg, mcn=functools.partial(make_mcn, mcn_cfg), **kwargs)
