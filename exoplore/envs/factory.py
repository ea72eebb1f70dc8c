"""``make_env(cfg, mcn)``: the gait env of a typed root config (:class:`exoplore.config.TrainConfig`).

Reads ``cfg.env`` (EnvConfig), ``cfg.model`` (ModelConfig), ``cfg.exo`` (ExoConfig),
``cfg.reward`` (RewardComposer), ``cfg.mee`` (metabolic model; None = alpha_beta),
``cfg.pathology`` (preset + severity sampler; None = healthy), ``cfg.assist``, ``cfg.balance``
and ``cfg.seed``; :func:`exoplore.config.train_config` makes the typed config from a composed
one, once, at the caller. The MCN comes from the caller (a trained one, or a
factory for a fresh one: :func:`exoplore.learn.training_env.make_training_env`), so this layer
never imports the learning code that sits above it.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

import exoplore.mee as mee_pkg
import exoplore.pathology as pathology_pkg
import exoplore.rewards  # noqa: F401  (registers the reward terms)
from exoplore.config import Phase0SamplerConfig, TrainConfig, require_train_config, resolve_threads
from exoplore.envs.gait_env import PHASE0_SEED_OFFSET, GaitEnv
from exoplore.envs.simulation import GaitSimulation, ParamRanges
from exoplore.envs.torch_models import MCNActivations, MetabolicRate
from exoplore.pathology.sampler import SeveritySampler
from exoplore.rewards.compose import RewardComposer
from exoplore.sim.balance import make_balance
from exoplore.sim.model import build_model
from exoplore.sim.muscles import MuscleAffineMap
from exoplore.sim.physics import DEFAULT_FIELDS, make_backend
from exoplore.sim.root_assist import make_root_assist


def make_phase0_sampler(cfg: Phase0SamplerConfig, seed: int):
    """The adaptive start-phase sampler, or None for the paper's uniform start phase."""
    if cfg.sampling == "uniform":
        return None
    return SeveritySampler(
        0.0,
        1.0,
        mode="adaptive",
        bins=cfg.bins,
        temperature=cfg.temperature,
        uniform_mix=cfg.uniform_mix,
        ema=cfg.ema,
        seed=seed + PHASE0_SEED_OFFSET,
    )


def make_env(
    cfg: TrainConfig,
    mcn: torch.nn.Module | Callable[[torch.Tensor, int], torch.nn.Module],
    device: str | torch.device = "cpu",
    num_envs: int | None = None,
    seed: int | None = None,
) -> GaitEnv:
    """Build model, physics backend (``env.physics_threads``), controllers, reward composer,
    metabolic model and pathology, and the :class:`GaitEnv` over ``env.num_envs`` sims
    (``num_envs`` overrides it). ``mcn``: the MCN module (``mcn(A, tau_active) -> a``), or a
    factory ``mcn(related_rows, n_leg_dofs) -> module`` for a fresh one sized to this body.
    ``cfg`` is typed: :func:`exoplore.config.train_config` makes one from a composed config."""
    require_train_config(cfg, "make_env")
    if mcn is None:
        raise TypeError(
            "make_env needs the MCN: a module, or a factory (related_rows, n_leg_dofs) -> module "
            "(exoplore.learn.training_env.make_training_env passes a fresh one from cfg.mcn)"
        )
    env_cfg = cfg.env
    seed = int(cfg.seed) if seed is None else int(seed)
    n = env_cfg.num_envs if num_envs is None else int(num_envs)
    if cfg.reward is None:
        raise ValueError("cfg.reward is missing; compose conf/train.yaml (reward group) or set a reward dict")
    composer = RewardComposer.from_config(cfg.reward)

    human = build_model(cfg.model, cfg.exo)
    muscle_map = MuscleAffineMap(human, rows=human.leg_rows)
    if not isinstance(mcn, torch.nn.Module):
        mcn = mcn(torch.as_tensor(muscle_map.related_rows, dtype=torch.long), len(human.leg_rows))
    mcn = mcn.to(device)
    mee_model = mee_pkg.make_metabolic_model(
        cfg.mee or "alpha_beta", mee_pkg.MuscleTable.from_mujoco(human.model)
    )
    sim = make_simulation(
        cfg, human, n, seed, muscle_map, MCNActivations(mcn, device), MetabolicRate(mee_model)
    )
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


def param_ranges(cfg: TrainConfig) -> ParamRanges:
    """The per-episode ranges: gait ratios from the env group, gain and delay from the exo group."""
    exo = cfg.exo
    return ParamRanges(
        stride_ratio=tuple(cfg.env.stride_ratio),
        cadence_ratio=tuple(cfg.env.cadence_ratio),
        kappa=tuple(exo.kappa) if exo.enabled else (0.0, 0.0),
        delay=tuple(exo.delay) if exo.enabled else (0.0, 0.0),
    )


def make_simulation(
    cfg: TrainConfig,
    human,
    n: int,
    seed: int,
    muscle_map,
    activations: MCNActivations,
    mee_rate: MetabolicRate,
) -> GaitSimulation:
    """The N simulations of ``human`` on a physics backend, with their models given at construction."""
    env_cfg = cfg.env
    backend = make_backend(
        env_cfg.physics_backend,
        human.model,
        n,
        nthread=resolve_threads(env_cfg.physics_threads),
        device=env_cfg.physics_device,
        fields=(*DEFAULT_FIELDS, "qfrc_constraint"),
    )
    return GaitSimulation(
        human,
        backend,
        sim_hz=env_cfg.sim_hz,
        control_hz=env_cfg.control_hz,
        action_scale=env_cfg.action_scale,
        phase_scale=env_cfg.phase_scale,
        ranges=param_ranges(cfg),
        exo_cfg=cfg.exo,
        pathology=pathology_pkg.make_pathology(cfg.pathology or "healthy", seed=seed),
        muscle_map=muscle_map,
        activation_fn=activations,
        mee_fn=mee_rate,
        mee_keys=mee_rate.keys,
        assist=make_root_assist(cfg.assist, n),
        actuation=env_cfg.actuation,
        task=env_cfg.task,
        pd_damping=env_cfg.pd_damping,
        mirror_mcn=env_cfg.mirror_mcn,
        balance=make_balance(cfg.balance),
        phase0_sampler=make_phase0_sampler(env_cfg.phase0_sampler, seed),
        control_loop=env_cfg.control_loop,
        seed=seed,
    )
