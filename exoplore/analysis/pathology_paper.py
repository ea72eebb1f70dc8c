"""The paper's pathology results, beside ours (``study.py``'s ``pathology_paper.csv|md``).

From the paper (Sec. "Optimal exoskeleton gain trends in pathological gait" and its appendix
table "R^2 values for linear fits of optimal gain across pathology severities", four seeds each):
the optimal gain rises with severity for crouch and calcaneal (group A), falls for equinus and
waddling (group B), and has no clear trend for foot drop; calcaneal trained without r_HEI lands in
group B (falling), "despite maintaining strong linearity".

Our trend of one fit: ``rises`` / ``falls`` by the sign of the gain-severity slope when the slope
is significant (p < :data:`TREND_P`, scipy's linregress over the study's severity grid), else
``none`` (our rule; the paper names no test).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

TREND_P = 0.05
PAPER: dict[str, dict[str, Any]] = {
    "crouch": {"r2": (0.949, 0.611, 0.875, 0.956), "trend": "rises"},
    "calcaneal": {"r2": (0.944, 0.589, 0.885, 0.845), "trend": "rises"},
    "equinus": {"r2": (0.972, 0.914, 0.787, 0.941), "trend": "falls"},
    "waddling": {"r2": (0.574, 0.930, 0.991, 0.825), "trend": "falls"},
    "footdrop": {"r2": (0.509, 0.711, 0.808, 0.321), "trend": "none"},
    "calcaneal_nohei": {"r2": (0.819, 0.845, 0.923, 0.708), "trend": "falls"},
}


def trend_of(slope: float, pvalue: float) -> str:
    """``rises`` / ``falls`` for a significant slope, ``none`` otherwise (module docstring)."""
    if not (np.isfinite(pvalue) and pvalue < TREND_P):
        return "none"
    return "rises" if slope > 0 else "falls"


def comparison_rows(fits: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One row per fit (``study.py``'s ``pathology_fits.csv`` rows): ours beside the paper's row
    of the same name (presets the paper does not have get empty paper columns)."""
    rows = []
    for f in fits:
        paper = PAPER.get(str(f["preset"]))
        ours = trend_of(float(f["slope"]), float(f["pvalue"]))
        r2 = paper["r2"] if paper else ()
        rows.append(
            {
                "row": f["preset"],
                "seed": f["seed"],
                "r2": float(f["r2"]),
                "slope_nm_per_unit": float(f["slope"]),
                "pvalue": float(f["pvalue"]),
                "trend": ours,
                "paper_r2_mean": float(np.mean(r2)) if r2 else float("nan"),
                "paper_r2_min": min(r2) if r2 else float("nan"),
                "paper_r2_max": max(r2) if r2 else float("nan"),
                "paper_trend": paper["trend"] if paper else "",
                "agrees": (ours == paper["trend"]) if paper else "",
            }
        )
    return rows


def comparison_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """:func:`comparison_rows` as the results page's table."""
    columns = ["row", "seed", "R^2", "slope (N m per unit)", "p", "trend"]
    columns += ["paper R^2 (4 seeds: mean, range)", "paper trend", "agrees"]
    lines = ["| " + " | ".join(columns) + " |", "|---" * len(columns) + "|"]
    for r in rows:
        paper = (
            f"{r['paper_r2_mean']:.3f} ({r['paper_r2_min']:.3f}-{r['paper_r2_max']:.3f})"
            if r["paper_trend"]
            else "-"
        )
        agrees = {True: "yes", False: "**no**", "": "-"}[r["agrees"]]
        lines.append(
            f"| {r['row']} | {r['seed']} | {r['r2']:.3f} | {r['slope_nm_per_unit']:+.1f} | {r['pvalue']:.3g} "
            f"| {r['trend']} | {paper} | {r['paper_trend'] or '-'} | {agrees} |"
        )
    return "\n".join(lines) + "\n"
