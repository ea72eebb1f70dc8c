"""Figures of the optimiser (paper Fig. "benefit"): CoT landscapes over (kappa, delay) at one
speed -- raw data and surrogates -- normalised to the exo-off CoT (kappa = 0), and the optimal
kappa and delay against speed. Every figure is a PNG with a CSV of the numbers beside it.

Normalisation: ``100 * (CoT / CoT_off - 1)`` in percent, where ``CoT_off`` is the mean CoT of the
kappa = 0 column (the delay does nothing when the gain is zero).
"""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from matplotlib.figure import Figure  # object API: no pyplot state, no backend choice needed

from exoplore.optimize.dataset import CoTDataset
from exoplore.optimize.optimizers import SpeedSweepResult


@dataclass
class Landscape:
    title: str
    kappa: np.ndarray  # (nk,) Nm, first entry is the exo-off column
    delay: np.ndarray  # (nd,) s
    cot: np.ndarray  # (nd, nk) CoT, NaN where there is no data
    reference: float  # CoT_off

    @property
    def relative(self) -> np.ndarray:
        return 100.0 * (self.cot / self.reference - 1.0)


def _normalise(title: str, kappa: np.ndarray, delay: np.ndarray, cot: np.ndarray) -> Landscape:
    ref = float(np.nanmean(cot[:, 0]))
    if not np.isfinite(ref):
        raise ValueError(f"{title}: no CoT at the lowest gain to normalise by; widen speed_tol or bins")
    return Landscape(title, kappa, delay, cot, ref)


def raw_landscape(
    data: CoTDataset,
    speed: float,
    speed_tol: float = 0.05,
    bins: tuple[int, int] = (12, 10),
    title: str = "raw data",
) -> Landscape:
    """Mean CoT of the samples within ``speed_tol`` m/s of ``speed``, binned over (kappa, delay)."""
    near = np.abs(data.speed - speed) <= speed_tol
    if near.sum() < 2:
        raise ValueError(
            f"only {int(near.sum())} samples within {speed_tol} m/s of speed={speed}; widen speed_tol"
        )
    k_box, d_box = data.spec.bounds["kappa"], data.spec.bounds["delay"]
    k_edges, d_edges = np.linspace(*k_box, bins[0] + 1), np.linspace(*d_box, bins[1] + 1)
    k, d, y = data.columns["kappa"][near], data.columns["delay"][near], data.cot[near]
    total, _, _ = np.histogram2d(d, k, bins=(d_edges, k_edges), weights=y)
    count, _, _ = np.histogram2d(d, k, bins=(d_edges, k_edges))
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(count > 0, total / count, np.nan)
    centre = lambda e: 0.5 * (e[1:] + e[:-1])
    return _normalise(title, centre(k_edges), centre(d_edges), mean)


def model_landscape(
    model: torch.nn.Module,
    speed: float,
    stride_ratio: float,
    cadence_ratio: float,
    bounds: Mapping[str, Sequence[float]],
    grid: int = 41,
    conditions: Mapping[str, float] | None = None,
    title: str = "surrogate",
) -> Landscape:
    """Surrogate CoT on a (kappa, delay) grid at one gait; ``speed`` is for the record only."""
    kappa = np.linspace(*bounds["kappa"], grid)
    delay = np.linspace(*bounds["delay"], grid)
    kk, dd = np.meshgrid(kappa, delay)
    values = {
        "stride_ratio": stride_ratio,
        "cadence_ratio": cadence_ratio,
        "kappa": kk,
        "delay": dd,
        **(conditions or {}),
    }
    x = np.stack([np.broadcast_to(values[n], kk.shape) for n in model.input_names], axis=-1)
    return _normalise(title, kappa, delay, model.predict(x.reshape(-1, x.shape[-1])).reshape(kk.shape))


def plot_landscapes(
    panels: Sequence[Landscape], speed: float, png: str | Path, csv_path: str | Path, cot_unit: str = ""
) -> Path:
    """Side-by-side heat maps with one shared colour scale; CSV rows: panel, kappa, delay, cot, rel_%
    and ``cot_unit`` (the dataset's, empty when unknown)."""
    fig = Figure(figsize=(4.2 * len(panels), 3.6), layout="constrained")
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    vmax = max(float(np.nanmax(np.abs(p.relative))) for p in panels) or 1.0
    for ax, p in zip(axes, panels, strict=True):
        mesh = ax.pcolormesh(
            p.kappa, p.delay, p.relative, shading="nearest", cmap="RdBu_r", vmin=-vmax, vmax=vmax
        )
        ax.set(title=p.title, xlabel="gain kappa [Nm]", ylabel="delay dt [s]")
    fig.colorbar(mesh, ax=list(axes), label=f"CoT change vs exo off [%] at {speed:.2f} m/s")
    fig.savefig(png, dpi=120)
    with open(csv_path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["panel", "speed", "kappa", "delay", "cot", "relative_percent", "cot_unit"])
        for p in panels:
            for i, dt in enumerate(p.delay):
                for j, k in enumerate(p.kappa):
                    w.writerow(
                        [
                            p.title,
                            speed,
                            round(float(k), 6),
                            round(float(dt), 6),
                            round(float(p.cot[i, j]), 6),
                            round(float(p.relative[i, j]), 4),
                            cot_unit,
                        ]
                    )
    return Path(png)


def plot_optimum_vs_speed(
    results: Mapping[str, SpeedSweepResult], png: str | Path, csv_path: str | Path, cot_unit: str = ""
) -> Path:
    """Optimal kappa (left axis, solid) and delay (right axis, dashed) per speed, one colour per run;
    the CSV's ``cot_unit`` names the unit of its ``cot`` (empty when unknown)."""
    fig = Figure(figsize=(5.5, 3.6), layout="constrained")
    ax = fig.subplots()
    ax2 = ax.twinx()
    for i, (label, r) in enumerate(results.items()):
        color = f"C{i}"
        ax.plot(r.speeds, r.kappa, "-o", color=color, ms=3, label=f"kappa ({label})")
        ax2.plot(r.speeds, r.delay, "--s", color=color, ms=3, label=f"dt ({label})")
    ax.set(xlabel="speed [m/s]", ylabel="optimal gain kappa [Nm]")
    ax2.set_ylabel("optimal delay dt [s]")
    lines = ax.get_lines() + ax2.get_lines()
    ax.legend(lines, [ln.get_label() for ln in lines], fontsize=7, loc="best")
    fig.savefig(png, dpi=120)
    with open(csv_path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["run", "speed", "stride_ratio", "cadence_ratio", "kappa", "delay", "cot", "cot_unit"])
        for label, r in results.items():
            for row in zip(r.speeds, r.stride_ratio, r.cadence_ratio, r.kappa, r.delay, r.cot, strict=True):
                w.writerow([label, *(round(float(v), 6) for v in row), cot_unit])
    return Path(png)
