"""MuJoCo Warp for this model on one GPU: the go/no-go figures of docs/gpu.md in one timed run.

    python benchmarks/gpu_backend.py [--device cuda] [--worlds 1024 4096] [--time-limit 540]
        [--out outputs/gpu_backend] [--steps 100] [--control-steps 5]
    python benchmarks/gpu_backend.py --device cpu    # smoke: 2 worlds, a few steps, end to end

Each stage runs in its own process (a CUDA error such as mujoco_warp issue 1280's illegal
memory access poisons the context it happens in), bounded by what is left of ``--time-limit``:

1. ``versions``: device, NVIDIA driver, CUDA toolkit and driver, Warp, MuJoCo Warp, MuJoCo, torch;
2. ``repro_1280``: mujoco_warp issue 1280's case (``put_model`` + ``make_data`` + one ``step``,
   synchronised) on the walker's model, whose kernels the later stages reuse;
3. ``parity``: 2 worlds on the device against C MuJoCo's ``mj_forward`` at 50 recorded walking
   states of the shipped walker (the errors ``tests/integration/test_warp_backend.py`` bounds);
4. ``physics``: ``mjw.step`` physics steps/s at each ``--worlds`` from those walking states,
   without and (CUDA) with a CUDA graph, the backend's step with its host copies, and the
   device memory;
5. ``env``: control steps/s of the evaluation env (the walker's policy and MCN) on
   ``env.physics_backend=warp``, without and with a graph, for both control loops: ``numpy``
   (exoplore/envs/control_loop.py, the substeps on the host) and ``torch``
   (exoplore/envs/torch_control.py, the substeps, MCN included, on the device; keys ``torch_*``);
6. ``repro_1280_more``: the same repro on issue 1280's own model (myo-sim's myolegs, 80 tendons,
   324 wraps) and on this project's model with the exo, last because each compiles its kernels.

The walking states are recorded first, on C MuJoCo in this process. Results go to
``<out>/<stage>.json`` and ``<out>/summary.json``; the last line printed is the summary as one
JSON object. Warp's kernels are compiled on first use and cached under ``WARP_CACHE_PATH``
(default here: ~/.cache/exoplore-warp).
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.metadata
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
GENERATOR = REPO / "models" / "healthy_noexo" / "generator.pt"
STAGES = ("versions", "repro_1280", "parity", "physics", "env", "repro_1280_more")
STATE_KEYS = ("qpos", "qvel", "ctrl", "qfrc_applied")
SMOKE = {"worlds": [2], "steps": 5, "control_steps": 2}  # --device cpu defaults


# ---------------------------------------------------------------------------------- shared
def walker_config(backend: str = "mujoco", device: str = "cpu"):
    from omegaconf import OmegaConf

    from exoplore.learn.export import load_generator

    gen = load_generator(GENERATOR)
    cfg = OmegaConf.create(gen.meta["config"])
    cfg.exo.enabled, cfg.pathology = False, "healthy"
    cfg.env.physics_threads = 1
    cfg.env.physics_backend, cfg.env.physics_device = backend, device
    return gen, cfg


def walker_model(exo: bool = False):
    """The compiled model of the walker's config (with the exo: the project's full model)."""
    from exoplore.config import train_config
    from exoplore.sim.model import build_model

    typed = train_config(walker_config()[1])
    return build_model(typed.model, dataclasses.replace(typed.exo, enabled=exo)).model


def record_walk(path: Path, warmup_steps: int = 50, substeps: int = 50) -> None:
    """qpos, qvel, ctrl, qfrc_applied before each of ``substeps`` physics steps of 2 walking sims
    (start phases 0 and 0.5, reference gait) after ``warmup_steps`` control steps, on C MuJoCo."""
    from exoplore.rollout.runner import build_eval_env

    gen, cfg = walker_config()
    env = build_eval_env(gen, cfg, batch=2, horizon_s=5.0, seed=0)
    env.set_params(stride_ratio=1.0, cadence_ratio=1.0, phase0=np.array([0.0, 0.5]), kappa=0.0, delay=0.0)
    backend, policy = env.sim.backend, gen.policy_module()
    td = env.reset()
    for _ in range(warmup_steps):
        td = env.step(policy(td))["next"]
    frames, step = [], backend.step

    def recording_step(ctrl=None, nstep=1):
        if ctrl is not None:
            backend.ctrl[:] = ctrl
        frames.append([getattr(backend, key).copy() for key in STATE_KEYS])
        return step(None, nstep)

    backend.step = recording_step
    for _ in range(substeps // env.sim.substeps):
        td = env.step(policy(td))["next"]
    env.close()
    np.savez(path, **{key: np.array([f[i] for f in frames]) for i, key in enumerate(STATE_KEYS)})


def sync(device: str) -> None:
    import warp as wp

    wp.synchronize_device(device)


def memory(device: str) -> dict:
    import warp as wp

    if not device.startswith("cuda"):
        return {}
    dev = wp.get_device(device)
    return {
        "device_total_gib": round(dev.total_memory / 2**30, 2),
        "device_free_gib": round(dev.free_memory / 2**30, 2),
        "mempool_high_gib": round(wp.get_mempool_used_mem_high(device) / 2**30, 3),
    }


# ---------------------------------------------------------------------------------- stages
def stage_versions(args) -> dict:
    import mujoco
    import torch
    import warp as wp

    wp.init()
    out = {
        "device": args.device,
        "device_name": wp.get_device(args.device).name,
        "warp": wp.__version__,
        "mujoco_warp": importlib.metadata.version("mujoco-warp"),
        "mujoco": mujoco.__version__,
        "torch": torch.__version__,
        "cuda_toolkit": ".".join(map(str, wp.get_cuda_toolkit_version())),
    }
    if args.device.startswith("cuda"):
        out["cuda_driver"] = ".".join(map(str, wp.get_cuda_driver_version()))
        query = ["nvidia-smi", "--query-gpu=name,driver_version,memory.total", "--format=csv,noheader"]
        try:
            out["nvidia_smi"] = subprocess.run(
                query, capture_output=True, text=True, timeout=30
            ).stdout.strip()
        except (OSError, subprocess.TimeoutExpired) as err:
            out["nvidia_smi"] = f"unavailable: {err}"
    return out


def _repro(args, stage: str, cases: dict) -> dict:
    """put_model + make_data + one step of each model, synchronised; the file is rewritten after
    each case, so a case that runs into the time limit leaves the earlier ones."""
    import mujoco
    import mujoco_warp as mjw
    import warp as wp

    out = {}
    for name, build in cases.items():
        m = build()
        row = {"nu": m.nu, "ntendon": m.ntendon, "nwrap": m.nwrap, "nworld": max(args.worlds)}
        t0 = time.perf_counter()
        try:
            with wp.ScopedDevice(args.device):
                mw = mjw.put_model(m)
                d = mjw.make_data(m, nworld=row["nworld"])
                mjw.step(mw, d)
                sync(args.device)
            row["ok"] = bool(np.isfinite(d.qpos.numpy()).all())
        except Exception as err:  # the outcome is the figure: record it, as the issue did
            row["ok"], row["error"] = False, f"{type(err).__name__}: {err}"
        row["seconds"] = round(time.perf_counter() - t0, 1)  # the first call compiles the kernels
        row["mujoco"] = mujoco.__version__
        out[name] = row
        (args.out / f"{stage}.json").write_text(json.dumps(out, indent=1))
    return out


def stage_repro_1280(args) -> dict:
    """The walker's model (the one benchmarked below: its kernels compile once, here)."""
    return _repro(args, "repro_1280", {"exoplore_walker": walker_model})


def stage_repro_1280_more(args) -> dict:
    """Issue 1280's own model, myo-sim's myolegs, and this project's model with the exo (each
    compiles its own kernels, so they come after the figures)."""
    import myo_sim

    cases = {
        "myolegs": lambda: myo_sim.load_spec("myolegs").compile(),
        "exoplore_exo": lambda: walker_model(True),
    }
    return _repro(args, "repro_1280_more", cases)


def stage_parity(args) -> dict:
    import mujoco

    from exoplore.sim.physics import DEFAULT_FIELDS
    from exoplore.sim.physics_warp import WarpBackend

    rec = dict(np.load(args.out / "walk_states.npz"))
    m = walker_model()
    b = WarpBackend(m, 2, args.device, fields=(*DEFAULT_FIELDS, "ten_length", "qacc"))
    kinds = {int(mujoco.mjtSensor.mjSENS_TOUCH), int(mujoco.mjtSensor.mjSENS_CONTACT)}
    cols = np.concatenate(
        [
            np.arange(m.sensor_adr[s], m.sensor_adr[s] + m.sensor_dim[s])
            for s in range(m.nsensor)
            if int(m.sensor_type[s]) in kinds
        ]
    )
    errors: dict[str, float] = {}

    def note(name: str, err: float) -> None:
        errors[name] = max(errors.get(name, 0.0), float(err))

    for k in range(len(rec["qpos"])):
        b.reset(None, rec["qpos"][k], rec["qvel"][k])
        ref = []
        for i in range(2):
            d = mujoco.MjData(m)
            for key in STATE_KEYS:
                getattr(d, key)[:] = rec[key][k, i]
            mujoco.mj_forward(m, d)
            ref.append(d)
        got = {
            "ten_length": b.field("ten_length").copy(),
            "qfrc_bias": b.qfrc_bias.copy(),
            "M": b.mass_matrix_csr().copy(),
        }
        b.qfrc_applied[:] = rec["qfrc_applied"][k]
        b.step(rec["ctrl"][k])
        got |= {"actuator_force": b.field("actuator_force"), "contact": b.field("sensordata")[:, cols]}
        for name, arr in got.items():
            want = np.array([d.sensordata[cols] if name == "contact" else getattr(d, name) for d in ref])
            note(name, np.abs(arr - want).max() / max(np.abs(want).max(), 1.0))
        for d, qacc in zip(ref, b.field("qacc"), strict=True):  # qacc as the torque error it amounts to
            force = np.zeros(m.nv)
            mujoco.mj_mulM(m, d, force, qacc - d.qacc)
            note(
                "qacc",
                np.abs(force).max() / max(np.abs(d.qfrc_actuator).max(), np.abs(d.qfrc_constraint).max()),
            )
    return {
        "states": int(len(rec["qpos"])),
        "worlds": 2,
        "scaled_max_error": {k: float(f"{v:.2e}") for k, v in errors.items()},
    }


def _walking_data(m, nworld: int, rec: dict, device: str):
    """MuJoCo Warp Data of ``nworld`` worlds at the recorded walking states (tiled), forward run."""
    import mujoco_warp as mjw
    import warp as wp

    from exoplore.sim.physics_warp import NCONMAX, NJMAX

    with wp.ScopedDevice(device):
        mw = mjw.put_model(m)
        d = mjw.make_data(m, nworld=nworld, nconmax=NCONMAX, njmax=NJMAX)
        flat = {key: rec[key].reshape(-1, rec[key].shape[-1]) for key in STATE_KEYS}
        pick = np.arange(nworld) % len(flat["qpos"])
        for key in STATE_KEYS:
            getattr(d, key).assign(flat[key][pick].astype(np.float32))
        mjw.forward(mw, d)
        sync(device)
    return mw, d


def _rate(fn, n_calls: int, device: str) -> float:
    fn()  # warm: compiles, allocates
    sync(device)
    t0 = time.perf_counter()
    for _ in range(n_calls):
        fn()
    sync(device)
    return n_calls / (time.perf_counter() - t0)


def stage_physics(args) -> dict:
    import mujoco_warp as mjw
    import warp as wp

    from exoplore.sim.physics_warp import WarpBackend

    rec = dict(np.load(args.out / "walk_states.npz"))
    m = walker_model()
    out = {}
    for n in args.worlds:
        row = {}
        mw, d = _walking_data(m, n, rec, args.device)
        with wp.ScopedDevice(args.device):
            row["steps_per_s"] = round(n * _rate(lambda mw=mw, d=d: mjw.step(mw, d), args.steps, args.device))
            if args.device.startswith("cuda"):
                with wp.ScopedCapture() as capture:
                    mjw.step(mw, d)
                graph = capture.graph
                row["graph_steps_per_s"] = round(
                    n * _rate(lambda g=graph: wp.capture_launch(g), args.steps, args.device)
                )
            row["finite"] = bool(np.isfinite(d.qpos.numpy()).all())
            row["overflow"] = int(np.bitwise_or.reduce(d.overflow.numpy()))
        row |= memory(args.device)
        del mw, d
        b = WarpBackend(m, n, args.device)
        pick = np.arange(n) % (2 * len(rec["qpos"]))
        b.reset(None, rec["qpos"].reshape(-1, m.nq)[pick], rec["qvel"].reshape(-1, m.nv)[pick])
        row["backend_steps_per_s"] = round(n * _rate(lambda b=b: b.step(), args.steps, args.device))
        if args.device.startswith("cuda"):
            b.use_graph = True
            row["backend_graph_steps_per_s"] = round(n * _rate(lambda b=b: b.step(), args.steps, args.device))
        out[str(n)] = row
        del b
    return out


def stage_env(args) -> dict:
    import torch

    from exoplore.rollout.runner import build_eval_env

    torch.set_num_threads(min(os.cpu_count() or 1, 8))
    out = {}
    for n in args.worlds:
        row = {}
        for loop in ("numpy", "torch"):  # env.control_loop: substeps on the host / on the device
            gen, cfg = walker_config("warp", args.device)
            cfg.env.control_loop = loop
            env = build_eval_env(gen, cfg, batch=n, horizon_s=10.0, seed=0)
            if loop == "torch":  # the MCN and metabolic model where the physics is
                device = env.sim.backend.device
                env.sim.activation_fn.mcn.to(device)
                if env.sim.mee_fn is not None:
                    env.sim.mee_fn.model.to(device)
            n_phases = np.linspace(0.0, 1.0, n, endpoint=False)
            env.set_params(stride_ratio=1.0, cadence_ratio=1.0, phase0=n_phases, kappa=0.0, delay=0.0)
            policy = gen.policy_module()
            prefix = "" if loop == "numpy" else "torch_"
            for graph in (False, True) if args.device.startswith("cuda") else (False,):
                env.sim.backend.use_graph = graph
                td = env.reset()
                td = env.step(policy(td))["next"]  # warm
                t0 = time.perf_counter()
                for _ in range(args.control_steps):
                    td = env.step(policy(td))["next"]
                rate = n * args.control_steps / (time.perf_counter() - t0)
                suffix = "_graph" if graph else ""
                row[f"{prefix}control_steps_per_s{suffix}"] = round(rate, 1)
                row[f"{prefix}up_after{suffix}"] = int((~td["done"].squeeze(-1)).sum())
            row |= {f"{prefix}{k}": v for k, v in memory(env.sim.backend.device).items()}
            env.close()
        out[str(n)] = row
    return out


# ---------------------------------------------------------------------------------- driver
def parse(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--device", default="cuda", help="cuda, cuda:<i> or cpu (cpu: a smoke run)")
    p.add_argument("--worlds", type=int, nargs="+", help="world counts (default 1024 4096; cpu: 2)")
    p.add_argument("--steps", type=int, help="timed physics steps per figure (default 100; cpu: 5)")
    p.add_argument("--control-steps", type=int, help="timed env control steps (default 5; cpu: 2)")
    p.add_argument("--time-limit", type=float, default=540.0, help="seconds for the whole run")
    p.add_argument("--out", type=Path, default=REPO / "outputs" / "gpu_backend")
    p.add_argument("--stage", choices=STAGES, help=argparse.SUPPRESS)  # one stage, in a child process
    args = p.parse_args(argv)
    if not (args.device == "cpu" or args.device == "cuda" or args.device.startswith("cuda:")):
        p.error(f"--device={args.device!r} is not allowed; allowed: cuda, cuda:<index>, cpu")
    cpu = args.device == "cpu"
    args.worlds = args.worlds or (SMOKE["worlds"] if cpu else [1024, 4096])
    args.steps = args.steps or (SMOKE["steps"] if cpu else 100)
    args.control_steps = args.control_steps or (SMOKE["control_steps"] if cpu else 5)
    for key in ("steps", "control_steps", "time_limit"):
        if getattr(args, key) <= 0:
            p.error(f"--{key.replace('_', '-')}={getattr(args, key)} is not allowed; allowed: > 0")
    if min(args.worlds) < 1:
        p.error(f"--worlds={args.worlds} is not allowed; allowed: integers >= 1")
    return args


def run_stage(args) -> None:
    os.environ.setdefault("WARP_CACHE_PATH", str(Path.home() / ".cache" / "exoplore-warp"))
    import warp as wp

    wp.config.quiet = True
    result = globals()[f"stage_{args.stage}"](args)
    (args.out / f"{args.stage}.json").write_text(json.dumps(result, indent=1))


def main(argv=None) -> dict:
    args = parse(argv)
    if args.stage:
        run_stage(args)
        return {}
    start = time.perf_counter()
    args.out.mkdir(parents=True, exist_ok=True)
    summary = {"device": args.device, "worlds": args.worlds, "out": os.path.relpath(args.out, REPO)}
    for stage in STAGES:
        (args.out / f"{stage}.json").unlink(missing_ok=True)  # no figure of an earlier run is reported
    record_walk(args.out / "walk_states.npz")
    base = [
        sys.executable,
        __file__,
        "--device",
        args.device,
        "--out",
        str(args.out),
        "--worlds",
        *map(str, args.worlds),
    ]
    base += ["--steps", str(args.steps), "--control-steps", str(args.control_steps)]
    for stage in STAGES:
        left = args.time_limit - (time.perf_counter() - start)
        if left < 10:
            summary[stage] = {"skipped": "time limit reached"}
            continue
        t0 = time.perf_counter()
        try:
            proc = subprocess.run([*base, "--stage", stage], capture_output=True, text=True, timeout=left)
            result_file = args.out / f"{stage}.json"
            if proc.returncode == 0 and result_file.exists():
                summary[stage] = json.loads(result_file.read_text())
            else:
                summary[stage] = {"error": f"exit {proc.returncode}: {proc.stderr.strip()[-600:]}"}
        except subprocess.TimeoutExpired:
            result_file = args.out / f"{stage}.json"
            summary[stage] = json.loads(result_file.read_text()) if result_file.exists() else {}
            summary[stage]["error"] = f"timed out at the time limit ({args.time_limit:.0f} s)"
        print(f"{stage}: {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    summary["wall_s"] = round(time.perf_counter() - start, 1)
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1))
    print(json.dumps(summary))
    return summary


if __name__ == "__main__":
    main()
