"""exoplore/constants.py: the paper's training ranges it holds are the shipped config's."""

from __future__ import annotations

from exoplore import constants
from exoplore.config import train_config
from exoplore.optimize.lhs import DEFAULT_BOUNDS


def test_the_default_sampling_box_is_the_training_range_of_the_shipped_config(compose):
    typed = train_config(compose(["exo=gems"]))  # conf/train.yaml: the schema's env and exo ranges
    env, exo = typed.env, typed.exo
    trained = {
        "stride_ratio": env.stride_ratio,
        "cadence_ratio": env.cadence_ratio,
        "kappa": exo.kappa,
        "delay": exo.delay,
    }
    assert {k: tuple(v) for k, v in trained.items()} == DEFAULT_BOUNDS
    assert tuple(DEFAULT_BOUNDS) == constants.CONTROL_KEYS
