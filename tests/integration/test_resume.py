"""Resume: refuse a checkpoint of another config or a run dir of invalid checkpoints, start over
only with ``resume=fresh``, and leave one log row per finished iteration after kill -9 + resume.

The in-process tests use the stand-in env (tests/envs_stub.py); the kill tests run trainings as
subprocesses (the stand-in fast, ``train.py experiment=smoke`` on the real env marked slow).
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
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict

from exoplore.config import ConfigError, train_config
from exoplore.learn.checkpoint import list_checkpoints
from exoplore.learn.episodes import unstable_resets
from exoplore.learn.resume import (
    RESUME_SAFE_KEYS,
    ResumePoint,
    as_dict,
    check_compatible,
    config_differences,
    is_safe,
    stored_config,
)
from exoplore.learn.run import run
from exoplore.learn.trainer import Trainer
from exoplore.tracking import WANDB_DIR, WANDB_ID_FILE, Tracker, kept_rows, truncate_scalar_logs
from tests.envs_stub import make_stub_env
from tests.helpers import SCALARS, assert_one_row_per_iteration, csv_rows

torch.set_num_threads(1)

REPO = Path(__file__).resolve().parents[2]
CONF_DIR = REPO / "conf"
TINY = [
    "experiment=smoke",
    "logger=none",
    "env.num_envs=4",
    "env.physics_threads=1",
    "ppo.frames_per_batch=128",
    "ppo.minibatch_size=32",
    "ppo.epochs=1",
    "ppo.hidden=[32,32]",
    "mcn.hidden=[32,32]",
    "mcn.epochs=1",
    "mcn.minibatch_size=32",
    "checkpoint_every=1",
]


def no_env(cfg):
    raise AssertionError("the env was built although the resume should have been refused first")


def train_stub(cfg, run_dir):
    return run(train_config(cfg), run_dir, make_stub_env, progress=False)


# ------------------------------------------------------------------------------ compatibility
def test_resume_refuses_another_exo_pathology_or_network_width(compose, tmp_path):
    train_stub(compose(TINY + ["iterations=1"]), tmp_path)
    with pytest.raises(ConfigError) as err:
        run(train_config(compose(TINY + ["iterations=2", "exo=none", "pathology=crouch"])), tmp_path, no_env)
    msg = str(err.value)
    assert "\n" not in msg and "exo.enabled (True -> False)" in msg
    assert "pathology.name ('healthy' -> 'crouch')" in msg and "iteration 1" in msg
    assert "resume=fresh" in msg and "iterations" not in msg.split("differing keys:")[1].split(";")[0]
    with pytest.raises(ConfigError, match=r"ppo\.hidden \(\[32, 32\] -> \[16, 16\]\)"):
        run(train_config(compose(TINY + ["iterations=2", "ppo.hidden=[16,16]"])), tmp_path, no_env)
    with pytest.raises(ConfigError, match=r"differing keys: mcn\.hidden .*, reward\.terms\.hei\.weight"):
        run(train_config(compose(TINY + ["mcn.hidden=[8]", "reward.terms.hei.weight=0.5"])), tmp_path, no_env)
    with pytest.raises(ConfigError, match=r"differing keys: seed \(0 -> 1\)"):
        run(train_config(compose(TINY + ["seed=1"])), tmp_path, no_env)
    assert [s for s, _ in list_checkpoints(tmp_path / "checkpoints")] == [1]  # nothing was touched


def test_resume_from_another_run_dir_is_checked_too(compose, tmp_path):
    train_stub(compose(TINY + ["iterations=1"]), tmp_path / "src")
    match = r"src/checkpoints \(iteration 1\).*env\.horizon_s \(4\.0 -> 2\.0\)"
    with pytest.raises(ConfigError, match=match):
        cfg = train_config(compose(TINY + ["env.horizon_s=2.0", f"resume={tmp_path / 'src'}"]))
        run(cfg, tmp_path / "dst", no_env)


def test_resume_allows_the_safe_keys_and_applies_them(compose, tmp_path):
    train_stub(compose(TINY + ["iterations=1"]), tmp_path)
    safe = [
        "iterations=2",
        "checkpoint_every=2",
        "torch_threads=1",
        "experiment_name=other",
        "logger=csv",
        "env.num_envs=8",
        "ppo.lr=1e-4",
        "ppo.lr_final=null",
        "ppo.epochs=2",
        "ppo.minibatch_size=64",
        "mcn.lr=3e-4",
        "mcn.epochs=2",
    ]
    cfg = compose(TINY + safe)
    trainer = Trainer(train_config(cfg), make_stub_env(cfg), tmp_path, progress=False)
    assert trainer.iteration == 1 and trainer.num_envs == 8
    assert trainer.mcn_trainer.optimizer.param_groups[0]["lr"] == pytest.approx(3e-4)
    trainer.train()
    trainer.close()
    assert trainer.iteration == 2 and trainer.ppo.optimizer.param_groups[0]["lr"] == pytest.approx(1e-4)


def test_config_differences_and_the_safe_list():
    old = {"a": 1, "ppo": {"hidden": [4, 4], "lr": 1.0}, "logger": {"backend": "csv"}}
    new = {"a": 1, "ppo": {"hidden": [4, 8], "lr": 2.0}, "logger": {"backend": "wandb", "x": 1}, "b": 2}
    assert config_differences(old, new) == ["b", "logger.backend", "logger.x", "ppo.hidden", "ppo.lr"]
    assert [k for k in config_differences(old, new) if not is_safe(k)] == ["b", "ppo.hidden"]
    assert is_safe("logger.wandb.mode") and is_safe("env.physics_threads") and not is_safe("env.horizon_s")
    # the assist's schedule may change (its level is in the checkpoint), its gains may not
    assert is_safe("assist.off_below") and is_safe("assist.min_terms.gait/vel")
    assert not is_safe("assist.kp_vertical") and not is_safe("assist.name")
    assert not any(k in RESUME_SAFE_KEYS for k in ("seed", "ppo.hidden", "mcn.hidden", "exo", "env.sim_hz"))


def test_a_checkpoint_stored_under_an_old_exo_key_name_is_refused(compose):
    # a config under another key name is another config: refused, naming both keys
    cfg = compose(["exo=gems", "reward=hei"])
    old = OmegaConf.to_yaml(cfg).replace("  kappa:", "  gain_nm:")
    point = ResumePoint({"config": old}, 3, Path("old.pt"))
    assert config_differences(stored_config(point.state), as_dict(cfg)) == ["exo.gain_nm", "exo.kappa"]
    both = r"differing keys: exo.gain_nm \(.* -> <absent>\), exo.kappa \(<absent> -> "
    with pytest.raises(ConfigError, match=both):
        check_compatible(point, train_config(cfg))


# ------------------------------------------------------------------------------ invalid / fresh
def test_a_run_dir_of_invalid_checkpoints_is_refused_until_resume_fresh(compose, tmp_path):
    cfg = compose(TINY + ["iterations=2", "logger=csv"])
    train_stub(cfg, tmp_path)
    for _, path in list_checkpoints(tmp_path / "checkpoints"):
        path.write_bytes(path.read_bytes()[:100])  # truncated
    with pytest.raises(
        ConfigError,
        match=r"holds no valid checkpoint: ckpt_2\.pt \(.*truncated.*\), "
        r"ckpt_1\.pt .*resume=fresh",
    ):
        run(train_config(cfg), tmp_path, no_env)
    generator = (tmp_path / "generator.pt").read_bytes()
    with pytest.raises(ConfigError, match="holds no valid checkpoint"):  # also with resume=PATH elsewhere
        run(train_config(compose(TINY + [f"resume={tmp_path / 'elsewhere'}"])), tmp_path, no_env)
    assert (tmp_path / "generator.pt").read_bytes() == generator

    (tmp_path / SCALARS / "stale.csv").write_text("7,1.0\n")
    train_stub(compose(TINY + ["iterations=1", "logger=csv", "resume=fresh"]), tmp_path)
    assert [s for s, _ in list_checkpoints(tmp_path / "checkpoints")] == [1]
    assert not (tmp_path / SCALARS / "stale.csv").exists()
    assert (tmp_path / SCALARS / "iteration.csv").read_text() == "1,1.0\n"


def test_a_misspelt_resume_keyword_is_a_config_error(compose, tmp_path):
    with pytest.raises(ConfigError, match="resume='frsh' is not allowed; allowed: 'fresh'"):
        run(train_config(compose(TINY + ["resume=frsh"])), tmp_path, no_env)


# ------------------------------------------------------------------------------ log truncation
def test_truncation_keeps_one_row_per_step_up_to_the_resumed_one(tmp_path):
    text = "1,0.5\n2,0.25\n3,1.0\n4,2.0\n3,9.0\n4,8.0\n5,7.0\n6,0."  # a resume without the fix, a torn line
    assert kept_rows(text, 4) == "1,0.5\n2,0.25\n3,9.0\n4,8.0\n"
    assert kept_rows("1,0.5\n2,", 4) == "1,0.5\n" and kept_rows("", 3) == ""
    path = tmp_path / SCALARS / "ppo" / "kl.csv"
    path.parent.mkdir(parents=True)
    path.write_text(text)
    (tmp_path / SCALARS / "iteration.csv").write_text("1,1.0\n")
    assert truncate_scalar_logs(tmp_path, 2) == [path]  # untouched files are not rewritten
    assert path.read_text() == "1,0.5\n2,0.25\n"
    assert not list(path.parent.glob(".*tmp"))


def test_wandb_resume_keeps_the_run_id_and_rewinds(tmp_path, monkeypatch):
    monkeypatch.setenv("WANDB_SILENT", "true")
    cfg = {"backend": "wandb", "wandb": {"project": "exoplore-test", "mode": "offline"}}
    with Tracker(cfg, tmp_path, resume_step=0) as tr:
        tr.log({"a": 1.0, "b": 2.0}, 1)
        tr.log({"a": 1.5}, 2)
    run_id = (tmp_path / WANDB_DIR / WANDB_ID_FILE).read_text()
    with Tracker(cfg, tmp_path, resume_step=1) as tr:
        assert tr._logger.experiment.id == run_id
        assert tr._logger.experiment.settings.resume_from.value == 1
        tr.log({"a": 3.0}, 2)
    runs = sorted((tmp_path / WANDB_DIR).glob("offline-run-*"))
    assert len(runs) == 2 and all(r.name.endswith(run_id) for r in runs)


# ------------------------------------------------------------------------------ unstable resets
def test_unstable_resets_counts_the_sims_reset_for_instability():
    done = torch.tensor([[False, True, False], [True, False, True]])
    unstable = torch.tensor([[False, True, False], [False, False, True]])
    batch = TensorDict({"next": {"info": {"unstable": unstable}}}, [2, 3])
    assert unstable_resets(batch, done) == {"train/unstable_resets": 2.0}
    assert unstable_resets(TensorDict({}, [2, 3]), done) == {}


# ------------------------------------------------------------------------------ kill -9 and resume
STUB_SCRIPT = textwrap.dedent("""
    import sys, torch
    torch.set_num_threads(1)
    from hydra import compose, initialize_config_dir
    from exoplore.config import train_config
    from exoplore.learn.run import run
    from tests.envs_stub import make_stub_env
    with initialize_config_dir(config_dir=sys.argv[1], version_base="1.3"):
        cfg = compose("train", overrides=sys.argv[3:])
    run(train_config(cfg), sys.argv[2], make_stub_env, progress=False)
""")


def logged_iterations(run_dir: Path) -> int:
    path = run_dir / SCALARS / "iteration.csv"
    return len(path.read_text().splitlines()) if path.is_file() else 0


def kill_when(cmd: list[str], run_dir: Path, rows: int, delay_s: float, timeout_s: float = 120) -> None:
    """Start ``cmd``; kill -9 it ``delay_s`` after iteration.csv holds ``rows`` rows."""
    assert logged_iterations(run_dir) < rows  # rows left by the previous attempt do not count
    env = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.time() + timeout_s
    try:
        while logged_iterations(run_dir) < rows:
            assert proc.poll() is None, proc.stderr.read().decode()[-3000:]
            assert time.time() < deadline, f"no {rows} logged iterations in {timeout_s} s"
            time.sleep(0.02)
        time.sleep(delay_s)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL


def killed_past_the_checkpoint(run_dir: Path) -> bool:
    """The kill left rows beyond the newest checkpoint: what the resume must cut."""
    newest = list_checkpoints(run_dir / "checkpoints")[-1][0]
    return max(s for s, _ in csv_rows(run_dir / SCALARS / "iteration.csv")) > newest


def test_kill_9_then_resume_leaves_one_log_row_per_iteration(compose, tmp_path):
    over = [o for o in TINY if o not in ("logger=none", "checkpoint_every=1")]
    over += ["logger=csv", "iterations=9", "checkpoint_every=2"]
    cmd = [sys.executable, "-c", STUB_SCRIPT, str(CONF_DIR), str(tmp_path), *over]
    past = []
    for rows, delay in ((3, 0.0), (5, 0.03)):  # at an iteration's end, then inside the next one
        kill_when(cmd, tmp_path, rows, delay)
        past.append(killed_past_the_checkpoint(tmp_path))
    assert any(past)  # the test bites: a kill left rows that the resume had to cut
    train_stub(compose(over), tmp_path)  # the same run, resumed here (saves a process start)
    assert_one_row_per_iteration(tmp_path, 9)


def train_py(run_dir: Path, *extra: str) -> list[str]:
    return [
        sys.executable,
        "train.py",
        "experiment=smoke",
        "iterations=8",
        "checkpoint_every=2",
        "env.physics_threads=1",
        f"hydra.run.dir={run_dir}",
        *extra,
    ]


@pytest.mark.slow
def test_train_py_kill_9_resume_and_refusal_on_the_real_env(tmp_path):
    cmd = train_py(tmp_path)
    for rows, delay in ((3, 0.0), (4, 0.5), (6, 0.05)):
        kill_when(cmd, tmp_path, rows, delay, timeout_s=300)
    done = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert_one_row_per_iteration(tmp_path, 8)
    assert [s for s, _ in csv_rows(tmp_path / SCALARS / "train" / "unstable_resets.csv")] == list(range(1, 9))
    refused = subprocess.run(
        train_py(tmp_path, "exo=none", "pathology=crouch"),
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )
    lines = (refused.stdout + refused.stderr).strip().splitlines()
    assert refused.returncode == 1 and len(lines) == 1, lines
    assert lines[0].startswith("error: resume:")
    assert "exo.enabled" in lines[0] and "pathology.name" in lines[0]
