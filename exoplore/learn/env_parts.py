"""The optional parts of a training env that the trainer drives, found once.

The trainer needs of its env only TorchRL's ``EnvBase`` contract (batch ``[N]``, the step keys in
``exoplore.envs``). The gait env has more, each used when present: its MCN and the IMR groups
(regressed on the batch's tuples), the upper-body action mask (PoseNet's smaller noise there),
the reward composer and the gait-spread hook (the curriculum), and a simulation with per-episode
samplers and the root assist. Each part is a small Protocol; a stub env has none of them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import torch
from torchrl.envs import TransformedEnv

from exoplore.learn.episodes import EPISODE_SAMPLERS  # the simulation's per-episode samplers


@runtime_checkable
class MuscleDriven(Protocol):
    mcn: torch.nn.Module  # the env's MCN, trained in place on the batch's tuples


@runtime_checkable
class MuscleGrouped(Protocol):
    muscle_groups: Sequence[Sequence[int]]  # the muscle indices of each IMR group


@runtime_checkable
class UpperBodyMasked(Protocol):
    upper_body_action_mask: torch.Tensor  # bool [act_dim]: the dims with PoseNet's smaller noise


@runtime_checkable
class RewardScheduled(Protocol):
    """An env whose reward weights the curriculum ramps by iteration."""

    reward_composer: Any  # exoplore.rewards.RewardComposer: set_iteration(it), weights


@runtime_checkable
class GaitSpreadable(Protocol):
    """An env whose gait-parameter spread the curriculum widens (0: at the range means, 1: uniform)."""

    def set_gait_param_spread(self, frac: float) -> None: ...


@runtime_checkable
class Simulated(Protocol):
    """An env over a gait simulation: ``sim.params`` holds the per-episode samplers, ``sim.assist``
    the root assist (a test's stand-in simulation may hold only some of them)."""

    sim: Any


@dataclass(frozen=True)
class EnvParts:
    """What :class:`exoplore.learn.trainer.Trainer` drives of an env; None where it has no such part."""

    mcn: torch.nn.Module | None = None
    muscle_groups: Sequence[Sequence[int]] = ()
    upper_body_mask: torch.Tensor | None = None
    samplers: dict[str, Any] | None = None  # name -> sampler or None, one entry per EPISODE_SAMPLERS
    root_assist: Any = None

    @classmethod
    def of(cls, env: Any) -> EnvParts:
        """The parts of ``env`` (or of the env a transformed env wraps)."""
        env = env.base_env if isinstance(env, TransformedEnv) else env
        sim = env.sim if isinstance(env, Simulated) else None
        params = getattr(sim, "params", None)
        return cls(
            mcn=env.mcn if isinstance(env, MuscleDriven) else None,
            muscle_groups=env.muscle_groups if isinstance(env, MuscleGrouped) else (),
            upper_body_mask=env.upper_body_action_mask if isinstance(env, UpperBodyMasked) else None,
            samplers={name: getattr(params, name, None) for name in EPISODE_SAMPLERS},
            root_assist=getattr(sim, "assist", None),
        )
