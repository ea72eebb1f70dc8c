"""exoplore/constants.py: the copies that still hold a value of their own agree with it."""

from __future__ import annotations

from pathlib import Path

from omegaconf import OmegaConf

from exoplore import config, constants
from exoplore.optimize.lhs import DEFAULT_BOUNDS
from exoplore.sim import exo_controller

CONF = Path(__file__).resolve().parents[1] / "conf"


def test_limits_and_unit_gain_agree_with_the_config_schema_and_the_exo_controller():
    for name in ("STRIDE_LIMIT", "CADENCE_LIMIT", "KAPPA_LIMIT", "DELAY_LIMIT"):
        assert getattr(config, name) == getattr(constants, name), name
    assert exo_controller.KAPPA_PER_UNIT_GAIN == constants.KAPPA_PER_UNIT_GAIN


def test_the_default_sampling_box_is_the_training_range_of_the_shipped_config():
    env, exo = OmegaConf.load(CONF / "env" / "walk.yaml"), OmegaConf.load(CONF / "exo" / "gems.yaml")
    trained = {
        "stride_ratio": env.stride_ratio,
        "cadence_ratio": env.cadence_ratio,
        "kappa": exo.kappa,
        "delay": exo.delay,
    }
    assert {k: tuple(v) for k, v in trained.items()} == DEFAULT_BOUNDS
    assert tuple(DEFAULT_BOUNDS) == constants.CONTROL_KEYS
