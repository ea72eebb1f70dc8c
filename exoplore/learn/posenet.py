"""PoseNet actor-critic: observation normaliser, Gaussian policy with a fixed std, value MLP.

docs/method.md sec. 9: actor 3x512 ReLU -> mean of the residual action, log std fixed (not learned)
at 1.0, 0.5 on the upper-body dims (impl); critic 3x512 ReLU. The action is unbounded (the env
scales and clips it), so the distribution is a plain diagonal Normal, not a TanhNormal.

Observation normalisation sits inside the networks (one :class:`ObservationNormalizer` shared by
actor and critic) rather than in the env as TorchRL's ``VecNormV2`` transform: ``VecNormV2``
updates its statistics inside every ``env.step``/``reset``, so they drift during a collection and
a resumed run would see different statistics than an uninterrupted one. Here the statistics are
frozen while one batch is collected and trained on (log-probs of the batch stay consistent) and
are updated once per iteration from the batch's raw observations by the trainer; they are
buffers, so they travel in ``state_dict`` (checkpoints) and in the exported generator.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import torch
from tensordict.nn import InteractionType, TensorDictModule
from torch import nn
from torchrl.modules import MLP, IndependentNormal, ProbabilisticActor, RunningValueNorm, ValueOperator

from exoplore.config import PPOConfig

OBS_CLIP = 10.0  # normalised observations are clipped to +-10 std (as RLlib's MeanStdFilter)
LAST_LAYER_GAIN = 0.01  # a near-zero initial residual: the first policy walks the reference pose


class ObservationNormalizer(nn.Module):
    """``(x - mean) / std`` clipped to +-OBS_CLIP, with TorchRL's exact Welford running statistics.

    Statistics are float64 (an iteration of 8192 frames against ~2e8 seen is below float32's
    resolution). Until the first :meth:`update` it is the identity, so the first batch is
    collected on raw observations instead of being divided by a zero variance.
    """

    def __init__(self, obs_dim: int, epsilon: float = 1e-4, clip: float = OBS_CLIP) -> None:
        super().__init__()
        if obs_dim < 1:
            raise ValueError(f"obs_dim={obs_dim} is not allowed; allowed: >= 1")
        self.obs_dim = int(obs_dim)
        self.clip = float(clip)
        self.stats = RunningValueNorm(shape=self.obs_dim, epsilon=epsilon).double()

    @property
    def count(self) -> float:
        return float(self.stats.count)

    @torch.no_grad()
    def update(self, obs: torch.Tensor) -> None:
        """Fold observations ``(..., obs_dim)`` into the running statistics."""
        if obs.shape[-1] != self.obs_dim:
            raise ValueError(
                f"observations have {obs.shape[-1]} features; this normaliser has {self.obs_dim}"
            )
        self.stats.update(obs.reshape(-1, self.obs_dim).double())

    def loc_scale(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Current ``(mean, std)``; ``(0, 1)`` before the first update."""
        seen = self.stats.count > 0
        mean = torch.where(seen, self.stats.mean, torch.zeros_like(self.stats.mean))
        std = torch.where(seen, self.stats.scale(), torch.ones_like(self.stats.mean))
        return mean, std

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        mean, std = self.loc_scale()
        return ((obs - mean) / std).clamp(-self.clip, self.clip).to(obs.dtype)


class GaussianHead(nn.Module):
    """``obs -> (loc, scale)``: normaliser, MLP mean, and a fixed per-dim std (a buffer, not learned)."""

    def __init__(self, normalizer: ObservationNormalizer, mean_net: nn.Module, log_std: torch.Tensor) -> None:
        super().__init__()
        self.normalizer = normalizer
        self.mean_net = mean_net
        self.register_buffer("log_std", log_std.detach().clone().float())

    def loc(self, obs: torch.Tensor) -> torch.Tensor:
        return self.mean_net(self.normalizer(obs))

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        loc = self.loc(obs)
        return loc, self.log_std.exp().expand_as(loc)


@dataclass
class PoseNet:
    """The modules the trainer needs: ``actor`` (ProbabilisticActor writing "loc", "scale",
    "action", log-prob), ``critic`` (ValueOperator writing "state_value"), their shared
    ``normalizer`` and the deterministic ``head`` (``head.loc(obs)`` is the deterministic action)."""

    actor: ProbabilisticActor
    critic: ValueOperator
    normalizer: ObservationNormalizer
    head: GaussianHead


def action_log_std(
    act_dim: int,
    log_std: float,
    log_std_upper_body: float,
    upper_body_mask: torch.Tensor | Sequence[bool] | None,
) -> torch.Tensor:
    """Per-dim log std: ``log_std_upper_body`` where the mask is True, ``log_std`` elsewhere."""
    out = torch.full((act_dim,), float(log_std))
    if upper_body_mask is None:
        return out
    mask = torch.as_tensor(upper_body_mask, dtype=torch.bool).flatten()
    if mask.numel() != act_dim:
        raise ValueError(f"upper_body_mask has {mask.numel()} entries; the action has {act_dim} dims")
    out[mask] = float(log_std_upper_body)
    return out


def make_mlp(in_features: int, out_features: int, hidden: Sequence[int], last_gain: float = 1.0) -> MLP:
    """ReLU MLP (TorchRL's :class:`MLP`); the last layer's init scaled by ``last_gain``."""
    net = MLP(
        in_features=in_features, out_features=out_features, num_cells=list(hidden), activation_class=nn.ReLU
    )
    last = [m for m in net.modules() if isinstance(m, nn.Linear)][-1]
    with torch.no_grad():
        last.weight.mul_(last_gain)
        last.bias.zero_()
    return net


def make_posenet(
    obs_dim: int,
    action_spec: Any,
    cfg: PPOConfig,
    upper_body_mask: torch.Tensor | Sequence[bool] | None = None,
) -> PoseNet:
    """Actor and critic for ``obs_dim`` observations and the env's (unbounded) ``action_spec``.

    ``cfg`` is the ``ppo`` group (:class:`exoplore.config.PPOConfig`): ``hidden``,
    ``log_std``, ``log_std_upper_body``. ``upper_body_mask`` is the env's
    ``upper_body_action_mask`` (bool ``[act_dim]``) or None for one std on every dim.
    """
    act_dim = int(action_spec.shape[-1])
    if obs_dim < 1 or act_dim < 1:
        raise ValueError(f"obs_dim={obs_dim}, act_dim={act_dim} are not allowed; allowed: >= 1")
    hidden = list(cfg.hidden)
    normalizer = ObservationNormalizer(obs_dim)
    log_std = action_log_std(act_dim, cfg.log_std, cfg.log_std_upper_body, upper_body_mask)
    head = GaussianHead(normalizer, make_mlp(obs_dim, act_dim, hidden, LAST_LAYER_GAIN), log_std)
    actor = ProbabilisticActor(
        TensorDictModule(head, in_keys=["observation"], out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"],
        spec=action_spec,
        distribution_class=IndependentNormal,
        return_log_prob=True,
        default_interaction_type=InteractionType.DETERMINISTIC,  # eval / rollouts: the mean
    )
    critic = ValueOperator(nn.Sequential(normalizer, make_mlp(obs_dim, 1, hidden)), in_keys=["observation"])
    return PoseNet(actor=actor, critic=critic, normalizer=normalizer, head=head)
