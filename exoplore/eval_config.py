"""Typed schemas of the evaluation apps (``rollout.py``, ``pws.py``) and their validation.

Both primary configs (``conf/rollout.yaml``, ``conf/pws.yaml``) compose the training groups
(env, model, exo, reward, mee, pathology, ppo, mcn, logger) so a generator is evaluated on the
same simulation it was trained on, plus the keys below. The schemas extend
:class:`exoplore.config.TrainConfig`, so a typo in any key fails at composition; ranges are
checked in ``__post_init__`` by :func:`validate_eval`, which also hands the training part to
:func:`exoplore.apps.prepare` (registry-backed groups, torch threads).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf

from exoplore.config import TrainConfig, check

PWS_HUMAN = 1.25  # m/s, REFERENCE sec. 13 (the Alg. 1 target v_real)
SIM_GROUPS = ("env", "model", "exo", "reward", "mee", "pathology", "mcn")  # describe the simulation
# Groups that may be taken from the app instead of the generator: they change what is measured
# (the metabolic model of the CoT, the logged reward), never what the policy sees.
APP_GROUPS = ("mee", "reward")


@dataclass
class RolloutOptionsConfig:
    """Which cycles count and how long each rollout runs (REFERENCE sec. 8)."""

    skip_time: float = 3.0  # impl: the first 3 s are discarded
    skip_cycles: int = 5  # paper: discard 5 cycles ...
    n_cycles: int = 10  # ... and keep the next 10
    extra_cycles: int = 2  # margin simulated beyond skip + keep (the last, partial cycle)
    duration_s: float | None = None  # fixed rollout length; null = from the cycles and the cadence
    max_duration_dev: float | None = 0.2
    drop_last_cycle: bool = False
    min_cycles: int = 1
    phase0: float = 0.0  # initial gait phase of every rollout (deterministic start)
    batch_size: int | None = None  # sims per batch; null = env.num_envs

    def __post_init__(self) -> None:
        check(self.skip_time >= 0, "rollout.skip_time", self.skip_time, ">= 0 s")
        check(self.skip_cycles >= 0, "rollout.skip_cycles", self.skip_cycles, "an integer >= 0")
        check(self.n_cycles >= 1, "rollout.n_cycles", self.n_cycles, "an integer >= 1")
        check(self.extra_cycles >= 0, "rollout.extra_cycles", self.extra_cycles, "an integer >= 0")
        check(self.duration_s is None or self.duration_s > 0, "rollout.duration_s", self.duration_s,
              "> 0 s or null")
        check(self.max_duration_dev is None or self.max_duration_dev > 0, "rollout.max_duration_dev",
              self.max_duration_dev, "> 0 or null")
        check(1 <= self.min_cycles <= self.n_cycles, "rollout.min_cycles", self.min_cycles,
              f"an integer in [1, rollout.n_cycles={self.n_cycles}]")
        check(0.0 <= self.phase0 < 1.0, "rollout.phase0", self.phase0, "[0, 1) cycles")
        check(self.batch_size is None or self.batch_size >= 1, "rollout.batch_size", self.batch_size,
              "an integer >= 1 or null")


@dataclass
class VideoConfig:
    """Offscreen video of one rollout (exoplore/analysis/video.py)."""

    enabled: bool = False
    sample: int = 0  # index of the sample to film
    format: str = "mp4"  # mp4 (imageio-ffmpeg) | gif (pillow)
    fps: int = 25
    width: int = 640
    height: int = 480
    max_seconds: float | None = None  # film only the first seconds; null = all
    distance: float = 3.5  # camera distance (m), following the pelvis
    azimuth: float = 90.0  # deg; 90 = side view of a walk along +x
    elevation: float = -10.0

    def __post_init__(self) -> None:
        check(self.sample >= 0, "video.sample", self.sample, "a sample index >= 0")
        check(self.format in ("mp4", "gif"), "video.format", self.format, "'mp4' or 'gif'")
        check(1 <= self.fps <= 120, "video.fps", self.fps, "[1, 120]")
        check(16 <= self.width <= 4096 and 16 <= self.height <= 4096, "video.width/height",
              (self.width, self.height), "[16, 4096] pixels")
        check(self.max_seconds is None or self.max_seconds > 0, "video.max_seconds", self.max_seconds,
              "> 0 s or null")
        check(self.distance > 0, "video.distance", self.distance, "> 0 m")


@dataclass
class GeneratorSimConfig(TrainConfig):
    """The simulation of an app that rolls a generator out: the generator's stored groups
    (``config_from_generator``), except those named in ``groups_from_app``, e.g.
    ``groups_from_app=[mee] mee=umberger2010`` measures the CoT in joules with another model."""

    config_from_generator: bool = True  # simulate with the groups stored in the generator
    groups_from_app: list[str] = field(default_factory=list)  # of APP_GROUPS

    def __post_init__(self) -> None:
        super().__post_init__()
        bad = [g for g in self.groups_from_app if g not in APP_GROUPS]
        check(not bad, "groups_from_app", list(self.groups_from_app),
              f"a list of {', '.join(APP_GROUPS)} (the others change what the policy sees)")


@dataclass
class RolloutAppConfig(GeneratorSimConfig):
    """Root of ``conf/rollout.yaml``: roll a generator out on one or several gait samples."""

    generator: str = MISSING  # path of an exported generator (a training run's generator.pt)
    stride: float = 1.0  # stride ratio (x 1.34 m)
    cadence: float = 1.0  # cadence ratio (x 1/1.1 s)
    kappa: float = 0.0  # exo gain (N m)
    delay: float = 0.0  # exo delay (s)
    severity: float | None = None  # pathology severity; null = the pathology group's sampler
    allow_extrapolation: bool = False  # inputs outside the generator's training ranges: warn, not fail
    samples: Any = None  # list of {stride, cadence, kappa, delay, severity}; overrides the above
    rollout: RolloutOptionsConfig = field(default_factory=RolloutOptionsConfig)
    figures: bool = True
    video: VideoConfig = field(default_factory=VideoConfig)

    def __post_init__(self) -> None:
        super().__post_init__()
        check(self.samples is None or (isinstance(self.samples, list) and len(self.samples) > 0),
              "samples", self.samples,
              "null or a non-empty list of {stride, cadence, kappa, delay, severity}")


@dataclass
class PWSGridConfig:
    """The (L, f) grid of evalPWS as env ratios: lists (``{start, stop, num}`` also accepted)."""

    stride_ratio: Any = field(default_factory=lambda: [0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3])
    cadence_ratio: Any = field(default_factory=lambda: [0.75, 0.83, 0.91, 0.99, 1.07, 1.15, 1.23, 1.31])


@dataclass
class PWSAppConfig(GeneratorSimConfig):
    """Root of ``conf/pws.yaml``: evalPWS (Alg. 2) of one generator, or Alg. 1 over a multirun."""

    generator: str | None = None  # exported generator to evaluate
    select: str | None = None  # a training multirun dir: evalPWS per job, then pick (alpha, beta)
    recompute: bool = False  # select mode: redo jobs that already have a pws.json
    write_beside_generator: bool = False  # also write pws.json next to the generator
    grid: PWSGridConfig = field(default_factory=PWSGridConfig)
    kappa: float = 0.0  # Alg. 2 runs without assistance
    delay: float = 0.0
    severity: float | None = None
    allow_extrapolation: bool = False  # grid or exo outside the generator's training ranges: warn, not fail
    method: str = "argmin"  # argmin (paper) | quadratic | ralston
    bin_width: float | None = 0.05
    speed_from: str = "commanded"  # commanded (L, f of the grid, paper) | measured (from the cycles)
    v_real: float = PWS_HUMAN
    rollout: RolloutOptionsConfig = field(default_factory=RolloutOptionsConfig)
    figures: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        check((self.generator is None) != (self.select is None), "generator/select",
              (self.generator, self.select), "exactly one of generator=PATH or select=MULTIRUN_DIR")
        check(self.method in ("argmin", "quadratic", "ralston"), "method", self.method,
              "'argmin', 'quadratic' or 'ralston'")
        check(self.bin_width is None or self.bin_width > 0, "bin_width", self.bin_width, "> 0 m/s or null")
        check(self.speed_from in ("commanded", "measured"), "speed_from", self.speed_from,
              "'commanded' or 'measured'")
        check(math.isfinite(self.v_real) and self.v_real > 0, "v_real", self.v_real, "> 0 m/s")
        check(self.kappa >= 0, "kappa", self.kappa, ">= 0 N m")


def register_eval_schemas() -> None:
    store = ConfigStore.instance()
    store.store(name="rollout_schema", node=RolloutAppConfig)
    store.store(name="pws_schema", node=PWSAppConfig)


TRAIN_KEYS = tuple(f.name for f in dataclasses.fields(TrainConfig))


def train_view(cfg: DictConfig) -> DictConfig:
    """The training part of an eval config, typed as :class:`TrainConfig` (for ``prepare``)."""
    part = OmegaConf.masked_copy(cfg, [k for k in TRAIN_KEYS if k in cfg])
    return OmegaConf.merge(OmegaConf.structured(TrainConfig), part)


def validate_eval(cfg: DictConfig) -> Any:
    """Check every eval key and range, then validate the training groups and set the threads.

    Raises :class:`~exoplore.config.ConfigError` (or OmegaConf's error for a missing value); the
    apps print it as one line (exoplore/cli.py). The generator's contents and the training
    ranges are checked later, by the app's own checks (exoplore/eval_apps.py).
    """
    from pathlib import Path

    from exoplore.apps import prepare
    from exoplore.config import ConfigError

    obj = OmegaConf.to_object(cfg)
    generator = getattr(obj, "generator", None)
    if generator is not None and not Path(generator).is_file():
        raise ConfigError(f"generator={generator!r} is not a file; allowed: an exported generator "
                          "(a training run's generator.pt)")
    prepare(train_view(cfg))
    return obj


register_eval_schemas()
