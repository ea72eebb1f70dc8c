"""Gather Hydra sweep directories into the paper's tables and figures:
``python report.py sweeps=outputs/experiments/mee_search/train [label_by=[mee.alpha,mee.beta]]``.
Failed and missing jobs are listed (sweep_summary.csv, report.json), never fatal; a sweep dir
that is missing or holds no job is an error (one line, exoplore/apps/cli.py). Writes into the Hydra
run directory (see exoplore/apps/report.py).
"""

import hydra
from omegaconf import DictConfig

from exoplore.apps.cli import launch
from exoplore.apps.report import check_report, run  # also stores report_schema


@hydra.main(config_path="conf", config_name="report", version_base="1.3")
def main(cfg: DictConfig) -> None:
    run(cfg)


if __name__ == "__main__":
    launch(main, __file__, "report", check_report)
