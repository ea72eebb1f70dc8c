"""Deterministic batched rollouts of an exported gait data generator on the real env.

``rollout(generator, cfg, samples)`` builds one :class:`~exoplore.envs.GaitEnv` over
``batch_size`` sims with the generator's MCN, and runs the samples in batches: each sim gets
its sample's parameters with ``env.set_params`` (stride/cadence ratios, exo kappa N m and
delay s, pathology severity, initial phase), every batch starts with a full reset, then the
deterministic policy (the Gaussian's mean, docs/method.md sec. 12) steps all sims together. A sim
that falls (or turns unstable) is recorded up to its termination step and ignored afterwards;
a batch stops once every sim has fallen or reached its own duration.

Recording (whole-batch arrays per control step, split per sim at the end), in the
:class:`~exoplore.rollout.Trajectory` convention: sample 0 is the reset state (t = 0), sample
k the state after control step k. The interval means that a step reports (``mee_rate``,
``exo_power``: averages over the step's substeps, i.e. over [t_{k-1}, t_k)) are stored at the
interval's start, so ``metabolic_power[k]`` is the mean rate over [t_k, t_{k+1}) as the format
specifies (the last sample repeats the previous one; it is never integrated).

Default duration per sample: ``skip_time + (skip_cycles + n_cycles + extra_cycles) * 1.1 s /
cadence_ratio`` (the commanded cycle period), i.e. with the paper's 5 + 10 cycles and 2 spare,
17 cycles after the impl's 3 s.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torchrl.envs import ExplorationType, set_exploration_type
from tqdm.auto import tqdm

from exoplore.config import ConfigError, train_config
from exoplore.constants import CONTROL_KEYS, EXO_KEYS, GAIT_KEYS, SAMPLE_KEYS
from exoplore.envs import make_env
from exoplore.rollout.cycles import CycleOptions, GaitMeasures, gait_measures
from exoplore.rollout.trajectory import Trajectory
from exoplore.sim.reference_gait import REFERENCE_CYCLE_S, step_frequency, step_length

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RolloutOptions:
    """How long each rollout runs and which cycles count (see ``RolloutOptionsConfig``)."""

    skip_time: float = 3.0
    skip_cycles: int = 5
    n_cycles: int = 10
    extra_cycles: int = 2
    duration_s: float | None = None
    max_duration_dev: float | None = 0.2
    drop_last_cycle: bool = False
    min_cycles: int = 1
    phase0: float = 0.0
    batch_size: int | None = None

    @classmethod
    def from_config(cls, node: Any) -> RolloutOptions:
        if node is None:
            return cls()
        items = dict(node.items()) if hasattr(node, "items") else dict(vars(node))
        known = {f for f in cls.__dataclass_fields__}
        unknown = sorted(set(items) - known)
        if unknown:
            raise ValueError(f"unknown rollout options {unknown}; allowed: {', '.join(sorted(known))}")
        return cls(**items)

    def cycle_options(self) -> CycleOptions:
        return CycleOptions(
            skip_time=self.skip_time,
            skip_cycles=self.skip_cycles,
            n_cycles=self.n_cycles,
            max_duration_dev=self.max_duration_dev,
            drop_last_cycle=self.drop_last_cycle,
            min_cycles=self.min_cycles,
        )

    def durations(self, cadence: np.ndarray) -> np.ndarray:
        """Seconds to simulate per sample (cadence ratios [S])."""
        cadence = np.asarray(cadence, dtype=float)
        if self.duration_s is not None:
            return np.full(cadence.shape, float(self.duration_s))
        cycles = self.skip_cycles + self.n_cycles + self.extra_cycles
        return self.skip_time + cycles * REFERENCE_CYCLE_S / cadence


@dataclass
class RolloutResult:
    """Per sample (input order): its trajectory and gait measures; ``qpos[i]`` [T, nq] for the
    samples asked to record it; ``model`` the MuJoCo model (for video replays)."""

    samples: dict[str, np.ndarray]
    trajectories: list[Trajectory]
    measures: list[GaitMeasures]
    options: RolloutOptions
    qpos: dict[int, np.ndarray] = field(default_factory=dict)
    model: Any = None
    control_hz: float = 50.0


def normalize_samples(samples: Any) -> dict[str, np.ndarray]:
    """Samples as columns ``stride, cadence, kappa, delay, severity`` (float [S]; severity NaN =
    the pathology's sampler). Accepts a list of dicts (kappa/delay default 0, severity None), a
    dict of columns, or an [S, k] array with columns in ``SAMPLE_KEYS`` order (k >= 2)."""
    if isinstance(samples, Mapping):
        n = len(np.atleast_1d(samples.get("stride_ratio", [])))
        rows = [{k: np.atleast_1d(v)[i] for k, v in samples.items()} for i in range(n)]
    elif isinstance(samples, np.ndarray) or (
        isinstance(samples, Sequence) and samples and not isinstance(samples[0], Mapping)
    ):
        arr = np.atleast_2d(np.asarray(samples, dtype=float))
        if not 2 <= arr.shape[1] <= len(SAMPLE_KEYS):
            raise ValueError(
                f"sample array has shape {arr.shape}; expected [S, 2..5] with columns "
                f"{', '.join(SAMPLE_KEYS)}"
            )
        rows = [dict(zip(SAMPLE_KEYS, r, strict=False)) for r in arr]
    else:
        rows = [dict(r) for r in (samples or [])]
    if not rows:
        raise ValueError("no samples given; pass at least one {stride, cadence, kappa, delay, severity}")
    out = {k: np.full(len(rows), np.nan) for k in SAMPLE_KEYS}
    for i, row in enumerate(rows):
        unknown = sorted(set(row) - set(SAMPLE_KEYS))
        if unknown:
            raise ValueError(f"sample {i} has unknown keys {unknown}; allowed: {', '.join(SAMPLE_KEYS)}")
        for key in GAIT_KEYS:
            if row.get(key) is None:
                raise ValueError(f"sample {i} lacks {key!r} (a ratio > 0)")
        for key in SAMPLE_KEYS:
            value = row.get(key)
            out[key][i] = (0.0 if key in EXO_KEYS else np.nan) if value is None else float(value)
    for key, ok, allowed in (
        ("stride_ratio", out["stride_ratio"] > 0, "ratios > 0"),
        ("cadence_ratio", out["cadence_ratio"] > 0, "ratios > 0"),
        ("kappa", out["kappa"] >= 0, ">= 0 N m"),
        ("delay", out["delay"] >= 0, ">= 0 s"),
    ):
        bad = ~(np.isfinite(out[key]) & ok)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"sample {i}: {key}={float(out[key][i])!r} is not allowed; allowed: {allowed}")
    sev = np.isnan(out["severity"])
    if sev.any() and not sev.all():
        raise ValueError("give severity for every sample or for none (none = the pathology's sampler)")
    return out


def commanded_gait(samples: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Commanded step length (m) and step frequency (steps/s) of the samples' ratios."""
    return step_length(samples["stride_ratio"]), step_frequency(samples["cadence_ratio"])


class _BatchRecorder:
    """Preallocated [T, B, ...] arrays filled one control step at a time (no per-sim loops)."""

    def __init__(self, n_steps: int, batch: int, n_joints: int, n_muscles: int, nq: int, qpos_ids) -> None:
        t = n_steps + 1
        self.data = {
            "time": np.zeros((t, batch)),
            "pelvis_x": np.zeros((t, batch)),
            "mee_rate": np.zeros((t, batch)),
            "right_contact": np.zeros((t, batch), bool),
            "heel_strike": np.zeros((t, batch), bool),
            "joint_angles": np.zeros((t, batch, n_joints)),
            "activations": np.zeros((t, batch, n_muscles)),
            "grf": np.zeros((t, batch, 3, 2)),
            "exo_moment": np.zeros((t, batch, 2)),
            "exo_power": np.zeros((t, batch, 2)),
        }
        self.qpos_ids = np.asarray(qpos_ids, dtype=np.int64)
        self.qpos = np.zeros((t, len(self.qpos_ids), nq))
        self.k = 0

    def record(self, info, qpos: np.ndarray) -> None:
        k, d = self.k, self.data
        d["time"][k] = info["time"].double().numpy()
        d["pelvis_x"][k] = info["pelvis_pos"][:, 0].double().numpy()
        d["mee_rate"][k] = info["mee_rate"].double().numpy()
        d["right_contact"][k] = info["foot_contact"][:, 0].numpy()
        d["heel_strike"][k] = info["heel_strike"][:, 0].numpy()
        d["joint_angles"][k] = info["joint_angles"].double().numpy()
        d["activations"][k] = info["activations"].double().numpy()
        d["grf"][k] = info["grf"].double().numpy().transpose(0, 2, 1)  # (side, axis) -> (axis, side)
        d["exo_moment"][k] = info["exo_torque"].double().numpy()
        d["exo_power"][k] = info["exo_power"].double().numpy()
        if self.qpos_ids.size:
            self.qpos[k] = qpos[self.qpos_ids]
        self.k += 1


def build_eval_env(generator, cfg, batch: int, horizon_s: float, seed: int | None):
    """The env an evaluation runs a generator in: its training config, ``horizon_s`` episodes,
    and never a root assist (rollout, pws, sample and study all build it here)."""
    typed = train_config(cfg)
    # virtual root assistance is a training aid only, never in an evaluation
    episodes = dataclasses.replace(typed.env, horizon_s=float(horizon_s))
    env = make_env(
        dataclasses.replace(typed, env=episodes, assist="none"), mcn=generator.mcn, num_envs=batch, seed=seed
    )
    assert not env.sim.assist.active, "an evaluation env must not carry a root assist"
    if generator.obs_dim != env.layout.dim:
        env.close()
        source = getattr(generator, "source", None) or "the generator"
        raise ConfigError(
            f"{source} expects {generator.obs_dim} observation features; its simulation gives "
            f"{env.layout.dim}; allowed: a generator trained on this model, exo and pathology "
            "(config_from_generator=true simulates the groups it stores)"
        )
    return env


def rollout(
    generator,
    cfg: Any,
    samples: Any,
    *,
    options: RolloutOptions | None = None,
    duration_s: float | None = None,
    n_cycles: int | None = None,
    batch_size: int | None = None,
    record_qpos: Sequence[int] = (),
    progress: bool = True,
    seed: int | None = None,
    env=None,
) -> RolloutResult:
    """Roll ``generator`` (:func:`exoplore.learn.export.load_generator`) out on every sample.

    ``cfg``: the composed config with the training groups (env, model, exo, reward, mee,
    pathology, mcn, seed). ``samples``: see :func:`normalize_samples`. ``duration_s``,
    ``n_cycles`` and ``batch_size`` override ``options``; ``record_qpos`` lists sample indices
    whose generalized positions are kept (for :mod:`exoplore.analysis.video`). ``env`` reuses an
    env built for this generator (its batch size is the batch size).
    """
    opts = options or RolloutOptions()
    overrides = {
        k: v
        for k, v in (("duration_s", duration_s), ("n_cycles", n_cycles), ("batch_size", batch_size))
        if v is not None
    }
    if overrides:
        opts = RolloutOptions(**{**opts.__dict__, **overrides})
    cols = normalize_samples(samples)
    n_samples = len(cols["stride_ratio"])
    record_qpos = sorted({int(i) for i in record_qpos})
    if record_qpos and not 0 <= record_qpos[0] <= record_qpos[-1] < n_samples:
        raise ValueError(f"record_qpos={record_qpos} must be sample indices in [0, {n_samples})")
    durations = opts.durations(cols["cadence_ratio"])
    own_env = env is None
    if own_env:
        env_batch = opts.batch_size or train_config(cfg).env.num_envs
        env_batch = min(env_batch, n_samples)
        env = build_eval_env(generator, cfg, env_batch, float(durations.max()) + 1.0, seed)
    else:
        env.horizon_s = max(env.horizon_s, float(durations.max()) + 1.0)
    batch = env.num_envs
    dt = env.sim.dt_control
    n_steps_all = np.ceil(durations / dt - 1e-9).astype(np.int64)
    if env.sim.exo is None and np.any(cols["kappa"] > 0):
        raise ValueError("samples ask for kappa > 0 but the env has no exoskeleton (exo.enabled=false)")
    if generator.obs_dim != env.layout.dim:
        raise ValueError(
            f"the generator expects {generator.obs_dim} observation features; this env has "
            f"{env.layout.dim} (was it trained with other model/exo/pathology groups?)"
        )
    policy = generator.policy_module()
    trajectories: list[Trajectory | None] = [None] * n_samples
    qpos_out: dict[int, np.ndarray] = {}
    starts = range(0, n_samples, batch)
    bar = tqdm(starts, desc="rollout batches", disable=not progress, unit="batch")
    for start in bar:
        ids = np.arange(start, min(start + batch, n_samples))
        _run_batch(env, policy, cols, ids, n_steps_all[ids], opts, trajectories, qpos_out, record_qpos)
    if own_env:
        env.close()
    copts = opts.cycle_options()
    measures = [gait_measures(t, copts) for t in trajectories]
    return RolloutResult(
        samples=cols,
        trajectories=trajectories,
        measures=measures,
        options=opts,
        qpos=qpos_out,
        model=env.sim.model,
        control_hz=1.0 / env.sim.dt_control,
    )


@torch.no_grad()
def _run_batch(env, policy, cols, ids, n_steps, opts, trajectories, qpos_out, record_qpos) -> None:
    k = len(ids)
    n = env.num_envs
    # sims beyond the samples of a short last batch repeat its first sample; their data is dropped
    slot = np.concatenate([ids, np.full(n - k, ids[0])])
    params = {key: cols[key][slot] for key in CONTROL_KEYS}
    severity = None if np.isnan(cols["severity"][0]) else cols["severity"][slot]
    env.clear_params()
    env.set_params(**params, severity=severity, phase0=opts.phase0)
    local_qpos = [i for i, s in enumerate(ids) if s in record_qpos]
    rec = _BatchRecorder(
        int(n_steps.max()), k, env.sim.n_pd, len(env.sim.muscles), env.sim.model.nq, local_qpos
    )
    td = env.reset()
    info = td["info"][:k]
    rec.record(info, env.sim.backend.qpos[:k])
    reported = {key: info[key].double().numpy().copy() for key in SAMPLE_KEYS}
    ended = np.zeros(k, bool)
    end_step = n_steps.copy()
    fell = np.zeros(k, bool)
    why = np.array(["completed"] * k, dtype=object)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        for step in range(1, int(n_steps.max()) + 1):
            td = policy(td)
            out = env.step(td)
            td = out["next"]
            info = td["info"][:k]
            rec.record(info, env.sim.backend.qpos[:k])
            fall_now = info["fall"].numpy() & ~ended
            unstable_now = info["unstable"].numpy() & ~ended & ~fall_now
            stop = fall_now | unstable_now
            fell |= stop
            why[fall_now], why[unstable_now] = "fall", "unstable"
            end_step[stop] = step
            ended |= stop | (step >= n_steps)
            if ended.all():
                break
    d = rec.data
    for j, sample in enumerate(ids):
        last = int(end_step[j]) + 1  # samples 0 .. end_step
        # interval means moved to the interval's start; the last sample repeats (never integrated)
        rate = np.concatenate([d["mee_rate"][1:last, j], d["mee_rate"][last - 1 : last, j]])
        power = np.concatenate([d["exo_power"][1:last, j], d["exo_power"][last - 1 : last, j]])
        hs = np.flatnonzero(d["heel_strike"][:last, j])
        meta = {
            "sample_index": int(sample),
            "sample": {
                key: (None if np.isnan(cols[key][sample]) else float(cols[key][sample]))
                for key in SAMPLE_KEYS
            },
            "env_params": {key: float(v[j]) for key, v in reported.items()},
            "phase0": opts.phase0,
            "termination": str(why[j]),
            "duration_s": float(n_steps[j] * env.sim.dt_control),
            "control_hz": 1.0 / env.sim.dt_control,
        }
        trajectories[sample] = Trajectory(
            time=d["time"][:last, j],
            pelvis_x=d["pelvis_x"][:last, j],
            metabolic_power=rate,
            body_mass=float(env.sim.human.human_mass),
            right_contact=d["right_contact"][:last, j],
            heel_strikes=hs,
            joint_angles=d["joint_angles"][:last, j],
            joint_names=list(env.pd_names),
            activations=d["activations"][:last, j],
            muscle_names=list(_muscle_names(env)),
            grf=d["grf"][:last, j],
            exo_moment=d["exo_moment"][:last, j],
            exo_power=power,
            fell=bool(fell[j]),
            fall_time=float(d["time"][last - 1, j]) if fell[j] else None,
            meta=meta,
        )
        if j in local_qpos:
            qpos_out[int(sample)] = rec.qpos[:last, local_qpos.index(j)].copy()
    if fell.any():
        log.info("batch %d-%d: %d of %d rollouts fell", ids[0], ids[-1], int(fell.sum()), k)


def _muscle_names(env) -> list[str]:
    model = env.sim.model
    import mujoco

    return [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, int(i)) for i in env.sim.muscles]


def measures_rows(result: RolloutResult, cot_per_kg_unit: str) -> list[dict]:
    """One CSV row per sample: its parameters, commanded L/f/speed, its gait measures and the units
    of its two CoT columns: ``cot_per_kg_unit`` (the metabolic model's, J/kg/m for a physical one,
    "<model> units/kg/m" otherwise; docs/method.md sec. 11) and ``cot_unit`` of ``cot``, the energy
    per metre (the same without "/kg")."""
    cot_unit = cot_per_kg_unit.replace("/kg/m", "/m")
    L, f = commanded_gait(result.samples)
    rows = []
    for i, m in enumerate(result.measures):
        row = {key: float(result.samples[key][i]) for key in SAMPLE_KEYS}
        row.update(
            commanded_step_length=float(L[i]),
            commanded_step_frequency=float(f[i]),
            commanded_speed=float(L[i] * f[i]),
        )
        row.update(m.as_row(), cot_unit=cot_unit, cot_per_kg_unit=cot_per_kg_unit)
        rows.append(
            {k: (float("nan") if v is None else v) if not isinstance(v, str) else v for k, v in row.items()}
        )
    return rows
