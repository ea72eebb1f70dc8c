"""Sampling boxes of simulation parameters: Latin hypercube (the paper's choice) or a uniform grid.

A :class:`Box` names each parameter and its [low, high] range, e.g. the paper's
``stride_ratio, cadence_ratio, kappa (Nm), delay (s) [, severity]``. LHS splits every range into
``n`` equal strata and puts exactly one sample in each stratum per dimension (scipy's
``qmc.LatinHypercube``, scrambled so the point inside a stratum is random); the grid is the
ablation the paper compares against (aliasing, Appendix "Huber loss and LHS").
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.stats import qmc

from exoplore.constants import CADENCE_RANGE, CONTROL_KEYS, DELAY_RANGE, KAPPA_RANGE, STRIDE_RANGE
from exoplore.registry import Registry

# Paper Table "Simulation parameters" in our units: ratios of the reference cycle
# (docs/method.md sec. 3), gain in Nm and delay in seconds (docs/method.md sec. 6).
DEFAULT_BOUNDS: dict[str, tuple[float, float]] = dict(
    zip(CONTROL_KEYS, (STRIDE_RANGE, CADENCE_RANGE, KAPPA_RANGE, DELAY_RANGE), strict=True)
)

RESERVED_NAMES = ("index", "speed", "cot")  # dataset columns that are not sampled inputs


@dataclass(frozen=True)
class Box:
    """Named axis-aligned box; ``low``/``high`` are float arrays in ``names`` order."""

    names: tuple[str, ...]
    low: np.ndarray
    high: np.ndarray

    @classmethod
    def from_mapping(cls, bounds: Mapping[str, Sequence[float]] | Box) -> Box:
        """Build and validate from ``{name: [low, high]}`` (order kept)."""
        if isinstance(bounds, Box):
            return bounds
        if not isinstance(bounds, Mapping) or not bounds:
            raise ValueError(f"bounds={bounds!r} is not allowed; need a non-empty {{name: [low, high]}} map")
        names, lows, highs = [], [], []
        for name, pair in bounds.items():
            if not isinstance(name, str) or not name or name in RESERVED_NAMES:
                raise ValueError(
                    f"bounds name {name!r} is not allowed; need a non-empty string other than "
                    f"{', '.join(RESERVED_NAMES)}"
                )
            try:
                low, high = (float(v) for v in pair)
            except (TypeError, ValueError):
                raise ValueError(
                    f"bounds[{name!r}]={pair!r} is not allowed; need a [low, high] pair"
                ) from None
            if not (math.isfinite(low) and math.isfinite(high)):
                raise ValueError(f"bounds[{name!r}]={[low, high]} is not allowed; both ends must be finite")
            if not low < high:
                raise ValueError(
                    f"bounds[{name!r}]={[low, high]} is not allowed; need low < high "
                    "(inverted or empty range)"
                )
            names.append(name)
            lows.append(low)
            highs.append(high)
        return cls(tuple(names), np.asarray(lows), np.asarray(highs))

    @property
    def dim(self) -> int:
        return len(self.names)

    @property
    def width(self) -> np.ndarray:
        return self.high - self.low

    def to_dict(self) -> dict[str, list[float]]:
        return {n: [float(lo), float(hi)] for n, lo, hi in zip(self.names, self.low, self.high, strict=True)}

    def interval(self, name: str) -> tuple[float, float]:
        if name not in self.names:
            raise KeyError(f"box has no parameter {name!r}; it has: {', '.join(self.names)}")
        i = self.names.index(name)
        return float(self.low[i]), float(self.high[i])

    def from_unit(self, u: np.ndarray) -> np.ndarray:
        """Map points of [0, 1]^d to the box."""
        return qmc.scale(np.atleast_2d(u), self.low, self.high)

    def to_unit(self, x: np.ndarray) -> np.ndarray:
        return (np.atleast_2d(x) - self.low) / self.width


def _check_count(n_samples: object) -> int:
    if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or n_samples < 1:
        raise ValueError(f"n_samples={n_samples!r} is not allowed; need an integer >= 1")
    return int(n_samples)


def latin_hypercube(bounds: Mapping[str, Sequence[float]] | Box, n_samples: int, seed: int) -> np.ndarray:
    """``(n_samples, d)`` LHS design; same seed -> same design (scipy ``qmc.LatinHypercube``)."""
    box = Box.from_mapping(bounds)
    n = _check_count(n_samples)
    sampler = qmc.LatinHypercube(d=box.dim, scramble=True, rng=np.random.default_rng(seed))
    return box.from_unit(sampler.random(n))


def uniform_grid(
    bounds: Mapping[str, Sequence[float]] | Box, points_per_dim: int | Sequence[int]
) -> np.ndarray:
    """Full factorial grid including both ends of every range, ``(prod(points_per_dim), d)``."""
    box = Box.from_mapping(bounds)
    counts = [points_per_dim] * box.dim if np.isscalar(points_per_dim) else list(points_per_dim)
    if len(counts) != box.dim or any(isinstance(k, bool) or int(k) != k or k < 2 for k in counts):
        raise ValueError(
            f"points_per_dim={points_per_dim!r} is not allowed; need an integer >= 2 or one per "
            f"parameter ({box.dim}: {', '.join(box.names)})"
        )
    axes = [np.linspace(lo, hi, int(k)) for lo, hi, k in zip(box.low, box.high, counts, strict=True)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, box.dim)


SAMPLING_METHODS: Registry = Registry("sampling method")


@SAMPLING_METHODS.register("lhs")
def _lhs(box: Box, n_samples: int, seed: int) -> np.ndarray:
    return latin_hypercube(box, n_samples, seed)


@SAMPLING_METHODS.register("grid")
def _grid(box: Box, n_samples: int, seed: int) -> np.ndarray:
    """Grid with k points per dimension where k^d must equal n_samples (exact dataset sizes)."""
    n = _check_count(n_samples)
    k = round(n ** (1.0 / box.dim))
    if k < 2 or k**box.dim != n:
        near = sorted({max(2, k - 1) ** box.dim, max(2, k) ** box.dim, (max(2, k) + 1) ** box.dim})
        raise ValueError(
            f"n_samples={n} is not allowed for method 'grid' in {box.dim} dimensions; need k^{box.dim} "
            f"with k >= 2, e.g. {', '.join(map(str, near))}"
        )
    return uniform_grid(box, k)


def sample_box(
    bounds: Mapping[str, Sequence[float]] | Box, n_samples: int, method: str = "lhs", seed: int = 42
) -> np.ndarray:
    """Design of ``n_samples`` points by a registered method (``lhs`` or ``grid``)."""
    return SAMPLING_METHODS.get(method)(Box.from_mapping(bounds), n_samples, seed)
