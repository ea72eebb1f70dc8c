"""Episode bookkeeping of a training batch: lengths and returns from TorchRL's ``StepCounter``
and ``RewardSum``, the per-step keys the env writes, and the adaptive per-episode samplers
(pathology severity, start phase) fed with each finished episode."""

from __future__ import annotations

import math
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.envs import Compose, EnvBase, RewardSum, StepCounter, TransformedEnv

EPISODE_STEPS, EPISODE_RETURN = "step_count", "episode_reward"  # StepCounter's and RewardSum's keys


def with_episode_stats(env: EnvBase) -> EnvBase:
    """``env`` with TorchRL's ``StepCounter`` and ``RewardSum``, which carry each sim's episode
    length and return across collector batches (left as it is if it has both already)."""
    have = {EPISODE_STEPS, EPISODE_RETURN} <= set(env.observation_spec.keys())
    return env if have else TransformedEnv(env, Compose(StepCounter(), RewardSum()))


class EpisodeTracker:
    """Finished episodes of a batch from its ``StepCounter``/``RewardSum`` values at the done
    steps, and each sim's last finished episode length across batches (for
    :meth:`typical_length`)."""

    def __init__(self, num_envs: int) -> None:
        self.steps = torch.zeros(num_envs, dtype=torch.long)  # of each sim's running episode
        self.last_length = torch.zeros(num_envs, dtype=torch.long)  # of each sim's last finished episode

    def update(
        self, done: torch.Tensor, step_count: torch.Tensor, episode_return: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(lengths [E], returns [E])`` of the E episodes that ended in this batch ([N, T]
        inputs: the ``("next", ...)`` entries), row-major like ``done.nonzero()``."""
        done, step_count = done.cpu(), step_count.cpu().long()
        t = torch.arange(done.shape[1]).expand_as(done)
        last_end = torch.where(done, t, torch.full_like(t, -1)).max(dim=1).values
        ended = last_end >= 0
        self.last_length = torch.where(
            ended, step_count.gather(1, last_end.clamp_min(0)[:, None])[:, 0], self.last_length
        )
        self.steps = torch.where(done[:, -1], 0, step_count[:, -1])
        return step_count[done], episode_return.cpu().double()[done]

    def typical_length(self) -> float:
        """Mean over sims of max(last finished episode, running episode so far), in steps.

        Unlike the mean of the episodes that ended in one batch, it does not drop to the batch
        length when every sim was truncated at once and restarted (sims start in lockstep)."""
        return float(torch.maximum(self.last_length, self.steps).double().mean())

    def reset(self) -> None:
        self.steps.zero_()
        self.last_length.zero_()


def leaf_means(td: TensorDictBase, prefix: str) -> dict[str, float]:
    return {
        f"{prefix}/{'/'.join(k) if isinstance(k, tuple) else k}": float(v.float().mean())
        for k, v in td.items(include_nested=True, leaves_only=True)
    }


def step_key(batch: TensorDictBase, *key: str) -> TensorDictBase | torch.Tensor | None:
    """``batch["next", *key]`` (what the env wrote at each step), else ``batch[*key]``, else None."""
    for full in (("next", *key), key):
        if full in batch.keys(include_nested=True):
            return batch.get(full)
    return None


def unstable_resets(batch: TensorDictBase, done: torch.Tensor) -> dict[str, float]:
    """``train/unstable_resets``: sims the env reset because the physics went unstable in this
    batch (an episode that ended with ``("info", "unstable")`` set), so a numerically bad policy
    shows in the logs and not only in MuJoCo's stderr warning. Empty if the env has no such flag."""
    unstable = step_key(batch, "info", "unstable")
    if unstable is None:
        return {}
    return {"train/unstable_resets": float((unstable.reshape(done.shape).bool() & done).sum())}


# adaptive per-episode samplers the trainer feeds: attribute -> (info key, log prefix)
EPISODE_SAMPLERS = {"severity_sampler": ("severity", "pathology"), "phase0_sampler": ("phase0", "phase0")}


def feed_sampler(
    sampler,
    key: str,
    prefix: str,
    batch: TensorDictBase,
    done: torch.Tensor,
    lengths: torch.Tensor,
    control_hz: float,
) -> dict[str, float]:
    """Give an episode sampler (pathology severity, start phase) each finished episode's
    (``("info", key)``, length), so the adaptive mode draws more of the values the policy
    falls at. Returns, if adaptive, each bin's draw probability and mean episode length (s;
    NaN before its first episode) under ``<prefix>/bin_p/<b>`` and ``<prefix>/bin_len/<b>``.

    An episode's value is the one at its final (done) step, before the env resets it;
    ``value[done]`` lists the episodes in the order of ``lengths`` (row-major, like
    ``done.nonzero()``, as :meth:`EpisodeTracker.update` lists them).
    """
    value = step_key(batch, "info", key)
    if sampler is None or value is None:
        return {}
    sampler.update(value.reshape(done.shape).cpu()[done.cpu()], lengths)
    if sampler.mode != "adaptive":
        return {}
    out = {f"{prefix}/bin_p/{b}": float(p) for b, p in enumerate(sampler.bin_probabilities())}
    out.update(
        {
            f"{prefix}/bin_len/{b}": float(n) / control_hz if seen else math.nan
            for b, (n, seen) in enumerate(zip(sampler.bin_length, sampler.bin_seen, strict=True))
        }
    )
    return out


def batch_metrics(
    batch: TensorDictBase, episodes: EpisodeTracker, control_hz: float, samplers: dict[str, Any]
) -> dict[str, float]:
    """A batch's training metrics: reward, finished episodes' lengths (s) and returns, reward
    terms, velocity error, unstable resets; feeds each sampler of ``samplers`` (attribute name of
    :data:`EPISODE_SAMPLERS` -> sampler or None) the finished episodes."""
    reward = batch["next", "reward"].squeeze(-1)
    done = batch["next", "done"].squeeze(-1)
    lengths, returns = episodes.update(
        done, batch["next", EPISODE_STEPS].squeeze(-1), batch["next", EPISODE_RETURN].squeeze(-1)
    )
    out = {
        "train/reward": float(reward.mean()),
        "train/episodes": float(lengths.numel()),
        "train/episode_length_s": float(lengths.double().mean()) / control_hz
        if lengths.numel()
        else math.nan,
        "train/episode_return": float(returns.mean()) if returns.numel() else math.nan,
    }
    terms = step_key(batch, "reward_terms")
    if terms is not None:
        out.update(leaf_means(terms, "reward_terms"))
    v, v_des = step_key(batch, "info", "forward_velocity"), step_key(batch, "info", "target_velocity")
    if v is not None and v_des is not None:
        out["train/velocity_error"] = float((v - v_des).abs().mean())
    # per sim, its last finished or its running episode, whichever is longer: long
    # episodes that did not end in this batch still count
    out["train/episode_length_all_s"] = episodes.typical_length() / control_hz
    out.update(unstable_resets(batch, done))
    for name, (key, prefix) in EPISODE_SAMPLERS.items():
        out.update(feed_sampler(samplers.get(name), key, prefix, batch, done, lengths, control_hz))
    return out
