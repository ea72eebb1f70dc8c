"""Train a gait data generator (PoseNet PPO + MCN): ``python train.py [group=option ...]``.

Thin Hydra entry point: composes ``conf/train.yaml``, validates it and hands it to the
library. See ``python train.py --help`` for the groups and ``--cfg job`` for the composed config.
A bad input is one line ``error: ...`` before any work (exoplore/apps/cli.py).
"""

import hydra
from omegaconf import DictConfig

from exoplore.apps.cli import launch
from exoplore.apps.train import run, validate_train  # exoplore.config stores train_schema


@hydra.main(config_path="conf", config_name="train", version_base="1.3")
def main(cfg: DictConfig) -> dict:
    return run(cfg)  # the last iteration's metrics and the generator's path, for sweepers


if __name__ == "__main__":
    launch(main, __file__, "train", validate_train, lock_run_dir=True)
