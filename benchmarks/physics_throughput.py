"""Physics throughput: raw MuJoCo stepping vs the full control substep (MCN excluded).

    python benchmarks/physics_throughput.py [--n-sims 64] [--threads 2] [--steps 1000]

substep:  per physics step, stable PD on all PD DoFs (dense M from the batch), the GEMS exo
          controller, tau_MCN = tau_PD(legs) - tau_exo(hips), the muscle affine map (A, b)
          on the leg DoFs, the control vector, and the physics step. The MCN itself is
          excluded: muscle activations are pre-drawn uniform random numbers.
raw:      BatchBackend stepping the same model from the same states with the control
          sequence the substep run produced (same random activations, recorded PD and exo
          torques), so both runs simulate identical trajectories and contacts.
The two runs alternate in blocks of ``--reset-every`` steps, each block starting every sim
from the standing pose (resets untimed), so slow drifts of a shared machine's load hit both
alike. The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # the batch owns the cores
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from exoplore.config import ExoConfig, ModelConfig  # noqa: E402
from exoplore.sim.exo_controller import DelayedOutputFeedback  # noqa: E402
from exoplore.sim.model import build_model  # noqa: E402
from exoplore.sim.muscles import MuscleAffineMap  # noqa: E402
from exoplore.sim.physics import BatchBackend  # noqa: E402
from exoplore.sim.stable_pd import StablePD  # noqa: E402


def parse() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--n-sims", type=int, default=64)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--reset-every", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    return p.parse_args()


def main() -> None:
    args = parse()
    torch.set_num_threads(1)
    human = build_model(ModelConfig(), ExoConfig(enabled=True))
    m, n = human.model, args.n_sims
    rng = np.random.default_rng(args.seed)
    activations = rng.uniform(0.0, 1.0, (args.reset_every, n, human.n_muscles))
    standing = np.repeat(human.standing_qpos[None], n, 0)

    backend = BatchBackend(m, n, nthread=args.threads)
    ctrl = np.zeros((n, m.nu))
    ctrl_log = np.zeros((args.reset_every, n, m.nu))

    # --- full substep: SPD + exo + affine map + physics -------------------------------------------
    dt = m.opt.timestep
    kp, kv = human.pd_gains()
    spd = StablePD(kp, kv, dt)
    exo = DelayedOutputFeedback(n, sim_hz=round(1 / dt))
    exo.set_params(np.arange(n), 8.0, 0.25)
    amap = MuscleAffineMap(human, human.leg_rows)
    q_target = np.zeros((n, m.nv))  # target per DoF: the standing pose with a small offset
    q_target[:, human.pd_dofs] = human.standing_qpos[human.pd_qpos] + rng.normal(0, 0.05, (n, 25))
    pd_qpos, pd_dofs = human.pd_qpos, human.pd_dofs
    leg_dofs = human.indep_dofs[human.leg_rows]
    hips = human.hip_flexion_dofs
    hip_cols = np.searchsorted(leg_dofs, hips)
    upper_dofs = human.indep_dofs[human.upper_rows]
    curves = amap.curves()
    A_out = np.zeros((n, len(human.leg_rows), human.n_muscles), dtype=np.float32)  # the MCN's dtype
    pos_error = np.zeros((n, m.nv))
    passive = backend.field("qfrc_passive")
    timers = dict.fromkeys(("spd", "exo", "affine", "physics"), 0.0)

    def full(k: int) -> None:
        t0 = time.perf_counter()
        qpos, qvel = backend.qpos, backend.qvel
        pos_error[:, pd_dofs] = qpos[:, pd_qpos] + qvel[:, pd_dofs] * dt - q_target[:, pd_dofs]
        # the env's hot path: sparse stable-PD solve and the in-place muscle map
        tau = spd.torque_csr(m, backend.mass_matrix_csr(), backend.qfrc_bias, qvel, pos_error, passive)
        t1 = time.perf_counter()
        tau_exo = exo.step(qpos[:, human.dof_qposadr[hips]])
        t2 = time.perf_counter()
        tau_mcn = tau[:, leg_dofs]
        tau_mcn[:, hip_cols] -= tau_exo
        terms = amap.dense_terms(
            qpos, backend.actuator_moment, backend.actuator_length, backend.actuator_velocity, curves, A_out
        )
        _target = tau_mcn - terms.b  # the MCN's input with A
        t3 = time.perf_counter()
        ctrl[:, human.muscle_actuators] = activations[k]
        ctrl[:, human.upper_actuators] = tau[:, upper_dofs]
        ctrl[:, human.exo_actuators] = tau_exo
        backend.step(ctrl)
        t4 = time.perf_counter()
        ctrl_log[k] = ctrl
        for key, span in zip(timers, (t1 - t0, t2 - t1, t3 - t2, t4 - t3), strict=True):
            timers[key] += span

    def block(step, steps: int) -> float:
        backend.reset(None, standing)
        start = time.perf_counter()
        for k in range(steps):
            step(k)
        return time.perf_counter() - start

    block(full, min(20, args.reset_every))  # warm-up
    timers.update(dict.fromkeys(timers, 0.0))
    t_sub = t_raw = 0.0
    done = 0
    while done < args.steps:
        steps = min(args.reset_every, args.steps - done)
        t_sub += block(full, steps)  # records ctrl_log
        t_raw += block(lambda k: backend.step(ctrl_log[k]), steps)  # raw MuJoCo, same trajectory
        done += steps
    substep_rate, raw_rate = n * done / t_sub, n * done / t_raw
    per_step_us = {k: 1e6 * v / done for k, v in timers.items()}
    print(f"model: nq={m.nq} nv={m.nv} nu={m.nu}; N={n}, {args.threads} threads, {args.steps} batch steps")
    print(f"raw mj_step rate:         {raw_rate:10.0f} sim-steps/s")
    print(f"full substep rate:        {substep_rate:10.0f} sim-steps/s (MCN excluded)")
    print("substep parts per batch step (us): " + ", ".join(f"{k} {v:.0f}" for k, v in per_step_us.items()))
    print(f"unstable sims at the end: {int(backend.unstable.sum())}")
    ratio = substep_rate / raw_rate
    print(
        json.dumps(
            {
                "n_sims": n,
                "raw_steps_per_s": round(raw_rate, 1),
                "substep_steps_per_s": round(substep_rate, 1),
                "ratio": round(ratio, 3),
            }
        )
    )


if __name__ == "__main__":
    main()
