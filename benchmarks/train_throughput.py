"""End-to-end training throughput against the raw physics bound (issue #14).

    python benchmarks/train_throughput.py [--n 64] [--iterations 5] [overrides ...]

One training configuration, composed by Hydra from the real conf/ (default: the paper's
networks and batch, the schema's ``ppo.*`` and ``mcn.*``, exo on, healthy, N = 64; any ``key=value``
override is passed on), timed in one process:

- raw: ``BatchBackend.step`` of the same model and N with zero controls, as control steps/s
  (raw steps/s / substeps): the bound every other figure is compared with;
- env: ``GaitEnv.step_and_maybe_reset`` with zero residuals and the MCN in the loop;
- train: a real :class:`exoplore.learn.trainer.Trainer` in a temporary run dir, one warm-up
  iteration, then ``--iterations`` timed ones: collection steps/s inside the trainer, PPO and
  MCN update seconds per iteration, end-to-end control steps/s (batch frames / iteration wall).

The last line is one JSON object. Time it on a quiet machine (pause a running training with
``kill -STOP <pid>``): shared cores make every figure meaningless.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

CONF = Path(__file__).resolve().parents[1] / "conf"


def compose(overrides: list[str]):
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    from exoplore.apps.common import prepare

    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = hydra_compose("train", ["exo=gems", "pathology=healthy", "logger=none", *overrides])
    return prepare(cfg)  # validates, sets torch threads and types the config as train.py does


def raw_control_rate(env, steps: int) -> float:
    backend, substeps = env.sim.backend, env.sim.substeps
    env.reset()
    ctrl = np.zeros_like(backend.ctrl)
    t0 = time.perf_counter()
    for _ in range(steps * substeps):
        backend.step(ctrl)
    return backend.nsim * steps / (time.perf_counter() - t0)


def env_control_rate(env, steps: int) -> float:
    td = env.reset()
    action = torch.zeros(env.batch_size[0], env.act_dim)
    _, td = env.step_and_maybe_reset(td.set("action", action))  # warm-up
    t0 = time.perf_counter()
    for _ in range(steps):
        _, td = env.step_and_maybe_reset(td.set("action", action))
    return env.batch_size[0] * steps / (time.perf_counter() - t0)


class Stopwatch:
    """Wraps ``obj.attr`` and sums its wall time (an instance attribute shadows the method)."""

    def __init__(self, obj, attr: str) -> None:
        self.total, fn = 0.0, getattr(obj, attr)

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.total += time.perf_counter() - t0

        setattr(obj, attr, timed)


def train_rates(cfg, env, iterations: int) -> dict[str, float]:
    from exoplore.learn.trainer import Trainer

    with tempfile.TemporaryDirectory() as run_dir:
        trainer = Trainer(cfg, env, run_dir, progress=False, resume=None)
        try:
            trainer.step()  # warm-up: the collector's first reset, allocations
            ppo = Stopwatch(trainer.ppo, "update")
            mcn = Stopwatch(trainer.mcn_trainer, "update") if trainer.mcn_trainer else None
            collect, frames = 0.0, 0
            t0 = time.perf_counter()
            for _ in range(iterations):
                m = trainer.step()
                collect += m["time/collect_s"]
                frames += int(cfg.ppo.frames_per_batch)
            wall = time.perf_counter() - t0
        finally:
            trainer.close(close_env=False)
    return {
        "collect_control_steps_per_s": frames / collect,
        "train_control_steps_per_s": frames / wall,
        "ppo_s_per_iter": ppo.total / iterations,
        "mcn_s_per_iter": (mcn.total if mcn else 0.0) / iterations,
        "update_s_per_iter": (wall - collect) / iterations,
        "iteration_s": wall / iterations,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n", type=int, default=64, help="sims (env.num_envs)")
    parser.add_argument("--iterations", type=int, default=5, help="timed training iterations (>= 5 to quote)")
    parser.add_argument("--steps", type=int, default=30, help="control steps of the raw and env runs")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides of conf/train.yaml")
    args = parser.parse_args()
    from exoplore.learn.training_env import make_training_env

    cfg = compose([f"env.num_envs={args.n}", *args.overrides])
    env = make_training_env(cfg)
    try:
        raw = raw_control_rate(env, args.steps)
        env_rate = env_control_rate(env, args.steps)
        train = train_rates(cfg, env, args.iterations)
    finally:
        env.close()
    from exoplore.config import resolve_threads

    print(
        f"physics threads {resolve_threads(cfg.env.physics_threads)}, "
        f"torch threads {torch.get_num_threads()} "
        f"(update {resolve_threads(cfg.update_threads)}), batch {cfg.ppo.frames_per_batch}"
    )
    print(f"raw physics bound: {raw:,.0f} control steps/s")
    print(f"env:               {env_rate:,.0f} control steps/s ({env_rate / raw:.2f} of raw)")
    print(f"collection:        {train['collect_control_steps_per_s']:,.0f} control steps/s")
    print(
        f"update:            {train['update_s_per_iter']:.2f} s/iteration "
        f"(PPO {train['ppo_s_per_iter']:.2f} s, MCN {train['mcn_s_per_iter']:.2f} s)"
    )
    print(
        f"end to end:        {train['train_control_steps_per_s']:,.0f} control steps/s "
        f"({train['train_control_steps_per_s'] / raw:.2f} of raw), {train['iteration_s']:.1f} s/iteration"
    )
    print(
        json.dumps(
            {
                "n_sims": args.n,
                "raw_control_steps_per_s": round(raw, 1),
                "env_control_steps_per_s": round(env_rate, 1),
                "collect_control_steps_per_s": round(train["collect_control_steps_per_s"], 1),
                "train_control_steps_per_s": round(train["train_control_steps_per_s"], 1),
                "update_s_per_iter": round(train["update_s_per_iter"], 3),
                "ppo_s_per_iter": round(train["ppo_s_per_iter"], 3),
                "mcn_s_per_iter": round(train["mcn_s_per_iter"], 3),
                "env_ratio": round(env_rate / raw, 3),
                "train_ratio": round(train["train_control_steps_per_s"] / raw, 3),
            }
        )
    )


if __name__ == "__main__":
    main()
