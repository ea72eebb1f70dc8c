"""The training loop on the stand-in env: one full iteration, learning, checkpoint/resume
(exact reproduction, resume=PATH, kill -9), export -> load, and the smoke preset."""

from __future__ import annotations

import copy
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import torch
import yaml
from tensordict import TensorDict

from exoplore.config import ConfigError, train_config
from exoplore.learn.checkpoint import list_checkpoints
from exoplore.learn.export import load_generator
from exoplore.learn.run import run
from exoplore.learn.trainer import Trainer
from exoplore.learn.training_env import make_training_env
from tests.envs_stub import OBS_DIM, make_stub_env
from tests.helpers import TINY

torch.set_num_threads(1)

REPO = Path(__file__).resolve().parents[2]
CONF_DIR = REPO / "conf"


def params(module):
    return [p.detach().clone() for p in module.parameters()]


def changed(before, module):
    return any(not torch.equal(a, b) for a, b in zip(before, module.parameters(), strict=True))


def make_trainer(cfg, run_dir, **env_kw):
    cfg = train_config(cfg)
    return Trainer(cfg, make_stub_env(cfg, **env_kw), run_dir, progress=False)


def test_one_iteration_collects_trains_ppo_and_mcn(compose, tmp_path):
    cfg = compose(TINY + ["iterations=1"])
    trainer = make_trainer(cfg, tmp_path)
    actor0, critic0, mcn0 = params(trainer.posenet.actor), params(trainer.posenet.critic), params(trainer.mcn)
    metrics = trainer.step()
    assert trainer.iteration == 1 and trainer.frames == 128
    assert changed(actor0, trainer.posenet.actor) and changed(critic0, trainer.posenet.critic)
    assert changed(mcn0, trainer.mcn)  # the env's own MCN object, updated in place
    assert trainer.mcn is trainer.base_env.mcn
    assert trainer.posenet.normalizer.count == 128
    for key in (
        "ppo/kl",
        "ppo/clip_fraction",
        "ppo/entropy",
        "ppo/explained_variance",
        "ppo/loss_critic",
        "ppo/loss_objective",
        "ppo/kl_coef",
        "mcn/loss",
        "mcn/relative_torque_error",
        "reward_terms/track",
        "reward_terms/upright",
        "reward_terms/effort",
        "train/reward",
        "train/velocity_error",
        "time/env_steps_per_s",
        "curriculum/spread",
    ):
        assert key in metrics and math.isfinite(metrics[key]), key
    assert metrics["mcn/num_tuples"] == 128
    assert list_checkpoints(tmp_path / "checkpoints")[-1][0] == 1
    trainer.close()


def test_update_runs_with_update_threads_and_collection_with_torch_threads(compose, tmp_path):
    cfg = compose(TINY + ["iterations=1", "torch_threads=1", "update_threads=2"])
    trainer = make_trainer(cfg, tmp_path)
    seen = {}
    ppo_update = trainer.ppo.update

    def spy(batch):
        seen["update"] = torch.get_num_threads()
        return ppo_update(batch)

    trainer.ppo.update = spy
    trainer.step()
    assert seen["update"] == 2 and torch.get_num_threads() == 1  # restored for the next collection
    trainer.close()


def test_episode_length_in_seconds_and_velocity_error(compose, tmp_path):
    # No drift termination: every episode is truncated at horizon_s = 0.4 s (20 steps of 50 Hz).
    cfg = compose(TINY + ["iterations=1", "env.horizon_s=0.4"])
    trainer = make_trainer(cfg, tmp_path, drift_limit=float("inf"))
    batch_steps = 128 // 4
    m = trainer.step()
    assert m["train/episode_length_s"] == pytest.approx(0.4)
    assert m["train/episodes"] == 4  # one finished episode per sim in the first 32 steps
    m = trainer.step()
    assert m["train/episodes"] == 4 * ((2 * batch_steps) // 20) - 4
    trainer.close()


def test_ppo_improves_the_stand_in_task(compose, tmp_path):
    cfg = compose(
        TINY
        + [
            "env.num_envs=16",
            "ppo.frames_per_batch=1024",
            "ppo.minibatch_size=256",
            "ppo.epochs=4",
            "ppo.lr=3e-3",
            "ppo.log_std=-0.5",
            "ppo.log_std_upper_body=-1.0",
            "env.horizon_s=2.0",
            "checkpoint_every=1000",
            "iterations=15",
        ]
    )
    trainer = make_trainer(cfg, tmp_path)
    history = [trainer.step() for _ in range(15)]
    trainer.close()
    first = sum(h["train/reward"] for h in history[:3]) / 3
    last = sum(h["train/reward"] for h in history[-3:]) / 3
    assert last > first + 0.15, (first, last)
    assert history[-1]["train/velocity_error"] < history[0]["train/velocity_error"] - 0.2
    assert history[-1]["mcn/relative_torque_error"] < history[0]["mcn/relative_torque_error"]


def full_state(trainer):
    return {
        "actor": trainer.posenet.actor.state_dict(),
        "critic": trainer.posenet.critic.state_dict(),
        "mcn": trainer.mcn.state_dict(),
        "ppo": trainer.ppo.state_dict(),
        "mcn_opt": trainer.mcn_trainer.optimizer.state_dict(),
    }


def assert_same(a, b, path="state"):
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            assert_same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{path}[{i}]")
    elif isinstance(a, torch.Tensor):
        assert torch.equal(a, b), path
    else:
        assert a == b, path


def test_resume_reproduces_an_uninterrupted_run(compose, tmp_path):
    # Deterministic stand-in: no termination, and the horizon is one batch (32 steps of 50 Hz),
    # so every episode ends at a batch boundary and a resumed run sees the very same episodes.
    over = TINY + ["env.horizon_s=0.64"]
    straight = make_trainer(compose(over + ["iterations=4"]), tmp_path / "a", drift_limit=float("inf"))
    straight.train()
    straight.close()

    first = make_trainer(compose(over + ["iterations=2"]), tmp_path / "b", drift_limit=float("inf"))
    first.train()
    first.close()
    resumed = make_trainer(compose(over + ["iterations=4"]), tmp_path / "b", drift_limit=float("inf"))
    assert resumed.iteration == 2 and resumed.frames == 256
    assert resumed.ppo.num_updates == 2 and resumed.mcn_trainer.num_updates == 2
    assert resumed.base_env.reward_composer.iteration == 2
    resumed.train()
    resumed.close()
    assert resumed.iteration == straight.iteration == 4
    assert_same(full_state(resumed), full_state(straight))


def test_resume_from_another_run_via_cfg_resume(compose, tmp_path):
    src = make_trainer(compose(TINY + ["iterations=2"]), tmp_path / "src")
    src.train()
    src.close()
    cfg = compose(TINY + ["iterations=3", f"resume={tmp_path / 'src'}"])
    trainer = make_trainer(cfg, tmp_path / "dst")
    assert trainer.iteration == 2
    assert_same(trainer.posenet.actor.state_dict(), src.posenet.actor.state_dict())
    trainer.train()
    trainer.close()
    assert [s for s, _ in list_checkpoints(tmp_path / "dst" / "checkpoints")] == [3]
    with pytest.raises(FileNotFoundError, match="no valid checkpoint"):
        make_trainer(compose(TINY + [f"resume={tmp_path / 'nothing'}"]), tmp_path / "x")


def test_init_from_starts_a_new_run_from_another_runs_networks(compose, tmp_path):
    """init_from: the networks of the source's newest checkpoint, under another config (here a
    new learning rate and seed), from iteration 0; the export records where they came from."""
    src = make_trainer(compose(TINY + ["iterations=2"]), tmp_path / "src")
    src.train()
    src.close()
    cfg = compose(TINY + ["iterations=1", "ppo.lr=3e-4", "seed=5", f"init_from={tmp_path / 'src'}"])
    trainer = make_trainer(cfg, tmp_path / "dst")
    assert trainer.iteration == 0 and trainer.frames == 0
    assert_same(trainer.posenet.actor.state_dict(), src.posenet.actor.state_dict())
    assert_same(trainer.posenet.critic.state_dict(), src.posenet.critic.state_dict())
    assert_same(trainer.mcn.state_dict(), src.mcn.state_dict())
    assert trainer.posenet.normalizer.count == src.posenet.normalizer.count == 256
    trainer.train()
    meta = load_generator(trainer.export()).meta
    trainer.close()
    assert meta["iteration"] == 1
    assert meta["init_from"]["iteration"] == 2 and meta["init_from"]["frames"] == 256
    # the run's own checkpoint wins over init_from when it is continued, and keeps the record
    again = make_trainer(
        compose(TINY + ["iterations=2", "ppo.lr=3e-4", "seed=5", f"init_from={tmp_path / 'src'}"]),
        tmp_path / "dst",
    )
    assert again.iteration == 1 and again.init_source["iteration"] == 2
    again.close()


def test_init_from_continues_the_sources_schedule_clock(compose, tmp_path):
    """A fine-tune trains under the curriculum weights and learning rate of its source's
    iteration on (the stub's effort weight ramps 0 -> 0.1 over iterations 0-4, the lr decays
    1e-3 -> 5e-4 over 4), a fine-tune of a fine-tune keeps counting, and a resume keeps it."""
    lr = ["ppo.lr=1e-3", "ppo.lr_final=5e-4", "ppo.lr_decay_iters=4"]
    src = make_trainer(compose(TINY + lr + ["iterations=2"]), tmp_path / "src")
    src.train()
    src.close()
    from_src = f"init_from={tmp_path / 'src'}"
    tune = make_trainer(compose(TINY + lr + ["iterations=1", from_src]), tmp_path / "a")
    assert (tune.iteration, tune.schedule_iteration) == (0, 2)
    first = tune.step()  # its first iteration runs at schedule iteration 2 of the ramp
    assert first["curriculum/weight/effort"] == pytest.approx(0.1 * 2 / 4)
    assert first["ppo/lr"] == pytest.approx(1e-3 + 2 / 4 * (5e-4 - 1e-3))
    tune.save()
    tune.close()
    again = make_trainer(compose(TINY + lr + ["iterations=2", from_src]), tmp_path / "a")
    assert (again.iteration, again.schedule_iteration) == (1, 3)  # resumed: 1 + the source's 2
    again.close()
    chain = make_trainer(compose(TINY + lr + ["iterations=1", f"init_from={tmp_path / 'a'}"]), tmp_path / "b")
    assert chain.init_source["schedule_offset"] == 3 and chain.schedule_iteration == 3
    chain.close()


def test_init_from_bad_sources_fail_with_the_key(compose, tmp_path):
    src = make_trainer(compose(TINY + ["iterations=1"]), tmp_path / "src")
    src.train()
    src.close()
    with pytest.raises(ConfigError, match=r"init_from=.*networks do not fit this config"):
        make_trainer(compose(TINY + ["ppo.hidden=[16,16]", f"init_from={tmp_path / 'src'}"]), tmp_path / "a")
    with pytest.raises(ConfigError, match=r"init_from=.*no valid checkpoint"):
        make_trainer(compose(TINY + [f"init_from={tmp_path / 'nothing'}"]), tmp_path / "b")


def test_frames_per_batch_must_be_a_multiple_of_num_envs(compose, tmp_path):
    with pytest.raises(
        ValueError,
        match=r"ppo.frames_per_batch=130 is not allowed; allowed: a multiple of "
        r"env.num_envs=4",
    ):
        make_trainer(compose(TINY + ["ppo.frames_per_batch=130", "ppo.minibatch_size=10"]), tmp_path)


def test_export_then_load_gives_the_actor_mean_and_the_mcn(compose, tmp_path):
    cfg = compose(TINY + ["iterations=2"])
    trainer = make_trainer(cfg, tmp_path)
    trainer.train()
    path = trainer.export(tmp_path / "gen.pt")
    trainer.close()
    gen = load_generator(path)
    obs = torch.randn(9, OBS_DIM) * 2
    with torch.no_grad():
        td = trainer.posenet.actor(TensorDict({"observation": obs}, [9]))  # deterministic by default
    assert torch.allclose(gen.policy(obs), td["loc"], atol=1e-6)
    assert torch.equal(td["action"], td["loc"])
    A, b = torch.rand(5, 2, 3) * 20, torch.rand(5, 2)
    assert torch.allclose(gen.mcn(A, b), trainer.mcn(A, b))
    assert gen.meta["iteration"] == 2 and gen.obs_dim == OBS_DIM and gen.act_dim == 3
    out = gen.policy_module()(TensorDict({"observation": obs}, [9]))
    assert torch.allclose(out["action"], td["loc"], atol=1e-6)
    with pytest.raises(ValueError, match="observation has 5 features; the generator expects 4"):
        gen.policy(torch.zeros(2, 5))
    torch.save({"format": "other"}, tmp_path / "bad.pt")
    with pytest.raises(ValueError, match="not an exoplore generator export"):
        load_generator(tmp_path / "bad.pt")


def test_run_writes_metrics_checkpoints_and_the_export(compose, tmp_path):
    cfg = train_config(compose([o for o in TINY if o != "logger=none"] + ["iterations=2", "logger=csv"]))
    result = run(cfg, tmp_path, make_stub_env, progress=False)
    assert result.generator == tmp_path / "generator.pt" and result.generator.is_file()
    scalars = tmp_path / "logs" / "scalars"
    rows = (scalars / "train" / "reward.csv").read_text().split()
    assert [r.split(",")[0] for r in rows] == ["1", "2"]  # one row per iteration, step = iteration
    # the returned metrics are the last iteration's, as logged
    assert result.metrics["iteration"] == 2.0
    assert result.metrics["train/reward"] == pytest.approx(float(rows[-1].split(",")[1]), rel=1e-6)
    for name in (
        "ppo/kl",
        "ppo/clip_fraction",
        "ppo/explained_variance",
        "mcn/loss",
        "reward_terms/track",
        "time/env_steps_per_s",
    ):
        assert (scalars / f"{name}.csv").is_file(), name
    assert [s for s, _ in list_checkpoints(tmp_path / "checkpoints")] == [1, 2]
    # a second run in the same dir continues from its checkpoints (here: already done, nothing logged)
    again = run(copy.deepcopy(cfg), tmp_path, make_stub_env, progress=False)
    assert load_generator(again.generator).meta["iteration"] == 2 and again.metrics == {}
    assert len((scalars / "train" / "reward.csv").read_text().split()) == 2


def _self_before_experiment() -> bool:
    names = [
        next(iter(d)) if isinstance(d, dict) else d
        for d in yaml.safe_load((CONF_DIR / "train.yaml").read_text())["defaults"]
    ]
    return names.index("_self_") < names.index("optional experiment")


@pytest.mark.xfail(
    not _self_before_experiment(),
    strict=True,
    reason="conf/train.yaml lists _self_ after the experiment preset, so train.yaml's own "
    "iterations/checkpoint_every/experiment_name win over experiment=smoke",
)
def test_smoke_preset_sets_its_iterations(compose):
    cfg = compose(["experiment=smoke"])
    assert (cfg.iterations, cfg.checkpoint_every, cfg.experiment_name) == (3, 1, "smoke")


def test_smoke_preset_trains_end_to_end_quickly(compose, tmp_path):
    cfg = compose(["experiment=smoke", "logger=none", "iterations=3", "checkpoint_every=1"])
    assert (cfg.env.num_envs, cfg.ppo.frames_per_batch, cfg.ppo.hidden) == (4, 256, [64, 64])
    start = time.perf_counter()
    run(train_config(cfg), tmp_path, make_stub_env, progress=False)
    assert time.perf_counter() - start < 30
    assert [s for s, _ in list_checkpoints(tmp_path / "checkpoints")] == [1, 2, 3]


KILL_SCRIPT = textwrap.dedent("""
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


def train_then_signal(run_dir: Path, overrides: list[str], ready, signum: int) -> subprocess.Popen:
    """Train in a subprocess until ``ready()``, send it ``signum``, wait for it to end."""
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen(
        [sys.executable, "-c", KILL_SCRIPT, str(CONF_DIR), str(run_dir), *overrides],
        cwd=REPO,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    deadline = time.time() + 60
    try:
        while time.time() < deadline and not ready():
            assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
            time.sleep(0.05)
        proc.send_signal(signum)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc


def test_kill_9_during_training_then_resume_continues_the_counter(compose, tmp_path):
    ckpts = tmp_path / "checkpoints"
    proc = train_then_signal(
        tmp_path,
        TINY + ["iterations=100000"],
        lambda: any(s >= 3 for s, _ in list_checkpoints(ckpts)),
        signal.SIGKILL,
    )
    assert proc.returncode == -signal.SIGKILL
    latest = list_checkpoints(ckpts)[-1][0]
    assert latest >= 3
    trainer = make_trainer(compose(TINY + [f"iterations={latest + 1}"]), tmp_path)
    # checkpoints are renamed into place, so the newest file is complete and is where it resumes
    assert trainer.iteration == latest and trainer.ppo.num_updates == latest
    trainer.train()
    trainer.close()
    assert trainer.iteration == latest + 1 and trainer.ppo.num_updates == latest + 1


def test_sigterm_stops_after_the_iteration_with_a_checkpoint_and_the_export(compose, tmp_path):
    # no periodic checkpoint: whatever is on disk afterwards was written because of the signal
    over = TINY + ["iterations=100000", "checkpoint_every=100000", "logger=csv"]
    rows = tmp_path / "logs" / "scalars" / "iteration.csv"
    three_rows = lambda: rows.exists() and len(rows.read_text().splitlines()) >= 3  # noqa: E731
    proc = train_then_signal(tmp_path, over, three_rows, signal.SIGTERM)
    assert proc.returncode == 0, proc.stderr.read().decode()[-2000:]
    ((step, _),) = list_checkpoints(tmp_path / "checkpoints")
    assert step >= 2 and load_generator(tmp_path / "generator.pt").meta["iteration"] == step


def test_one_iteration_on_the_real_gait_env(compose, tmp_path):
    """The trainer against the real env's key contract (smoke sizes, one iteration)."""
    cfg = train_config(compose(["experiment=smoke", "logger=none", "iterations=1", "env.physics_threads=1"]))
    trainer = Trainer(cfg, make_training_env(cfg), tmp_path, progress=False)
    mcn0 = params(trainer.mcn)
    metrics = trainer.step()
    trainer.close()
    assert trainer.frames == cfg.ppo.frames_per_batch and changed(mcn0, trainer.mcn)
    for key in ("ppo/kl", "mcn/relative_torque_error", "train/velocity_error", "reward_terms/gait"):
        assert math.isfinite(metrics[key]), key
    assert torch.equal(trainer.posenet.head.log_std > 0.75, ~trainer.base_env.upper_body_action_mask)


def test_a_diverged_update_stops_the_run_and_keeps_the_last_good_checkpoint(compose, tmp_path):
    """A learning rate of 1e30 (finite, so no config check stops it) sends the weights to
    inf/NaN in iteration 2's update: the run stops with one DivergenceError naming the
    quantity, and iteration 1's checkpoint stays the newest."""
    from exoplore.learn.divergence import DivergenceError

    trainer = make_trainer(compose(TINY + ["iterations=1", "ppo.lr_final=null"]), tmp_path / "run")
    trainer.train()
    trainer.cfg.ppo.lr = 1e30  # read at every iteration
    trainer.cfg.iterations = 3
    with pytest.raises(DivergenceError, match=r"iteration 2's update.*(loss|grad_norm|actor)"):
        trainer.train()
    trainer.close()
    assert [s for s, _ in list_checkpoints(tmp_path / "run" / "checkpoints")] == [1]


def test_check_update_names_the_first_non_finite_quantity():
    from torch import nn

    from exoplore.learn.divergence import DivergenceError, check_update

    net = nn.Linear(2, 2)
    check_update(0, {"ppo/loss_objective": 0.1, "ppo/explained_variance": float("nan")}, {"actor": net})
    with pytest.raises(DivergenceError, match=r"ppo/grad_norm_actor is inf"):
        check_update(4, {"ppo/grad_norm_actor": float("inf")}, {"actor": net})
    with torch.no_grad():
        net.bias[1] = float("nan")
    with pytest.raises(DivergenceError, match=r"iteration 8's update.*actor\.bias holds non-finite"):
        check_update(7, {"ppo/loss_objective": 0.1}, {"actor": net})
