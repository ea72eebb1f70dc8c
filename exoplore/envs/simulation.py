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

# OBS_BODIES, ParamRanges, ParamSampler: also imported from here (the env, factory and tests)
from exoplore.envs.indices import OBS_BODIES, SimIndices  # noqa: F401
from exoplore.envs.params import PARAM_NAMES, ParamRanges, ParamSampler  # noqa: F401
from exoplore.sim.balance import BalanceFeedback
from exoplore.sim.exo_controller import DelayedOutputFeedback
from exoplore.sim.muscle_geometry import muscle_geometry
from exoplore.sim.muscles import MuscleAffineMap
from exoplore.sim.reference_gait import ReferenceGait, phase_rate, step_length, target_speed
from exoplore.sim.stable_pd import StablePD
from exoplore.sim.standing import StandingReference, quiet_standing_qpos

CONTACT_FORCE = 20.0  # N: vertical foot force above which a foot is in contact
ACTION_CLIP = 10.0  # raw action range accepted (the action spec bounds)
ACTUATIONS = ("muscles", "torque")  # torque: ideal joint torques on the legs (diagnosis)
TASKS = ("walk", "stand")  # stand: hold the standing pose at speed 0 (a check of the learning machinery)
# Fraction of the gait cycle a foot is in stance, from its own heel strike (phase-based
# contact expectation for the step reward's mismatch factor; normative walking ~0.6).
STANCE_FRACTION = 0.6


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


def _finite(x: np.ndarray) -> np.ndarray:
    """``np.nan_to_num(x)`` for an array of this step's own: one finiteness pass, and the
    five-pass replacement only where something is not finite."""
    return x if np.isfinite(x).all() else np.nan_to_num(x)


# Readers of the muscle-state keys of exoplore.mee.base: (sim, a, gain, bias) -> (N, M) array.
MUSCLE_STATE = {
    "activation": lambda sim, a, gain, bias: a,
    "excitation": lambda sim, a, gain, bias: a,  # no activation dynamics: u = a
    "fiber_length": lambda sim, a, gain, bias: sim.backend.actuator_length[:, sim.idx.muscles] - sim.lt,
    "fiber_velocity": lambda sim, a, gain, bias: sim.backend.actuator_velocity[:, sim.idx.muscles],
    "active_force": lambda sim, a, gain, bias: -gain * a,
    "passive_force": lambda sim, a, gain, bias: -bias,
}


def _index_table(name: str) -> property:
    """A read-only sim attribute for ``sim.idx.<name>`` (the env, runner and tests read them)."""
    return property(lambda self: getattr(self.idx, name), doc=f"``idx.{name}`` (:class:`SimIndices`)")


@dataclass
class _ControlStep:
    """One control step's fixed inputs and what it gathers over its substeps."""

    qpos: np.ndarray  # live views of the state
    qvel: np.ndarray
    applied: np.ndarray
    curves: object  # the muscle curves of this step's muscle parameters
    assisting: bool
    unstable: np.ndarray  # (N,) bool, grows over the substeps
    kept_ids: list[np.ndarray]  # [k]: the sims whose MCN tuple is kept at substep k
    kept_A: np.ndarray  # (N, L, M)
    kept_b: np.ndarray  # (N, L)
    kept_tau: np.ndarray  # (N, L)
    mee: np.ndarray  # (N,) metabolic rate summed over the substeps
    power: np.ndarray  # (N, 2) exo power summed over the substeps

    def keep(self, k: int, terms, tau_mcn: np.ndarray, dense_pos: np.ndarray) -> None:
        """Keep the (A, b, tau_MCN) tuple of the sims drawn for substep ``k``."""
        ids = self.kept_ids[k]
        if ids.size:  # the float64 A of the kept sims, from its nonzero entries (a flat view)
            self.kept_A.reshape(len(self.kept_A), -1)[ids[:, None], dense_pos] = terms.slots[ids]
            self.kept_b[ids], self.kept_tau[ids] = terms.b[ids], tau_mcn[ids]

    def outputs(self, substeps: int, unstable: np.ndarray) -> dict[str, np.ndarray]:
        """:meth:`GaitSimulation.control_step`'s result: substep averages and the kept tuples."""
        return {
            "mee_rate": np.nan_to_num(self.mee / substeps),
            "exo_power": np.nan_to_num(self.power / substeps),
            "A": _finite(self.kept_A),
            "b": _finite(self.kept_b),
            "tau_mcn": _finite(self.kept_tau),
            "unstable": unstable,
        }


class GaitSimulation:
    """N simulations of a :class:`~exoplore.sim.model.HumanModel` driven by the control loop.

    ``activation_fn(A (N, L, M), tau_active (N, L)) -> a (N, M)`` is the MCN (numpy in/out; A
    is float32, the MCN's precision, in a buffer reused every substep: copy what you keep);
    ``mee_fn(state) -> rate (N,)`` the metabolic model on the muscle-state dict of
    :mod:`exoplore.mee.base` (numpy arrays; only ``mee_keys`` are filled). Both are given at
    construction or, by an env that owns the models, through :meth:`connect`.
    The index tables are in ``idx`` (:class:`~exoplore.envs.indices.SimIndices`).
    """

    # index tables read as sim attributes (the env, the rollout runner and tests use these)
    pd_dofs = _index_table("pd_dofs")
    pd_qpos = _index_table("pd_qpos")
    pd_names = _index_table("pd_names")
    n_pd = _index_table("n_pd")
    leg_dofs = _index_table("leg_dofs")
    leg_names = _index_table("leg_names")
    muscles = _index_table("muscles")
    arm_names = _index_table("arm_names")
    arm_pd = _index_table("arm_pd")
    body_perm = _index_table("body_perm")
    actuator_names = _index_table("actuator_names")
    exo_on = _index_table("exo_on")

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
        timestep = human.model.opt.timestep
        if abs(timestep * sim_hz - 1.0) > 1e-9:
            raise ValueError(f"env.sim_hz={sim_hz} does not match the model timestep {timestep} s")
        if actuation not in ACTUATIONS:
            raise ValueError(f"env.actuation={actuation!r} is not allowed; allowed: {', '.join(ACTUATIONS)}")
        if task not in TASKS:
            raise ValueError(f"env.task={task!r} is not allowed; allowed: {', '.join(TASKS)}")
        self.human, self.backend, self.model = human, backend, human.model
        self.n = backend.nsim
        self.dt = 1.0 / sim_hz
        self.substeps = sim_hz // control_hz
        self.dt_control = self.substeps * self.dt
        self.action_scale, self.phase_scale = float(action_scale), float(phase_scale)
        self.actuation, self.task = actuation, task
        self.assist, self.pathology = assist, pathology
        self.rng = np.random.default_rng(seed + 1)
        self.params = ParamSampler(
            self.n, ranges, None if pathology is None else pathology.sampler, seed, phase0_sampler
        )
        self.idx = SimIndices.from_human(human)
        self._build_controllers(sim_hz, exo_cfg, ranges)
        self._measure_standing_pose()
        # balance prior (opt-in departure from the paper): BalanceGains -> feedback on the targets
        self.balance = (
            None if balance is None else BalanceFeedback(self.pd_names, balance, self.step_width / 2)
        )
        self._allocate_state()
        self.connect(activation_fn, mee_fn, mee_keys)
        # the substep's actuation path, chosen once
        self._actuate = self._ideal_joint_torques if actuation == "torque" else self._muscle_activations

    def connect(
        self,
        activation_fn: Callable[[np.ndarray, np.ndarray], np.ndarray],
        mee_fn: Callable[[Mapping[str, np.ndarray]], np.ndarray] | None = None,
        mee_keys: tuple[str, ...] = ("activation",),
    ) -> None:
        """Set the MCN and the metabolic model (reading ``mee_keys``), resolving the muscle-state
        readers once here rather than per substep."""
        unknown = [key for key in mee_keys if key not in MUSCLE_STATE]
        if unknown and mee_fn is not None:
            raise KeyError(
                f"metabolic model needs muscle state {unknown[0]!r}, which the env does not "
                f"provide (it provides: {', '.join(MUSCLE_STATE)})"
            )
        self.activation_fn, self.mee_fn, self.mee_keys = activation_fn, mee_fn, tuple(mee_keys)
        self._state_readers = tuple((key, MUSCLE_STATE[key]) for key in self.mee_keys if key in MUSCLE_STATE)

    def _build_controllers(self, sim_hz: int, exo_cfg, ranges: ParamRanges) -> None:
        """Stable PD, muscle map, reference motion, exo controller, base muscle parameters."""
        human, m = self.human, self.model
        kp, kv = human.pd_gains()
        self.spd = StablePD(kp, kv, self.dt)
        self.muscle_map = MuscleAffineMap(human, rows=human.leg_rows)
        self.related_rows = self.muscle_map.related_rows
        # the pose every reset starts from (root, and the DoFs no reference drives)
        self.start_qpos = human.standing_qpos if self.task == "walk" else quiet_standing_qpos(human)
        self.reference = (
            ReferenceGait(self.pd_names)
            if self.task == "walk"
            else StandingReference(self.start_qpos[self.pd_qpos])
        )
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
            self.backend.field("qfrc_constraint")
            self._has_constraint = True
        except KeyError:
            self._has_constraint = False

    def _measure_standing_pose(self) -> None:
        """Rest orientations of the observed bodies and the step width, in the standing pose."""
        m, ix = self.model, self.idx
        data = mujoco.MjData(m)
        data.qpos[:] = self.human.standing_qpos
        mujoco.mj_kinematics(m, data)
        self.rest_rot = quat_to_mat(data.xquat[ix.body_ids])  # (B, 3, 3)
        self.rest_rot_t = np.transpose(self.rest_rot, (0, 2, 1))
        self.step_width = float(abs(data.xpos[ix.heel_ids[1], 1] - data.xpos[ix.heel_ids[0], 1]))

    def _allocate_state(self) -> None:
        """Per-sim state and the buffers the substeps reuse."""
        n, nv, nl, nm = self.n, self.model.nv, len(self.leg_dofs), len(self.muscles)
        self.phase = np.zeros(n)  # continuous gait phase (cycles), never decreases
        self.clock = np.zeros(n)  # phase without PoseNet's increments
        self.time = np.zeros(n)
        self.value = {k: np.zeros(n) for k in PARAM_NAMES}
        self.q_target = np.zeros((n, self.n_pd))
        self._err = np.zeros((n, nv))
        self._tau_ext = np.zeros((n, nv))
        # dense A buffers, written by dense_terms only: float32 for the MCN (no conversion of
        # 70k entries per substep), float64 for the observation's torque bounds
        self._A_mcn = np.zeros((n, nl, nm), dtype=np.float32)
        self._A_bounds = np.zeros((n, nl, nm))
        self._pd_q = np.zeros((n, self.n_pd))
        self._pd_v = np.zeros((n, self.n_pd))
        self._ctrl = np.zeros((n, self.model.nu))
        self.last_activation = np.zeros((n, nm))
        self.exo_torque = np.zeros((n, 2))
        self.lt = np.zeros((n, nm))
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
        qpos = np.repeat(self.start_qpos[None], k, axis=0)
        qpos[:, self.pd_qpos] = self.reference.pose(phase0)
        qpos = self.human.place_on_floor(qpos, stance=self.expected_stance(np.mod(phase0, 1.0)))
        qvel = np.zeros((k, self.model.nv))
        qvel[:, self.pd_dofs] = self.reference.velocity(phase0, rate)
        coupling = self.human.coupling
        qvel[:, coupling.dep_dofs] = coupling.derivative(qpos) * qvel[:, coupling.knee_dofs]
        qvel[:, 0] = self.target_velocity()[ids]
        self.backend.reset(ids, qpos, qvel)
        # COM a control step back at the start speed: the balance prior's first velocity is right
        self._prev_com[ids] = self.backend.field("subtree_com")[ids, self.idx.root_body]
        self._prev_com[ids, 0] -= qvel[:, 0] * self.dt_control
        if self.assist is not None:
            self.assist.reset(ids, qpos, qvel[:, 0])
        self.phase[ids] = phase0
        self.clock[ids] = phase0
        self.time[ids] = 0.0
        self.q_target[ids] = self.reference.pose(phase0)
        self.last_activation[ids] = 0.0
        if self.exo is not None:
            self.exo.reset(ids, qpos[:, self.idx.hip_qpos], kappa=p["kappa"], delay_s=p["delay"])
            self.exo_torque[ids] = self.exo.torque[ids]

    # ------------------------------------------------------------------ control step
    def control_step(self, action: np.ndarray) -> dict[str, np.ndarray]:
        """Advance every sim one control step under ``action`` (N, n_pd + 1) (world frame,
        unscaled). Returns the step's averages and the kept MCN tuple."""
        self._advance_targets(action)
        step = self._begin_step()
        for k in range(self.substeps):
            tau_exo = self._substep(k, step)
        self.time += self.dt_control
        self.last_activation = self._ctrl[:, self.muscles].copy()
        self.exo_torque = tau_exo.copy()
        return step.outputs(self.substeps, step.unstable | ~self.backend.finite())

    def _advance_targets(self, action: np.ndarray) -> None:
        """Step 1 of the module docstring: the phase and the joint targets held over the step."""
        if action.shape != (self.n, self.n_pd + 1):
            raise ValueError(f"action has shape {action.shape}; expected {(self.n, self.n_pd + 1)}")
        action = np.clip(np.nan_to_num(action), -ACTION_CLIP, ACTION_CLIP)
        base = self.rate() * self.dt_control
        dphi = np.maximum(action[:, -1] * self.phase_scale, -base)
        self.phase += base + dphi
        self.clock += base
        self.q_target = self.reference.pose(self.phase) + self.action_scale * action[:, : self.n_pd]
        if self.balance is not None:
            self.q_target += self._balance_offsets()

    def _begin_step(self) -> _ControlStep:
        """Draw the substep whose MCN tuple each sim keeps; zeroed accumulators."""
        n, b = self.n, self.backend
        keep = self.rng.integers(0, self.substeps, n)
        legs = (n, len(self.leg_dofs))
        assisting = self.assist is not None and self.assist.active
        ideal_torques = self.actuation == "torque"
        if not assisting and not ideal_torques and self._applied_dirty:
            b.qfrc_applied[:] = 0.0  # the assist just switched off: drop its last force
        self._applied_dirty = assisting or ideal_torques
        return _ControlStep(
            qpos=b.qpos,
            qvel=b.qvel,
            applied=b.qfrc_applied,
            # muscle parameters change only at resets: compare them once per control step
            curves=self.muscle_map.curves(b.gainprm, b.biasprm),
            assisting=assisting,
            unstable=b.unstable.copy(),
            kept_ids=[np.flatnonzero(keep == k) for k in range(self.substeps)],
            kept_A=np.zeros((*legs, len(self.muscles))),
            kept_b=np.zeros(legs),
            kept_tau=np.zeros(legs),
            mee=np.zeros(n),
            power=np.zeros((n, 2)),
        )

    def _substep(self, k: int, step: _ControlStep) -> np.ndarray:
        """Step 2 of the module docstring, for all sims at once; returns the exo torque (N, 2)."""
        b, ix = self.backend, self.idx
        bad = step.unstable | ~b.finite()
        any_bad = bad.any()
        self._write_pd_error(step)
        terms = self.muscle_map.dense_terms(
            step.qpos, b.actuator_moment, b.actuator_length, b.actuator_velocity, step.curves, self._A_mcn
        )
        tau_exo = self.exo.step(step.qpos[:, ix.hip_qpos]) if self.exo is not None else np.zeros((self.n, 2))
        tau = self._pd_torque(step, bad, any_bad)
        tau_mcn = tau[:, ix.leg_dofs]
        tau_mcn[:, ix.hip_leg_rows] -= tau_exo
        a = self._actuate(terms, tau_mcn - terms.b, bad, step)
        if any_bad:
            a = np.where(bad[:, None], 0.0, np.nan_to_num(a))
            tau = np.where(bad[:, None], 0.0, tau)
        if step.assisting:
            push = self.assist.force(step.qpos, step.qvel, self.time + k * self.dt)
            step.applied[:, :6] = np.where(bad[:, None], 0.0, push)
        self._write_ctrl(a, tau, tau_exo)
        if self.exo_on:
            step.power += self.exo.power(step.qvel[:, ix.hip_dofs])
        if self.mee_fn is not None:
            step.mee += self.mee_fn(self._muscle_state(a, terms.gain, terms.bias))
        step.keep(k, terms, tau_mcn, self.muscle_map.dense_pos)
        step.unstable |= b.step(self._ctrl)
        return tau_exo

    def _write_pd_error(self, step: _ControlStep) -> None:
        """``err[pd] = q + dt qd - q_target``, in place."""
        pd_q, pd_v = self._pd_q, self._pd_v
        np.take(step.qpos, self.idx.pd_qpos, axis=1, out=pd_q)
        np.take(step.qvel, self.idx.pd_dofs, axis=1, out=pd_v)
        pd_v *= self.dt
        pd_q += pd_v
        pd_q -= self.q_target
        self._err[:, self.idx.pd_dofs] = pd_q

    def _pd_torque(self, step: _ControlStep, bad: np.ndarray, any_bad: bool) -> np.ndarray:
        """Stable-PD torque (N, nv) on the known forces; the ``bad`` sims get an identity M and
        zero inputs, so no NaN reaches the batched solve."""
        b, err, tau_ext = self.backend, self._err, self._tau_ext
        # known forces: passive joint forces (the muscles' passive b is not among them: the
        # muscle path accounts for it) and last substep's constraint forces
        np.copyto(tau_ext, b.field("qfrc_passive"))
        if self._has_constraint:
            tau_ext += b.field("qfrc_constraint")
        bias, vel = b.qfrc_bias, step.qvel
        if any_bad:
            bias, vel = bias.copy(), vel.copy()
            for arr in (bias, vel, err, tau_ext):
                arr[bad] = 0.0
        return self.spd.torque_csr(
            self.model, b.mass_matrix_csr(), bias, vel, err, tau_ext, identity=bad if any_bad else None
        )

    def _muscle_activations(self, terms, tau_active: np.ndarray, bad: np.ndarray, step: _ControlStep):
        """actuation=muscles: the MCN's activations for the torque the muscles must add."""
        return self.activation_fn(terms.A, tau_active)

    def _ideal_joint_torques(self, terms, tau_active: np.ndarray, bad: np.ndarray, step: _ControlStep):
        """actuation=torque: that torque applied directly on the leg DoFs, the muscles off."""
        step.applied[:, self.leg_dofs] = np.where(bad[:, None], 0.0, tau_active)
        return np.zeros((self.n, len(self.muscles)))

    def _write_ctrl(self, a: np.ndarray, tau: np.ndarray, tau_exo: np.ndarray) -> None:
        """``ctrl = [a, tau_PD[upper body], tau_exo]``."""
        ctrl, ix = self._ctrl, self.idx
        ctrl[:, ix.muscle_cols] = a
        ctrl[:, ix.upper_cols] = tau[:, ix.upper_dof_cols]
        if self.exo_on:
            ctrl[:, ix.exo_cols] = tau_exo

    def _muscle_state(self, a: np.ndarray, gain: np.ndarray, bias: np.ndarray) -> dict[str, np.ndarray]:
        """Muscle-state dict of :mod:`exoplore.mee.base` (only the keys the model reads)."""
        return {key: read(self, a, gain, bias) for key, read in self._state_readers}

    def _balance_offsets(self) -> np.ndarray:
        """The balance prior's target offsets from this control step's COM state."""
        b, ix = self.backend, self.idx
        com = np.nan_to_num(b.field("subtree_com")[:, ix.root_body])
        vel = (com - self._prev_com) / self.dt_control
        self._prev_com = com.copy()
        heels = np.nan_to_num(b.xpos[:, ix.heel_ids])
        quat = np.nan_to_num(b.xquat[:, ix.pelvis_id])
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
        b, ix = self.backend, self.idx
        ids = ix.body_ids
        # gather first, then make finite: the same values as nan_to_num of the whole field
        pos = np.nan_to_num(b.xpos[:, ids])
        cvel = np.nan_to_num(b.field("cvel")[:, ids])
        com = np.nan_to_num(b.field("subtree_com")[:, ix.root_body])
        w = cvel[..., :3]
        lin = cvel[..., 3:] + np.cross(w, pos - com[:, None])
        quat_raw = b.xquat[:, ids]
        quat = np.nan_to_num(quat_raw)
        quat[~np.isfinite(quat_raw).all(-1)] = (1.0, 0.0, 0.0, 0.0)
        rot = np.einsum("nbij,bjk->nbik", quat_to_mat(quat), self.rest_rot_t)
        # net floor contact force of each foot's bodies from the contact sensors (N, 2, 3)
        grf = -np.nan_to_num(b.field("sensordata")[:, ix.grf_cols]).sum(2)
        fz = grf[..., 2]
        return {
            "pos": pos,
            "rot": rot,
            "lin_vel": lin,
            "ang_vel": w,
            "com": com,
            "contact": fz > CONTACT_FORCE,
            "grf": grf,
            "heel": np.nan_to_num(b.xpos[:, ix.heel_ids]),
            "pd_q": np.nan_to_num(b.qpos[:, self.pd_qpos]),
        }
