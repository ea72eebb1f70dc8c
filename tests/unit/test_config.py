"""The real config tree composes for every option of every group, and bad configs fail early."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from exoplore.apps.common import load_components
from exoplore.config import ConfigError, train_config, validate

CONF_DIR = Path(__file__).resolve().parents[2] / "conf"


def train_groups():
    """The groups named in train.yaml's defaults list (others belong to other apps)."""
    defaults = yaml.safe_load((CONF_DIR / "train.yaml").read_text())["defaults"]
    names = [next(iter(d)).replace("optional ", "") for d in defaults if isinstance(d, dict)]
    return sorted(n for n in names if not n.startswith("hydra"))


GROUPS = train_groups()


def options(group):
    return sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))


@pytest.mark.parametrize("group,option", [(g, o) for g in GROUPS for o in options(g)], ids=lambda x: str(x))
def test_every_option_composes_and_validates(compose, group, option):
    load_components()
    cfg = compose([f"{group}={option}"])
    validate(cfg)


def error_chain(exc: BaseException) -> list[BaseException]:
    """Hydra wraps OmegaConf's error (which carries the key) as the cause: all of them."""
    chain = []
    while exc is not None:
        chain.append(exc)
        exc = exc.__cause__ or exc.__context__
    return chain


def test_added_unknown_key_is_refused_by_validate(compose):
    cfg = compose(["+env.num_envz=3"])
    with pytest.raises(ConfigError, match="unknown config key 'env.num_envz'; allowed keys here: num_envs"):
        validate(cfg)


def test_the_schema_types_a_setting(compose):
    """env.num_envs is an int in the schema: a string is refused at composition, naming the key."""
    from omegaconf.errors import ValidationError

    with pytest.raises(Exception) as err:
        compose(["env.num_envs=abc"])
    errors = error_chain(err.value)
    assert any(isinstance(e, ValidationError) and e.full_key == "env.num_envs" for e in errors)


@pytest.mark.parametrize(
    "override,message",
    [
        (
            "exo.delay=[0.0,0.7]",
            r"exo.delay=\[0.0, 0.7\] is not allowed; allowed: values in \[0.0, 0.5\]",
        ),
        (
            "exo.kappa=[-1.0,21.0]",
            r"exo.kappa=\[-1.0, 21.0\] is not allowed; allowed: values in \[0.0, 100",
        ),
        (
            "exo.kappa=[21.0,0.0]",
            r"exo.kappa=\[21.0, 0.0\] is not allowed; allowed: a \[low, high\] pair",
        ),
        ("ppo.lr=-0.1", r"ppo.lr=-0.1 is not allowed; allowed: > 0"),
        (
            "env.control_hz=33",
            r"env.control_hz=33 is not allowed; allowed: a positive divisor of env.sim_hz=500",
        ),
        (
            "logger.backend=tensorboard",
            r"logger.backend='tensorboard' is not allowed; allowed: 'csv', 'wandb'",
        ),
    ],
)
def test_out_of_range_fails_before_work(compose, override, message):
    cfg = compose([override])
    with pytest.raises(ConfigError, match=message):
        validate(cfg)


def test_thread_counts_default_to_the_cores_of_this_machine(compose, monkeypatch):
    import os

    from exoplore.config import cpu_cores, resolve_threads

    cfg = validate(compose([]))
    assert cfg.env.physics_threads == cfg.update_threads == "auto"
    assert cpu_cores() >= 1
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(64)), raising=False)  # 64 cores
    assert cpu_cores() == resolve_threads("auto") == 64 and resolve_threads(3) == 3
    assert validate(compose(["env.physics_threads=4", "update_threads=1"])).env.physics_threads == 4


def test_a_stored_config_under_an_old_key_name_is_refused_naming_it():
    # exo.gain_nm was renamed exo.kappa; the shipped files store today's names (test_shipped_model)
    from omegaconf.errors import ConfigKeyError

    with pytest.raises(ConfigKeyError) as err:
        train_config("exo: {enabled: true, gain_nm: [0.0, 15.0]}")
    assert err.value.key == "gain_nm"
    assert train_config("exo: {enabled: true, kappa: [0.0, 15.0]}").exo.kappa == [0.0, 15.0]
