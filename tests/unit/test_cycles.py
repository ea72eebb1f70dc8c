"""Gait-cycle segmentation, per-sample measures and the trajectory file format, on synthetic walks
whose answers are known in closed form."""

import json
import zipfile

import numpy as np
import pytest
import torch

from exoplore.rollout import (
    CycleOptions,
    HeelStrikeDetector,
    Trajectory,
    TrajectoryFormatError,
    cycle_profiles,
    detect_heel_strikes,
    gait_measures,
    load_trajectory,
    measure_columns,
    save_trajectory,
    segment_cycles,
    summarize,
)
from exoplore.rollout.cycles import GRAVITY, resample_cycles

torch.set_num_threads(1)

MASS = 72.9
PERIOD = 1.0  # s per gait cycle (2 steps)
SPEED = 1.3  # m/s
POWER = 300.0  # W, mean metabolic rate
T0 = 0.5  # first right heel strike


def walk(duration=30.0, dt=0.01, hs_times=None, fell=False, fall_time=None, use_contact=False, **extra):
    """Constant-speed walk: heel strikes every PERIOD from T0, cycle-periodic ripples on top."""
    t = np.round(np.arange(0.0, duration + 1e-9, dt), 10)
    hs_times = np.arange(T0, duration, PERIOD) if hs_times is None else np.asarray(hs_times)
    hs = np.searchsorted(t, hs_times - 1e-9)
    phase = 2 * np.pi * (t - T0) / PERIOD
    kw = dict(
        time=t,
        pelvis_x=SPEED * t + 0.02 * np.sin(2 * phase),
        metabolic_power=POWER + 100.0 * np.sin(phase),
        body_mass=MASS,
        joint_angles=np.stack([0.4 * np.sin(phase), 0.1 * np.cos(phase)], axis=1),
        joint_names=["hip_r", "knee_r"],
        activations=np.stack([0.5 + 0.5 * np.sin(phase)] * 3, axis=1) * [[1.0, 0.5, 0.2]],
        muscle_names=["glmax_r", "vasti_r", "soleus_r"],
        grf=np.broadcast_to(np.array([0.0, 0.0, MASS * GRAVITY])[None, :, None], (len(t), 3, 2)).copy(),
        exo_moment=np.stack([5.0 * np.sin(phase), -5.0 * np.sin(phase)], axis=1),
        exo_power=np.stack([10.0 * np.sin(phase) + 3.0] * 2, axis=1),
        fell=fell,
        fall_time=fall_time,
        meta={"L": 0.65, "f": 2.0, "kappa": 8.0},
    )
    if use_contact:
        stance = np.zeros(len(t), dtype=bool)
        for h in hs:
            stance[h : h + int(0.6 * PERIOD / dt)] = True
            stance[h + 3] = False  # contact chatter just after the strike
        kw["right_contact"] = stance
    else:
        kw["heel_strikes"] = hs
    kw.update(extra)
    return Trajectory(**kw)


def test_segmentation_window_follows_skip_rules():
    traj = walk()
    seg = segment_cycles(traj)
    starts = traj.time[seg.cycles[:, 0]]
    # cycles start at 0.5, 1.5, ...: >= 3 s leaves 3.5, 4.5, ...; skipping 5 more starts the window at 8.5
    np.testing.assert_allclose(starts, 8.5 + np.arange(10))
    assert len(seg.irregular) == 0 and seg.n_complete == 29
    seg2 = segment_cycles(traj, CycleOptions(skip_time=0.0, skip_cycles=0, n_cycles=50, drop_last_cycle=True))
    np.testing.assert_allclose(traj.time[seg2.cycles[:, 0]], 0.5 + np.arange(28))


def test_measures_of_constant_speed_walk_are_exact():
    m = gait_measures(walk())
    assert m.valid and m.status == "ok" and m.n_cycles == 10 and not m.fell
    # per cycle: energy = POWER * PERIOD (the sine ripple integrates to 0), distance = SPEED * PERIOD
    assert m.cot == pytest.approx(POWER / SPEED, rel=1e-12)
    assert m.cot_per_kg == pytest.approx(POWER / SPEED / MASS, rel=1e-12)
    assert m.speed == pytest.approx(SPEED, rel=1e-12)
    assert m.step_length == pytest.approx(SPEED * PERIOD / 2, rel=1e-12)
    assert m.cadence_hz == pytest.approx(2 / PERIOD, rel=1e-12)
    assert m.cadence_spm == pytest.approx(120 / PERIOD, rel=1e-12)
    assert m.cot_cv == pytest.approx(0.0, abs=1e-12)
    assert m.metabolic_power == pytest.approx(POWER, rel=1e-12)
    # exo: moment 5 sin -> RMS 5/sqrt(2); power 10 sin + 3 sampled 100x per cycle
    assert m.rms_moment == pytest.approx(5.0 / np.sqrt(2), rel=1e-12)
    p = 10.0 * np.sin(2 * np.pi * np.arange(100) / 100) + 3.0  # one period of the samples
    assert m.mean_assist_power == pytest.approx(np.maximum(p, 0).mean(), rel=1e-12)
    assert m.mean_resist_power == pytest.approx(np.minimum(p, 0).mean(), rel=1e-12)
    assert m.mean_assist_power + m.mean_resist_power == pytest.approx(3.0, rel=1e-12)


def test_cot_cv_of_alternating_cycles():
    t_len = 30.0
    traj = walk(duration=t_len)
    # every other cycle twice the metabolic rate: per-cycle CoT alternates c, 2c
    cyc = np.floor((traj.time - T0) / PERIOD).astype(int)
    traj.metabolic_power = np.where(cyc % 2 == 0, POWER, 2 * POWER)
    m = gait_measures(traj)
    c = np.array([POWER, 2 * POWER] * 5) / SPEED
    assert m.cot_cv == pytest.approx(np.std(c, ddof=1) / np.mean(c), rel=1e-12)
    assert m.cot == pytest.approx(1.5 * POWER / SPEED, rel=1e-12)


def test_irregular_cycle_is_dropped():
    hs = np.arange(T0, 30.0, PERIOD)
    hs = np.where(hs > 12.0, hs + 0.3, hs)  # the cycle starting at 11.5 lasts 1.3 s (> 20% off the mean)
    traj = walk(hs_times=hs, metabolic_power=np.full(3001, POWER), pelvis_x=SPEED * np.arange(3001) * 0.01)
    seg = segment_cycles(traj)
    assert len(seg.window) == 10 and len(seg.irregular) == 1
    assert traj.time[seg.irregular[0, 0]] == pytest.approx(11.5)
    m = gait_measures(traj)
    assert m.n_cycles == 9 and m.n_irregular == 1 and m.valid
    assert m.cot == pytest.approx(POWER / SPEED, rel=1e-12)
    assert m.cadence_hz == pytest.approx(2 / PERIOD, rel=1e-12)
    # with the filter off the long cycle counts and lowers the cadence
    m_all = gait_measures(traj, CycleOptions(max_duration_dev=None))
    assert m_all.n_cycles == 10 and m_all.cadence_hz == pytest.approx(20 / 10.3, rel=1e-12)


def test_fall_is_reported_not_dropped():
    traj = walk(duration=12.2, fell=True, fall_time=12.2)
    m = gait_measures(traj)
    assert m.fell and m.fall_time == pytest.approx(12.2) and not m.valid and m.status == "fell"
    assert m.n_cycles == 3  # 8.5-9.5, 9.5-10.5, 10.5-11.5 are complete before the fall
    assert m.cot == pytest.approx(POWER / SPEED, rel=1e-12)  # measured, but flagged
    # recorded past the fall: cycles ending after fall_time are excluded
    m2 = gait_measures(walk(duration=30.0, fell=True, fall_time=12.2))
    assert m2.n_cycles == 3 and m2.status == "fell"
    # fell without a time: the end of the recording is the fall time
    assert gait_measures(walk(duration=12.2, fell=True)).fall_time == pytest.approx(12.2)
    ok = gait_measures(walk())
    short = gait_measures(walk(duration=5.0))
    s = summarize([m, ok, short])
    assert s["n_samples"] == 3 and s["n_valid"] == 1 and s["n_fell"] == 1
    assert s["fall_times"] == [pytest.approx(12.2)]
    assert s["n_too_few_cycles"] == 1 and short.status == "too_few_cycles"
    cols = measure_columns([m, ok, short], valid_only=False)
    assert list(cols["status"]) == ["fell", "ok", "too_few_cycles"]
    assert len(measure_columns([m, ok, short])["speed"]) == 1


def test_heel_strikes_from_contact_match_events():
    with_events, with_contact = walk(), walk(use_contact=True)
    hs = detect_heel_strikes(with_contact.right_contact, with_contact.time, min_interval=0.3)
    np.testing.assert_array_equal(hs, with_events.heel_strikes)
    # without the refractory interval the chatter edge 4 samples after each strike is counted
    chatter = detect_heel_strikes(with_contact.right_contact, with_contact.time, min_interval=0.0)
    assert len(chatter) == 2 * len(hs)
    a, b = gait_measures(with_events), gait_measures(with_contact)
    assert a.cot == pytest.approx(b.cot) and a.n_cycles == b.n_cycles
    # float contact signal, and contact at sample 0 is not a strike
    assert list(detect_heel_strikes(np.array([0.9, 0.9, 0.1, 0.8, 0.2]), min_interval=0)) == [3]


@pytest.mark.parametrize("lib", ["numpy", "torch"])
def test_online_detector_matches_offline(lib):
    dt, n_steps = 0.02, 400
    t = np.arange(n_steps) * dt
    offsets = np.array([0.0, 0.37, 0.81])
    contact = ((t[:, None] - offsets[None, :]) % PERIOD) < 0.6  # [T, N]
    contact[5::50, 1] = ~contact[5::50, 1]  # chatter on one simulation
    det = HeelStrikeDetector(min_interval=0.3)
    strikes = []
    for k in range(n_steps):
        c = contact[k] if lib == "numpy" else torch.from_numpy(contact[k].copy())
        s = det.update(c, float(t[k]))
        strikes.append(np.asarray(s))
    online = np.array(strikes)
    for i in range(3):
        offline = detect_heel_strikes(contact[:, i], t, 0.3)
        np.testing.assert_array_equal(np.flatnonzero(online[:, i]), offline)
    det.reset(np.array([True, False, False]) if lib == "numpy" else torch.tensor([True, False, False]))
    c = np.ones(3, dtype=bool) if lib == "numpy" else torch.ones(3, dtype=torch.bool)
    assert not bool(det.update(c, 100.0)[0])  # the first sample after reset only initialises


def test_cycle_profiles_resample_on_101_points():
    traj = walk(dt=0.02)  # 50 samples per cycle: 101 phase points fall between samples
    prof = cycle_profiles(traj)
    assert prof.curves["joint_angles"].shape == (10, 101, 2)
    assert prof.curves["grf"].shape == (10, 101, 3, 2)
    p = np.linspace(0, 1, 101)
    # independent: np.interp of the sampled hip angle on one cycle's query times
    t_q = 8.5 + p * PERIOD
    expected = np.interp(t_q, traj.time, traj.joint_angles[:, 0])
    np.testing.assert_allclose(prof.curves["joint_angles"][0, :, 0], expected, atol=1e-12)
    # exact for linear segments: the sample-point values themselves
    np.testing.assert_allclose(
        prof.curves["joint_angles"][3, ::2, 0], 0.4 * np.sin(2 * np.pi * p[::2]), atol=1e-12
    )
    np.testing.assert_allclose(prof.curves["grf"][..., 2, :], 1.0)  # vertical GRF = 1 body weight
    np.testing.assert_allclose(prof.sd("exo_moment"), 0.0, atol=1e-12)
    flat = prof.flat()
    assert {"hip_r", "knee_r", "glmax_r", "grf_vertical_left", "exo_power_right"} <= set(flat)
    assert flat["vasti_r"].shape == (10, 101)
    # generic resampler keeps trailing dims
    out = resample_cycles(np.arange(5.0), np.arange(10.0).reshape(5, 2), np.array([[0, 4]]), n_points=9)
    np.testing.assert_allclose(out[0, :, 1], np.linspace(1, 9, 9))


def test_options_and_trajectory_validation():
    with pytest.raises(ValueError, match="n_cycles"):
        CycleOptions(n_cycles=0)
    with pytest.raises(ValueError, match="max_duration_dev"):
        CycleOptions(max_duration_dev=-0.1)
    t = np.arange(10.0)
    with pytest.raises(TrajectoryFormatError, match="pelvis_x has 9 samples"):
        Trajectory(time=t, pelvis_x=t[:-1], metabolic_power=t, body_mass=70, heel_strikes=[1])
    with pytest.raises(TrajectoryFormatError, match="strictly increasing"):
        Trajectory(time=t[::-1], pelvis_x=t, metabolic_power=t, body_mass=70, heel_strikes=[1])
    with pytest.raises(TrajectoryFormatError, match="right_contact or heel_strikes"):
        Trajectory(time=t, pelvis_x=t, metabolic_power=t, body_mass=70)
    with pytest.raises(TrajectoryFormatError, match="1 joint_names for 2 joint columns"):
        Trajectory(
            time=t,
            pelvis_x=t,
            metabolic_power=t,
            body_mass=70,
            heel_strikes=[1],
            joint_angles=np.zeros((10, 2)),
            joint_names=["a"],
        )
    with pytest.raises(TrajectoryFormatError, match=r"grf must have shape \[T, 3, 2\]"):
        Trajectory(
            time=t, pelvis_x=t, metabolic_power=t, body_mass=70, heel_strikes=[1], grf=np.zeros((10, 3))
        )
    with pytest.raises(TrajectoryFormatError, match="non-finite"):
        Trajectory(time=t, pelvis_x=t * np.nan, metabolic_power=t, body_mass=70, heel_strikes=[1])


def test_trajectory_roundtrip(tmp_path):
    traj = walk(use_contact=True, fell=True, fall_time=29.0)
    npz, js = save_trajectory(traj, tmp_path / "run0")
    assert npz.name == "run0.npz" and js.name == "run0.json"
    header = json.loads(js.read_text())
    assert header["format"] == "exoplore.trajectory" and header["arrays"]["grf"]["shape"] == [3001, 3, 2]
    back = load_trajectory(tmp_path / "run0.npz")
    for name in (
        "time",
        "pelvis_x",
        "metabolic_power",
        "right_contact",
        "joint_angles",
        "activations",
        "grf",
        "exo_moment",
        "exo_power",
    ):
        np.testing.assert_array_equal(getattr(back, name), getattr(traj, name))
    assert back.heel_strikes is None and back.right_contact.dtype == bool
    assert back.joint_names == traj.joint_names and back.muscle_names == traj.muscle_names
    assert back.meta == traj.meta and back.fell and back.fall_time == 29.0 and back.body_mass == MASS
    assert gait_measures(back).as_row() == gait_measures(traj).as_row()


def test_corrupted_and_mismatched_files_are_detected(tmp_path):
    save_trajectory(walk(), tmp_path / "a")
    save_trajectory(walk(duration=20.0), tmp_path / "b")
    # swapped array file: digests (and shapes) disagree with the header
    (tmp_path / "a.npz").write_bytes((tmp_path / "b.npz").read_bytes())
    with pytest.raises(TrajectoryFormatError, match="a.npz"):
        load_trajectory(tmp_path / "a")
    # same shapes, different content: caught by the SHA-256
    save_trajectory(walk(), tmp_path / "c")
    other = walk()
    other.metabolic_power = other.metabolic_power + 1.0
    save_trajectory(other, tmp_path / "d")
    (tmp_path / "c.npz").write_bytes((tmp_path / "d.npz").read_bytes())
    with pytest.raises(TrajectoryFormatError, match="metabolic_power.*SHA-256"):
        load_trajectory(tmp_path / "c")
    # damaged bytes in the zip
    save_trajectory(walk(), tmp_path / "e")
    raw = bytearray((tmp_path / "e.npz").read_bytes())
    raw[len(raw) // 2 : len(raw) // 2 + 64] = b"\x00" * 64
    (tmp_path / "e.npz").write_bytes(bytes(raw))
    with pytest.raises(TrajectoryFormatError, match="e.npz"):
        load_trajectory(tmp_path / "e")
    # truncated file
    save_trajectory(walk(), tmp_path / "f")
    (tmp_path / "f.npz").write_bytes((tmp_path / "f.npz").read_bytes()[:200])
    with pytest.raises(TrajectoryFormatError, match="corrupted"):
        load_trajectory(tmp_path / "f")
    # extra array not in the header
    save_trajectory(walk(), tmp_path / "g")
    with zipfile.ZipFile(tmp_path / "g.npz", "a") as z:
        z.writestr("extra.npy", b"")
    with pytest.raises(TrajectoryFormatError, match="do not match the header"):
        load_trajectory(tmp_path / "g")
    # header problems
    js = tmp_path / "h.json"
    js.write_text("{not json")
    with pytest.raises(TrajectoryFormatError, match="not valid JSON"):
        load_trajectory(js)
    js.write_text(json.dumps({"format": "something.else"}))
    with pytest.raises(TrajectoryFormatError, match="format tag"):
        load_trajectory(js)
    with pytest.raises(TrajectoryFormatError, match="not found"):
        load_trajectory(tmp_path / "missing")
    (tmp_path / "b.npz").unlink()
    with pytest.raises(TrajectoryFormatError, match="array file"):
        load_trajectory(tmp_path / "b")
