"""Train a gait data generator (PoseNet PPO + MCN): ``python train.py [group=option ...]``.

Thin entry point (exoplore.apps.cli.task): composes ``conf/train.yaml``, validates it and hands
it to the library. See ``python train.py --help`` for the groups and ``--cfg job`` for the composed config.
A bad input is one line ``error: ...`` before any work (exoplore/apps/cli.py).
"""

from exoplore.apps.cli import task
from exoplore.apps.train import validate_train, work  # exoplore.config stores train_schema

# returns the last iteration's metrics and the generator's path, for sweepers
main = task(__file__, "train", validate_train, work, lock_run_dir=True)

if __name__ == "__main__":
    main()
