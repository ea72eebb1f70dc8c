"""Sample a CoT dataset from an exported gait data generator (Latin hypercube rollouts):
``python sample.py generator=PATH n_samples=5000 method=lhs seed=42 [bounds.kappa=[0,21]]``; resume a
killed run with the same command plus ``dataset_dir=PATH``. Writes the dataset (manifest + atomic
shards, read by ``optimize.py dataset.path=...``) and summary.json (see exoplore/optimize/sampling_app.py).
A bad input is one line ``error: ...`` before any rollout (exoplore/cli.py).
"""

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from exoplore.cli import launch, run_checked
from exoplore.optimize.sampling_app import check_sampling, run_sampling  # also stores sample_schema


@hydra.main(config_path="conf", config_name="sample", version_base="1.3")
def main(cfg: DictConfig) -> None:
    out = HydraConfig.get().runtime.output_dir
    run_checked(lambda: check_sampling(cfg, out), lambda plan: run_sampling(cfg, out, plan=plan))


if __name__ == "__main__":
    launch(main, __file__, "sample", check_sampling)
