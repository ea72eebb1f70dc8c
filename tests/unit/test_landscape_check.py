"""The surrogate-vs-direct landscape check (exoplore/optimize/landscape_check.py)."""

import csv

import numpy as np
import pytest

from exoplore.optimize.landscape_check import (
    agreement,
    compare_with_landscape,
    plot_comparison,
    read_landscape,
)

BOUNDS = {"stride_ratio": [0.2, 1.4], "cadence_ratio": [0.7, 1.4], "kappa": [0, 21], "delay": [0, 0.2]}


class Linear:
    """y = 1 + 0.01 stride - 0.004 kappa + 0.02 kappa delay: the change vs kappa = 0 is known by hand."""

    input_names = ("stride_ratio", "cadence_ratio", "kappa", "delay")

    def predict(self, x):
        s, c, k, d = np.asarray(x, dtype=float).T
        return 1 + 0.01 * s - 0.004 * k + 0.02 * k * d


def write_landscape(path, cells):
    """An exo_landscape.csv as report.py writes it (more columns than the check reads)."""
    header = ["stride_ratio", "cadence_ratio", "severity", "kappa", "delay", "n_jobs"]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([*header, "cot_change_pct_mean", "cot_change_pct_se"])
        for s, c, k, d, pct, se in cells:
            w.writerow([s, c, "nan", k, d, 5, pct, se])
    return path


def test_the_surrogates_change_is_the_hand_computed_one_and_the_box_is_marked(tmp_path):
    cells = [
        (1.0, 1.0, 10.0, 0.0, -4.0, 0.5),
        (1.0, 1.0, 10.0, 0.1, -1.0, 0.5),
        (1.0, 1.0, 10.0, 0.4, 5.0, 0.5),
    ]
    rows = compare_with_landscape(
        Linear(), read_landscape(write_landscape(tmp_path / "l.csv", cells)), BOUNDS
    )
    base = 1 + 0.01
    expected = [100 * ((base - 0.04 + 0.2 * d) / base - 1) for d in (0.0, 0.1, 0.4)]
    np.testing.assert_allclose([r["surrogate_pct"] for r in rows], expected, rtol=1e-12)
    assert [r["in_box"] for r in rows] == [1, 1, 0]  # delay 0.4 s lies outside the 0-0.2 s box
    assert [r["direct_pct"] for r in rows] == [-4.0, -1.0, 5.0]
    stats = agreement(rows)
    diffs = np.array(expected[:2]) - np.array([-4.0, -1.0])
    assert stats["n_cells"] == 2
    assert stats["rms_diff_pct"] == pytest.approx(float(np.sqrt(np.mean(diffs**2))))
    assert stats["same_sign"] == 1.0
    assert plot_comparison(rows, tmp_path / "c.png").stat().st_size > 0


def test_a_missing_or_malformed_landscape_is_refused_with_its_path(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such file"):
        read_landscape(tmp_path / "none.csv")
    (tmp_path / "bad.csv").write_text("stride_ratio,kappa\n1,2\n")
    with pytest.raises(ValueError, match="lacks the column"):
        read_landscape(tmp_path / "bad.csv")
    cells = [(1.0, 1.0, 10.0, 0.0, "x", 0.5)]
    with pytest.raises(ValueError, match="not a number"):
        read_landscape(write_landscape(tmp_path / "text.csv", cells))
