"""Severity sampling per episode: ``fixed``, ``uniform`` or ``adaptive`` over bins (the same
class draws the episodes' start phases with ``env.phase0_sampler``, ``key="env.phase0_sampler"``).

Adaptive (paper App. "Simulation parameters", after Won & Lee 2019): the severity interval is
cut into ``bins`` equal bins; each keeps an exponential moving average ``len_b`` of the episode
lengths that ended with a severity in it. Bins are drawn with

    p_b ∝ exp(-(len_b / mean_b(len_b) - 1) / temperature),   then p <- (1 - mix) p + mix / bins,

so bins where the policy falls early (short episodes) are drawn more often, the ``uniform_mix``
floor keeps every bin alive, and a bin with no data yet counts as average. The severity is
uniform inside its bin. All randomness comes from one seeded ``torch.Generator``, saved in
``state_dict`` with the bin statistics so a resumed run draws the same sequence.

The settings are checked where the config is: the severity sampler's by the ``pathology``
group (:func:`exoplore.pathology.make_pathology`), the start-phase sampler's by
:class:`exoplore.config.Phase0SamplerConfig`.
"""

from __future__ import annotations

from typing import Any

import torch

MODES = ("fixed", "uniform", "adaptive")


class SeveritySampler:
    def __init__(
        self,
        low: float,
        high: float,
        mode: str = "uniform",
        value: float | None = None,
        bins: int = 8,
        temperature: float = 0.5,
        uniform_mix: float = 0.1,
        ema: float = 0.1,
        seed: int = 0,
    ) -> None:
        self.low, self.high, self.mode, self.value = float(low), float(high), mode, value
        self.bins, self.temperature, self.uniform_mix, self.ema = bins, float(temperature), uniform_mix, ema
        self.edges = torch.linspace(self.low, self.high, bins + 1, dtype=torch.float64)
        self.bin_length = torch.zeros(bins, dtype=torch.float64)  # EMA of episode length per bin
        self.bin_seen = torch.zeros(bins, dtype=torch.bool)
        self.generator = torch.Generator().manual_seed(int(seed))

    # --------------------------------------------------------------------------- draw
    def sample(self, n: int) -> torch.Tensor:
        """``n`` severities (float64, CPU)."""
        if self.mode == "fixed":
            return torch.full((n,), float(self.value), dtype=torch.float64)
        u = torch.rand(n, generator=self.generator, dtype=torch.float64)
        if self.mode == "uniform":
            return self.low + u * (self.high - self.low)
        b = torch.multinomial(self.bin_probabilities(), n, replacement=True, generator=self.generator)
        return self.edges[b] + u * (self.edges[b + 1] - self.edges[b])

    def bin_probabilities(self) -> torch.Tensor:
        """Current draw probability of each bin (uniform until lengths are known)."""
        if not self.bin_seen.any():
            return torch.full((self.bins,), 1.0 / self.bins, dtype=torch.float64)
        lengths = torch.where(self.bin_seen, self.bin_length, self.bin_length[self.bin_seen].mean())
        ratio = lengths / torch.clamp(lengths.mean(), min=1e-12)
        p = torch.softmax(-(ratio - 1.0) / self.temperature, dim=0)
        return (1.0 - self.uniform_mix) * p + self.uniform_mix / self.bins

    def bin_of(self, severities: torch.Tensor) -> torch.Tensor:
        s = torch.as_tensor(severities, dtype=torch.float64)
        return torch.clamp(torch.bucketize(s, self.edges[1:-1], right=True), 0, self.bins - 1)

    # ------------------------------------------------------------------------- learn
    def update(self, severities: Any, episode_lengths: Any) -> None:
        """Feed the severities and lengths of finished episodes (any number, any order)."""
        s = torch.as_tensor(severities, dtype=torch.float64).reshape(-1)
        length = torch.as_tensor(episode_lengths, dtype=torch.float64).reshape(-1)
        if s.shape != length.shape:
            raise ValueError(f"{s.numel()} severities for {length.numel()} episode lengths")
        if s.numel() == 0:
            return
        b = self.bin_of(s)
        count = torch.bincount(b, minlength=self.bins).double()
        total = torch.bincount(b, weights=length, minlength=self.bins)
        hit = count > 0
        batch_mean = total / torch.clamp(count, min=1.0)
        blended = self.bin_length + self.ema * (batch_mean - self.bin_length)
        fresh = torch.where(hit, batch_mean, self.bin_length)  # first data of a bin: take it as is
        self.bin_length = torch.where(hit & self.bin_seen, blended, fresh)
        self.bin_seen = self.bin_seen | hit

    # ---------------------------------------------------------------------- checkpoint
    def state_dict(self) -> dict[str, Any]:
        return {
            "bin_length": self.bin_length.clone(),
            "bin_seen": self.bin_seen.clone(),
            "generator": self.generator.get_state(),
            "bins": self.bins,
            "range": (self.low, self.high),
            "mode": self.mode,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state["bins"] != self.bins or tuple(state["range"]) != (self.low, self.high):
            raise ValueError(
                f"sampler checkpoint has {state['bins']} bins over {tuple(state['range'])}; "
                f"this sampler has {self.bins} over {(self.low, self.high)}"
            )
        self.bin_length = state["bin_length"].clone().double()
        self.bin_seen = state["bin_seen"].clone().bool()
        self.generator.set_state(state["generator"])
