"""Numpy side of the gait env: N simulations, their parameters, resets and read-out.

Construction (the models, index tables, controllers and state buffers), per-episode
parameters, resets and the state read-out live here; the control step itself is
:class:`~exoplore.envs.control_loop.ControlLoop`, the base class.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import mujoco
import numpy as np

from exoplore.envs.control_loop import MUSCLE_STATE, ControlLoop, MCNFrame, finite

# OBS_BODIES, ParamRanges, ParamSampler: also imported from here (the env, factory and tests)
from exoplore.envs.indices import OBS_BODIES, SimIndices  # noqa: F401
from exoplore.envs.mirror import joint_mirror
from exoplore.envs.params import PARAM_NAMES, ParamRanges, ParamSampler  # noqa: F401
from exoplore.sim.balance import BalanceFeedback
from exoplore.sim.exo_controller import DelayedOutputFeedback
from exoplore.sim.muscle_geometry import muscle_geometry
from exoplore.sim.muscles import MuscleAffineMap, muscle_table
from exoplore.sim.reference_gait import ReferenceGait, phase_rate, step_length, target_speed
from exoplore.sim.stable_pd import StablePD
from exoplore.sim.standing import StandingReference, quiet_standing_qpos

CONTACT_FORCE = 20.0  # N: vertical foot force above which a foot is in contact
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


def _index_table(name: str) -> property:
    """A read-only sim attribute for ``sim.idx.<name>`` (the env, runner and tests read them)."""
    return property(lambda self: getattr(self.idx, name), doc=f"``idx.{name}`` (:class:`SimIndices`)")


class GaitSimulation(ControlLoop):
    """N simulations of a :class:`~exoplore.sim.model.HumanModel` driven by the control loop.

    ``activation_fn(A (N, L, M), tau_active (N, L)) -> a (N, M)`` is the MCN (numpy in/out; A
    is float32, the MCN's precision, in a buffer reused every substep: copy what you keep);
    ``mee_fn(state) -> rate (N,)`` the metabolic model on the muscle-state dict of
    :mod:`exoplore.mee.base` (numpy arrays; only ``mee_keys`` are filled). Both are given at
    construction (:mod:`exoplore.envs.torch_models` wraps the env's torch models), as is the
    ``muscle_map`` (built from ``human`` if not given; the factory sizes the MCN from it).
    The index tables are in ``idx`` (:class:`~exoplore.envs.indices.SimIndices`). The settings
    (``actuation``, ``task``, ``pd_damping``, ...) arrive checked: :class:`exoplore.config.EnvConfig`
    is where they are checked, once.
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
        muscle_map: MuscleAffineMap | None = None,
        mee_fn: Callable[[Mapping[str, np.ndarray]], np.ndarray] | None = None,
        mee_keys: tuple[str, ...] = ("activation",),
        assist=None,
        actuation: str = "muscles",
        task: str = "walk",
        pd_damping: str = "absolute",
        mirror_mcn: bool = False,
        balance=None,
        phase0_sampler=None,
        control_loop: str = "numpy",
        seed: int = 0,
    ) -> None:
        timestep = human.model.opt.timestep
        if abs(timestep * sim_hz - 1.0) > 1e-9:
            raise ValueError(f"env.sim_hz={sim_hz} does not match the model timestep {timestep} s")
        self.human, self.backend, self.model = human, backend, human.model
        self.n = backend.nsim
        self.dt = 1.0 / sim_hz
        self.substeps = sim_hz // control_hz
        self.dt_control = self.substeps * self.dt
        self.action_scale, self.phase_scale = float(action_scale), float(phase_scale)
        self.actuation, self.task = actuation, task
        self.tracks_velocity = pd_damping == "tracking"
        self.mirror_mcn = bool(mirror_mcn)
        self.assist, self.pathology = assist, pathology
        self.rng = np.random.default_rng(seed + 1)
        self.params = ParamSampler(
            self.n, ranges, None if pathology is None else pathology.sampler, seed, phase0_sampler
        )
        self.idx = SimIndices.from_human(human)
        self._build_controllers(sim_hz, exo_cfg, ranges, muscle_map)
        self._measure_standing_pose()
        # balance prior (opt-in departure from the paper): BalanceGains -> feedback on the targets
        self.balance = (
            None if balance is None else BalanceFeedback(self.pd_names, balance, self.step_width / 2)
        )
        self._allocate_state()
        self._set_models(activation_fn, mee_fn, mee_keys)
        # the substep's actuation path, chosen once
        self._actuate = self._ideal_joint_torques if actuation == "torque" else self._muscle_activations
        self._torch_loop = None
        if control_loop == "torch":  # the substeps in torch on the physics device (docs/gpu.md)
            from exoplore.envs.torch_control import TorchControlLoop

            self._torch_loop = TorchControlLoop(self)

    def _set_models(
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

    def _build_controllers(self, sim_hz: int, exo_cfg, ranges: ParamRanges, muscle_map) -> None:
        """Stable PD, muscle map, reference motion, exo controller, base muscle parameters."""
        human, m = self.human, self.model
        kp, kv = human.pd_gains()
        self.spd = StablePD(kp, kv, self.dt)
        self.muscle_map = MuscleAffineMap(human, rows=human.leg_rows) if muscle_map is None else muscle_map
        self.related_rows = self.muscle_map.related_rows
        self.mcn_frame = MCNFrame(joint_mirror(self.leg_names), muscle_table(human).mirror)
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
                max_delay=max(ranges.delay[1], 1e-9),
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
        self._A_mirrored = np.zeros((n, nl, nm), dtype=np.float32)  # env.mirror_mcn: the MCN's A
        self._mcn_mirrored = np.zeros(0, dtype=np.int64)  # the sims the MCN sees mirrored this step
        self._pd_q = np.zeros((n, self.n_pd))
        self._pd_v = np.zeros((n, self.n_pd))
        self.qd_target = np.zeros((n, self.n_pd))  # pd_damping=tracking: the reference's velocity
        self._damped_v = np.zeros((n, nv))  # the velocity the PD damps (tracking: its error)
        self._ctrl = np.zeros((n, self.model.nu))
        self.last_activation = np.zeros((n, nm))
        self.exo_torque = np.zeros((n, 2))
        self.lt = np.zeros((n, nm))
        self._applied_dirty = False
        self._prev_com = np.zeros((n, 3))

    # ------------------------------------------------------------------ parameters
    def rate(self) -> np.ndarray:
        return phase_rate(self.value["cadence_ratio"])

    def target_velocity(self) -> np.ndarray:
        if self.task == "stand":
            return np.zeros(self.n)
        return target_speed(self.value["stride_ratio"], self.value["cadence_ratio"])

    def expected_stance(self, cycle_phase: np.ndarray) -> np.ndarray:
        """(N, 2) bool: which feet (R, L) the task expects on the ground at this phase in [0, 1)."""
        if self.task == "stand":
            return np.ones((len(cycle_phase), 2), bool)
        return np.stack([cycle_phase < STANCE_FRACTION, np.mod(cycle_phase + 0.5, 1.0) < STANCE_FRACTION], 1)

    def step_length(self) -> np.ndarray:
        return step_length(self.value["stride_ratio"])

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
        rate = phase_rate(p["cadence_ratio"])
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
        self.qd_target[ids] = qvel[:, self.pd_dofs]
        self.last_activation[ids] = 0.0
        if self.exo is not None:
            self.exo.reset(ids, qpos[:, self.idx.hip_qpos], kappa=p["kappa"], delay=p["delay"])
            self.exo_torque[ids] = self.exo.torque[ids]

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
        A, bb = finite(A), np.nan_to_num(bb)  # A: the buffer itself when finite (read only here)
        return {"passive": bb, "min": bb + np.minimum(A, 0.0).sum(-1), "max": bb + np.maximum(A, 0.0).sum(-1)}

    def kinematics(self) -> dict[str, np.ndarray]:
        """World-frame body states of the observed bodies and foot contacts (all finite)."""
        b, ix = self.backend, self.idx
        ids = ix.body_ids
        # gather first (a copy), then make finite: the same values as nan_to_num of the whole field
        pos = finite(b.xpos[:, ids])
        cvel = finite(b.field("cvel")[:, ids])
        com = np.nan_to_num(b.field("subtree_com")[:, ix.root_body])
        w = cvel[..., :3]
        lin = cvel[..., 3:] + np.cross(w, pos - com[:, None])
        quat_raw = b.xquat[:, ids]
        quat = np.nan_to_num(quat_raw)
        quat[~np.isfinite(quat_raw).all(-1)] = (1.0, 0.0, 0.0, 0.0)
        rot = np.einsum("nbij,bjk->nbik", quat_to_mat(quat), self.rest_rot_t)
        # net floor contact force of each foot's bodies from the contact sensors (N, 2, 3)
        grf = -finite(b.field("sensordata")[:, ix.grf_cols]).sum(2)
        fz = grf[..., 2]
        return {
            "pos": pos,
            "rot": rot,
            "lin_vel": lin,
            "ang_vel": w,
            "com": com,
            "contact": fz > CONTACT_FORCE,
            "grf": grf,
            "heel": finite(b.xpos[:, ix.heel_ids]),
            "pd_q": finite(b.qpos[:, self.pd_qpos]),
        }
