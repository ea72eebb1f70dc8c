"""exoplore.analysis.exo_landscape: CoT change against each job's own kappa = 0 row, averaged over
jobs (numbers computed by hand), its figure and table, and the report.py step that draws it."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from exoplore.analysis.exo_landscape import exo_landscape, plot_exo_landscape
from exoplore.apps.report import build_report
from exoplore.optimize.landscape_check import read_landscape
from tests.helpers import make_job, read_rows, rollout_sweep, row, write_measures, write_multirun

NAN = math.nan


def three_jobs() -> list[list[dict[str, str]]]:
    """Gait (1, 1): jobs A, B, C at (kappa 8, delay 0.1), A and B at (16, 0.3); C's baseline is
    the mean of two kappa = 0 rows. Gait (0.8, 0.9): no usable baseline in any job. Gait (1.2, 1.1):
    job C only."""
    job_a = [
        row(0, 0, 2.0, 100.0, speed=1.2),
        row(8, 0.1, 1.9, 90.0, speed=1.3, assist=3.0, resist=-1.0, rms=2.0),  # -5 %, -10 %
        row(16, 0.3, 2.2, 110.0, speed=1.0, assist=6.0, resist=-4.0, rms=5.0),  # +10 %, +10 %
        row(0, 0, 9.0, 900.0, stride=0.8, cadence=0.9, valid=False),  # no valid baseline at (0.8, 0.9)
        row(8, 0.1, 1.0, 50.0, stride=0.8, cadence=0.9),
    ]
    job_b = [
        row(8, 0.1, 3.6, 190.0, speed=1.1, assist=5.0, resist=-3.0, rms=4.0),  # -10 %, -5 %
        row(0, 0, 4.0, 200.0, speed=1.0),
        row(16, 0.3, 4.8, 220.0, speed=0.8, assist=8.0, resist=-6.0, rms=7.0),  # +20 %, +10 %
        row(8, 0.1, 1.0, 50.0, stride=0.8, cadence=0.9),  # no baseline at (0.8, 0.9) at all
    ]
    job_c = [
        row(0, 0, 1.0, 50.0, speed=1.0),
        row(0, 0.2, 3.0, 150.0, speed=1.4),  # baseline = the mean: 2.0, 100, speed 1.2
        row(8, 0.1, 2.0, 100.0, speed=1.2, assist=4.0, resist=-2.0, rms=3.0),  # 0 %, 0 %
        row(8, 0.1, 99.0, 99.0, valid=False),  # dropped
        row(16, 0.3, 99.0, 99.0, valid=False),  # dropped: C does not count at (16, 0.3)
        row(0, 0, 2.5, 80.0, speed=1.1, stride=1.2, cadence=1.1),
        row(4, 0, 2.0, 88.0, speed=1.3, stride=1.2, cadence=1.1),  # -20 %, +10 %
    ]
    return [job_a, job_b, job_c]


# ------------------------------------------------------------------------------------- the table
def test_mean_and_se_over_jobs_against_each_jobs_baseline():
    rows = exo_landscape(three_jobs())
    assert [(r["stride_ratio"], r["cadence_ratio"], r["kappa"], r["delay"]) for r in rows] == [
        (1.0, 1.0, 8.0, 0.1),
        (1.0, 1.0, 16.0, 0.3),
        (1.2, 1.1, 4.0, 0.0),
    ]
    assert all(math.isnan(r["severity"]) for r in rows)
    cell, far, one = rows
    # (8, 0.1): CoT -5, -10, 0 %: mean -5, sd 5, SE 5 / sqrt(3); power -10, -5, 0 %: the same
    assert cell["n_jobs"] == 3
    assert cell["cot_change_pct_mean"] == pytest.approx(-5.0)
    assert cell["cot_change_pct_se"] == pytest.approx(2.886751345948129)
    assert cell["metabolic_power_change_pct_mean"] == pytest.approx(-5.0)
    assert cell["metabolic_power_change_pct_se"] == pytest.approx(2.886751345948129)
    assert cell["speed_mean"] == pytest.approx(1.2)  # (1.3 + 1.1 + 1.2) / 3
    assert cell["baseline_speed_mean"] == pytest.approx(1.1333333333333333)  # (1.2 + 1.0 + 1.2) / 3
    assert (cell["mean_assist_power"], cell["mean_resist_power"], cell["rms_moment"]) == pytest.approx(
        (4.0, -2.0, 3.0)
    )
    # (16, 0.3): jobs A and B (C's row is invalid): CoT +10, +20 %: mean 15, sd sqrt(50), SE 5
    assert far["n_jobs"] == 2
    assert far["cot_change_pct_mean"] == pytest.approx(15.0)
    assert far["cot_change_pct_se"] == pytest.approx(5.0)
    assert far["metabolic_power_change_pct_mean"] == pytest.approx(10.0)
    assert far["metabolic_power_change_pct_se"] == pytest.approx(0.0, abs=1e-12)
    assert (far["speed_mean"], far["baseline_speed_mean"]) == pytest.approx((0.9, 1.1))
    assert (far["mean_assist_power"], far["mean_resist_power"], far["rms_moment"]) == pytest.approx(
        (7.0, -5.0, 6.0)
    )
    # one job: SE is NaN
    assert one["n_jobs"] == 1
    assert one["cot_change_pct_mean"] == pytest.approx(-20.0)
    assert one["metabolic_power_change_pct_mean"] == pytest.approx(10.0)
    assert math.isnan(one["cot_change_pct_se"]) and math.isnan(one["metabolic_power_change_pct_se"])
    assert one["baseline_speed_mean"] == pytest.approx(1.1)


def test_numbers_and_severity_split_the_gaits():
    """Rows with numbers (not strings) work; a severity is part of the gait."""
    jobs = [
        [
            {**row(0, 0, 2.0, 100.0, severity="0.5"), "valid": True, "kappa": 0.0},
            {**row(8, 0.1, 1.8, 100.0, severity="0.5"), "valid": True, "kappa": 8.0},
            row(0, 0, 4.0, 100.0),
            row(8, 0.1, 5.0, 100.0, severity=""),  # an empty severity is no severity
        ]
    ]
    rows = exo_landscape(jobs)
    assert [(r["severity"], r["cot_change_pct_mean"]) for r in rows] == [  # no severity first
        (pytest.approx(NAN, nan_ok=True), pytest.approx(25.0)),
        (pytest.approx(0.5), pytest.approx(-10.0)),
    ]


def test_a_job_without_a_valid_baseline_adds_nothing():
    job_a, job_b, _ = three_jobs()
    invalid_base = [{**r, "valid": "False"} if r["kappa"] == "0" else r for r in job_b]
    rows = exo_landscape([job_a, invalid_base])
    assert [r["n_jobs"] for r in rows] == [1, 1]
    assert [r["cot_change_pct_mean"] for r in rows] == pytest.approx([-5.0, 10.0])
    assert exo_landscape([invalid_base]) == [] and exo_landscape([]) == []


@pytest.mark.parametrize(
    "tables,message",
    [
        ([[{k: v for k, v in row(0, 0, 2.0, 100.0).items() if k != "metabolic_power"}]], "metabolic_power"),
        ([[{k: v for k, v in row(0, 0, 2.0, 100.0).items() if k != "delay"}]], "lacks column.*delay"),
        ([[{**row(0, 0, 2.0, 100.0), "valid": "maybe"}]], "column 'valid' is 'maybe'"),
        ([[{**row(8, 0, 2.0, 100.0), "cot_per_kg": "abc"}]], "tables\\[0\\] row 0: column 'cot_per_kg'"),
        ([[row(0, 0, 2.0, 100.0)], [{**row(0, 0, 2.0, 1.0), "kappa": "nan"}]], "tables\\[1\\].*'kappa'"),
        ([[row(-1, 0, 2.0, 100.0)]], "kappa is -1"),
        ([row(0, 0, 2.0, 100.0)], "tables\\[0\\] is a dict"),
        ("measures.csv", "tables is a str"),
    ],
)
def test_malformed_input_names_the_problem(tables, message):
    with pytest.raises(ValueError, match=message):
        exo_landscape(tables)


# ------------------------------------------------------------------------------------ the figure
def test_figure_and_table_are_written(tmp_path):
    rows = exo_landscape(three_jobs())
    paths = plot_exo_landscape(rows, tmp_path / "fig" / "exo_landscape.png")
    assert paths == {"png": tmp_path / "fig/exo_landscape.png", "csv": tmp_path / "fig/exo_landscape.csv"}
    assert paths["png"].stat().st_size > 1000
    table = read_rows(paths["csv"])
    assert [(float(r["kappa"]), float(r["delay"]), int(r["n_jobs"])) for r in table] == [
        (8.0, 0.1, 3),
        (16.0, 0.3, 2),
        (4.0, 0.0, 1),
    ]
    assert float(table[1]["cot_change_pct_se"]) == pytest.approx(5.0)
    with pytest.raises(ValueError, match="at least one row"):
        plot_exo_landscape([], tmp_path / "empty.png")


def exo_grid_sweep(tmp_path: Path) -> Path:
    """Two rollout jobs (one per start phase) of the same (kappa, delay) grid, a failed third."""
    sweep = tmp_path / "exo_grid"
    write_multirun(sweep, ["generator=gen.pt", "rollout.phase0=0.0,0.5,0.8"])
    job_a, job_b, _ = three_jobs()
    for num, (phase, rows) in enumerate([(0.0, job_a), (0.5, job_b)]):
        job = make_job(
            sweep,
            str(num),
            num,
            ["generator=gen.pt", f"rollout.phase0={phase}"],
            {"generator": "gen.pt", "rollout": {"phase0": phase}},
            {"exo": "gems"},
            {"status": "ok"},
        )
        write_measures(job, rows)
    make_job(
        sweep,
        "2",
        2,
        ["generator=gen.pt", "rollout.phase0=0.8"],
        {"generator": "gen.pt", "rollout": {"phase0": 0.8}},
        {"exo": "gems"},
        {"status": "failed", "error": "boom"},
    )
    return sweep


@pytest.mark.parametrize("figures", [True, False])
def test_report_writes_the_exo_landscape(tmp_path, figures):
    sweep = exo_grid_sweep(tmp_path)
    out = tmp_path / "report"
    doc = build_report(sweep, out, figures=figures)
    assert "exo_landscape" not in doc["skipped"]
    table = read_rows(out / "exo_landscape.csv")
    assert doc["files"]["exo_landscape"] == str(out / "exo_landscape.csv")
    # jobs A and B: (8, 0.1) -5 and -10 %: mean -7.5, sd sqrt(12.5), SE 2.5; (16, 0.3) +10, +20 %
    assert [(float(r["kappa"]), float(r["delay"]), int(r["n_jobs"])) for r in table] == [
        (8.0, 0.1, 2),
        (16.0, 0.3, 2),
    ]
    assert [float(r["cot_change_pct_mean"]) for r in table] == pytest.approx([-7.5, 15.0])
    assert [float(r["cot_change_pct_se"]) for r in table] == pytest.approx([2.5, 5.0])
    assert [float(r["metabolic_power_change_pct_mean"]) for r in table] == pytest.approx([-7.5, 10.0])
    assert (out / "exo_landscape.png").is_file() == figures
    assert ("exo_landscape_png" in doc["files"]) == figures
    assert {r["cot_per_kg_unit"] for r in table} == {"alpha_beta units/kg/m"}  # the jobs' mee (none: default)
    cells = read_landscape(out / "exo_landscape.csv")  # what optimize.py check_landscape= reads
    assert [c["cot_change_pct_mean"] for c in cells] == pytest.approx([-7.5, 15.0])


def test_report_without_an_exo_grid_skips_it(tmp_path):
    train, roll = rollout_sweep(tmp_path)  # rollouts at one (kappa, delay), no kappa column at all
    doc = build_report([train, roll], tmp_path / "report", label_by=["reward"])
    assert "kappa = 0" in doc["skipped"]["exo_landscape"]
    assert not (tmp_path / "report/exo_landscape.csv").exists()
    # kappa > 0 rows only (no baseline in the job): skipped too
    sweep = tmp_path / "no_baseline"
    job = make_job(sweep, "0", 0, [], {"generator": "gen.pt"}, {}, {"status": "ok"})
    write_measures(job, [row(8, 0.1, 1.9, 90.0), row(16, 0.3, 2.2, 110.0)])
    doc = build_report(sweep, tmp_path / "report2")
    assert "exo_landscape" in doc["skipped"]


def test_report_lists_a_malformed_measures_csv(tmp_path):
    sweep = exo_grid_sweep(tmp_path)
    broken = [{k: v for k, v in r.items() if k != "metabolic_power"} for r in three_jobs()[0]]
    write_measures(sweep / "1", broken)
    doc = build_report(sweep, tmp_path / "report", figures=False)
    (key,) = [k for k in doc["skipped"] if k.startswith("exo_landscape:")]
    assert key.endswith("/1") and "metabolic_power" in doc["skipped"][key]
    assert [int(r["n_jobs"]) for r in read_rows(tmp_path / "report/exo_landscape.csv")] == [1, 1]
