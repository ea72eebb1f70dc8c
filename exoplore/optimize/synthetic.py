"""Synthetic CoT landscape with a known optimum per speed: a stand-in for rollouts.

Until the gait generator exists this is what tests, the benchmark and ``optimize.py
dataset.path=synthetic`` fit. It is written through the real dataset writer, so everything
downstream reads it exactly as it will read ``sample.py``'s output. The shape::

    cot = base + a_v (v - v_pws)^2 + a_g (ln stride - ln cadence)^2
               + a_k ((kappa - kappa*(v)) / 21)^2 + a_d ((delay - delay*(v)) / 0.5)^2 + noise

with ``kappa*(v)``, ``delay*(v)`` linear in speed (delay falling with speed, as the paper finds)
and one-sided outliers (unstable rollouts cost more) more frequent at high gain.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from exoplore.constants import CONTROL_KEYS, DELAY_RANGE, KAPPA_RANGE
from exoplore.optimize.dataset import CoTShardWriter, DatasetSpec
from exoplore.optimize.lhs import DEFAULT_BOUNDS
from exoplore.optimize.speed import SPEED_PER_RATIO, target_speed


@dataclass
class SyntheticLandscape:
    base: float = 3.0
    pws: float = 1.25
    speed_curvature: float = 1.5
    gait_curvature: float = 0.8
    kappa_curvature: float = 2.0  # per unit of (kappa / kappa_scale)^2
    delay_curvature: float = 2.0
    kappa_scale: float = KAPPA_RANGE[1]  # the box widths
    delay_scale: float = DELAY_RANGE[1]
    kappa_at_1: float = 9.0  # kappa*(v) = kappa_at_1 + kappa_slope (v - 1)   [Nm]
    kappa_slope: float = 6.0
    delay_at_1: float = 0.25  # delay*(v) = delay_at_1 + delay_slope (v - 1)  [s]
    delay_slope: float = -0.15
    noise: float = 0.02
    outlier_fraction: float = 0.0
    outlier_scale: float = 1.5  # outliers add |N(0, outlier_scale)|

    def kappa_star(self, speed):
        return self.kappa_at_1 + self.kappa_slope * (speed - 1.0)

    def delay_star(self, speed):
        return self.delay_at_1 + self.delay_slope * (speed - 1.0)

    def optimum(self, speeds) -> dict[str, np.ndarray]:
        """Per-speed minimiser (the terms are separable; equal ratios minimise the gait term)."""
        speeds = np.asarray(speeds, dtype=float)
        ratio = np.sqrt(speeds / SPEED_PER_RATIO)
        return {
            "stride_ratio": ratio,
            "cadence_ratio": ratio,
            "kappa": self.kappa_star(speeds),
            "delay": self.delay_star(speeds),
        }

    def clean(self, columns: Mapping[str, np.ndarray]) -> np.ndarray:
        """Noise-free CoT; ``columns`` of numpy arrays or torch tensors (then differentiable)."""
        s, c, k, d = (columns[n] for n in CONTROL_KEYS)
        log = torch.log if isinstance(s, torch.Tensor) else np.log
        v = target_speed(s, c)
        return (
            self.base
            + self.speed_curvature * (v - self.pws) ** 2
            + self.gait_curvature * (log(s) - log(c)) ** 2
            + self.kappa_curvature * ((k - self.kappa_star(v)) / self.kappa_scale) ** 2
            + self.delay_curvature * ((d - self.delay_star(v)) / self.delay_scale) ** 2
        )

    def module(self, input_names: tuple[str, ...] = tuple(DEFAULT_BOUNDS)) -> nn.Module:
        """The clean landscape as a surrogate-shaped module: the exact model for optimiser tests."""
        return _LandscapeModule(self, input_names)

    def noisy(self, columns: Mapping[str, np.ndarray], rng: np.random.Generator) -> np.ndarray:
        y = self.clean(columns)
        y = y + self.noise * rng.standard_normal(y.shape)
        if self.outlier_fraction > 0:
            # Outlier rate grows with gain (mean rate = outlier_fraction over kappa in [0, 21]).
            rate = (
                self.outlier_fraction * 2.0 * np.clip(np.asarray(columns["kappa"]) / self.kappa_scale, 0, 1)
            )
            hit = rng.random(y.shape) < rate
            y = y + hit * np.abs(self.outlier_scale * rng.standard_normal(y.shape))
        return y


class _LandscapeModule(nn.Module):
    def __init__(self, landscape: SyntheticLandscape, input_names: tuple[str, ...]) -> None:
        super().__init__()
        self.landscape, self.input_names = landscape, tuple(input_names)
        self.register_buffer("_dtype_anchor", torch.zeros(()))  # lets .to(dtype) work like the MLP's

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.landscape.clean({n: x[..., i] for i, n in enumerate(self.input_names)})

    def predict(self, x: np.ndarray) -> np.ndarray:
        return self.landscape.clean({n: np.asarray(x)[..., i] for i, n in enumerate(self.input_names)})


def make_synthetic_dataset(
    shard_dir: str | Path,
    n_samples: int,
    *,
    seed: int = 42,
    landscape: SyntheticLandscape | None = None,
    bounds: Mapping | None = None,
    method: str = "lhs",
    shard_size: int = 5000,
    nan_fraction: float = 0.0,
) -> Path:
    """Write (or finish) a dataset directory of ``n_samples`` synthetic rollouts.

    ``nan_fraction`` of the samples get ``cot = NaN``, the way sample.py records failed rollouts.
    """
    landscape = landscape or SyntheticLandscape()
    spec = DatasetSpec(n_samples, dict(bounds or DEFAULT_BOUNDS), method, seed)
    writer = CoTShardWriter(shard_dir, spec)
    todo = writer.missing()
    for start in range(0, len(todo), shard_size):
        index = todo[start : start + shard_size]
        cols = writer.inputs(index)
        chunk_rng = np.random.default_rng([seed, int(index[0])])  # seeded per chunk: reproducible, resumable
        cols["cot"] = landscape.noisy(cols, chunk_rng)
        if nan_fraction > 0:
            cols["cot"][chunk_rng.random(index.size) < nan_fraction] = np.nan
        writer.write(index, cols)
    return Path(shard_dir)
