"""``env.physics_backend=warp`` (exoplore/sim/physics_warp.py) against C MuJoCo on Warp's CPU device.

The parity tests run on recorded walking states of the shipped walker (2 sims, 50 substeps) and
compare MuJoCo Warp with ``mj_forward`` of C MuJoCo at the same state and inputs: tendon lengths,
``qfrc_bias`` and the mass matrix (position/velocity stage), actuator forces, ``qacc`` and the
foot contact sensors (acceleration stage). Warp computes in float32, so the bounds are float32
ones: a few 1e-7 of a field's scale for kinematics, 1e-4 where the constraint solver's stopping
rule enters (docs/gpu.md lists the measured errors). They are slow (Warp compiles its kernels on
the first run, ~90 s on 2 cores; the cache, ``WARP_CACHE_PATH``, keeps them) and need the warp
extra, which CI does not install. The config and import checks below them run everywhere.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
from omegaconf import OmegaConf

from exoplore.config import ConfigError, EnvConfig
from exoplore.sim.physics import DEFAULT_FIELDS, make_backend
from exoplore.sim.reference_gait import target_speed

REPO = Path(__file__).resolve().parents[2]
GENERATOR = REPO / "models" / "healthy_noexo" / "generator.pt"
# Warp's kernel cache: outside the repository, kept between runs
os.environ.setdefault("WARP_CACHE_PATH", str(Path.home() / ".cache" / "exoplore-warp"))
FIELDS = (*DEFAULT_FIELDS, "qfrc_constraint", "ten_length", "qacc")
PHASES = np.array([0.0, 0.5])  # the two sims' start phases at the reference gait
WARMUP_STEPS, RECORDED_SUBSTEPS = 50, 50  # 1 s of walking, then 0.1 s recorded


def walker_config(backend: str = "mujoco", control_loop: str = "numpy"):
    """The shipped walker's training config as its acceptance runs it: exo off, healthy."""
    from exoplore.learn.export import load_generator

    gen = load_generator(GENERATOR)
    cfg = OmegaConf.create(gen.meta["config"])
    cfg.exo.enabled = False
    cfg.pathology = "healthy"
    cfg.env.physics_threads = 1
    cfg.env.physics_backend = backend
    cfg.env.physics_device = "cpu"
    cfg.env.control_loop = control_loop
    return gen, cfg


def walker_env(backend: str, horizon_s: float, control_loop: str = "numpy"):
    from exoplore.rollout.runner import build_eval_env

    gen, cfg = walker_config(backend, control_loop)
    env = build_eval_env(gen, cfg, batch=len(PHASES), horizon_s=horizon_s, seed=0)
    env.set_params(stride_ratio=1.0, cadence_ratio=1.0, phase0=PHASES, kappa=0.0, delay=0.0)
    return gen, env


@pytest.fixture(scope="module")
def warp():
    pytest.importorskip("mujoco_warp")
    from exoplore.sim import physics_warp

    return physics_warp


@pytest.fixture(scope="module")
def walk(warp):
    """The model and, for each of 50 substeps after 1 s of walking, both sims' state and inputs
    (qpos, qvel, ctrl, qfrc_applied) before the physics step, recorded from the C backend."""
    import torch

    torch.set_num_threads(1)
    gen, env = walker_env("mujoco", horizon_s=5.0)
    backend, policy = env.sim.backend, gen.policy_module()
    td = env.reset()
    for _ in range(WARMUP_STEPS):
        td = env.step(policy(td))["next"]
    frames = {k: [] for k in ("qpos", "qvel", "ctrl", "qfrc_applied")}
    step = backend.step

    def recording_step(ctrl=None, nstep=1):
        if ctrl is not None:
            backend.ctrl[:] = ctrl
        for key, rows in frames.items():
            rows.append(getattr(backend, key).copy())
        return step(None, nstep)

    backend.step = recording_step
    for _ in range(RECORDED_SUBSTEPS // env.sim.substeps):
        td = env.step(policy(td))["next"]
        assert not td["done"].any(), "the walker fell while its states were recorded"
    model = env.sim.model
    env.close()
    return model, {k: np.array(v) for k, v in frames.items()}


def c_forward(model, qpos, qvel, ctrl, applied) -> mujoco.MjData:
    d = mujoco.MjData(model)
    d.qpos[:], d.qvel[:], d.ctrl[:], d.qfrc_applied[:] = qpos, qvel, ctrl, applied
    mujoco.mj_forward(model, d)
    return d


def contact_columns(model) -> np.ndarray:
    """sensordata columns of the touch and contact-force sensors (the feet's floor forces)."""
    kinds = {int(mujoco.mjtSensor.mjSENS_TOUCH), int(mujoco.mjtSensor.mjSENS_CONTACT)}
    ids = [i for i in range(model.nsensor) if int(model.sensor_type[i]) in kinds]
    return np.concatenate(
        [np.arange(model.sensor_adr[i], model.sensor_adr[i] + model.sensor_dim[i]) for i in ids]
    )


def scaled_error(got: np.ndarray, want: np.ndarray) -> float:
    """max |got - want| over the field's scale max |want| (1 where the field is 0)."""
    return float(np.abs(got - want).max() / max(np.abs(want).max(), 1.0))


# Measured on the recorded states (docs/gpu.md), as max |warp - C| over the field's scale:
# ten_length 2.6e-7, qfrc_bias 2.3e-7, M 1.4e-7, actuator_force 5.7e-6, contact 1.1e-4, and for
# qacc the generalized force M (qacc_warp - qacc_C) over the force scale 1.3e-5 (0.016 N m of
# 1,200; in qacc itself 0.06 rad/s^2 on the light toe joint, where Warp's float32 solver stopped
# one iteration before C's). Bounds ~10x those.
BOUNDS = {
    "ten_length": 2e-6,
    "qfrc_bias": 2e-6,
    "M": 2e-6,
    "actuator_force": 5e-5,
    "qacc": 2e-4,
    "contact": 1e-3,
}


def qacc_force_error(model, ref: list[mujoco.MjData], qacc: np.ndarray) -> float:
    """max |M (qacc - qacc_C)| over the largest generalized force acting (actuators, constraints,
    bias): a qacc error as the torque error it amounts to."""
    worst = 0.0
    for d, got in zip(ref, qacc, strict=True):
        force = np.zeros(model.nv)
        mujoco.mj_mulM(model, d, force, got - d.qacc)
        scale = max(np.abs(f).max() for f in (d.qfrc_actuator, d.qfrc_constraint, d.qfrc_bias))
        worst = max(worst, float(np.abs(force).max() / scale))
    return worst


@pytest.mark.slow
def test_gate_put_model_on_the_exo_model(warp):
    """The project's exact model with the exo (human + GEMS + box feet + contact sensors) is
    accepted by MuJoCo Warp and steps finite on the CPU device."""
    import dataclasses

    from exoplore.config import train_config
    from exoplore.sim.model import build_model

    _, cfg = walker_config()
    typed = train_config(cfg)
    human = build_model(typed.model, dataclasses.replace(typed.exo, enabled=True))
    m = human.model
    assert m.nu == 93 and m.ntendon == 80 and m.nwrap == 324  # 80 muscles + 11 upper body + 2 exo
    b = warp.WarpBackend(m, 2, "cpu", fields=FIELDS)
    b.reset(None, human.place_on_floor(np.repeat(human.standing_qpos[None], 2, 0)))
    unstable = b.step(np.zeros((2, m.nu)), nstep=5)
    assert not unstable.any() and np.isfinite(b.qpos).all()


@pytest.mark.slow
def test_parity_with_c_mujoco_on_walking_states(warp, walk):
    model, rec = walk
    n = len(PHASES)
    b = warp.WarpBackend(model, n, "cpu", fields=FIELDS)
    cols = contact_columns(model)
    worst = dict.fromkeys(BOUNDS, 0.0)
    for k in range(RECORDED_SUBSTEPS):
        ref = [c_forward(model, *(rec[key][k, i] for key in rec)) for i in range(n)]
        b.reset(None, rec["qpos"][k], rec["qvel"][k])
        pos_stage = {
            "ten_length": b.field("ten_length").copy(),
            "qfrc_bias": b.qfrc_bias.copy(),
            "M": b.mass_matrix_csr().copy(),
        }
        b.qfrc_applied[:] = rec["qfrc_applied"][k]
        assert not b.step(rec["ctrl"][k]).any()
        acc_stage = {  # the dynamics of the state before the step
            "actuator_force": b.field("actuator_force"),
            "qacc": b.field("qacc"),
            "contact": b.field("sensordata")[:, cols],
        }
        for name, got in {**pos_stage, **acc_stage}.items():
            want = np.array([d.sensordata[cols] if name == "contact" else getattr(d, name) for d in ref])
            err = qacc_force_error(model, ref, got) if name == "qacc" else scaled_error(got, want)
            worst[name] = max(worst[name], err)
    print({k: f"{v:.1e}" for k, v in worst.items()})
    for name, bound in BOUNDS.items():
        assert worst[name] <= bound, f"{name}: error {worst[name]:.2e} > {bound:.0e}"
    # the feet carry the body in these states: the contact forces compared are not all zero
    assert np.abs(ref[0].sensordata[cols]).max() + np.abs(ref[1].sensordata[cols]).max() > 100.0


@pytest.mark.slow
def test_open_loop_trajectory_matches_c_mujoco(warp, walk):
    """50 substeps from the first recorded state under the recorded inputs: the float32 world
    stays within 1e-4 m / rad of C MuJoCo's float64 one (measured: docs/gpu.md)."""
    model, rec = walk
    n = len(PHASES)
    b = warp.WarpBackend(model, n, "cpu", fields=FIELDS)
    b.reset(None, rec["qpos"][0], rec["qvel"][0])
    ref = [mujoco.MjData(model) for _ in range(n)]
    for i, d in enumerate(ref):
        d.qpos[:], d.qvel[:] = rec["qpos"][0, i], rec["qvel"][0, i]
    for k in range(RECORDED_SUBSTEPS):
        b.qfrc_applied[:] = rec["qfrc_applied"][k]
        assert not b.step(rec["ctrl"][k]).any()
        for i, d in enumerate(ref):
            d.ctrl[:], d.qfrc_applied[:] = rec["ctrl"][k, i], rec["qfrc_applied"][k, i]
            mujoco.mj_step(model, d)
    want = np.array([d.qpos for d in ref])
    err = np.abs(b.qpos - want).max()
    print(f"qpos after {RECORDED_SUBSTEPS} substeps: max error {err:.1e}")
    assert err < 1e-4


@pytest.mark.slow
def test_torch_control_step_on_warp_matches_the_numpy_one(warp):
    """The same walker on two Warp backends from the same reset, one stepped by the numpy control
    loop (float64 on the host), one by the torch loop (float32 on Warp's arrays): the first control
    step agrees to float32 rounding (measured in docs/gpu.md)."""
    import torch

    torch.set_num_threads(1)
    (gen, ref), (_, dev) = (walker_env("warp", 2.0, loop) for loop in ("numpy", "torch"))
    policy = gen.policy_module()
    td_ref, td_dev = ref.reset(), dev.reset()
    worst = {}
    for step in range(3):
        action = policy(td_ref)["action"]
        td_ref = ref.step(td_ref.set("action", action))["next"]
        td_dev = dev.step(td_dev.set("action", action.clone()))["next"]
        for key in ("qpos", "qvel"):
            err = scaled_error(getattr(dev.sim.backend, key), getattr(ref.sim.backend, key))
            worst[f"{key}@{step + 1}"] = err
        worst[f"activation@{step + 1}"] = scaled_error(dev.sim.last_activation, ref.sim.last_activation)
    print({k: f"{v:.1e}" for k, v in worst.items()})
    # measured 1.4e-7, 2.1e-6, 2.1e-6 of the scale (float32 physics in both, float32 control here)
    assert worst["qpos@1"] < 1e-6 and worst["qvel@1"] < 1e-4 and worst["activation@1"] < 1e-4, worst
    assert not (td_ref["done"].any() or td_dev["done"].any())


@pytest.mark.slow
@pytest.mark.parametrize("control_loop", ["numpy", "torch"])
def test_shipped_walker_walks_5_s_on_warp_cpu(warp, control_loop):
    """Both control loops: numpy on the host, and torch on Warp's device arrays (on a GPU the
    path with no host transfer inside a control step)."""
    import torch

    torch.set_num_threads(1)
    seconds = 5.0
    gen, env = walker_env("warp", horizon_s=seconds + 1.0, control_loop=control_loop)
    assert type(env.sim.backend).__name__ == "WarpBackend"
    policy = gen.policy_module()
    td = env.reset()
    x0 = td["info", "com_pos"][:, 0].numpy().copy()
    steps = int(round(seconds / env.sim.dt_control))
    for _ in range(steps):
        td = env.step(policy(td))["next"]
        assert not td["done"].any(), f"a sim fell at {td['info', 'time'].numpy()} s"
    speed = (td["info", "com_pos"][:, 0].numpy() - x0) / seconds
    env.close()
    v = float(target_speed(1.0, 1.0))
    print(f"mean speeds {speed} m/s, target {v:.3f}")
    assert np.all(np.abs(speed - v) <= 0.15 * v)  # the walker acceptance's speed criterion


def test_physics_backend_config_checked():
    assert EnvConfig().physics_backend == "mujoco"  # the C backend stays the default
    with pytest.raises(ConfigError, match="env.physics_backend"):
        EnvConfig(physics_backend="gpu")
    with pytest.raises(ConfigError, match="env.physics_device"):
        EnvConfig(physics_backend="mujoco", physics_device="cuda")
    with pytest.raises(ConfigError, match="env.physics_device"):
        EnvConfig(physics_backend="warp", physics_device="tpu")
    EnvConfig(physics_backend="warp", physics_device="cuda:1")


def test_warp_backend_without_the_extra_names_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco_warp", None)  # import fails as where it is absent
    monkeypatch.delitem(sys.modules, "exoplore.sim.physics_warp", raising=False)
    with pytest.raises(ImportError, match=r"pip install -e '\.\[warp\]'"):
        make_backend("warp", mujoco.MjModel.from_xml_string("<mujoco/>"), 1)
    with pytest.raises(ValueError, match="allowed: mujoco, warp"):
        make_backend("jax", mujoco.MjModel.from_xml_string("<mujoco/>"), 1)
