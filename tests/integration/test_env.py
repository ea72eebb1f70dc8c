"""Batched gait env: specs, rollouts, instability, partial reset, parameters, phase, mirroring."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

from exoplore.envs import ParamRanges, ParamSampler
from exoplore.learn.training_env import make_training_env
from exoplore.rewards.keys import check_step_td
from exoplore.sim.reference_gait import phase_rate
from tests.helpers import base_cfg

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def shared_env4():
    """One 4-sim env for the module (building it takes seconds); tests take it through ``env4``."""
    return make_training_env(base_cfg("gems", "healthy"), num_envs=4)


@pytest.fixture
def env4(shared_env4):
    """The module's env; what a test sets on it (parameters, the phase scale) is undone after the
    test, also when it fails."""
    phase_scale = shared_env4.sim.phase_scale
    try:
        yield shared_env4
    finally:
        shared_env4.sim.phase_scale = phase_scale
        shared_env4.clear_params()


@pytest.mark.parametrize("n, exo, pathology", [(1, "gems", "healthy"), (8, "none", "crouch")])
def test_check_env_specs(n, exo, pathology):
    env = make_training_env(base_cfg(exo, pathology), num_envs=n)
    check_env_specs(env, seed=0)
    assert env.observation_spec["observation"].shape == (n, env.layout.dim) and env.layout.dim == 409
    assert env.action_spec.shape == (n, 26)
    # upper-body dims and the phase increment take the smaller impl noise (log-std 0.5)
    assert int(env.upper_body_action_mask.sum()) == 12 and env.upper_body_action_mask[-1]
    td = env.reset()
    if exo == "none":
        assert torch.all(td["info", "kappa"] == 0)
    if pathology == "crouch":
        sev = td["info", "severity"]
        assert torch.all((sev >= 0.55) & (sev <= 1.0))
        slot = env.layout.slices["pathology"].start + 4
        torch.testing.assert_close(td["observation"][:, slot], 1 - sev)


def test_rollout_200_steps_zero_action(env4):
    """200 control steps (4 s) with zero residuals and the untrained MCN; fallen sims auto-reset."""
    env4.set_seed(1)
    td = env4.rollout(200, break_when_any_done=False)
    nxt = td["next"]
    assert torch.isfinite(nxt["observation"]).all() and torch.isfinite(nxt["reward"]).all()
    check_step_td(nxt[:, -1], env4.reward_composer.in_keys)
    assert (nxt["mcn", "A"].abs().sum((-1, -2)) > 0).all()
    assert (nxt["info", "mee_rate"] > 0).all()
    # the torque bounds bracket the passive torque
    s = env4.layout.slices
    obs = nxt["observation"]
    assert (obs[..., s["torque_min"]] <= obs[..., s["passive_torque"]] + 1e-6).all()
    assert (obs[..., s["torque_max"]] >= obs[..., s["passive_torque"]] - 1e-6).all()


@pytest.mark.parametrize("bad", [float("nan"), 1e9])
def test_unstable_sim_terminates_alone(env4, bad):
    env4.set_params(phase0=0.1)
    td = env4.reset()
    env4.sim.backend.qvel[2] = bad
    td["action"] = torch.zeros(4, 26)
    out = env4.step(td)["next"]
    assert out["terminated"][:, 0].tolist() == [False, False, True, False]
    assert bool(out["info", "unstable"][2]) and torch.isfinite(out["observation"]).all()
    td = env4.step_mdp(env4.step(td))  # not reset yet: still finite
    _, td = env4.step_and_maybe_reset(td.set("action", torch.zeros(4, 26)))
    assert float(td["info", "time"][2]) == 0.0 and np.isfinite(env4.sim.backend.qvel).all()


def test_partial_reset_keeps_other_sims(env4):
    td = env4.reset()
    for _ in range(3):
        td = env4.step_mdp(env4.step(td.set("action", torch.zeros(4, 26))))
    before = td["observation"].clone()
    mask = torch.tensor([[True], [False], [False], [False]])
    # TorchRL convention: the input carries the data of the sims not being reset
    out = env4.reset(td.clone().set("_reset", mask))
    assert env4.sim.time.tolist() == pytest.approx([0.0, 0.06, 0.06, 0.06])
    torch.testing.assert_close(out["observation"][1:], before[1:])
    assert not torch.equal(out["observation"][0], before[0])


def test_param_sampler_ranges_and_spread():
    ranges = ParamRanges(
        stride_ratio=(0.2, 1.4), cadence_ratio=(0.7, 1.4), kappa=(0.0, 21.0), delay=(0.0, 0.5)
    )
    ps = ParamSampler(4000, ranges, seed=0)
    ids = np.arange(4000)
    ps.set_spread(0.0)
    p = ps.sample(ids)
    np.testing.assert_allclose(p["stride_ratio"], 0.8)
    np.testing.assert_allclose(p["cadence_ratio"], 1.05)
    ps.set_spread(1.0)
    p = ps.sample(ids)
    for key, (lo, hi) in (
        ("stride_ratio", ranges.stride_ratio),
        ("cadence_ratio", ranges.cadence_ratio),
        ("kappa", ranges.kappa),
        ("delay", ranges.delay),
    ):
        assert p[key].min() >= lo and p[key].max() <= hi
        assert p[key].min() < lo + 0.02 * (hi - lo) and p[key].max() > hi - 0.02 * (hi - lo)
        assert abs(p[key].std() - (hi - lo) / np.sqrt(12)) < 0.03 * (hi - lo)  # uniform
    ps.set_spread(0.5)
    p = ps.sample(ids)
    assert p["stride_ratio"].min() >= 0.5 and p["stride_ratio"].max() <= 1.1
    with pytest.raises(ValueError, match="spread"):
        ps.set_spread(1.5)


def test_set_params_and_phase_advance(env4):
    env4.set_params(stride_ratio=0.9, cadence_ratio=1.2, kappa=8.0, delay=0.25, phase0=0.1)
    td = env4.reset()
    info = td["info"]
    for key, value in (("stride_ratio", 0.9), ("cadence_ratio", 1.2), ("kappa", 8.0), ("delay", 0.25)):
        torch.testing.assert_close(info[key], torch.full((4,), value))
    np.testing.assert_allclose(env4.sim.exo.kappa, 8.0)
    # zero action: the phase advances at the cadence's rate
    act = torch.zeros(4, 26)
    full = env4.step(td.set("action", act))
    np.testing.assert_allclose(full["next", "info", "phase"].numpy(), 0.1 + phase_rate(1.2) * 0.02, rtol=1e-6)
    # most negative increment: -10 * phase_scale = -0.01 cycles slows the phase
    base = phase_rate(1.2) * 0.02
    act = act.clone()
    act[:, -1] = -10.0
    full = env4.step(env4.step_mdp(full).set("action", act))
    np.testing.assert_allclose(full["next", "info", "phase"].numpy(), 0.1 + 2 * base - 0.01, rtol=1e-6)
    # a larger phase scale: the increment is clipped and the phase stands still, never runs backwards
    env4.sim.phase_scale = 0.01
    out = env4.step(env4.step_mdp(full).set("action", act))["next"]
    np.testing.assert_allclose(out["info", "phase"].numpy(), 0.1 + 2 * base - 0.01, rtol=1e-6)


def test_mirrored_action_applies_to_other_side(env4):
    env4.set_params(ids=[0, 1], phase0=0.2)
    env4.set_params(ids=[2, 3], phase0=0.7)  # mirrored half of the cycle
    td = env4.reset()
    assert td["info", "mirrored"].tolist() == [False, False, True, True]
    act = torch.zeros(4, 26)
    act[:, env4.pd_names.index("hip_flexion_r")] = 5.0
    act[:, env4.pd_names.index("lumbar_bending")] = 5.0
    env4.step(td.set("action", act))
    s = env4.sim
    residual = (s.q_target - s.reference.pose(s.phase)) / s.action_scale
    r, ll, bend = (env4.pd_names.index(k) for k in ("hip_flexion_r", "hip_flexion_l", "lumbar_bending"))
    np.testing.assert_allclose(
        residual[:, [r, ll, bend]], [[5, 0, 5], [5, 0, 5], [0, 5, -5], [0, 5, -5]], atol=1e-9
    )


def test_trainer_attributes(env4):
    groups = env4.muscle_groups
    assert len(groups) == 8 and all(len(g) >= 3 for g in groups)
    assert env4.related_dofs.shape == (80, 4) and int(env4.related_dofs.max()) == 13
    a = env4.mcn(torch.zeros(2, 14, 80), torch.zeros(2, 14))
    assert a.shape == (2, 80)


def test_make_env_from_composed_config_and_truncation(compose):
    """The real train.yaml composition builds the env; episodes are truncated at horizon_s."""
    env = make_training_env(compose(["env.num_envs=2", "env.horizon_s=0.06"]))
    assert env.batch_size == (2,)
    td = env.reset()
    for step in range(3):
        full = env.step(td.set("action", torch.zeros(2, 26)))
        nxt = full["next"]
        assert nxt["truncated"].all() == (step == 2)
        assert torch.equal(nxt["done"], nxt["truncated"] | nxt["terminated"])
        td = env.step_mdp(full)


def test_control_step_fast_paths_match_the_reference_computations(env4, monkeypatch):
    """At the env's own states: the sparse stable PD equals the reference LU solve of the
    dense M; the dense A handed to the MCN is the reference muscle map's A in float32 (in the
    MCN's frame); the kept tuple's A is exactly the float64 reference A of one substep of that
    control step."""
    sim = env4.sim
    spd, fast_pd, mcn_fn, step = sim.spd, sim.spd.torque_csr, sim.activation_fn, sim.control_step
    pd_err, a_err, refs, outs = [], [], [], []

    def checked_pd(model, M_csr, bias, qvel, err, tau_ext, identity=None):
        dense = sim.backend.mass_matrix()
        if identity is not None:
            dense[identity] = np.eye(model.nv)
        ref = spd(dense, bias, qvel, err, tau_ext)
        tau = fast_pd(model, M_csr, bias, qvel, err, tau_ext, identity=identity)
        pd_err.append(np.abs(tau - ref).max() / np.abs(ref).max())
        return tau

    def checked_mcn(A, tau_active):
        ref = sim.muscle_map.from_backend(sim.backend).A
        mirrored = sim._mcn_mirrored  # env.mirror_mcn: these sims' MCN works in the mirrored frame
        ref[mirrored] = sim.mcn_frame.matrix(ref[mirrored])
        refs.append(ref)
        a_err.append(np.abs(A - refs[-1].astype(np.float32)).max() if A.dtype == np.float32 else np.inf)
        return mcn_fn(A, tau_active)

    def recorded_step(action):
        outs.append(step(action))
        return outs[-1]

    monkeypatch.setattr(spd, "torque_csr", checked_pd)
    monkeypatch.setattr(sim, "activation_fn", checked_mcn)
    monkeypatch.setattr(sim, "control_step", recorded_step)
    td = env4.reset()
    for _ in range(3):
        td = env4.step_mdp(env4.step(td.set("action", 0.1 * torch.ones(4, 26))))
    assert len(pd_err) == len(a_err) == 3 * sim.substeps
    assert max(pd_err) < 1e-10 and max(a_err) == 0.0
    last = refs[-sim.substeps :]
    for i in range(4):
        assert any(np.array_equal(outs[-1]["A"][i], ref[i]) for ref in last)
