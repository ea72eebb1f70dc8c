"""exoplore.analysis.hei_response and the matched-speed CoT change of exo_landscape: the gaits of the
HEI response, the fold changes, the comparison with the paper and the report.py step (numbers
computed by hand)."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

from exoplore.analysis import hei_response as hr
from exoplore.analysis.exo_landscape import exo_landscape, landscape_markdown
from exoplore.apps.report import build_report
from exoplore.sim.reference_gait import target_speed
from tests.helpers import make_job, read_rows, row, write_measures, write_multirun

ROOT = Path(__file__).resolve().parents[2]


# ------------------------------------------------------------------------------------- the gaits
def test_gaits_follow_the_human_relation_and_command_the_speed():
    # 4 km/h = 1.1111 m/s: L = 0.6396 v^0.5027 = 0.6744 m, f = v / L = 1.6475 steps/s;
    # ratios of the reference gait's 0.67 m and 1.8182 steps/s
    stride, cadence = hr.human_gait_ratios(4 / 3.6)
    assert (stride, cadence) == pytest.approx((1.00660, 0.90613), abs=2e-5)
    assert float(target_speed(stride, cadence)) == pytest.approx(4 / 3.6)
    # the fit passes near Whittington & Thelen's middle point: 0.74 m at 1.35 m/s
    s, c = hr.human_gait_ratios(1.35)
    assert 0.67 * s == pytest.approx(0.74, rel=0.01) and 2 * c / 1.1 == pytest.approx(1.83, rel=0.01)
    # 2 km/h: the relation's cadence ratio 0.642 is below the training range; raised to 0.7 and
    # the stride shortened: 0.55556 / (0.67 m x 1.27273 steps/s) = 0.651504
    assert hr.human_gait_ratios(2 / 3.6) == pytest.approx((0.651504, 0.7), abs=1e-6)
    with pytest.raises(ValueError, match="speed"):
        hr.human_gait_ratios(0.0)


def test_launcher_gaits_are_the_functions_rounded():
    text = (ROOT / "launchers/_exo_design.sh").read_text()
    ratios = re.search(r"^HEI_RATIOS=\((.*)\)", text, re.M).group(1)
    pairs = [tuple(float(x) for x in p.split()) for p in re.findall(r'"([^"]+)"', ratios)]
    speeds = [float(x) for x in re.search(r"^HEI_SPEEDS_KMH=\((.*)\)", text, re.M).group(1).split()]
    assert speeds == list(hr.SPEEDS_KMH)
    assert pairs == [tuple(round(x, 3) for x in hr.human_gait_ratios(v / 3.6)) for v in speeds]
    for (s, c), v in zip(pairs, speeds, strict=True):
        assert 3.6 * float(target_speed(s, c)) == pytest.approx(v, abs=0.005)


def test_generator_labels_and_rewards():
    assert hr.generator_label("models/healthy_gems/generator.pt") == "healthy_gems"
    assert hr.generator_label("out/train/assist_seed1/generator.pt") == "assist_seed1"
    assert hr.generator_label("gen.pt") == "gen"
    assert [hr.reward_of(x) for x in ("healthy_gems", "ablation_none", "assist_seed1", "hei_seed0", "x")] == [
        "hei",
        "none",
        "assist",
        "hei",
        "",
    ]


# ---------------------------------------------------------------------- matched-speed CoT change
def matched_jobs() -> list[list[dict[str, str]]]:
    """Cadence 1: kappa = 0 at strides 0.8 / 1.0 / 1.2 walking 1.0 / 1.2 / 1.4 m/s with CoT 3.0 / 2.6 /
    2.4; a kappa = 0 row at another cadence (not on the curve). Job A's exo row walks 1.3 m/s with
    CoT 2.47, job B's 1.5 m/s (outside the curve) with CoT 2.34."""
    base = [
        row(0, 0, 3.0, 3.0 * 1.0 * 70, speed=1.0, stride=0.8),
        row(0, 0, 2.6, 2.6 * 1.2 * 70, speed=1.2),
        row(0, 0, 2.4, 2.4 * 1.4 * 70, speed=1.4, stride=1.2),
        row(0, 0, 1.0, 100.0, speed=1.35, cadence=1.1),
    ]
    job_a = [*base, row(8, 0.1, 2.47, 2.47 * 1.3 * 70, speed=1.3, rms=3.0)]
    job_b = [*base, row(8, 0.1, 2.34, 2.34 * 1.5 * 70, speed=1.5, rms=5.0)]
    return [job_a, job_b]


def test_cot_change_at_matched_speed_interpolates_the_jobs_kappa0_curve():
    (cell,) = exo_landscape([matched_jobs()[0]])
    # the same command: 100 (2.47 / 2.6 - 1) = -5 %; speed +8.33 %; metabolic power (CoT x v):
    # 100 (2.47 x 1.3 / (2.6 x 1.2) - 1) = +2.917 %
    assert cell["cot_change_pct_mean"] == pytest.approx(-5.0)
    assert cell["speed_change_pct_mean"] == pytest.approx(100 / 12)
    assert cell["metabolic_power_change_pct_mean"] == pytest.approx(100 * (2.47 * 1.3 / (2.6 * 1.2) - 1))
    # matched: the curve at 1.3 m/s between (1.2, 2.6) and (1.4, 2.4) is 2.5: 100 (2.47 / 2.5 - 1) = -1.2 %
    assert cell["matched_baseline_cot_per_kg_mean"] == pytest.approx(2.5)
    assert cell["cot_change_matched_pct_mean"] == pytest.approx(-1.2)
    assert cell["n_jobs_matched"] == 1 and math.isnan(cell["cot_change_matched_pct_se"])
    assert (cell["cot_per_kg_mean"], cell["baseline_cot_per_kg_mean"]) == pytest.approx((2.47, 2.6))
    assert (cell["metabolic_power_mean"], cell["baseline_metabolic_power_mean"]) == pytest.approx(
        (2.47 * 1.3 * 70, 2.6 * 1.2 * 70)
    )
    assert cell["commanded_speed"] == pytest.approx(1.34 / 1.1)


def test_matched_speed_is_never_extrapolated():
    cell, _ = exo_landscape(matched_jobs()), None
    (cell,) = cell
    # job B walks 1.5 m/s, beyond the curve's 1.4: only job A counts
    assert cell["n_jobs"] == 2 and cell["n_jobs_matched"] == 1
    assert cell["cot_change_matched_pct_mean"] == pytest.approx(-1.2)
    # (2.47 - 2.6) / 2.6 = -5 % and (2.34 - 2.6) / 2.6 = -10 %: mean -7.5, SE 2.5
    assert cell["cot_change_pct_mean"] == pytest.approx(-7.5) and cell["cot_change_pct_se"] == pytest.approx(
        2.5
    )
    assert (cell["rms_moment"], cell["rms_moment_se"]) == pytest.approx((4.0, 1.0))
    # one kappa = 0 row at the gait's cadence: no curve
    (alone,) = exo_landscape([[row(0, 0, 2.6, 100.0, speed=1.2), row(8, 0.1, 2.47, 100.0, speed=1.2)]])
    assert math.isnan(alone["cot_change_matched_pct_mean"]) and alone["n_jobs_matched"] == 0


def test_landscape_markdown_prints_two_se():
    rows = exo_landscape(matched_jobs())
    text = landscape_markdown(rows, "J/kg/m")
    head, _, line = text.splitlines()
    assert "metabolic power, W (kappa 0)" in head
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[:5] == ["1 x 1", "8", "0.1", "2", "-7.5 +- 5.0"]  # 2 SE = 5.0
    assert cells[-1] == "-1.2 (1)"
    assert "alpha_beta units/s" in landscape_markdown(rows, "alpha_beta units/kg/m")


# ---------------------------------------------------------------------------------- fold changes
def response_rows() -> list[dict]:
    """One generator at 4 km/h: RMS moment 2 / 3 / 4 N m (SE 0.1 / - / 0.2) at 0.05 / 0.15 / 0.25 s."""

    def cell(delay, rms, rms_se, assist, resist):
        return {
            "generator": "healthy_gems",
            "reward": "hei",
            "speed_kmh": 4.0,
            "stride_ratio": 1.007,
            "cadence_ratio": 0.906,
            "severity": math.nan,
            "kappa": 8.0,
            "delay": delay,
            "n_jobs": 5,
            "rms_moment": rms,
            "rms_moment_se": rms_se,
            "mean_assist_power": assist,
            "mean_assist_power_se": 0.0,
            "mean_resist_power": resist,
            "mean_resist_power_se": math.nan,
        }

    return [
        cell(0.05, 2.0, 0.1, 1.0, -0.5),
        cell(0.15, 3.0, math.nan, 1.5, -0.8),
        cell(0.25, 4.0, 0.2, 1.88, -1.0),
    ]


def test_fold_changes_and_their_se():
    far, near = hr.fold_changes(response_rows())
    assert (far["delay_from"], far["delay_to"], near["delay_from"]) == (0.05, 0.25, 0.15)
    # 4 / 2 = 2, SE 2 sqrt((0.1 / 2)^2 + (0.2 / 4)^2) = 0.141421
    assert far["rms_moment_fold"] == pytest.approx(2.0)
    assert far["rms_moment_fold_se"] == pytest.approx(0.1414214)
    assert far["mean_assist_power_fold"] == pytest.approx(1.88) and far["mean_assist_power_fold_se"] == 0.0
    assert far["mean_resist_power_fold"] == pytest.approx(2.0) and math.isnan(
        far["mean_resist_power_fold_se"]
    )
    assert near["rms_moment_fold"] == pytest.approx(4 / 3) and math.isnan(near["rms_moment_fold_se"])
    # a delay not rolled out: NaN
    (only,) = hr.fold_changes(response_rows()[:2], folds=((0.05, 0.25),))
    assert math.isnan(only["rms_moment_fold"]) and only["n_jobs_to"] == 0


def test_comparison_beside_the_papers_numbers():
    comparison = hr.paper_comparison(hr.fold_changes(response_rows()))
    first, second = comparison[:2]
    assert (first["humans"], first["hei"], first["none"], first["assist"]) == (1.88, 1.73, 0.67, 1.04)
    assert first["here:healthy_gems"] == pytest.approx(1.88)
    assert second["humans"] == 1.5 and second["here:healthy_gems"] == pytest.approx(4 / 3)
    rms_corr = next(r for r in comparison if r["measure"].startswith("RMS assist moment correlation"))
    assert (rms_corr["hei"], rms_corr["assist"], rms_corr["none"]) == (0.964, 0.745, 0.726)
    assert math.isnan(rms_corr["here:healthy_gems"])  # no human curves here
    text = hr.comparison_markdown(comparison)
    assert "healthy_gems (r_HEI), here" in text.splitlines()[0]
    assert "| 1.88 | 1.73 | 1.04 | 0.67 | 1.88 +- 0.00 |" in text
    assert (
        hr.paper_comparison(hr.fold_changes(response_rows()), speed_kmh=3.0)[0]
        .keys()
        .isdisjoint({"here:healthy_gems"})
    )


# ------------------------------------------------------------------------------------ the report
def hei_sweep(tmp_path: Path) -> Path:
    """Two start-phase jobs of models/healthy_gems at one speed (4 km/h): kappa = 0 at three strides,
    kappa 8 at 0.05 and 0.25 s."""
    sweep = tmp_path / "hei_response"
    gen = "models/healthy_gems/generator.pt"
    write_multirun(sweep, [f"generator={gen}", "rollout.phase0=0.0,0.5"])
    s, c = 1.007, 0.906
    for num, scale in enumerate((1.0, 1.5)):  # job 1: every exo measure 1.5x job 0's
        rows = [
            row(0, 0, 2.6, 2.6 * 1.2 * 70, speed=1.2, stride=s, cadence=c),
            row(0, 0, 3.0, 3.0 * 1.0 * 70, speed=1.0, stride=0.806, cadence=c),
            row(0, 0, 2.4, 2.4 * 1.4 * 70, speed=1.4, stride=1.208, cadence=c),
            row(
                8, 0.05, 2.5, 2.5 * 1.2 * 70, speed=1.2, stride=s, cadence=c, rms=2 * scale, assist=1 * scale
            ),
            row(
                8,
                0.25,
                2.47,
                2.47 * 1.3 * 70,
                speed=1.3,
                stride=s,
                cadence=c,
                rms=4 * scale,
                assist=2 * scale,
            ),
        ]
        job = make_job(
            sweep,
            str(num),
            num,
            [f"generator={gen}", f"rollout.phase0={0.5 * num}"],
            {
                "generator": gen,
                "rollout": {"phase0": 0.5 * num},
                "groups_from_app": ["mee"],
                "mee": {"name": "umberger2010"},
            },
            {"exo": "gems"},
            {"status": "ok"},
        )
        write_measures(job, rows)
    return sweep


@pytest.mark.parametrize("figures", [True, False])
def test_report_writes_the_hei_response(tmp_path, figures):
    out = tmp_path / "report"
    doc = build_report(hei_sweep(tmp_path), out, figures=figures)
    assert "hei_response" not in doc["skipped"]
    table = read_rows(out / "hei_response.csv")
    assert [(r["generator"], r["reward"], float(r["speed_kmh"]), float(r["delay"])) for r in table] == [
        ("healthy_gems", "hei", 4.0, 0.05),
        ("healthy_gems", "hei", 4.0, 0.25),
    ]
    # RMS moment: (2 + 3) / 2 = 2.5 and (4 + 6) / 2 = 5: fold 2.0
    assert [float(r["rms_moment"]) for r in table] == pytest.approx([2.5, 5.0])
    assert {r["cot_per_kg_unit"] for r in table} == {"J/kg/m"}  # the jobs measured with umberger2010
    (fold,) = [f for f in read_rows(out / "hei_response_folds.csv") if float(f["delay_from"]) == 0.05]
    assert float(fold["rms_moment_fold"]) == pytest.approx(2.0)
    assert float(fold["mean_assist_power_fold"]) == pytest.approx(2.0)
    # matched speed at 0.25 s: -1.2 % in both jobs
    assert float(table[1]["cot_change_matched_pct_mean"]) == pytest.approx(-1.2)
    paper = (out / "hei_response_paper.md").read_text()
    assert "healthy_gems (r_HEI), here" in paper and "| 2.00 +- " in paper
    assert "metabolic power, W (kappa 0)" in (out / "hei_response.md").read_text()
    assert "W (kappa 0)" in (out / "exo_landscape.md").read_text()  # umberger2010 measured: joules
    assert (out / "hei_response.png").is_file() == figures


def test_report_without_hei_delays_skips_it(tmp_path):
    sweep = tmp_path / "grid"
    job = make_job(sweep, "0", 0, [], {"generator": "gen.pt"}, {}, {"status": "ok"})
    write_measures(job, [row(0, 0, 2.0, 100.0), row(8, 0.1, 1.9, 90.0), row(8, 0.3, 1.9, 90.0)])
    doc = build_report(sweep, tmp_path / "report", figures=False)
    assert "kappa = 8 N m" in doc["skipped"]["hei_response"]
    assert "alpha_beta units/s" in (tmp_path / "report/exo_landscape.md").read_text()  # the generator's own
