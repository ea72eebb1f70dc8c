"""Left/right mirroring: involutions, kinematic correctness of the joint signs, obs covariance."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch

from exoplore.envs.mirror import POS_SIGN, PoseMirror, SignedPermutation, joint_mirror, other_side
from exoplore.envs.simulation import OBS_BODIES

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def env():
    from exoplore.learn.training_env import make_training_env
    from tests.helpers import base_cfg

    return make_training_env(base_cfg("gems", "healthy"), num_envs=2)


def random_state(human, rng):
    q = human.standing_qpos.copy()
    lo, hi = human.model.jnt_range[human.model.dof_jntid[human.pd_dofs]].T
    q[human.pd_qpos] = lo + (hi - lo) * rng.uniform(0.3, 0.7, len(lo))
    q[0:3] = (0.3, 0.05, 0.9)
    rot = rng.normal(size=3) * 0.2
    angle = np.linalg.norm(rot)
    q[3:7] = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * rot / angle])
    q = human.consistent_qpos(q)
    v = rng.normal(size=human.model.nv)
    coupling = human.coupling
    v[coupling.dep_dofs] = coupling.derivative(q) * v[coupling.knee_dofs]
    return q, v


def test_signed_permutations_are_involutions(env):
    rng = np.random.default_rng(0)
    for m in (env.layout.mirror, env.action_mirror, joint_mirror(env.pd_names)):
        x = rng.normal(size=(5, len(m)))
        np.testing.assert_array_equal(m(m(x)), x)
        assert not np.allclose(m(x), x)  # it does something
    with pytest.raises(ValueError, match="involution"):
        SignedPermutation(np.array([1, 2, 0]), np.ones(3))
    assert other_side("femur_r") == "femur_l" and other_side("torso") == "torso"


def test_muscle_mirror_swaps_sides(env):
    names = env.sim.human.muscle_names
    perm = env.muscle_mirror
    np.testing.assert_array_equal(perm[perm], np.arange(len(names)))
    assert all(names[perm[i]] == other_side(n) for i, n in enumerate(names))


def test_joint_mirror_reflects_every_body(env):
    """Mirrored joint angles put each body at the reflection of its other-side counterpart."""
    human = env.sim.human
    m, d = human.model, mujoco.MjData(human.model)
    mirror = PoseMirror(human)
    rng = np.random.default_rng(1)
    ids = np.array([m.body(b).id for b in OBS_BODIES])
    swap = np.array([OBS_BODIES.index(other_side(b)) for b in OBS_BODIES])
    for _ in range(3):
        q, _ = random_state(human, rng)
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        pos = d.xpos[ids].copy()
        d.qpos[:] = mirror.qpos(q)
        mujoco.mj_kinematics(m, d)
        np.testing.assert_allclose(d.xpos[ids][swap], pos * POS_SIGN, atol=2e-3)


def _obs(env, q, v, mirrored):
    s = env.sim
    s.backend.reset(np.arange(len(q)), q, v)
    kin = s.kinematics()
    n = len(q)
    zeros = np.zeros((n, len(s.leg_dofs)))
    return env.layout.build(
        root_pos=kin["pos"][:, 0],
        root_rot=kin["rot"][:, 0],
        body_pos=kin["pos"],
        body_rot=kin["rot"],
        body_lin_vel=kin["lin_vel"],
        body_ang_vel=kin["ang_vel"],
        foot_target=kin["heel"].mean(1),  # midline point
        foot_contact=kin["contact"].astype(float),
        target_velocity=np.ones(n),
        phases=np.zeros((n, 3)),
        pathology=np.zeros((n, 5)),
        passive_torque=zeros,
        torque_min=zeros,
        torque_max=zeros,
        exo_history=np.zeros((n, 2, 32)),
        mirrored=mirrored,
    )


def test_observation_of_mirrored_state_is_mirrored_observation(env):
    human = env.sim.human
    mirror = PoseMirror(human)
    q, v = random_state(human, np.random.default_rng(2))
    qs = np.stack([q, mirror.qpos(q)])
    vs = np.stack([v, mirror.qvel(q, v)])
    obs = _obs(env, qs, vs, np.zeros(2, bool))
    kin_dims = slice(0, env.layout.slices["body_ang_vel"].stop)
    np.testing.assert_allclose(obs[1, kin_dims], env.layout.mirror(obs[0])[kin_dims], atol=5e-3)
    # the mirrored flag applies the same map (phases aside)
    flagged = _obs(env, qs, vs, np.array([True, False]))
    np.testing.assert_allclose(flagged[0, kin_dims], obs[1, kin_dims], atol=5e-3)


def test_symmetric_standing_pose_maps_to_itself(env):
    human = env.sim.human
    q = np.stack([human.standing_qpos] * 2)
    obs = _obs(env, q, np.zeros((2, human.model.nv)), np.zeros(2, bool))
    np.testing.assert_allclose(env.layout.mirror(obs[0]), obs[0], atol=2e-3)


def _mirrored_pair(env, phase):
    """Sims 0 and 1 on mirror-image walking states (the reference pose and velocity at ``phase``
    and its mirror), sim 1 half a cycle on, so that its MCN sees it mirrored."""
    s = env.sim
    phases = np.array([phase, phase + 0.5])
    env.set_params(stride_ratio=1.0, cadence_ratio=1.0, kappa=0.0, delay=0.0, phase0=phases)
    env.reset()
    mirror = PoseMirror(s.human)
    q, v = s.backend.qpos[0].copy(), s.backend.qvel[0].copy()
    s.backend.reset(np.array([1]), mirror.qpos(q)[None], mirror.qvel(q, v)[None])


def test_mcn_frame_is_an_involution(env):
    frame = env.sim.mcn_frame
    rng = np.random.default_rng(4)
    A = rng.normal(size=(3, len(env.sim.leg_dofs), len(env.sim.muscles)))
    np.testing.assert_array_equal(frame.matrix(frame.matrix(A)), A)
    # a muscle's moment arm on a DoF moves to its mirror muscle on the mirrored DoF
    m, d = 5, 3
    B = np.zeros_like(A[:1])
    B[0, d, m] = 1.0
    assert frame.matrix(B)[0, frame.legs.perm[d], frame.muscles[m]] == 1.0


class _FirstSubstep:
    """An rng stand-in: every sim keeps the MCN tuple of substep 0."""

    def integers(self, low, high, size):
        return np.zeros(size, dtype=np.int64)


def test_mirrored_mcn_sees_one_frame_and_keeps_what_it_saw(env):
    """env.mirror_mcn: for a mirror-image pair, the second-half sim's MCN input is the mirror of
    its world-frame input, i.e. the first sim's input (the pair starts exactly mirrored); its
    activations come back mirrored, and its kept tuple is the input the MCN saw."""
    s = env.sim
    seen = []
    w = np.random.default_rng(5).normal(size=(len(s.leg_dofs), len(s.muscles))) / 20.0

    def mcn(A, tau):  # any map of (A, tau); deliberately not mirror-equivariant
        seen.append((A.copy(), tau.copy()))
        return 1.0 / (1.0 + np.exp(-(np.einsum("nlm,lm->nm", A, w) + tau @ w / 10.0)))

    saved = (s.activation_fn, s.mirror_mcn, s.rng)
    try:
        s.activation_fn, s.rng = mcn, _FirstSubstep()
        for mirror_mcn in (True, False):
            s.mirror_mcn = mirror_mcn
            _mirrored_pair(env, 0.2)
            seen.clear()
            out = s.control_step(np.zeros((2, s.n_pd + 1)))
            A, tau = seen[0]
            scale = np.abs(A[0]).max()
            if mirror_mcn:
                np.testing.assert_allclose(A[1], A[0], atol=1e-5 * scale)
                np.testing.assert_allclose(out["A"][1], A[1], rtol=1e-6, atol=1e-6 * scale)
                np.testing.assert_allclose(out["tau_mcn"] - out["b"], tau, rtol=1e-6, atol=1e-6)
                A_last, tau_last = seen[-1]  # the last substep's input: its activations are applied
                a1 = mcn(A_last[1:], tau_last[1:])
                np.testing.assert_allclose(s.last_activation[1], s.mcn_frame.activations(a1)[0], rtol=1e-6)
            else:  # one frame for the cycle: the pair's inputs are each other's mirror
                np.testing.assert_allclose(s.mcn_frame.matrix(A[1:])[0], A[0], atol=1e-5 * scale)
                assert np.abs(A[1] - A[0]).max() > 0.2 * scale
                np.testing.assert_allclose(out["A"][1], A[1], rtol=1e-6, atol=1e-6 * scale)
    finally:
        s.activation_fn, s.mirror_mcn, s.rng = saved
        env.clear_params()
