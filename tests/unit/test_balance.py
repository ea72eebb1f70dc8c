"""SIMBICON-style balance prior: offsets by hand, the swing leg from the phase, config errors."""

from __future__ import annotations

import numpy as np
import pytest

from exoplore.config import ConfigError
from exoplore.sim.balance import BalanceFeedback, BalanceGains, make_balance

NAMES = (
    "hip_flexion_r",
    "hip_adduction_r",
    "ankle_angle_r",
    "hip_flexion_l",
    "hip_adduction_l",
    "ankle_angle_l",
    "lumbar_extension",
)


def test_offsets_equal_the_hand_computation():
    g = BalanceGains(c_v=0.3, c_d=0.2, d0_fwd=0.1, c_v_lat=0.4, c_d_lat=0.5, c_ankle=0.1, world_thigh=True)
    fb = BalanceFeedback(NAMES, g, half_width=0.1)
    # sim 0: phase 0.7 -> right leg swings, left stands; sim 1: phase 0.2 -> left swings
    phase = np.array([0.7, 1.2])
    com = np.array([[0.5, 0.05, 0.9], [0.0, -0.02, 0.9]])
    vel = np.array([[1.5, 0.1, 0.0], [1.0, 0.0, 0.0]])
    heels = np.array([[[0.9, -0.1, 0.0], [0.2, 0.1, 0.0]], [[-0.2, -0.1, 0.0], [0.4, 0.1, 0.0]]])
    pitch = 0.1  # sim 0's pelvis pitched forward 0.1 rad about y
    c, si = np.cos(pitch), np.sin(pitch)
    rot = np.stack([np.array([[c, 0, si], [0, 1, 0], [-si, 0, c]]), np.eye(3)])
    out = fb.offsets(phase, com, vel, heels, rot, target_speed=np.array([1.2, 1.2]))
    # sim 0: stance = left heel (0.2, 0.1): d = 0.5 - 0.2 - 0.1 = 0.2; nominal y = 0.1 - 0.1 = 0
    flex0 = 0.3 * (1.5 - 1.2) + 0.2 * 0.2 + pitch
    lat0 = 0.4 * 0.1 + 0.5 * (0.05 - 0.0)
    np.testing.assert_allclose(out[0], [flex0, lat0, -0.1 * 0.3, 0.0, 0.0, -0.1 * 0.3, 0.0], atol=1e-12)
    # sim 1: stance = right heel (-0.2, -0.1): d = 0.0 + 0.2 - 0.1 = 0.1; nominal y = -0.1 + 0.1 = 0
    flex1 = 0.3 * (1.0 - 1.2) + 0.2 * 0.1
    lat1 = 0.5 * (-0.02)
    np.testing.assert_allclose(out[1], [0.0, 0.0, 0.02, flex1, -lat1, 0.02, 0.0], atol=1e-12)


def test_offsets_are_clipped_and_configs_checked():
    fb = BalanceFeedback(NAMES, BalanceGains(c_v=10.0, max_offset=0.2, world_thigh=False), half_width=0.1)
    out = fb.offsets(
        np.array([0.7]),
        np.zeros((1, 3)),
        np.array([[5.0, 0.0, 0.0]]),
        np.zeros((1, 2, 3)),
        np.eye(3)[None],
        np.array([1.0]),
    )
    assert out[0, 0] == pytest.approx(0.2) and out[0, 2] == pytest.approx(-0.2)
    assert make_balance("none") is None and make_balance({"name": "none"}) is None
    assert make_balance({"name": "simbicon", "c_v": 0.1}).c_v == 0.1
    with pytest.raises(ConfigError, match="balance.name='simbikon'.*none, simbicon"):
        make_balance({"name": "simbikon"})
    with pytest.raises(ConfigError, match="balance: .*gain"):
        make_balance({"name": "simbicon", "gain": 1.0})
    with pytest.raises(ConfigError, match="needs the DoF 'hip_flexion_r'"):
        BalanceFeedback(("knee_angle_r",), BalanceGains(), 0.1)
