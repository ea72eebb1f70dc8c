"""A training run's model-card metrics: the means of its first and last 10 iterations (or of the
window given) of the csv logger's scalars.

    python tools/training_summary.py RUN_DIR [--upto N] [--window 10]
    python tools/training_summary.py outputs/experiments/hei_finetune/train/hei_seed0 --upto 200
    python tools/training_summary.py outputs/experiments/pathology_finetune/train/crouch_seed0 --upto 300

Reads ``RUN_DIR/logs/scalars/<group>/<name>.csv`` (rows ``iteration,value``, logger=csv) and
prints one Markdown table row per metric below, first window against last (``--upto N``: the last
window ends at iteration N, for a run that went on past its budget). A pathological training with
the adaptive severity sampler gets a second table: per severity bin, its mean episode length and
draw probability over the last window (exoplore/analysis/severity_bins.py, as report.py).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from omegaconf import OmegaConf

from exoplore.analysis.severity_bins import LENGTH, bin_table, severity_edges
from exoplore.apps.sweeps import read_scalars  # the csv logger's reader, as report.py uses

METRICS = {  # scalar -> (what a card calls it, unit)
    "train/episode_length_s": ("mean training episode length (20 s horizon; per finished episode)", "s"),
    "train/velocity_error": ("cycle-mean speed error", "m/s"),
    "reward_terms/hei": ("the HEI slot's term (batch mean; r_HEI, r_assist or 0)", ""),
    "reward_terms/energy": ("r_energy (batch mean)", ""),
    "reward_terms/gait": ("gait term (batch mean)", ""),
    "curriculum/weight/energy": ("energy weight", ""),
    "curriculum/weight/arm": ("arm weight", ""),
}


# per-iteration means of finished episodes: weighted by the number finished in that iteration, so
# an iteration where one walker fell does not count as much as one where 60 reached the horizon
WEIGHTS = {"train/episode_length_s": "train/episodes"}


def window_mean(series, first: int, last: int, weights=None) -> float:
    """Mean of the values logged at iterations ``first``..``last`` (an (n, 2) step, value array),
    weighted by ``weights`` logged at the same iterations (None: unweighted)."""
    w = {it: n for it, n in weights} if weights is not None else {}
    pairs = [(v, w.get(it, 0.0) if weights is not None else 1.0) for it, v in series if first <= it <= last]
    total = sum(n for _, n in pairs)
    return sum(v * n for v, n in pairs) / total if total else float("nan")


def main() -> None:
    raw = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=raw)
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--upto", type=int, default=None, help="the budget's last iteration")
    parser.add_argument("--window", type=int, default=10, help="iterations per mean (default 10)")
    args = parser.parse_args()
    if not (args.run_dir / "logs" / "scalars").is_dir():
        raise SystemExit(f"run_dir={str(args.run_dir)!r} has no logs/scalars (a run trained with logger=csv)")
    logged = read_scalars(args.run_dir)
    series = {name: logged.get(name, []) for name in METRICS}
    end = args.upto or int(max((s[-1][0] for s in series.values() if len(s)), default=0))
    w = args.window
    print(f"| metric (mean over {w} iterations) | iterations 1-{w} | iterations {end - w + 1}-{end} |")
    print("|---|---|---|")
    for name, (label, unit) in METRICS.items():
        if not len(series[name]):
            continue
        weights = logged.get(WEIGHTS[name]) if name in WEIGHTS else None
        a, b = (window_mean(series[name], lo, hi, weights) for lo, hi in ((1, w), (end - w + 1, end)))
        u = f" {unit}" if unit else ""
        print(f"| {label} | {a:.3g}{u} | {b:.3g}{u} |")
    print_severity_bins(args.run_dir, logged, end, w)


def print_severity_bins(run_dir: Path, logged: dict, end: int, window: int) -> None:
    """The sampler's per-bin table over the window ending at ``end`` (nothing for a healthy run)."""
    if not any(k.startswith(f"{LENGTH}/") for k in logged):
        return
    config = OmegaConf.load(run_dir / ".hydra" / "config.yaml")
    edges = severity_edges(config.pathology)
    rows = bin_table({k: v[v[:, 0] <= end] for k, v in logged.items()}, edges, window)
    print(f"\n| severity bin ({config.pathology.name}) | mean episode length | draw probability |")
    print("|---|---|---|")
    for r in rows:
        low, high = r["severity_low"], r["severity_high"]
        print(f"| {low:.3g}-{high:.3g} | {r['episode_length_s']:.1f} s | {r['probability']:.3f} |")


if __name__ == "__main__":
    main()
