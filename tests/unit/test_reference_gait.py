import numpy as np
import pytest

from exoplore.sim.reference_gait import (
    FOURIER,
    ReferenceGait,
    phase_rate,
    step_frequency,
    step_length,
    target_speed,
)

JOINTS = [
    "hip_flexion_r",
    "hip_adduction_r",
    "knee_angle_r",
    "ankle_angle_r",
    "hip_flexion_l",
    "knee_angle_l",
    "ankle_angle_l",
    "lumbar_extension",
    "arm_flex_r",
    "arm_flex_l",
    "elbow_flex_r",
    "elbow_flex_l",
    "subtalar_angle_r",
]
COL = {n: i for i, n in enumerate(JOINTS)}
GAIT = ReferenceGait(JOINTS)
PHASE = np.linspace(0.0, 1.0, 1001)


def deg(phase, joint):
    return np.degrees(GAIT.pose(np.asarray(phase, dtype=float))[..., COL[joint]])


def test_sanity_values_of_reference_sec12():
    assert deg(0.0, "hip_flexion_r") == pytest.approx(28.5, abs=2.0)
    assert deg(0.52, "hip_flexion_r") == pytest.approx(-14.0, abs=2.0)
    knee = deg(PHASE, "knee_angle_r")
    assert knee.max() == pytest.approx(58.0, abs=2.0)
    assert PHASE[knee.argmax()] == pytest.approx(0.72, abs=0.02)
    assert deg(0.45, "ankle_angle_r") == pytest.approx(10.4, abs=2.0)
    assert deg(0.63, "ankle_angle_r") == pytest.approx(-17.7, abs=2.0)


def test_fourier_series_evaluated_by_hand_at_phase_zero_and_quarter():
    # At phi = 0 every cos is 1 and every sin 0: angle = a0 + sum a_k.
    a0, a, _ = FOURIER["hip_flexion"]
    assert GAIT.pose(0.0)[0, COL["hip_flexion_r"]] == pytest.approx(a0 + sum(a), abs=1e-12)
    # At phi = 1/4: cos(pi k / 2), sin(pi k / 2) cycle through (0, 1), (-1, 0), (0, -1), (1, 0).
    a0, a, b = FOURIER["ankle_dorsiflexion"]
    by_hand = a0 + sum(
        a[k - 1] * round(np.cos(np.pi * k / 2)) + b[k - 1] * round(np.sin(np.pi * k / 2)) for k in range(1, 9)
    )
    assert GAIT.pose(0.25)[0, COL["ankle_angle_r"]] == pytest.approx(by_hand, abs=1e-12)


def test_left_is_right_shifted_by_half_a_cycle_and_periodic():
    pose = GAIT.pose(PHASE)
    later = GAIT.pose(PHASE + 0.5)
    for joint in ("hip_flexion", "knee_angle", "ankle_angle", "arm_flex"):
        np.testing.assert_allclose(pose[:, COL[f"{joint}_l"]], later[:, COL[f"{joint}_r"]], atol=1e-12)
    np.testing.assert_allclose(GAIT.pose(PHASE + 3.0), pose, atol=1e-10)


def test_knee_clipped_to_joint_range_and_other_dofs_zero():
    pose = GAIT.pose(PHASE)
    assert pose[:, COL["knee_angle_r"]].min() == 0.0  # the raw fit dips to -0.03 rad
    assert np.all(pose[:, COL["knee_angle_r"]] <= 2.0944)
    assert np.all(pose[:, [COL["hip_adduction_r"], COL["subtalar_angle_r"]]] == 0.0)


def test_trunk_and_arm_conventions():
    pose = GAIT.pose(PHASE)
    # Forward lean (a0 = 0.155 rad) is negative lumbar extension.
    assert np.mean(pose[:, COL["lumbar_extension"]]) == pytest.approx(-0.15492, abs=1e-3)
    arm = pose[:, COL["arm_flex_r"]]
    assert arm.max() == pytest.approx(0.25, abs=1e-3) and arm.min() == pytest.approx(-0.25, abs=1e-3)
    # Counter-swing: right arm back when the right hip is flexed (right heel strike).
    assert arm[0] < -0.2 and pose[0, COL["arm_flex_l"]] > 0.2
    assert np.corrcoef(arm, pose[:, COL["hip_flexion_r"]])[0, 1] == pytest.approx(-1.0, abs=1e-9)
    np.testing.assert_allclose(pose[:, COL["elbow_flex_r"]], 0.35)


def test_velocity_matches_finite_difference_batched():
    rng = np.random.default_rng(0)
    phase = rng.uniform(0, 1, 64)
    rate = rng.uniform(0.7, 1.4, 64) / 1.1
    h = 1e-6
    fd = (GAIT.pose(phase + h) - GAIT.pose(phase - h)) / (2 * h) * rate[:, None]
    vel = GAIT.velocity(phase, rate)
    assert vel.shape == (64, len(JOINTS))
    # The knee clip makes pose non-smooth only where the fit dips below 0; skip those samples.
    raw_knee_low = GAIT.pose(phase)[:, [COL["knee_angle_r"], COL["knee_angle_l"]]].min(axis=1) < 1e-4
    np.testing.assert_allclose(vel[~raw_knee_low], fd[~raw_knee_low], atol=1e-5)
    # Scalar phase rate broadcasts.
    np.testing.assert_allclose(GAIT.velocity(phase, 2.0), GAIT.velocity(phase, np.full(64, 2.0)))


def test_gait_parameter_helpers():
    assert target_speed(1.0, 1.0) == pytest.approx(1.2182, abs=1e-4)
    assert target_speed(0.5, 1.4) == pytest.approx(0.5 * 1.34 * 1.4 / 1.1)
    np.testing.assert_allclose(
        target_speed(np.array([0.2, 1.4]), np.array([0.7, 1.4])),
        [0.2 * 1.34 * 0.7 / 1.1, 1.4 * 1.34 * 1.4 / 1.1],
    )
    assert phase_rate(1.0) == pytest.approx(1 / 1.1)
    # Paper's ranges: step length [13.4, 93.8] cm, step frequency [1.27, 2.55] steps/s.
    assert step_length(0.2) == pytest.approx(0.134) and step_length(1.4) == pytest.approx(0.938)
    assert step_frequency(0.7) == pytest.approx(1.27, abs=0.005)
    assert step_frequency(1.4) == pytest.approx(2.55, abs=0.005)
    with pytest.raises(ValueError, match="stride_ratio"):
        target_speed(-1.0, 1.0)
