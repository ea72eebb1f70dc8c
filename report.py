"""Gather Hydra sweep directories into the paper's tables and figures:
``python report.py sweeps=outputs/experiments/mee_search/train [label_by=[mee.alpha,mee.beta]]``.
Failed and missing jobs are listed (sweep_summary.csv, report.json), never fatal; a sweep dir
that is missing or holds no job is an error (one line, exoplore/apps/cli.py). Writes into the Hydra
run directory (see exoplore/apps/report.py).
"""

from exoplore.apps.cli import task
from exoplore.apps.report import check_report, work  # also stores report_schema

main = task(__file__, "report", check_report, work)

if __name__ == "__main__":
    main()
