"""The training env: the gait env of a config with a fresh MCN from its ``mcn`` group."""

from __future__ import annotations

import functools
from typing import Any

from exoplore.config import train_config
from exoplore.envs import GaitEnv, make_env
from exoplore.learn.mcn import make_mcn


def make_training_env(cfg: Any, **kwargs: Any) -> GaitEnv:
    """``make_env`` on the typed ``cfg`` (a composed config is converted once) with an untrained
    MCN of ``cfg.mcn``'s widths."""
    typed = train_config(cfg)
    return make_env(typed, mcn=functools.partial(make_mcn, typed.mcn), **kwargs)
