"""Joint timing of a generator under each stable-PD damping, with the same networks (no retraining).

One deterministic rollout per damping mode (``env.pd_damping``: ``absolute``, the authors'
stable PD, and ``tracking``, Tan et al.'s damping of the reference-velocity error) at one gait
(default stride 1.0 x cadence 1.03, 1.25 m/s commanded), exo off, healthy, from phase 0; the
first ``--skip`` seconds are left out. Per mode it prints, on the right leg:
- ``strike_phase``: the env phase (mod 1, in [-0.5, 0.5)) at right heel strikes; 0 = the
  reference's heel strike;
- ``lag_<joint>``: how far (gait cycles) the joint angle runs behind the PD target it is given,
  the shift that maximises the correlation of the measured angle with the held target;
- ``R_<joint>``: Pearson R of the heel-strike-aligned mean cycle (101 points) with the
  reference gait's curve, the "target" comparison of the validation;
- ``stance_pct``: right-foot contact as % of the cycle; ``speed`` (m/s), and whether it stayed up.
Ends with one JSON line holding both modes.

    python benchmarks/pd_timing.py [--generator models/healthy_noexo/generator.pt] [--seconds 20]
    python benchmarks/pd_timing.py --modes absolute --set 'model.kp.knee_angle_[rl]=500'  # stiffer knee
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np
import torch
import yaml
from walker_acceptance import walker_config  # benchmarks/: the walker alone, as there

from exoplore.learn.export import load_generator
from exoplore.rollout.runner import build_eval_env
from exoplore.sim.heel_strikes import detect_heel_strikes
from exoplore.sim.reference_gait import ReferenceGait, target_speed

REPO = Path(__file__).resolve().parents[1]
JOINTS = ("hip_flexion_r", "knee_angle_r", "ankle_angle_r")
LAGS = np.arange(-0.3, 0.3001, 0.0025)  # cycles


def record(gen, cfg, stride: float, cadence: float, seconds: float) -> dict[str, np.ndarray]:
    """Per control step: time, env phase, joint angles, PD targets, right contact, COM x."""
    env = build_eval_env(gen, cfg, batch=1, horizon_s=seconds + 1.0, seed=0)
    env.set_params(stride_ratio=stride, cadence_ratio=cadence, phase0=0.0, kappa=0.0, delay=0.0)
    policy = gen.policy_module()
    sim = env.sim
    cols = [sim.pd_names.index(j) for j in JOINTS]
    td = env.reset()
    rows: dict[str, list] = {k: [] for k in ("t", "phase", "q", "target", "contact", "x")}
    for _ in range(int(round(seconds * float(cfg.env.control_hz)))):
        td = env.step(policy(td))["next"]
        if bool(td["done"].squeeze()):
            break
        rows["t"].append(float(td["info", "time"]))
        rows["phase"].append(float(sim.phase[0]))
        rows["q"].append(td["info", "joint_angles"][0, cols].numpy().copy())
        rows["target"].append(sim.q_target[0, cols].copy())
        rows["contact"].append(bool(td["info", "foot_contact"][0, 0]))
        rows["x"].append(float(td["info", "com_pos"][0, 0]))
    env.close()
    return {k: np.asarray(v) for k, v in rows.items()}


def mean_cycle(signal: np.ndarray, strikes: np.ndarray) -> np.ndarray:
    """(101, J) mean over the complete cycles between consecutive heel strikes."""
    grid = np.linspace(0.0, 1.0, 101)
    cycles = []
    for a, b in zip(strikes[:-1], strikes[1:], strict=True):
        u = np.linspace(0.0, 1.0, b - a + 1)
        cycles.append(np.stack([np.interp(grid, u, signal[a : b + 1, j]) for j in range(signal.shape[1])], 1))
    return np.mean(cycles, axis=0)


def lag_behind(q: np.ndarray, target: np.ndarray, steps_per_cycle: float) -> float:
    """Cycles by which ``q`` trails ``target`` (the correlation-maximising shift)."""
    best, best_r = 0.0, -np.inf
    for lag in LAGS:
        k = int(round(lag * steps_per_cycle))
        a, b = (q[k:], target[: len(target) - k]) if k >= 0 else (q[:k], target[-k:])
        r = np.corrcoef(a, b)[0, 1]
        if r > best_r:
            best, best_r = k / steps_per_cycle, r
    return best


def timing(data: dict[str, np.ndarray], cfg, stride: float, cadence: float, skip: float, seconds: float):
    keep = data["t"] >= skip
    walked = bool(len(data["t"]) and data["t"][-1] >= seconds - 2.0 / float(cfg.env.control_hz))
    strikes = detect_heel_strikes(data["contact"][keep], data["t"][keep])
    out: dict[str, float | bool] = {"walked": walked}
    if len(strikes) < 3:
        return out | {"heel_strikes": len(strikes)}
    t, phase = data["t"][keep], data["phase"][keep]
    q, target = data["q"][keep], data["target"][keep]
    out["strike_phase"] = float(np.mean((phase[strikes] + 0.5) % 1.0 - 0.5))
    steps_per_cycle = float(np.mean(np.diff(strikes)))
    ref = ReferenceGait(list(JOINTS)).pose(np.linspace(0.0, 1.0, 101))
    cycle = mean_cycle(q, strikes)
    contact = data["contact"][keep].astype(float)[:, None]
    out["stance_pct"] = float(100.0 * mean_cycle(contact, strikes)[:, 0].mean())
    for j, name in enumerate(JOINTS):
        short = name.removesuffix("_r")
        out[f"lag_{short}"] = lag_behind(q[:, j], target[:, j], steps_per_cycle)
        out[f"R_{short}"] = float(np.corrcoef(cycle[:, j], ref[:, j])[0, 1])
    out["speed"] = float((data["x"][keep][-1] - data["x"][keep][0]) / (t[-1] - t[0]))
    out["target_speed"] = float(target_speed(stride, cadence))
    out["heel_strikes"] = len(strikes)
    return {k: round(v, 3) if isinstance(v, float) else v for k, v in out.items()}


def set_key(cfg, item: str) -> None:
    """``a.b.c=value``, split on dots only: gain keys are globs such as ``knee_angle_[rl]``,
    which OmegaConf's own key syntax would read as an index."""
    key, _, value = item.partition("=")
    *path, last = key.split(".")
    node = cfg
    for part in path:
        node = node[part]
    if last not in node:
        raise SystemExit(f"error: --set {key}: no such key; allowed: {', '.join(map(str, node))}")
    node[last] = yaml.safe_load(value)


def main() -> dict:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--generator", type=Path, default=REPO / "models" / "healthy_noexo" / "generator.pt")
    parser.add_argument("--stride", type=float, default=1.0, help="stride ratio (x 1.34 m)")
    parser.add_argument("--cadence", type=float, default=1.03, help="cadence ratio (x 1/1.1 s)")
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--skip", type=float, default=3.0, help="seconds left out at the start")
    parser.add_argument("--modes", nargs="+", default=["absolute", "tracking"], help="env.pd_damping values")
    parser.add_argument(
        "--set",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="config changes for every mode, e.g. 'model.kp.knee_angle_[rl]=500' (YAML values)",
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    gen = load_generator(args.generator)
    summary: dict = {
        "generator": os.path.relpath(args.generator),
        "iteration": gen.meta.get("iteration"),
        "set": args.set,
    }
    for mode in args.modes:
        cfg = walker_config(gen)
        cfg.env.pd_damping = mode
        for item in args.set:
            set_key(cfg, item)
        data = record(gen, cfg, args.stride, args.cadence, args.seconds)
        summary[mode] = timing(data, cfg, args.stride, args.cadence, args.skip, args.seconds)
        print(mode, summary[mode])
    print(json.dumps(summary))
    return summary


if __name__ == "__main__":
    main()
