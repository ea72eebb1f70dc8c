"""The collector group (local | processes | ray) on the stand-in env: the default is today's
Collector; a remote collector gives each worker's batch exactly as a local collector on that
worker's env (same seeds, same policy weights, same central state), also after one update; a
killed worker ends the run with one error line and its checkpoint, and a resumed run continues
on the local collector. Ray's tests start their own local cluster (2 CPUs, no dashboard)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import pytest
import torch
from omegaconf import OmegaConf
from torchrl.collectors import Collector
from torchrl.envs import ExplorationType

from exoplore.config import ConfigError, train_config
from exoplore.learn.checkpoint import list_checkpoints
from exoplore.learn.collectors import (
    CollectorError,
    RemoteCollector,
    central_state,
    load_central_state,
)
from exoplore.learn.resume import is_safe
from exoplore.learn.trainer import Trainer
from exoplore.pathology.sampler import SeveritySampler
from exoplore.sim.root_assist import RootSpring
from tests.envs_stub import make_stub_env
from tests.helpers import TINY

REPO = Path(__file__).resolve().parents[2]
WORKERS = ["collector.workers=2"]  # 4 stub sims: 2 workers of 2
# the gait spread widens from iteration 0 on and the effort weight ramps: the central state changes
MOVING = ["env.gait_spread_iters=[0,2]", "iterations=2"]
STEP_KEYS = [
    "observation",
    "action",
    ("next", "reward"),
    ("next", "done"),
    ("next", "observation"),
    ("next", "step_count"),
    ("next", "episode_reward"),
    ("next", "mcn", "tau_mcn"),
    ("next", "info", "target_velocity"),
    ("next", "reward_terms", "effort"),
]


def trainer_on(compose, tmp_path, backend: str, extra=()):
    cfg = compose(TINY + [f"collector={backend}", *WORKERS, *extra])
    return Trainer(train_config(cfg), make_stub_env(cfg), tmp_path, progress=False, env_factory=make_stub_env)


# ----------------------------------------------------------------------------------- config
def test_local_is_the_default_and_builds_the_plain_collector(compose, tmp_path):
    cfg = compose(TINY + ["iterations=1"])
    assert cfg.collector.backend == "local" and cfg.collector.workers == 1
    trainer = Trainer(train_config(cfg), make_stub_env(cfg), tmp_path, progress=False)
    assert type(trainer.collector) is Collector
    trainer.close()


def test_a_config_stored_before_the_group_collects_locally(compose):
    stored = OmegaConf.to_container(compose(TINY), resolve=True)
    del stored["collector"]
    assert train_config(stored).collector.backend == "local"  # the schema's default fills it in


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["collector.backend=gpu"], "collector.backend='gpu' is not allowed; allowed: local, processes, ray"),
        (["collector=processes", "collector.workers=3"], "allowed: a divisor of env.num_envs=4"),
        (["collector=ray", "collector.cpus_per_worker=0"], "collector.cpus_per_worker=0 is not allowed"),
    ],
)
def test_bad_collector_settings_fail_with_the_key(compose, overrides, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        train_config(compose(TINY + overrides))


def test_collector_keys_are_resume_safe():
    assert is_safe("collector.backend") and is_safe("collector.ray.address")


def test_central_state_reaches_a_worker_env_without_its_random_streams():
    def env(seed):
        sampler = SeveritySampler(0.0, 1.0, mode="adaptive", seed=seed)
        assist = RootSpring()
        return SimpleNamespace(
            mcn=torch.nn.Linear(2, 2),
            sim=SimpleNamespace(assist=assist, params=SimpleNamespace(severity_sampler=sampler)),
        )

    central, worker = env(0), env(1)
    central.sim.params.severity_sampler.update([0.1, 0.9], [10.0, 50.0])
    central.sim.assist.level = 0.25
    own_stream = worker.sim.params.severity_sampler.generator.get_state()
    load_central_state(worker, central_state(central, None))
    assert torch.equal(worker.mcn.weight, central.mcn.weight)
    assert worker.sim.assist.level == 0.25
    w, c = worker.sim.params.severity_sampler, central.sim.params.severity_sampler
    assert torch.equal(w.bin_probabilities(), c.bin_probabilities())
    assert torch.equal(w.generator.get_state(), own_stream)


# ---------------------------------------------------------------- remote = local per worker
class LocalReference:
    """One worker's env and collector in this process, with that worker's torch stream."""

    def __init__(self, factory, actor, frames: int) -> None:
        self.env = factory()  # seeds torch as the worker does
        kw = dict(
            total_frames=-1, exploration_type=ExplorationType.RANDOM, auto_register_policy_transforms=False
        )
        self.batches = iter(Collector(self.env, actor, frames_per_batch=frames, **kw))
        self.rng = torch.get_rng_state()

    def next(self, state):
        self.env.load_central_state(state)
        torch.set_rng_state(self.rng)
        batch = next(self.batches)
        self.rng = torch.get_rng_state()
        return batch


def assert_same_steps(remote, local):
    for key in STEP_KEYS:
        torch.testing.assert_close(remote[key], local[key], rtol=0, atol=0, msg=lambda m, k=key: f"{k}: {m}")


def check_remote_matches_local(compose, tmp_path, backend: str) -> None:
    trainer = trainer_on(compose, tmp_path, backend, MOVING)
    try:
        collector = trainer.collector
        assert isinstance(collector, RemoteCollector) and collector.workers == 2
        seen = []
        update = trainer._update
        trainer._update = lambda batch: (seen.append(batch.clone()), update(batch))[1]
        fpb = int(trainer.cfg.ppo.frames_per_batch)
        refs = [LocalReference(f, trainer.posenet.actor, fpb // 2) for f in collector.factories]
        for it in range(2):  # the second batch: the updated policy, MCN and curriculum
            trainer.curriculum.apply(trainer.schedule_iteration)
            state = central_state(trainer.base_env, trainer.curriculum)
            expected = torch.cat([ref.next(state) for ref in refs], 0)
            trainer.step()
            assert seen[it].shape == expected.shape == torch.Size([4, fpb // 4])
            assert_same_steps(seen[it], expected)
        mcn = {k: v for k, v in trainer.mcn.state_dict().items()}
        collector.sync()
        for remote in collector.inner.map_fn("env.base_env.mcn.state_dict"):
            assert all(torch.equal(remote[k], v) for k, v in mcn.items())
        assert seen[1]["next", "reward_terms", "effort"].abs().sum() > 0  # the effort ramp is on
    finally:
        trainer.close()


@pytest.mark.slow
def test_processes_give_each_worker_the_local_trajectories(compose, tmp_path):
    check_remote_matches_local(compose, tmp_path, "processes")


def check_killed_worker(compose, tmp_path, backend: str, kill) -> None:
    trainer = trainer_on(compose, tmp_path, backend, ["iterations=3"])
    try:
        trainer.step()
        assert [i for i, _ in list_checkpoints(tmp_path / "checkpoints")] == [1]
        kill(trainer.collector)
        with pytest.raises(CollectorError, match=f"collector.backend='{backend}': a worker died"):
            trainer.train()
    finally:
        trainer.close()
    assert [i for i, _ in list_checkpoints(tmp_path / "checkpoints")] == [1]
    cfg = compose(TINY + ["iterations=2"])  # resumed on the local collector
    resumed = Trainer(train_config(cfg), make_stub_env(cfg), tmp_path, progress=False)
    assert resumed.iteration == 1 and type(resumed.collector) is Collector
    resumed.train()
    resumed.close()
    assert [i for i, _ in list_checkpoints(tmp_path / "checkpoints")][-1] == 2


@pytest.mark.slow
def test_a_killed_process_worker_ends_the_run_with_its_checkpoint(compose, tmp_path):
    check_killed_worker(compose, tmp_path, "processes", lambda c: c.inner.procs[1].kill())


# --------------------------------------------------------------------------------------- ray
@pytest.fixture(scope="module")
def ray_cluster():
    """A local Ray of 2 CPUs for this module; workers import the tests from the checkout."""
    ray = pytest.importorskip("ray")
    env = {
        "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]),
        "OMP_NUM_THREADS": "1",
    }
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, runtime_env={"env_vars": env})
    yield ray
    ray.shutdown()


@pytest.mark.slow
def test_ray_gives_each_worker_the_local_trajectories(compose, tmp_path, ray_cluster):
    check_remote_matches_local(compose, tmp_path, "ray")


@pytest.mark.slow
def test_a_killed_ray_worker_ends_the_run_with_its_checkpoint(compose, tmp_path, ray_cluster):
    check_killed_worker(compose, tmp_path, "ray", lambda c: ray_cluster.kill(c.inner.remote_collectors[1]))


# ------------------------------------------------------------------------- train.py, end to end
def train_py(run_dir: Path, *overrides: str, **popen) -> subprocess.Popen:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HYDRA_FULL_ERROR": "0"}
    cmd = [sys.executable, "train.py", "experiment=smoke", "logger=none", "env.physics_threads=1"]
    cmd += ["update_threads=1", f"hydra.run.dir={run_dir}", *overrides]
    return subprocess.Popen(
        cmd, cwd=REPO, env=env, text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, **popen
    )


def worker_pids(pid: int) -> list[int]:
    """The multiprocessing workers among ``pid``'s children (not its resource tracker)."""
    children = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    return [int(c) for c in children if b"spawn_main" in Path(f"/proc/{c}/cmdline").read_bytes()]


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="reads the process tree from /proc")
def test_train_py_on_processes_trains_resumes_and_reports_a_killed_worker(tmp_path):
    run = tmp_path / "run"
    proc = train_py(run, "collector=processes", "iterations=200")
    deadline = time.time() + 300
    while not list_checkpoints(run / "checkpoints") and time.time() < deadline and proc.poll() is None:
        time.sleep(1)
    workers = worker_pids(proc.pid)
    assert len(workers) == 2, workers
    os.kill(workers[1], signal.SIGKILL)
    _, err = proc.communicate(timeout=300)
    lines = [line for line in err.splitlines() if line.startswith("error:")]
    assert proc.returncode == 1 and len(lines) == 1, err[-2000:]
    assert "collector.backend='processes': a worker died" in lines[0]
    done = max(i for i, _ in list_checkpoints(run / "checkpoints"))
    proc = train_py(run, "collector=local", f"iterations={done + 1}")
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err[-2000:]
    assert max(i for i, _ in list_checkpoints(run / "checkpoints")) == done + 1
    assert (run / "generator.pt").exists()
