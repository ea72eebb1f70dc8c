"""Evaluation figures; each function writes a PNG and, beside it, the CSV of exactly what is plotted.

Every function takes the PNG path and returns ``{"png": Path, "csv": Path}`` (same stem).
Figures are drawn on an Agg canvas without pyplot, so nothing depends on a display or on
global matplotlib state. CSV layouts:

* :func:`plot_speed_measures`, :func:`plot_pws_curves`: long format
  ``series,variable,speed,value`` (human references are series named ``human: ...``).
* :func:`plot_cycle_curves`: wide, ``phase`` then ``<var>_sim_mean, <var>_sim_sd``
  (and ``<var>_ref_mean, <var>_ref_sd`` where a reference is given, ``<var>_target`` where a
  target curve is given), one row per phase point.
* :func:`plot_activation_heatmap`: wide, ``phase`` then one column per muscle (mean activation).
* :func:`plot_hei_vs_speed`: long, ``condition,speed,rms_moment,mean_assist_power,mean_resist_power``.
* :func:`plot_pws_selection`: ``alpha,beta,n_runs,pws_mean,pws_sd``.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from exoplore.analysis.metrics import compare
from exoplore.analysis.references import (
    PWS_HUMAN,
    RALSTON_SOURCE,
    CycleReference,
    SpeedReference,
    builtin_speed_reference,
    ralston_cot,
)

LABELS = {
    "cot_per_kg": "CoT (J/kg/m)",
    "cot": "CoT (J/m)",
    "step_length": "step length (m)",
    "cadence_hz": "cadence (steps/s)",
    "rms_moment": "RMS assist moment (N m)",
    "mean_assist_power": "mean assistive power (W)",
    "mean_resist_power": "mean resistive power (W)",
}


def _paths(png: str | os.PathLike) -> tuple[Path, Path]:
    p = Path(png)
    p = p if p.suffix == ".png" else p.with_suffix(".png")
    p.parent.mkdir(parents=True, exist_ok=True)
    return p, p.with_suffix(".csv")


def _figure(n_panels: int, width: float = 4.0, height: float = 3.2) -> tuple[Figure, list]:
    fig = Figure(figsize=(width * n_panels, height), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, n_panels, squeeze=False)[0]
    return fig, list(axes)


def _save(
    fig: Figure, png: Path, csv_path: Path, header: Sequence[str], rows: list[Sequence]
) -> dict[str, Path]:
    fig.savefig(png, dpi=130)
    with csv_path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)
    return {"png": png, "csv": csv_path}


def _as_array(x) -> np.ndarray:
    return np.asarray(x, dtype=float).ravel()


def plot_speed_measures(
    conditions: Mapping[str, Mapping[str, Sequence[float]]],
    png: str | os.PathLike,
    variables: Sequence[str] = ("cot_per_kg", "step_length", "cadence_hz"),
    reference: SpeedReference | None = None,
    show_human: bool = True,
) -> dict[str, Path]:
    """Speed vs each variable, one marker series per condition, with the human references.

    ``conditions[label]`` maps ``"speed"`` and each variable to per-sample arrays (e.g.
    :func:`exoplore.rollout.cycles.measure_columns`). Human references: the Ralston CoT curve and
    PWS line on the CoT panel, Whittington & Thelen points on step length / cadence, or ``reference``.
    """
    if not conditions:
        raise ValueError("plot_speed_measures needs at least one condition")
    ref = reference if reference is not None else builtin_speed_reference()
    png_p, csv_p = _paths(png)
    fig, axes = _figure(len(variables))
    rows: list[list] = []
    all_speeds = np.concatenate([_as_array(c["speed"]) for c in conditions.values()])
    lo, hi = (max(0.2, all_speeds.min() * 0.9), all_speeds.max() * 1.1) if all_speeds.size else (0.4, 2.0)
    for ax, var in zip(axes, variables, strict=True):
        for label, cols in conditions.items():
            if var not in cols:
                raise ValueError(f"condition {label!r} has no {var!r}; it has {sorted(cols)}")
            v, y = _as_array(cols["speed"]), _as_array(cols[var])
            if v.shape != y.shape:
                raise ValueError(f"condition {label!r}: speed has {v.size} values, {var} has {y.size}")
            order = np.argsort(v)
            ax.plot(v[order], y[order], "o", ms=3.5, alpha=0.7, label=label)
            rows += [[label, var, a, b] for a, b in zip(v[order], y[order], strict=True)]
        if show_human and var in ("cot_per_kg",) and reference is None:
            grid = np.linspace(lo, hi, 60)
            ax.plot(grid, ralston_cot(grid), "k-", lw=1.2, label="human (Ralston 1958)")
            rows += [
                [f"human: {RALSTON_SOURCE}", var, a, b] for a, b in zip(grid, ralston_cot(grid), strict=True)
            ]
        elif show_human and var in ref.values:
            yerr = ref.sd.get(var)
            who = "human (Whittington & Thelen 2009)" if reference is None else "human"
            ax.errorbar(ref.speed, ref.values[var], yerr=yerr, fmt="ks", ms=5, capsize=3, label=who)
            rows += [
                [f"human: {ref.source}", var, a, b] for a, b in zip(ref.speed, ref.values[var], strict=True)
            ]
        if show_human and var.startswith("cot"):
            ax.axvline(PWS_HUMAN, color="0.5", ls="--", lw=1, label=f"human PWS {PWS_HUMAN} m/s")
        ax.set_xlabel("walking speed (m/s)")
        ax.set_ylabel(LABELS.get(var, var))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return _save(fig, png_p, csv_p, ["series", "variable", "speed", "value"], rows)


def plot_pws_curves(
    results: Mapping[str, object],
    png: str | os.PathLike,
    show_human: bool = True,
    ylabel: str = "CoT",
    cot_unit: str = "",
) -> dict[str, Path]:
    """Speed-CoT curves of several evalPWS results (:class:`~exoplore.analysis.pws.PWSResult`), PWS
    marked. The CSV's ``cot_unit`` column is the CoT's unit: ``cot_unit`` for the results, J/kg/m
    for the human curve."""
    if not results:
        raise ValueError("plot_pws_curves needs at least one result")
    png_p, csv_p = _paths(png)
    fig, (ax,) = _figure(1, width=5.0, height=3.6)
    rows: list[list] = []
    for label, r in results.items():
        (line,) = ax.plot(r.curve_speed, r.curve_cot, "-o", ms=3, label=f"{label} (PWS {r.pws:.2f} m/s)")
        ax.plot([r.pws], [r.cot_min], "*", ms=12, color=line.get_color())
        rows += [[label, "cot", a, b, cot_unit] for a, b in zip(r.curve_speed, r.curve_cot, strict=True)]
        rows.append([label, "pws", r.pws, r.cot_min, cot_unit])
    if show_human:
        v = np.concatenate([np.asarray(r.curve_speed) for r in results.values()])
        grid = np.linspace(max(0.2, v.min()), v.max(), 60)
        ax.plot(grid, ralston_cot(grid), "k--", lw=1, label="human (Ralston 1958)")
        ax.axvline(PWS_HUMAN, color="0.5", ls=":", lw=1)
        rows += [
            [f"human: {RALSTON_SOURCE}", "cot", a, b, "J/kg/m"]
            for a, b in zip(grid, ralston_cot(grid), strict=True)
        ]
        rows.append(["human PWS", "pws", PWS_HUMAN, float("nan"), ""])
    ax.set_xlabel("walking speed (m/s)")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return _save(fig, png_p, csv_p, ["series", "variable", "speed", "value", "cot_unit"], rows)


def plot_cycle_curves(
    sim: Mapping[str, np.ndarray],
    png: str | os.PathLike,
    reference: CycleReference | None = None,
    variables: Sequence[str] | None = None,
    ylabel: str = "",
    scale: float = 1.0,
    max_cols: int = 4,
    target: CycleReference | None = None,
    notes: Mapping[str, str] | None = None,
    suptitle: str = "",
) -> dict[str, Path]:
    """Gait-cycle curves: simulated mean +- sd over cycles, reference mean +- sd band.

    ``sim[var]`` is [C, n] (cycles x phase points) or [n]; ``scale`` multiplies the simulated and
    reference values for display (e.g. 180/pi for degrees). With a reference the panel title
    carries the appendix metrics (NRMSE, R, NDTW) of the simulated mean against the reference mean.
    ``target`` (e.g. the reference gait the policy tracks) is drawn as a dotted line, unscored;
    ``notes[var]`` adds a line to that panel's title, ``suptitle`` one above all panels.
    """
    names = list(variables if variables is not None else sim)
    if not names:
        raise ValueError("plot_cycle_curves needs at least one variable")
    missing = [n for n in names if n not in sim]
    if missing:
        raise ValueError(f"variables {missing} not in sim; it has {sorted(sim)}")
    curves = {n: np.atleast_2d(np.asarray(sim[n], dtype=float)) for n in names}
    n_points = curves[names[0]].shape[1]
    phase = np.linspace(0.0, 100.0, n_points)
    n_cols = min(max_cols, len(names))
    n_rows = -(-len(names) // n_cols)
    fig = Figure(figsize=(3.4 * n_cols, 2.7 * n_rows), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(n_rows, n_cols, squeeze=False).ravel()
    header, cols = ["phase"], [phase]
    for ax, name in zip(axes, names, strict=False):
        c = curves[name]
        if c.shape[1] != n_points:
            raise ValueError(f"{name} has {c.shape[1]} phase points, {names[0]} has {n_points}")
        mean = c.mean(axis=0)
        sd = c.std(axis=0, ddof=1) if len(c) > 1 else np.zeros(n_points)
        ax.fill_between(phase, scale * (mean - sd), scale * (mean + sd), color="C0", alpha=0.25, lw=0)
        ax.plot(phase, scale * mean, "C0", lw=1.5, label="simulation")
        header += [f"{name}_sim_mean", f"{name}_sim_sd"]
        cols += [scale * mean, scale * sd]
        title = name
        if reference is not None and name in reference.mean:
            rm = np.asarray(reference.mean[name], dtype=float)
            if rm.shape != (n_points,):
                raise ValueError(f"reference {name} has {rm.size} points, simulation has {n_points}")
            rs = np.asarray(reference.sd.get(name, np.zeros(n_points)), dtype=float)
            ax.fill_between(phase, scale * (rm - rs), scale * (rm + rs), color="0.6", alpha=0.35, lw=0)
            ax.plot(phase, scale * rm, "k--", lw=1.2, label="human")
            header += [f"{name}_ref_mean", f"{name}_ref_sd"]
            cols += [scale * rm, scale * rs]
            m = compare(mean, rm)
            title += f"\nNRMSE {m['nrmse']:.2f}  R {m['r']:.2f}  NDTW {m['ndtw']:.3f}"
        if target is not None and name in target.mean:
            tm = np.asarray(target.mean[name], dtype=float)
            if tm.shape != (n_points,):
                raise ValueError(f"target {name} has {tm.size} points, simulation has {n_points}")
            ax.plot(phase, scale * tm, color="C3", ls=":", lw=1.2, label="target")
            header.append(f"{name}_target")
            cols.append(scale * tm)
        if notes and name in notes:
            title += f"\n{notes[name]}"
        ax.set_title(title, fontsize=8)
        ax.set_xlabel("gait cycle (%)")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    for ax in axes[len(names) :]:
        ax.set_visible(False)
    axes[0].legend(fontsize=7)
    if suptitle:
        fig.suptitle(suptitle, fontsize=9)
    return _save(fig, *_paths(png), header, np.stack(cols, axis=1).tolist())


def plot_activation_heatmap(
    activations: np.ndarray,
    muscle_names: Sequence[str],
    png: str | os.PathLike,
    title: str = "muscle activation",
) -> dict[str, Path]:
    """Muscles x gait-cycle heat map of the mean activation; ``activations`` is [n, M] or [C, n, M]."""
    a = np.asarray(activations, dtype=float)
    a = a.mean(axis=0) if a.ndim == 3 else a
    if a.ndim != 2 or a.shape[1] != len(muscle_names):
        raise ValueError(
            f"activations must be [n, M] or [C, n, M] with M={len(muscle_names)} muscles, "
            f"got shape {np.shape(activations)}"
        )
    n_points, n_muscles = a.shape
    phase = np.linspace(0.0, 100.0, n_points)
    png_p, csv_p = _paths(png)
    fig = Figure(figsize=(7.0, 1.2 + 0.17 * n_muscles), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    im = ax.imshow(
        a.T,
        aspect="auto",
        origin="upper",
        cmap="viridis",
        vmin=0.0,
        vmax=max(1e-9, float(a.max())),
        extent=(0.0, 100.0, n_muscles - 0.5, -0.5),
        interpolation="nearest",
    )
    ax.set_yticks(range(n_muscles), labels=list(muscle_names), fontsize=6)
    ax.set_xlabel("gait cycle (%)")
    ax.set_title(title, fontsize=9)
    fig.colorbar(im, ax=ax, label="activation")
    return _save(fig, png_p, csv_p, ["phase", *muscle_names], np.column_stack([phase, a]).tolist())


HEI_VARIABLES = ("rms_moment", "mean_assist_power", "mean_resist_power")


def plot_hei_vs_speed(
    conditions: Mapping[str, Mapping[str, Sequence[float]]],
    png: str | os.PathLike,
    reference: SpeedReference | None = None,
) -> dict[str, Path]:
    """RMS assist moment, mean assistive and resistive power vs speed, one line per reward condition.

    ``conditions[label]`` maps ``"speed"`` and the three variables to arrays (one value per speed,
    e.g. means over the rollouts at that speed); ``reference`` (a speed table with any of the
    three columns) adds the human points.
    """
    if not conditions:
        raise ValueError("plot_hei_vs_speed needs at least one condition")
    png_p, csv_p = _paths(png)
    fig, axes = _figure(3)
    rows: list[list] = []
    for label, cols in conditions.items():
        missing = [k for k in ("speed", *HEI_VARIABLES) if k not in cols]
        if missing:
            raise ValueError(f"condition {label!r} lacks {missing}")
        v = _as_array(cols["speed"])
        order = np.argsort(v)
        ys = [_as_array(cols[k]) for k in HEI_VARIABLES]
        if any(y.shape != v.shape for y in ys):
            raise ValueError(f"condition {label!r}: every variable needs one value per speed ({v.size})")
        for ax, y in zip(axes, ys, strict=True):
            ax.plot(v[order], y[order], "-o", ms=3.5, label=label)
        rows += [[label, v[i], *(y[i] for y in ys)] for i in order]
    if reference is not None:
        for ax, var in zip(axes, HEI_VARIABLES, strict=True):
            if var in reference.values:
                ax.errorbar(
                    reference.speed,
                    reference.values[var],
                    yerr=reference.sd.get(var),
                    fmt="ks--",
                    ms=4,
                    capsize=3,
                    lw=1,
                    label="human",
                )
        rows += [
            [
                f"human: {reference.source}",
                v,
                *(reference.values[k][i] if k in reference.values else float("nan") for k in HEI_VARIABLES),
            ]
            for i, v in enumerate(reference.speed)
        ]
    for ax, var in zip(axes, HEI_VARIABLES, strict=True):
        ax.set_xlabel("walking speed (m/s)")
        ax.set_ylabel(LABELS[var])
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    return _save(fig, png_p, csv_p, ["condition", "speed", *HEI_VARIABLES], rows)


def plot_pws_selection(
    pairs: Sequence[Mapping],
    png: str | os.PathLike,
    v_real: float = PWS_HUMAN,
    selected: tuple[float, float] | None = None,
) -> dict[str, Path]:
    """Simulated PWS vs alpha, one line per beta (+- sd over seeds), the human PWS as a dashed line."""
    if not pairs:
        raise ValueError("plot_pws_selection needs at least one (alpha, beta) row")
    png_p, csv_p = _paths(png)
    fig, (ax,) = _figure(1, width=4.8, height=3.4)
    for beta in sorted({p["beta"] for p in pairs}):
        rs = sorted((p for p in pairs if p["beta"] == beta), key=lambda p: p["alpha"])
        ax.errorbar(
            [p["alpha"] for p in rs],
            [p["pws_mean"] for p in rs],
            yerr=[p["pws_sd"] for p in rs],
            fmt="-o",
            ms=4,
            capsize=3,
            label=f"beta = {beta:g}",
        )
    ax.axhline(v_real, color="k", ls="--", lw=1, label=f"human PWS {v_real} m/s")
    if selected is not None:
        best = [p for p in pairs if (p["alpha"], p["beta"]) == tuple(selected)]
        if best:
            ax.plot([best[0]["alpha"]], [best[0]["pws_mean"]], "r*", ms=14, label="selected")
    ax.set_xlabel("alpha (muscle-mass exponent)")
    ax.set_ylabel("simulated PWS (m/s)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    rows = [[p["alpha"], p["beta"], p["n_runs"], p["pws_mean"], p["pws_sd"]] for p in pairs]
    return _save(fig, png_p, csv_p, ["alpha", "beta", "n_runs", "pws_mean", "pws_sd"], rows)
