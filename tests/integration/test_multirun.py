"""Real multiruns of the smoke config with the local (joblib) launcher, end to end, plus the
contained-task wrapper that keeps one failing job from killing the sweep."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

from exoplore.apps import launchers
from exoplore.apps.launchers import JOB_STATUS_FILE, ContainedTask, JobFailed

torch.set_num_threads(1)

ROOT = Path(__file__).resolve().parents[2]
# Two tiny iterations, one sim thread per job: two jobs fit the two cores.
SMOKE = [
    "experiment=smoke",
    "logger=csv",
    "hydra/launcher=local",
    "hydra.launcher.n_jobs=2",
    "iterations=2",
    "torch_threads=1",
    "env.physics_threads=1",
    "env.horizon_s=2.0",
]


def run_app(*args: str, timeout: int = 240) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def job_of(sweep: Path, num: int) -> Path:
    (job,) = [p for p in sweep.iterdir() if p.is_dir() and p.name.split("_", 1)[0] == str(num)]
    return job


def read_rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def test_sweep_with_a_failing_job_finishes_the_others_and_reports(tmp_path):
    """Three jobs, two at a time: job 1 (env.num_envs=0) fails validation with SystemExit while job 0
    trains; job 0 must not be killed, job 2 must still start, and the report lists all three."""
    sweep = tmp_path / "sweep"
    res = run_app("train.py", "-m", *SMOKE, "env.num_envs=2,0,4", f"hydra.sweep.dir={sweep}")
    assert res.returncode == 1  # Hydra raises the failed job's error once the batch is done
    assert "env.num_envs=0 is not allowed" in res.stderr
    for num, n_envs in ((0, 2), (2, 4)):
        job = job_of(sweep, num)
        assert OmegaConf.load(job / ".hydra/config.yaml").env.num_envs == n_envs
        assert (job / "generator.pt").is_file()
        assert json.loads((job / JOB_STATUS_FILE).read_text())["status"] == "ok"
        rows = (job / "logs/scalars/iteration.csv").read_text().split()
        assert [r.split(",")[0] for r in rows] == ["1", "2"]  # TorchRL CSVLogger rows: step,value
    bad = job_of(sweep, 1)
    status = json.loads((bad / JOB_STATUS_FILE).read_text())
    assert status["status"] == "failed" and "env.num_envs=0" in status["error"]
    assert not (bad / "generator.pt").exists()

    out = tmp_path / "report"
    res = run_app("report.py", f"sweeps={sweep}", f"hydra.run.dir={out}")
    assert res.returncode == 0, res.stderr[-3000:]
    rows = read_rows(out / "sweep_summary.csv")
    assert [(r["env.num_envs"], r["status"]) for r in rows] == [("2", "ok"), ("0", "failed"), ("4", "ok")]
    assert "env.num_envs=0 is not allowed" in rows[1]["error"]
    assert [float(r["final/iteration"]) for r in (rows[0], rows[2])] == [2.0, 2.0]
    for r in (rows[0], rows[2]):  # the summary's final value is the last logged one
        last = (sweep / r["job"] / "logs/scalars/train/reward.csv").read_text().split()[-1]
        assert float(r["final/train/reward"]) == pytest.approx(float(last.split(",")[1]))
    curve = read_rows(out / "curves" / "train_reward.csv")
    assert sorted({c["job"] for c in curve}) == ["env.num_envs=2", "env.num_envs=4"] and len(curve) == 4
    assert (out / "curves" / "train_reward.png").stat().st_size > 0
    report = json.loads((out / "report.json").read_text())
    assert report["counts"] == {"ok": 2, "failed": 1, "missing": 0, "interrupted": 0}
    assert [p["num"] for p in report["problems"]] == [1]


# ---------------------------------------------------------------------------- the wrapper itself
@pytest.fixture
def job_dir(tmp_path, monkeypatch):
    monkeypatch.setattr(launchers, "_output_dir", lambda: tmp_path)
    return tmp_path


def status_of(job_dir: Path) -> dict:
    return json.loads((job_dir / JOB_STATUS_FILE).read_text())


def test_contained_task_passes_results_through(job_dir):
    assert ContainedTask(lambda cfg: cfg * 2)(21) == 42
    assert status_of(job_dir)["status"] == "ok"


def test_contained_task_turns_system_exit_into_an_exception(job_dir):
    def app(cfg):
        raise SystemExit("config error: env.num_envs=0 is not allowed")

    with pytest.raises(JobFailed, match="env.num_envs=0"):  # an Exception: Hydra records it as FAILED
        ContainedTask(app)(None)
    assert status_of(job_dir) | {"wall_s": 0} == {
        "status": "failed",
        "error": "config error: env.num_envs=0 is not allowed",
        "traceback": None,
        "wall_s": 0,
    }


def test_contained_task_keeps_the_traceback_of_an_error(job_dir):
    def app(cfg):
        raise ValueError("boom")

    with pytest.raises(ValueError, match="boom"):
        ContainedTask(app)(None)
    status = status_of(job_dir)
    assert status["error"] == "ValueError: boom" and "raise ValueError" in status["traceback"]


def test_contained_task_zero_exit_is_success_and_interrupt_propagates(job_dir):
    def done(cfg):
        raise SystemExit(0)

    assert ContainedTask(done)(None) is None and status_of(job_dir)["status"] == "ok"

    def stop(cfg):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        ContainedTask(stop)(None)
    assert status_of(job_dir)["status"] == "interrupted"
