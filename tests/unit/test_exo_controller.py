import numpy as np
import pytest
from scipy.special import j1

from exoplore.sim.exo_controller import DelayedOutputFeedback, kappa_from_unit_gain, unit_gain_from_kappa
from exoplore.sim.reference_gait import ReferenceGait

SIM_HZ, EXO_HZ, ALPHA = 500, 100, 0.05
T = 1.0 / EXO_HZ


def ema_response(omega):
    """EMA H(z) = a / (1 - (1 - a) z^-1) at z = exp(j omega T): (gain, phase)."""
    h = ALPHA / (1.0 - (1.0 - ALPHA) * np.exp(-1j * omega * T))
    return np.abs(h), np.angle(h)


def drive(ctrl, angles, velocities=None):
    """Step a controller through (S, N, 2) substep angles; returns torques (S, N, 2) and,
    with velocities, powers (S, N, 2)."""
    taus, powers = [], []
    for s in range(angles.shape[0]):
        taus.append(ctrl.step(angles[s]))
        if velocities is not None:
            powers.append(ctrl.power(velocities[s]))
    return np.array(taus), (np.array(powers) if velocities is not None else None)


def antiphase(t, amp, omega, offset=0.0):
    """Hips in antiphase: theta_r = c + A sin(wt), theta_l = c - A sin(wt); (S, 2) and velocity."""
    s = amp * np.sin(omega * t)
    v = amp * omega * np.cos(omega * t)
    return np.stack([offset + s, offset - s], -1), np.stack([v, -v], -1)


def make(n, kappa, delay, signal="sin_r_minus_sin_l", angles0=None):
    ctrl = DelayedOutputFeedback(n, sim_hz=SIM_HZ, exo_hz=EXO_HZ, alpha=ALPHA, signal=signal)
    ctrl.reset(np.arange(n), np.zeros((n, 2)) if angles0 is None else angles0, kappa=kappa, delay=delay)
    return ctrl


@pytest.mark.parametrize("signal", ["sin_r_minus_sin_l", "sin_of_difference"])
def test_sinusoid_gives_analytic_delayed_scaled_filtered_torque(signal):
    amp, omega, offset, kappa, delay = 0.4, 2 * np.pi / 1.1, 0.15, 12.0, 0.23
    t = np.arange(5 * SIM_HZ) / SIM_HZ  # 5 s of substeps
    angles, _ = antiphase(t, amp, omega, offset)
    ctrl = make(1, kappa, delay, signal, angles0=angles[:1])
    tau, _ = drive(ctrl, angles[:, None, :])
    # Steady state of the linear filter, sampled at the 100 Hz update instants t_n = n T.
    gain, phase = ema_response(omega)
    n = np.arange(len(t)) // (SIM_HZ // EXO_HZ)  # update index whose torque is held
    d = 23  # int(0.23 * 100)
    x = omega * (n - d) * T + phase
    th_r, th_l = offset + gain * amp * np.sin(x), offset - gain * amp * np.sin(x)
    u = np.sin(th_r) - np.sin(th_l) if signal == "sin_r_minus_sin_l" else np.sin(th_r - th_l)
    settled = t > 3.0  # EMA transient decays as 0.95^n: < 1e-6 after 3 s
    np.testing.assert_allclose(tau[settled, 0, 0], -kappa * u[settled], atol=1e-5)
    np.testing.assert_allclose(tau[settled, 0, 1], +kappa * u[settled], atol=1e-5)


def test_torque_held_between_100hz_updates():
    t = np.arange(200) / SIM_HZ
    angles, _ = antiphase(t, 0.4, 2 * np.pi / 1.1)
    ctrl = make(1, 10.0, 0.0)
    tau, _ = drive(ctrl, angles[:, None, :])
    changes = np.flatnonzero(np.any(np.diff(tau[:, 0], axis=0) != 0, axis=1)) + 1
    assert len(changes) > 30 and np.all(changes % 5 == 0)


def test_delay_shifts_output_by_exactly_25_samples():
    rng = np.random.default_rng(1)
    raw = np.repeat(rng.normal(0, 0.3, (300, 2)), 5, axis=0)  # piecewise constant at 100 Hz
    raw[0] = 0.0
    angles = np.stack([raw, raw], axis=1)  # two sims, same input
    ctrl = make(2, 7.0, np.array([0.0, 0.25]))
    tau, _ = drive(ctrl, angles)
    at_update = tau[::5]  # (300, 2 sims, 2 sides)
    np.testing.assert_array_equal(at_update[25:, 1], at_update[:-25, 0])
    np.testing.assert_array_equal(at_update[:25, 1], 0.0)  # buffer filled with u0 = u(0) = 0


def test_zero_gain_gives_zero_and_params_are_per_sim():
    t = np.arange(1500) / SIM_HZ
    angles, _ = antiphase(t, 0.4, 2 * np.pi / 1.1, 0.1)
    kappas, delays = np.array([0.0, 5.0, 21.0]), np.array([0.3, 0.1, 0.5])
    batched = make(3, kappas, delays, angles0=np.repeat(angles[:1], 3, 0))
    tau, _ = drive(batched, np.repeat(angles[:, None, :], 3, axis=1))
    assert np.all(tau[:, 0] == 0.0)
    for i in (1, 2):
        single = make(1, kappas[i], delays[i], angles0=angles[:1])
        tau_i, _ = drive(single, angles[:, None, :])
        np.testing.assert_allclose(tau[:, i], tau_i[:, 0], atol=1e-12)
    # Gain is linear: sim 2 / sim 1 at equal delay would scale exactly; check via set_params.
    batched.set_params([2], 10.0, 0.1)
    more, _ = drive(batched, np.repeat(angles[-5:, None, :], 3, axis=1))
    np.testing.assert_allclose(more[:, 2], 2.0 * more[:, 1], atol=1e-12)


def test_partial_reset_leaves_other_sims_untouched():
    t = np.arange(1000) / SIM_HZ
    angles, _ = antiphase(t, 0.4, 2 * np.pi / 1.1)
    both = np.repeat(angles[:, None, :], 2, axis=1)
    ctrl = make(2, 10.0, 0.2, angles0=both[0])
    reference = make(2, 10.0, 0.2, angles0=both[0])
    first, _ = drive(ctrl, both[:503])  # reset lands mid 100 Hz interval of sim 0
    drive(reference, both[:503])
    ctrl.reset([1], both[503, 1:])
    fresh = make(1, 10.0, 0.2, angles0=both[503, 1:])
    after, _ = drive(ctrl, both[503:])
    ref_after, _ = drive(reference, both[503:])
    fresh_after, _ = drive(fresh, angles[503:, None, :])
    np.testing.assert_array_equal(after[:, 0], ref_after[:, 0])
    np.testing.assert_allclose(after[:, 1], fresh_after[:, 0], atol=1e-12)


def test_history_layout_side_major_newest_first():
    rng = np.random.default_rng(2)
    raw = np.repeat(rng.normal(0, 0.3, (200, 1, 2)), 5, axis=0)
    ctrl = make(1, 9.0, 0.05)
    tau, _ = drive(ctrl, raw)
    hist = ctrl.history()
    assert hist.shape == (1, 2, 32) and hist.reshape(1, -1).shape == (1, 64)
    per_update = tau[::5, 0]  # (200, 2): torque after update n
    lags = ctrl.history_lags
    np.testing.assert_array_equal(lags[:16], np.arange(16))
    np.testing.assert_array_equal(lags[16:], 16 + 6 * np.arange(16))
    assert ctrl.history_lags_s[-1] == pytest.approx(1.06)
    for side in (0, 1):
        np.testing.assert_array_equal(hist[0, side], per_update[-1 - lags, side])


def test_sign_static_spring_pulls_thighs_together():
    # Right thigh ahead, held still: zero-delay law extends the right hip, flexes the left.
    ctrl = make(1, 10.0, 0.0, angles0=np.array([[0.4, -0.2]]))
    tau = ctrl.step(np.array([[0.4, -0.2]]))
    assert tau[0, 0] < 0 < tau[0, 1]
    assert tau[0, 0] == pytest.approx(-10.0 * (np.sin(0.4) - np.sin(-0.2)))


def test_sign_delay_makes_the_spring_assist():
    """Mean power per side equals 2 kappa J1(B) A w sin(phi) (B = filtered amplitude, phi =
    EMA lag + w dt); the authors' sign gives assistance (P > 0) for 0 < phi < pi."""
    amp, kappa = 0.35, 10.0
    for period, delay in ((1.0, 0.0), (1.0, 0.2), (1.1, 0.25), (1.1, 0.4), (1.1, 0.45)):
        omega = 2 * np.pi / period
        t = np.arange(int(6 * SIM_HZ)) / SIM_HZ
        angles, vel = antiphase(t, amp, omega)
        ctrl = make(1, kappa, delay)
        _, power = drive(ctrl, angles[:, None, :], vel[:, None, :])
        samples = power[::5, 0]  # at the 100 Hz update instants
        last_cycle = samples[-int(round(period * EXO_HZ)) :]  # an integer number of samples
        gain, phase = ema_response(omega)
        phi = -phase + omega * int(delay * EXO_HZ + 1e-9) * T
        expected = 2 * kappa * j1(amp * gain) * amp * omega * np.sin(phi)
        np.testing.assert_allclose(last_cycle.mean(axis=0), [expected, expected], rtol=1e-4, atol=1e-6)
        assert (expected > 0) == (phi < np.pi)
    # Reference cycle (1.1 s): the EMA alone lags 46.5 deg, so delays up to 0.40 s assist.
    assert np.degrees(-ema_response(2 * np.pi / 1.1)[1]) == pytest.approx(46.5, abs=0.2)


def test_right_swing_is_flexion_assisted_on_the_reference_gait():
    # Real hip curves (reference gait, cadence 1) with the paper's (8 Nm, 0.25 s).
    gait = ReferenceGait(["hip_flexion_r", "hip_flexion_l"])
    t = np.arange(int(6 * SIM_HZ)) / SIM_HZ
    rate = 1 / 1.1
    angles = gait.pose(t * rate)
    vel = gait.velocity(t * rate, rate)
    ctrl = make(1, 8.0, 0.25, angles0=angles[:1])
    tau, power = drive(ctrl, angles[:, None, :], vel[:, None, :])
    last = t > 6 - 1.1
    assert np.all(power[last, 0].mean(axis=0) > 0.5)  # both sides assisted on average (W)
    # Right swing (phase 0.6-0.9, hip flexing): tau_R flexes the right hip (swing assisted);
    # right stance push-off (0.15-0.45, hip extending): tau_R extends it.
    phase = (t * rate) % 1.0
    assert np.all(tau[last & (phase > 0.6) & (phase < 0.9), 0, 0] > 0)
    assert np.all(tau[last & (phase > 0.15) & (phase < 0.45), 0, 0] < 0)


def test_gain_unit_conversion_and_errors():
    assert kappa_from_unit_gain(0.7) == pytest.approx(21.0)
    assert unit_gain_from_kappa(8.0) == pytest.approx(8.0 / 30.0)
    ctrl = DelayedOutputFeedback(2)
    with pytest.raises(ValueError, match="delay"):
        ctrl.set_params([0], 5.0, 0.6)
    with pytest.raises(ValueError, match="unknown exo signal"):
        DelayedOutputFeedback(2, signal="cos")
    with pytest.raises(ValueError, match="exo_hz"):
        DelayedOutputFeedback(2, sim_hz=500, exo_hz=300)
    with pytest.raises(ValueError, match="expected"):
        ctrl.step(np.zeros((3, 2)))
    assert ctrl.delay_samples(0.29) == 29
