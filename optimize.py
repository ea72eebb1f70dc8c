"""Fit the CoT surrogate and find the optimal exoskeleton (kappa, dt) per walking speed.

    python optimize.py dataset.path=outputs/.../cot_dataset            # a dataset from sample.py
    python optimize.py dataset.path=synthetic surrogate.epochs=300     # stand-in landscape
    python optimize.py surrogate_loss=mse optimizer.name=adam optimizer.n_starts=256

Writes optimum.csv, landscape.png/.csv, optimum_vs_speed.png/.csv, surrogate.pt and
summary.json into the Hydra run directory (see exoplore/optimize/pipeline.py). Every setting and
the dataset are checked before the fit; a bad one is one line ``error: ...`` (exoplore/cli.py).
"""

from __future__ import annotations

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

import exoplore.optimize.app_config  # noqa: F401  (stores optimize_schema)
from exoplore.cli import launch, run_checked


@hydra.main(version_base="1.3", config_path="conf", config_name="optimize")
def main(cfg: DictConfig) -> None:
    from exoplore.optimize.pipeline import check_app, run

    out = HydraConfig.get().runtime.output_dir
    run_checked(lambda: check_app(cfg), lambda checked: run(checked.settings, out, checked))


if __name__ == "__main__":
    launch(main, __file__, "optimize", "exoplore.optimize.pipeline:check_app")
