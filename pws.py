"""Preferred walking speed of a generator (Alg. 2, evalPWS): ``python pws.py generator=PATH
[grid.stride_ratio=[..] grid.cadence_ratio=[..]]``; MEE (alpha, beta) selection (Alg. 1) over a
training multirun: ``python pws.py select=outputs/multirun/DATE/TIME``. Writes pws.json,
pws_points.csv and the speed-CoT figure (or the selection tables) into the Hydra run directory
(see exoplore/apps/pws.py). A bad input is one line ``error: ...`` (exoplore/apps/cli.py).
"""

from exoplore.apps.cli import task
from exoplore.apps.pws import check_pws, work  # also stores pws_schema

main = task(__file__, "pws", check_pws, work, list_or_mapping=("grid.stride_ratio", "grid.cadence_ratio"))

if __name__ == "__main__":
    main()
