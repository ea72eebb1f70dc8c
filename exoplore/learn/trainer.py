"""The training loop of a gait data generator: collect -> PPO -> MCN -> curriculum -> log -> checkpoint.

Reads top to bottom like TorchRL's ``sota-implementations/ppo`` and CleanRL: one TorchRL
:class:`Collector` over the batched env samples ``ppo.frames_per_batch`` control steps with the
stochastic PoseNet; :class:`exoplore.learn.ppo.PPO` runs GAE and the clipped + adaptive-KL
update; the MCN is regressed on the batch's ``("mcn", A | b | tau_mcn)`` tuples by
:class:`exoplore.learn.mcn_trainer.MCNTrainer` (the env's own ``env.mcn`` module, updated in
place, so the next collection uses it); the observation normaliser folds in the batch; the
curriculum sets the reward weights and the gait-parameter spread for the next iteration.

Checkpoints (``<run_dir>/checkpoints``, :mod:`exoplore.learn.checkpoint`) hold the actor, critic,
normaliser, PPO optimiser and KL coefficient, MCN and its optimiser, iteration, frame count,
the env's pathology-severity sampler (bin statistics and generator) and the RNG states; a run
whose directory already has checkpoints (or ``resume=PATH``) continues from the newest valid
one. The rest of the env is not checkpointed: a resumed run starts fresh
episodes (and re-seeds the env with ``seed + iteration``), the rest continues exactly.
:mod:`exoplore.learn.resume` decides where a run continues from and refuses a checkpoint of
another config or a run dir of invalid checkpoints; a resumed run first cuts its scalar logs
back to the resumed iteration, so they hold one row per finished iteration.
"""

from __future__ import annotations

import logging
import random
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase, TransformedEnv
from tqdm.auto import tqdm

from exoplore.config import (
    ConfigError,
    TrainConfig,
    check_batch,
    config_yaml,
    require_train_config,
    resolve_threads,
)
from exoplore.learn.checkpoint import capture_rng_state, restore_rng_state, save_checkpoint
from exoplore.learn.collectors import make_collector
from exoplore.learn.curriculum import Curriculum, GaitSpreadSchedule
from exoplore.learn.divergence import check_update
from exoplore.learn.env_parts import EnvParts
from exoplore.learn.episodes import (
    EPISODE_SAMPLERS,
    EpisodeTracker,
    batch_metrics,
    step_key,
    with_episode_stats,
)
from exoplore.learn.export import export_generator
from exoplore.learn.mcn_trainer import TUPLE_KEYS, MCNTrainer
from exoplore.learn.posenet import make_posenet
from exoplore.learn.ppo import make_ppo
from exoplore.learn.resume import CHECKPOINT_DIR, GENERATOR_FILE, ResumePoint, find_init, find_resume
from exoplore.learn.stopping import StopRequest, torch_threads
from exoplore.tracking import truncate_scalar_logs

log = logging.getLogger(__name__)

__all__ = ["CHECKPOINT_DIR", "GENERATOR_FILE", "Trainer"]

KEEP_CHECKPOINTS = 3
FIND = object()  # Trainer(resume=FIND): look for the checkpoint itself (exoplore.learn.resume.find_resume)


class Trainer:
    """PoseNet PPO + MCN training on a batched env; ``train()`` runs to ``cfg.iterations``.

    ``cfg`` is the typed root config (:class:`exoplore.config.TrainConfig`, checked once by the
    app: :func:`exoplore.config.validate`). ``env`` is the batched TorchRL env
    (batch ``[N]``, key contract in ``exoplore.envs``); the optional parts it may have are the
    Protocols of :mod:`exoplore.learn.env_parts` (the samplers are fed the finished episodes'
    ``("info", "severity" | "phase0")`` and lengths). ``tracker`` is an
    :class:`exoplore.tracking.Tracker` or None.
    ``resume``: the :class:`ResumePoint` to continue from (None: iteration 0); by default the
    trainer finds it (:func:`exoplore.learn.resume.find_resume`). ``env_factory(cfg) -> env``
    builds the workers' envs of a remote ``collector`` (:mod:`exoplore.learn.collectors`;
    default: the training env); ``env`` stays the central one (specs, MCN, curriculum, samplers).
    """

    def __init__(
        self,
        cfg: TrainConfig,
        env: EnvBase,
        run_dir: str | Path,
        tracker: Any = None,
        progress: bool = True,
        resume: ResumePoint | None | object = FIND,
        env_factory: Callable[[TrainConfig], EnvBase] | None = None,
    ) -> None:
        self.cfg = require_train_config(cfg, "Trainer")
        check_batch(self.cfg)
        self.base_env = env.base_env if isinstance(env, TransformedEnv) else env
        self.env = env = with_episode_stats(env)
        self.run_dir = Path(run_dir)
        self.ckpt_dir = self.run_dir / CHECKPOINT_DIR
        self.tracker = tracker
        self.progress = progress
        if len(env.batch_size) != 1:
            raise ValueError(f"the env must have batch size [N], got {list(env.batch_size)}")
        self.num_envs = int(env.batch_size[0])
        self.control_hz = float(cfg.env.control_hz)
        self.update_threads = resolve_threads(cfg.update_threads)
        self._seed_everything(cfg.seed)
        self._build_learners(cfg, env)
        self._start(cfg, env, resume, env_factory)

    def _build_learners(self, cfg: TrainConfig, env: EnvBase) -> None:
        """PoseNet and its PPO, the MCN's trainer, the curriculum and the episode bookkeeping."""
        parts = EnvParts.of(env)
        obs_dim = int(env.observation_spec["observation"].shape[-1])
        self.posenet = make_posenet(obs_dim, env.action_spec, cfg.ppo, parts.upper_body_mask)
        self.ppo = make_ppo(self.posenet.actor, self.posenet.critic, cfg.ppo)
        self.mcn = parts.mcn
        self.mcn_trainer = None
        if self.mcn is not None:
            self.mcn_trainer = MCNTrainer(self.mcn, cfg.mcn, parts.muscle_groups)
        self.curriculum = Curriculum(self.base_env, GaitSpreadSchedule(*cfg.env.gait_spread_iters))
        self.episodes = EpisodeTracker(self.num_envs)
        self.severity_sampler = parts.samplers["severity_sampler"]  # None: healthy
        self.phase0_sampler = parts.samplers["phase0_sampler"]  # None: uniform
        self.root_assist = parts.root_assist
        self.iteration = 0
        self.frames = 0
        self.init_source: dict[str, Any] | None = None  # where init_from took the networks from
        self._last_saved: int | None = None
        self._dirty = False  # True while an update is half-applied (never checkpoint then)

    def _start(self, cfg: TrainConfig, env: EnvBase, resume, env_factory) -> None:
        """Where the run starts (its own checkpoint, ``init_from``'s networks or iteration 0),
        then the collector."""
        if resume is FIND:
            resume = find_resume(cfg, self.run_dir)
        init = find_init(cfg.init_from) if resume is None and cfg.init_from else None
        if resume is not None:
            # Fresh episodes for the resumed run: reseed the env so they are not a replay of the first ones.
            env.set_seed(cfg.seed + resume.iteration)
            self.init_source = resume.state["init_source"]
            self.iteration = resume.iteration
        elif init is not None:
            self.init_source = init_source(init)
        self.curriculum.apply(self.schedule_iteration)  # the collector's first reset uses the right spread
        # before anything is logged: rows a killed run wrote past its last checkpoint are redone now
        truncate_scalar_logs(self.run_dir, 0 if resume is None else resume.iteration)
        self.collector = make_collector(
            cfg,
            env,
            self.posenet.actor,
            curriculum=self.curriculum,
            env_factory=env_factory,
            seed=cfg.seed + (0 if resume is None else resume.iteration),
        )
        self._batches = iter(self.collector)
        if resume is not None:  # after the collector, so its start-up reset does not shift any RNG
            self.load_state_dict(resume.state)
            self._last_saved = self.iteration
            log.info(
                "resumed at iteration %d (%d frames) from %s", self.iteration, self.frames, resume.source
            )
        elif init is not None:
            self.load_networks(init)

    @property
    def schedule_iteration(self) -> int:
        """The iteration the schedules (reward curriculum, gait spread, PPO learning rate) read:
        a fine-tune (``init_from``) continues its source's clock, so a walker fine-tuned from
        iteration 2157 trains under the weights of iteration 2157 on, not under the ramp's start."""
        offset = 0 if self.init_source is None else int(self.init_source["schedule_offset"])
        return self.iteration + offset

    def load_networks(self, point: ResumePoint) -> None:
        """Start from ``point``'s networks (actor, critic, normaliser, MCN); all else stays fresh."""
        state = point.state
        try:
            self.posenet.actor.load_state_dict(state["actor"])
            self.posenet.critic.load_state_dict(state["critic"])
            if self.mcn is not None and state.get("mcn_trainer") is not None:
                self.mcn.load_state_dict(state["mcn_trainer"]["mcn"])
        except RuntimeError as err:  # torch's size-mismatch report
            raise ConfigError(
                f"init_from={str(point.source)!r}: its networks do not fit this config "
                f"(observation, action or hidden sizes): {str(err).splitlines()[0]}"
            ) from None
        log.info(
            "networks from %s (iteration %d, %d frames); training starts at iteration 0, "
            "its schedules at iteration %d",
            point.source,
            point.iteration,
            state["frames"],
            self.schedule_iteration,
        )

    # ------------------------------------------------------------------------------ setup
    def _seed_everything(self, seed: int) -> None:
        random.seed(seed)
        np.random.seed(seed)  # noqa: NPY002 - the global RNG is what checkpoints capture
        torch.manual_seed(seed)
        self.env.set_seed(seed)

    # --------------------------------------------------------------------------- one iteration
    def step(self) -> dict[str, float]:
        """One PPO iteration; returns its metrics (also logged)."""
        metrics = self.curriculum.apply(self.schedule_iteration)
        metrics["ppo/lr"] = self.ppo.set_iteration(self.schedule_iteration)
        t0 = time.perf_counter()
        batch = next(self._batches)
        t_collect = time.perf_counter() - t0

        self._dirty = True
        t1 = time.perf_counter()
        with torch_threads(self.update_threads):
            metrics.update(self._update(batch))
        t_learn = time.perf_counter() - t1
        self.iteration += 1
        self.frames += batch.numel()
        self._dirty = False
        self.collector.update_policy_weights_()

        metrics.update(self._batch_metrics(batch))
        metrics.update(
            {
                "time/collect_s": t_collect,
                "time/learn_s": t_learn,
                "time/env_steps_per_s": batch.numel() / max(t_collect, 1e-9),
                "frames": float(self.frames),
                "iteration": float(self.iteration),
            }
        )
        if self.tracker is not None:
            self.tracker.log(metrics, step=self.iteration)
        if self.iteration % self.cfg.checkpoint_every == 0:
            self.save()
        return metrics

    def _update(self, batch: TensorDictBase) -> dict[str, float]:
        """PPO on the batch, the MCN on its tuples, the normaliser folds the batch in."""
        metrics = {f"ppo/{k}": v for k, v in self.ppo.update(batch).items()}
        if self.mcn_trainer is not None:
            tuples = step_key(batch, "mcn")
            if tuples is None:
                raise KeyError(
                    "the env has an MCN but its steps carry no ('mcn', 'A' | 'b' | 'tau_mcn') tuples"
                )
            tuples = tuples.select(*TUPLE_KEYS).reshape(-1)
            metrics.update({f"mcn/{k}": v for k, v in self.mcn_trainer.update(tuples).items()})
        self.posenet.normalizer.update(batch["observation"])
        networks = {"actor": self.posenet.actor, "critic": self.posenet.critic}
        check_update(self.iteration, metrics, networks | ({} if self.mcn is None else {"mcn": self.mcn}))
        return metrics

    def _batch_metrics(self, batch: TensorDictBase) -> dict[str, float]:
        samplers = {name: getattr(self, name) for name in EPISODE_SAMPLERS}
        out = batch_metrics(batch, self.episodes, self.control_hz, samplers)
        terms = {k.removeprefix("reward_terms/"): v for k, v in out.items() if k.startswith("reward_terms/")}
        out.update(self._update_root_assist(out["train/episode_length_all_s"], terms))
        return out

    def _update_root_assist(self, mean_episode_s: float, term_means: dict[str, float]) -> dict[str, float]:
        """Weaken the virtual root assist once episodes are long (its own rule); log its level."""
        assist = self.root_assist
        if assist is None:
            return {}
        changed = assist.update(self.iteration, mean_episode_s, self.cfg.env.horizon_s, term_means)
        return {"assist/level": float(assist.level), "assist/decayed": float(changed)}

    # ------------------------------------------------------------------------------- the loop
    def train(self) -> dict[str, float]:
        """Iterate to ``cfg.iterations``; checkpoint every ``checkpoint_every`` and on the way out.

        SIGTERM or SIGINT (``kill PID``, Ctrl-C) stops it after the current iteration, which is
        checkpointed (and exported by :func:`run`); a second signal stops it at once, like the
        default handlers, and the newest checkpoint is then the last one written."""
        total = self.cfg.iterations
        metrics: dict[str, float] = {}
        bar = tqdm(total=total, initial=self.iteration, disable=not self.progress, desc="train", unit="it")
        try:
            with StopRequest() as stop:
                while self.iteration < total and not stop.requested:
                    metrics = self.step()
                    bar.update(1)
                    bar.set_postfix(
                        reward=f"{metrics['train/reward']:.3f}",
                        sps=f"{metrics['time/env_steps_per_s']:.0f}",
                        learn=f"{metrics['time/learn_s']:.2f}s",
                        refresh=False,
                    )
                if stop.requested:
                    log.info("stopped by %s after iteration %d", stop.requested, self.iteration)
        finally:
            bar.close()
            if self._dirty:
                log.warning(
                    "stopped inside iteration %d's update: not checkpointing a half-applied update; "
                    "the last checkpoint is iteration %s",
                    self.iteration + 1,
                    self._last_saved,
                )
            elif self._last_saved != self.iteration:
                self.save()
        return metrics

    def close(self, close_env: bool = True) -> None:
        self.collector.shutdown(close_env=close_env)

    # -------------------------------------------------------------------------- checkpoints
    def state_dict(self) -> dict[str, Any]:
        return {
            "iteration": self.iteration,
            "frames": self.frames,
            "init_source": self.init_source,
            "actor": self.posenet.actor.state_dict(),
            "critic": self.posenet.critic.state_dict(),
            "ppo": self.ppo.state_dict(),
            "mcn_trainer": None if self.mcn_trainer is None else self.mcn_trainer.state_dict(),
            "curriculum": self.curriculum.state_dict(),
            **{
                name: None if getattr(self, name) is None else getattr(self, name).state_dict()
                for name in EPISODE_SAMPLERS
            },
            "root_assist": None if self.root_assist is None else self.root_assist.state_dict(),
            "rng": capture_rng_state(),
            "config": config_yaml(self.cfg),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.posenet.actor.load_state_dict(state["actor"])
        self.posenet.critic.load_state_dict(state["critic"])
        self.ppo.load_state_dict(state["ppo"])
        if self.mcn_trainer is not None:
            if state["mcn_trainer"] is None:
                raise ValueError("the checkpoint has no MCN but this env has one")
            self.mcn_trainer.load_state_dict(state["mcn_trainer"])
            for group in self.mcn_trainer.optimizer.param_groups:  # mcn.lr may change on resume
                group["lr"] = self.cfg.mcn.lr
        self.iteration = int(state["iteration"])
        self.frames = int(state["frames"])
        self.init_source = state["init_source"]
        self.curriculum.apply(self.schedule_iteration)
        self.episodes.reset()
        # After the collector's start-up reset (its first draws come from the reseeded env), the
        # samplers continue the checkpointed statistics and draws; a sampler switched on at a
        # resume has none (None) and starts from uniform.
        for name in EPISODE_SAMPLERS:
            if getattr(self, name) is not None and state[name] is not None:
                try:
                    getattr(self, name).load_state_dict(state[name])
                except ValueError as err:  # env.phase0_sampler.bins changed at a resume
                    log.warning("%s starts afresh: %s", name, err)
        if self.root_assist is not None and state["root_assist"] is not None:
            self.root_assist.load_state_dict(state["root_assist"])
        restore_rng_state(state["rng"])

    def save(self) -> Path:
        path = save_checkpoint(self.ckpt_dir, self.state_dict(), self.iteration, keep=KEEP_CHECKPOINTS)
        self._last_saved = self.iteration
        return path

    def export(self, path: str | Path | None = None) -> Path:
        """Export the generator (PoseNet mean + MCN + normaliser) for rollouts."""
        meta = {
            "iteration": self.iteration,
            "frames": self.frames,
            "init_from": self.init_source,
            "control_hz": self.control_hz,
            "experiment_name": self.cfg.experiment_name,
            "seed": self.cfg.seed,
            "config": config_yaml(self.cfg),
        }
        return export_generator(
            path or self.run_dir / GENERATOR_FILE, self.posenet.actor, self.mcn, self.posenet.normalizer, meta
        )


def init_source(point: ResumePoint) -> dict[str, Any]:
    """Where ``init_from`` took the networks from, stored with the run. ``schedule_offset`` is the
    source's own schedule clock (its iteration plus its offset, so a fine-tune of a fine-tune
    keeps counting)."""
    source = point.state["init_source"] or {"schedule_offset": 0}
    return {
        "path": str(point.source),
        "iteration": int(point.iteration),
        "frames": int(point.state["frames"]),
        "schedule_offset": int(point.iteration) + int(source["schedule_offset"]),
    }
