"""The standing task's quiet-standing posture: centre of mass 5 cm in front of the ankles, feet flat."""

import mujoco
import numpy as np
import pytest

from exoplore.config import ExoConfig, ModelConfig
from exoplore.sim.model import build_model, lowest_point
from exoplore.sim.standing import ANKLE_JOINTS, COM_AHEAD_OF_ANKLE_M, quiet_standing_qpos


@pytest.fixture(scope="module")
def human():
    return build_model(ModelConfig(), ExoConfig(enabled=False))


def com_minus_ankles_x(human, qpos) -> float:
    """Mass-weighted mean of the body centres (not subtree_com) minus the mean ankle anchor, x."""
    m, d = human.model, mujoco.MjData(human.model)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(m, d)
    com = (m.body_mass[:, None] * d.xipos).sum(0) / m.body_mass.sum()
    return float(com[0] - np.mean([d.xanchor[m.joint(j).id][0] for j in ANKLE_JOINTS]))


def test_neutral_pose_tips_backwards_and_the_quiet_stance_leans_over_the_ankles(human):
    assert com_minus_ankles_x(human, human.place_on_floor(human.standing_qpos)) < 0.0
    q = quiet_standing_qpos(human)
    assert com_minus_ankles_x(human, q) == pytest.approx(COM_AHEAD_OF_ANKLE_M, abs=1e-4)
    lean = 2 * np.arcsin(q[5])  # root pitch (rotation about +y)
    for joint in ANKLE_JOINTS:  # the ankles dorsiflex by the lean: shank and body tilt, feet stay put
        adr = human.model.jnt_qposadr[human.model.joint(joint).id]
        assert q[adr] - human.standing_qpos[adr] == pytest.approx(lean)
    assert 0.02 < lean < 0.15  # a few degrees, as in human quiet stance


def test_quiet_stance_has_flat_feet_on_the_floor(human):
    q = quiet_standing_qpos(human)
    d = mujoco.MjData(human.model)
    lows = [lowest_point(human.model, d, q, np.array([g])) for g in human.foot_geoms]
    assert min(lows) == pytest.approx(0.0, abs=1e-9)
    assert max(lows) < 1e-3  # heel and toe boxes all touch: the foot is not tilted


def test_an_impossible_lean_fails_naming_the_value(human):
    with pytest.raises(ValueError, match="com_ahead_m=2.0"):
        quiet_standing_qpos(human, com_ahead_m=2.0)


def test_the_standing_task_resets_to_the_quiet_stance(compose):
    from exoplore.learn.training_env import make_training_env

    env = make_training_env(compose(["experiment=stand", "env.physics_threads=1"]), num_envs=2)
    try:
        env.reset()
        sim = env.sim
        qpos = sim.backend.qpos
        expected = quiet_standing_qpos(sim.human)
        # the root leans forward
        np.testing.assert_allclose(qpos[:, 3:7], np.broadcast_to(expected[3:7], (2, 4)), atol=1e-9)
        np.testing.assert_allclose(sim.reference.pose(np.zeros(1))[0], expected[sim.pd_qpos])
    finally:
        env.close()
