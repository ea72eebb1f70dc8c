"""PPO for PoseNet: TorchRL's GAE and clipped loss plus the paper's adaptive KL penalty.

Paper table (docs/method.md sec. 9): clip 0.2, kl_coeff 0.01, kl_target 0.01, gamma 0.99, lambda
0.99, lr 5e-5, batch 8192, minibatch 1024, 4 epochs. The table's names (``e_clip``,
``kl_coeff``, ``kl_target``) are those of RLlib's PPO, whose loss is *both* terms at once:

    L = -E[min(r A, clip(r, 1 - eps, 1 + eps) A)] + beta * KL(pi_old || pi) + c_v L_V

with ``beta`` (starting at kl_coeff) adapted once per training iteration from the mean KL of the
iteration: ``beta *= 1.5`` if KL > 2 kl_target, ``beta *= 0.5`` if KL < kl_target / 2. We build
exactly that: :class:`ClipKLPPOLoss` is TorchRL's :class:`ClipPPOLoss` with an added
``loss_kl`` (analytic KL of the diagonal Gaussians, old parameters read from the batch's
"loc"/"scale"), and :meth:`PPO.update` adapts ``beta`` after the epochs. TorchRL's own
:class:`KLPENPPOLoss` has no clipping and adapts ``beta`` inside every minibatch forward, which
is neither the paper's combination nor its schedule.

The std is fixed, so there is no entropy bonus (its gradient would be zero); the entropy is
still logged. Actor and critic share the optimiser but their gradient norms are clipped
separately: the value loss of returns ~1/(1-gamma) is orders larger than the policy loss and a
joint clip would scale the policy step down with it. Advantages are standardised per minibatch.
"""

from __future__ import annotations

import contextlib
from collections import defaultdict
from typing import Any

import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.modules import ProbabilisticActor, ValueOperator
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from exoplore.config import PPOConfig

# RLlib's adaptive-KL rule (applied once per iteration).
KL_HIGH, KL_LOW = 2.0, 0.5  # thresholds as multiples of kl_target
KL_INCREASE, KL_DECREASE = 1.5, 0.5
# Floor on beta: at lr 5e-5 the KL often stays below target for many iterations in a row and
# repeated halving would underflow float32 to 0, from which *1.5 can never recover.
KL_COEF_MIN = 1e-6


class ClipKLPPOLoss(ClipPPOLoss):
    """:class:`ClipPPOLoss` plus ``loss_kl = beta * KL(pi_old || pi_theta)``; adds "kl" and "loss_kl".

    ``kl_coef`` (beta) is a buffer (saved in ``state_dict``); :meth:`adapt_kl_coef` applies the
    per-iteration rule. The old policy's Gaussian comes from the batch's "loc"/"scale".
    ``kl_coef >= 0`` and ``kl_target > 0`` are the ``ppo`` group's ranges
    (:class:`exoplore.config.PPOConfig`).
    """

    def __init__(
        self,
        actor_network: ProbabilisticActor,
        critic_network: ValueOperator,
        *,
        kl_coef: float,
        kl_target: float,
        **kwargs: Any,
    ) -> None:
        super().__init__(actor_network, critic_network, **kwargs)
        self.register_buffer("kl_coef", torch.tensor(float(kl_coef)))
        self.kl_target = float(kl_target)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        missing = [k for k in ("loc", "scale") if k not in tensordict.keys()]
        if missing:
            raise KeyError(
                f"the batch lacks the behaviour policy's {missing}; collect with the PoseNet "
                "actor (it writes 'loc' and 'scale') so the KL penalty can be computed"
            )
        old_dist = self.actor_network.build_dist_from_params(tensordict.select("loc", "scale").clone())
        out = super().forward(tensordict)
        params = (
            self.actor_network_params.to_module(self.actor_network, preserve_module_state=False)
            if self.functional
            else contextlib.nullcontext()
        )
        with params:
            new_dist = self.actor_network.get_dist(tensordict.copy())
        kl = torch.distributions.kl_divergence(old_dist, new_dist).mean()
        out.set("kl", kl.detach())
        out.set("loss_kl", self.kl_coef * kl)
        return out

    @torch.no_grad()
    def adapt_kl_coef(self, mean_kl: float) -> float:
        """RLlib's rule on the iteration's mean KL; returns the new coefficient."""
        if mean_kl > KL_HIGH * self.kl_target:
            self.kl_coef.mul_(KL_INCREASE)
        elif mean_kl < KL_LOW * self.kl_target:
            floor = min(KL_COEF_MIN, float(self.kl_coef))  # kl_coef = 0 (no penalty) stays 0
            self.kl_coef.mul_(KL_DECREASE).clamp_(min=floor)
        return float(self.kl_coef)


def explained_variance(value: torch.Tensor, target: torch.Tensor) -> float:
    """``1 - Var(target - value) / Var(target)`` (CleanRL's critic diagnostic); nan if Var(target) = 0."""
    var = target.var()
    return float(1.0 - (target - value).var() / var) if var > 0 else float("nan")


class PPO:
    """Loss, advantage estimator and optimiser of PoseNet; :meth:`update` trains on one batch.

    ``cfg`` is the ``ppo`` group (:class:`exoplore.config.PPOConfig`: lr, epochs, minibatch_size,
    gamma, lmbda, clip_epsilon, kl_coef, kl_target, max_grad_norm, the lr schedule).
    ``generator`` (optional) drives the minibatch shuffling; by default the global torch RNG,
    which checkpoints capture.
    """

    def __init__(
        self,
        actor: ProbabilisticActor,
        critic: ValueOperator,
        cfg: PPOConfig,
        generator: torch.Generator | None = None,
    ) -> None:
        self.cfg = cfg
        self.actor, self.critic = actor, critic
        self.generator = generator
        self.advantage = GAE(gamma=cfg.gamma, lmbda=cfg.lmbda, value_network=critic, average_gae=False)
        self.loss = ClipKLPPOLoss(
            actor,
            critic,
            kl_coef=cfg.kl_coef,
            kl_target=cfg.kl_target,
            clip_epsilon=cfg.clip_epsilon,
            entropy_bonus=False,
            critic_coeff=1.0,
            loss_critic_type="l2",
            normalize_advantage=True,
        )
        self.actor_params = [p for p in actor.parameters() if p.requires_grad]
        self.critic_params = [p for p in critic.parameters() if p.requires_grad]
        self.optimizer = torch.optim.Adam(
            [{"params": self.actor_params}, {"params": self.critic_params}], lr=cfg.lr
        )
        self.num_updates = 0

    def set_iteration(self, iteration: int) -> float:
        """Learning rate for PPO iteration ``iteration``: ``lr`` decaying linearly to ``lr_final``
        over ``lr_decay_iters`` iterations (impl: 5e-5 -> 2e-5); constant when ``lr_final`` is
        None. Returns the rate set."""
        final = self.cfg.lr_final
        frac = 0.0 if final is None else min(1.0, iteration / self.cfg.lr_decay_iters)
        lr = self.cfg.lr if final is None else self.cfg.lr + frac * (final - self.cfg.lr)
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        return float(lr)

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        """GAE on ``batch`` (``[N, T]``, time last), then ``epochs`` shuffled minibatch passes.

        Metrics (floats): ``loss_objective`` (policy), ``loss_critic`` (value), ``loss_kl``,
        ``kl`` (analytic, old||new), ``kl_approx``, ``clip_fraction``, ``grad_norm_actor`` /
        ``grad_norm_critic`` (pre-clip) as means over all minibatches; ``kl_coef`` after the
        adaptation; ``explained_variance`` of the pre-update critic on the batch; ``entropy``,
        ``advantage_abs``, ``value_target``; ``num_minibatches``.
        """
        cfg = self.cfg
        with torch.no_grad():
            self.advantage(batch)
        flat = batch.reshape(-1)
        size = flat.numel()
        metrics: dict[str, float] = {
            "explained_variance": explained_variance(flat["state_value"], flat["value_target"]),
            "value_target": float(flat["value_target"].mean()),
            "advantage_abs": float(flat["advantage"].abs().mean()),
        }
        with torch.no_grad():
            metrics["entropy"] = float(self.actor.get_dist(flat[:1].copy()).entropy().mean())

        sums: dict[str, torch.Tensor] = defaultdict(lambda: torch.zeros(()))
        steps = 0
        self.actor.train()
        self.critic.train()
        for _ in range(cfg.epochs):
            order = torch.randperm(size, generator=self.generator).to(flat.device)
            for idx in order.split(cfg.minibatch_size):
                out = self.loss(flat[idx])
                loss = out["loss_objective"] + out["loss_critic"] + out["loss_kl"]
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                clip = nn.utils.clip_grad_norm_
                sums["grad_norm_actor"] += clip(self.actor_params, cfg.max_grad_norm).cpu()
                sums["grad_norm_critic"] += clip(self.critic_params, cfg.max_grad_norm).cpu()
                self.optimizer.step()
                for key in ("loss_objective", "loss_critic", "loss_kl", "kl", "kl_approx", "clip_fraction"):
                    sums[key] += out[key].detach().mean().cpu()
                steps += 1
        metrics.update({key: float(value) / steps for key, value in sums.items()})
        metrics["kl_coef"] = self.loss.adapt_kl_coef(metrics["kl"])
        metrics["num_minibatches"] = float(steps)
        self.num_updates += 1
        return metrics

    def state_dict(self) -> dict[str, Any]:
        return {
            "optimizer": self.optimizer.state_dict(),
            "kl_coef": self.loss.kl_coef.clone(),
            "num_updates": self.num_updates,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.optimizer.load_state_dict(state["optimizer"])
        self.loss.kl_coef.copy_(state["kl_coef"])
        self.num_updates = int(state["num_updates"])


def make_ppo(
    actor: ProbabilisticActor, critic: ValueOperator, cfg: PPOConfig, generator: torch.Generator | None = None
) -> PPO:
    """The PPO learner with the hyperparameters of the ``ppo`` group ``cfg``."""
    return PPO(actor, critic, cfg, generator=generator)
