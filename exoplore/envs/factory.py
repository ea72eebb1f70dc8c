"""``make_env(cfg)``: the gait env from the composed Hydra config (train.yaml groups).

Reads ``cfg.env`` (EnvConfig), ``cfg.model`` (ModelConfig), ``cfg.exo`` (ExoConfig; absent =
the schema defaults), ``cfg.reward`` (RewardComposer), ``cfg.mee`` (metabolic model),
``cfg.pathology`` (preset + severity sampler; absent = healthy) and ``cfg.seed``. Plain dicts
and dataclasses work as well as DictConfigs. The MCN comes from the caller (a trained one, or a
factory for a fresh one: :func:`exoplore.learn.training_env.make_training_env`), so this layer
never imports the learning code that sits above it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf

import exoplore.mee as mee_pkg
import exoplore.pathology as pathology_pkg
import exoplore.rewards  # noqa: F401  (registers the reward terms)
from exoplore.config import EnvConfig, ExoConfig, ModelConfig, Phase0SamplerConfig, resolve_threads
from exoplore.envs.gait_env import PHASE0_SEED_OFFSET, GaitEnv
from exoplore.envs.simulation import GaitSimulation, ParamRanges
from exoplore.pathology.sampler import SeveritySampler
from exoplore.rewards.compose import RewardComposer
from exoplore.sim.balance import make_balance
from exoplore.sim.model import build_model
from exoplore.sim.physics import DEFAULT_FIELDS, BatchBackend
from exoplore.sim.root_assist import make_root_assist
from exoplore.sim.stable_pd import DEFAULT_KP


def _get(cfg: Any, key: str) -> Any:
    if cfg is None:
        return None
    if isinstance(cfg, Mapping) or isinstance(cfg, DictConfig):
        return cfg.get(key)
    return getattr(cfg, key, None)


def _plain(node: Any) -> Any:
    if isinstance(node, DictConfig):
        return OmegaConf.to_container(node, resolve=True)
    return node


def _as(node: Any, cls: type) -> Any:
    node = _plain(node)
    if node is None:
        return cls()
    if isinstance(node, cls):
        return node
    return cls(**dict(node))


def make_phase0_sampler(cfg: Phase0SamplerConfig, seed: int):
    """The adaptive start-phase sampler, or None for the paper's uniform start phase."""
    cfg = _as(cfg, Phase0SamplerConfig)
    if cfg.sampling == "uniform":
        return None
    return SeveritySampler(0.0, 1.0, mode="adaptive", bins=cfg.bins, temperature=cfg.temperature,
                           uniform_mix=cfg.uniform_mix, ema=cfg.ema, seed=seed + PHASE0_SEED_OFFSET,
                           key="env.phase0_sampler")


def make_env(
    cfg: Any,
    mcn: torch.nn.Module | Callable[[torch.Tensor, int], torch.nn.Module],
    device: str | torch.device = "cpu",
    num_envs: int | None = None,
    seed: int | None = None,
) -> GaitEnv:
    """Build model, physics backend (``env.physics_threads``), controllers, reward composer,
    metabolic model and pathology, and the :class:`GaitEnv` over ``env.num_envs`` sims
    (``num_envs`` overrides it). ``mcn``: the MCN module (``mcn(A, tau_active) -> a``), or a
    factory ``mcn(related_rows, n_leg_dofs) -> module`` for a fresh one sized to this body."""
    if mcn is None:
        raise TypeError("make_env needs the MCN: a module, or a factory (related_rows, n_leg_dofs) -> module "
                        "(exoplore.learn.training_env.make_training_env passes a fresh one from cfg.mcn)")
    env_cfg = _as(_get(cfg, "env"), EnvConfig)
    model_cfg = _as(_get(cfg, "model"), ModelConfig)
    if not model_cfg.kp:  # no model group composed: the stable-PD module's documented gains
        model_cfg.kp = dict(DEFAULT_KP)
    exo_cfg = _as(_get(cfg, "exo"), ExoConfig)
    seed = int(_get(cfg, "seed") or 0) if seed is None else int(seed)
    n = env_cfg.num_envs if num_envs is None else int(num_envs)

    human = build_model(model_cfg, exo_cfg)
    backend = BatchBackend(
        human.model, n, resolve_threads(env_cfg.physics_threads), fields=(*DEFAULT_FIELDS, "qfrc_constraint")
    )
    path_cfg = _plain(_get(cfg, "pathology")) or "healthy"
    pathology = pathology_pkg.make_pathology(path_cfg, seed=seed)
    reward_cfg = _plain(_get(cfg, "reward"))
    if reward_cfg is None:
        raise ValueError(
            "cfg.reward is missing; compose conf/train.yaml (reward group) or pass a reward dict"
        )
    composer = RewardComposer.from_config(reward_cfg)
    mee_cfg = _plain(_get(cfg, "mee")) or "alpha_beta"
    mee_model = mee_pkg.make_metabolic_model(mee_cfg, mee_pkg.MuscleTable.from_mujoco(human.model))

    ranges = ParamRanges(
        stride=tuple(env_cfg.stride_ratio),
        cadence=tuple(env_cfg.cadence_ratio),
        kappa=tuple(exo_cfg.gain_nm) if exo_cfg.enabled else (0.0, 0.0),
        delay=tuple(exo_cfg.delay_s) if exo_cfg.enabled else (0.0, 0.0),
    )
    sim = GaitSimulation(
        human,
        backend,
        sim_hz=env_cfg.sim_hz,
        control_hz=env_cfg.control_hz,
        action_scale=env_cfg.action_scale,
        phase_scale=env_cfg.phase_scale,
        ranges=ranges,
        exo_cfg=exo_cfg,
        pathology=pathology,
        activation_fn=None,
        assist=make_root_assist(_plain(_get(cfg, "assist")), n),
        actuation=env_cfg.actuation,
        task=env_cfg.task,
        balance=make_balance(_plain(_get(cfg, "balance"))),
        phase0_sampler=make_phase0_sampler(env_cfg.phase0_sampler, seed),
        seed=seed,
    )
    if not isinstance(mcn, torch.nn.Module):
        mcn = mcn(torch.as_tensor(sim.related_rows, dtype=torch.long), len(sim.leg_dofs))
    mcn = mcn.to(device)
    return GaitEnv(
        sim,
        mcn,
        composer,
        mee_model,
        horizon_s=env_cfg.horizon_s,
        fall_height=env_cfg.fall_height,
        device=device,
        seed=seed,
    )
