"""Preferred walking speed of a generator (Alg. 2, evalPWS): ``python pws.py generator=PATH
[grid.stride_ratio=[..] grid.cadence_ratio=[..]]``; MEE (alpha, beta) selection (Alg. 1) over a
training multirun: ``python pws.py select=outputs/multirun/DATE/TIME``. Writes pws.json,
pws_points.csv and the speed-CoT figure (or the selection tables) into the Hydra run directory
(see exoplore/eval_apps.py). A bad input is one line ``error: ...`` (exoplore/cli.py).
"""

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

import exoplore.eval_config  # noqa: F401  (stores pws_schema)
from exoplore.cli import launch, run_checked


@hydra.main(config_path="conf", config_name="pws", version_base="1.3")
def main(cfg: DictConfig) -> None:
    from exoplore.eval_apps import check_pws, run_pws

    out = HydraConfig.get().runtime.output_dir
    run_checked(lambda: check_pws(cfg), lambda plan: run_pws(cfg, out, plan=plan))


if __name__ == "__main__":
    launch(main, __file__, "pws", "exoplore.eval_apps:check_pws")
