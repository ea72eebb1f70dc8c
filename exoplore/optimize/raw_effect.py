"""The exo's effect on CoT read straight from a CoT dataset, without the surrogate: a second method.

An LHS dataset varies gait and exo together, and the gait moves the CoT more (+-20% at one speed)
than the exo does, so a surrogate's flat or sloped (kappa, delay) directions are worth checking
against the samples themselves. The estimate is an ordinary least-squares fit of

    log CoT = P(stride_ratio, cadence_ratio) + sum_b beta_b * (kappa / kappa_max) * [delay in bin b]

with ``P`` a full polynomial of degree ``gait_degree`` in the two gait ratios (the gait's effect)
and one exo slope per delay bin. Assumed (and only that): the exo's effect is linear in kappa and
the same at every gait within a bin. Per bin: the CoT change at the full gain,
``100 (exp(beta_b) - 1)`` %, with its standard error by the delta method; a bin whose change is
negative beyond two SE says the dataset holds a benefit the optimiser should see.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from exoplore.constants import CONTROL_KEYS

COLUMNS = (*CONTROL_KEYS, "cot")  # what the fit reads from the dataset


def gait_polynomial(stride: np.ndarray, cadence: np.ndarray, degree: int) -> np.ndarray:
    """``(n, (d+1)(d+2)/2)``: every ``stride^i cadence^j`` with ``i + j <= degree``."""
    return np.stack([stride**i * cadence**j for i in range(degree + 1) for j in range(degree + 1 - i)], 1)


def exo_effect_by_delay(
    columns: Mapping[str, np.ndarray],
    delay_edges: Sequence[float],
    kappa_max: float,
    gait_degree: int = 3,
) -> list[dict[str, float]]:
    """One row per delay bin ``[edges[b], edges[b+1])`` (the last bin includes its upper edge):
    ``delay_lo, delay_hi, n, change_pct, change_se_pct`` (the change at ``kappa = kappa_max``),
    plus ``residual_sd`` (of log CoT, the fit's noise and misfit) on every row."""
    missing = [k for k in COLUMNS if k not in columns]
    if missing:
        raise ValueError(f"the dataset has no column(s) {missing}; need {list(COLUMNS)}")
    edges = np.asarray(delay_edges, dtype=float)
    if edges.ndim != 1 or edges.size < 2 or np.any(np.diff(edges) <= 0):
        raise ValueError(f"delay_edges={list(delay_edges)} is not allowed; need >= 2 increasing values")
    if not kappa_max > 0:
        raise ValueError(f"kappa_max={kappa_max!r} is not allowed; need > 0 (the box's largest gain)")
    s, c, k, d, cot = (np.asarray(columns[name], dtype=float) for name in COLUMNS)
    ok = np.isfinite(cot) & (cot > 0)
    s, c, k, d, y = s[ok], c[ok], k[ok], d[ok], np.log(cot[ok])
    gait = gait_polynomial(s, c, gait_degree)
    bin_of = np.clip(np.searchsorted(edges, d, side="right") - 1, 0, edges.size - 2)
    inside = (d >= edges[0]) & (d <= edges[-1])
    exo = np.stack([(k / kappa_max) * (inside & (bin_of == b)) for b in range(edges.size - 1)], 1)
    used = exo.any(axis=0)
    x = np.concatenate([gait, exo[:, used]], axis=1)
    if len(y) <= x.shape[1]:
        raise ValueError(f"{len(y)} valid samples cannot fit {x.shape[1]} coefficients; need more samples")
    beta, *_ = np.linalg.lstsq(x, y, rcond=None)
    residual = y - x @ beta
    sigma2 = float(residual @ residual) / (len(y) - x.shape[1])
    se = np.sqrt(np.diag(np.linalg.pinv(x.T @ x)) * sigma2)
    slopes = dict(
        zip(np.flatnonzero(used), zip(beta[gait.shape[1] :], se[gait.shape[1] :], strict=True), strict=True)
    )
    rows = []
    for b in range(edges.size - 1):
        slope, slope_se = slopes.get(b, (np.nan, np.nan))
        rows.append(
            {
                "delay_lo": float(edges[b]),
                "delay_hi": float(edges[b + 1]),
                "n": int((inside & (bin_of == b)).sum()),
                "change_pct": float(100 * np.expm1(slope)),
                "change_se_pct": float(100 * np.exp(slope) * slope_se),
                "residual_sd": float(np.sqrt(sigma2)),
            }
        )
    return rows
