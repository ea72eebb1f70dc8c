"""What the apps that roll a generator out share (``rollout.py``, ``pws.py``, ``sample.py``).

Their primary configs compose the training groups (exo, reward, mee, pathology, logger) over the
training schema's env, model, ppo and mcn, so a generator is evaluated on the same simulation it
was trained on; their schemas extend :class:`GeneratorSimConfig` (a
:class:`~exoplore.config.TrainConfig`), so a typo in any key fails at composition.
:func:`validate_eval` checks the ranges and hands the training part to
:func:`exoplore.apps.common.prepare`.

Simulation groups: with ``config_from_generator`` (default) the env/model/exo/reward/mee/
pathology/mcn groups come from the config the trainer stored in the generator
(``meta["config"]``), so the rollout matches training; ``env.num_envs`` and
``env.physics_threads`` always come from the app's config (they are machine settings), and so
do the groups listed in ``groups_from_app`` (``mee``, ``reward``: what is measured, not what the
policy sees). :func:`load_checked_generator`, :func:`simulation_config` and :func:`build_env`
are the one loader of a generator, its simulation and its env.

A generator is a file people share, so its stored config is data: the loader refuses one that
names code (``_target_``, a resolver; exoplore/registry.py) and checks its simulation groups
against today's schema and registries, each as one line naming the file.

A setting is used or refused, never recorded and ignored: with ``config_from_generator`` a
command-line override of a group the generator supplies (``mee=umberger2010``, ``exo.kappa=..``)
is an error that says how to use it (``groups_from_app=[mee]``, or ``config_from_generator=false``)
rather than a silent swap for the stored group (:func:`check_overrides_used`), and the run's
``.hydra/config.yaml`` is rewritten with the simulation groups the rollouts used
(:func:`record_simulation`), not the app's defaults they replaced.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from exoplore.apps.common import load_components, prepare
from exoplore.config import ConfigError, TrainConfig, check, typed_object, validate

log = logging.getLogger(__name__)

GENERATOR_FILE = "generator.pt"  # what exoplore.learn.trainer exports into its run dir
SIM_GROUPS = ("env", "model", "exo", "reward", "mee", "pathology", "mcn")  # describe the simulation
# Groups that may be taken from the app instead of the generator: they change what is measured
# (the metabolic model of the CoT, the logged reward), never what the policy sees.
APP_GROUPS = ("mee", "reward")
# where and how wide the simulation runs, not what it simulates: the app's values, not the generator's
MACHINE_ENV_KEYS = ("num_envs", "physics_threads", "physics_backend", "physics_device", "control_loop")


@dataclass
class RolloutOptionsConfig:
    """Which cycles count and how long each rollout runs (docs/method.md sec. 12)."""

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
        check(
            self.duration_s is None or self.duration_s > 0,
            "rollout.duration_s",
            self.duration_s,
            "> 0 s or null",
        )
        check(
            self.max_duration_dev is None or self.max_duration_dev > 0,
            "rollout.max_duration_dev",
            self.max_duration_dev,
            "> 0 or null",
        )
        check(
            1 <= self.min_cycles <= self.n_cycles,
            "rollout.min_cycles",
            self.min_cycles,
            f"an integer in [1, rollout.n_cycles={self.n_cycles}]",
        )
        check(0.0 <= self.phase0 < 1.0, "rollout.phase0", self.phase0, "[0, 1) cycles")
        check(
            self.batch_size is None or self.batch_size >= 1,
            "rollout.batch_size",
            self.batch_size,
            "an integer >= 1 or null",
        )


@dataclass
class GeneratorSimConfig(TrainConfig):
    """The simulation of an app that rolls a generator out: the generator's stored groups
    (``config_from_generator``), except those named in ``groups_from_app``, e.g.
    ``groups_from_app=[mee] mee=umberger2010`` measures the CoT in joules with another model."""

    config_from_generator: bool = True  # simulate with the groups stored in the generator
    # of APP_GROUPS, e.g. [mee] with mee=umberger2010: CoT in J/kg/m from another metabolic model
    groups_from_app: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        super().__post_init__()
        bad = [g for g in self.groups_from_app if g not in APP_GROUPS]
        check(
            not bad,
            "groups_from_app",
            list(self.groups_from_app),
            f"a list of {', '.join(APP_GROUPS)} (the others change what the policy sees)",
        )


TRAIN_KEYS = tuple(f.name for f in dataclasses.fields(TrainConfig))


def train_view(cfg: DictConfig) -> DictConfig:
    """The training part of an app config, typed as :class:`TrainConfig` (for ``prepare``)."""
    part = OmegaConf.masked_copy(cfg, [k for k in TRAIN_KEYS if k in cfg])
    return OmegaConf.merge(OmegaConf.structured(TrainConfig), part)


def validate_eval(cfg: DictConfig) -> Any:
    """Check every key and range of the app, then validate the training groups and set the threads.

    Raises :class:`~exoplore.config.ConfigError` (or OmegaConf's error for a missing value); the
    apps print it as one line (exoplore/apps/cli.py). The generator's contents and the training
    ranges are checked later, by the app's own checks.
    """
    obj = typed_object(cfg)
    generator = getattr(obj, "generator", None)
    if generator is not None and not Path(generator).is_file():
        raise ConfigError(
            f"generator={generator!r} is not a file; allowed: an exported generator "
            "(a training run's generator.pt)"
        )
    prepare(train_view(cfg))
    return obj


@dataclass
class EvalPlan:
    """What the checks of rollout.py / pws.py found: the loaded generator(s), the simulation, the
    samples and the warnings of allowed extrapolation (written into the app's outputs)."""

    generator: Any = None
    sim: DictConfig | None = None
    samples: list[dict] = field(default_factory=list)
    warnings: dict[str, list[str]] = field(default_factory=dict)  # generator path -> warnings
    sims: list[DictConfig] = field(default_factory=list)  # pws select: one per generator


def load_checked_generator(path: str | Path, key: str = "generator") -> Any:
    """The generator at ``path``; a file that is not one is a ConfigError naming ``key``."""
    from exoplore.learn.export import load_generator

    try:
        generator = load_generator(path)
    except ValueError as err:
        text = str(err).removeprefix(str(path)).lstrip()  # the message starts with the path
        raise ConfigError(f"{key}={str(path)!r} {text}") from None
    check_stored_groups(generator, f"{key}={str(path)!r}")
    return generator


def check_stored_groups(generator: Any, name: str) -> None:
    """The simulation groups of the generator's stored config checked as the command line's are
    (keys, types, ranges, registered names and their options), so a bad stored value is one
    line naming the file (``name``), not a failure inside the env."""
    from omegaconf.errors import OmegaConfBaseException

    from exoplore.apps.cli import message_of

    stored = generator.meta.get("config") if isinstance(getattr(generator, "meta", None), dict) else None
    if not stored:
        return
    load_components()
    trained = OmegaConf.create(stored)  # YAML text already checked to be data by the loader
    try:
        part = {g: trained[g] for g in SIM_GROUPS if g in trained}
        validate(OmegaConf.merge(OmegaConf.structured(TrainConfig), part))
    except (ValueError, KeyError, TypeError, OmegaConfBaseException) as err:
        raise ConfigError(f"{name} stores a training config that is not allowed: {message_of(err)}") from None


def simulation_config(cfg: DictConfig, generator) -> DictConfig:
    """The config to build the env from: this app's groups, or the generator's stored ones (a
    command-line override of one of those is refused: :func:`check_overrides_used`)."""
    sim = OmegaConf.create({k: OmegaConf.to_container(cfg[k], resolve=True) for k in SIM_GROUPS if k in cfg})
    sim.seed = int(cfg.seed)
    stored = generator.meta.get("config") if isinstance(getattr(generator, "meta", None), dict) else None
    if cfg.get("config_from_generator", True) and stored:
        check_overrides_used(cfg, getattr(generator, "source", None) or "the generator")
        trained = OmegaConf.create(stored) if isinstance(stored, str) else OmegaConf.create(dict(stored))
        for group in SIM_GROUPS:
            if group in trained and group not in cfg.get("groups_from_app", ()):
                sim[group] = OmegaConf.to_container(trained[group], resolve=True)
        for key in MACHINE_ENV_KEYS:
            sim.env[key] = cfg.env[key]
    elif cfg.get("config_from_generator", True):
        log.warning("the generator stores no training config; simulating with this app's groups")
    return sim


def check_overrides_used(cfg: DictConfig, source: str) -> None:
    """Refuse a command-line override (exoplore.apps.cli.task_overrides) of a simulation group that
    the generator at ``source`` supplies: it would be recorded in ``.hydra/config.yaml`` and not
    used. The machine keys (``env.num_envs``, ``env.physics_threads``) and the groups of
    ``groups_from_app`` are the app's own, so they pass."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    from exoplore.apps.cli import task_overrides

    own = set(cfg.get("groups_from_app") or ()) | {f"env.{k}" for k in MACHINE_ENV_KEYS}
    parser = OverridesParser.create()
    for text in task_overrides():
        try:
            (override,) = parser.parse_overrides([text])
        except Exception:  # noqa: BLE001 - Hydra has parsed it already; nothing to refuse here
            continue
        key = override.key_or_group
        group = key.split(".")[0].split("@")[0]
        if group not in SIM_GROUPS or group in own or key in own:
            continue
        how = f"groups_from_app=[{group}] {text} to simulate with it, or " if group in APP_GROUPS else ""
        raise ConfigError(
            f"{text} is not allowed with config_from_generator=true: the simulation takes its "
            f"{group} group from {source}, so the setting would not be used; allowed: {how}"
            "config_from_generator=false (every simulation group from this app's config)"
        )


def record_simulation(cfg: DictConfig, sims: Sequence[DictConfig]) -> None:
    """Rewrite this Hydra job's ``.hydra/config.yaml`` with the simulation groups it used.

    Hydra records the composed config before the task runs, so with ``config_from_generator``
    it would name the app's default ``mee``, ``exo``, ... that the generator's stored groups
    replaced. The record keeps every other key (resolved, as it was used) and takes each
    simulation group from ``sims`` (the groups of every generator of the run); a group that
    differs between generators (pws.py select=) is left out, each job's pws.json has its own."""
    from hydra.core.hydra_config import HydraConfig

    from exoplore.atomic import atomic_write

    if not sims or not cfg.get("config_from_generator", True) or not HydraConfig.initialized():
        return
    hydra = HydraConfig.get()
    if hydra.output_subdir is None:
        return
    path = Path(hydra.runtime.output_dir) / str(hydra.output_subdir) / "config.yaml"
    if not path.is_file():
        return
    record = OmegaConf.to_container(cfg, resolve=True)
    differ = []
    for group in SIM_GROUPS:
        values = [OmegaConf.to_container(s[group], resolve=True) for s in sims if group in s]
        if values and all(v == values[0] for v in values):
            record[group] = values[0]
        elif values:
            record.pop(group, None)
            differ.append(group)
    note = f"; {', '.join(differ)}: each generator's own (they differ)" if differ else ""
    text = (
        "# The simulation groups (" + ", ".join(SIM_GROUPS) + ") are those the rollouts used: "
        f"with config_from_generator=true, the ones the generator stores{note} (exoplore/apps/generator.py)\n"
        + OmegaConf.to_yaml(OmegaConf.create(record))
    )
    atomic_write(path, lambda f: f.write(text.encode()))


def check_gait_inputs(
    cfg: DictConfig, generator: Any, sim: DictConfig, inputs: list[tuple[str, str, Any]]
) -> list[str]:
    """``(input, key, value)`` against the generator's training ranges and the limits of ``sim``
    (exoplore/rollout/ranges.py); returns the warnings of allowed extrapolation."""
    from exoplore.rollout.ranges import check_inputs, generator_ranges

    trained, hard = generator_ranges(generator, sim)
    return check_inputs(inputs, trained, hard, bool(cfg.get("allow_extrapolation", False)))


def build_env(generator: Any, sim: DictConfig, batch: int, horizon_s: float):
    """The evaluation env of ``generator`` on ``sim`` (``batch`` sims, seeded with ``sim.seed``)."""
    from exoplore.rollout.runner import build_eval_env

    return build_eval_env(generator, sim, batch, horizon_s, seed=int(sim.seed))
