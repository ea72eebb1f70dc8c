"""Learning curve of the healthy gait data generator on this machine (issues #6, #12).

Trains PoseNet (PPO) + MCN with ``exo=none pathology=healthy`` for a fixed wall-clock budget
and prints, per iteration, the mean episode length (finished and running episodes), the root
assist's level, forward-velocity error and MCN relative torque error; the last line is one
JSON object with, besides start/end values, the wall time and control steps to the first
iteration with a 10 s mean episode length (with any assist, and with the assist off). It
writes a normal run dir (checkpoints, CSV logs, export) under ``outputs/benchmarks/learning/``
and a PNG of the curves.

    python benchmarks/learning.py --minutes 180 experiment=workstation [override ...]
    python benchmarks/learning.py --from-run outputs/walker/main   # the same figures from a run's logs

Overrides are Hydra overrides of ``conf/train.yaml`` (e.g. ``ppo.lr=1e-4 env.num_envs=32``).
``--from-run`` reads a training run's CSV logs instead of training (wall time = the sum of its
logged collect + learn times), so a long background training is its own benchmark.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import time
from pathlib import Path

import matplotlib
import torch
from hydra import compose, initialize_config_dir

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from exoplore.apps.common import prepare  # noqa: E402
from exoplore.config import config_dict  # noqa: E402
from exoplore.learn.trainer import Trainer  # noqa: E402
from exoplore.learn.training_env import make_training_env  # noqa: E402
from exoplore.tracking import Tracker  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
BASE = ["exo=none", "pathology=healthy", "logger=csv", "checkpoint_every=10"]
TARGET_S = 10.0  # mean episode length the issue asks for
COLUMNS = {  # row key -> CSV metric(s) under logs/scalars (first found wins: older runs' names)
    "ep_len_s": ("train/episode_length_all_s", "assist/mean_episode_s", "train/episode_length_s"),
    "assist": ("assist/level",),
    "vel_err": ("train/velocity_error",),
    "mcn_err": ("mcn/relative_torque_error",),
    "reward": ("train/reward",),
    "collect_s": ("time/collect_s",),
    "learn_s": ("time/learn_s",),
    "env_steps": ("frames",),
}


def window_mean(values: list[float], k: int) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return sum(finite[:k]) / len(finite[:k]) if finite else math.nan


def row_of(it: int, frames: int, wall_s: float, m: dict) -> dict:
    return {
        "iter": it,
        "env_steps": frames,
        "wall_s": wall_s,
        "ep_len_s": m.get("train/episode_length_all_s", math.nan),
        "assist": m.get("assist/level", 0.0),
        "vel_err": m.get("train/velocity_error", math.nan),
        "mcn_err": m.get("mcn/relative_torque_error", math.nan),
        "reward": m["train/reward"],
    }


def rows_from_run(run_dir: Path) -> list[dict]:
    """Per-iteration rows from a run's CSV logs (``<step>,<value>`` files)."""
    scalars = run_dir / "logs" / "scalars"
    if not scalars.is_dir():
        raise SystemExit(
            f"error: --from-run {run_dir}: no logs/scalars there (a train.py run dir with logger=csv)"
        )
    series = {}
    for key, names in COLUMNS.items():
        for name in names:
            path = scalars / f"{name}.csv"
            if path.is_file():
                with path.open() as f:
                    series[key] = {int(float(a)): float(b) for a, b in csv.reader(f)}
                break
    iters = sorted(series.get("reward", {}))
    rows, wall = [], 0.0
    for it in iters:
        get = {k: v.get(it, math.nan) for k, v in series.items()}
        wall += get.get("collect_s", 0.0) + get.get("learn_s", 0.0)
        rows.append(
            {
                "iter": it,
                "env_steps": int(get.get("env_steps", 0)),
                "wall_s": wall,
                "ep_len_s": get.get("ep_len_s", math.nan),
                "assist": get.get("assist", 0.0),
                "vel_err": get.get("vel_err", math.nan),
                "mcn_err": get.get("mcn_err", math.nan),
                "reward": get.get("reward", math.nan),
            }
        )
    return rows


def first_reaching(rows: list[dict], unassisted: bool) -> dict | None:
    """The first row with a mean episode length >= TARGET_S; ``unassisted``: the first such row
    after the assist is off *and* the length has dropped below TARGET_S since (it counts each
    sim's last finished or running episode, so the rows right after the switch-off still show
    episodes that began with the assist on)."""
    armed = not unassisted
    for r in rows:
        if unassisted:
            if r["assist"] > 0:
                armed = False
                continue
            armed = armed or r["ep_len_s"] < TARGET_S
        if armed and r["ep_len_s"] >= TARGET_S:
            return r
    return None


def train_rows(args) -> list[dict]:
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        composed = compose("train", overrides=BASE + args.overrides)
    cfg = prepare(composed)
    torch.manual_seed(cfg.seed)
    args.out.mkdir(parents=True, exist_ok=True)
    env = make_training_env(cfg)
    rows = []
    start = time.perf_counter()
    with Tracker(cfg.logger, args.out, config=config_dict(cfg), run_name="learning-benchmark") as tracker:
        trainer = Trainer(cfg, env, args.out, tracker, progress=False)
        print(HEADER)
        while time.perf_counter() - start < 60.0 * args.minutes and trainer.iteration < cfg.iterations:
            m = trainer.step()
            rows.append(row_of(trainer.iteration, trainer.frames, time.perf_counter() - start, m))
            print(fmt(rows[-1]), flush=True)
        trainer.save()
        trainer.export()
        trainer.close()
    return rows


HEADER = "iter  env_steps   wall_s  ep_len_s  assist  vel_err  mcn_err  reward"


def fmt(r: dict) -> str:
    return (
        f"{r['iter']:4d} {r['env_steps']:10d} {r['wall_s']:8.0f} {r['ep_len_s']:9.2f} {r['assist']:7.3f} "
        f"{r['vel_err']:8.3f} {r['mcn_err']:8.3f} {r['reward']:7.3f}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--minutes", type=float, default=40.0, help="wall-clock training budget")
    parser.add_argument("--out", type=Path, default=REPO / "outputs" / "benchmarks" / "learning")
    parser.add_argument(
        "--from-run", type=Path, default=None, help="summarise an existing run dir's logs instead of training"
    )
    parser.add_argument("overrides", nargs="*", help="Hydra overrides of conf/train.yaml")
    args = parser.parse_args()
    if args.from_run is not None:
        rows = rows_from_run(args.from_run)
        print(HEADER)
        for r in rows:
            print(fmt(r))
        args.out = args.from_run
    else:
        rows = train_rows(args)
    if not rows:
        raise SystemExit("error: no iterations to summarise")

    fig, axes = plt.subplots(1, 4, figsize=(15, 3.2))
    for ax, key, label in zip(
        axes,
        ("ep_len_s", "assist", "vel_err", "mcn_err"),
        ("mean episode length [s]", "root assist level", "|v - v_des| [m/s]", "MCN relative torque error"),
        strict=True,
    ):
        ax.plot([r["env_steps"] / 1e6 for r in rows], [r[key] for r in rows])
        ax.set_xlabel("control steps [millions]")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(args.out / "learning_curve.png", dpi=120)

    # Start = the first iteration (the untrained generator); end = mean of the last k iterations.
    k = max(1, min(5, len(rows) // 4))
    reach, reach_free = first_reaching(rows, False), first_reaching(rows, True)
    summary = {
        "env_steps": rows[-1]["env_steps"],
        "wall_s": round(rows[-1]["wall_s"], 1),
        "time_to_10s_s": None if reach is None else round(reach["wall_s"], 1),
        "steps_to_10s": None if reach is None else reach["env_steps"],
        "time_to_10s_unassisted_s": None if reach_free is None else round(reach_free["wall_s"], 1),
        "assist_end": round(rows[-1]["assist"], 4),
        "episode_len_start_s": round(window_mean([r["ep_len_s"] for r in rows], 1), 3),
        "episode_len_first5_s": round(window_mean([r["ep_len_s"] for r in rows], k), 3),
        "episode_len_end_s": round(window_mean([r["ep_len_s"] for r in rows][::-1], k), 3),
        "vel_err_end": round(window_mean([r["vel_err"] for r in rows][::-1], k), 4),
        "mcn_torque_rel_err_end": round(window_mean([r["mcn_err"] for r in rows][::-1], k), 4),
    }
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
