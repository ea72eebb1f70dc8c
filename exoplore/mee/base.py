"""Metabolic-model interface and the ``METABOLIC_MODELS`` family.

A model is built with a :class:`~exoplore.sim.muscle_geometry.MuscleTable` (``muscles=``) plus its
constants, and called on a batch of muscle states, a dict or TensorDict of ``[N, M]`` float
tensors keyed by the names below; it returns the whole-body rate ``[N]`` (``per_muscle``
gives ``[N, M]``). The env averages the rate over a control step into
``("info", "mee_rate")`` (:mod:`exoplore.rewards.keys`).
"""

from __future__ import annotations

from collections.abc import Mapping

import torch

from exoplore.config import ConfigError
from exoplore.registry import Registry
from exoplore.sim.muscle_geometry import MuscleTable

METABOLIC_MODELS: Registry[type[MetabolicModel]] = Registry("metabolic model")

# Muscle-state keys, each [N, M] float32 (M = muscles in table order).
ACTIVATION = "activation"  # a in [0, 1]
EXCITATION = "excitation"  # u in [0, 1]; equal to activation when activation dynamics are off
FIBER_LENGTH = "fiber_length"  # m (actuator_length - tendon slack length)
FIBER_VELOCITY = "fiber_velocity"  # m/s, shortening negative
ACTIVE_FORCE = "active_force"  # N, contractile-element force (>= 0)
PASSIVE_FORCE = "passive_force"  # N, parallel-elastic force (>= 0)
STATE_KEYS = (ACTIVATION, EXCITATION, FIBER_LENGTH, FIBER_VELOCITY, ACTIVE_FORCE, PASSIVE_FORCE)


class MetabolicModel(torch.nn.Module):
    """Base: holds the muscle table as buffers; subclasses implement ``per_muscle``."""

    in_keys: tuple[str, ...] = ()
    physical: bool = True  # the rate is in W (so a CoT per kg is in J/kg/m); False: the model's own units

    def __init__(self, muscles: MuscleTable) -> None:
        super().__init__()
        if not isinstance(muscles, MuscleTable):
            raise TypeError(f"muscles must be a MuscleTable, got {type(muscles).__name__}")
        # float32 copies, moved with the module; models cast them to the state's dtype
        for key in ("f_max", "l0", "mass", "slow_twitch", "vmax", "fl_lmin", "fl_lmax"):
            value = torch.tensor(getattr(muscles, key), dtype=torch.float32)
            self.register_buffer(key, value, persistent=False)
        self.muscle_names = muscles.names

    def per_muscle(self, state: Mapping[str, torch.Tensor]) -> torch.Tensor:  # pragma: no cover
        raise NotImplementedError

    def forward(self, state: Mapping[str, torch.Tensor]) -> torch.Tensor:
        return self.per_muscle(state).sum(dim=-1)

    def read(self, state: Mapping[str, torch.Tensor], key: str) -> torch.Tensor:
        try:
            return state[key]
        except KeyError:
            raise KeyError(
                f"{type(self).__name__} needs muscle state '{key}' "
                f"(needs: {', '.join(self.in_keys)}; see exoplore/mee/base.py)"
            ) from None


def cot_unit(name: str) -> str:
    """The unit of a CoT per kg from the registered model ``name``."""
    return "J/kg/m" if METABOLIC_MODELS.get(name).physical else f"{name} units/kg/m"


def check_nonneg(where: str, **values: float) -> None:
    for key, value in values.items():
        if not (isinstance(value, (int, float)) and value >= 0):
            raise ConfigError(f"{where}.{key}={value!r} is not allowed; allowed: a number >= 0")
