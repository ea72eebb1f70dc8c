"""The step-TensorDict contract between the gait environment and the reward terms.

The environment writes, once per control step, a sub-TensorDict ``"info"`` of batch ``[N]``
holding the float32 tensors below; reward terms read only these keys (each term lists its
``in_keys``). Shapes are per simulation (after the batch dim ``N``). Angles are radians,
lengths metres, velocities m/s, powers watts, the exoskeleton gain newton-metres.

| key                              | shape | meaning                                                         |
|----------------------------------|-------|-----------------------------------------------------------------|
| ("info", "foot_pos")             | [3]   | position of the foot that just struck the ground (heel strike) |
| ("info", "foot_target")          | [3]   | its desired position for the commanded step length (h_des)     |
| ("info", "step_error")           | [2]   | that strike's heel minus its target along the heading and      |
|                                  |       | sideways, |.| in m (0, 0 until the episode's first strike)     |
| ("info", "target_stride")        | []    | commanded stride length (two steps), m                         |
| ("info", "contact_mismatch")     | []    | 1 if a foot touches the ground in its swing phase or is off it |
|                                  |       | in its stance phase (reference phase), else 0                  |
| ("info", "forward_velocity")     | []    | mean forward pelvis-COM velocity over the last gait cycle (v)  |
| ("info", "lateral_velocity")     | []    | mean lateral velocity over the same window, m/s                |
| ("info", "target_velocity")      | []    | commanded speed v_des (docs/method.md sec. 3), m/s             |
| ("info", "head_angle")           | []    | head orientation wrt the progression/up frame, rad (|.| used)  |
| ("info", "head_rel_acc")         | [3]   | head minus pelvis linear acceleration over the control step in |
|                                  |       | the heading frame (lateral, vertical, forward), m/s^2          |
| ("info", "head_ang_acc")         | []    | magnitude of the head angular acceleration, rad/s^2            |
| ("info", "cycle_complete")       | []    | 1 once the episode's first full gait cycle is done, else 0     |
| ("info", "body_angle")           | [3]   | sway-body angles in SWAY_BODIES order: pelvis roll, torso roll, |
|                                  |       | yaw of the foot turned furthest from the heading, rad          |
| ("info", "body_angle_ref")       | [3]   | their targets qbar_b; the env writes 0 (upright and heading-   |
|                                  |       | aligned, docs/method.md sec. 7.5)                               |
| ("info", "arm_q")                | [J]   | upper-arm joint angles                                          |
| ("info", "arm_q_ref")            | [J]   | reference upper-arm joint angles at the current phase           |
| ("info", "mee_rate")             | []    | metabolic rate of the selected exoplore.mee model, averaged    |
|                                  |       | over the control step's substeps (model units; W if physiol.)  |
| ("info", "exo_power")            | [2]   | exoskeleton power per side (R, L): P_k = tau_k * hip_flex_vel_k |
| ("info", "kappa")                | []    | exo gain kappa in Nm (K = 30 Nm * k, docs/method.md sec. 6)    |

Between heel strikes the env keeps the last heel-strike values of ``foot_pos``/``foot_target``
(the step reward then stays constant over the step).
"""

from __future__ import annotations

from collections.abc import Iterable

import torch
from tensordict import TensorDict

from exoplore.constants import KAPPA_RANGE

INFO = "info"

FOOT_POS = (INFO, "foot_pos")
FOOT_TARGET = (INFO, "foot_target")
STEP_ERROR = (INFO, "step_error")
TARGET_STRIDE = (INFO, "target_stride")
CONTACT_MISMATCH = (INFO, "contact_mismatch")
FORWARD_VELOCITY = (INFO, "forward_velocity")
LATERAL_VELOCITY = (INFO, "lateral_velocity")
TARGET_VELOCITY = (INFO, "target_velocity")
HEAD_ANGLE = (INFO, "head_angle")
HEAD_REL_ACC = (INFO, "head_rel_acc")
HEAD_ANG_ACC = (INFO, "head_ang_acc")
CYCLE_COMPLETE = (INFO, "cycle_complete")
BODY_ANGLE = (INFO, "body_angle")
BODY_ANGLE_REF = (INFO, "body_angle_ref")
ARM_Q = (INFO, "arm_q")
ARM_Q_REF = (INFO, "arm_q_ref")
MEE_RATE = (INFO, "mee_rate")
EXO_POWER = (INFO, "exo_power")
KAPPA = (INFO, "kappa")

# Order of the last dim of BODY_ANGLE / BODY_ANGLE_REF.
SWAY_BODIES = ("pelvis", "spine", "foot")
# Order of the last dim of EXO_POWER.
EXO_SIDES = ("R", "L")

# Per-simulation shape of every key; -1 = any length (number of arm joints J).
KEY_SHAPES: dict[tuple[str, str], tuple[int, ...]] = {
    FOOT_POS: (3,),
    FOOT_TARGET: (3,),
    STEP_ERROR: (2,),
    TARGET_STRIDE: (),
    CONTACT_MISMATCH: (),
    FORWARD_VELOCITY: (),
    LATERAL_VELOCITY: (),
    TARGET_VELOCITY: (),
    HEAD_ANGLE: (),
    HEAD_REL_ACC: (3,),
    HEAD_ANG_ACC: (),
    CYCLE_COMPLETE: (),
    BODY_ANGLE: (len(SWAY_BODIES),),
    BODY_ANGLE_REF: (len(SWAY_BODIES),),
    ARM_Q: (-1,),
    ARM_Q_REF: (-1,),
    MEE_RATE: (),
    EXO_POWER: (len(EXO_SIDES),),
    KAPPA: (),
}


def check_step_td(td: TensorDict, keys: Iterable[tuple[str, str]] | None = None) -> None:
    """Raise naming every contract key that is missing or has a wrong dtype/shape.

    The env author can call this in a smoke test with ``RewardComposer.in_keys``.
    """
    keys = list(KEY_SHAPES if keys is None else keys)
    n = td.batch_size[0] if td.batch_dims else None
    problems = []
    for key in keys:
        if key not in KEY_SHAPES:
            problems.append(f"{key}: not a documented key (see exoplore/rewards/keys.py)")
            continue
        if key not in td.keys(include_nested=True):
            problems.append(f"{key}: missing")
            continue
        value = td.get(key)
        want = KEY_SHAPES[key]
        got = tuple(value.shape)
        shape_ok = (
            len(got) == 1 + len(want)
            and (n is None or got[0] == n)
            and all(w in (-1, g) for w, g in zip(want, got[1:], strict=True))
        )
        if not shape_ok:
            expected = ", ".join(["N"] + ["J" if w == -1 else str(w) for w in want])
            problems.append(f"{key}: shape {list(got)}, expected [{expected}]")
        if value.dtype != torch.float32:
            problems.append(f"{key}: dtype {value.dtype}, expected torch.float32")
    if problems:
        raise KeyError("step TensorDict breaks the reward key contract: " + "; ".join(problems))


def synthetic_step(n: int, num_arm_joints: int = 4, seed: int = 0) -> TensorDict:
    """A random TensorDict that satisfies the contract (for tests and env smoke checks)."""
    g = torch.Generator().manual_seed(seed)

    def r(*shape: int, scale: float = 1.0, low: float = 0.0) -> torch.Tensor:
        return low + scale * torch.rand(n, *shape, generator=g)

    info = TensorDict(
        {
            FOOT_POS[1]: r(3, scale=0.8),
            FOOT_TARGET[1]: r(3, scale=0.8),
            STEP_ERROR[1]: r(2, scale=0.3),
            TARGET_STRIDE[1]: r(scale=1.2, low=0.3),
            CONTACT_MISMATCH[1]: (r() > 0.7).float(),
            FORWARD_VELOCITY[1]: r(scale=1.6),
            LATERAL_VELOCITY[1]: r(scale=0.2, low=-0.1),
            TARGET_VELOCITY[1]: r(scale=1.6),
            HEAD_ANGLE[1]: r(scale=0.2, low=-0.1),
            HEAD_REL_ACC[1]: r(3, scale=6.0, low=-3.0),
            HEAD_ANG_ACC[1]: r(scale=5.0),
            CYCLE_COMPLETE[1]: (r() > 0.3).float(),
            BODY_ANGLE[1]: r(3, scale=0.6, low=-0.3),
            BODY_ANGLE_REF[1]: r(3, scale=0.2, low=-0.1),
            ARM_Q[1]: r(num_arm_joints, scale=1.0, low=-0.5),
            ARM_Q_REF[1]: r(num_arm_joints, scale=1.0, low=-0.5),
            MEE_RATE[1]: r(scale=6.0),
            EXO_POWER[1]: r(2, scale=20.0, low=-10.0),
            KAPPA[1]: r(scale=KAPPA_RANGE[1]),
        },
        batch_size=[n],
    )
    return TensorDict({INFO: info}, batch_size=[n])
