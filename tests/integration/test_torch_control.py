"""The torch control step (exoplore/envs/torch_control.py) against the numpy one on the same states.

Two copies of one env run in lockstep from the same reset under the same deterministic policy:
one steps with the numpy control loop, the other (``env.control_loop=torch``) with
:class:`TorchControlLoop` on torch views of its C MuJoCo arrays. Both are float64 except the MCN
(float32 in both), so they agree to rounding: the step outputs, the states, the exo controller and
the observations. Two generators cover the options: the walker (exo off, absolute damping) and
the crouch generator (exo on at 8 N m / 0.25 s, per-sim muscle parameters at three severities,
tracking damping, mirrored MCN).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from exoplore.envs.torch_control import TorchControlLoop
from exoplore.learn.export import load_generator
from exoplore.rollout.runner import build_eval_env

REPO = Path(__file__).resolve().parents[2]
PHASES = np.array([0.0, 0.25, 0.5, 0.75])
STEPS = 25  # control steps compared (0.5 s of walking)


def env_pair(name: str):
    gen = load_generator(REPO / "models" / name / "generator.pt")
    cfg = OmegaConf.create(gen.meta["config"])
    cfg.env.physics_threads = 1
    params = dict(stride_ratio=1.0, cadence_ratio=1.0, phase0=PHASES, kappa=0.0, delay=0.0)
    if cfg.exo.enabled:
        params.update(kappa=8.0, delay=0.25)
    envs = []
    for loop in ("numpy", "torch"):
        cfg.env.control_loop = loop
        env = build_eval_env(gen, cfg, batch=len(PHASES), horizon_s=5.0, seed=0)
        healthy = env.sim.pathology is None or env.sim.pathology.preset.kind == "none"
        severity = None if healthy else np.array([0.55, 0.55, 0.775, 1.0])
        env.set_params(**params, **({} if severity is None else {"severity": severity}))
        envs.append(env)
    return gen, envs


def scaled(got: np.ndarray, want: np.ndarray) -> float:
    return float(np.abs(got - want).max() / max(np.abs(want).max(), 1.0))


@pytest.mark.parametrize("name", ["healthy_noexo", "pathology_crouch"])
def test_the_torch_control_step_equals_the_numpy_one(name):
    torch.set_num_threads(1)
    gen, (ref, dev) = env_pair(name)
    assert ref.sim._torch_loop is None and isinstance(dev.sim._torch_loop, TorchControlLoop)
    outputs = []
    numpy_step, torch_step = ref.sim.control_step, dev.sim.control_step

    def record(step, k):
        def run(action):
            out = step(action)
            outputs.append((k, out))
            return out

        return run

    ref.sim.control_step, dev.sim.control_step = record(numpy_step, 0), record(torch_step, 1)
    policy = gen.policy_module()
    td_ref, td_dev = ref.reset(), dev.reset()
    steps = []  # per control step: field -> scaled error
    for _ in range(STEPS):
        action = policy(td_ref)["action"]
        td_ref = ref.step(td_ref.set("action", action))["next"]
        td_dev = dev.step(td_dev.set("action", action.clone()))["next"]
        (_, out_ref), (_, out_dev) = outputs[-2], outputs[-1]
        assert np.array_equal(out_dev.pop("unstable"), out_ref.pop("unstable"))
        err = {key: scaled(out_dev[key], want) for key, want in out_ref.items()}
        for key in ("qpos", "qvel"):
            err[key] = scaled(getattr(dev.sim.backend, key), getattr(ref.sim.backend, key))
        err["observation"] = scaled(td_dev["observation"].numpy(), td_ref["observation"].numpy())
        err["last_activation"] = scaled(dev.sim.last_activation, ref.sim.last_activation)
        if ref.sim.exo is not None:
            assert np.array_equal(dev.sim.exo._count, ref.sim.exo._count)
            err["exo"] = scaled(dev.sim.exo._hist, ref.sim.exo._hist)
        steps.append(err)
    assert not td_ref["done"].any(), "a sim fell: the comparison needs walking states"
    first = steps[0]
    worst = {k: max(e[k] for e in steps) for k in first}
    print(name, "first step", {k: f"{v:.0e}" for k, v in first.items()})
    print(name, f"worst of {STEPS}", {k: f"{v:.0e}" for k, v in worst.items()})
    # The first step agrees to float64 rounding (measured <= 2e-14: the stable-PD solve is a dense
    # LU here, MuJoCo's sparse LDL there); later steps drift as a float32 MCN input now and then
    # rounds the other way (measured worst over 25 steps 7e-7 of the field's scale).
    assert max(first.values()) < 1e-12, first
    assert max(worst.values()) < 1e-5, worst


def test_the_torch_control_step_refuses_what_it_does_not_run():
    from exoplore.config import ConfigError, EnvConfig

    with pytest.raises(ConfigError, match="env.control_loop"):
        EnvConfig(control_loop="jax")
    with pytest.raises(ConfigError, match="env.control_loop"):
        EnvConfig(control_loop="torch", actuation="torque")
    gen = load_generator(REPO / "models" / "healthy_noexo" / "generator.pt")
    cfg = OmegaConf.create(gen.meta["config"])
    cfg.env.physics_threads, cfg.env.control_loop = 1, "torch"
    env = build_eval_env(gen, cfg, batch=1, horizon_s=1.0, seed=0)
    env.sim.assist.active = True  # what a training with a root assist would run
    with pytest.raises(ValueError, match="assist=none"):
        TorchControlLoop(env.sim)
