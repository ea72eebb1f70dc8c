"""The surrogate against the direct exo landscape: does it predict the CoT change that rollouts measured?

The direct landscape (``exo_landscape.csv`` of report.py, exoplore/analysis/exo_landscape.py) holds,
per gait and (kappa, delay), the CoT change against the same gait's ``kappa = 0`` rollouts, averaged
over start phases with a standard error. The surrogate's counterpart is
``100 (y_hat(gait, kappa, delay) / y_hat(gait, 0, 0) - 1)``. Rows outside the dataset's box are
kept (marked ``in_box = 0``) but left out of the summary, since there the surrogate extrapolates.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from exoplore.constants import CONTROL_KEYS
from exoplore.optimize.lhs import Box

REQUIRED = (*CONTROL_KEYS, "cot_change_pct_mean", "cot_change_pct_se")
TEXT_COLUMNS = ("cot_per_kg_unit",)  # report.py's: the unit of the absolute CoT columns


def read_landscape(path: str | Path) -> list[dict[str, float]]:
    """The rows of an ``exo_landscape.csv`` as numbers (empty or 'nan' cells are NaN), without its
    text columns (:data:`TEXT_COLUMNS`)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"check_landscape={str(path)!r}: no such file (need an exo_landscape.csv)")
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        missing = [c for c in REQUIRED if c not in (reader.fieldnames or [])]
        if missing:
            raise ValueError(f"{path}: not an exo_landscape.csv; it lacks the column(s) {missing}")
        rows = []
        for i, row in enumerate(reader, start=2):
            try:
                rows.append(
                    {
                        k: float(v) if v not in ("", None) else math.nan
                        for k, v in row.items()
                        if k not in TEXT_COLUMNS
                    }
                )
            except ValueError:
                raise ValueError(f"{path}, line {i}: a cell is not a number: {row}") from None
    if not rows:
        raise ValueError(f"{path}: the landscape has no rows")
    return rows


def compare_with_landscape(
    model,
    rows: Sequence[Mapping[str, float]],
    bounds: Mapping | Box,
    conditions: Mapping[str, float] | None = None,
) -> list[dict[str, float]]:
    """One row per landscape cell: its gait, kappa, delay, ``direct_pct``, ``direct_se_pct``,
    ``surrogate_pct`` and ``in_box`` (1 when the cell lies inside ``bounds``)."""
    box = Box.from_mapping(bounds)
    conditions = dict(conditions or {})
    points = []
    for row in rows:
        point = {k: float(row[k]) for k in CONTROL_KEYS}
        for name in model.input_names:
            if name not in point:
                point[name] = (
                    float(conditions[name]) if name in conditions else float(row.get(name, math.nan))
                )
        points.append(point)
    assisted = np.array([[p[n] for n in model.input_names] for p in points])
    unassisted = np.array([[{**p, "kappa": 0.0, "delay": 0.0}[n] for n in model.input_names] for p in points])
    change = 100 * (model.predict(assisted) / model.predict(unassisted) - 1)
    unit = box.to_unit(np.array([[p[n] for n in box.names] for p in points]))
    inside = np.all((unit >= -1e-9) & (unit <= 1 + 1e-9), axis=1)
    return [
        {
            **{k: p[k] for k in CONTROL_KEYS},
            "direct_pct": float(row["cot_change_pct_mean"]),
            "direct_se_pct": float(row["cot_change_pct_se"]),
            "surrogate_pct": float(c),
            "in_box": int(i),
        }
        for p, row, c, i in zip(points, rows, change, inside, strict=True)
    ]


def agreement(rows: Sequence[Mapping[str, float]]) -> dict[str, float]:
    """Over the in-box rows: their count, the RMS of surrogate - direct (percentage points), the
    Pearson correlation and the fraction of cells whose change has the same sign."""
    inside = [r for r in rows if r["in_box"]]
    direct = np.array([r["direct_pct"] for r in inside])
    surrogate = np.array([r["surrogate_pct"] for r in inside])
    n = len(inside)
    return {
        "n_cells": n,
        "rms_diff_pct": float(np.sqrt(np.mean((surrogate - direct) ** 2))) if n else math.nan,
        "pearson_r": float(np.corrcoef(direct, surrogate)[0, 1]) if n > 2 else math.nan,
        "same_sign": float(np.mean(np.sign(direct) == np.sign(surrogate))) if n else math.nan,
    }


def plot_comparison(rows: Sequence[Mapping[str, float]], path: str | Path) -> Path:
    """Surrogate against direct change, one point per cell (error bar: 2 SE), the diagonal drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    fig, ax = plt.subplots(figsize=(5, 5))
    styles = ((1, {"fmt": "o", "label": "in the dataset's box"}), (0, {"fmt": "x", "label": "outside"}))
    for inside, style in styles:
        sel = [r for r in rows if r["in_box"] == inside]
        if sel:
            ax.errorbar(
                [r["direct_pct"] for r in sel],
                [r["surrogate_pct"] for r in sel],
                xerr=[2 * r["direct_se_pct"] if math.isfinite(r["direct_se_pct"]) else 0 for r in sel],
                alpha=0.8,
                **style,
            )
    values = [v for r in rows for v in (r["direct_pct"], r["surrogate_pct"]) if math.isfinite(v)]
    lo, hi = min(values + [0.0]) - 1, max(values + [0.0]) + 1
    ax.plot([lo, hi], [lo, hi], "k--", lw=1)
    ax.axhline(0, color="0.7", lw=0.8)
    ax.axvline(0, color="0.7", lw=0.8)
    ax.set_xlabel("direct: CoT change vs kappa = 0 (%, rollouts, +- 2 SE)")
    ax.set_ylabel("surrogate: CoT change vs kappa = 0 (%)")
    ax.set_title("surrogate vs direct exo landscape")
    ax.legend(loc="upper left")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
