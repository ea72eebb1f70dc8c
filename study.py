"""Pathology-severity study: optimal exo gain vs severity per preset and seed, with R^2 and CoT CV.

    python study.py 'datasets={crouch: [DIR1, DIR2], waddling: [DIR3]}' surrogate.epochs=2000

Each DIR is a CoT dataset from sample.py with a pathology generator (a severity input). Writes the
table, figures and summary into the Hydra run directory (see exoplore/optimize/pathology_study.py).
Every dataset and setting is checked before the first fit; a bad one is one line ``error: ...``.
"""

from __future__ import annotations

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

import exoplore.optimize.app_config  # noqa: F401  (stores study_schema)
from exoplore.cli import launch, run_checked


@hydra.main(version_base="1.3", config_path="conf", config_name="study")
def main(cfg: DictConfig) -> None:
    from exoplore.optimize.pathology_study import check_app, pathology_study

    out = HydraConfig.get().runtime.output_dir
    run_checked(lambda: check_app(cfg), lambda plan: pathology_study(out_dir=out, **plan))


if __name__ == "__main__":
    launch(main, __file__, "study", "exoplore.optimize.pathology_study:check_app")
