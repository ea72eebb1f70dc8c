"""Muscle table and the affine map tau(a) = A a + b against MuJoCo's own muscle forces."""

from __future__ import annotations

import copy

import mujoco
import numpy as np
import pytest

from exoplore.config import ExoConfig, ModelConfig
from exoplore.sim.model import build_model
from exoplore.sim.muscles import MuscleAffineMap, MuscleCurves, muscle_bias, muscle_gain, muscle_table


@pytest.fixture(scope="module")
def human():
    return build_model(ModelConfig(), ExoConfig(enabled=True))


@pytest.fixture(scope="module")
def amap(human):
    return MuscleAffineMap(human)


def random_states(human, n, rng, consistent=True, model=None):
    """n random states inside the joint ranges with random velocities and muscle activations;
    returns what the map reads plus MuJoCo's projected muscle generalized force."""
    m = model or human.model
    d = mujoco.MjData(m)
    out = {k: [] for k in ("qpos", "moment", "length", "velocity", "act", "ref")}
    for k in range(n):
        q = human.standing_qpos.copy()
        for j in range(1, m.njnt):
            q[m.jnt_qposadr[j]] = rng.uniform(*m.jnt_range[j])
        if consistent or k % 2 == 0:
            q = human.consistent_qpos(q)
        d.qpos[:] = q
        d.qvel[:] = rng.normal(0, 2.0, m.nv)
        d.ctrl[:] = 0.0
        a = rng.uniform(0, 1, len(human.muscle_actuators))
        d.ctrl[human.muscle_actuators] = a
        if m.na:
            d.act[:] = a  # activation dynamics on: the force uses act
        mujoco.mj_forward(m, d)
        for key, val in (
            ("qpos", d.qpos),
            ("moment", d.actuator_moment),
            ("length", d.actuator_length),
            ("velocity", d.actuator_velocity),
            ("act", a),
        ):
            out[key].append(np.array(val))
        # only muscles act (other ctrl = 0), projected onto the independent DoFs
        out["ref"].append(human.coupling.project(d.qfrc_actuator.copy(), d.qpos.copy()))
    return {k: np.array(v) for k, v in out.items()}


def rel_err(x, ref):
    return np.abs(x - ref).max() / np.abs(ref).max()


def test_muscle_table(human):
    t = muscle_table(human)
    assert t.num_muscles == 80
    i = t.names.index("soleus_r")
    assert t.f_max[i] == pytest.approx(5322.19, abs=0.01)
    # hand computation from soleus_r's raw parameters: range (0.360484, 1.51929),
    # lengthrange (0.292617, 0.343605)
    l0 = (0.343605 - 0.292617) / (1.51929 - 0.360484)
    assert t.l0[i] == pytest.approx(l0, rel=1e-4) and t.l0[i] == pytest.approx(0.044, abs=5e-4)
    assert t.lt[i] == pytest.approx(0.292617 - 0.360484 * l0, rel=1e-4)
    assert t.mass[i] == pytest.approx(1059.7 * 5322.19 * l0 / 0.25e6, rel=1e-4)
    assert np.all(t.mass > 0) and np.all(t.l0 > 0)
    # myolegs' glmax3 range/lengthrange pair implies L0 = 0.41 m and a negative slack length;
    # every other muscle has a positive tendon slack length
    odd = {t.names[k] for k in np.flatnonzero(t.lt <= 0)}
    assert odd == {"glmax3_r", "glmax3_l"}
    groups = {g: sorted(t.names[k] for k in idx) for g, idx in t.imr_groups.items()}
    assert groups["addmag_r"] == ["addmagDist_r", "addmagIsch_r", "addmagMid_r", "addmagProx_r"]
    assert groups["glmax_l"] == ["glmax1_l", "glmax2_l", "glmax3_l"]
    assert set(groups) == {f"{g}_{s}" for g in ("addmag", "glmax", "glmed", "glmin") for s in "rl"}
    assert sum(1 for g in t.group if g) == 2 * (4 + 3 + 3 + 3)
    assert [t.names[t.mirror[k]] for k in (0, 40)] == ["addbrev_l", "addbrev_r"]
    assert set(t.side) == {"r", "l"} and (t.side == "r").sum() == 40


def test_vectorised_curves_match_mujoco(human):
    m = human.model
    mus = human.muscle_actuators
    rng = np.random.default_rng(0)
    lr, acc0, gp, bp = (
        m.actuator_lengthrange[mus],
        m.actuator_acc0[mus],
        m.actuator_gainprm[mus],
        m.actuator_biasprm[mus],
    )
    l0 = (lr[:, 1] - lr[:, 0]) / (gp[:, 1] - gp[:, 0])
    # normalised length 0.2..2.0 and velocity -1.3..1.3 (in l0 * vmax units): every branch
    L = rng.uniform(0.2, 2.0, (40, 80))
    V = rng.uniform(-1.3, 1.3, (40, 80))
    length = lr[:, 0] + (L - gp[:, 0]) * l0
    vel = V * l0 * gp[:, 6]
    ref_g = np.array(
        [
            [mujoco.mju_muscleGain(length[k, i], vel[k, i], lr[i], acc0[i], gp[i, :9]) for i in range(80)]
            for k in range(40)
        ]
    )
    ref_b = np.array(
        [
            [mujoco.mju_muscleBias(length[k, i], lr[i], acc0[i], bp[i, :9]) for i in range(80)]
            for k in range(40)
        ]
    )
    assert np.count_nonzero(ref_g) > 100 and np.count_nonzero(ref_b) > 100
    np.testing.assert_allclose(muscle_gain(length, vel, lr, acc0, gp), ref_g, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(muscle_bias(length, lr, acc0, bp), ref_b, rtol=1e-12, atol=1e-9)
    fast = MuscleCurves(lr, acc0, gp, bp)
    np.testing.assert_allclose(fast.gain(length, vel), ref_g, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(fast.bias(length), ref_b, rtol=1e-10, atol=1e-9)


@pytest.mark.parametrize("consistent", [True, False])
def test_affine_map_equals_qfrc_actuator(human, amap, consistent):
    s = random_states(human, 12, np.random.default_rng(1), consistent)
    f = amap(s["qpos"], s["moment"], s["length"], s["velocity"])
    assert f.A.shape == (12, 31, 80) and f.b.shape == (12, 31) and f.A_reduced.shape == (12, 80, 4)
    tau = np.einsum("nrm,nm->nr", f.A, s["act"]) + f.b
    assert rel_err(tau, s["ref"]) < 1e-8
    assert rel_err(f.torque(s["act"]), s["ref"]) < 1e-8
    # muscle forces are MuJoCo's actuator_force = gain a + bias, per muscle
    assert np.all(f.gain <= 0) and np.all(f.bias <= 0)


def test_per_sim_parameters_follow_a_modified_model(human, amap):
    """A weakened / contracted muscle set in one sim's gainprm equals MuJoCo run on a model
    edited the same way (docs/method.md sec. 14: force x (1 - s); range / c)."""
    m2 = copy.copy(human.model)
    sol = [human.muscle_names.index(n) for n in ("soleus_r", "gasmed_r", "gaslat_r")]
    ids = human.muscle_actuators[sol]
    for prm in (m2.actuator_gainprm, m2.actuator_biasprm):
        prm[ids, 2] *= 0.7
        prm[ids, :2] /= 0.8
    rng = np.random.default_rng(2)
    s1 = random_states(human, 4, rng, model=m2)
    gp = np.repeat(human.model.actuator_gainprm[None], 4, 0)
    bp = np.repeat(human.model.actuator_biasprm[None], 4, 0)
    gp[:], bp[:] = m2.actuator_gainprm, m2.actuator_biasprm
    f = amap(s1["qpos"], s1["moment"], s1["length"], s1["velocity"], gp, bp)
    assert rel_err(np.einsum("nrm,nm->nr", f.A, s1["act"]) + f.b, s1["ref"]) < 1e-8
    f0 = amap(s1["qpos"], s1["moment"], s1["length"], s1["velocity"])  # back to healthy: differs
    assert rel_err(np.einsum("nrm,nm->nr", f0.A, s1["act"]) + f0.b, s1["ref"]) > 1e-3


def test_activation_dynamics_model_maps_activation():
    h = build_model(ModelConfig(activation_dynamics=True), ExoConfig(enabled=False))
    s = random_states(h, 4, np.random.default_rng(4))
    f = MuscleAffineMap(h)(s["qpos"], s["moment"], s["length"], s["velocity"])
    assert rel_err(f.torque(s["act"]), s["ref"]) < 1e-8


def test_related_dofs_reduction(human, amap):
    """Each muscle's MuJoCo moment arms vanish outside its related rows; A_reduced holds the rest."""
    s = random_states(human, 3, np.random.default_rng(5))
    f = amap(s["qpos"], s["moment"], s["length"], s["velocity"])
    m = human.model
    assert amap.width == 4
    names = human.muscle_names
    rel = lambda name: [human.indep_names[r] for r in amap.related_rows[names.index(name)] if r >= 0]
    assert rel("soleus_r") == ["ankle_angle_r", "subtalar_angle_r"]
    assert rel("recfem_l") == ["hip_flexion_l", "hip_adduction_l", "hip_rotation_l", "knee_angle_l"]
    assert rel("gasmed_r") == ["knee_angle_r", "ankle_angle_r", "subtalar_angle_r"]
    assert rel("vaslat_r") == ["knee_angle_r"]
    pattern = mujoco.MjData(m)
    mujoco.mj_forward(m, pattern)
    for n in range(3):
        dense = np.zeros((m.nu, m.nv))
        mujoco.mju_sparse2dense(
            dense, s["moment"][n], pattern.moment_rownnz, pattern.moment_rowadr, pattern.moment_colind
        )
        proj = np.array([human.coupling.project(dense[a], s["qpos"][n]) for a in human.muscle_actuators])
        for i in range(80):
            mask = np.ones(31, bool)
            mask[amap.related_rows[i][amap.related_rows[i] >= 0]] = False
            assert np.abs(proj[i, mask]).max() <= 1e-9 * max(1.0, np.abs(proj[i]).max())
            for w, r in enumerate(amap.related_rows[i]):
                if r >= 0:
                    assert f.A_reduced[n, i, w] == pytest.approx(f.A[n, r, i], rel=1e-14, abs=1e-14)
                    expected = proj[i, r] * f.gain[n, i]
                    assert f.A_reduced[n, i, w] == pytest.approx(expected, rel=1e-9, abs=1e-9)
                else:
                    assert f.A_reduced[n, i, w] == 0.0


def test_leg_rows_map_is_the_restriction(human, amap):
    s = random_states(human, 3, np.random.default_rng(6))
    full = amap(s["qpos"], s["moment"], s["length"], s["velocity"])
    legs = MuscleAffineMap(human, human.leg_rows)(s["qpos"], s["moment"], s["length"], s["velocity"])
    np.testing.assert_allclose(legs.A, full.A[:, human.leg_rows], rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(legs.b, full.b[:, human.leg_rows], rtol=1e-14, atol=1e-12)
    assert np.abs(full.A[:, human.upper_rows]).max() == 0 and np.abs(full.A[:, human.root_rows]).max() == 0
    with pytest.raises(ValueError, match="not among the map's rows"):
        MuscleAffineMap(human, human.upper_rows)


def test_dense_terms_equal_the_reference_call(human):
    """The env's hot path (dense A written into a reused buffer, curves checked by the caller)
    gives exactly __call__'s A, b, gain and bias, also with per-sim parameters and after the
    buffer held another state."""
    amap = MuscleAffineMap(human, rows=human.leg_rows)
    rng = np.random.default_rng(7)
    n = 6
    gp = np.repeat(human.model.actuator_gainprm[None], n, 0)
    bp = np.repeat(human.model.actuator_biasprm[None], n, 0)
    gp[1, human.muscle_actuators, 2] *= 0.6
    buf = np.zeros((n, len(human.leg_rows), len(human.muscle_actuators)))
    buf32 = np.zeros_like(buf, dtype=np.float32)
    for params in ((None, None), (gp, bp)):
        for seed in range(2):
            s = random_states(human, n, np.random.default_rng(seed + 10 * rng.integers(9)))
            args = (s["qpos"], s["moment"], s["length"], s["velocity"])
            ref = amap(*args, *params)
            curves = amap.curves(*params)
            A, b, gain, bias, slots = amap.dense_terms(*args, curves, buf)
            assert A is buf
            for got, want in ((A, ref.A), (b, ref.b), (gain, ref.gain), (bias, ref.bias)):
                np.testing.assert_array_equal(got, want)
            np.testing.assert_array_equal(slots, ref.A.reshape(n, -1)[:, amap.dense_pos])
            A32 = amap.dense_terms(*args, curves, buf32).A  # the MCN's float32 copy: a cast of A
            np.testing.assert_array_equal(A32, ref.A.astype(np.float32))
