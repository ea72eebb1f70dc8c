"""The HEI response: how a generator's exo moment and power answer the delay (paper Fig. "response").

The paper's HEI ablation (Sec. 3.2 and 4, App. "Alternative HEI rewards"; docs/method.md sec. 7.8)
rolls each exo generator (one per HEI reward: ``hei``, ``assist``, ``none``) out at kappa = 8 N m
over delays 0.05-0.25 s at 2-5 km/h and compares the RMS exo moment and the mean assistive and
resistive power with the human experiment (Lim et al. 2019): at 4 km/h the humans' assistive
power rises 1.88-fold from 0.05 to 0.25 s (r_HEI 1.73, no r_HEI 0.67, r_assist 1.04), and from
0.15 to 0.25 s the humans' RMS assistive torque rises 1.5-fold (:data:`PAPER`).

Gaits (:func:`human_gait_ratios`): each walking speed is commanded along the human relation of step
length and cadence to speed, a power law ``L = a v^b`` fitted by least squares in log-log to
Whittington & Thelen 2009's three speeds (b = 0.503: the walk ratio L / f is nearly constant),
the cadence then ``v / L``; both as ratios of the reference gait (docs/method.md sec. 3), so the
commanded speed is exactly ``v``. A cadence below the generators' training range (0.7: at 2 km/h
the relation gives 0.642) is raised to it and the stride ratio shortened to keep ``v``.

Rows (:func:`hei_response`): :func:`exoplore.analysis.exo_landscape.exo_landscape` of each
generator's jobs (one job per start phase: ``rollout.phase0``), i.e. per (gait, kappa, delay) the
means over the jobs +- SE of the exo measures of docs/method.md sec. 12 (per leg), the CoT and
metabolic power with their changes against the same job's kappa = 0 row, the speed, and the CoT
change at matched speed (exo_landscape's docstring), with ``generator``, ``reward`` and
``speed_kmh`` (commanded) in front. Fold changes (:func:`fold_changes`): per generator, gait and
kappa, ``y(d1) / y(d0)`` of the job means for each :data:`FOLD_VARIABLES` and each pair of
:data:`FOLDS`, with a delta-method SE ``fold sqrt((se0 / y0)^2 + (se1 / y1)^2)`` that ignores the
correlation of one phase's rollouts (an approximation). :func:`paper_comparison` sets the folds
at 4 km/h beside the paper's numbers; :func:`plot_hei_response` draws the figure.
"""

from __future__ import annotations

import math
import os
import re
from collections import defaultdict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from exoplore.analysis.exo_landscape import exo_landscape
from exoplore.analysis.references import WHITTINGTON_THELEN_2009
from exoplore.constants import CADENCE_RANGE  # the generators' training range of the cadence ratio
from exoplore.sim.reference_gait import step_frequency, step_length
from exoplore.tables import write_rows

SPEEDS_KMH = (2.0, 3.0, 4.0, 5.0)  # the paper's response figure
DELAYS = (0.05, 0.10, 0.15, 0.20, 0.25)  # s
KAPPA = 8.0  # N m
FOLDS = ((0.05, 0.25), (0.15, 0.25))  # (d0, d1): fold = y(d1) / y(d0)
FOLD_VARIABLES = ("rms_moment", "mean_assist_power", "mean_resist_power")
REWARDS = ("hei", "assist", "none")
REWARD_NAMES = {"hei": "r_HEI", "assist": "r_assist", "none": "no r_HEI"}
# The shipped exo generators' training reward (their MODEL_CARD.md); a training job's directory
# ``<reward>_seed<k>`` (launchers/hei_ablation.sh) names its own.
SHIPPED_REWARDS = {"healthy_gems": "hei", "ablation_assist": "assist", "ablation_none": "none"}

# The paper's numbers (Sec. 3.2, Sec. 4 and the appendix table of correlations with the human
# data); "here": the fold this repository measures for the same quantity (variable, d0, d1), if any.
PAPER = (
    {
        "measure": "assistive power fold change 0.05 -> 0.25 s (8 N m, 4 km/h)",
        "humans": 1.88,
        "hei": 1.73,
        "none": 0.67,
        "assist": 1.04,
        "source": "paper Sec. 4 (response figure)",
        "here": ("mean_assist_power", 0.05, 0.25),
    },
    {
        "measure": "RMS assistive torque fold change 0.15 -> 0.25 s (the same speed; here 4 km/h)",
        "humans": 1.5,
        "hei": math.nan,
        "none": math.nan,
        "assist": math.nan,
        "source": "paper Sec. 3.2",
        "here": ("rms_moment", 0.15, 0.25),
    },
    {
        "measure": "assistive power correlation with humans (4 km/h)",
        "humans": math.nan,
        "hei": 0.83,
        "none": 0.69,
        "assist": 0.23,
        "source": "paper Sec. 4 (response figure)",
        "here": None,
    },
    {
        "measure": "RMS assist moment correlation with humans",
        "humans": math.nan,
        "hei": 0.964,
        "none": 0.726,
        "assist": 0.745,
        "source": "paper appendix table (sim vs real HEI)",
        "here": None,
    },
    {
        "measure": "mean assist power correlation with humans",
        "humans": math.nan,
        "hei": 0.462,
        "none": -0.082,
        "assist": -0.180,
        "source": "paper appendix table (sim vs real HEI)",
        "here": None,
    },
    {
        "measure": "mean resist power correlation with humans",
        "humans": math.nan,
        "hei": 0.919,
        "none": 0.589,
        "assist": 0.623,
        "source": "paper appendix table (sim vs real HEI)",
        "here": None,
    },
)


def human_gait_ratios(
    speed: float, cadence_range: tuple[float, float] = CADENCE_RANGE
) -> tuple[float, float]:
    """(stride_ratio, cadence_ratio) commanding ``speed`` (m/s) along the human step length-speed
    relation (module docstring); the cadence ratio clipped to ``cadence_range``, the stride ratio
    then set so that ``target_speed(stride, cadence) == speed``."""
    if not (math.isfinite(speed) and speed > 0):
        raise ValueError(f"speed={speed!r} is not allowed; allowed: > 0 m/s")
    wt = WHITTINGTON_THELEN_2009
    b, log_a = np.polyfit(np.log(wt["speed"]), np.log(wt["step_length"]), 1)
    length = math.exp(log_a) * speed**b
    cadence = float(np.clip(speed / length / step_frequency(1.0), *cadence_range))
    stride = speed / (float(step_length(1.0)) * float(step_frequency(cadence)))
    return stride, cadence


def generator_label(path: str | os.PathLike) -> str:
    """A generator's name: the directory of its ``generator.pt`` (``models/healthy_gems``,
    ``<train stage>/hei_seed0``), or the file stem for another file name."""
    p = Path(str(path))
    return p.parent.name if p.name == "generator.pt" and p.parent.name else p.stem


def reward_of(label: str) -> str:
    """The HEI reward a generator was trained with, from its name (:data:`SHIPPED_REWARDS`, or a
    ``<reward>_seed<k>`` training job); '' when the name does not say."""
    if label in SHIPPED_REWARDS:
        return SHIPPED_REWARDS[label]
    m = re.fullmatch(r"(hei|assist|none)_seed\d+", label)
    return m.group(1) if m else ""


def hei_response(tables_by_generator: Mapping[str, Sequence[Sequence[Mapping[str, Any]]]]) -> list[dict]:
    """Per generator (label -> one list of ``measures.csv`` rows per job): the exo_landscape rows
    with ``generator``, ``reward`` and ``speed_kmh`` first (module docstring), in the order given."""
    out = []
    for label, tables in tables_by_generator.items():
        for row in exo_landscape(tables):
            out.append(
                {
                    "generator": label,
                    "reward": reward_of(label),
                    "speed_kmh": round(3.6 * row["commanded_speed"], 2),
                    **row,
                }
            )
    return out


def _cell_key(row: Mapping[str, Any]) -> tuple:
    sev = float(row["severity"])
    return (
        row["generator"],
        float(row["stride_ratio"]),
        float(row["cadence_ratio"]),
        None if math.isnan(sev) else sev,
        float(row["kappa"]),
    )


def fold_changes(
    rows: Sequence[Mapping[str, Any]], folds: Sequence[tuple[float, float]] = FOLDS
) -> list[dict]:
    """Per (generator, gait, kappa) and delay pair (d0, d1) of ``folds``: ``<variable>_fold`` =
    mean y(d1) / mean y(d0) and ``<variable>_fold_se`` (delta method) for each
    :data:`FOLD_VARIABLES`; NaN where a delay is missing or y(d0) is 0. ``rows``: :func:`hei_response`'s."""
    cells: dict[tuple, dict[float, Mapping[str, Any]]] = defaultdict(dict)
    for r in rows:
        cells[_cell_key(r)][round(float(r["delay"]), 9)] = r
    out = []
    for key, by_delay in cells.items():
        first = next(iter(by_delay.values()))
        for d0, d1 in folds:
            a, b = by_delay.get(round(d0, 9)), by_delay.get(round(d1, 9))
            row: dict[str, Any] = {
                "generator": key[0],
                "reward": first["reward"],
                "speed_kmh": first["speed_kmh"],
                "stride_ratio": key[1],
                "cadence_ratio": key[2],
                "severity": math.nan if key[3] is None else key[3],
                "kappa": key[4],
                "delay_from": d0,
                "delay_to": d1,
                "n_jobs_from": int(a["n_jobs"]) if a else 0,
                "n_jobs_to": int(b["n_jobs"]) if b else 0,
            }
            for v in FOLD_VARIABLES:
                row[f"{v}_fold"], row[f"{v}_fold_se"] = _fold(a, b, v)
            out.append(row)
    return out


def _fold(a: Mapping[str, Any] | None, b: Mapping[str, Any] | None, var: str) -> tuple[float, float]:
    if a is None or b is None:
        return math.nan, math.nan
    y0, y1 = float(a[var]), float(b[var])
    if y0 == 0 or not (math.isfinite(y0) and math.isfinite(y1)):
        return math.nan, math.nan
    fold = y1 / y0
    s0, s1 = float(a.get(f"{var}_se", math.nan)), float(b.get(f"{var}_se", math.nan))
    rel = (s0 / y0) ** 2 + ((s1 / y1) ** 2 if y1 != 0 else math.nan)
    return fold, abs(fold) * math.sqrt(rel) if math.isfinite(rel) else math.nan


def paper_comparison(folds: Sequence[Mapping[str, Any]], speed_kmh: float = 4.0) -> list[dict]:
    """:data:`PAPER`'s rows (without ``here``), each with ``here:<generator>`` and
    ``here_se:<generator>`` columns: the fold change this repository measures for the same quantity
    at ``speed_kmh`` (commanded) and kappa = :data:`KAPPA`; NaN for the correlations with the human
    curves (no human data here) and where a delay was not rolled out."""
    sel = [f for f in folds if abs(float(f["speed_kmh"]) - speed_kmh) < 0.05 and float(f["kappa"]) == KAPPA]
    generators = list(dict.fromkeys(f["generator"] for f in sel))
    out = []
    for paper in PAPER:
        row = {k: v for k, v in paper.items() if k != "here"}
        for g in generators:
            value = se = math.nan
            if paper["here"] is not None:
                var, d0, d1 = paper["here"]
                hits = [
                    f
                    for f in sel
                    if f["generator"] == g
                    and math.isclose(float(f["delay_from"]), d0)
                    and math.isclose(float(f["delay_to"]), d1)
                ]
                if hits:
                    value, se = float(hits[0][f"{var}_fold"]), float(hits[0][f"{var}_fold_se"])
            row[f"here:{g}"], row[f"here_se:{g}"] = value, se
        out.append(row)
    return out


def _num(x: Any, digits: int = 2) -> str:
    x = float(x)
    return "-" if not math.isfinite(x) else f"{x:.{digits}f}"


def _pm(mean: Any, se: Any, digits: int = 2, sign: bool = False) -> str:
    """``mean +- 2 SE`` (the mean alone where the SE is not finite)."""
    text = f"{float(mean):+.{digits}f}" if sign and math.isfinite(float(mean)) else _num(mean, digits)
    if math.isfinite(float(mean)) and math.isfinite(float(se)):
        text += f" +- {2 * float(se):.{digits}f}"
    return text


def _markdown(head: Sequence[str], body: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(cells) + " |" for cells in body]
    return "\n".join(lines) + "\n"


def generator_title(label: str) -> str:
    """``label (reward)`` for tables and legends."""
    return f"{label} ({REWARD_NAMES.get(reward_of(label), 'reward not known')})"


def comparison_markdown(comparison: Sequence[Mapping[str, Any]]) -> str:
    """:func:`paper_comparison` as a Markdown table: the paper's columns, then each generator's
    measurement +- 2 SE."""
    here = [k.split(":", 1)[1] for k in (comparison[0] if comparison else {}) if k.startswith("here:")]
    head = ["measure", "humans (paper)", *(f"{REWARD_NAMES[k]} (paper)" for k in REWARDS)]
    head += [f"{generator_title(g)}, here" for g in here]
    body = []
    for r in comparison:
        cells = [r["measure"], *("-" if math.isnan(r[k]) else f"{r[k]:g}" for k in ("humans", *REWARDS))]
        cells += [_pm(r[f"here:{g}"], r[f"here_se:{g}"]) for g in here]
        body.append(cells)
    return _markdown(head, body)


def folds_markdown(folds: Sequence[Mapping[str, Any]]) -> str:
    """The fold changes (+- 2 SE) per generator and speed as a Markdown table."""
    pairs = list(dict.fromkeys((float(f["delay_from"]), float(f["delay_to"])) for f in folds))
    names = {
        "rms_moment": "RMS moment",
        "mean_assist_power": "assist power",
        "mean_resist_power": "resist power",
    }
    head = ["generator", "speed (km/h)"]
    head += [f"{names[v]} {d0:g} -> {d1:g} s" for v in FOLD_VARIABLES for d0, d1 in pairs]
    cells: dict[tuple, dict[tuple, Mapping[str, Any]]] = defaultdict(dict)
    for f in folds:
        cells[(f["generator"], float(f["speed_kmh"]), float(f["kappa"]))][
            (float(f["delay_from"]), float(f["delay_to"]))
        ] = f
    body = []
    for (g, v, kappa), by_pair in cells.items():
        if kappa != KAPPA:
            continue
        row = [generator_title(g), f"{v:g}"]
        for var in FOLD_VARIABLES:
            for pair in pairs:
                f = by_pair.get(pair)
                row.append(_pm(f[f"{var}_fold"], f[f"{var}_fold_se"]) if f else "-")
        body.append(row)
    return _markdown(head, body)


def response_markdown(rows: Sequence[Mapping[str, Any]], unit: str = "J/kg/m") -> str:
    """Per generator, speed and delay at kappa = :data:`KAPPA`: the exo measures, speed, metabolic
    power and the CoT changes (+- 2 SE) as a Markdown table; ``unit``: the CoT's (its power unit
    is the same energy per second: W for J/kg/m)."""
    power = "W" if unit == "J/kg/m" else unit.replace("/kg/m", "/s")
    head = [
        "generator",
        "speed (km/h)",
        "delay (s)",
        "jobs",
        "RMS moment (N m)",
        "assist power (W)",
        "resist power (W)",
        "speed, m/s (kappa 0)",
        f"metabolic power, {power} (kappa 0)",
        f"CoT, {unit} (kappa 0)",
        "CoT change, same command (%)",
        "CoT change, matched speed (%)",
    ]
    body = []
    for r in rows:
        if float(r["kappa"]) != KAPPA:
            continue
        body.append(
            [
                generator_title(r["generator"]),
                f"{float(r['speed_kmh']):g}",
                f"{float(r['delay']):g}",
                str(r["n_jobs"]),
                _pm(r["rms_moment"], r["rms_moment_se"]),
                _pm(r["mean_assist_power"], r["mean_assist_power_se"]),
                _pm(r["mean_resist_power"], r["mean_resist_power_se"]),
                f"{_num(r['speed_mean'])} ({_num(r['baseline_speed_mean'])})",
                f"{_num(r['metabolic_power_mean'], 1)} ({_num(r['baseline_metabolic_power_mean'], 1)})",
                f"{_num(r['cot_per_kg_mean'], 3)} ({_num(r['baseline_cot_per_kg_mean'], 3)})",
                _pm(r["cot_change_pct_mean"], r["cot_change_pct_se"], 1, sign=True),
                _pm(r["cot_change_matched_pct_mean"], r["cot_change_matched_pct_se"], 1, sign=True)
                + f" ({r['n_jobs_matched']} jobs)",
            ]
        )
    return _markdown(head, body)


PANELS = (
    ("rms_moment", "rms_moment_se", "RMS exo moment (N m)"),
    ("mean_assist_power", "mean_assist_power_se", "mean assistive power (W)"),
    ("mean_resist_power", "mean_resist_power_se", "mean resistive power (W)"),
    ("cot_change_matched_pct_mean", "cot_change_matched_pct_se", "CoT change at matched speed (%)"),
)


def plot_hei_response(rows: Sequence[Mapping[str, Any]], png_path: str | os.PathLike) -> dict[str, Path]:
    """Exo moment, assistive and resistive power and the matched-speed CoT change (rows of panels,
    each row on one scale, the exo measures from zero) against delay, one column per commanded
    speed, one line per generator (+- 2 SE over the start phases). ``rows``: :func:`hei_response`'s;
    those at kappa = :data:`KAPPA` are drawn. Writes the PNG and, beside it, the CSV of the drawn
    rows; returns ``{"png": Path, "csv": Path}``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from exoplore.analysis.figures import _paths

    rows = [r for r in rows if float(r["kappa"]) == KAPPA]
    if not rows:
        raise ValueError(f"plot_hei_response needs rows at kappa = {KAPPA:g} N m (hei_response found none)")
    png_p, csv_p = _paths(png_path)
    speeds = sorted({float(r["speed_kmh"]) for r in rows})
    generators = list(dict.fromkeys(r["generator"] for r in rows))
    fig = Figure(figsize=(3.4 * len(speeds), 2.5 * len(PANELS)), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(PANELS), len(speeds), squeeze=False, sharex=True, sharey="row")
    for j, v in enumerate(speeds):
        for i, (var, se_var, label) in enumerate(PANELS):
            ax = axes[i][j]
            for g in generators:
                sel = sorted(
                    (r for r in rows if r["generator"] == g and float(r["speed_kmh"]) == v),
                    key=lambda r: float(r["delay"]),
                )
                err = [2 * float(r[se_var]) for r in sel]
                ax.errorbar(
                    [float(r["delay"]) for r in sel],
                    [float(r[var]) for r in sel],
                    yerr=[e if math.isfinite(e) else 0.0 for e in err],
                    fmt="-o",
                    ms=3.5,
                    capsize=2,
                    lw=1.2,
                    label=generator_title(g),
                )
            if var.startswith("cot_change"):
                ax.axhline(0.0, color="0.5", lw=0.8)
            ax.grid(alpha=0.3)
            if i == 0:
                ax.set_title(f"{v:g} km/h, kappa {KAPPA:g} N m", fontsize=9)
            if j == 0:
                ax.set_ylabel(label, fontsize=8)
            if i == len(PANELS) - 1:
                ax.set_xlabel("delay (s)")
    for i, (var, _, _) in enumerate(PANELS):  # the exo measures from zero: a fold reads as a height ratio
        values = [abs(float(r[var])) for r in rows if math.isfinite(float(r[var]))]
        if var.startswith("cot_change") or not values:
            continue
        extent = 1.1 * max(values) or 1.0
        axes[i][0].set_ylim((-extent, 0.0) if var == "mean_resist_power" else (0.0, extent))
    axes[0][0].legend(fontsize=7)
    fig.savefig(png_p, dpi=120)
    write_rows(csv_p, rows)
    return {"png": png_p, "csv": csv_p}
