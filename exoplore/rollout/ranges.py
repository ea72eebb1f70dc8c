"""Training ranges of a generator, and the check of an app's gait and exo inputs against them.

Why: a generator only learned to walk inside the ranges it was trained on, so a rollout outside
them labels a sample with conditions the policy never saw; beyond the config limits (a 5000 N m
gain) the actuator cannot apply the value at all. Hence: outside the limits (exoplore/constants.py,
the preset's severity range, no gain without an exo, no severity at all in a healthy simulation,
0.0 included) is always an error; outside the training range is an error unless
``allow_extrapolation=true``, which makes it a warning that the apps also write into their
outputs (summary.json, pws.json, the dataset manifest).

The training range comes from the config the trainer stored in the generator (``meta["config"]``,
see exoplore/learn/export.py): ``env.stride_ratio``, ``env.cadence_ratio``, ``exo.kappa``
(``[0, 0]`` when trained with ``exo.enabled=false``), ``exo.delay`` and the pathology group's
severity range. A generator without a stored config is checked against the app's own groups.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from omegaconf import DictConfig, OmegaConf

from exoplore.config import ConfigError, EnvConfig, ExoConfig
from exoplore.constants import CADENCE_LIMIT, DELAY_LIMIT, KAPPA_LIMIT, STRIDE_LIMIT
from exoplore.pathology import make_pathology

log = logging.getLogger(__name__)

UNITS = {"kappa": " N m", "delay": " s"}
ALLOW_KEY = "allow_extrapolation"


@dataclass(frozen=True)
class Range:
    """``[low, high]`` of one input and where it comes from (named in the messages)."""

    low: float
    high: float
    source: str
    unit: str = ""
    absent: bool = False  # no value may be given at all (a healthy simulation's severity)

    def contains(self, value: float) -> bool:
        return math.isfinite(value) and self.low - 1e-9 <= value <= self.high + 1e-9

    def __str__(self) -> str:
        return f"[{self.low:g}, {self.high:g}]{self.unit}"


def stored_config(generator: Any) -> DictConfig | None:
    """The training config the trainer stored in the generator's meta (a YAML string or a dict)."""
    meta = getattr(generator, "meta", None)
    stored = meta.get("config") if isinstance(meta, Mapping) else None
    if not stored:
        return None
    return OmegaConf.create(stored if isinstance(stored, str) else dict(stored))


def _pair(cfg: DictConfig, key: str, default: list[float]) -> tuple[float, float]:
    value = OmegaConf.select(cfg, key, default=default)
    low, high = (float(v) for v in value)
    return low, high


def _severity(cfg: DictConfig) -> tuple[tuple[float, float], tuple[float, float], str, str]:
    """(sampler range, preset range, preset name, preset kind) of the config's pathology group."""
    node = OmegaConf.select(cfg, "pathology", default=None)
    spec = OmegaConf.to_container(node, resolve=True) if OmegaConf.is_config(node) else (node or "healthy")
    setup = make_pathology(spec)
    return (
        (setup.sampler.low, setup.sampler.high),
        tuple(map(float, setup.preset.severity_range)),
        setup.preset.name,
        setup.preset.kind,
    )


def training_ranges(cfg: DictConfig) -> dict[str, Range]:
    """The ranges a generator trained with ``cfg`` saw (module docstring)."""
    env, exo = EnvConfig(), ExoConfig()
    gain = _pair(cfg, "exo.kappa", exo.kappa)
    enabled = bool(OmegaConf.select(cfg, "exo.enabled", default=True))
    sampled, _, name, _ = _severity(cfg)
    return {
        "stride_ratio": Range(*_pair(cfg, "env.stride_ratio", env.stride_ratio), "its env.stride_ratio"),
        "cadence_ratio": Range(*_pair(cfg, "env.cadence_ratio", env.cadence_ratio), "its env.cadence_ratio"),
        "kappa": Range(*gain, "its exo.kappa", UNITS["kappa"])
        if enabled
        else Range(0.0, 0.0, "it was trained with exo.enabled=false", UNITS["kappa"]),
        "delay": Range(*_pair(cfg, "exo.delay", exo.delay), "its exo.delay", UNITS["delay"]),
        "severity": Range(*sampled, f"its pathology.severity ({name})"),
    }


def limits(sim: DictConfig) -> dict[str, Range]:
    """What the simulation ``sim`` can apply at all, whatever the generator learned."""
    enabled = bool(OmegaConf.select(sim, "exo.enabled", default=True))
    _, preset, name, kind = _severity(sim)
    return {
        "stride_ratio": Range(*STRIDE_LIMIT, "the stride ratio limit"),
        "cadence_ratio": Range(*CADENCE_LIMIT, "the cadence ratio limit"),
        "kappa": Range(*KAPPA_LIMIT, "the exo gain limit", UNITS["kappa"])
        if enabled
        else Range(0.0, 0.0, "the simulation has no exo (exo.enabled=false)", UNITS["kappa"]),
        "delay": Range(*DELAY_LIMIT, "the exo delay limit", UNITS["delay"]),
        "severity": Range(*preset, f"the range of the '{name}' pathology preset")
        if kind != "none"
        else Range(
            *preset, f"the simulation's pathology is '{name}': it has no severity to set", absent=True
        ),
    }


def generator_ranges(generator: Any, sim: DictConfig) -> tuple[dict[str, Range], dict[str, Range]]:
    """(training ranges, limits) for rolling ``generator`` out in the simulation ``sim``."""
    stored = stored_config(generator)
    if stored is None:
        log.warning(
            "the generator stores no training config: its inputs are checked against this app's groups"
        )
    return training_ranges(stored if stored is not None else sim), limits(sim)


def _numbers(value: Any) -> list[float]:
    values = list(value) if isinstance(value, (list, tuple)) else [value]
    return [float(v) for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]


def _shown(value: Any) -> Any:
    return [float(v) for v in value] if isinstance(value, (list, tuple)) else float(value)


def check_inputs(
    inputs: Iterable[tuple[str, str, Any]],
    trained: Mapping[str, Range],
    hard: Mapping[str, Range],
    allow: bool,
) -> list[str]:
    """Check ``(input, key, value)`` triples (value: a number or a [low, high] pair; None/NaN = not
    given); returns the warnings of allowed extrapolation, raises :class:`ConfigError` otherwise."""
    warnings = []
    for name, key, value in inputs:
        numbers = _numbers(value)
        limit, seen = hard[name], trained[name]
        if limit.absent and numbers:
            raise ConfigError(f"{key}={_shown(value)!r} is not allowed; allowed: null ({limit.source})")
        if not all(limit.contains(v) for v in numbers):
            raise ConfigError(
                f"{key}={_shown(value)!r} is not allowed; allowed: values in {limit} ({limit.source})"
            )
        if all(seen.contains(v) for v in numbers):
            continue
        text = f"{key}={_shown(value)!r} is outside the generator's training range {seen} ({seen.source})"
        if not allow:
            raise ConfigError(f"{text}; allowed: values inside it, or {ALLOW_KEY}=true to extrapolate")
        warnings.append(f"{text}: extrapolating ({ALLOW_KEY}=true)")
    for text in warnings:
        log.warning("%s", text)
    return warnings
