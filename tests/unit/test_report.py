"""exoplore.apps.report on hand-built sweep directories: statuses (ok/failed/missing), final metrics,
curves, the (alpha, beta) PWS table, optimum and HEI tables; numbers computed by hand."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from exoplore.apps.report import build_report
from exoplore.apps.report_tables import hei_conditions
from exoplore.apps.sweeps import gather, label_value, read_scalars
from tests.helpers import make_job, read_rows, rollout_sweep, write_multirun

torch.set_num_threads(1)


def write_scalar(job: Path, metric: str, rows: list[tuple[int, float]]) -> None:
    path = job / "logs/scalars" / f"{metric}.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(f"{s},{v}\n" for s, v in rows))


def write_pws(job: Path, pws: float) -> None:
    (job / "pws.json").write_text(
        json.dumps(
            {
                "format": "exoplore.pws",
                "version": 1,
                "pws": pws,
                "cot_min": 3.3,
                "step_length": 0.6,
                "step_frequency": 2.0,
                "units": {"pws": "m/s", "cot": "J/kg/m"},
            }
        )
    )


@pytest.fixture
def mee_sweep(tmp_path) -> Path:
    """alpha in {1.0, 2.0} x seed in {0, 1, 2}: 4 ok jobs with PWS, 1 failed, 1 never started."""
    sweep = tmp_path / "train"
    sweep.mkdir()
    write_multirun(sweep, ["exo=none", "mee.alpha=1.0,2.0", "seed=0,1,2"])
    pws = {(1.0, 0): 1.10, (1.0, 1): 1.20, (2.0, 0): 1.40, (2.0, 1): 1.30}
    for num, (alpha, seed) in enumerate([(a, s) for a in (1.0, 2.0) for s in (0, 1, 2)]):
        if (alpha, seed) == (2.0, 2):
            continue  # job 5: killed before Hydra made its directory
        cfg = {"mee": {"alpha": alpha, "beta": 1.0}, "seed": seed, "exo": {"enabled": False}}
        ov = ["exo=none", f"mee.alpha={alpha}", f"seed={seed}"]
        failed = (alpha, seed) == (1.0, 2)
        job = make_job(
            sweep,
            f"{num}_a{alpha}_s{seed}",
            num,
            ov,
            cfg,
            {"exo": "none", "mee": "alpha_beta"},
            {"status": "failed", "error": "config error: boom"} if failed else {"status": "ok"},
        )
        if not failed:
            (job / "generator.pt").write_bytes(b"x")
            write_scalar(job, "train/reward", [(1, 0.1 * seed), (2, 0.2 + alpha), (3, 0.3 + alpha + seed)])
            write_pws(job, pws[(alpha, seed)])
    return sweep


def test_statuses_come_from_job_status_results_and_the_sweep_expansion(mee_sweep):
    recs = gather(mee_sweep)
    assert [(r.num, r.status) for r in recs] == [
        (0, "ok"),
        (1, "ok"),
        (2, "failed"),
        (3, "ok"),
        (4, "ok"),
        (5, "missing"),
    ]
    assert recs[2].error == "config error: boom"
    assert recs[5].overrides == ["exo=none", "mee.alpha=2.0", "seed=2"] and recs[5].job == ""
    # without job_status.json: a result file means ok, none means missing (killed / running)
    (mee_sweep / "0_a1.0_s0/job_status.json").unlink()
    (mee_sweep / "1_a1.0_s1/job_status.json").unlink()
    (mee_sweep / "1_a1.0_s1/generator.pt").unlink()
    (mee_sweep / "1_a1.0_s1/pws.json").unlink()
    assert [r.status for r in gather(mee_sweep)][:2] == ["ok", "missing"]


def test_summary_table_final_metrics_and_pws_selection(mee_sweep, tmp_path):
    out = tmp_path / "report"
    doc = build_report(mee_sweep, out)
    assert doc["label_by"] == ["mee.alpha", "seed"]  # the swept keys of multirun.yaml
    rows = read_rows(out / "sweep_summary.csv")
    assert [r["status"] for r in rows] == ["ok", "ok", "failed", "ok", "ok", "missing"]
    assert [r["mee.alpha"] for r in rows] == ["1.0", "1.0", "1.0", "2.0", "2.0", "2.0"]
    ok = [r for r in rows if r["status"] == "ok"]
    # last logged value: 0.3 + alpha + seed
    assert [float(r["final/train/reward"]) for r in ok] == pytest.approx([1.3, 2.3, 2.3, 3.3])
    assert [float(r["pws"]) for r in ok] == [1.10, 1.20, 1.40, 1.30]
    assert {r["cot_min_unit"] for r in ok} == {"J/kg/m"}  # pws.json's units
    assert rows[5]["final/train/reward"] == "" and rows[2]["error"] == "config error: boom"
    assert doc["counts"] == {"ok": 4, "failed": 1, "missing": 1, "interrupted": 0}
    # Alg. 1 table: mean PWS per alpha over seeds, |mean - 1.25| decides
    pairs = {float(r["alpha"]): r for r in read_rows(out / "mee_selection.csv")}
    assert float(pairs[1.0]["pws_mean"]) == pytest.approx(1.15) and float(
        pairs[2.0]["pws_mean"]
    ) == pytest.approx(1.35)
    assert float(pairs[1.0]["pws_sd"]) == pytest.approx(np.std([1.1, 1.2], ddof=1))
    assert (out / "mee_selection_pws.png").is_file()
    curve = read_rows(out / "curves/train_reward.csv")
    assert len(curve) == 4 * 3 and {c["job"] for c in curve} == {
        "mee.alpha=1.0,seed=0",
        "mee.alpha=1.0,seed=1",
        "mee.alpha=2.0,seed=0",
        "mee.alpha=2.0,seed=1",
    }
    assert "optimum_table" in doc["skipped"] and "hei_vs_speed" in doc["skipped"]


def test_a_run_dir_given_as_the_sweep_is_named_by_itself(tmp_path):
    """``report.py sweeps=[<one run dir>]``: the job is the run dir, named by its own name (not ".")."""
    run = make_job(tmp_path, "crouch_seed0", 0, ["pathology=crouch"], {"seed": 0}, {}, {"status": "ok"})
    (rec,) = gather(run)
    assert rec.job == "crouch_seed0" and rec.path == run and rec.status == "ok"
    (nested,) = gather(tmp_path)  # the same job seen from its parent sweep
    assert nested.job == "crouch_seed0"


def test_scalars_skip_a_cut_line_and_nested_names(tmp_path):
    job = tmp_path / "job"
    write_scalar(job, "mcn/loss_imr", [(1, 0.5), (2, 0.25)])
    (job / "logs/scalars/mcn/loss_imr.csv").open("a").write("3,")  # a line cut by a kill
    scalars = read_scalars(job)
    assert list(scalars) == ["mcn/loss_imr"]
    np.testing.assert_array_equal(scalars["mcn/loss_imr"], [[1, 0.5], [2, 0.25]])


def test_labels_of_rollouts_come_from_their_generator_job(tmp_path):
    _, roll = rollout_sweep(tmp_path)
    recs = gather(roll)
    assert [label_value(r, "reward") for r in recs] == ["hei", "none"]
    assert [label_value(r, "generator") for r in recs] == ["hei_seed0", "none_seed0"]


def test_hei_table_means_valid_rollouts_per_speed(tmp_path):
    train, roll = rollout_sweep(tmp_path)
    hei = hei_conditions(gather(roll), ["reward"])
    np.testing.assert_allclose(hei["reward=hei"]["speed"], [1.0, 1.3])
    np.testing.assert_allclose(hei["reward=hei"]["rms_moment"], [5.0, 7.0])  # the invalid 99 is left out
    np.testing.assert_allclose(hei["reward=hei"]["mean_resist_power"], [-2.0, -1.0])
    np.testing.assert_allclose(hei["reward=none"]["mean_assist_power"], [1.0, 2.0])
    out = tmp_path / "report"
    doc = build_report([train, roll], out, label_by=["reward"], figures=True)
    assert Path(doc["files"]["hei_vs_speed"]).is_file()
    plotted = read_rows(out / "hei_vs_speed.csv")
    assert [(r["condition"], float(r["speed"]), float(r["rms_moment"])) for r in plotted] == [
        ("reward=hei", 1.0, 5.0),
        ("reward=hei", 1.3, 7.0),
        ("reward=none", 1.0, 3.0),
        ("reward=none", 1.3, 5.0),
    ]
    assert {r["reward"] for r in read_rows(out / "sweep_summary.csv")} == {"hei", "none"}


def test_optimum_table_with_labels_and_conditions(tmp_path):
    sweep = tmp_path / "optimize"
    write_multirun(sweep, ["surrogate_loss=huber,mse"])
    for num, loss in enumerate(("huber", "mse")):
        job = make_job(
            sweep,
            loss,
            num,
            [f"surrogate_loss={loss}"],
            {"conditions": {"severity": 0.2}},
            {"surrogate_loss": loss},
            {"status": "ok"},
        )
        with (job / "optimum.csv").open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["speed", "stride_ratio", "cadence_ratio", "kappa", "delay", "cot"])
            w.writerows([[0.8, 0.8, 0.8, 5.0 + num, 0.3, 3.1], [1.2, 1.0, 1.0, 9.0 + num, 0.2, 3.0]])
        (job / "summary.json").write_text(json.dumps({"cot_unit": "J/kg/m"}))
    out = tmp_path / "report"
    doc = build_report(sweep, out)
    rows = read_rows(out / "optimum_table.csv")
    assert [(r["surrogate_loss"], float(r["speed"]), float(r["kappa"])) for r in rows] == [
        ("huber", 0.8, 5.0),
        ("huber", 1.2, 9.0),
        ("mse", 0.8, 6.0),
        ("mse", 1.2, 10.0),
    ]
    assert {r["condition/severity"] for r in rows} == {"0.2"}
    assert {r["cot_unit"] for r in rows} == {"J/kg/m"}  # optimize.py's summary.json
    assert {r["cot_unit"] for r in read_rows(out / "optimum_vs_speed_plot.csv")} == {"J/kg/m"}
    assert Path(doc["files"]["optimum_vs_speed"]).is_file()
    assert "mee_selection" in doc["skipped"]


def test_surrogate_table_names_each_fit_by_what_sets_it_apart(tmp_path):
    sweep = tmp_path / "optimize_loss"
    write_multirun(sweep, ["dataset.path=outputs/x/sample/dataset", "surrogate_loss=huber,mse"])
    checks = {"huber": (54, 6.518, 0.6149, 0.7037), "mse": (54, 5.0, 0.7, 0.5)}
    for num, loss in enumerate(("huber", "mse")):
        job = make_job(
            sweep,
            loss,
            num,
            ["dataset.path=outputs/x/sample/dataset", f"surrogate_loss={loss}"],
            {},
            {"surrogate_loss": loss},
            {"status": "ok"},
        )
        n, diff, r, same = checks[loss]
        summary = {"n_samples": 4810, "val_rmse": 0.0241 + num, "cot_unit": "J/kg/m"}
        summary["landscape_check"] = {"n_cells": n, "rms_diff_pct": diff, "pearson_r": r, "same_sign": same}
        (job / "summary.json").write_text(json.dumps(summary))
    make_job(sweep, "nofit", 2, ["surrogate_loss=x"], {}, {}, {"status": "ok"})  # no summary: no row
    out = tmp_path / "report"
    build_report(sweep, out)
    rows = read_rows(out / "surrogate_table.csv")
    assert [(r["arm"], r["rows_fitted"], float(r["same_sign_pct"])) for r in rows] == [
        ("surrogate_loss=huber", "4810", pytest.approx(70.37)),
        ("surrogate_loss=mse", "4810", 50.0),
    ]
    md = (out / "surrogate_table.md").read_text()
    assert "validation RMSE (J/kg/m)" in md
    assert "| optimize_loss | huber | surrogate_loss=huber | 4,810 | 0.024 | 6.5 points / 0.61 / 70% |" in md


def test_bad_inputs(tmp_path):
    with pytest.raises(FileNotFoundError, match="no sweep directory exists"):
        build_report(tmp_path / "nope", tmp_path / "out")
    with pytest.raises(ValueError, match="sweeps=\\[\\] is not allowed"):
        build_report([], tmp_path / "out")
    # an unreadable job_status.json / pws.json is reported, not fatal
    sweep = tmp_path / "s"
    job = make_job(sweep, "0", 0, [], {"seed": 0})
    (job / "job_status.json").write_text("{not json")
    (job / "pws.json").write_text("{not json")
    doc = build_report([sweep, tmp_path / "not_run_yet"], tmp_path / "out")
    assert doc["missing_sweeps"] == [str(tmp_path / "not_run_yet")]
    assert doc["counts"]["failed"] == 1 and "unreadable job_status.json" in doc["problems"][0]["error"]
