"""How much a generator still leans on the training's virtual root assist (issue 12 diagnostic).

Deterministic policy, exo off, healthy, the reference gait (stride and cadence ratio 1) from
``--phases`` evenly spaced start phases, ``--seconds`` long, once per assist level in
``--levels``: the generator's own training assist (its config's ``assist`` group) held at that
level for the whole episode (0 = no assist, as every evaluation runs). Prints, per level, the
mean and minimum time up and how many sims walked the whole time; the last line is JSON.
A level where all sims walk, next to 0 where they fall, says how far the decay still has to go.

    python benchmarks/assist_dependence.py [--generator models/healthy_noexo/generator.pt]
                                           [--levels 0 0.03 0.06 0.1 0.134] [--seconds 10]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf

from exoplore.config import train_config
from exoplore.envs import make_env
from exoplore.learn.export import load_generator

REPO = Path(__file__).resolve().parents[1]


def survival(gen, cfg, level: float, phases: np.ndarray, seconds: float) -> np.ndarray:
    """Seconds each sim stayed up (``seconds`` if it never fell) with the assist at ``level``."""
    node = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))
    node.env.horizon_s = seconds + 1.0
    if level == 0:
        node.assist = "none"
    env = make_env(train_config(node), mcn=gen.mcn, num_envs=len(phases), seed=0)
    try:
        if level > 0:
            if env.sim.assist is None or not hasattr(env.sim.assist, "level"):
                raise SystemExit(
                    f"the generator was trained without a root assist ({cfg.get('assist')}); "
                    "only --levels 0 applies"
                )
            env.sim.assist.level = float(level)
        env.set_params(stride_ratio=1.0, cadence_ratio=1.0, phase0=phases, kappa=0.0, delay=0.0)
        policy = gen.policy_module()
        td = env.reset()
        up = np.full(len(phases), seconds)
        alive = np.ones(len(phases), bool)
        for _ in range(int(round(seconds * float(cfg.env.control_hz)))):
            td = env.step(policy(td))["next"]
            done = td["done"].squeeze(-1).numpy()
            up[alive & done] = td["info", "time"].numpy()[alive & done]
            alive &= ~done
            if not alive.any():
                break
        return up
    finally:
        env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--generator", type=Path, default=REPO / "models" / "healthy_noexo" / "generator.pt")
    parser.add_argument("--levels", type=float, nargs="+", default=[0.0, 0.03, 0.06, 0.1])
    parser.add_argument("--phases", type=int, default=8)
    parser.add_argument("--seconds", type=float, default=10.0)
    args = parser.parse_args()
    if any(lv < 0 for lv in args.levels):
        raise SystemExit(f"--levels {args.levels} is not allowed; allowed: levels >= 0")
    torch.set_num_threads(1)
    gen = load_generator(args.generator)
    cfg = OmegaConf.create(gen.meta["config"])
    cfg.exo.enabled, cfg.pathology, cfg.env.physics_threads = False, "healthy", 1
    phases = np.arange(args.phases) / args.phases
    rows = []
    for level in args.levels:
        up = survival(gen, cfg, level, phases, args.seconds)
        rows.append(
            {
                "level": level,
                "mean_up_s": round(float(up.mean()), 2),
                "min_up_s": round(float(up.min()), 2),
                "walked": int((up >= args.seconds).sum()),
                "of": len(phases),
            }
        )
        print(
            f"assist level {level:5.3f}: up {up.mean():5.2f} s on average (min {up.min():5.2f} s), "
            f"{rows[-1]['walked']}/{len(phases)} walked {args.seconds:g} s"
        )
    print(
        json.dumps(
            {
                "generator": str(args.generator),
                "iteration": gen.meta.get("iteration"),
                "seconds": args.seconds,
                "levels": rows,
            }
        )
    )


if __name__ == "__main__":
    main()
