"""Sample a CoT dataset from an exported gait data generator (Latin hypercube rollouts):
``python sample.py generator=PATH n_samples=5000 method=lhs seed=42 [bounds.kappa=[0,21]]``; resume a
killed run with the same command plus ``dataset_dir=PATH``. Writes the dataset (manifest + atomic
shards, read by ``optimize.py dataset.path=...``) and summary.json (see exoplore/apps/sample.py).
A bad input is one line ``error: ...`` before any rollout (exoplore/apps/cli.py).
"""

from exoplore.apps.cli import task
from exoplore.apps.sample import check_sampling, check_task, work  # also stores sample_schema

main = task(__file__, "sample", check_task, work, precheck=check_sampling, lock_run_dir=True)

if __name__ == "__main__":
    main()
