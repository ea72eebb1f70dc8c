"""Would several env processes beat one? The same N sims as one process with every physics
thread, or as P processes of N/P sims with one physics thread each (issue #14's "two collector
processes", measured before building it into the trainer).

    python benchmarks/env_processes.py [--n 64] [--procs 2] [--steps 40] [--rounds 2]

Each process builds the training env (conf/train.yaml, exo on, healthy; zero residual, the
untrained MCN in the loop, fallen sims auto-reset), warms up, waits at a barrier, then times
``--steps`` control steps; the figure is all sims' control steps over the slowest process's
time. The layouts alternate for ``--rounds``, so a drifting machine hits both. One process of
one thread each is what a TorchRL ``ParallelEnv`` of P workers would run, minus its transfers.
The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch  # noqa: E402
from env_throughput import config  # noqa: E402  (benchmarks/ is the script's directory)

from exoplore.config import resolve_threads  # noqa: E402
from exoplore.learn.training_env import make_training_env  # noqa: E402


def _worker(n: int, threads: int, steps: int, barrier, out) -> None:
    torch.set_num_threads(1)
    env = make_training_env(config(threads), num_envs=n)
    td = env.reset()
    action = torch.zeros(n, env.act_dim)
    for _ in range(3):
        _, td = env.step_and_maybe_reset(td.set("action", action))
    barrier.wait()
    t0 = time.perf_counter()
    for _ in range(steps):
        _, td = env.step_and_maybe_reset(td.set("action", action))
    out.put(time.perf_counter() - t0)


def control_steps_per_s(procs: int, n: int, threads: int, steps: int) -> float:
    ctx = mp.get_context("fork")
    barrier, out = ctx.Barrier(procs), ctx.Queue()
    args = (n // procs, threads, steps, barrier, out)
    workers = [ctx.Process(target=_worker, args=args) for _ in range(procs)]
    for w in workers:
        w.start()
    seconds = [out.get() for _ in workers]
    for w in workers:
        w.join()
    return n * steps / max(seconds)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n", type=int, default=64)
    parser.add_argument("--procs", type=int, default=2)
    parser.add_argument("--steps", type=int, default=40)
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    if args.procs < 2 or args.n % args.procs:
        parser.error(f"--procs {args.procs} must be >= 2 and divide --n {args.n}")
    cores = resolve_threads("auto")
    single, multi = [], []
    for r in range(args.rounds):
        single.append(control_steps_per_s(1, args.n, cores, args.steps))
        multi.append(control_steps_per_s(args.procs, args.n, 1, args.steps))
        print(
            f"round {r}: 1 process x {args.n} sims x {cores} threads {single[-1]:,.0f}; "
            f"{args.procs} processes x {args.n // args.procs} sims x 1 thread {multi[-1]:,.0f} "
            "control steps/s"
        )
    gain = sum(multi) / sum(single)
    print(f"{args.procs} processes / 1 process: {gain:.2f}x")
    print(
        json.dumps(
            {
                "n_sims": args.n,
                "procs": args.procs,
                "one_process_control_steps_per_s": [round(x, 1) for x in single],
                "multi_process_control_steps_per_s": [round(x, 1) for x in multi],
                "gain": round(gain, 3),
            }
        )
    )


if __name__ == "__main__":
    main()
