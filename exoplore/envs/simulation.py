"""Numpy side of the gait env: N simulations, the 10-substep control loop, parameter sampling.

One control step (REFERENCE sec. 3, ARCHITECTURE "Data flow of one control step"):

1. phase: ``phase += phase_rate(cadence) * dt_c + dphi``, ``dphi = phase_scale * action[-1]``
   clipped at ``-phase_rate * dt_c`` so the phase never runs backwards (at most one control
   step of advance is cancelled); ``q_target = M_ref(phase) + action_scale * residual``, held
   over the control step;
2. ``sim_hz / control_hz`` substeps, each for all N at once: stable PD on every PD DoF with
   the passive joint forces and last substep's constraint forces as ``tau_ext``, so tau_PD is
   the whole torque the joint needs; exo controller (100 Hz inside);
   ``tau_MCN = tau_PD[legs] - tau_exo[hips]`` (what the muscles must add, passive force
   included); muscle map ``(A, b)`` at the state; one batched MCN call
   ``a = mcn(A, tau_MCN - b)`` (the passive muscle torque b counted once, here);
   ``ctrl = [a, tau_PD[upper body], tau_exo]``; the root assist's force (if any) in
   ``qfrc_applied``; physics step; metabolic rate and exo power accumulated (averaged over the
   substeps); one ``(A, b, tau_MCN)`` tuple per sim kept at a substep drawn uniformly per sim
   and step. With ``actuation="torque"`` (ideal joint torques, for diagnosis) the muscles stay
   at zero activation and ``tau_MCN - b`` is applied directly on the leg DoFs instead.

A sim whose state turns non-finite or that MuJoCo flags is fed neutral inputs (identity mass
matrix, zero errors and controls) for the rest of the step so that it cannot poison the
batched solve; the env terminates it.

Hot path (issue #4; same results as the reference computations, tested in tests/test_env.py):
stable PD from MuJoCo's sparse M (:meth:`StablePD.torque_csr`, equal to the dense LU to
rounding); the muscle map's dense A written into reused buffers (:meth:`dense_terms`,
bit-identical), float32 for the MCN; muscle parameters compared once per control step (they
change only at resets); one finiteness test over qpos and qvel.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import mujoco
import numpy as np

from exoplore.envs.mirror import other_side
from exoplore.mee.table import muscle_geometry
from exoplore.sim.balance import BalanceFeedback
from exoplore.sim.exo_controller import DelayedOutputFeedback
from exoplore.sim.model import foot_sensor_name
from exoplore.sim.muscles import MuscleAffineMap
from exoplore.sim.reference_gait import ReferenceGait, phase_rate, step_length, target_speed
from exoplore.sim.stable_pd import StablePD

PARAM_NAMES = ("stride", "cadence", "kappa", "delay", "severity", "phase0")
CONTACT_FORCE = 20.0  # N: vertical foot force above which a foot is in contact
ACTION_CLIP = 10.0  # raw action range accepted (the action spec bounds)
ACTUATIONS = ("muscles", "torque")  # torque: ideal joint torques on the legs (diagnosis)
TASKS = ("walk", "stand")  # stand: hold the standing pose at speed 0 (a check of the learning machinery)
# Fraction of the gait cycle a foot is in stance, from its own heel strike (phase-based
# contact expectation for the step reward's mismatch factor; normative walking ~0.6).
STANCE_FRACTION = 0.6
FOOT_BODIES = (("calcn_r", "toes_r"), ("calcn_l", "toes_l"))
# human bodies of the observation, pelvis first; exo bodies are welded and left out
OBS_BODIES = (
    "pelvis",
    "femur_r",
    "tibia_r",
    "patella_r",
    "talus_r",
    "calcn_r",
    "toes_r",
    "femur_l",
    "tibia_l",
    "patella_l",
    "talus_l",
    "calcn_l",
    "toes_l",
    "torso",
    "head",
    "humerus_r",
    "forearm_r",
    "humerus_l",
    "forearm_l",
)


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions (w, x, y, z) -> (..., 3, 3) rotation matrices."""
    w, x, y, z = (q[..., i] for i in range(4))
    out = np.empty((*q.shape[:-1], 3, 3))
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - w * z)
    out[..., 0, 2] = 2 * (x * z + w * y)
    out[..., 1, 0] = 2 * (x * y + w * z)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - w * x)
    out[..., 2, 0] = 2 * (x * z - w * y)
    out[..., 2, 1] = 2 * (y * z + w * x)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def _as_slice(idx) -> slice | np.ndarray:
    """A contiguous ascending index array as the equivalent slice (a view, no gather)."""
    idx = np.asarray(idx, dtype=np.int64)
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + idx.size)
    return idx


def _finite(x: np.ndarray) -> np.ndarray:
    """``np.nan_to_num(x)`` for an array of this step's own: one finiteness pass, and the
    five-pass replacement only where something is not finite."""
    return x if np.isfinite(x).all() else np.nan_to_num(x)


@dataclass
class ParamRanges:
    """Per-episode parameter ranges: gait ratios (env group) and exo parameters (exo group)."""

    stride: tuple[float, float]
    cadence: tuple[float, float]
    kappa: tuple[float, float]  # Nm
    delay: tuple[float, float]  # s


class ParamSampler:
    """Per-episode parameters of N sims.

    Gait ratios: ``mean + spread * (u - 1/2) * (high - low)``, u ~ U[0, 1): spread 0 = the
    range's mean, 1 = uniform over the range (the authors' curriculum widens it over PPO
    iterations 500-2000). Exo gain and delay: uniform over their ranges (0 without the exo).
    Severity: the pathology's sampler. Initial phase: ``phase0_sampler`` (adaptive over phase
    bins) or uniform in [0, 1).
    Values fixed with :meth:`fix` override the draw for their sims until :meth:`unfix`.
    """

    def __init__(self, num_sims: int, ranges: ParamRanges, severity_sampler=None, seed: int = 0,
                 phase0_sampler=None) -> None:
        self.n, self.ranges = int(num_sims), ranges
        self.severity_sampler, self.phase0_sampler = severity_sampler, phase0_sampler
        self.rng = np.random.default_rng(seed)
        self.spread = 1.0
        self.fixed = {k: np.full(self.n, np.nan) for k in PARAM_NAMES}

    def set_spread(self, frac: float) -> None:
        if not (np.isfinite(frac) and 0.0 <= frac <= 1.0):
            raise ValueError(f"gait-parameter spread {frac!r} is not allowed; allowed: [0, 1]")
        self.spread = float(frac)

    def fix(self, ids: np.ndarray, **values) -> None:
        unknown = sorted(set(values) - set(PARAM_NAMES))
        if unknown:
            raise ValueError(f"unknown parameters {unknown}; allowed: {', '.join(PARAM_NAMES)}")
        for key, value in values.items():
            if value is not None:
                self.fixed[key][ids] = np.broadcast_to(np.asarray(value, dtype=float), ids.shape)

    def unfix(self, ids: np.ndarray | None = None) -> None:
        for arr in self.fixed.values():
            arr[slice(None) if ids is None else ids] = np.nan

    def sample(self, ids: np.ndarray) -> dict[str, np.ndarray]:
        k = len(ids)
        r = self.ranges

        def gait(lo_hi):
            lo, hi = lo_hi
            return 0.5 * (lo + hi) + self.spread * (self.rng.random(k) - 0.5) * (hi - lo)

        out = {
            "stride": gait(r.stride),
            "cadence": gait(r.cadence),
            "kappa": self.rng.uniform(*r.kappa, size=k),
            "delay": self.rng.uniform(*r.delay, size=k),
            "severity": (
                np.zeros(k)
                if self.severity_sampler is None
                else self.severity_sampler.sample(k).numpy().astype(float)
            ),
            "phase0": (
                self.rng.random(k)
                if self.phase0_sampler is None
                else np.mod(self.phase0_sampler.sample(k).numpy(), 1.0)
            ),
        }
        for key, value in out.items():
            fixed = self.fixed[key][ids]
            out[key] = np.where(np.isfinite(fixed), fixed, value)
        return out


class StandingReference:
    """The ``ReferenceGait`` interface for ``task=stand``: the standing pose at every phase."""

    def __init__(self, pose: np.ndarray) -> None:
        self._pose = np.asarray(pose, dtype=float)

    def pose(self, phase: np.ndarray) -> np.ndarray:
        return np.broadcast_to(self._pose, (*np.atleast_1d(phase).shape, self._pose.size)).copy()

    def velocity(self, phase: np.ndarray, phase_rate) -> np.ndarray:
        return np.zeros((*np.atleast_1d(phase).shape, self._pose.size))


class GaitSimulation:
    """N simulations of a :class:`~exoplore.sim.model.HumanModel` driven by the control loop.

    ``activation_fn(A (N, L, M), tau_active (N, L)) -> a (N, M)`` is the MCN (numpy in/out; A
    is float32, the MCN's precision, in a buffer reused every substep: copy what you keep);
    ``mee_fn(state) -> rate (N,)`` the metabolic model on the muscle-state dict of
    :mod:`exoplore.mee.base` (numpy arrays; only ``mee_keys`` are filled).
    """

    def __init__(
        self,
        human,
        backend,
        *,
        sim_hz: int,
        control_hz: int,
        action_scale: float,
        phase_scale: float,
        ranges: ParamRanges,
        exo_cfg=None,
        pathology=None,
        activation_fn: Callable[[np.ndarray, np.ndarray], np.ndarray],
        mee_fn: Callable[[Mapping[str, np.ndarray]], np.ndarray] | None = None,
        mee_keys: tuple[str, ...] = ("activation",),
        assist=None,
        actuation: str = "muscles",
        task: str = "walk",
        balance=None,
        phase0_sampler=None,
        seed: int = 0,
    ) -> None:
        m = human.model
        if abs(m.opt.timestep * sim_hz - 1.0) > 1e-9:
            raise ValueError(f"env.sim_hz={sim_hz} does not match the model timestep {m.opt.timestep} s")
        self.human, self.backend, self.model = human, backend, m
        self.n = backend.nsim
        self.dt = 1.0 / sim_hz
        self.substeps = sim_hz // control_hz
        self.dt_control = self.substeps * self.dt
        self.action_scale, self.phase_scale = float(action_scale), float(phase_scale)
        self.activation_fn, self.mee_fn, self.mee_keys = activation_fn, mee_fn, tuple(mee_keys)
        self.rng = np.random.default_rng(seed + 1)
        if actuation not in ACTUATIONS:
            raise ValueError(f"env.actuation={actuation!r} is not allowed; allowed: {', '.join(ACTUATIONS)}")
        self.actuation = actuation
        if task not in TASKS:
            raise ValueError(f"env.task={task!r} is not allowed; allowed: {', '.join(TASKS)}")
        self.task = task
        self.assist = assist
        self.pathology = pathology
        self.params = ParamSampler(self.n, ranges, None if pathology is None else pathology.sampler, seed,
                                   phase0_sampler)

        # index tables
        self.pd_dofs, self.pd_qpos = np.asarray(human.pd_dofs), np.asarray(human.pd_qpos)
        self.pd_names = tuple(human.pd_names)
        self.n_pd = len(self.pd_dofs)
        self.leg_dofs = human.indep_dofs[human.leg_rows]
        self.upper_dofs = human.indep_dofs[human.upper_rows]
        self.leg_names = tuple(human.indep_names[r] for r in human.leg_rows)
        self.hip_dofs = np.asarray(human.hip_flexion_dofs)
        self.hip_qpos = human.dof_qposadr[self.hip_dofs]
        self.hip_leg_rows = np.array([self.leg_names.index(n) for n in ("hip_flexion_r", "hip_flexion_l")])
        self.muscles, self.upper_act, self.exo_act = (
            human.muscle_actuators,
            human.upper_actuators,
            human.exo_actuators,
        )
        self.exo_on = len(self.exo_act) == 2
        self.arm_names = tuple(n for n in human.upper_joint_names if n.startswith(("arm_", "elbow_")))
        self.arm_pd = np.array([self.pd_names.index(n) for n in self.arm_names])
        self.body_ids = np.array([m.body(b).id for b in OBS_BODIES])
        self.body_perm = np.array([OBS_BODIES.index(other_side(b)) for b in OBS_BODIES])
        self.foot_ids = np.array([[m.body(b).id for b in side] for side in FOOT_BODIES])  # (2, 2)
        # sensordata columns of the foot contact sensors: (2 sides, 2 bodies, 3 force components)
        adr = {b: m.sensor_adr[m.sensor(foot_sensor_name(b)).id] for side in FOOT_BODIES for b in side}
        self.grf_cols = np.array([[adr[b] + np.arange(3) for b in side] for side in FOOT_BODIES])
        self.heel_ids = self.foot_ids[:, 0]
        self.id = {b: m.body(b).id for b in ("pelvis", "torso", "head")}
        self.root_body = int(m.body_rootid[self.id["pelvis"]])
        self.actuator_names = tuple(m.actuator(i).name for i in range(m.nu))

        # controllers
        kp, kv = human.pd_gains()
        self.spd = StablePD(kp, kv, self.dt)
        self.muscle_map = MuscleAffineMap(human, rows=human.leg_rows)
        self.related_rows = self.muscle_map.related_rows
        self.reference = (ReferenceGait(self.pd_names) if task == "walk" else
                          StandingReference(human.standing_qpos[self.pd_qpos]))
        self.exo = None
        if self.exo_on:
            self.exo = DelayedOutputFeedback(
                self.n,
                sim_hz=sim_hz,
                exo_hz=exo_cfg.control_hz,
                alpha=exo_cfg.filter_alpha,
                signal=exo_cfg.signal,
                max_delay_s=max(ranges.delay[1], 1e-9),
            )
        self.base_gainprm = m.actuator_gainprm.copy()
        self.base_biasprm = m.actuator_biasprm.copy()
        try:  # last substep's constraint forces (contacts, knee couplings) are a known tau_ext
            backend.field("qfrc_constraint")
            self._has_constraint = True
        except KeyError:
            self._has_constraint = False

        # standing pose: rest orientations of the observed bodies, step width
        data = mujoco.MjData(m)
        data.qpos[:] = human.standing_qpos
        mujoco.mj_kinematics(m, data)
        self.rest_rot = quat_to_mat(data.xquat[self.body_ids])  # (B, 3, 3)
        self.rest_rot_t = np.transpose(self.rest_rot, (0, 2, 1))
        self.step_width = float(abs(data.xpos[self.heel_ids[1], 1] - data.xpos[self.heel_ids[0], 1]))
        # balance prior (opt-in departure from the paper): BalanceGains -> feedback on the targets
        self.balance = (None if balance is None else
                        BalanceFeedback(self.pd_names, balance, self.step_width / 2))

        # per-sim state
        n = self.n
        self.phase = np.zeros(n)  # continuous gait phase (cycles), never decreases
        self.clock = np.zeros(n)  # phase without PoseNet's increments
        self.time = np.zeros(n)
        self.value = {k: np.zeros(n) for k in PARAM_NAMES}
        self.q_target = np.zeros((n, self.n_pd))
        self._err = np.zeros((n, m.nv))
        self._tau_ext = np.zeros((n, m.nv))
        # dense A buffers, written by dense_terms only: float32 for the MCN (no conversion of
        # 70k entries per substep), float64 for the observation's torque bounds
        self._A_mcn = np.zeros((n, len(self.leg_dofs), len(self.muscles)), dtype=np.float32)
        self._A_bounds = np.zeros((n, len(self.leg_dofs), len(self.muscles)))
        self._pd_q = np.zeros((n, self.n_pd))
        self._pd_v = np.zeros((n, self.n_pd))
        self._muscle_cols = _as_slice(self.muscles)
        self._upper_cols = _as_slice(self.upper_act)
        self._exo_cols = _as_slice(self.exo_act)
        self._upper_dof_cols = _as_slice(self.upper_dofs)
        self._ctrl = np.zeros((n, m.nu))
        self.last_activation = np.zeros((n, len(self.muscles)))
        self.exo_torque = np.zeros((n, 2))
        self.lt = np.zeros((n, len(self.muscles)))
        self._applied_dirty = False
        self._prev_com = np.zeros((n, 3))

    # ------------------------------------------------------------------ parameters
    def rate(self) -> np.ndarray:
        return phase_rate(self.value["cadence"])

    def target_velocity(self) -> np.ndarray:
        if self.task == "stand":
            return np.zeros(self.n)
        return target_speed(self.value["stride"], self.value["cadence"])

    def expected_stance(self, cycle_phase: np.ndarray) -> np.ndarray:
        """(N, 2) bool: which feet (R, L) the task expects on the ground at this phase in [0, 1)."""
        if self.task == "stand":
            return np.ones((len(cycle_phase), 2), bool)
        return np.stack([cycle_phase < STANCE_FRACTION, np.mod(cycle_phase + 0.5, 1.0) < STANCE_FRACTION], 1)

    def step_length(self) -> np.ndarray:
        return step_length(self.value["stride"])

    def _apply_params(self, ids: np.ndarray, p: Mapping[str, np.ndarray]) -> None:
        for key in PARAM_NAMES:
            self.value[key][ids] = p[key]
        if self.pathology is not None and self.pathology.preset.kind != "none":
            g, b = self.pathology.preset.apply(
                self.base_gainprm, self.base_biasprm, self.actuator_names, p["severity"]
            )
            self.backend.gainprm[ids] = g
            self.backend.biasprm[ids] = b
        _, lt = muscle_geometry(
            self.backend.gainprm[ids][:, self.muscles], self.model.actuator_lengthrange[self.muscles]
        )
        self.lt[ids] = lt

    # ------------------------------------------------------------------ reset
    def reset(self, ids: np.ndarray) -> None:
        """Restart sims ``ids`` with freshly sampled (or fixed) parameters on the reference
        pose at their initial phase, with the reference joint velocities and the target
        forward speed, feet on the floor."""
        ids = np.asarray(ids, dtype=np.int64)
        if not ids.size:
            return
        p = self.params.sample(ids)
        self._apply_params(ids, p)
        phase0 = p["phase0"]
        rate = phase_rate(p["cadence"])
        k = len(ids)
        qpos = np.repeat(self.human.standing_qpos[None], k, axis=0)
        qpos[:, self.pd_qpos] = self.reference.pose(phase0)
        qpos = self.human.place_on_floor(qpos, stance=self.expected_stance(np.mod(phase0, 1.0)))
        qvel = np.zeros((k, self.model.nv))
        qvel[:, self.pd_dofs] = self.reference.velocity(phase0, rate)
        coupling = self.human.coupling
        qvel[:, coupling.dep_dofs] = coupling.derivative(qpos) * qvel[:, coupling.knee_dofs]
        qvel[:, 0] = self.target_velocity()[ids]
        self.backend.reset(ids, qpos, qvel)
        # COM a control step back at the start speed: the balance prior's first velocity is right
        self._prev_com[ids] = self.backend.field("subtree_com")[ids, self.root_body]
        self._prev_com[ids, 0] -= qvel[:, 0] * self.dt_control
        if self.assist is not None:
            self.assist.reset(ids, qpos, qvel[:, 0])
        self.phase[ids] = phase0
        self.clock[ids] = phase0
        self.time[ids] = 0.0
        self.q_target[ids] = self.reference.pose(phase0)
        self.last_activation[ids] = 0.0
        if self.exo is not None:
            self.exo.reset(ids, qpos[:, self.hip_qpos], kappa=p["kappa"], delay_s=p["delay"])
            self.exo_torque[ids] = self.exo.torque[ids]

    # ------------------------------------------------------------------ control step
    def control_step(self, action: np.ndarray) -> dict[str, np.ndarray]:
        """Advance every sim one control step under ``action`` (N, n_pd + 1) (world frame,
        unscaled). Returns the step's averages and the kept MCN tuple."""
        n, b = self.n, self.backend
        if action.shape != (n, self.n_pd + 1):
            raise ValueError(f"action has shape {action.shape}; expected {(n, self.n_pd + 1)}")
        action = np.clip(np.nan_to_num(action), -ACTION_CLIP, ACTION_CLIP)
        base = self.rate() * self.dt_control
        dphi = np.maximum(action[:, -1] * self.phase_scale, -base)
        self.phase += base + dphi
        self.clock += base
        self.q_target = self.reference.pose(self.phase) + self.action_scale * action[:, : self.n_pd]
        if self.balance is not None:
            self.q_target += self._balance_offsets()

        keep = self.rng.integers(0, self.substeps, n)
        kept_ids = [np.flatnonzero(keep == k) for k in range(self.substeps)]
        kept_A = np.zeros((n, len(self.leg_dofs), len(self.muscles)))
        kept_A_flat, dense_pos = kept_A.reshape(n, -1), self.muscle_map.dense_pos
        kept_b = np.zeros((n, len(self.leg_dofs)))
        kept_tau = np.zeros((n, len(self.leg_dofs)))
        mee = np.zeros(n)
        power = np.zeros((n, 2))
        unstable = b.unstable.copy()
        err, tau_ext, ctrl = self._err, self._tau_ext, self._ctrl
        pd_q, pd_v = self._pd_q, self._pd_v
        # muscle parameters change only at resets: compare them once per control step
        curves = self.muscle_map.curves(b.gainprm, b.biasprm)
        qpos, qvel = b.qpos, b.qvel  # live views of the state
        applied = b.qfrc_applied
        assisting = self.assist is not None and self.assist.active
        if not assisting and self.actuation != "torque" and self._applied_dirty:
            applied[:] = 0.0  # the assist just switched off: drop its last force
        self._applied_dirty = assisting or self.actuation == "torque"
        for k in range(self.substeps):
            bad = unstable | ~b.finite()
            any_bad = bad.any()
            # err[pd] = q + dt qd - q_target, in place
            np.take(qpos, self.pd_qpos, axis=1, out=pd_q)
            np.take(qvel, self.pd_dofs, axis=1, out=pd_v)
            pd_v *= self.dt
            pd_q += pd_v
            pd_q -= self.q_target
            err[:, self.pd_dofs] = pd_q
            terms = self.muscle_map.dense_terms(
                qpos, b.actuator_moment, b.actuator_length, b.actuator_velocity, curves, self._A_mcn
            )
            b_mus = terms.b
            if self.exo is not None:
                tau_exo = self.exo.step(qpos[:, self.hip_qpos])
            else:
                tau_exo = np.zeros((n, 2))
            # known forces: passive joint forces (the muscles' passive b is not among them: the
            # muscle path below accounts for it) and last substep's constraint forces
            np.copyto(tau_ext, b.field("qfrc_passive"))
            if self._has_constraint:
                tau_ext += b.field("qfrc_constraint")
            bias, vel = b.qfrc_bias, qvel
            if any_bad:  # identity M, zero inputs: no NaN reaches the solve
                bias, vel = bias.copy(), qvel.copy()
                for arr in (bias, vel, err, tau_ext):
                    arr[bad] = 0.0
            tau = self.spd.torque_csr(self.model, b.mass_matrix_csr(), bias, vel, err, tau_ext,
                                      identity=bad if any_bad else None)
            tau_mcn = tau[:, self.leg_dofs]
            tau_mcn[:, self.hip_leg_rows] -= tau_exo
            if self.actuation == "torque":
                a = np.zeros((n, len(self.muscles)))
                applied[:, self.leg_dofs] = np.where(bad[:, None], 0.0, tau_mcn - b_mus)
            else:
                a = self.activation_fn(terms.A, tau_mcn - b_mus)
            if any_bad:
                a = np.where(bad[:, None], 0.0, np.nan_to_num(a))
                tau = np.where(bad[:, None], 0.0, tau)
            if assisting:
                push = self.assist.force(qpos, qvel, self.time + k * self.dt)
                applied[:, :6] = np.where(bad[:, None], 0.0, push)
            ctrl[:, self._muscle_cols] = a
            ctrl[:, self._upper_cols] = tau[:, self._upper_dof_cols]
            if self.exo_on:
                ctrl[:, self._exo_cols] = tau_exo
                power += self.exo.power(qvel[:, self.hip_dofs])
            if self.mee_fn is not None:
                mee += self.mee_fn(self._muscle_state(a, terms.gain, terms.bias))
            ids = kept_ids[k]
            if ids.size:  # the float64 A of the kept sims, from its nonzero entries
                kept_A_flat[ids[:, None], dense_pos] = terms.slots[ids]
                kept_b[ids], kept_tau[ids] = b_mus[ids], tau_mcn[ids]
            unstable |= b.step(ctrl)
        self.time += self.dt_control
        self.last_activation = ctrl[:, self.muscles].copy()
        self.exo_torque = tau_exo.copy()
        bad = unstable | ~b.finite()
        return {
            "mee_rate": np.nan_to_num(mee / self.substeps),
            "exo_power": np.nan_to_num(power / self.substeps),
            "A": _finite(kept_A),
            "b": _finite(kept_b),
            "tau_mcn": _finite(kept_tau),
            "unstable": bad,
        }

    def _muscle_state(self, a: np.ndarray, gain: np.ndarray, bias: np.ndarray) -> dict[str, np.ndarray]:
        """Muscle-state dict of :mod:`exoplore.mee.base` (only the keys the model reads)."""
        out = {}
        for key in self.mee_keys:
            if key in ("activation", "excitation"):
                out[key] = a
            elif key == "fiber_length":
                out[key] = self.backend.actuator_length[:, self.muscles] - self.lt
            elif key == "fiber_velocity":
                out[key] = self.backend.actuator_velocity[:, self.muscles]
            elif key == "active_force":
                out[key] = -gain * a
            elif key == "passive_force":
                out[key] = -bias
            else:
                raise KeyError(f"metabolic model needs muscle state {key!r}, which the env does not provide")
        return out

    def _balance_offsets(self) -> np.ndarray:
        """The balance prior's target offsets from this control step's COM state."""
        b = self.backend
        com = np.nan_to_num(b.field("subtree_com")[:, self.root_body])
        vel = (com - self._prev_com) / self.dt_control
        self._prev_com = com.copy()
        heels = np.nan_to_num(b.xpos[:, self.heel_ids])
        quat = np.nan_to_num(b.xquat[:, self.id["pelvis"]])
        rot = quat_to_mat(quat) @ self.rest_rot_t[0]
        return self.balance.offsets(self.phase, com, vel, heels, rot, self.target_velocity())

    def root_assist_level(self) -> np.ndarray:
        """(N,) current root-assist strength (0 without assistance)."""
        if self.assist is None or not self.assist.active:
            return np.zeros(self.n)
        return self.assist.strength(self.time)

    # ------------------------------------------------------------------ state read-out
    def muscle_bounds(self) -> dict[str, np.ndarray]:
        """Passive torque b and the torque bounds b + sum(min(A, 0)), b + sum(max(A, 0)) per leg
        DoF (N, L) at the current state."""
        b = self.backend
        curves = self.muscle_map.curves(b.gainprm, b.biasprm)
        A, bb, *_ = self.muscle_map.dense_terms(
            b.qpos, b.actuator_moment, b.actuator_length, b.actuator_velocity, curves, self._A_bounds
        )
        A, bb = _finite(A), np.nan_to_num(bb)  # A: the buffer itself when finite (read only here)
        return {"passive": bb, "min": bb + np.minimum(A, 0.0).sum(-1), "max": bb + np.maximum(A, 0.0).sum(-1)}

    def kinematics(self) -> dict[str, np.ndarray]:
        """World-frame body states of the observed bodies and foot contacts (all finite)."""
        b = self.backend
        ids = self.body_ids
        # gather first, then make finite: the same values as nan_to_num of the whole field
        pos = np.nan_to_num(b.xpos[:, ids])
        cvel = np.nan_to_num(b.field("cvel")[:, ids])
        com = np.nan_to_num(b.field("subtree_com")[:, self.root_body])
        w = cvel[..., :3]
        lin = cvel[..., 3:] + np.cross(w, pos - com[:, None])
        quat_raw = b.xquat[:, ids]
        quat = np.nan_to_num(quat_raw)
        quat[~np.isfinite(quat_raw).all(-1)] = (1.0, 0.0, 0.0, 0.0)
        rot = np.einsum("nbij,bjk->nbik", quat_to_mat(quat), self.rest_rot_t)
        # net floor contact force of each foot's bodies from the contact sensors (N, 2, 3)
        grf = -np.nan_to_num(b.field("sensordata")[:, self.grf_cols]).sum(2)
        fz = grf[..., 2]
        return {
            "pos": pos,
            "rot": rot,
            "lin_vel": lin,
            "ang_vel": w,
            "com": com,
            "contact": fz > CONTACT_FORCE,
            "grf": grf,
            "heel": np.nan_to_num(b.xpos[:, self.heel_ids]),
            "pd_q": np.nan_to_num(b.qpos[:, self.pd_qpos]),
        }
