"""The exo landscape: CoT change against no assistance over a (kappa, delay) grid, averaged over jobs.

A rollout at a fixed start phase is deterministic, but the CoT of neighbouring (kappa, delay) cells
fluctuates by about 0.5 % from trajectory chaos; so the grid is rolled out by several jobs (one per
``rollout.phase0``), each job's change is taken against *its own* ``kappa = 0`` row at the same gait,
and the changes are averaged over the jobs with a standard error (:func:`exo_landscape`).
:func:`plot_exo_landscape` draws one heat map per gait and writes the table beside it.

Input: the rows of each job's ``measures.csv`` (rollout.py), as :class:`csv.DictReader` reads them
(strings) or with numbers. Output columns, one row per (gait, kappa, delay) with kappa > 0:
``stride_ratio, cadence_ratio, severity, kappa, delay, n_jobs``, ``cot_change_pct_mean``,
``cot_change_pct_se`` (the percent change of ``cot_per_kg``), ``metabolic_power_change_pct_mean``,
``metabolic_power_change_pct_se``, ``speed_mean``, ``baseline_speed_mean``, ``mean_assist_power``,
``mean_resist_power``, ``rms_moment`` (means over the jobs). SE = sample sd (ddof 1) / sqrt(n_jobs),
NaN for one job.
"""

from __future__ import annotations

import math
import os
from collections import defaultdict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from exoplore.tables import write_rows

GAIT_KEYS = ("stride_ratio", "cadence_ratio", "severity")
CHANGE_VARIABLES = ("cot_per_kg", "metabolic_power")  # percent change against the job's kappa = 0
MEAN_VARIABLES = ("mean_assist_power", "mean_resist_power", "rms_moment")  # plain means over jobs
REQUIRED_COLUMNS = (*GAIT_KEYS, "kappa", "delay", "valid", *CHANGE_VARIABLES, "speed", *MEAN_VARIABLES)
CHANGE_COLUMNS = {"cot_per_kg": "cot_change_pct", "metabolic_power": "metabolic_power_change_pct"}
_KEY_DECIMALS = 9  # grid values compared after rounding (a CSV round trip is exact; arithmetic may not be)

_Gait = tuple[float, float, float | None]  # severity None: no severity (NaN in measures.csv)


def _number(value: Any, where: str, column: str) -> float:
    if value is None or (isinstance(value, str) and value.strip() == ""):
        return math.nan
    if isinstance(value, bool):
        raise ValueError(f"{where}: column {column!r} is {value!r}; need a number")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: column {column!r} is {value!r}; need a number") from None


def _flag(value: Any, where: str) -> bool:
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    text = str(value).strip().lower()
    if text in ("true", "1", "1.0"):
        return True
    if text in ("false", "0", "0.0"):
        return False
    raise ValueError(f"{where}: column 'valid' is {value!r}; need True/False (or 1/0)")


def _key(x: float) -> float | None:
    return None if math.isnan(x) else round(x, _KEY_DECIMALS) + 0.0  # + 0.0: -0.0 -> 0.0


def _job_cells(
    rows: Sequence[Mapping[str, Any]], j: int
) -> tuple[dict[_Gait, dict[str, float]], dict[tuple[_Gait, float, float], dict[str, float]]]:
    """One job: its baseline per gait (the mean of its valid kappa = 0 rows) and its valid kappa > 0
    cells (the mean of duplicate rows), each a dict of the variables."""
    if isinstance(rows, (str, bytes, Mapping)) or not isinstance(rows, Sequence):
        raise ValueError(
            f"tables[{j}] is a {type(rows).__name__}; need a list of row dicts (one job's measures.csv)"
        )
    base: dict[_Gait, list[dict[str, float]]] = defaultdict(list)
    cells: dict[tuple[_Gait, float, float], list[dict[str, float]]] = defaultdict(list)
    for i, row in enumerate(rows):
        where = f"tables[{j}] row {i}"
        if not isinstance(row, Mapping):
            raise ValueError(f"{where} is a {type(row).__name__}; need a dict of column -> value")
        missing = [c for c in REQUIRED_COLUMNS if c not in row]
        if missing:
            raise ValueError(
                f"{where} lacks column(s) {', '.join(missing)} (a rollout.py measures.csv has them)"
            )
        if not _flag(row["valid"], where):
            continue
        v = {c: _number(row[c], where, c) for c in REQUIRED_COLUMNS if c != "valid"}
        for c in ("stride_ratio", "cadence_ratio", "kappa", "delay"):
            if not math.isfinite(v[c]):
                raise ValueError(f"{where}: column {c!r} is {row[c]!r}; need a finite number")
        if v["kappa"] < 0:
            raise ValueError(f"{where}: kappa is {v['kappa']:g}; need >= 0 N m")
        if not all(math.isfinite(v[c]) for c in CHANGE_VARIABLES):
            continue  # a valid rollout without a CoT: nothing to compare
        gait = (_key(v["stride_ratio"]), _key(v["cadence_ratio"]), _key(v["severity"]))
        if v["kappa"] == 0:
            base[gait].append(v)
        else:
            cells[(gait, _key(v["kappa"]), _key(v["delay"]))].append(v)

    def mean(group: list[dict[str, float]]) -> dict[str, float]:
        return {c: float(np.mean([r[c] for r in group])) for c in group[0]}

    return {g: mean(rs) for g, rs in base.items()}, {k: mean(rs) for k, rs in cells.items()}


def _mean_se(values: Sequence[float]) -> tuple[float, float]:
    a = np.asarray(values, dtype=float)
    se = float(a.std(ddof=1) / math.sqrt(a.size)) if a.size > 1 else math.nan
    return float(a.mean()), se


def _gait_order(gait: _Gait) -> tuple:
    s, c, sev = gait
    return (s, c, sev is not None, sev if sev is not None else 0.0)


def exo_landscape(tables: Sequence[Sequence[Mapping[str, Any]]]) -> list[dict[str, Any]]:
    """Percent change of CoT and metabolic power against no assistance per (gait, kappa, delay).

    ``tables``: one list of ``measures.csv`` rows per job. Per job and gait (stride_ratio,
    cadence_ratio, severity) the baseline is the mean of its valid ``kappa == 0`` rows; rows
    with ``valid`` false (or no finite ``cot_per_kg`` / ``metabolic_power``) are dropped, and a job
    without a baseline at a gait contributes nothing there. Duplicate (gait, kappa, delay) rows of
    one job are averaged first, so every job counts once. Returns the rows described in the module
    docstring, sorted by gait, kappa, delay; raises ValueError naming the table, row and column of
    malformed input.
    """
    if isinstance(tables, (str, bytes, Mapping)) or not isinstance(tables, Sequence):
        raise ValueError(f"tables is a {type(tables).__name__}; need a list (one per job) of lists of rows")
    changes: dict[tuple[_Gait, float, float], list[dict[str, float]]] = defaultdict(list)
    for j, rows in enumerate(tables):
        base, cells = _job_cells(rows, j)
        for (gait, kappa, delay), v in cells.items():
            if gait not in base:
                continue
            b = base[gait]
            zero = [c for c in CHANGE_VARIABLES if b[c] == 0]
            if zero:
                raise ValueError(
                    f"tables[{j}]: the kappa = 0 {', '.join(zero)} is 0 at stride_ratio={gait[0]:g}, "
                    f"cadence_ratio={gait[1]:g}; a percent change needs a nonzero baseline"
                )
            change = {c: 100.0 * (v[c] - b[c]) / b[c] for c in CHANGE_VARIABLES}
            changes[(gait, kappa, delay)].append(
                {
                    **change,
                    "speed": v["speed"],
                    "baseline_speed": b["speed"],
                    **{c: v[c] for c in MEAN_VARIABLES},
                }
            )
    out = []
    for gait, kappa, delay in sorted(changes, key=lambda k: (_gait_order(k[0]), k[1], k[2])):
        jobs = changes[(gait, kappa, delay)]
        row: dict[str, Any] = {
            "stride_ratio": gait[0],
            "cadence_ratio": gait[1],
            "severity": math.nan if gait[2] is None else gait[2],
            "kappa": kappa,
            "delay": delay,
            "n_jobs": len(jobs),
        }
        for c, name in CHANGE_COLUMNS.items():
            row[f"{name}_mean"], row[f"{name}_se"] = _mean_se([r[c] for r in jobs])
        row["speed_mean"] = float(np.mean([r["speed"] for r in jobs]))
        row["baseline_speed_mean"] = float(np.mean([r["baseline_speed"] for r in jobs]))
        row.update({c: float(np.mean([r[c] for r in jobs])) for c in MEAN_VARIABLES})
        out.append(row)
    return out


def _gait_title(stride: float, cadence: float, severity: float) -> str:
    title = f"stride x{stride:g}, cadence x{cadence:g}"
    return title + (f", severity {severity:g}" if math.isfinite(severity) else "")


def plot_exo_landscape(rows: Sequence[Mapping[str, Any]], png_path: str | os.PathLike) -> dict[str, Path]:
    """Heat maps of the mean CoT change (%) over kappa (y) x delay (x), one panel per gait.

    Diverging colours centred at 0 with symmetric limits (blue: lower CoT than no assistance);
    each cell shows the mean and, where the SE is finite, +- 2 SE; a cell whose |mean| > 2 SE is
    outlined in black. ``rows``: :func:`exo_landscape`'s. Writes the PNG and, beside it with the
    same stem, the CSV of ``rows``; returns ``{"png": Path, "csv": Path}``.
    """
    from matplotlib import colormaps
    from matplotlib.patches import Rectangle

    from exoplore.analysis.figures import _figure, _paths

    if not rows:
        raise ValueError("plot_exo_landscape needs at least one row (exo_landscape found no kappa > 0 cell)")
    need = ("stride_ratio", "cadence_ratio", "severity", "kappa", "delay")
    need += ("cot_change_pct_mean", "cot_change_pct_se", "n_jobs")
    for i, r in enumerate(rows):
        missing = [c for c in need if c not in r]
        if missing:
            raise ValueError(f"rows[{i}] lacks {', '.join(missing)}; pass the rows of exo_landscape()")
    png_p, csv_p = _paths(png_path)
    gaits = list(
        dict.fromkeys(
            (float(r["stride_ratio"]), float(r["cadence_ratio"]), _key(float(r["severity"]))) for r in rows
        )
    )
    means = np.array([float(r["cot_change_pct_mean"]) for r in rows])
    finite = means[np.isfinite(means)]
    lim = float(np.abs(finite).max()) if finite.size and np.abs(finite).max() > 0 else 1.0
    fig, axes = _figure(len(gaits), width=4.6, height=3.8)
    im = None
    for ax, gait in zip(axes, gaits, strict=True):
        sel = [
            r
            for r in rows
            if (float(r["stride_ratio"]), float(r["cadence_ratio"]), _key(float(r["severity"]))) == gait
        ]
        kappas = sorted({float(r["kappa"]) for r in sel})
        delays = sorted({float(r["delay"]) for r in sel})
        grid = np.full((len(kappas), len(delays)), np.nan)
        for r in sel:
            k, d = kappas.index(float(r["kappa"])), delays.index(float(r["delay"]))
            grid[k, d] = float(r["cot_change_pct_mean"])
            mean, se = float(r["cot_change_pct_mean"]), float(r["cot_change_pct_se"])
            text = f"{mean:+.1f}" + (f"\n±{2 * se:.1f}" if math.isfinite(se) else "")
            dark = math.isfinite(mean) and abs(mean) > 0.6 * lim
            ax.text(d, k, text, ha="center", va="center", fontsize=7, color="w" if dark else "k")
            if math.isfinite(se) and abs(mean) > 2 * se:
                ax.add_patch(Rectangle((d - 0.5, k - 0.5), 1, 1, fill=False, ec="k", lw=1.8))
        im = ax.imshow(
            np.ma.masked_invalid(grid),
            origin="lower",
            aspect="auto",
            cmap=colormaps["RdBu_r"].with_extremes(bad="0.85"),
            vmin=-lim,
            vmax=lim,
            interpolation="nearest",
        )
        ax.set_xticks(range(len(delays)), labels=[f"{d:g}" for d in delays])
        ax.set_yticks(range(len(kappas)), labels=[f"{k:g}" for k in kappas])
        ax.set_xlabel("delay (s)")
        ax.set_ylabel("kappa (N m)")
        n = sorted({int(r["n_jobs"]) for r in sel})
        n_text = f"{n[0]} job{'s' * (n[0] > 1)}" if len(n) == 1 else f"{n[0]}-{n[-1]} jobs"
        sev = math.nan if gait[2] is None else gait[2]
        ax.set_title(f"{_gait_title(gait[0], gait[1], sev)}\n{n_text}; boxed: |mean| > 2 SE", fontsize=8)
    fig.colorbar(im, ax=axes, label="CoT change vs kappa = 0 (%)")
    fig.savefig(png_p, dpi=130)
    write_rows(csv_p, rows)
    return {"png": png_p, "csv": csv_p}
