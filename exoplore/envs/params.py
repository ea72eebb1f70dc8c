"""Per-episode parameters of the N gait simulations: gait ratios, exo gain and delay, pathology
severity, initial phase (drawn at each reset; see :class:`ParamSampler`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exoplore.constants import SAMPLE_KEYS

PARAM_NAMES = (*SAMPLE_KEYS, "phase0")  # a sample's keys and the start phase


@dataclass
class ParamRanges:
    """Per-episode parameter ranges: gait ratios (env group) and exo parameters (exo group)."""

    stride_ratio: tuple[float, float]
    cadence_ratio: tuple[float, float]
    kappa: tuple[float, float]  # Nm
    delay: tuple[float, float]  # s


class ParamSampler:
    """Per-episode parameters of N sims.

    Gait ratios: ``mean + spread * (u - 1/2) * (high - low)``, u ~ U[0, 1): spread 0 = the
    range's mean, 1 = uniform over the range (the authors' curriculum widens it over PPO
    iterations 500-2000). Exo gain and delay: uniform over their ranges (0 without the exo).
    Severity: the pathology's sampler. Initial phase: ``phase0_sampler`` (adaptive over phase
    bins) or uniform in [0, 1).
    Values fixed with :meth:`fix` override the draw for their sims until :meth:`unfix`.
    """

    def __init__(
        self, num_sims: int, ranges: ParamRanges, severity_sampler=None, seed: int = 0, phase0_sampler=None
    ) -> None:
        self.n, self.ranges = int(num_sims), ranges
        self.severity_sampler, self.phase0_sampler = severity_sampler, phase0_sampler
        self.rng = np.random.default_rng(seed)
        self.spread = 1.0
        self.fixed = {k: np.full(self.n, np.nan) for k in PARAM_NAMES}

    def set_spread(self, frac: float) -> None:
        if not (np.isfinite(frac) and 0.0 <= frac <= 1.0):
            raise ValueError(f"gait-parameter spread {frac!r} is not allowed; allowed: [0, 1]")
        self.spread = float(frac)

    def fix(self, ids: np.ndarray, **values) -> None:
        unknown = sorted(set(values) - set(PARAM_NAMES))
        if unknown:
            raise ValueError(f"unknown parameters {unknown}; allowed: {', '.join(PARAM_NAMES)}")
        for key, value in values.items():
            if value is not None:
                self.fixed[key][ids] = np.broadcast_to(np.asarray(value, dtype=float), ids.shape)

    def unfix(self, ids: np.ndarray | None = None) -> None:
        for arr in self.fixed.values():
            arr[slice(None) if ids is None else ids] = np.nan

    def sample(self, ids: np.ndarray) -> dict[str, np.ndarray]:
        k = len(ids)
        r = self.ranges

        def gait(lo_hi):
            lo, hi = lo_hi
            return 0.5 * (lo + hi) + self.spread * (self.rng.random(k) - 0.5) * (hi - lo)

        out = {
            "stride_ratio": gait(r.stride_ratio),
            "cadence_ratio": gait(r.cadence_ratio),
            "kappa": self.rng.uniform(*r.kappa, size=k),
            "delay": self.rng.uniform(*r.delay, size=k),
            "severity": (
                np.zeros(k)
                if self.severity_sampler is None
                else self.severity_sampler.sample(k).numpy().astype(float)
            ),
            "phase0": (
                self.rng.random(k)
                if self.phase0_sampler is None
                else np.mod(self.phase0_sampler.sample(k).numpy(), 1.0)
            ),
        }
        for key, value in out.items():
            fixed = self.fixed[key][ids]
            out[key] = np.where(np.isfinite(fixed), fixed, value)
        return out
