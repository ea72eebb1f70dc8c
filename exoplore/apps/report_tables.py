"""The tables and figures ``report.py`` draws from the jobs of its sweeps (exoplore/apps/sweeps.py)."""

from __future__ import annotations

import csv
import math
import re
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
from omegaconf import OmegaConf

from exoplore.apps.sweeps import (
    JobRecord,
    job_label,
    label_value,
    read_csv,
    read_json,
    read_scalars,
    to_float,
)
from exoplore.constants import CONTROL_KEYS


def summary_rows(records: Sequence[JobRecord], keys: Sequence[str]) -> list[dict[str, Any]]:
    """One row per job: identity, status, labels and final metrics."""
    rows = []
    for r in records:
        row: dict[str, Any] = {
            "sweep": str(r.sweep),
            "job": r.job,
            "num": "" if r.num is None else r.num,
            "status": r.status,
            "error": r.error or "",
            "overrides": " ".join(r.overrides),
        }
        row.update({k: label_value(r, k) for k in keys})
        if r.path is not None:
            for metric, arr in read_scalars(r.path).items():
                row[f"final/{metric}"] = float(arr[-1, 1])
                row["final_step"] = max(int(arr[-1, 0]), int(row.get("final_step", 0) or 0))
            pws = read_json(r.file("pws.json"))
            if "pws" in pws:
                row["pws"], row["cot_min"] = to_float(pws.get("pws")), to_float(pws.get("cot_min"))
                row["cot_min_unit"] = (pws.get("units") or {}).get("cot", "")
            for k, v in read_json(r.file("summary.json")).items():
                if isinstance(v, (int, float)) and not isinstance(v, bool):
                    row[f"summary/{k}"] = v
        rows.append(row)
    return rows


def safe_name(metric: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", metric)


def plot_training_curves(
    records: Sequence[JobRecord], keys: Sequence[str], metrics: Sequence[str] | None, out_dir: Path
) -> dict[str, Path]:
    """One figure per metric, one line per job (``curves/<metric>.png`` and the plotted ``.csv``).

    ``metrics=None`` plots every metric any job logged."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    series: dict[str, dict[str, np.ndarray]] = defaultdict(dict)
    for r in records:
        if r.path is None:
            continue
        for metric, arr in read_scalars(r.path).items():
            series[metric][job_label(r, keys) if keys else r.job] = arr
    wanted = sorted(series) if metrics is None else [m for m in metrics if m in series]
    files = {}
    for metric in wanted:
        fig = Figure(figsize=(5.5, 3.6), layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.subplots()
        rows = []
        for label, arr in series[metric].items():
            ax.plot(arr[:, 0], arr[:, 1], lw=1.2, label=label)
            rows += [[label, s, v] for s, v in arr]
        ax.set(xlabel="PPO iteration", ylabel=metric, title=metric)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
        png = out_dir / "curves" / f"{safe_name(metric)}.png"
        png.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(png, dpi=120)
        with png.with_suffix(".csv").open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["job", "step", "value"])
            w.writerows(rows)
        files[metric] = png
    return files


def optimum_rows(records: Sequence[JobRecord], keys: Sequence[str]) -> list[dict[str, Any]]:
    """optimize.py's ``optimum.csv`` of every job, one row per (job, speed), with the job's labels
    and its ``conditions`` (e.g. the pathology severity the optimum is for)."""
    rows = []
    for r in records:
        path = r.file("optimum.csv")
        if path is None:
            continue
        conditions = OmegaConf.select(r.config, "conditions", default=None) if r.config is not None else None
        conditions = (
            OmegaConf.to_container(conditions) if OmegaConf.is_config(conditions) else (conditions or {})
        )
        unit = read_json(r.file("summary.json")).get("cot_unit") or ""  # an optimum.csv without its own
        for row in read_csv(path):
            rows.append(
                {
                    "job": r.job,
                    "label": job_label(r, keys),
                    **{k: label_value(r, k) for k in keys},
                    **{f"condition/{k}": v for k, v in conditions.items()},
                    **{k: to_float(v) for k, v in row.items() if k != "cot_unit"},
                    "cot_unit": row.get("cot_unit") or unit,
                }
            )
    return rows


def short_override(text: str) -> str:
    """``key=path/to/name/dataset`` -> ``key=name``: a dataset override by the folder that names it."""
    key, _, value = text.partition("=")
    if "/" not in value or "," in value:
        return text
    parts = [part for part in Path(value).parts if part != "dataset"]
    return f"{key}={parts[-1]}" if parts else text


def surrogate_rows(records: Sequence[JobRecord]) -> list[dict[str, Any]]:
    """One row per optimize.py job: its surrogate's fit (rows fitted, validation RMSE) and, where
    the job checked it against measured landscapes (``check_landscape``), the agreement: RMS
    difference of the CoT change (percentage points), Pearson r and the share of cells with the
    same sign (optimize.py's ``summary.json``)."""
    fits = [r for r in records if "val_rmse" in read_json(r.file("summary.json"))]
    shared: dict[str, set[str]] = {}  # the overrides every job of a sweep has: not what tells them apart
    for r in fits:
        shared[str(r.sweep)] = shared.get(str(r.sweep), set(r.overrides)) & set(r.overrides)
    rows = []
    for r in fits:
        summary = read_json(r.file("summary.json"))
        check = summary.get("landscape_check") or {}
        arm = " ".join(short_override(o) for o in r.overrides if o not in shared[str(r.sweep)])
        rows.append(
            {
                "sweep": Path(str(r.sweep)).name,
                "job": r.job,
                "arm": arm or "-",
                "rows_fitted": summary.get("n_samples"),
                "val_rmse": to_float(summary.get("val_rmse")),
                "cot_unit": summary.get("cot_unit", ""),
                "cells_checked": check.get("n_cells", ""),
                "rms_diff_pct": to_float(check.get("rms_diff_pct")),
                "pearson_r": to_float(check.get("pearson_r")),
                "same_sign_pct": 100.0 * to_float(check.get("same_sign"))
                if "same_sign" in check
                else math.nan,
            }
        )
    return rows


def surrogate_markdown(rows: Sequence[dict[str, Any]]) -> str:
    """:func:`surrogate_rows` as a Markdown table (the surrogate ablation's table)."""

    def num(v, fmt: str) -> str:
        return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)

    unit = next((r["cot_unit"] for r in rows if r["cot_unit"]), "CoT units")
    columns = [
        "sweep",
        "job",
        "arm",
        "rows fitted",
        f"validation RMSE ({unit})",
        "vs rollouts: RMS difference / r / same sign",
    ]
    lines = ["| " + " | ".join(columns) + " |", "|---" * len(columns) + "|"]
    for r in rows:
        diff, corr, sign = (
            num(r["rms_diff_pct"], ".1f"),
            num(r["pearson_r"], ".2f"),
            num(r["same_sign_pct"], ".0f"),
        )
        fit = f"{num(r['rows_fitted'], ',')} | {num(r['val_rmse'], '.3f')}"
        lines.append(f"| {r['sweep']} | {r['job']} | {r['arm']} | {fit} | {diff} points / {corr} / {sign}% |")
    return "\n".join(lines) + "\n"


def plot_optima(rows: Sequence[dict[str, Any]], out_dir: Path) -> Path:
    from exoplore.optimize.figures import plot_optimum_vs_speed

    runs: dict[str, SimpleNamespace] = {}
    for label in dict.fromkeys(r["label"] for r in rows):
        sel = sorted((r for r in rows if r["label"] == label), key=lambda r: r["speed"])
        runs[label] = SimpleNamespace(
            **{k: np.array([r[k] for r in sel]) for k in ("speed", *CONTROL_KEYS, "cot")}
        )
        runs[label].speeds = runs[label].speed
    units = {r["cot_unit"] for r in rows}
    unit = units.pop() if len(units) == 1 else "mixed units"
    return plot_optimum_vs_speed(
        runs, out_dir / "optimum_vs_speed.png", out_dir / "optimum_vs_speed_plot.csv", unit
    )


def hei_conditions(
    records: Sequence[JobRecord], keys: Sequence[str], speed_decimals: int = 2
) -> dict[str, dict[str, np.ndarray]]:
    """Per label: mean RMS assist moment and mean assistive / resistive power over the valid
    rollouts (``measures.csv``) at each commanded speed (rounded to ``speed_decimals`` m/s)."""
    from exoplore.analysis.figures import HEI_VARIABLES

    pooled: dict[str, dict[float, list[list[float]]]] = defaultdict(lambda: defaultdict(list))
    for r in records:
        path = r.file("measures.csv")
        if path is None:
            continue
        for row in read_csv(path):
            if str(row.get("valid", "")).lower() not in ("true", "1") or "commanded_speed" not in row:
                continue
            values = [to_float(row.get(k)) for k in HEI_VARIABLES]
            if all(math.isfinite(v) for v in values):
                speed = round(to_float(row["commanded_speed"]), speed_decimals)
                pooled[job_label(r, keys)][speed].append(values)
    out = {}
    for label, by_speed in pooled.items():
        speeds = sorted(by_speed)
        means = np.array([np.mean(by_speed[v], axis=0) for v in speeds])
        out[label] = {"speed": np.array(speeds), **{k: means[:, i] for i, k in enumerate(HEI_VARIABLES)}}
    return out
