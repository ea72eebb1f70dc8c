"""The adaptive severity sampler during a pathological training: per bin, its mean episode
length and draw probability against iteration, and the budget rule of the pathology study
(docs/training.md sec. 9.2): every bin's mean episode length above a floor (10 s) and the bin
probabilities settled.

The trainer logs ``pathology/bin_len/<b>`` (the bin's moving-average episode length, s; NaN
before its first episode) and ``pathology/bin_p/<b>`` (its draw probability) every iteration
(:func:`exoplore.learn.episodes.feed_sampler`); bin ``b`` covers severities
``[edges[b], edges[b + 1])`` of the preset's interval cut into equal bins, as the sampler cuts it
(:class:`exoplore.pathology.sampler.SeveritySampler`).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

LENGTH, PROBABILITY = "pathology/bin_len", "pathology/bin_p"
MIN_LENGTH_S = 10.0  # the pathology study's floor on every bin's mean episode length (issue text)
SETTLED_DRIFT = 0.02  # |change| of a bin's window-mean probability over one window: settled below


def severity_edges(pathology: Any) -> np.ndarray:
    """The bin edges of a run's ``pathology`` config (a DictConfig or mapping), as its sampler cuts them."""
    from omegaconf import OmegaConf

    from exoplore.pathology import make_pathology

    spec = OmegaConf.to_container(pathology) if OmegaConf.is_config(pathology) else dict(pathology)
    return make_pathology(spec).sampler.edges.numpy()


def bin_series(scalars: Mapping[str, np.ndarray], name: str) -> tuple[np.ndarray, np.ndarray] | None:
    """``(iterations, values[n, bins])`` of ``<name>/<b>`` scalars on their common iterations,
    or None when the run logged none (a healthy or non-adaptive run)."""
    found = {int(m.group(1)): v for k, v in scalars.items() if (m := re.fullmatch(rf"{name}/(\d+)", k))}
    if not found:
        return None
    bins = sorted(found)
    if bins != list(range(len(bins))):
        raise ValueError(f"{name}: bins {bins} are not 0..{len(bins) - 1}")
    steps = sorted(set.intersection(*(set(found[b][:, 0].tolist()) for b in bins)))
    lookup = [dict(zip(found[b][:, 0].tolist(), found[b][:, 1].tolist(), strict=True)) for b in bins]
    values = np.array([[lookup[b][s] for b in bins] for s in steps], dtype=float).reshape(
        len(steps), len(bins)
    )
    return np.asarray(steps, dtype=float), values


def long_since(steps: np.ndarray, lengths: np.ndarray, floor: float = MIN_LENGTH_S) -> float:
    """First iteration from which the bin's mean episode length stays >= ``floor`` to the end
    (NaN if its last value is below it or never known)."""
    ok = np.nan_to_num(lengths, nan=-np.inf) >= floor
    if not ok[-1]:
        return float("nan")
    below = np.flatnonzero(~ok)
    return float(steps[below[-1] + 1] if below.size else steps[0])


def bin_table(
    scalars: Mapping[str, np.ndarray],
    edges: np.ndarray,
    window: int = 10,
    floor: float = MIN_LENGTH_S,
) -> list[dict[str, Any]]:
    """One row per bin: its severity range, the mean of its length and probability over the last
    ``window`` logged iterations, the probability's change against the window before, and the
    iteration since which its length has stayed >= ``floor``. Empty when nothing was logged."""
    lengths, probs = bin_series(scalars, LENGTH), bin_series(scalars, PROBABILITY)
    if lengths is None or probs is None:
        return []
    (steps, length), (_, p) = lengths, probs
    if length.shape[1] != len(edges) - 1:
        raise ValueError(f"{length.shape[1]} logged bins for {len(edges) - 1} severity bins")
    last, before = slice(-window, None), slice(-2 * window, -window)
    rows = []
    for b in range(length.shape[1]):
        drift = np.nanmean(p[last, b]) - np.nanmean(p[before, b]) if len(steps) >= 2 * window else np.nan
        rows.append(
            {
                "bin": b,
                "severity_low": float(edges[b]),
                "severity_high": float(edges[b + 1]),
                "iteration_last": int(steps[-1]),
                "episode_length_s": float(np.nanmean(length[last, b])),
                "probability": float(np.nanmean(p[last, b])),
                "probability_change": float(drift),
                f"length_ge_{floor:g}s_since": long_since(steps, length[:, b], floor),
            }
        )
    return rows


def budget_reached(
    rows: list[dict[str, Any]], floor: float = MIN_LENGTH_S, drift: float = SETTLED_DRIFT
) -> bool:
    """The study's budget rule on :func:`bin_table` rows: every bin long enough and settled."""
    return bool(rows) and all(
        r["episode_length_s"] >= floor and abs(r["probability_change"]) < drift for r in rows
    )


def budget_iteration(
    scalars: Mapping[str, np.ndarray],
    edges: np.ndarray,
    window: int = 10,
    floor: float = MIN_LENGTH_S,
    drift: float = SETTLED_DRIFT,
) -> float:
    """The first logged iteration from which :func:`budget_reached` holds on the run's scalars up
    to every later iteration, i.e. the fine-tune budget the rule gives (NaN if it does not hold at
    the last one)."""
    series = bin_series(scalars, LENGTH)
    if series is None:
        return float("nan")
    since = float("nan")
    for end in series[0]:
        upto = {k: v[v[:, 0] <= end] for k, v in scalars.items() if k.startswith((LENGTH, PROBABILITY))}
        if budget_reached(bin_table(upto, edges, window, floor), floor, drift):
            since = end if np.isnan(since) else since
        else:
            since = float("nan")
    return float(since)


def plot_severity_bins(
    scalars: Mapping[str, np.ndarray],
    edges: np.ndarray,
    png: str | Path,
    title: str = "",
    floor: float = MIN_LENGTH_S,
) -> Path:
    """Two panels against iteration, one line per bin: mean episode length (s, with the floor) and
    draw probability (with the uniform 1 / bins)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    (steps, length), (psteps, p) = bin_series(scalars, LENGTH), bin_series(scalars, PROBABILITY)
    fig = Figure(figsize=(9, 3.4), layout="constrained")
    FigureCanvasAgg(fig)
    ax_len, ax_p = fig.subplots(1, 2)
    for b in range(length.shape[1]):
        label = f"{edges[b]:.3g}-{edges[b + 1]:.3g}"
        ax_len.plot(steps, length[:, b], lw=1.0, label=label)
        ax_p.plot(psteps, p[:, b], lw=1.0, label=label)
    ax_len.axhline(floor, color="k", ls="--", lw=0.8)
    ax_p.axhline(1.0 / p.shape[1], color="k", ls="--", lw=0.8)
    ax_len.set(
        xlabel="PPO iteration", ylabel="mean episode length (s)", title="episode length per severity bin"
    )
    ax_p.set(xlabel="PPO iteration", ylabel="draw probability", title="adaptive sampler's bin probability")
    for ax in (ax_len, ax_p):
        ax.grid(alpha=0.3)
    ax_p.legend(fontsize=6, title="severity", title_fontsize=6)
    if title:
        fig.suptitle(title, fontsize=9)
    png = Path(png)
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=120)
    return png
