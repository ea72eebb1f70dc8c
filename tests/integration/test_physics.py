"""The mujoco.batch physics backend against independent MjData runs."""

from __future__ import annotations

import copy

import mujoco
import numpy as np
import pytest

from exoplore.config import ExoConfig, ModelConfig
from exoplore.sim.model import build_model
from exoplore.sim.physics import BatchBackend, PhysicsBackend

N = 4


@pytest.fixture(scope="module")
def human():
    return build_model(ModelConfig(), ExoConfig(enabled=True))


def start_states(human, rng):
    q = np.repeat(human.standing_qpos[None], N, 0)
    q[:, human.pd_qpos] += rng.normal(0, 0.02, (N, len(human.pd_qpos)))
    return human.place_on_floor(q), rng.normal(0, 0.1, (N, human.model.nv))


def reference(model, qpos, qvel):
    d = mujoco.MjData(model)
    d.qpos[:], d.qvel[:] = qpos, qvel
    mujoco.mj_forward(model, d)
    return d


def controls(human, rng, steps):
    u = np.zeros((steps, N, human.model.nu))
    u[..., human.muscle_actuators] = rng.uniform(0, 1, (steps, N, 80))
    u[..., human.upper_actuators] = rng.normal(0, 20, (steps, N, 11))
    u[..., human.exo_actuators] = rng.normal(0, 5, (steps, N, 2))
    return u


def test_batched_step_equals_independent_mj_step(human):
    m = human.model
    rng = np.random.default_rng(0)
    q0, v0 = start_states(human, rng)
    be = BatchBackend(m, N, nthread=2)
    be.reset(None, q0, v0)
    refs = [reference(m, q0[i], v0[i]) for i in range(N)]
    u = controls(human, rng, 25)
    for t in range(25):
        new = be.step(u[t])
        assert not new.any()
        for i, d in enumerate(refs):
            d.ctrl[:] = u[t, i]
            mujoco.mj_step(m, d)
    for i, d in enumerate(refs):
        np.testing.assert_allclose(be.qpos[i], d.qpos, rtol=0, atol=1e-10)
        np.testing.assert_allclose(be.qvel[i], d.qvel, rtol=0, atol=1e-10)
        assert be.time[i] == pytest.approx(25 * m.opt.timestep)
    # derived fields describe the current (new) state, as mj_forward computes them there
    for i, d in enumerate(refs):
        mujoco.mj_forward(m, d)
        dense = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, dense)
        np.testing.assert_allclose(be.mass_matrix()[i], dense, atol=1e-10)
        for name in ("qfrc_bias", "actuator_length", "actuator_velocity", "actuator_moment"):
            np.testing.assert_allclose(getattr(be, name)[i], getattr(d, name), atol=1e-10, err_msg=name)
        np.testing.assert_allclose(be.xpos[i], d.xpos, atol=1e-10)
        np.testing.assert_allclose(be.xquat[i], d.xquat, atol=1e-10)
    out = be.mass_matrix()
    assert be.mass_matrix(out=out) is out


def test_reset_of_a_subset(human):
    m = human.model
    rng = np.random.default_rng(1)
    q0, v0 = start_states(human, rng)
    be = BatchBackend(m, N, nthread=2)
    be.reset(None, q0, v0)
    refs = [reference(m, q0[i], v0[i]) for i in range(N)]
    u = controls(human, rng, 10)
    for t in range(10):
        if t == 5:
            be.reset([1, 3], human.standing_qpos)
            refs[1] = reference(m, human.standing_qpos, np.zeros(m.nv))
            refs[3] = reference(m, human.standing_qpos, np.zeros(m.nv))
            np.testing.assert_array_equal(be.qvel[[1, 3]], 0.0)
            assert be.time[1] == 0.0 and be.time[0] > 0.0
        be.step(u[t])
        for i, d in enumerate(refs):
            d.ctrl[:] = u[t, i]
            mujoco.mj_step(m, d)
    for i, d in enumerate(refs):
        np.testing.assert_allclose(be.qpos[i], d.qpos, rtol=0, atol=1e-10)
    be.reset(np.array([False, True, False, False]), human.standing_qpos)  # boolean mask
    np.testing.assert_array_equal(be.qpos[1], human.standing_qpos)
    with pytest.raises(ValueError, match="ids"):
        be.reset([7], human.standing_qpos)


def test_unstable_sim_is_flagged_alone(human):
    m = human.model
    rng = np.random.default_rng(2)
    q0, v0 = start_states(human, rng)
    be = BatchBackend(m, N, nthread=2)
    be.reset(None, q0, v0)
    refs = [reference(m, q0[i], v0[i]) for i in range(N)]
    be.qvel[2, 10] = np.nan  # forced blow-up of sim 2
    u = controls(human, rng, 3)
    for t in range(3):
        new = be.step(u[t])
        if t == 0:
            np.testing.assert_array_equal(new, [False, False, True, False])
        for i, d in enumerate(refs):
            d.ctrl[:] = u[t, i]
            mujoco.mj_step(m, d)
    np.testing.assert_array_equal(be.unstable, [False, False, True, False])  # sticky until reset
    for i in (0, 1, 3):
        np.testing.assert_allclose(be.qpos[i], refs[i].qpos, rtol=0, atol=1e-10)
    be.reset([2], human.standing_qpos)
    assert not be.unstable.any()
    be.step(u[0])
    assert not be.unstable.any()


def test_per_sim_gainprm_changes_only_that_sim(human):
    m = human.model
    rng = np.random.default_rng(3)
    q0, v0 = start_states(human, rng)
    q0[:], v0[:] = q0[0], v0[0]  # identical sims
    be = BatchBackend(m, N, nthread=2)
    be.reset(None, q0, v0)
    weak = copy.copy(m)
    sol = human.muscle_actuators[[human.muscle_names.index(n) for n in ("soleus_r", "gasmed_r")]]
    for prm in (weak.actuator_gainprm, weak.actuator_biasprm, be.gainprm[1], be.biasprm[1]):
        prm[sol, 2] *= 0.5
    refs = [reference(m, q0[0], v0[0]), reference(weak, q0[0], v0[0])]
    u = np.repeat(controls(human, rng, 10)[:, :1], N, axis=1)
    for t in range(10):
        be.step(u[t])
        for d, model in zip(refs, (m, weak), strict=True):
            d.ctrl[:] = u[t, 0]
            mujoco.mj_step(model, d)
    for i in (0, 2, 3):
        np.testing.assert_array_equal(be.qpos[i], be.qpos[0])
    assert np.abs(be.qpos[1] - be.qpos[0]).max() > 1e-6
    np.testing.assert_allclose(be.qpos[0], refs[0].qpos, rtol=0, atol=1e-10)
    np.testing.assert_allclose(be.qpos[1], refs[1].qpos, rtol=0, atol=1e-10)
    np.testing.assert_array_equal(be.gainprm[0], m.actuator_gainprm)


def test_unbound_field_names_the_choice(human):
    be = BatchBackend(human.model, 2, nthread=1, fields=("qfrc_bias",))
    with pytest.raises(KeyError, match="not bound"):
        be.field("sensordata")


def test_sparse_mass_matrix_and_fused_finite_check(human):
    m = human.model
    be = BatchBackend(m, N, nthread=1)
    q0, v0 = start_states(human, np.random.default_rng(3))
    be.reset(None, q0, v0)
    rows = np.repeat(np.arange(m.nv), m.M_rownnz)
    csr = be.mass_matrix_csr()
    assert csr.shape == (N, m.nM)
    np.testing.assert_array_equal(csr, be.mass_matrix()[:, rows, m.M_colind])
    # the interface's generic version (from the dense matrix) gives the same array
    np.testing.assert_array_equal(PhysicsBackend.mass_matrix_csr(be), csr)
    assert be.finite().all()
    be.qvel[1, 4] = np.nan
    be.qpos[3, 0] = np.inf
    expected = np.isfinite(be.qpos).all(axis=1) & np.isfinite(be.qvel).all(axis=1)
    assert be.finite().tolist() == expected.tolist() == [True, False, True, False]
    assert PhysicsBackend.finite(be).tolist() == expected.tolist()


def test_foot_contact_sensors_equal_the_contact_forces(human):
    """The GRF sensors (net floor contact force per foot body) against mj_contactForce summed
    in the world frame; cfrc_ext would not do: MuJoCo 4 adds the muscles' pull to it."""
    from exoplore.sim.model import FOOT_CONTACT_BODIES, foot_sensor_name

    m = human.model
    d = mujoco.MjData(m)
    d.qpos[:] = human.standing_qpos
    d.qpos[2] -= 0.01  # 1 cm into the floor: firm contacts under both feet
    d.ctrl[human.muscle_actuators] = 0.5  # muscles pulling on the heels must not count
    mujoco.mj_forward(m, d)
    for side in FOOT_CONTACT_BODIES:
        for body in side:
            b = m.body(body).id
            expected = np.zeros(3)
            for i in range(d.ncon):
                c = d.contact[i]
                bodies = (m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2])
                if b in bodies and 0 in bodies:
                    f = np.zeros(6)
                    mujoco.mj_contactForce(m, d, i, f)
                    world = c.frame.reshape(3, 3).T @ f[:3]  # force of geom1 on geom2, world frame
                    expected += world if bodies[1] == b else -world  # on the foot
            sensor = m.sensor(foot_sensor_name(body)).id
            got = -d.sensordata[m.sensor_adr[sensor] : m.sensor_adr[sensor] + 3]
            np.testing.assert_allclose(got, expected, atol=1e-6, err_msg=body)
    total = -sum(
        d.sensordata[m.sensor_adr[m.sensor(foot_sensor_name(b)).id] + 2]
        for side in FOOT_CONTACT_BODIES
        for b in side
    )
    assert total > 100.0  # the feet do carry load here
