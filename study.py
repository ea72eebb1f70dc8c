"""Pathology-severity study: optimal exo gain vs severity per preset and seed, with R^2 and CoT CV.

    python study.py 'datasets={crouch: [DIR1, DIR2], waddling: [DIR3]}' surrogate.epochs=2000

Each DIR is a CoT dataset from sample.py with a pathology generator (a severity input). Writes the
table, figures and summary into the Hydra run directory (see exoplore/apps/study.py).
Every dataset and setting is checked before the first fit; a bad one is one line ``error: ...``.
"""

from __future__ import annotations

from exoplore.apps.cli import task
from exoplore.apps.study import check_app, work  # also stores study_schema

main = task(__file__, "study", check_app, work)

if __name__ == "__main__":
    main()
