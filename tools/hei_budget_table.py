"""The HEI ablation's fine-tune budget: the delay response of every probed checkpoint in one table
and one figure (tools/hei_budget_probe.sh writes the probes).

    python tools/hei_budget_table.py [outputs/experiments/hei_finetune/budget]

Reads ``<budget>/<run>_it<N>/report/hei_response_folds.csv`` and writes ``<budget>/budget.csv``
(run, reward, iteration, the 4 km/h fold changes 0.05 -> 0.25 s and 0.15 -> 0.25 s of the RMS exo
moment and the mean assistive power, each with its SE, and where probed the CoT change at matched
speed at 8 and 16 N m without delay) and ``<budget>/budget.png`` (the folds
against iteration, +- 2 SE, one line per run, the paper's r_HEI and human values dashed).
"""

from __future__ import annotations

import csv
import re
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from exoplore.tables import write_rows  # noqa: E402

HEI_KAPPA = 8.0  # N m: the delay response's gain (launchers/_exo_design.sh)
PROBE = re.compile(r"^(?P<run>.+)_it(?P<iteration>\d+)$")
VARIABLES = {"mean_assist_power": "assistive power", "rms_moment": "RMS exo moment"}
# The paper's assistive-power fold 0.05 -> 0.25 s at 4 km/h (Sec. 4): humans 1.88, r_HEI 1.73.
PAPER_ASSIST_FOLD = {"humans": 1.88, "r_HEI (paper)": 1.73}


def probe_rows(budget: Path) -> list[dict]:
    rows = []
    for folds in sorted(budget.glob("*/report/hei_response_folds.csv")):
        match = PROBE.match(folds.parent.parent.name)
        if match is None:
            continue
        with folds.open() as fh:
            for r in csv.DictReader(fh):
                if float(r["kappa"]) != HEI_KAPPA:  # other gains have no delay pairs
                    continue
                row = {
                    "run": match["run"],
                    "reward": r["reward"],
                    "iteration": int(match["iteration"]),
                    "delays_s": f"{r['delay_from']}->{r['delay_to']}",
                }
                for var in VARIABLES:
                    row[f"{var}_fold"] = float(r[f"{var}_fold"])
                    row[f"{var}_fold_se"] = float(r[f"{var}_fold_se"])
                row.update(matched_savings(folds.parent / "exo_landscape.csv"))
                rows.append(row)
    return sorted(rows, key=lambda r: (r["run"], r["delays_s"], r["iteration"]))


def matched_savings(landscape: Path) -> dict[str, float]:
    """The CoT change at matched speed (%, mean and SE) at each gain without delay, if probed."""
    out: dict[str, float] = {}
    if not landscape.is_file():
        return out
    with landscape.open() as fh:
        for r in csv.DictReader(fh):
            if (
                float(r["delay"]) == 0.0
                and float(r["kappa"]) > 0
                and r["cot_change_matched_pct_mean"] != "nan"
            ):
                k = f"{float(r['kappa']):g}"
                out[f"cot_matched_pct_{k}nm"] = float(r["cot_change_matched_pct_mean"])
                out[f"cot_matched_pct_{k}nm_se"] = float(r["cot_change_matched_pct_se"])
    return out


def plot(rows: list[dict], png: Path) -> None:
    fig, axes = plt.subplots(1, len(VARIABLES), figsize=(10, 3.8), sharex=True)
    for ax, (var, title) in zip(axes, VARIABLES.items(), strict=True):
        runs = sorted({r["run"] for r in rows})
        for key in sorted({(r["run"], r["delays_s"]) for r in rows}):
            line = [r for r in rows if (r["run"], r["delays_s"]) == key]
            ax.errorbar(
                [r["iteration"] for r in line],
                [r[f"{var}_fold"] for r in line],
                yerr=[2 * r[f"{var}_fold_se"] for r in line],
                marker="o",
                capsize=2,
                color=f"C{runs.index(key[0])}",  # one colour per run, one line style per delay pair
                ls="-" if key[1].startswith("0.05") else "--",
                label=f"{key[0]}, {key[1]} s",
            )
        if var == "mean_assist_power":
            for name, value in PAPER_ASSIST_FOLD.items():
                ax.axhline(value, ls=":", lw=0.8, color="grey")
                ax.text(
                    0.01,
                    value,
                    f"{name} 0.05->0.25 s",
                    fontsize=7,
                    va="bottom",
                    color="grey",
                    transform=ax.get_yaxis_transform(),
                )
        ax.axhline(1.0, lw=0.5, color="black")
        ax.set(title=f"{title}: fold change (4 km/h, 8 N m)", xlabel="fine-tune iteration", ylabel="fold")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    plt.close(fig)


def main(argv: list[str]) -> None:
    budget = Path(argv[0] if argv else "outputs/experiments/hei_finetune/budget")
    rows = probe_rows(budget)
    if not rows:
        raise SystemExit(f"budget={str(budget)!r} holds no <run>_it<N>/report/hei_response_folds.csv")
    write_rows(budget / "budget.csv", rows)
    plot(rows, budget / "budget.png")
    for r in rows:
        print(
            f"{r['run']:12s} it {r['iteration']:4d}  {r['delays_s']:10s} s  "
            f"assist power x{r['mean_assist_power_fold']:.3f} +- {2 * r['mean_assist_power_fold_se']:.3f}  "
            f"RMS moment x{r['rms_moment_fold']:.3f} +- {2 * r['rms_moment_fold_se']:.3f}  (+- 2 SE)"
            + "".join(
                f"  CoT at matched speed {k.split('_')[-1]} {r[k]:+.1f} +- {2 * r[k + '_se']:.1f}%"
                for k in sorted(r)
                if k.startswith("cot_matched_pct_") and not k.endswith("_se")
            )
        )
    print(f"-> {budget / 'budget.csv'}, {budget / 'budget.png'}")


if __name__ == "__main__":
    main(sys.argv[1:])
