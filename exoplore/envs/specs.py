"""The gait env's TorchRL specs (exoplore/envs/gait_env.py). Its ``info``:

| key                  | shape   | meaning                                                       |
|----------------------|---------|---------------------------------------------------------------|
| (reward contract)    |         | the 14 keys of exoplore/rewards/keys.py (float32)             |
| step_length          | []      | last step length (m), see exoplore/envs/events.py             |
| cycle_count          | [] int64| right heel strikes since reset                                |
| heel_strike          | [2] bool| heel strike this step (R, L)                                  |
| foot_contact         | [2] bool| foot-ground contact (R, L)                                    |
| exo_torque           | [2]     | exo hip torque at the last substep (R, L), N m                |
| delay                | []      | exo delay (s)                                                 |
| stride_ratio         | []      | episode's stride ratio                                        |
| cadence_ratio        | []      | episode's cadence ratio                                       |
| severity             | []      | pathology severity (preset units; 0 healthy)                  |
| phase0               | []      | episode's start phase in [0, 1)                               |
| phase                | []      | continuous gait phase (cycles since phase 0)                  |
| mirrored             | [] bool | observation/action mirrored this step                         |
| time                 | []      | time since reset (s)                                          |
| pelvis_pos           | [3]     | pelvis world position (m)                                     |
| com_pos              | [3]     | whole-body centre of mass (m)                                 |
| grf                  | [2, 3]  | ground reaction force per foot (R, L) x (x, y, z), N          |
| joint_angles         | [25]    | PD DoF angles (rad), ``env.pd_names`` order                   |
| activations          | [80]    | muscle activations at the last substep                        |
| fall / unstable      | [] bool | why a sim terminated                                          |
| root_assist          | []      | strength of the virtual root assist (0 without; training only) |
"""

from __future__ import annotations

import torch
from torchrl.data import Bounded, Categorical, Composite, Unbounded

from exoplore.envs.control_loop import ACTION_CLIP
from exoplore.envs.simulation import GaitSimulation
from exoplore.rewards import keys

EXTRA_INFO = {  # key -> (per-sim shape, dtype)
    "step_length": ((), torch.float32),
    "cycle_count": ((), torch.int64),
    "heel_strike": ((2,), torch.bool),
    "foot_contact": ((2,), torch.bool),
    "exo_torque": ((2,), torch.float32),
    "delay": ((), torch.float32),
    "stride_ratio": ((), torch.float32),
    "cadence_ratio": ((), torch.float32),
    "severity": ((), torch.float32),
    "phase0": ((), torch.float32),
    "phase": ((), torch.float32),
    "mirrored": ((), torch.bool),
    "time": ((), torch.float32),
    "pelvis_pos": ((3,), torch.float32),
    "com_pos": ((3,), torch.float32),
    "grf": ((2, 3), torch.float32),
    "joint_angles": ((25,), torch.float32),
    "activations": ((80,), torch.float32),
    "fall": ((), torch.bool),
    "unstable": ((), torch.bool),
    "root_assist": ((), torch.float32),
}


def env_specs(
    n: int, s: GaitSimulation, obs_dim: int, act_dim: int, term_names: list[str]
) -> dict[str, Composite]:
    """Observation (with info, the MCN tuple and the reward terms), action, reward and done
    specs of ``n`` sims of simulation ``s``."""
    nl, nm = len(s.leg_dofs), len(s.muscles)
    f32 = torch.float32
    info = {}
    for key, shape in keys.KEY_SHAPES.items():
        shape = tuple(len(s.arm_names) if d == -1 else d for d in shape)
        info[key[1]] = Unbounded(shape=(n, *shape), dtype=f32)
    for key, (shape, dtype) in EXTRA_INFO.items():
        shape = (nm,) if key == "activations" else (s.n_pd,) if key == "joint_angles" else shape
        info[key] = (
            Categorical(2, shape=(n, *shape), dtype=torch.bool)
            if dtype == torch.bool
            else Unbounded(shape=(n, *shape), dtype=dtype)
        )
    observation = Composite(
        observation=Unbounded(shape=(n, obs_dim), dtype=f32),
        info=Composite(info, shape=(n,)),
        mcn=Composite(
            A=Unbounded(shape=(n, nl, nm), dtype=f32),
            b=Unbounded(shape=(n, nl), dtype=f32),
            tau_mcn=Unbounded(shape=(n, nl), dtype=f32),
            shape=(n,),
        ),
        reward_terms=Composite({k: Unbounded(shape=(n,), dtype=f32) for k in term_names}, shape=(n,)),
        shape=(n,),
    )
    action = Bounded(-ACTION_CLIP, ACTION_CLIP, shape=(n, act_dim), dtype=f32)
    reward = Unbounded(shape=(n, 1), dtype=f32)
    done = Composite(
        done=Categorical(2, shape=(n, 1), dtype=torch.bool),
        terminated=Categorical(2, shape=(n, 1), dtype=torch.bool),
        truncated=Categorical(2, shape=(n, 1), dtype=torch.bool),
        shape=(n,),
    )
    return {"observation": observation, "action": action, "reward": reward, "done": done}
