import csv

import pytest

from exoplore.tracking import Tracker


def test_csv_backend_writes_metrics_in_run_dir(tmp_path):
    with Tracker({"backend": "csv", "log_every": 2}, tmp_path, config={"a": 1}) as tr:
        for step in range(5):
            tr.log({"loss": step * 1.5, "nan": float("nan")}, step)
    files = list(tmp_path.rglob("loss.csv"))
    assert len(files) == 1
    rows = list(csv.reader(files[0].open()))
    # log_every=2 keeps steps 0, 2, 4; NaN values are skipped.
    assert [(int(r[0]), float(r[1])) for r in rows] == [(0, 0.0), (2, 3.0), (4, 6.0)]
    assert not list(tmp_path.rglob("nan.csv"))


def test_none_backend_records_nothing(tmp_path):
    with Tracker({"backend": "none"}, tmp_path) as tr:
        tr.log({"x": 1.0}, 0)
    assert not any(tmp_path.iterdir())


def test_unknown_backend_is_refused(tmp_path):
    with pytest.raises(ValueError, match="logger.backend='tb' is not allowed"):
        Tracker({"backend": "tb"}, tmp_path)


def test_wandb_offline_run_is_finished_on_disk(tmp_path, monkeypatch):
    monkeypatch.setenv("WANDB_SILENT", "true")
    cfg = {
        "backend": "wandb",
        "log_every": 1,
        "wandb": {"project": "exoplore-test", "mode": "offline", "job_type": "train"},
    }
    with Tracker(cfg, tmp_path, config={"seed": 3}, run_name="t", group="sweep1") as tr:
        tr.log({"reward": 0.5}, 1)
    runs = list((tmp_path / "wandb").glob("offline-run-*"))
    assert len(runs) == 1
    assert list(runs[0].glob("*.wandb")), "offline run file missing"
