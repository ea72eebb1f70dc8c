"""Batched TorchRL environment: one ``EnvBase`` with batch size [N] owning N simulations.

Action (``action``, float32 [N, 26], bounded to [-10, 10]): the residual joint targets of the
25 PD DoFs in ``env.pd_names`` order (14 leg DoFs: hip flexion/adduction/rotation, knee,
ankle, subtalar, mtp, right then left; 11 upper body: lumbar extension/bending/rotation, arm
flex/add/rot and elbow flexion, right then left), scaled by ``env.action_scale`` (rad), then
the phase increment scaled by ``env.phase_scale`` (cycles). Mirrored sims (phase mod 1 >=
0.5) read their action in the mirrored frame, like their observation.

Step output (besides ``observation``, ``reward`` [N, 1], ``done``/``terminated``/``truncated``
[N, 1]): ``("reward_terms", name)`` [N] per composer term (and ``"<term>/<part>"``);
``("mcn", "A")`` [N, 14, 80], ``("mcn", "b")`` [N, 14], ``("mcn", "tau_mcn")`` [N, 14]: one
tuple per sim and control step, at a random substep (zeros after a reset); and ``info``
(the table in exoplore/envs/specs.py).
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import EnvBase

from exoplore.envs.control_loop import finite
from exoplore.envs.events import GaitEvents, foot_targets
from exoplore.envs.mirror import joint_mirror
from exoplore.envs.observation import ObservationLayout, heading_rotation, pathology_features
from exoplore.envs.simulation import OBS_BODIES, GaitSimulation
from exoplore.envs.specs import env_specs
from exoplore.rewards import keys
from exoplore.sim.muscles import muscle_table

PHASE0_SEED_OFFSET = 7  # the start-phase sampler's stream differs from the severity sampler's
HEAD = OBS_BODIES.index("head")
FEET = (OBS_BODIES.index("calcn_r"), OBS_BODIES.index("calcn_l"))
PELVIS = OBS_BODIES.index("pelvis")
TORSO = OBS_BODIES.index("torso")


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2 * np.pi) - np.pi


def _info_tensor(value, dtype: torch.dtype) -> torch.Tensor:
    """``value`` as a new tensor of ``dtype``, non-finite entries zeroed (one finiteness pass
    when all are finite: a third of the per-key cost of ``nan_to_num``, issue #14)."""
    value = np.asarray(value)
    return torch.from_numpy(finite(value) if value.dtype.kind == "f" else value).to(dtype, copy=True)


class GaitEnv(EnvBase):
    """N gait simulations behind one TorchRL env. Build it with :func:`exoplore.envs.make_env`."""

    batch_locked = True

    def __init__(
        self,
        sim: GaitSimulation,
        mcn: torch.nn.Module,
        reward_composer,
        mee_model=None,
        *,
        horizon_s: float = 40.0,
        fall_height: float = 0.7,
        device="cpu",
        seed: int = 0,
    ) -> None:
        super().__init__(device=device, batch_size=torch.Size([sim.n]))
        self.sim, self.mcn, self.reward_composer, self.mee_model = sim, mcn, reward_composer, mee_model
        self.horizon_s, self.fall_height = float(horizon_s), float(fall_height)
        n = self.num_envs = sim.n
        self.pd_names = sim.pd_names
        self.leg_names = sim.leg_names
        self.act_dim = sim.n_pd + 1
        self.layout = ObservationLayout(sim.body_perm, joint_mirror(sim.leg_names))
        pd_mirror = joint_mirror(sim.pd_names)
        self.action_mirror = type(pd_mirror)(
            np.append(pd_mirror.perm, sim.n_pd), np.append(pd_mirror.sign, 1.0)
        )
        self.events = GaitEvents(n, sim.step_width)
        table = muscle_table(sim.human)
        self.muscle_groups = [g.tolist() for g in table.imr_groups.values() if len(g)]
        self.muscle_mirror = table.mirror
        self.related_dofs = torch.as_tensor(sim.related_rows, dtype=torch.long)
        mask = np.zeros(self.act_dim, bool)
        mask[[i for i, name in enumerate(sim.pd_names) if name in sim.human.upper_joint_names]] = True
        mask[-1] = True  # the phase increment: impl noise 0.5 on every dim but the legs'
        self.upper_body_action_mask = torch.as_tensor(mask)
        self._prev_vel = np.zeros((n, 3, 3))  # head linear, head angular, pelvis linear
        self._mirrored = np.zeros(n, bool)
        self._last_td: TensorDict | None = None
        self.term_names = self._term_names()
        self._make_specs()
        self.set_seed(seed)

    # ------------------------------------------------------------------ public API
    def set_gait_param_spread(self, frac: float) -> None:
        """0: every new episode at the mean stride/cadence ratio; 1: uniform over the range."""
        self.sim.params.set_spread(frac)

    def set_params(
        self,
        ids=None,
        *,
        stride_ratio=None,
        cadence_ratio=None,
        kappa=None,
        delay=None,
        severity=None,
        phase0=None,
    ) -> None:
        """Fix parameters of sims ``ids`` (default all) for their following episodes (applied at
        their next reset): stride/cadence ratios, exo gain kappa (Nm) and delay (s), pathology
        severity, initial phase. ``None`` leaves a parameter to the sampler; scalars broadcast."""
        ids = np.arange(self.num_envs) if ids is None else np.asarray(ids, dtype=np.int64).reshape(-1)
        if severity is not None and self.sim.pathology is not None:
            self.sim.pathology.preset.check_severity(severity)
        if delay is not None and np.any(
            np.asarray(delay) > (self.sim.exo.max_delay if self.sim.exo else np.inf)
        ):
            raise ValueError(f"delay={delay!r} is above the configured maximum {self.sim.exo.max_delay} s")
        self.sim.params.fix(
            ids,
            stride_ratio=stride_ratio,
            cadence_ratio=cadence_ratio,
            kappa=kappa,
            delay=delay,
            severity=severity,
            phase0=phase0,
        )

    def clear_params(self, ids=None) -> None:
        """Return sims ``ids`` (default all) to sampled parameters."""
        self.sim.params.unfix(None if ids is None else np.asarray(ids, dtype=np.int64).reshape(-1))

    # ------------------------------------------------------------------ specs
    def _term_names(self) -> list[str]:
        td = keys.synthetic_step(self.num_envs, num_arm_joints=len(self.sim.arm_names))
        _, terms = self.reward_composer(td)
        return list(terms.keys())

    def _make_specs(self) -> None:
        specs = env_specs(self.num_envs, self.sim, self.layout.dim, self.act_dim, self.term_names)
        self.observation_spec, self.action_spec = specs["observation"], specs["action"]
        self.reward_spec, self.done_spec = specs["reward"], specs["done"]

    # ------------------------------------------------------------------ observation + info
    def _observe(self, step_out: dict | None, reset_ids: np.ndarray | None) -> tuple[TensorDict, np.ndarray]:
        """Observation and info after a control step (``step_out``: the sim's outputs) or after
        the reset of ``reset_ids``, and which sims failed (fell or went unstable)."""
        kin = self.sim.kinematics()
        heading = heading_rotation(kin["rot"][:, 0])[:, :2, 0]
        ev = self._gait_events(kin, heading, reset_ids)
        mirrored = np.mod(self.sim.phase, 1.0) >= 0.5
        obs = self._observation(kin, ev, mirrored)
        self._mirrored = mirrored
        out = step_out or {}
        reward_inputs = self._reward_inputs(kin, ev, heading, out)
        extra = self._extra_info(kin, ev, mirrored, out)
        info = {name: value for (_, name), value in reward_inputs.items()} | extra
        return self._as_tensordict(obs, info), extra["fall"] | extra["unstable"]

    def _gait_events(self, kin: dict, heading: np.ndarray, reset_ids: np.ndarray | None) -> dict:
        """This step's gait events (exoplore/envs/events.py); after a reset, the restarted state."""
        s, e = self.sim, self.events
        step_len = s.step_length()
        if reset_ids is None:
            return e.update(s.time, kin["heel"], kin["contact"], kin["com"][:, :2], heading, step_len)
        e.reset(
            reset_ids,
            s.time[reset_ids],
            kin["heel"][reset_ids],
            kin["com"][reset_ids, :2],
            heading[reset_ids],
            step_len[reset_ids],
            s.target_velocity()[reset_ids],
        )
        self._prev_vel[reset_ids] = self._velocities(kin)[reset_ids]
        return {
            "heel_strike": np.zeros((self.num_envs, 2), bool),
            "foot_pos": e.foot_pos.copy(),
            "foot_target": e.foot_target.copy(),
            "step_length": e.step_length.copy(),
            "step_error": e.step_error.copy(),
            "forward_velocity": e.forward_velocity.copy(),
            "lateral_velocity": e.lateral_velocity.copy(),
            "cycle_count": e.cycle_count.copy(),
            "cycle_complete": e.cycle_complete(),
            "next_foot_target": foot_targets(kin["heel"], heading, step_len, s.step_width),
        }

    def _observation(self, kin: dict, ev: dict, mirrored: np.ndarray) -> np.ndarray:
        """The policy's observation (N, 409) (exoplore/envs/observation.py), mirrored where asked."""
        s, n = self.sim, self.num_envs
        next_side = np.where(mirrored, 0, 1)  # left strikes next in the first half of the cycle
        bounds = s.muscle_bounds()
        return self.layout.build(
            root_pos=kin["pos"][:, 0],
            root_rot=kin["rot"][:, 0],
            body_pos=kin["pos"],
            body_rot=kin["rot"],
            body_lin_vel=kin["lin_vel"],
            body_ang_vel=kin["ang_vel"],
            foot_target=ev["next_foot_target"][np.arange(n), next_side],
            foot_contact=kin["contact"].astype(float),
            target_velocity=s.target_velocity(),
            phases=np.stack([s.phase, s.clock, s.phase + s.rate() * s.dt_control], axis=1),
            pathology=self._pathology_obs(),
            passive_torque=bounds["passive"],
            torque_min=bounds["min"],
            torque_max=bounds["max"],
            exo_history=s.exo.history() if s.exo is not None else np.zeros((n, 2, self.layout.exo_lags)),
            mirrored=mirrored,
        )

    def _reward_inputs(self, kin: dict, ev: dict, heading: np.ndarray, out: dict) -> dict:
        """The reward contract, keyed by the constants of exoplore/rewards/keys.py."""
        s, n = self.sim, self.num_envs
        head_angle, head_rel_acc, head_ang_acc = self._head_motion(kin, heading)
        stance = s.expected_stance(np.mod(s.phase, 1.0))
        q_ref = s.reference.pose(s.phase)
        zeros = np.zeros(n)
        return {
            keys.FOOT_POS: ev["foot_pos"],
            keys.FOOT_TARGET: ev["foot_target"],
            keys.STEP_ERROR: ev["step_error"],
            keys.TARGET_STRIDE: 2.0 * s.step_length(),
            keys.CONTACT_MISMATCH: (kin["contact"] != stance).any(1),
            keys.FORWARD_VELOCITY: ev["forward_velocity"],
            keys.LATERAL_VELOCITY: ev["lateral_velocity"],
            keys.TARGET_VELOCITY: s.target_velocity(),
            keys.HEAD_ANGLE: head_angle,
            keys.HEAD_REL_ACC: head_rel_acc,
            keys.HEAD_ANG_ACC: head_ang_acc,
            keys.CYCLE_COMPLETE: ev["cycle_complete"],
            keys.BODY_ANGLE: self._sway_angles(kin["rot"], heading),
            keys.BODY_ANGLE_REF: np.zeros((n, 3)),
            keys.ARM_Q: kin["pd_q"][:, s.arm_pd],
            keys.ARM_Q_REF: q_ref[:, s.arm_pd],
            keys.MEE_RATE: out.get("mee_rate", zeros),
            keys.EXO_POWER: out.get("exo_power", np.zeros((n, 2))),
            keys.KAPPA: s.value["kappa"] if s.exo_on else zeros,
        }

    def _head_motion(self, kin: dict, heading: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Head angle, head-minus-pelvis linear acceleration in the heading frame (lateral,
        vertical, forward) and the head's angular acceleration magnitude; the accelerations are
        the velocity changes over the control step."""
        head_rot = kin["rot"][:, HEAD]
        head_angle = np.arccos(np.clip((np.trace(head_rot, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0))
        vel = self._velocities(kin)
        acc = (vel - self._prev_vel) / self.sim.dt_control
        self._prev_vel = vel
        rel = acc[:, 0] - acc[:, 2]  # head minus pelvis, world frame
        hx, hy = heading[:, 0], heading[:, 1]
        lateral, forward = hx * rel[:, 1] - hy * rel[:, 0], hx * rel[:, 0] + hy * rel[:, 1]
        return head_angle, np.stack([lateral, rel[:, 2], forward], 1), np.linalg.norm(acc[:, 1], axis=1)

    @staticmethod
    def _sway_angles(rot: np.ndarray, heading: np.ndarray) -> np.ndarray:
        """(N, 3) in keys.SWAY_BODIES order: pelvis and torso roll, and the yaw of the foot
        turned furthest from the heading."""
        pelvis_roll = np.arctan2(rot[:, PELVIS, 2, 1], rot[:, PELVIS, 2, 2])
        torso_roll = np.arctan2(rot[:, TORSO, 2, 1], rot[:, TORSO, 2, 2])
        yaw = np.arctan2(heading[:, 1], heading[:, 0])
        foot_yaw = _wrap(
            np.stack([np.arctan2(rot[:, f, 1, 0], rot[:, f, 0, 0]) for f in FEET], 1) - yaw[:, None]
        )
        foot_yaw = np.take_along_axis(foot_yaw, np.abs(foot_yaw).argmax(1)[:, None], 1)[:, 0]
        return np.stack([pelvis_roll, torso_roll, foot_yaw], 1)

    def _extra_info(self, kin: dict, ev: dict, mirrored: np.ndarray, out: dict) -> dict[str, np.ndarray]:
        """The info keys beyond the reward contract (EXTRA_INFO, exoplore/envs/specs.py)."""
        s, value = self.sim, self.sim.value
        root_pos = kin["pos"][:, 0]
        return {
            "step_length": ev["step_length"],
            "cycle_count": ev["cycle_count"],
            "heel_strike": ev["heel_strike"],
            "foot_contact": kin["contact"],
            "exo_torque": s.exo_torque,
            "delay": value["delay"],
            "stride_ratio": value["stride_ratio"],
            "cadence_ratio": value["cadence_ratio"],
            "severity": value["severity"],
            "phase0": value["phase0"],
            "phase": s.phase,
            "mirrored": mirrored,
            "time": s.time,
            "pelvis_pos": root_pos,
            "com_pos": kin["com"],
            "grf": kin["grf"],
            "joint_angles": kin["pd_q"],
            "activations": s.last_activation,
            "fall": root_pos[:, 2] < self.fall_height,
            "unstable": out.get("unstable", np.zeros(self.num_envs, bool)),
            "root_assist": s.root_assist_level(),
        }

    def _as_tensordict(self, obs: np.ndarray, info: dict[str, np.ndarray]) -> TensorDict:
        """Observation and info as tensors (info in its spec's dtypes), non-finite values zeroed."""
        n, spec = self.num_envs, self.observation_spec["info"]
        info_td = TensorDict({k: _info_tensor(v, spec[k].dtype) for k, v in info.items()}, batch_size=[n])
        obs_t = torch.as_tensor(finite(obs))  # obs: this step's own array
        return TensorDict({"observation": obs_t, "info": info_td}, batch_size=[n])

    @staticmethod
    def _velocities(kin: dict) -> np.ndarray:
        """(N, 3, 3): head linear, head angular and pelvis linear velocity (world)."""
        return np.stack([kin["lin_vel"][:, HEAD], kin["ang_vel"][:, HEAD], kin["lin_vel"][:, PELVIS]], 1)

    def _pathology_obs(self) -> np.ndarray:
        p = self.sim.pathology
        if p is None:
            return np.zeros((self.num_envs, 5))
        return pathology_features(p.preset.name, p.preset.kind, self.sim.value["severity"])

    def _mcn_td(self, out: dict | None) -> TensorDict:
        n, nl, nm = self.num_envs, len(self.sim.leg_dofs), len(self.sim.muscles)
        if out is None:
            return TensorDict(
                {"A": torch.zeros(n, nl, nm), "b": torch.zeros(n, nl), "tau_mcn": torch.zeros(n, nl)},
                batch_size=[n],
            )
        return TensorDict(
            {k: torch.as_tensor(out[k], dtype=torch.float32) for k in ("A", "b", "tau_mcn")}, batch_size=[n]
        )

    # ------------------------------------------------------------------ EnvBase
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        n = self.num_envs
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(n).cpu().numpy().astype(bool)
        if mask is None or self._last_td is None:
            mask = np.ones(n, bool)
        ids = np.flatnonzero(mask)
        self.sim.reset(ids)
        td, _ = self._observe(None, ids)
        td.set("mcn", self._mcn_td(None))
        td.set("reward_terms", TensorDict({k: torch.zeros(n) for k in self.term_names}, batch_size=[n]))
        if self._last_td is not None and not mask.all():
            keep = torch.as_tensor(~mask)
            td = td.clone()
            td[keep] = self._last_td[keep]
        false = torch.zeros(n, 1, dtype=torch.bool)
        td.update({"done": false, "terminated": false.clone(), "truncated": false.clone()})
        self._last_td = td.exclude("done", "terminated", "truncated")
        return td.to(self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        n = self.num_envs
        action = tensordict.get("action").detach().cpu().double().numpy()
        action = self.action_mirror.where(action, self._mirrored)  # policy frame -> world frame
        out = self.sim.control_step(action)
        td, failed = self._observe(out, None)
        reward, terms = self.reward_composer(td)
        reward = torch.nan_to_num(reward.float())
        td.set("mcn", self._mcn_td(out))
        td.set(
            "reward_terms",
            TensorDict({k: torch.nan_to_num(terms[k].float()) for k in self.term_names}, batch_size=[n]),
        )
        terminated = torch.as_tensor(failed).reshape(n, 1)
        truncated = torch.as_tensor(self.sim.time >= self.horizon_s - 1e-9).reshape(n, 1) & ~terminated
        td.update(
            {
                "reward": reward,
                "terminated": terminated,
                "truncated": truncated,
                "done": terminated | truncated,
            }
        )
        self._last_td = td.exclude("reward", "done", "terminated", "truncated")
        return td.to(self.device)

    def _set_seed(self, seed: int | None) -> int | None:
        seed = 0 if seed is None else int(seed)
        self.sim.rng = np.random.default_rng(seed + 1)
        self.sim.params.rng = np.random.default_rng(seed)
        params = self.sim.params
        for sampler, offset in ((params.severity_sampler, 0), (params.phase0_sampler, PHASE0_SEED_OFFSET)):
            if sampler is not None:
                sampler.generator.manual_seed(seed + offset)
        return seed
