"""Evaluation: similarity metrics, human references, evalPWS / MEE selection, figures.

``figures`` (matplotlib) is not imported here; import ``exoplore.analysis.figures`` when needed.
"""

from exoplore.analysis.metrics import DTWResult, compare, compare_curves, dtw, ndtw, nrmse, pearson_r
from exoplore.analysis.pws import (
    PWS_FILE,
    MEESelection,
    PWSFitError,
    PWSResult,
    benefit_table,
    eval_pws,
    eval_pws_grid,
    metabolic_reduction_rate,
    read_pws_json,
    select_mee_params,
    write_pws_json,
    write_selection,
)
from exoplore.analysis.references import (
    PWS_HUMAN,
    CycleReference,
    ReferenceFormatError,
    SpeedReference,
    builtin_speed_reference,
    load_cycle_csv,
    load_speed_csv,
    ralston_cot,
    ralston_from_minimum,
    ralston_minimum,
)

__all__ = [
    "PWS_FILE",
    "PWS_HUMAN",
    "CycleReference",
    "DTWResult",
    "MEESelection",
    "PWSFitError",
    "PWSResult",
    "ReferenceFormatError",
    "SpeedReference",
    "benefit_table",
    "builtin_speed_reference",
    "compare",
    "compare_curves",
    "dtw",
    "eval_pws",
    "eval_pws_grid",
    "load_cycle_csv",
    "load_speed_csv",
    "metabolic_reduction_rate",
    "ndtw",
    "nrmse",
    "pearson_r",
    "ralston_cot",
    "ralston_from_minimum",
    "ralston_minimum",
    "read_pws_json",
    "select_mee_params",
    "write_pws_json",
    "write_selection",
]
