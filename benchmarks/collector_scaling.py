"""Collection rate and per-iteration overhead of each collector (issue 27).

    python benchmarks/collector_scaling.py [--n 8] [--frames 512] [--iterations 3] [overrides ...]

One training configuration (the paper's networks, exo on, healthy, ``--n`` sims, ``--frames``
control steps per iteration, one physics thread per env, one torch thread), trained by a real
:class:`exoplore.learn.trainer.Trainer` on each collector in turn: ``local``, ``processes`` at 1
and 2 workers, ``ray`` at 1 and 2 workers (Ray: a local cluster of this machine's cores,
started once by the benchmark, not counted). Per collector, after one warm-up iteration, the
mean over ``--iterations`` of:

- ``collect_s``: the wall time of one batch (what the trainer logs as ``time/collect_s``); for a
  remote collector it includes ``sync_s``, the push of the policy weights and the central
  state (MCN, curriculum, assist, samplers) to every worker;
- ``steps_per_s``: batch frames / ``collect_s``; ``efficiency``: that rate over ``workers`` times
  the local rate (1.0: every worker as fast as the local collector);
- ``overhead_s``: ``collect_s`` minus the slowest worker's own rollout time for that batch
  (``WorkerCollector.rollout_s``, measured inside the worker over the same interval): the
  collector's own cost per iteration (weights and state out, the batch back, the process or
  actor round trip), whatever the load does to the stepping itself;
- ``learn_s``: the PPO + MCN update (it stays in the trainer's process on every collector);
  ``paper_batch_mb``: what one paper-size batch weighs, i.e. what the workers send back each
  iteration.

``projection`` applies these to a paper-scale training (``--paper-iterations`` of
``--paper-frames``) on C cores, one Ray worker per core: per iteration
``frames / (C * rate_per_core) + overhead(C) + update``, with rate_per_core the local rate of
one physics thread, overhead(C) between the larger measured Ray overhead (1 or 2 workers),
held flat, and the 1-worker overhead plus (C - 1) times its growth from 1 to 2 workers, and
update one timed PPO + MCN update of a paper-size batch (``paper_update_s``: copies of a
collected batch, the paper's minibatches; the learner is one process, more workers do not
shorten it). An extrapolation from 2 cores: the docs say what it leaves out.

The last line is one JSON object. Time it on a quiet machine: shared cores move every figure.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import torch
from train_throughput import Stopwatch  # the same timer (benchmarks/ is on sys.path when run)

CONF = Path(__file__).resolve().parents[1] / "conf"
SETTINGS = [("local", 1), ("processes", 1), ("processes", 2), ("ray", 1), ("ray", 2)]
PROJECT_CORES = (2, 8, 32, 128, 512)


def compose(overrides: list[str]):
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    from exoplore.apps.common import prepare

    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = hydra_compose("train", ["exo=gems", "pathology=healthy", "logger=none", *overrides])
    return prepare(cfg)  # validates, sets torch threads and types the config as train.py does


def measure(cfg, iterations: int, batches: list | None = None) -> dict[str, float]:
    """One collector: start-up, one warm-up iteration, then the timed ones (their batches are
    appended to ``batches`` if given)."""
    from exoplore.learn.collectors import RemoteCollector
    from exoplore.learn.trainer import Trainer
    from exoplore.learn.training_env import make_training_env

    torch.manual_seed(int(cfg.seed))
    env = make_training_env(cfg)
    with tempfile.TemporaryDirectory() as run_dir:
        t0 = time.perf_counter()
        trainer = Trainer(cfg, env, run_dir, progress=False, resume=None)
        startup = time.perf_counter() - t0
        try:
            trainer.step()  # warm-up: the first batch also starts the workers' envs
            remote = isinstance(trainer.collector, RemoteCollector)
            sync = Stopwatch(trainer.collector, "sync") if remote else None
            if batches is not None:
                update = trainer._update
                trainer._update = lambda batch: (batches.append(batch.clone()), update(batch))[1]
            rows = []
            for _ in range(iterations):
                rows.append(trainer.step())
                worker = max(trainer.collector.inner.map_fn("rollout_s")) if remote else None
                rows[-1]["worker_s"] = rows[-1]["time/collect_s"] if worker is None else worker
        finally:
            trainer.close(close_env=False)
    env.close()
    mean = lambda key: sum(r[key] for r in rows) / len(rows)  # noqa: E731
    return {
        "startup_s": startup,
        "collect_s": mean("time/collect_s"),
        "sync_s": 0.0 if sync is None else sync.total / iterations,
        "overhead_s": mean("time/collect_s") - mean("worker_s"),
        "learn_s": mean("time/learn_s"),
    }


def paper_update_s(base: list[str], batch, paper_frames: int) -> float:
    """One PPO + MCN update of a paper-size batch (copies of a collected one, the paper's
    minibatches), timed after a warm-up update: the learner's share of a paper iteration."""
    from exoplore.learn.trainer import Trainer
    from exoplore.learn.training_env import make_training_env

    reps = paper_frames // batch.numel()
    big = torch.cat([batch] * reps, 0)
    overrides = [f"ppo.frames_per_batch={paper_frames}", "ppo.minibatch_size=1024", "mcn.minibatch_size=1024"]
    cfg = compose([*base, *overrides, "collector=local"])
    env = make_training_env(cfg)
    with tempfile.TemporaryDirectory() as run_dir:
        trainer = Trainer(cfg, env, run_dir, progress=False, resume=None)
        try:
            trainer._update(big)
            t0 = time.perf_counter()
            trainer._update(big)
            return time.perf_counter() - t0
        finally:
            trainer.close(close_env=False)
            env.close()


def projection(results: list[dict], paper_frames: int, paper_iterations: int) -> list[dict]:
    """Paper-scale seconds per iteration and hours on C cores, one Ray worker per core (module
    docstring): the overhead between its two bounds, flat (``low``) or growing with every
    worker as from 1 to 2 workers (``high``: pushes and transfers one after another)."""
    local = next(r for r in results if r["collector"] == "local")
    ray = {r["workers"]: r for r in results if r["collector"] == "ray"}
    base, flat = ray[1]["overhead_s"], max(ray[1]["overhead_s"], ray[2]["overhead_s"])
    per_worker = max(ray[2]["overhead_s"] - ray[1]["overhead_s"], 0.0)
    update = local["paper_update_s"]
    rate = local["steps_per_s"]  # one physics thread: the rate of one core
    out = []
    for cores in PROJECT_CORES:
        collect = paper_frames / (cores * rate)
        low, high = collect + flat + update, collect + base + (cores - 1) * per_worker + update
        out.append(
            {
                "cores": cores,
                "collect_s": collect,
                "overhead_s": [flat, base + (cores - 1) * per_worker],
                "update_s": update,
                "iteration_s": [low, high],
                "hours": [low * paper_iterations / 3600, high * paper_iterations / 3600],
            }
        )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n", type=int, default=8, help="simulations (split over the workers)")
    parser.add_argument("--frames", type=int, default=512, help="control steps per iteration")
    parser.add_argument("--iterations", type=int, default=3, help="timed iterations per collector")
    parser.add_argument("--paper-frames", type=int, default=8192)
    parser.add_argument("--paper-iterations", type=int, default=10005)
    parser.add_argument("overrides", nargs="*", help="extra key=value overrides of conf/train.yaml")
    args = parser.parse_args()
    base = [
        f"env.num_envs={args.n}",
        f"ppo.frames_per_batch={args.frames}",
        f"ppo.minibatch_size={min(args.frames, 1024)}",
        f"mcn.minibatch_size={min(args.frames, 1024)}",
        "env.physics_threads=1",
        "update_threads=1",
        "torch_threads=1",
        "collector.cpus_per_worker=1",
        *args.overrides,
    ]
    import ray

    load0 = os.getloadavg()[0]
    ray.init(num_cpus=os.cpu_count(), include_dashboard=False, log_to_driver=False)
    try:
        results, batches = [], []
        for backend, workers in SETTINGS:
            cfg = compose([*base, f"collector={backend}", f"collector.workers={workers}"])
            keep = batches if backend == "local" else None
            row = {"collector": backend, "workers": workers, **measure(cfg, args.iterations, keep)}
            results.append(row)
            print(row, flush=True)
    finally:
        ray.shutdown()
    local = results[0]
    for row in results:
        row["steps_per_s"] = args.frames / row["collect_s"]
        row["efficiency"] = row["steps_per_s"] / (row["workers"] * args.frames / local["collect_s"])
    local["paper_update_s"] = paper_update_s(base, batches[-1], args.paper_frames)
    local["paper_batch_mb"] = batches[-1].bytes() / 1e6 * args.paper_frames / batches[-1].numel()
    proj = projection(results, args.paper_frames, args.paper_iterations)
    for p in proj:
        (low, high), (h_low, h_high) = p["iteration_s"], p["hours"]
        print(f"{p['cores']:>4} cores: {low:.1f}-{high:.1f} s/iteration, {h_low:.0f}-{h_high:.0f} h")
    print(
        json.dumps(
            {
                "n": args.n,
                "frames_per_batch": args.frames,
                "iterations": args.iterations,
                "cores": os.cpu_count(),
                "load_avg": [load0, os.getloadavg()[0]],  # 1-minute load at the start and end
                "results": results,
                "projection": proj,
            }
        )
    )


if __name__ == "__main__":
    main()
