"""exoplore/constants.py: the paper's training ranges it holds are the shipped config's."""

from __future__ import annotations

from pathlib import Path

from omegaconf import OmegaConf

from exoplore import constants
from exoplore.optimize.lhs import DEFAULT_BOUNDS

CONF = Path(__file__).resolve().parents[2] / "conf"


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
