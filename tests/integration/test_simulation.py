"""GaitSimulation's construction-time choices: the index tables, the models and their
muscle-state readers, the actuation path."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from exoplore.envs.indices import OBS_BODIES, SimIndices, as_slice
from exoplore.learn.training_env import make_training_env
from exoplore.mee.base import STATE_KEYS

torch.set_num_threads(1)
CONF = Path(__file__).resolve().parents[2] / "conf"


def make(*overrides: str):
    from hydra import compose, initialize_config_dir

    import exoplore.config  # noqa: F401  (the schema in Hydra's ConfigStore)

    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("train", ["exo=gems", "pathology=healthy", "env.physics_threads=1", *overrides])
    return make_training_env(cfg, num_envs=2)


@pytest.fixture(scope="module")
def env2():
    return make()


def test_index_tables(env2):
    sim, human = env2.sim, env2.sim.human
    ix = sim.idx
    assert isinstance(ix, SimIndices)
    assert sim.leg_dofs is ix.leg_dofs and sim.muscles is human.muscle_actuators
    assert sim.n_pd == len(sim.pd_names) == 25 and sim.exo_on
    assert [sim.leg_names[r] for r in ix.hip_leg_rows] == ["hip_flexion_r", "hip_flexion_l"]
    assert [sim.pd_names[i] for i in sim.arm_pd] == list(sim.arm_names)
    assert sorted(ix.body_perm[ix.body_perm]) == list(range(len(OBS_BODIES)))  # an involution
    assert ix.pelvis_id == sim.model.body("pelvis").id and ix.heel_ids.tolist() == ix.foot_ids[:, 0].tolist()
    assert as_slice([3, 4, 5]) == slice(3, 6) and as_slice([3, 5]).tolist() == [3, 5]
    with pytest.raises(AttributeError):
        sim.leg_dofs = np.arange(3)  # read-only: the tables live in sim.idx


def test_the_models_given_at_construction_resolve_the_muscle_state_readers(env2):
    sim = env2.sim
    # the sim calls the env's own modules (trained in place by the trainer), wrapped at construction
    assert sim.activation_fn.mcn is env2.mcn and sim.mee_fn.model is env2.mee_model
    assert sim.mee_keys == tuple(env2.mee_model.in_keys)
    mcn, mee, keys = sim.activation_fn, sim.mee_fn, sim.mee_keys
    try:
        with pytest.raises(KeyError, match="muscle state 'glycogen'"):
            sim._set_models(mcn, mee, ("activation", "glycogen"))
        sim._set_models(mcn, None, ("glycogen",))  # no metabolic model: the keys are never read
        sim._set_models(mcn, mee, STATE_KEYS)
        rng = np.random.default_rng(0)
        a, gain, bias = (rng.random((2, len(sim.muscles))) for _ in range(3))
        state = sim._muscle_state(a, gain, bias)
        assert tuple(state) == STATE_KEYS
        assert state["activation"] is a and state["excitation"] is a
        np.testing.assert_array_equal(state["active_force"], -gain * a)
        np.testing.assert_array_equal(state["passive_force"], -bias)
        b = sim.backend
        np.testing.assert_array_equal(state["fiber_length"], b.actuator_length[:, sim.muscles] - sim.lt)
        np.testing.assert_array_equal(state["fiber_velocity"], b.actuator_velocity[:, sim.muscles])
    finally:
        sim._set_models(mcn, mee, keys)
    assert sim.mee_keys == keys


def test_actuation_path_is_chosen_at_construction(env2):
    assert env2.sim._actuate == env2.sim._muscle_activations
    torque = make("env.actuation=torque")
    assert torque.sim._actuate == torque.sim._ideal_joint_torques
    td = torque.reset()
    out = torque.step(td.set("action", torch.zeros(2, torque.act_dim)))["next"]
    assert (out["info", "activations"] == 0).all()
    assert np.abs(torque.sim.backend.qfrc_applied[:, torque.sim.leg_dofs]).sum() > 0


def test_tracking_damping_targets_the_reference_velocity():
    """env.pd_damping=tracking: after a control step the PD's velocity target is the
    reference pose's rate of change at the step's phase (a finite difference of the pose)."""
    env = make("env.pd_damping=tracking")
    sim = env.sim
    assert sim.tracks_velocity and not make().sim.tracks_velocity
    td = env.reset()
    env.step(td.set("action", torch.zeros(2, env.act_dim)))
    rate = sim.rate()  # zero action: the phase advances at the reference rate
    h = 1e-6
    slope = (sim.reference.pose(sim.phase + h) - sim.reference.pose(sim.phase - h)) / (2 * h)
    expected = slope * rate[:, None]
    np.testing.assert_allclose(sim.qd_target, expected, atol=1e-5)
    assert np.abs(sim.qd_target).max() > 0.5  # rad/s: the hip and knee do move
