"""Index tables of the gait simulation: which DoFs, qpos columns, actuators, bodies and sensor
columns each part of the control loop and the observation reads, resolved once from the model.

The arrays index the batched MuJoCo fields of :class:`~exoplore.sim.physics.BatchBackend`
(``(N, nv)``, ``(N, nq)``, ``(N, nu)``, ``(N, nbody, ...)``, ``sensordata``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exoplore.envs.mirror import other_side
from exoplore.sim.model import foot_sensor_name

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
HIP_FLEXION = ("hip_flexion_r", "hip_flexion_l")


def as_slice(idx) -> slice | np.ndarray:
    """A contiguous ascending index array as the equivalent slice (a view, no gather)."""
    idx = np.asarray(idx, dtype=np.int64)
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + idx.size)
    return idx


@dataclass(frozen=True)
class SimIndices:
    """Index tables of one :class:`~exoplore.sim.model.HumanModel` (see :meth:`from_human`)."""

    pd_dofs: np.ndarray  # (P,) DoFs under stable PD, ``pd_names`` order
    pd_qpos: np.ndarray  # (P,) their qpos columns
    pd_names: tuple[str, ...]
    leg_dofs: np.ndarray  # (L,) muscle-driven DoFs (the MCN's rows)
    upper_dofs: np.ndarray  # upper-body DoFs (motor driven)
    leg_names: tuple[str, ...]
    hip_dofs: np.ndarray  # (2,) hip flexion DoFs (R, L), the exo's
    hip_qpos: np.ndarray  # (2,) their qpos columns
    hip_leg_rows: np.ndarray  # (2,) their rows among the leg DoFs
    muscles: np.ndarray  # (M,) muscle actuators
    upper_act: np.ndarray  # upper-body motors, ``upper_dofs`` order
    exo_act: np.ndarray  # (2,) exo hip motors (R, L); (0,) without the exo
    arm_names: tuple[str, ...]  # arm and elbow joints among the upper body
    arm_pd: np.ndarray  # their columns among the PD DoFs
    body_ids: np.ndarray  # (B,) the OBS_BODIES
    body_perm: np.ndarray  # (B,) position of each body's other-side body in OBS_BODIES
    foot_ids: np.ndarray  # (2 sides, 2 bodies) FOOT_BODIES
    heel_ids: np.ndarray  # (2,) calcn_r, calcn_l
    grf_cols: np.ndarray  # (2 sides, 2 bodies, 3) sensordata columns of the foot contact forces
    pelvis_id: int
    root_body: int  # root of the pelvis's kinematic tree (whose subtree COM is the body COM)
    actuator_names: tuple[str, ...]  # all nu actuators
    # the same tables as slices where contiguous (views instead of gathers on the hot path)
    muscle_cols: slice | np.ndarray
    upper_cols: slice | np.ndarray
    exo_cols: slice | np.ndarray
    upper_dof_cols: slice | np.ndarray

    @property
    def n_pd(self) -> int:
        return len(self.pd_dofs)

    @property
    def exo_on(self) -> bool:
        return len(self.exo_act) == 2

    @classmethod
    def from_human(cls, human) -> SimIndices:
        m = human.model
        pd_names = tuple(human.pd_names)
        leg_names = tuple(human.indep_names[r] for r in human.leg_rows)
        upper_dofs = human.indep_dofs[human.upper_rows]
        hip_dofs = np.asarray(human.hip_flexion_dofs)
        arm_names = tuple(n for n in human.upper_joint_names if n.startswith(("arm_", "elbow_")))
        foot_ids = np.array([[m.body(b).id for b in side] for side in FOOT_BODIES])
        sensor_adr = {b: m.sensor_adr[m.sensor(foot_sensor_name(b)).id] for side in FOOT_BODIES for b in side}
        pelvis_id = m.body("pelvis").id
        return cls(
            pd_dofs=np.asarray(human.pd_dofs),
            pd_qpos=np.asarray(human.pd_qpos),
            pd_names=pd_names,
            leg_dofs=human.indep_dofs[human.leg_rows],
            upper_dofs=upper_dofs,
            leg_names=leg_names,
            hip_dofs=hip_dofs,
            hip_qpos=human.dof_qposadr[hip_dofs],
            hip_leg_rows=np.array([leg_names.index(n) for n in HIP_FLEXION]),
            muscles=human.muscle_actuators,
            upper_act=human.upper_actuators,
            exo_act=human.exo_actuators,
            arm_names=arm_names,
            arm_pd=np.array([pd_names.index(n) for n in arm_names]),
            body_ids=np.array([m.body(b).id for b in OBS_BODIES]),
            body_perm=np.array([OBS_BODIES.index(other_side(b)) for b in OBS_BODIES]),
            foot_ids=foot_ids,
            heel_ids=foot_ids[:, 0],
            grf_cols=np.array([[sensor_adr[b] + np.arange(3) for b in side] for side in FOOT_BODIES]),
            pelvis_id=pelvis_id,
            root_body=int(m.body_rootid[pelvis_id]),
            actuator_names=tuple(m.actuator(i).name for i in range(m.nu)),
            muscle_cols=as_slice(human.muscle_actuators),
            upper_cols=as_slice(human.upper_actuators),
            exo_cols=as_slice(human.exo_actuators),
            upper_dof_cols=as_slice(upper_dofs),
        )
