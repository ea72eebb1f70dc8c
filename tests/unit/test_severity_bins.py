"""exoplore.analysis.severity_bins and report.py's severity_bins.csv on hand-built scalars: the
window means, the 'long since' iteration and the budget rule, checked against values by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from exoplore.analysis.severity_bins import (
    bin_series,
    bin_table,
    budget_iteration,
    budget_reached,
    long_since,
)
from exoplore.apps.report import build_report
from tests.helpers import make_job, read_rows, write_multirun


def series(values) -> np.ndarray:
    return np.array([(i + 1, v) for i, v in enumerate(values)], dtype=float)


def two_bin_run(n: int = 40) -> dict[str, np.ndarray]:
    """Bin 0 long from iteration 11 (5 s before), bin 1 dipping below 10 s at iteration 30; bin
    probabilities constant in the last 20 iterations but bin 1's at first."""
    len0 = [5.0] * 10 + [15.0] * (n - 10)
    len1 = [12.0] * n
    len1[29] = 9.0
    p0 = [0.7] * 10 + [0.4] * (n - 10)
    return {
        "pathology/bin_len/0": series(len0),
        "pathology/bin_len/1": series(len1),
        "pathology/bin_p/0": series(p0),
        "pathology/bin_p/1": series([1 - p for p in p0]),
        "train/reward": series([1.0] * n),
    }


def test_long_since_is_the_first_iteration_of_the_last_run_above_the_floor():
    steps = np.arange(1.0, 7.0)
    assert long_since(steps, np.array([np.nan, 4, 12, 8, 11, 13])) == 5.0
    assert long_since(steps, np.array([10, 11, 12, 13, 14, 15])) == 1.0  # the floor counts as long
    assert math.isnan(long_since(steps, np.array([11, 12, 13, 14, 15, 9])))


def test_bin_table_window_means_and_budget_rule():
    scalars = two_bin_run()
    steps, values = bin_series(scalars, "pathology/bin_len")
    assert values.shape == (40, 2) and steps[0] == 1 and steps[-1] == 40
    assert bin_series(scalars, "nothing") is None
    rows = bin_table(scalars, np.array([0.5, 0.75, 1.0]), window=10)
    assert [(r["severity_low"], r["severity_high"]) for r in rows] == [(0.5, 0.75), (0.75, 1.0)]
    assert rows[0]["episode_length_s"] == 15.0 and rows[0]["length_ge_10s_since"] == 11
    # bin 1's last window (31-40) is all 12 s; its dip at 30 sets 'since' to 31
    assert rows[1]["episode_length_s"] == 12.0 and rows[1]["length_ge_10s_since"] == 31
    assert rows[0]["probability"] == pytest.approx(0.4)
    assert rows[0]["probability_change"] == pytest.approx(0.0)
    assert budget_reached(rows)
    # with a window reaching back to the probability change (21-40 vs 1-20: 0.4 vs 0.55) it is not settled
    wide = bin_table(scalars, np.array([0.5, 0.75, 1.0]), window=20)
    assert wide[0]["probability_change"] == pytest.approx(0.4 - 0.55)
    assert not budget_reached(wide)
    # a bin below the floor in the last window fails the rule
    short = {**scalars, "pathology/bin_len/1": series([8.0] * 40)}
    assert not budget_reached(bin_table(short, np.array([0.5, 0.75, 1.0])))
    assert not budget_reached([])
    with pytest.raises(ValueError, match="2 logged bins for 3 severity bins"):
        bin_table(scalars, np.array([0.5, 0.6, 0.8, 1.0]))


def test_budget_iteration_is_where_the_rule_starts_to_hold_for_good():
    """By hand (window 10): up to 29 the window before still holds bin 0's early 0.7 (drift >= 0.02);
    at 30 both windows are at 0.4 and both bins' last-window lengths (15 s, 11.7 s) are >= 10 s."""
    edges = np.array([0.5, 0.75, 1.0])
    assert budget_iteration(two_bin_run(), edges) == 30
    # a bin that falls below the floor at the end: the rule does not hold now, so no budget yet
    late = two_bin_run()
    late["pathology/bin_len/1"] = series([12.0] * 30 + [5.0] * 10)
    assert math.isnan(budget_iteration(late, edges))
    assert math.isnan(budget_iteration({"train/reward": series([1.0])}, edges))


def test_report_writes_a_severity_bin_row_per_bin_and_a_figure(tmp_path):
    sweep = tmp_path / "train"
    sweep.mkdir()
    write_multirun(sweep, ["pathology=crouch"])
    cfg = {"pathology": {"name": "crouch", "severity": [0.55, 1.0], "sampling": "adaptive", "bins": 2}}
    job = make_job(sweep, "0", 0, ["pathology=crouch"], cfg, {"pathology": "crouch"}, {"status": "ok"})
    for metric, arr in two_bin_run().items():
        path = job / "logs/scalars" / f"{metric}.csv"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("".join(f"{int(s)},{v}\n" for s, v in arr))
    doc = build_report(sweep, tmp_path / "report", metrics=[])
    rows = read_rows(tmp_path / "report" / "severity_bins.csv")
    bins = [(float(r["severity_low"]), float(r["severity_high"])) for r in rows]
    assert bins == [(0.55, 0.775), (0.775, 1.0)]
    assert all(r["budget_reached"] == "True" and float(r["budget_iteration"]) == 30 for r in rows)
    assert (tmp_path / "report" / "severity_bins").is_dir() and "severity_bins" in doc["files"]
