"""Fit the CoT surrogate and find the optimal exoskeleton (kappa, dt) per walking speed.

    python optimize.py dataset.path=outputs/.../cot_dataset            # a dataset from sample.py
    python optimize.py dataset.path=synthetic surrogate.epochs=300     # stand-in landscape
    python optimize.py surrogate_loss=mse optimizer.name=adam optimizer.n_starts=256

Writes optimum.csv, landscape.png/.csv, optimum_vs_speed.png/.csv, surrogate.pt and
summary.json into the Hydra run directory (see exoplore/apps/optimize.py). Every setting and
the dataset are checked before the fit; a bad one is one line ``error: ...`` (exoplore/apps/cli.py).
"""

from __future__ import annotations

from exoplore.apps.cli import task
from exoplore.apps.optimize import check_app, work  # also stores optimize_schema

main = task(__file__, "optimize", check_app, work, list_or_mapping=("speeds",))

if __name__ == "__main__":
    main()
