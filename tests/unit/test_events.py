"""Gait events on a scripted walk whose step length, cadence and speed are known."""

from __future__ import annotations

import numpy as np
import pytest

from exoplore.envs.events import GaitEvents, foot_targets


def scripted_walk(step_len=0.6, speed=1.2, width=0.09, dt=0.02, duration=8.0, stance_frac=0.6, n=2):
    """Heels of a walk in +x: the right heel strikes at t = 2k T, the left at (2k+1) T
    (T = step time), each foot stands still for ``stance_frac`` of a cycle then swings 2 steps."""
    T = step_len / speed
    t = np.arange(0.0, duration, dt)
    pos = np.zeros((len(t), 2, 3))
    contact = np.zeros((len(t), 2), bool)
    for k, offset in enumerate((0.0, T)):  # script construction, not the code under test
        tau = t - offset
        cycle = np.floor(tau / (2 * T))
        in_cycle = tau - cycle * 2 * T
        stance = in_cycle < stance_frac * 2 * T
        x_strike = cycle * 2 * step_len + (k * step_len)
        swing_frac = np.clip((in_cycle - stance_frac * 2 * T) / ((1 - stance_frac) * 2 * T), 0, 1)
        pos[:, k, 0] = np.where(stance, x_strike, x_strike + 2 * step_len * swing_frac)
        pos[:, k, 1] = (-1, 1)[k] * width
        pos[:, k, 2] = np.where(stance, 0.02, 0.02 + 0.05 * np.sin(np.pi * swing_frac))
        contact[:, k] = stance & (tau >= 0)
    pos[t < T, 1, 0] = step_len * (t[t < T] / T) - step_len  # left foot swings into its first strike
    com = speed * t
    return t, np.repeat(pos[:, None], n, 1), np.repeat(contact[:, None], n, 1), np.repeat(com[:, None], n, 1)


def test_heel_strikes_step_length_and_velocity():
    step_len, speed, width = 0.6, 1.2, 0.09
    t, pos, contact, com = scripted_walk(step_len, speed, width)
    n = pos.shape[1]
    ev = GaitEvents(n, step_width=2 * width)  # lateral distance between the heels
    heading = np.tile([1.0, 0.0], (n, 1))
    cmd = np.full(n, step_len)
    ev.reset(np.arange(n), np.zeros(n), pos[0], com[0], heading, cmd, np.full(n, speed))
    strikes, lengths, vel = [], [], []
    for i in range(1, len(t)):
        out = ev.update(np.full(n, t[i]), pos[i], contact[i], com[i], heading, cmd)
        strikes.append(out["heel_strike"][0])
        if out["heel_strike"][0].any():
            lengths.append(out["step_length"][0])
            np.testing.assert_allclose(out["foot_pos"][0], out["foot_target"][0], atol=1e-9)
        vel.append(out["forward_velocity"][0])
    strikes = np.array(strikes)
    cycle = 2 * step_len / speed
    # right strikes at k*cycle (k >= 1; the contact at reset is no strike), left at (k + 1/2)*cycle (k >= 0)
    expected = np.array([np.floor(t[-1] / cycle), np.floor((t[-1] - cycle / 2) / cycle) + 1])
    np.testing.assert_array_equal(strikes.sum(0), expected)
    # strikes of one foot one cycle apart, alternating with the other foot
    r = np.flatnonzero(strikes[:, 0]) * 0.02
    np.testing.assert_allclose(np.diff(r), cycle, atol=0.021)
    np.testing.assert_allclose(lengths, step_len, atol=1e-9)
    np.testing.assert_allclose(vel[-1], speed, rtol=0.02)
    assert out["cycle_count"][0] == expected[0]


def test_foot_targets_follow_heading():
    pos = np.array([[[0.0, -0.1, 0.0], [0.5, 0.1, 0.0]]])
    heading = np.array([[0.0, 1.0]])  # walking towards +y
    tgt = foot_targets(pos, heading, np.array([0.7]), 0.1)
    # right foot target: from the left heel, 0.7 forward (+y) and 0.1 to its right (+x)
    np.testing.assert_allclose(tgt[0, 0], [0.6, 0.8, 0.0])
    np.testing.assert_allclose(tgt[0, 1], [-0.1, 0.6, 0.0])


def test_bad_size():
    with pytest.raises(ValueError, match="num_sims"):
        GaitEvents(0, 0.1)


def test_velocity_averages_the_last_full_cycle_and_step_error_is_latched():
    """A COM that moves 1.0 m/s during one step and 2.0 m/s during the next, drifting 0.1 m/s
    sideways: the cycle mean over the last two steps is their average, not the last step's."""
    step_len, speed, width = 0.6, 1.2, 0.09
    t, pos, contact, _ = scripted_walk(step_len, speed, width)
    n = pos.shape[1]
    T = step_len / speed
    fwd = np.where(np.floor(t / T) % 2 == 0, 1.0, 2.0)  # alternating step speeds
    x = np.concatenate([[0.0], np.cumsum(fwd[:-1] * np.diff(t))])
    com = np.stack([x, 0.1 * t], axis=1)[:, None].repeat(n, 1)
    ev = GaitEvents(n, step_width=2 * width)
    heading = np.tile([1.0, 0.0], (n, 1))
    cmd = np.full(n, step_len + 0.1)  # every step lands 0.1 m short of its target
    ev.reset(np.arange(n), np.zeros(n), pos[0], com[0], heading, cmd, np.full(n, speed))
    first = ev.update(np.full(n, t[1]), pos[1], contact[1], com[1], heading, cmd)
    assert not first["cycle_complete"][0] and np.all(first["step_error"][0] == 0.0)
    for i in range(2, len(t)):
        out = ev.update(np.full(n, t[i]), pos[i], contact[i], com[i], heading, cmd)
        if out["heel_strike"][0].any() and out["cycle_complete"][0]:
            np.testing.assert_allclose(out["forward_velocity"][0], 1.5, atol=0.05)  # (1 + 2) / 2
            np.testing.assert_allclose(out["lateral_velocity"][0], 0.1, atol=1e-9)
            np.testing.assert_allclose(out["step_error"][0], [0.1, 0.0], atol=1e-9)
    assert out["cycle_complete"][0]
