"""Where the trainer's env steps run: its own process, several env processes, or a Ray cluster.

``collector.backend`` (:class:`exoplore.config.CollectorConfig`) picks one:

- ``local``: TorchRL's :class:`~torchrl.collectors.Collector` over the trainer's own env, as
  every run did before the key existed (the default);
- ``processes``: :class:`~torchrl.collectors.MultiSyncCollector`, ``collector.workers`` env
  processes on this machine;
- ``ray``: :class:`~torchrl.collectors.distributed.RayCollector` (``sync=True``, on-policy),
  ``collector.workers`` Ray actors on the cluster at ``collector.ray.address``.

Each worker builds its own env of ``env.num_envs / collector.workers`` sims, so a batch has the
same ``[env.num_envs, T]`` shape as a local one (worker 0's sims first). What the trainer keeps
central reaches the workers before every collection: the PoseNet policy (with its normaliser)
through TorchRL's weight sync (``update_policy_weights_``), and :func:`central_state` (the MCN
weights, the curriculum's iteration, the root assist's level and the adaptive samplers'
statistics) through the collector's ``map_fn``, which calls :meth:`WorkerEnv.load_central_state`
in each worker. The trainer's env stays the central one: the trainer updates its MCN, feeds its
samplers and decays its assist, as with the local collector. Each worker keeps its own random
streams: worker ``w`` seeds its env and its torch RNG (the policy's exploration noise) with
``seed + w * WORKER_SEED_STRIDE``.
"""

from __future__ import annotations

import dataclasses
import logging
import queue
import time
from collections.abc import Callable, Iterator
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.collectors import Collector, MultiSyncCollector
from torchrl.envs import Compose, EnvBase, ExplorationType, RewardSum, StepCounter, TransformedEnv
from torchrl.weight_update import SharedMemWeightSyncScheme

from exoplore.config import CollectorConfig, ConfigError, RayClusterConfig, TrainConfig, resolve_threads
from exoplore.learn.curriculum import Curriculum
from exoplore.learn.env_parts import EnvParts

log = logging.getLogger(__name__)

__all__ = ["CollectorError", "RemoteCollector", "WorkerEnv", "WorkerEnvFactory", "make_collector"]

WORKER_SEED_STRIDE = 1_000_003  # above any iteration count, so resumed seeds (seed + it) stay apart
RAY_FOREVER = 2**62  # RayCollector has no "endless" total_frames (-1 would collect nothing)


class CollectorError(ConfigError):
    """A remote collector lost a worker. A ConfigError so that the apps print it as one line
    (their work boundary does that for ConfigErrors) and the trainer checkpoints first."""


# ---------------------------------------------------------------------------- central state
def central_state(base_env: Any, curriculum: Curriculum | None) -> dict[str, Any]:
    """What a worker's env must share with the trainer's before a collection."""
    parts = EnvParts.of(base_env)
    mcn, assist = parts.mcn, parts.root_assist
    return {
        "mcn": None if mcn is None else {k: v.detach().clone() for k, v in mcn.state_dict().items()},
        "iteration": None if curriculum is None else curriculum.iteration,
        "spread": None if curriculum is None else curriculum.spread,
        "root_assist": None if assist is None else assist.state_dict(),
        "samplers": {name: s.state_dict() for name, s in parts.samplers.items() if s is not None},
    }


def load_central_state(base_env: Any, state: dict[str, Any]) -> None:
    """Apply :func:`central_state` to a worker's env; its samplers keep their own generators."""
    parts = EnvParts.of(base_env)
    if state["mcn"] is not None:
        parts.mcn.load_state_dict(state["mcn"])
    if state["iteration"] is not None:
        Curriculum(base_env, state["spread"]).apply(state["iteration"])
    if state["root_assist"] is not None:
        parts.root_assist.load_state_dict(state["root_assist"])
    for name, sampler_state in state["samplers"].items():
        sampler = parts.samplers[name]
        sampler.load_state_dict({**sampler_state, "generator": sampler.generator.get_state()})


class WorkerEnv(TransformedEnv):
    """A worker's env with the trainer's episode statistics (``StepCounter``, ``RewardSum``) and
    the method the collector's ``map_fn`` calls with the central state."""

    def load_central_state(self, state: dict[str, Any]) -> None:
        load_central_state(self.base_env, state)


class WorkerEnvFactory:
    """``create_env_fn`` of one worker: the trainer's ``env_factory`` on :meth:`worker_config`,
    seeded with ``seed`` (env and torch, in the worker's process), with the central state at
    construction (so the first reset sees the curriculum's spread). It pickles as it is (the
    config is plain dataclasses) for the processes and the Ray backend alike."""

    def __init__(
        self,
        env_factory: Callable[[TrainConfig], EnvBase],
        cfg: TrainConfig,
        num_envs: int,
        threads: int,
        seed: int,
        state: dict[str, Any],
    ) -> None:
        self.env_factory = env_factory
        self.cfg = cfg
        self.num_envs, self.threads, self.seed, self.state = num_envs, threads, seed, state

    def worker_config(self) -> TrainConfig:
        """The run's config for this worker's share: ``num_envs`` sims on ``threads`` physics
        threads, collected where they are built (so its checks hold for the share alone)."""
        env = dataclasses.replace(self.cfg.env, num_envs=self.num_envs, physics_threads=self.threads)
        return dataclasses.replace(self.cfg, env=env, collector=CollectorConfig())

    def __call__(self) -> WorkerEnv:
        cfg = self.worker_config()
        torch.set_num_threads(cfg.torch_threads)
        torch.manual_seed(self.seed)  # the policy's exploration noise in this worker
        env = self.env_factory(cfg)
        env.set_seed(self.seed)
        load_central_state(env, self.state)
        return WorkerEnv(env, Compose(StepCounter(), RewardSum()))


# ------------------------------------------------------------------------------ collectors
class LiveSharedMemSync(SharedMemWeightSyncScheme):
    """TorchRL's shared-memory policy sync (MultiSyncCollector's default), except that its wait
    for the workers' acknowledgements gives up once a worker process is gone: the stock wait
    has no timeout, so a worker killed during a weight push would hang the trainer."""

    POLL_S = 1.0

    def _wait_for_ack(self, worker_ids: int | list[int] | None = None, timeout: float | None = None) -> None:
        targets = list(self._ack_queues) if worker_ids is None else _ids(worker_ids)
        procs = list(getattr(self.context, "procs", ()))
        for i in targets:
            while True:
                try:
                    self._ack_queues[i].get(timeout=self.POLL_S)
                    break
                except queue.Empty:
                    if i < len(procs) and not _alive(procs[i]):
                        raise RuntimeError(f"At least one process failed: worker {i}") from None


def _ids(worker_ids: int | list[int]) -> list[int]:
    return [worker_ids] if isinstance(worker_ids, int) else list(worker_ids)


def _alive(proc: Any) -> bool:
    try:
        return proc.is_alive()
    except ValueError:  # closed by TorchRL's own check after a worker died
        return False


class WorkerCollector(Collector):
    """A worker's collector: it times its own rollouts (``rollout_s``, the wall time of its last
    batch inside the worker, against which a benchmark measures the collector's overhead) and
    keeps a short repr (Ray prints an actor's repr in front of its log lines, and the default
    one spells out the whole env and policy)."""

    rollout_s = 0.0

    def rollout(self) -> TensorDictBase:
        t0 = time.perf_counter()
        out = super().rollout()
        self.rollout_s = time.perf_counter() - t0
        return out

    def __repr__(self) -> str:
        return type(self).__name__


class RemoteCollector:
    """A multi-worker TorchRL collector behind the interface the trainer uses (``iter``,
    ``update_policy_weights_``, ``shutdown``): before each collection it pushes the policy
    weights and the central state to every worker; each batch comes back as ``[N, T]``."""

    def __init__(
        self,
        inner: Any,
        backend: str,
        policy: torch.nn.Module,
        state: Callable[[], dict[str, Any]],
        factories: list[WorkerEnvFactory],
    ) -> None:
        self.inner, self.backend, self.policy, self.state = inner, backend, policy, state
        self.factories = factories  # each worker's env recipe (a test rebuilds them locally)
        self.workers = len(factories)
        self.batches = 0

    def update_policy_weights_(self) -> None:
        """Nothing to do now: the weights are pushed before every collection (the trainer may
        also load networks after the collector is built: a resume, ``init_from``)."""

    def sync(self) -> None:
        """Central state, then policy weights, to every worker. A dead process is checked for
        first: TorchRL's shared-memory weight sync waits for every worker's acknowledgement
        without a timeout, and the pipe round trip of ``map_fn`` just before it fails fast."""
        self._check_processes()
        self.inner.map_fn("env.load_central_state", [(self.state(),)] * self.workers)
        self.inner.update_policy_weights_(self.policy)

    def _check_processes(self) -> None:
        dead = self._dead_processes()
        if dead:
            raise RuntimeError(f"At least one process failed: {dead[0]}")

    def _dead_processes(self) -> list[str]:
        """``worker i (exit code c)`` of each process that is gone (processes backend)."""
        dead = []
        for i, proc in enumerate(getattr(self.inner, "procs", ())):
            try:
                alive, code = proc.is_alive(), proc.exitcode
            except ValueError:  # closed by TorchRL's own check after a worker died
                alive, code = False, None
            if not alive:
                dead.append(f"worker {i} (exit code {code})")
        return dead

    def __iter__(self) -> Iterator[TensorDictBase]:
        batches = iter(self.inner)
        while True:
            try:
                self.sync()
                batch = next(batches)
            except Exception as err:
                lost = self._lost(err)  # a lost worker becomes one line; anything else stays as it is
                if lost is None:
                    raise
                raise lost from err
            self.batches += 1
            yield batch.flatten(0, 1) if batch.ndim == 3 else batch  # ray: [W, N/W, T]

    def _lost(self, err: Exception) -> CollectorError | None:
        dead = self._dead_processes()
        if not (dead or _is_lost_worker(err)):
            return None
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        first = f"gone: {', '.join(dead)}; {first}" if dead else first
        return CollectorError(
            f"collector.backend={self.backend!r}: a worker died during batch {self.batches + 1} "
            f"({first[:200]}); the trainer checkpoints its last finished iteration; "
            f"continue with resume=<run dir>, on any collector (collector=local included)"
        )

    def shutdown(self, close_env: bool = True) -> None:
        """Stop the workers (their envs are theirs: closed with them); the trainer's env stays."""
        threads = torch.get_num_threads()  # MultiSyncCollector's shutdown resets them
        try:
            if self.backend == "processes":
                self.inner.shutdown(raise_on_error=False)
            else:
                self.inner.shutdown()
        except Exception as err:  # noqa: BLE001 - a worker that is already gone
            log.warning("collector shutdown: %s", str(err).splitlines()[0] if str(err) else err)
        torch.set_num_threads(threads)


def _is_lost_worker(err: Exception) -> bool:
    """A dead process (MultiSyncCollector's check, or its pipe closing) or a Ray actor or node
    that is gone."""
    if isinstance(err, (EOFError, ConnectionError)):
        return True
    if isinstance(err, RuntimeError) and "process failed" in str(err):
        return True
    try:
        from ray.exceptions import RayError
    except ImportError:
        return False
    return isinstance(err, RayError)


def make_collector(
    cfg: TrainConfig,
    env: EnvBase,
    policy: torch.nn.Module,
    *,
    curriculum: Curriculum | None = None,
    env_factory: Callable[[TrainConfig], EnvBase] | None = None,
    seed: int = 0,
) -> Collector | RemoteCollector:
    """The collector ``cfg.collector`` asks for over ``env`` (batch ``[N]``, with the episode
    statistics) and ``policy``, gathering ``cfg.ppo.frames_per_batch`` steps per batch.

    ``env_factory(cfg) -> env`` builds a worker's env (default: the training env); ``seed`` is
    the run's env seed (the resumed run's, too) and ``curriculum`` the trainer's."""
    backend, workers = cfg.collector.backend, cfg.collector.workers
    frames_per_batch = cfg.ppo.frames_per_batch
    if backend == "local":
        return Collector(
            env,
            policy,
            frames_per_batch=frames_per_batch,
            total_frames=-1,
            exploration_type=ExplorationType.RANDOM,
            auto_register_policy_transforms=False,
        )
    num_envs = int(env.batch_size[0])
    if env_factory is None:
        from exoplore.learn.training_env import make_training_env as env_factory
    base_env = env.base_env if isinstance(env, TransformedEnv) else env
    state = lambda: central_state(base_env, curriculum)  # noqa: E731
    threads = resolve_threads(cfg.collector.cpus_per_worker)
    n = num_envs // workers
    factories = [
        WorkerEnvFactory(env_factory, cfg, n, threads, seed + w * WORKER_SEED_STRIDE, state())
        for w in range(workers)
    ]
    build = _processes if backend == "processes" else _ray
    inner = build(cfg, factories, policy, frames_per_batch)
    return RemoteCollector(inner, backend, policy, state, factories)


def _processes(cfg: TrainConfig, factories: list, policy: torch.nn.Module, fpb: int) -> MultiSyncCollector:
    return MultiSyncCollector(
        factories,
        policy,
        frames_per_batch=fpb,
        total_frames=-1,
        exploration_type=ExplorationType.RANDOM,
        auto_register_policy_transforms=False,
        collector_class=WorkerCollector,
        weight_sync_schemes={"policy": LiveSharedMemSync()},
        cat_results=0,  # [N/W, T] per worker -> [N, T], worker 0's sims first
        use_buffers=True,  # what cat_results=0 needs (TorchRL would assume it with a warning)
        num_threads=torch.get_num_threads(),  # leave the trainer's own threads alone
        num_sub_threads=cfg.torch_threads,
    )


def _ray(cfg: TrainConfig, factories: list, policy: torch.nn.Module, fpb: int) -> Any:
    try:
        from torchrl.collectors.distributed import RayCollector
    except ImportError as err:  # pragma: no cover - torchrl always ships it
        raise ConfigError(f"collector.backend='ray' needs torchrl's RayCollector: {err}") from None
    try:
        import ray  # noqa: F401
    except ImportError:
        raise ConfigError(
            "collector.backend='ray' is not allowed without Ray; allowed: local, processes "
            "(or install the extra: pip install -e '.[ray]')"
        ) from None
    node = cfg.collector
    return RayCollector(
        factories,
        policy,
        frames_per_batch=fpb,
        total_frames=RAY_FOREVER,
        exploration_type=ExplorationType.RANDOM,
        collector_class=WorkerCollector,
        collector_kwargs={"auto_register_policy_transforms": False},
        sync=True,
        num_collectors=len(factories),
        ray_init_config=ray_init_config(node.ray),
        remote_configs={"num_cpus": resolve_threads(node.cpus_per_worker), "num_gpus": 0},
    )


def ray_init_config(node: RayClusterConfig) -> dict[str, Any]:
    """``ray.init`` arguments used when no Ray runtime is up in this process yet: join the
    cluster at ``address`` or (address null) start a local one of ``num_cpus`` CPUs."""
    if node.address:
        return {"address": node.address, "log_to_driver": True}  # the cluster sets its own resources
    return {
        "address": None,
        "num_cpus": node.num_cpus,
        "include_dashboard": False,
        "log_to_driver": True,
    }
