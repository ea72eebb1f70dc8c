"""Virtual root assistance: the force law by hand and the decay rules (in the env and the trainer:
tests/integration/test_root_assist_env.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from exoplore.config import ConfigError
from exoplore.sim.root_assist import RootSpring, make_root_assist

UPRIGHT = [1.0, 0.0, 0.0, 0.0]


def spring(**kw) -> RootSpring:
    return RootSpring(**kw).bind(2)


def test_force_matches_the_hand_computed_servo():
    s = spring(
        kp_lateral=1000.0,
        kp_vertical=2000.0,
        kv_linear=100.0,
        kv_forward=300.0,
        kp_rotation=500.0,
        kv_rotation=50.0,
        episode_floor=1.0,
    )
    start = np.array([[0.0, 0.0, 0.9, *UPRIGHT], [1.0, 0.2, 0.9, *UPRIGHT]])
    s.reset(np.arange(2), start, np.array([1.2, 1.0]))
    # sim 0: moved 0.5 m forward (no forward spring), 0.1 m left, 0.05 m down; sim 1 pitched 0.2 rad
    half = 0.1
    qpos = np.array([[0.5, 0.1, 0.85, *UPRIGHT], [1.0, 0.2, 0.9, math.cos(half), 0.0, math.sin(half), 0.0]])
    qvel = np.array([[1.0, 0.2, -0.1, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0, 0.3, 0.0]])
    f = s.force(qpos, qvel, np.zeros(2))
    np.testing.assert_allclose(
        f[0],
        [300.0 * (1.2 - 1.0), -1000.0 * 0.1 - 100.0 * 0.2, 2000.0 * 0.05 - 100.0 * (-0.1), 0.0, 0.0, 0.0],
        atol=1e-9,
    )
    # rotation about the body y axis by 0.2 rad: torque -kp * 0.2 - kv * 0.3 about y (body frame)
    np.testing.assert_allclose(f[1], [0.0, 0.0, 0.0, 0.0, -500.0 * 0.2 - 50.0 * 0.3, 0.0], atol=1e-9)


def test_strength_fades_within_an_episode_and_decays_across_training():
    s = spring(
        episode_decay_s=4.0,
        episode_floor=0.25,
        decay=0.5,
        length_frac=0.7,
        min_interval=10,
        off_below=200.0,
        kp_rotation=1000.0,
    )
    t = np.array([0.0, 4.0])
    np.testing.assert_allclose(s.strength(t), [1.0, 0.25 + 0.75 * math.exp(-1.0)])
    horizon = 20.0
    assert not s.update(0, 13.9, horizon) and s.level == 1.0  # 13.9 s <= 0.7 x 20 s
    assert s.update(1, 14.5, horizon) and s.level == 0.5
    assert not s.update(5, 19.0, horizon) and s.level == 0.5  # fewer than 10 iterations apart
    assert s.update(11, 19.0, horizon) and s.level == 0.25
    assert s.update(21, 19.0, horizon) and s.level == 0.0  # 0.125 x 1000 (max gain) < off_below 200: off
    assert not s.active and not s.update(40, 19.0, horizon)
    np.testing.assert_allclose(s.strength(t), [0.0, 0.0])
    state = s.state_dict()
    fresh = spring()
    fresh.load_state_dict(state)
    assert fresh.level == 0.0 and fresh.last_decay == 21


@pytest.mark.parametrize(
    "spec, message",
    [
        ({"name": "root_sprin"}, r"unknown root assist 'root_sprin'; registered: .*none.*root_spring"),
        ({"name": "root_spring", "decay": 1.5}, r"assist.decay=1.5 is not allowed; allowed: \(0, 1\)"),
        ({"name": "root_spring", "kp_lateral": -1.0}, r"assist.kp_lateral=-1.0"),
        ({"name": "root_spring", "stiffness": 3.0}, r"assist: .*stiffness"),
    ],
)
def test_bad_assist_configs_fail_naming_the_value(spec, message):
    with pytest.raises(ConfigError, match=message):
        make_root_assist(spec, 2)


def test_decay_waits_for_the_required_reward_terms():
    """With min_terms the assist only decays once the batch's reward terms show the skill too."""
    s = spring(decay=0.5, min_interval=1, min_terms={"gait/vel": 0.5})
    assert not s.update(1, 19.0, 20.0, {}) and s.level == 1.0  # term never logged: no decay
    assert not s.update(2, 19.0, 20.0, {"gait/vel": 0.3}) and s.level == 1.0  # long but too slow
    # one good batch (e.g. right after a synchronised restart) moves the average only 10%
    assert not s.update(3, 19.0, 20.0, {"gait/vel": 0.9, "arm": 0.1})
    assert s.term_avg["gait/vel"] == pytest.approx(0.3 + 0.1 * (0.9 - 0.3)) and "arm" not in s.term_avg
    for it in range(4, 40):
        if s.update(it, 19.0, 20.0, {"gait/vel": 0.9}):
            break
    # the average 0.9 - 0.54 * 0.9^k first reaches 0.5 after k = 3 more good batches (iteration 6)
    assert s.level == 0.5 and s.last_decay == 6
    assert not s.update(8, 5.0, 20.0, {"gait/vel": 0.9})  # short episodes still block it
    assert spring(min_terms={"gait/vel": 0.5}).load_state_dict(s.state_dict()) is None
