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
``mean_resist_power``, ``rms_moment`` (means over the jobs), then ``commanded_speed`` (m/s,
docs/method.md sec. 3), ``speed_change_pct_mean|_se``, the absolute ``cot_per_kg_mean``,
``baseline_cot_per_kg_mean``, ``metabolic_power_mean``, ``baseline_metabolic_power_mean`` (in the
rollouts' metabolic model's unit: W and J/kg/m for a physical one such as umberger2010),
``rms_moment_se``, ``mean_assist_power_se``, ``mean_resist_power_se`` and the CoT change at matched
speed: ``matched_baseline_cot_per_kg_mean``, ``cot_change_matched_pct_mean|_se``,
``n_jobs_matched``. SE = sample sd (ddof 1) / sqrt(n_jobs), NaN for one job.

**CoT change at matched speed** (docs/results.md sec. 3): the assistance also changes how fast the
walker goes at the same command, and a CoT (energy per distance) falls with speed by itself, so
the change against the same command mixes the two. Per job, the kappa = 0 rows that share the exo
row's cadence ratio and severity (the same gait with other stride ratios: ``samples`` with
``kappa: 0`` at e.g. 0.8x and 1.2x the stride) give the unassisted CoT against *measured* speed;
``matched_baseline_cot_per_kg`` is that curve linearly interpolated at the exo row's measured
speed, and ``cot_change_matched_pct = 100 (CoT_exo / CoT_0(v_exo) - 1)``. It is NaN (and the job
is not counted in ``n_jobs_matched``) when fewer than two such kappa = 0 rows exist or the exo
row's speed lies outside their speeds: the curve is never extrapolated.
"""

from __future__ import annotations

import math
import os
from collections import defaultdict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from exoplore.constants import CONTROL_KEYS, EXO_KEYS, GAIT_KEYS, SEVERITY
from exoplore.sim.reference_gait import target_speed
from exoplore.tables import write_rows

CELL_KEYS = (*GAIT_KEYS, SEVERITY, *EXO_KEYS)  # one cell of the landscape: its gait and exo setting
CHANGE_VARIABLES = ("cot_per_kg", "metabolic_power")  # percent change against the job's kappa = 0
MEAN_VARIABLES = ("mean_assist_power", "mean_resist_power", "rms_moment")  # plain means over jobs
REQUIRED_COLUMNS = (*CELL_KEYS, "valid", *CHANGE_VARIABLES, "speed", *MEAN_VARIABLES)
CHANGE_COLUMNS = {"cot_per_kg": "cot_change_pct", "metabolic_power": "metabolic_power_change_pct"}
MATCH_KEYS = (1, 2)  # the gait's cadence ratio and severity: the kappa = 0 rows of the matched-speed curve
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
        for c in CONTROL_KEYS:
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
            matched = matched_baseline(base, gait, v["speed"])
            changes[(gait, kappa, delay)].append(
                {
                    **change,
                    "speed": v["speed"],
                    "baseline_speed": b["speed"],
                    **{c: v[c] for c in MEAN_VARIABLES},
                    "speed_change": 100.0 * (v["speed"] - b["speed"]) / b["speed"],
                    "abs:cot_per_kg": v["cot_per_kg"],
                    "abs:baseline_cot_per_kg": b["cot_per_kg"],
                    "abs:metabolic_power": v["metabolic_power"],
                    "abs:baseline_metabolic_power": b["metabolic_power"],
                    "matched_baseline_cot_per_kg": matched,
                    "cot_change_matched": 100.0 * (v["cot_per_kg"] / matched - 1.0),  # NaN: no curve there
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
        row["commanded_speed"] = float(target_speed(gait[0], gait[1]))
        row["speed_change_pct_mean"], row["speed_change_pct_se"] = _mean_se([r["speed_change"] for r in jobs])
        for c in ("cot_per_kg", "baseline_cot_per_kg", "metabolic_power", "baseline_metabolic_power"):
            row[f"{c}_mean"] = float(np.mean([r[f"abs:{c}"] for r in jobs]))
        row.update({f"{c}_se": _mean_se([r[c] for r in jobs])[1] for c in MEAN_VARIABLES})
        matched = [r for r in jobs if math.isfinite(r["cot_change_matched"])]
        row["matched_baseline_cot_per_kg_mean"] = (
            float(np.mean([r["matched_baseline_cot_per_kg"] for r in matched])) if matched else math.nan
        )
        row["cot_change_matched_pct_mean"], row["cot_change_matched_pct_se"] = (
            _mean_se([r["cot_change_matched"] for r in matched]) if matched else (math.nan, math.nan)
        )
        row["n_jobs_matched"] = len(matched)
        out.append(row)
    return out


def matched_baseline(base: Mapping[_Gait, Mapping[str, float]], gait: _Gait, speed: float) -> float:
    """One job's unassisted CoT per kg at ``speed`` (m/s, measured) along ``gait``'s cadence ratio and
    severity: the linear interpolation, over measured speed, of the job's kappa = 0 baselines
    ``base`` (gait -> mean row, as :func:`_job_cells` gives them) that share them; NaN with fewer
    than two such baselines or outside their speed range (module docstring)."""
    points = sorted(
        (b["speed"], b["cot_per_kg"])
        for g, b in base.items()
        if all(g[i] == gait[i] for i in MATCH_KEYS) and math.isfinite(b["speed"])
    )
    if len(points) < 2 or not math.isfinite(speed) or not points[0][0] <= speed <= points[-1][0]:
        return math.nan
    speeds, cots = (np.array(x) for x in zip(*points, strict=True))
    return float(np.interp(speed, speeds, cots))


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
    need = (*CELL_KEYS, "cot_change_pct_mean", "cot_change_pct_se", "n_jobs")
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


def _pm(mean: float, se: float, digits: int = 1, sign: bool = True) -> str:
    """``mean +- 2 SE`` (the mean alone where the SE is not finite; '-' for no mean)."""
    if not math.isfinite(mean):
        return "-"
    text = f"{mean:+.{digits}f}" if sign else f"{mean:.{digits}f}"
    return text + (f" +- {2 * se:.{digits}f}" if math.isfinite(se) else "")


def landscape_markdown(rows: Sequence[Mapping[str, Any]], unit: str = "J/kg/m") -> str:
    """:func:`exo_landscape`'s rows as a Markdown table, every change as mean +- 2 SE over the jobs:
    the CoT change against the same command, the metabolic power and speed with their changes, and
    the CoT change at matched speed (its job count in brackets). ``unit``: the CoT's (e.g.
    ``rollout.py``'s ``cot_unit``); the metabolic power is in that energy per second (W for J/kg/m)."""
    power = "W" if unit == "J/kg/m" else unit.replace("/kg/m", "/s")
    head = [
        "stride x cadence",
        "kappa (N m)",
        "delay (s)",
        "jobs",
        "CoT change (%)",
        f"metabolic power, {power} (kappa 0)",
        "metabolic power change (%)",
        "speed, m/s (kappa 0)",
        "speed change (%)",
        "CoT change at matched speed (%)",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        gait = f"{float(r['stride_ratio']):g} x {float(r['cadence_ratio']):g}"
        if math.isfinite(float(r["severity"])):
            gait += f", severity {float(r['severity']):g}"
        cells = [
            gait,
            f"{float(r['kappa']):g}",
            f"{float(r['delay']):g}",
            str(r["n_jobs"]),
            _pm(float(r["cot_change_pct_mean"]), float(r["cot_change_pct_se"])),
            f"{float(r['metabolic_power_mean']):.4g} ({float(r['baseline_metabolic_power_mean']):.4g})",
            _pm(float(r["metabolic_power_change_pct_mean"]), float(r["metabolic_power_change_pct_se"])),
            f"{float(r['speed_mean']):.3f} ({float(r['baseline_speed_mean']):.3f})",
            _pm(float(r["speed_change_pct_mean"]), float(r["speed_change_pct_se"])),
            _pm(float(r["cot_change_matched_pct_mean"]), float(r["cot_change_matched_pct_se"]))
            + f" ({r['n_jobs_matched']})",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
