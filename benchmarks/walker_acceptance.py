"""Issue 12's acceptance rollouts of a generator: does it walk, unassisted, for 20 s?

Deterministic policy, no root assist (the evaluation env), exo off, healthy. One batch of 14
sims, stepped for ``--seconds`` (20):
- the reference gait (stride ratio 1, cadence ratio 1) from start phases 0, 0.2, 0.4, 0.6, 0.8:
  each must stay up, with mean speed within 15% of the target and >= 15 heel strikes per foot;
- a 3x3 grid of stride ratio {0.8, 1.0, 1.2} x cadence ratio {0.85, 1.0, 1.15} from phase 0:
  at least 7 of 9 must stay up.
Prints one row per sim and, last, one JSON object with the counts and ``"accepted"``.

A pathological generator (its stored ``pathology`` is not healthy) gets the pathology study's
acceptance instead: the reference gait from the five start phases at the low end, middle and
high end of its training severity range (``--severities`` to choose others; for a contracture
preset such as crouch the low end, c = 0.55, is the most severe), the exo on at kappa = 0 (the
body it trained in), each of the 15 sims required to walk the 20 s; speed and heel strikes are
reported, not required (a pathology changes the gait).

    python benchmarks/walker_acceptance.py [--generator models/healthy_noexo/generator.pt]
    python benchmarks/walker_acceptance.py --generator models/pathology_crouch/generator.pt
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import OmegaConf

from exoplore.learn.export import load_generator
from exoplore.rollout.runner import build_eval_env
from exoplore.sim.reference_gait import target_speed

REPO = Path(__file__).resolve().parents[1]
PHASES = (0.0, 0.2, 0.4, 0.6, 0.8)
GRID = [(s, c) for s in (0.8, 1.0, 1.2) for c in (0.85, 1.0, 1.15)]


def walker_config(gen):
    """The generator's stored config with the exo off, healthy, one physics thread: the walker alone."""
    cfg = OmegaConf.create(gen.meta["config"])
    cfg.exo.enabled = False
    cfg.pathology = "healthy"
    cfg.env.physics_threads = 1
    return cfg


def pathology_severities(gen) -> tuple[Any, list[float]] | None:
    """(its stored config with one physics thread, [low, middle, high] of its severity range), or
    None for a healthy generator."""
    from exoplore.pathology import make_pathology

    cfg = OmegaConf.create(gen.meta["config"])
    spec = OmegaConf.to_container(cfg.pathology) if OmegaConf.is_config(cfg.pathology) else cfg.pathology
    sampler = make_pathology(spec).sampler
    if (spec if isinstance(spec, str) else spec.get("name")) == "healthy":
        return None
    cfg.env.physics_threads = 1
    return cfg, [sampler.low, (sampler.low + sampler.high) / 2, sampler.high]


def main() -> dict:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--generator", type=Path, default=REPO / "models" / "healthy_noexo" / "generator.pt")
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument(
        "--severities", type=float, nargs="+", default=None, help="a pathological generator: these severities"
    )
    parser.add_argument(
        "--phases",
        type=float,
        nargs="+",
        default=list(PHASES),
        help="start phases at the reference gait (default: the acceptance's five)",
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    gen = load_generator(args.generator)
    pathological = pathology_severities(gen)
    if pathological is None:
        cfg = walker_config(gen)
        cases = [("phase", 1.0, 1.0, p, None) for p in args.phases] + [
            ("grid", s, c, 0.0, None) for s, c in GRID
        ]
    else:
        cfg, severities = pathological
        severities = args.severities or severities
        cases = [("severity", 1.0, 1.0, p, v) for v in severities for p in args.phases]
    n = len(cases)
    env = build_eval_env(gen, cfg, batch=n, horizon_s=args.seconds + 1.0, seed=0)
    env.set_params(
        stride_ratio=np.array([c[1] for c in cases]),
        cadence_ratio=np.array([c[2] for c in cases]),
        phase0=np.array([c[3] for c in cases]),
        kappa=0.0,
        delay=0.0,
        severity=None if pathological is None else np.array([c[4] for c in cases]),
    )
    policy = gen.policy_module()
    td = env.reset()
    alive, fell = np.ones(n, bool), np.full(n, args.seconds)
    strikes = np.zeros((n, 2), int)
    x0 = td["info", "com_pos"][:, 0].numpy().copy()
    x_end = x0.copy()
    start = time.perf_counter()
    for _ in range(int(round(args.seconds * float(cfg.env.control_hz)))):
        td = env.step(policy(td))["next"]
        up = alive.copy()
        strikes[up] += td["info", "heel_strike"].numpy()[up]
        x_end[up] = td["info", "com_pos"][:, 0].numpy()[up]
        done = td["done"].squeeze(-1).numpy()
        fell[alive & done] = td["info", "time"].numpy()[alive & done]
        alive &= ~done
        if not alive.any():
            break
    env.close()
    rows = []
    for i, (kind, s, c, p, severity) in enumerate(cases):
        v_des = float(target_speed(s, c))
        speed = (x_end[i] - x0[i]) / max(fell[i], 1e-9)
        ok_speed = abs(speed - v_des) <= 0.15 * v_des
        rows.append(
            {
                "kind": kind,
                "stride_ratio": s,
                "cadence_ratio": c,
                "phase0": p,
                "up_s": round(float(fell[i]), 2),
                "walked": bool(alive[i]),
                "speed": round(float(speed), 3),
                "target": round(v_des, 3),
                "speed_ok": bool(ok_speed),
                "strikes": strikes[i].tolist(),
                **({} if severity is None else {"severity": round(float(severity), 4)}),
            }
        )
        print(rows[-1])
    if pathological is not None:
        levels = list(dict.fromkeys(r["severity"] for r in rows))
        return print_summary(
            {
                "generator": os.path.relpath(args.generator),
                "iteration": gen.meta.get("iteration"),
                "frames": gen.meta.get("frames"),
                "walking_per_severity": {
                    str(v): sum(r["walked"] for r in rows if r["severity"] == v) for v in levels
                },
                "up_mean_s": round(float(np.mean([r["up_s"] for r in rows])), 2),
                "accepted": bool(sorted(args.phases) == sorted(PHASES) and all(r["walked"] for r in rows)),
                "wall_s": round(time.perf_counter() - start, 1),
            }
        )
    phase = [r for r in rows if r["kind"] == "phase"]
    grid = [r for r in rows if r["kind"] == "grid"]
    phase_ok = [r["walked"] and r["speed_ok"] and min(r["strikes"]) >= 15 for r in phase]
    summary = {
        "generator": os.path.relpath(args.generator),
        "iteration": gen.meta.get("iteration"),
        "frames": gen.meta.get("frames"),
        "phases_walking": int(sum(phase_ok)),
        "phases_up_mean_s": round(float(np.mean([r["up_s"] for r in phase])), 2),
        "grid_walking": int(sum(r["walked"] for r in grid)),
        "grid_up_mean_s": round(float(np.mean([r["up_s"] for r in grid])), 2),
        "accepted": bool(
            sorted(args.phases) == sorted(PHASES) and all(phase_ok) and sum(r["walked"] for r in grid) >= 7
        ),
        "wall_s": round(time.perf_counter() - start, 1),
    }
    return print_summary(summary)


def print_summary(summary: dict) -> dict:
    print(json.dumps(summary))
    return summary


if __name__ == "__main__":
    main()
