"""Where one MuJoCo step of the walking human goes, stage by stage, on states of a real walk.

    python benchmarks/physics_stages.py [--generator models/healthy_noexo/generator.pt]
        [--seconds 6] [--option disable=mjDSBL_CONTACT] [--option tolerance=1e-6] ...

1. Records one deterministic rollout of the shipped walker at the reference gait at physics
   resolution (qpos, qvel, ctrl, qfrc_applied before every substep; one sim, one thread).
2. On every third recorded state, single-threaded: ``mj_step`` as a whole, then each stage of
   ``mj_forward`` called on its own (kinematics, tendons, collision, constraint assembly and
   solve, ...), so their shares add up to about one step. Also the contact and constraint-row
   counts and the solver's iterations.
``--option`` changes the model before timing: ``disable=<mjtDisableBit>``,
``enable=<mjtEnableBit>`` or ``<mjOption field>=<value>`` (e.g. ``cone=1``, ``iterations=5``);
the states stay those of the default model, so this times the change, not its gait. The last
line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
STATE_KEYS = ("qpos", "qvel", "ctrl", "qfrc_applied")
# mj_forward's stages in its order (mj_fwdPosition is kinematics .. transmission)
STAGES = (
    "kinematics",
    "comPos",
    "camlight",
    "tendon",
    "crb",
    "factorM",
    "collision",
    "makeConstraint",
    "transmission",
    "sensorPos",
    "fwdVelocity",
    "sensorVel",
    "fwdActuation",
    "fwdAcceleration",
    "fwdConstraint",
    "sensorAcc",
)


def record_walk(generator_path: str, seconds: float) -> tuple[mujoco.MjModel, dict[str, np.ndarray]]:
    """The compiled model and the state before each physics substep of one rollout."""
    from hydra import compose, initialize_config_dir

    import exoplore.apps.rollout  # noqa: F401  (rollout_schema in Hydra's ConfigStore)
    from exoplore.apps.common import load_components
    from exoplore.apps.generator import simulation_config
    from exoplore.learn.export import load_generator
    from exoplore.rollout.runner import build_eval_env, rollout

    load_components()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("rollout", [f"generator={generator_path}", "env.physics_threads=1"])
    generator = load_generator(generator_path)
    sim = simulation_config(cfg, generator)
    env = build_eval_env(generator, sim, 1, seconds + 1.0, 0)
    backend, frames = env.sim.backend, {k: [] for k in STATE_KEYS}
    step = backend.step

    def recording_step(ctrl=None, nstep=1):
        if ctrl is not None:
            backend.ctrl[:] = ctrl
        for key in STATE_KEYS:
            frames[key].append(getattr(backend, key)[0].copy())
        return step(None, nstep)

    backend.step = recording_step  # instance attribute shadows the method
    samples = {"stride_ratio": [1.0], "cadence_ratio": [1.0], "kappa": [0.0], "delay": [0.0]}
    result = rollout(generator, sim, samples, duration_s=seconds, env=env, progress=False)
    if result.measures[0].fell:
        raise RuntimeError(f"{generator_path}: the walker fell in the recorded walk")
    return env.sim.model, {k: np.array(v) for k, v in frames.items()}


def apply_option(model: mujoco.MjModel, option: str) -> None:
    key, _, value = option.partition("=")
    if key == "disable":
        model.opt.disableflags |= int(getattr(mujoco.mjtDisableBit, value))
    elif key == "enable":
        model.opt.enableflags |= int(getattr(mujoco.mjtEnableBit, value))
    elif hasattr(model.opt, key):
        setattr(model.opt, key, type(getattr(model.opt, key))(float(value)))
    else:
        raise ValueError(f"--option {option!r}: not disable=..., enable=... or an mjOption field")


def time_stages(model: mujoco.MjModel, states: dict[str, np.ndarray], repeats: int) -> dict:
    data = mujoco.MjData(model)
    picks = range(0, len(states["qpos"]), 3)

    def load(t: int) -> None:
        for key in STATE_KEYS:
            getattr(data, key)[:] = states[key][t]

    ncon, nefc, iters, rows = [], [], [], {}
    for t in picks:
        load(t)
        mujoco.mj_forward(model, data)
        ncon.append(data.ncon)
        nefc.append(data.nefc)
        iters.append(data.solver_niter[0])
        for kind in data.efc_type[: data.nefc]:
            name = mujoco.mjtConstraint(kind).name.removeprefix("mjCNSTR_").lower()
            rows[name] = rows.get(name, 0) + 1
    stage_s = dict.fromkeys(STAGES, 0.0)
    step_s = 0.0
    fns = [(name, getattr(mujoco, f"mj_{name}")) for name in STAGES]
    for _ in range(repeats):  # the two loops alternate, so slow drifts of the machine hit both
        for t in picks:
            load(t)
            for name, fn in fns:
                t0 = time.perf_counter()
                fn(model, data)
                stage_s[name] += time.perf_counter() - t0
        for t in picks:
            load(t)
            t0 = time.perf_counter()
            mujoco.mj_step(model, data)
            step_s += time.perf_counter() - t0
    n = repeats * len(picks)
    return {
        "step_us": 1e6 * step_s / n,
        "stages_us": {k: 1e6 * v / n for k, v in stage_s.items()},
        "contacts": float(np.mean(ncon)),
        "constraint_rows": float(np.mean(nefc)),
        "rows_by_type": {k: v / len(picks) for k, v in rows.items()},
        "solver_iterations": float(np.mean(iters)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--generator", default=str(ROOT / "models/healthy_noexo/generator.pt"))
    parser.add_argument("--seconds", type=float, default=6.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--option", action="append", default=[], help="repeatable; see the module doc")
    args = parser.parse_args()
    torch.set_num_threads(1)
    model, states = record_walk(args.generator, args.seconds)
    for option in args.option:
        apply_option(model, option)
    out = time_stages(model, states, args.repeats)
    total = sum(out["stages_us"].values())
    m = model
    print(f"model: nq {m.nq}, nv {m.nv}, nu {m.nu}, tendons {m.ntendon} ({m.nwrap} wraps), geoms {m.ngeom}")
    print(f"options: {' '.join(args.option) or 'defaults'}; {len(states['qpos'])} walking states")
    print(
        f"contacts {out['contacts']:.2f}, constraint rows {out['constraint_rows']:.1f} "
        f"{ {k: round(v, 2) for k, v in out['rows_by_type'].items()} }, "
        f"solver iterations {out['solver_iterations']:.2f}"
    )
    print(f"mj_step {out['step_us']:.1f} us; the stages called one by one: {total:.1f} us")
    for name, us in out["stages_us"].items():
        print(f"  {name:16s} {us:6.1f} us  {100 * us / total:4.1f}%")
    rounded = {k: round(v, 2) for k, v in out["stages_us"].items()}
    figures = {"options": args.option, **out, "step_us": round(out["step_us"], 2), "stages_us": rounded}
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
