"""Throughput of the gait env against raw batched physics (issue #4).

Raw: ``BatchBackend.step`` of the same model and N with zero controls (N sims, 2 threads).
Env: ``GaitEnv.step`` with zero residual actions and the (untrained) MCN in the loop; fallen
sims are auto-reset as in training. ratio = env substeps/s / raw steps/s (target >= 0.5).
Run: ``python benchmarks/env_throughput.py [--n 64] [--steps 30] [--set env.mirror_mcn=false]``; the
last line is JSON.
Before it, a per-component breakdown (ms per physics substep, all N sims) from a separate run of
``--breakdown-steps`` control steps with timers wrapped around the env's parts.
Cores may be shared: numbers are noisy, run it on an idle machine for figures to quote.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from exoplore.learn.training_env import make_training_env

CONF = Path(__file__).resolve().parents[1] / "conf"


def config(threads: int, overrides: list[str] = ()):
    """The real conf/train.yaml composed by Hydra (exo on, healthy), ``threads`` physics threads,
    then ``overrides`` (Hydra syntax, e.g. ``env.mirror_mcn=false``)."""
    from hydra import compose, initialize_config_dir

    import exoplore.config  # noqa: F401  (the schema in Hydra's ConfigStore)

    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose(
            "train", ["exo=gems", "pathology=healthy", f"env.physics_threads={threads}", *overrides]
        )


def breakdown(env, td, action, steps: int) -> list[tuple[str, float, float]]:
    """Time the parts of ``steps`` control steps by wrapping them (instance attributes shadow
    the methods); returns (part, wall ms, main-thread CPU ms) per substep, the remainder of
    each level included. CPU time is the robust figure on shared cores; the physics step's
    CPU column is the main thread's share only (MuJoCo's pool threads do the work)."""
    sim, backend = env.sim, env.sim.backend
    spent: dict[str, np.ndarray] = {}
    inside = [False]  # parts count only within control_step; the rest is the env wrapper's

    def clocks() -> np.ndarray:
        return np.array([time.perf_counter(), time.thread_time()])

    def timed(name, fn):
        outer = name == "control_step total"

        def wrapper(*args, **kwargs):
            if not (outer or inside[0]):
                return fn(*args, **kwargs)
            inside[0] = True
            t0 = clocks()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[name] = spent.get(name, 0.0) + clocks() - t0
                inside[0] = not outer

        return wrapper

    parts = [
        ("physics step (mujoco.batch + checks)", backend, "step"),
        ("stable PD (sparse L^T D L solve)", sim.spd, "torque_csr"),
        ("muscle map (A, b, gain, bias)", sim.muscle_map, "dense_terms"),
        ("MCN (activation_fn)", sim, "activation_fn"),
        ("metabolic model (mee_fn)", sim, "mee_fn"),
        ("exo controller", sim.exo, "step"),
        ("control_step total", sim, "control_step"),
    ]
    patched = []
    for name, obj, attr in parts:
        if obj is None or getattr(obj, attr, None) is None:
            continue
        had = attr in vars(obj)
        patched.append((obj, attr, had, vars(obj).get(attr)))
        setattr(obj, attr, timed(name, getattr(obj, attr)))
    t0 = clocks()
    try:
        for _ in range(steps):
            _, td = env.step_and_maybe_reset(td.set("action", action))
    finally:
        total = clocks() - t0
        for obj, attr, had, old in patched:
            if had:
                setattr(obj, attr, old)
            else:
                delattr(obj, attr)
    per = 1e3 / (steps * sim.substeps)
    ctl = spent.get("control_step total", np.zeros(2))
    inner = sum((v for k, v in spent.items() if k != "control_step total"), np.zeros(2))
    rows = [(name, *(spent[name] * per)) for name, _, _ in parts[:-1] if name in spent]
    rows.append(("control-step glue (indexing, tau_ext, ctrl, keep)", *((ctl - inner) * per)))
    rows.append(("env wrapper (observation, reward, resets)", *((total - ctl) * per)))
    rows.append(("total per substep", *(total * per)))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--n", type=int, default=64)
    parser.add_argument("--steps", type=int, default=30, help="control steps timed")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--breakdown-steps", type=int, default=10, help="control steps of the breakdown run")
    parser.add_argument(
        "--set", nargs="*", default=[], metavar="KEY=VALUE", help="Hydra overrides, e.g. env.mirror_mcn=false"
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    env = make_training_env(config(args.threads, args.set), num_envs=args.n)
    sim, backend = env.sim, env.sim.backend
    substeps = sim.substeps

    # raw physics from the same start states, zero controls
    env.reset()
    ctrl = np.zeros_like(backend.ctrl)
    n_raw = args.steps * substeps
    t0 = time.perf_counter()
    for _ in range(n_raw):
        backend.step(ctrl)
    raw = args.n * n_raw / (time.perf_counter() - t0)

    td = env.reset()
    action = torch.zeros(args.n, env.act_dim)
    td = env.step_and_maybe_reset(td.set("action", action))[1]  # warm-up
    t0 = time.perf_counter()
    for _ in range(args.steps):
        _, td = env.step_and_maybe_reset(td.set("action", action))
    control = args.n * args.steps / (time.perf_counter() - t0)
    ratio = control * substeps / raw
    if args.breakdown_steps > 0:
        print(f"breakdown, ms per substep ({args.n} sims, {args.breakdown_steps} control steps): wall, CPU")
        for name, wall, cpu in breakdown(env, td, action, args.breakdown_steps):
            print(f"  {name:52s} {wall:7.3f} {cpu:7.3f}")
    print(
        f"raw physics: {raw:,.0f} steps/s; env: {control:,.0f} control steps/s "
        f"({control * substeps:,.0f} substeps/s); ratio {ratio:.2f}"
    )
    print(
        json.dumps(
            {
                "n_sims": args.n,
                "raw_steps_per_s": round(raw, 1),
                "env_control_steps_per_s": round(control, 1),
                "ratio": round(ratio, 3),
                "set": args.set,
            }
        )
    )


if __name__ == "__main__":
    main()
