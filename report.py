"""Gather Hydra sweep directories into the paper's tables and figures:
``python report.py sweeps=outputs/experiments/mee_search/train [label_by=[mee.alpha,mee.beta]]``.
Failed and missing jobs are listed (sweep_summary.csv, report.json), never fatal; a sweep dir
that is missing or holds no job is an error (one line, exoplore/cli.py). Writes into the Hydra
run directory (see exoplore/report.py).
"""

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from exoplore.cli import launch, run_checked
from exoplore.report import build_report, check_report  # also stores report_schema


@hydra.main(config_path="conf", config_name="report", version_base="1.3")
def main(cfg: DictConfig) -> None:
    out = HydraConfig.get().runtime.output_dir
    run_checked(lambda: check_report(cfg), lambda kwargs: build_report(out_dir=out, **kwargs))


if __name__ == "__main__":
    launch(main, __file__, "report", check_report)
