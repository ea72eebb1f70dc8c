"""Left/right symmetry of a generator's MCN: how well it gives each leg the torque it is asked for.

Runs the generator deterministically (its own config, exo off, 1.25 m/s commanded: stride 1.0 x
cadence 1.03) in 4 sims started a quarter cycle apart, and collects the MCN's training tuples
``(A, b, tau_MCN)`` of every control step after the first second, in the frame the MCN saw them
(``env.mirror_mcn``). Per leg DoF it prints the relative torque error of the MCN on them,
``sqrt(sum (tau_MCN - (A a + b))^2 / sum tau_MCN^2)``, and the same on the mirrored tuples (each
leg's demand handed to the other leg's muscles). ``equivariance`` is the mean
``|a(mirror x) - mirror a(x)|`` over the tuples beside the mean activation: 0 for an MCN that
treats both legs alike. ``plantarflexion`` per ankle: over the tuples asking for more than
50 N m of plantarflexion (push-off), the mean torque asked and given (N m) and the share of them
beyond what the muscles can give (all fully active on that side of the joint). Ends with one JSON line.

    python benchmarks/mcn_symmetry.py [--generator models/healthy_noexo/generator.pt] [--steps 250]
    python benchmarks/mcn_symmetry.py --generator G --set env.mirror_mcn=true  # G's MCN in the mirrored frame
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf
from pd_timing import set_key  # benchmarks/: --set's dotted keys, as there

from exoplore.envs.mirror import joint_mirror
from exoplore.learn.export import load_generator
from exoplore.rollout.runner import build_eval_env

REPO = Path(__file__).resolve().parents[1]
WARMUP_STEPS = 50  # control steps left out (1 s at 50 Hz)
PUSH_OFF_NM = -50.0  # plantarflexion demands beyond this count as push-off


def relative_errors(mcn, A: torch.Tensor, b: torch.Tensor, tau: torch.Tensor) -> np.ndarray:
    """Per DoF: the MCN's relative torque error on these tuples (float64 sums)."""
    a = mcn(A.float(), (tau - b).float()).double()
    given = (A @ a.unsqueeze(-1)).squeeze(-1) + b
    return (((tau - given) ** 2).sum(0).sqrt() / (tau**2).sum(0).sqrt()).numpy()


def plantarflexion(mcn, A: torch.Tensor, b: torch.Tensor, tau: torch.Tensor, row: int) -> dict:
    """Asked against given ankle torque (N m) over the push-off tuples of one ankle row."""
    a = mcn(A.float(), (tau - b).float()).double()
    given = ((A @ a.unsqueeze(-1)).squeeze(-1) + b)[:, row]
    asked = tau[:, row]
    push = asked < PUSH_OFF_NM
    strongest = A[:, row].clamp(max=0.0).sum(-1) + b[:, row]  # every plantarflexor fully active
    return {
        "tuples": int(push.sum()),
        "asked_nm": round(float(asked[push].mean()), 1) if push.any() else None,
        "given_nm": round(float(given[push].mean()), 1) if push.any() else None,
        "beyond_muscles": round(float((asked[push] < strongest[push]).double().mean()), 3)
        if push.any()
        else None,
    }


def per_dof(names: list[str], values: np.ndarray) -> dict[str, float]:
    return {n: round(float(v), 4) for n, v in zip(names, values, strict=True)}


def measure(generator: Path, steps: int, overrides: list[str]) -> dict:
    gen = load_generator(generator)
    cfg = OmegaConf.create(gen.meta["config"])
    for item in overrides:
        set_key(cfg, item)
    env = build_eval_env(gen, cfg, batch=4, horizon_s=steps / 50.0 + 1.0, seed=0)
    env.set_params(stride_ratio=1.0, cadence_ratio=1.03, kappa=0.0, delay=0.0, phase0=np.arange(4) / 4)
    with torch.no_grad():
        td = env.rollout(steps, gen.policy_module(), break_when_any_done=False)
    tuples = td["next", "mcn"][:, WARMUP_STEPS:].reshape(-1)
    A, b, tau = (tuples[k].double() for k in ("A", "b", "tau_mcn"))
    live = A.abs().sum((-1, -2)) > 0  # zeros after a reset
    A, b, tau = A[live], b[live], tau[live]
    names = list(env.sim.leg_names)
    legs = joint_mirror(names)
    muscles = torch.as_tensor(np.asarray(env.muscle_mirror))
    rows, sign = torch.as_tensor(legs.perm), torch.as_tensor(legs.sign)
    A_m, b_m, tau_m = A[:, rows][:, :, muscles] * sign[:, None], b[:, rows] * sign, tau[:, rows] * sign
    with torch.no_grad():
        err, err_mirrored = relative_errors(gen.mcn, A, b, tau), relative_errors(gen.mcn, A_m, b_m, tau_m)
        a = gen.mcn(A.float(), (tau - b).float())
        a_m = gen.mcn(A_m.float(), (tau_m - b_m).float())
        ankles = {
            n: plantarflexion(gen.mcn, A, b, tau, names.index(n)) for n in names if n.startswith("ankle")
        }
    env.close()
    return {
        "generator": os.path.relpath(generator.resolve(), REPO),
        "mirror_mcn": bool(env.sim.mirror_mcn),
        "tuples": int(len(A)),
        "relative_torque_error": per_dof(names, err),
        "relative_torque_error_mirrored": per_dof(names, err_mirrored),
        "equivariance": round(float((a_m - a[:, muscles]).abs().mean()), 4),
        "mean_activation": round(float(a.mean()), 4),
        "plantarflexion": ankles,
    }


def main() -> dict:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--generator", type=Path, default=REPO / "models" / "healthy_noexo" / "generator.pt")
    parser.add_argument("--steps", type=int, default=250, help="control steps per sim (50 Hz)")
    parser.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="config changes (YAML)")
    args = parser.parse_args()
    if args.steps <= WARMUP_STEPS:
        raise SystemExit(f"error: --steps {args.steps} is not allowed; allowed: > {WARMUP_STEPS}")
    torch.set_num_threads(1)
    result = measure(args.generator, args.steps, args.set)
    print(f"{'leg DoF':20s} {'error':>7s} {'mirrored':>9s}")
    for name, e in result["relative_torque_error"].items():
        print(f"{name:20s} {e:7.3f} {result['relative_torque_error_mirrored'][name]:9.3f}")
    print(f"equivariance {result['equivariance']:.3f} (mean activation {result['mean_activation']:.3f})")
    for name, p in result["plantarflexion"].items():
        print(f"{name} push-off: asked {p['asked_nm']} N m, given {p['given_nm']} N m ({p['tuples']} tuples)")
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
