"""Shared test setup: one torch thread (2-core machines), compose helpers for the real conf/."""

from __future__ import annotations

import pytest
import torch

from tests.helpers import CONF_DIR

torch.set_num_threads(1)


@pytest.fixture
def compose():
    """``compose(overrides, config_name="train")`` on the project's real config tree."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    import exoplore.config  # noqa: F401  (stores the schema in Hydra's ConfigStore)

    def _compose(overrides=(), config_name="train"):
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            return hydra_compose(config_name=config_name, overrides=list(overrides))

    return _compose


@pytest.fixture(scope="session")
def generator_path(tmp_path_factory):
    """An untrained smoke-size generator export (fixed weights): it falls within about 1 s."""
    from hydra import compose, initialize_config_dir

    import exoplore.config  # noqa: F401
    from tests.helpers import make_generator

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("train", ["experiment=smoke", "env.physics_threads=1"])
    path = tmp_path_factory.mktemp("job") / "generator.pt"
    make_generator(cfg, path)
    return path
