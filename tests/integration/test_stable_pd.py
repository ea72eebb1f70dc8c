import mujoco
import numpy as np
import pytest
import torch

from exoplore.constants import DEFAULT_KP
from exoplore.sim.stable_pd import StablePD, critical_damping, gains_by_name

torch.set_num_threads(1)
DT = 0.002


def random_problem(n=6, nv=7, seed=0):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(n, nv, nv))
    M = a @ a.transpose(0, 2, 1) + nv * np.eye(nv)  # SPD like a mass matrix
    kp = rng.uniform(30, 300, nv)
    kp[:2] = 0.0  # unactuated DoFs (e.g. part of a free root)
    return (
        M,
        rng.normal(size=(n, nv)) * 10,
        rng.normal(size=(n, nv)),
        rng.normal(size=(n, nv)) * 0.1,
        rng.normal(size=(n, nv)),
        kp,
    )


def test_batched_torque_matches_tan_2011_formula_per_sim():
    M, bias, qvel, err, tau_ext, kp = random_problem()
    kv = critical_damping(kp)
    tau = StablePD(kp, None, DT)(M, bias, qvel, err, tau_ext)
    for i in range(M.shape[0]):  # the formula written out, with an explicit inverse
        Kp, Kv = np.diag(kp), np.diag(kv)
        qdd = np.linalg.inv(M[i] + DT * Kv) @ (-bias[i] - Kp @ err[i] - Kv @ qvel[i] + tau_ext[i])
        expected = -Kp @ err[i] - Kv @ (qvel[i] + qdd * DT)
        np.testing.assert_allclose(tau[i], expected, rtol=1e-10, atol=1e-10)
    assert np.all(tau[:, :2] == 0.0)  # zero gain -> zero torque


def test_applied_torque_produces_the_predicted_acceleration():
    # Second check: with tau applied, M qdd = tau + tau_ext - bias must give back the qdd that
    # makes tau = -Kp e - Kv (qd + qdd dt), i.e. the damper sees the next-step velocity.
    M, bias, qvel, err, tau_ext, kp = random_problem(seed=3)
    kv = np.sqrt(2 * kp)
    tau = StablePD(kp, kv, DT)(M, bias, qvel, err, tau_ext)
    qdd = np.linalg.solve(M, (tau + tau_ext - bias)[..., None])[..., 0]
    np.testing.assert_allclose(tau, -kp * err - kv * (qvel + qdd * DT), rtol=1e-9, atol=1e-9)
    # tau_ext is optional and means zero.
    np.testing.assert_allclose(
        StablePD(kp, kv, DT)(M, bias, qvel, err),
        StablePD(kp, kv, DT)(M, bias, qvel, err, np.zeros_like(bias)),
    )


def test_input_errors_name_the_problem():
    M, bias, qvel, err, _, kp = random_problem()
    spd = StablePD(kp, None, DT)
    with pytest.raises(ValueError, match="M has shape"):
        spd(M[:, :3, :3], bias, qvel, err)
    with pytest.raises(ValueError, match="dt"):
        StablePD(kp, None, 0.0)
    with pytest.raises(ValueError, match="finite and >= 0"):
        StablePD(-kp, None, DT)


def myolegs_names():
    return [
        "hip_flexion_r",
        "hip_adduction_r",
        "hip_rotation_r",
        "knee_angle_translation2_r",
        "knee_angle_r",
        "knee_angle_beta_rotation1_r",
        "ankle_angle_r",
        "subtalar_angle_r",
        "mtp_angle_r",
        "lumbar_extension",
        "arm_flex_l",
        "elbow_flex_l",
        "root",
    ]


def test_gains_by_name_patterns():
    kp = dict(zip(myolegs_names(), gains_by_name(myolegs_names(), DEFAULT_KP), strict=True))
    assert (kp["hip_flexion_r"], kp["hip_adduction_r"], kp["hip_rotation_r"]) == (250, 200, 50)
    assert kp["knee_angle_r"] == 250 and kp["ankle_angle_r"] == 250 and kp["lumbar_extension"] == 200
    # Knee/patella DoFs slaved by equality constraints and the root stay unactuated.
    assert kp["knee_angle_translation2_r"] == kp["knee_angle_beta_rotation1_r"] == kp["root"] == 0
    assert 30 <= kp["arm_flex_l"] <= 100 and 30 <= kp["elbow_flex_l"] <= 100
    # A bare key is a prefix; the first matching key wins.
    g = gains_by_name(["hip_flexion_r", "hip_adduction_r"], {"hip_flex": 1.0, "hip": 2.0}, default=-1)
    np.testing.assert_array_equal(g, [1.0, 2.0])
    with pytest.raises(ValueError, match="hip"):
        gains_by_name(["hip_flexion_r"], {"hip": -3.0})


def hanging_myolegs():
    """myolegs with the pelvis fixed in the air: free joint deleted (pelvis welded to world),
    raised so the feet clear the floor, contacts off (the torso geoms become world geoms,
    which the parent filter no longer excludes)."""
    myo_sim = pytest.importorskip("myo_sim")
    spec = myo_sim.load_spec("myolegs")
    spec.delete(spec.joint("root"))
    spec.body("Full Body").pos = [0.0, 0.0, 1.2]
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    return spec.compile()


def run_pd(m, targets, torque_fn, seconds=5.0, on=None):
    """Step one MjData per target for ``seconds``; qfrc_applied = torque_fn(M, bias, qvel, qpos,
    known) (batched over sims), ``known`` = passive + actuator (muscle passive) + constraint
    forces, the last two from the previous step. Returns per step and sim the max
    |q - q_target| over the DoFs ``on`` (all by default), and the MjData."""
    on = np.ones(m.nv, dtype=bool) if on is None else on
    datas = [mujoco.MjData(m) for _ in targets]
    M = np.zeros((len(datas), m.nv, m.nv))
    errors = []
    for _ in range(int(seconds / m.opt.timestep)):
        for i, d in enumerate(datas):
            mujoco.mj_step1(m, d)  # position/velocity stages: M and qfrc_bias at this state
            mujoco.mj_fullM(m, d, M[i])
        stack = [np.array([getattr(d, f) for d in datas]) for f in ("qfrc_bias", "qvel", "qpos")]
        known = np.array([d.qfrc_passive + d.qfrc_actuator + d.qfrc_constraint for d in datas])
        tau = torque_fn(M, *stack, known)
        for i, d in enumerate(datas):
            d.qfrc_applied[:] = tau[i]
            mujoco.mj_step2(m, d)
        errors.append(np.abs(stack[2] - targets)[:, on].max(axis=1))
    return np.array(errors), datas


def test_stable_pd_holds_myolegs_pose_at_paper_gains(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo appends its instability warnings to ./MUJOCO_LOG.TXT
    m = hanging_myolegs()
    assert m.opt.timestep == DT and m.nq == m.nv  # hinge/slide only after removing the root
    names = [m.joint(m.dof_jntid[i]).name for i in range(m.nv)]
    kp = gains_by_name(names, DEFAULT_KP)
    on = kp > 0
    assert on.sum() == 14  # 7 independent DoFs per leg
    targets = np.zeros((2, m.nv))
    poses = {"hip_flexion": (0.1, 0.3), "knee_angle": (0.2, 0.5), "ankle_angle": (-0.1, 0.1)}
    for side in "rl":  # sim 0: quiet standing, sim 1: flexed hips and knees
        for joint, per_sim in poses.items():
            targets[:, names.index(f"{joint}_{side}")] = per_sim
    targets[:, ~on] = 0.0
    spd = StablePD(kp, None, DT)

    def stable(M, bias, qvel, qpos, known):
        err = np.where(on, qpos + qvel * DT - targets, 0.0)  # hinge DoFs only
        return np.where(on, spd(M, bias, qvel, err, known), 0.0)

    def explicit(M, bias, qvel, qpos, known):
        return np.where(on, -kp * (qpos - targets) - spd.kv * qvel, 0.0)

    err, datas = run_pd(m, targets, stable, on=on)
    assert np.all(np.isfinite([d.qpos for d in datas]))
    # After settling (1 s) every PD DoF stays within 0.05 rad of its target for the other 4 s.
    assert err[500:].max() < 0.05, err[500:].max()
    # The residual is the static spring error against gravity and passive muscle forces: at
    # rest, with every known force in tau_ext, the predicted qdd is 0, tau = -Kp e balances
    # the load and e = load / kp.
    for d, target in zip(datas, targets, strict=True):
        mujoco.mj_forward(m, d)
        assert np.abs(d.qvel[on]).max() < 1e-3  # settled, not oscillating
        load = d.qfrc_actuator + d.qfrc_passive + d.qfrc_constraint - d.qfrc_bias
        np.testing.assert_allclose((d.qpos - target)[on], load[on] / kp[on], atol=2e-3)
    # Explicit PD with the same gains at dt = 2 ms is unstable (light feet/toes segments).
    err_explicit, _ = run_pd(m, targets, explicit, seconds=2.0, on=on)
    assert not (np.nanmax(err_explicit[-100:]) < 1.0)


# Stability bound with MuJoCo's semi-implicit Euler (our analysis, 1 DoF, dt kv >> I): the
# update matrix of (e, v) has determinant ~ -kp dt / kv, so stable PD needs kv > kp dt.
# kv = sqrt(2 kp) meets it up to kp = 2 / dt^2 = 5e5 at dt = 2 ms, 2000x the paper's largest
# gain; above that pass a larger kv.
@pytest.mark.parametrize(
    "kp, kv, stable",
    [(1e2, None, True), (1e4, None, True), (2e5, None, True), (1e6, None, False), (1e6, 2 * 1e6 * DT, True)],
)
def test_stable_pd_on_a_pendulum_up_to_the_kv_bound(kp, kv, stable, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # keep MuJoCo's instability warnings out of the repository
    spec = mujoco.MjSpec()
    spec.option.timestep = DT
    body = spec.worldbody.add_body(pos=[0, 0, 1])
    body.add_joint(type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0])
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.02], pos=[0, 0, -0.1], mass=1.0)
    m = spec.compile()
    target = np.array([[0.5]])
    spd = StablePD(np.array([kp]), None if kv is None else np.array([kv]), DT)
    err, datas = run_pd(
        m,
        target,
        lambda M, bias, qvel, qpos, known: spd(M, bias, qvel, qpos + qvel * DT - target, known),
        seconds=1.0,
    )
    if not stable:
        assert not (np.nanmax(err) < 10.0)
        return
    assert np.all(np.isfinite(err)) and err.max() <= 0.5 + 1e-9  # no overshoot past the start
    assert abs(datas[0].qpos[0] - 0.5) < 0.01
    if kp >= 1e4:  # explicit PD: sqrt(kp / I) dt >= 2 and kv dt / I >> 1 -> diverges
        exp_err, _ = run_pd(
            m, target, lambda M, bias, qvel, qpos, known: -kp * (qpos - target) - spd.kv * qvel, seconds=0.2
        )
        assert not (np.nanmax(exp_err) < 10.0)


TREE_XML = """
<mujoco>
  <worldbody>
    <body name="base"><freejoint/><geom size="0.1" mass="5"/>
      <body name="a1" pos="0.2 0 0"><joint type="hinge" axis="0 1 0"/><geom size="0.05" mass="1"/>
        <body name="a2" pos="0.2 0 0"><joint type="hinge" axis="1 0 0"/><joint type="hinge" axis="0 0 1"/>
          <geom size="0.03" mass="0.01"/></body></body>
      <body name="b1" pos="-0.2 0 0"><joint type="ball"/><geom size="0.05" mass="2"/>
        <body name="b2" pos="-0.2 0 0"><joint type="slide" axis="1 0 0"/><geom size="0.03" mass="0.5"/></body>
      </body>
    </body>
  </worldbody>
</mujoco>"""


def tree_states(n, seed):
    """n random states of a branching tree (free base, hinge/ball/slide children): MuJoCo's
    sparse M (MjData.M), the dense M, bias and velocities."""
    m = mujoco.MjModel.from_xml_string(TREE_XML)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(seed)
    csr, dense, bias, qvel = [], [], [], []
    for _ in range(n):
        d.qpos[:] = m.qpos0 + rng.normal(0, 0.5, m.nq)
        d.qpos[3:7] /= np.linalg.norm(d.qpos[3:7])
        d.qpos[10:14] /= np.linalg.norm(d.qpos[10:14])  # the ball joint's quaternion
        d.qvel[:] = rng.normal(0, 1, m.nv)
        mujoco.mj_forward(m, d)
        full = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, full)
        csr.append(d.M.copy())
        dense.append(full)
        bias.append(d.qfrc_bias.copy())
        qvel.append(d.qvel.copy())
    return m, np.array(csr), np.array(dense), np.array(bias), np.array(qvel)


def test_sparse_path_equals_the_dense_lu_on_a_branching_tree():
    """torque_csr (the env's hot path: MuJoCo's sparse L'DL of M + dt Kv, one sim at a time)
    equals __call__ (dense LU) to rounding; masked sims get the identity in place of M."""
    m, csr, dense, bias, qvel = tree_states(7, seed=4)
    assert m.nv == 13 and m.nM < m.nv * (m.nv + 1) // 2  # sparse: the branches do not couple
    rng = np.random.default_rng(5)
    kp = rng.uniform(30, 300, m.nv)
    kp[:6] = 0.0  # the free base
    err, tau_ext = rng.normal(size=qvel.shape) * 0.1, rng.normal(size=qvel.shape)
    spd = StablePD(kp, None, DT)
    ref = spd(dense, bias, qvel, err, tau_ext)
    tau = spd.torque_csr(m, csr, bias, qvel, err, tau_ext)
    np.testing.assert_allclose(tau, ref, rtol=1e-10, atol=1e-10 * np.abs(ref).max())
    np.testing.assert_allclose(
        spd.torque_csr(m, csr, bias, qvel, err),
        spd(dense, bias, qvel, err),
        rtol=1e-10,
        atol=1e-10 * np.abs(ref).max(),
    )
    mask = np.zeros(7, bool)
    mask[[1, 4]] = True
    eye = np.where(mask[:, None, None], np.eye(m.nv), dense)
    np.testing.assert_allclose(
        spd.torque_csr(m, csr, bias, qvel, err, tau_ext, identity=mask),
        spd(eye, bias, qvel, err, tau_ext),
        rtol=1e-10,
        atol=1e-8,
    )
    with pytest.raises(ValueError, match="M_csr has shape"):
        spd.torque_csr(m, csr[:, :-1], bias, qvel, err)


def test_sparse_path_falls_back_to_lu_for_an_indefinite_matrix(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo logs the inertia warning to ./MUJOCO_LOG.TXT
    m, csr, dense, bias, qvel = tree_states(3, seed=6)
    rows = np.repeat(np.arange(m.nv), m.M_rownnz)
    diag = np.flatnonzero(rows == m.M_colind)
    csr[1, diag[-1]] = -2.0  # last DoF: negative inertia, no L'DL without pivoting
    dense[1, -1, -1] = -2.0
    kp = np.full(m.nv, 100.0)
    kp[:6] = 0.0
    err = np.random.default_rng(7).normal(size=qvel.shape) * 0.1
    spd = StablePD(kp, None, DT)
    np.testing.assert_allclose(
        spd.torque_csr(m, csr, bias, qvel, err), spd(dense, bias, qvel, err), rtol=1e-10, atol=1e-8
    )


@pytest.mark.parametrize("kp", [50.0, 250.0])
def test_tracking_damping_removes_the_lag_behind_a_moving_target(kp):
    """A unit mass following q_target = v t: damping the absolute velocity settles at the
    analytic lag kv v / kp behind the target (89 ms at kp 250, kv = sqrt(2 kp)); damping the
    error against the target's velocity (Tan et al. 2011) settles on the target."""
    v, steps = 0.5, 4000  # rad/s; 8 s of semi-implicit Euler at dt = 2 ms, long past settling
    spd = StablePD(np.array([kp]), None, DT)
    lag = {}
    for mode in ("absolute", "tracking"):
        q = qd = t = 0.0
        for _ in range(steps):
            target = v * (t + DT)  # the target at the next position, as the error uses it
            damped = qd - (v if mode == "tracking" else 0.0)
            err = np.array([[q + qd * DT - target]])
            tau = spd(np.ones((1, 1, 1)), np.zeros((1, 1)), np.array([[damped]]), err)[0, 0]
            qd += tau * DT  # unit mass, no gravity
            q += qd * DT
            t += DT
        lag[mode] = (v * t - q) / v  # seconds behind the target
    assert lag["absolute"] == pytest.approx(np.sqrt(2 * kp) / kp, rel=1e-3)
    assert abs(lag["tracking"]) < 1e-3 * lag["absolute"]
