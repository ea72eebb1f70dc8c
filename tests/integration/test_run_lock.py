"""One writer per run dir (exoplore/apps/runlock.py): a second writer fails at once with one line
naming the dir and the holder's pid; ``kill -9`` of the holder releases the lock, and the killed
training then resumes with one log row per iteration.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from exoplore.apps.runlock import LOCK_FILE, run_dir_lock
from exoplore.config import ConfigError
from exoplore.learn.checkpoint import list_checkpoints
from tests.helpers import assert_one_row_per_iteration

REPO = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"}
HOLD = textwrap.dedent("""
    import sys, time
    from exoplore.apps.runlock import run_dir_lock
    with run_dir_lock(sys.argv[1]):
        print("held", flush=True)
        time.sleep(120)
""")
TRY = textwrap.dedent("""
    import sys
    from exoplore.apps.runlock import run_dir_lock
    try:
        with run_dir_lock(sys.argv[1]):
            print("acquired")
    except ValueError as err:
        sys.exit(f"error: {err}")
""")


def _python(script: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", script, *args], env=ENV, capture_output=True, text=True, timeout=60
    )


def _holder(folder: Path) -> subprocess.Popen:
    proc = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(folder)], env=ENV, stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout.readline().strip() == "held"
    return proc


def _one_error_line(result: subprocess.CompletedProcess) -> str:
    lines = [ln for ln in (result.stdout + result.stderr).splitlines() if ln.strip()]
    assert result.returncode == 1 and len(lines) == 1 and lines[0].startswith("error: "), lines
    return lines[0]


def test_a_second_writer_is_refused_naming_the_dir_and_the_holders_pid(tmp_path):
    with run_dir_lock(tmp_path):
        line = _one_error_line(_python(TRY, str(tmp_path)))
    assert f"hydra.run.dir='{tmp_path}' is in use by another run (pid {os.getpid()})" in line
    assert _python(TRY, str(tmp_path)).stdout.strip() == "acquired"  # released on leaving the block


def test_kill_9_of_the_holder_releases_the_lock(tmp_path):
    proc = _holder(tmp_path)
    try:
        with pytest.raises(ConfigError, match=f"pid {proc.pid}"), run_dir_lock(tmp_path):
            pass
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    with run_dir_lock(tmp_path / "." / ""):  # the stale file stays and names the new holder
        assert (tmp_path / LOCK_FILE).read_text().strip() == str(os.getpid())


def test_one_process_may_nest_its_own_hold(tmp_path):
    with run_dir_lock(tmp_path), run_dir_lock(tmp_path, "dataset_dir"):
        pass
    with run_dir_lock(tmp_path):
        assert "in use" in _one_error_line(_python(TRY, str(tmp_path)))


def test_sample_py_takes_the_run_dir_and_the_dataset_dir(tmp_path, monkeypatch):
    from exoplore.apps import sample

    def must_not_run(*args, **kwargs):
        raise AssertionError("sampled into a dataset dir held by another process")

    monkeypatch.setattr(sample, "run_dir", lambda: tmp_path / "run")
    monkeypatch.setattr(sample, "run_sampling", must_not_run)
    plan = sample.SamplingPlan(None, None, None, tmp_path / "dataset", {})
    proc = _holder(tmp_path / "dataset")
    try:
        with pytest.raises(
            ConfigError, match=f"dataset_dir='{tmp_path / 'dataset'}' is in use .*pid {proc.pid}"
        ):
            sample.work(None, plan)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    assert (tmp_path / "run" / LOCK_FILE).is_file()  # the run dir was taken first, then let go


@pytest.mark.parametrize("app", ["train", "sample"])
def test_a_refused_writer_leaves_the_first_ones_record_alone(app, tmp_path, generator_path):
    """The lock is taken in the pre-check, before Hydra writes .hydra/*.yaml into the run dir: a
    refused second writer must not overwrite the first one's record of its settings."""
    run = tmp_path / "run"
    record = run / ".hydra" / "config.yaml"
    record.parent.mkdir(parents=True)
    record.write_text("first: writer\n")
    args = {
        "train": ["experiment=smoke", "logger=none"],
        "sample": [f"generator={generator_path}", "n_samples=4", "progress=false"],
    }[app]
    proc = _holder(run)
    try:
        second = subprocess.run(
            [sys.executable, f"{app}.py", *args, "env.physics_threads=1", f"hydra.run.dir={run}"],
            cwd=REPO,
            env=ENV,
            capture_output=True,
            text=True,
            timeout=240,
        )
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    assert f"hydra.run.dir='{run}' is in use by another run (pid {proc.pid})" in _one_error_line(second)
    assert record.read_text() == "first: writer\n"
    assert sorted(p.name for p in record.parent.iterdir()) == ["config.yaml"]  # no hydra.yaml, overrides.yaml


def train_py(run_dir: Path, iterations: int) -> list[str]:
    return [
        sys.executable,
        "train.py",
        "experiment=smoke",
        f"iterations={iterations}",
        "checkpoint_every=1",
        "env.physics_threads=1",
        f"hydra.run.dir={run_dir}",
    ]


def _wait_for(proc: subprocess.Popen, ready, what: str, timeout_s: float = 240) -> None:
    deadline = time.time() + timeout_s
    while not ready():
        assert proc.poll() is None, proc.stderr.read()[-3000:]
        assert time.time() < deadline, f"no {what} in {timeout_s} s"
        time.sleep(0.05)


def test_two_trainings_in_one_dir_then_kill_9_and_resume(tmp_path):
    lock = tmp_path / LOCK_FILE
    first = subprocess.Popen(
        train_py(tmp_path, 200),
        cwd=REPO,
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        _wait_for(first, lambda: lock.is_file() and lock.read_text().strip() == str(first.pid), "lock")
        second = subprocess.run(
            train_py(tmp_path, 200), cwd=REPO, env=ENV, capture_output=True, text=True, timeout=240
        )
        line = _one_error_line(second)
        assert f"'{tmp_path}' is in use by another run (pid {first.pid})" in line
        _wait_for(first, lambda: list_checkpoints(tmp_path / "checkpoints"), "checkpoint")
        first.send_signal(signal.SIGKILL)
        first.wait(timeout=30)
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    assert first.returncode == -signal.SIGKILL
    iterations = list_checkpoints(tmp_path / "checkpoints")[-1][0] + 1
    done = subprocess.run(
        train_py(tmp_path, iterations), cwd=REPO, env=ENV, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert_one_row_per_iteration(tmp_path, iterations)
