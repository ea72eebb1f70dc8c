"""Reward-term base class, the ``REWARD_TERMS`` family and the terms' shared helpers.

A reward term is a small ``torch.nn.Module`` whose constructor keyword arguments are its
constants (defaults = the paper's values) and whose ``forward(td)`` maps the step TensorDict
(batch ``[N]``, keys of :mod:`exoplore.rewards.keys`) to a reward ``Tensor[N]``.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase

from exoplore.config import ConfigError
from exoplore.registry import Registry

REWARD_TERMS: Registry[type[RewardTerm]] = Registry("reward")


class RewardTerm(torch.nn.Module):
    """One reward term: ``forward(td) -> Tensor[N]``; ``in_keys`` lists the keys it reads."""

    in_keys: tuple[tuple[str, str], ...] = ()

    def forward(self, td: TensorDictBase) -> torch.Tensor:  # pragma: no cover - abstract
        raise NotImplementedError

    def forward_with_parts(self, td: TensorDictBase) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """The value and any named sub-terms worth logging (a product term's factors)."""
        return self(td), {}


def read(td: TensorDictBase, key: tuple[str, str]) -> torch.Tensor:
    """``td[key]`` with an error that points at the key contract."""
    try:
        return td[key]  # td.get(key) returns None for a missing key in tensordict 0.14
    except KeyError:
        raise KeyError(
            f"reward input {key} missing from the step TensorDict; the env must write it "
            f"(contract: exoplore/rewards/keys.py)"
        ) from None


def check_positive(where: str, **values: float) -> None:
    for key, value in values.items():
        if not value > 0:
            raise ConfigError(f"{where}.{key}={value!r} is not allowed; allowed: > 0")
