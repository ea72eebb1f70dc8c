"""The shipped human gait reference (OpenSim subject01 walk1), its cutting and the validation
against it: expected numbers were computed from the source .mot files directly (raw 60 Hz joint
angles and 600 Hz forces between the heel strikes, no resampling)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from exoplore.analysis.metrics import curve_minimum, stance_percent
from exoplore.analysis.references import (
    HUMAN_CYCLE_FILE,
    HUMAN_DATASETS,
    SCHREIBER_CYCLE_FILE,
    cut_cycles,
    human_cycle_reference,
    load_cycle_csv,
    read_comments,
    threshold_crossings,
)
from exoplore.apps.rollout import VALIDATED_JOINTS, gait_features, validated_variables, validation_rows
from exoplore.rollout.cycles import CycleOptions, left_cycles, segment_cycles, side_profiles
from exoplore.rollout.trajectory import GRF_AXES, Trajectory

ROOT = Path(__file__).resolve().parents[2]
MASS = 72.6  # kg, subject01
CONTACT_BW = 20.0 / (MASS * 9.81)


@pytest.fixture(scope="module")
def human():
    return human_cycle_reference()


def test_shipped_file_has_every_channel_and_its_provenance(human):
    assert set(human.mean) == set(validated_variables())
    assert human.n_cycles == 2 and human.body_mass == MASS and "opensim-org/opensim-models" in human.source
    notes = read_comments(HUMAN_CYCLE_FILE)
    for key in ("repository", "license", "citation", "subject mass", "walking speed", "cycles", "cut"):
        assert key in notes, key
    assert notes["repository"].startswith("opensim-org/opensim-models") and "Apache-2.0" in notes["license"]
    joints = [v for v in human.mean if not v.startswith("grf_")]
    assert all(np.abs(human.mean[v]).max() < np.pi / 2 for v in joints)  # radians
    assert all(np.all(human.sd[v] >= 0) for v in human.mean)


@pytest.mark.parametrize(
    ("side", "peak_deg", "at_pct"),
    [("r", 69.9, 73.5), ("l", 71.6, 73.0)],  # raw .mot: 69.8 / 70.0 at 74 / 73 %; 71.0 / 72.2 at 73 %
)
def test_knee_flexes_about_70_deg_in_swing(human, side, peak_deg, at_pct):
    knee = np.degrees(human.mean[f"knee_angle_{side}"])  # flexion positive, as the model's
    assert knee.max() == pytest.approx(peak_deg, abs=1.0)
    assert np.argmax(knee) == pytest.approx(at_pct, abs=1.5)
    assert knee[:5].max() < 20.0 and knee[0] > -5.0  # near extension at heel strike


def test_ankle_push_off_and_stance(human):
    """Raw .mot: ankle minimum -7.9 / -6.8 deg (right), -7.8 / -4.4 deg (left) at 66-68 %;
    stance 64.1 / 63.8 % (right), 63.6 / 63.5 % (left) from the 600 Hz force."""
    for side, foot, lowest in (("r", "right", -7.35), ("l", "left", -6.1)):  # raw means of the two
        value, phase = curve_minimum(human.mean[f"ankle_angle_{side}"])
        assert np.degrees(value) == pytest.approx(lowest, abs=0.5) and phase == pytest.approx(67, abs=1.5)
        assert stance_percent(human.mean[f"grf_vertical_{foot}"], CONTACT_BW) == pytest.approx(64, abs=1.0)


def test_vertical_grf_double_hump_and_body_weight(human):
    """Raw .mot (right cycles): peaks 1.08 / 1.13 BW at 15-16 %, 1.08 / 1.11 BW at 49-50 %, valley
    0.83 / 0.79 BW; both feet together average 1.004 BW over a cycle (72.6 kg fits the forces)."""
    for foot in ("right", "left"):
        v = human.mean[f"grf_vertical_{foot}"]
        first, second = v[5:30].max(), v[40:60].max()
        valley = v[int(np.argmax(v[5:30])) + 5 : int(np.argmax(v[40:60])) + 40].min()
        assert 1.05 < first < 1.15 and 1.05 < second < 1.17 and 0.75 < valley < 0.86
        assert v[70:95].max() < 0.01  # swing
    total = sum(human.mean[f"grf_vertical_{f}"][:-1].mean() for f in ("right", "left"))
    assert total == pytest.approx(1.0, abs=0.01)
    ap = human.mean["grf_anterior_posterior_right"]
    assert ap[5:20].min() < -0.1 and ap[40:60].max() > 0.1  # braking, then propulsion (forward +)
    assert human.mean["grf_medial_lateral_right"][10:50].mean() > 0.02  # right foot pushed to the left
    assert human.mean["grf_medial_lateral_left"][10:50].mean() < -0.02


def test_resampled_reference_keeps_the_shape(human):
    coarse = human_cycle_reference(["knee_angle_r", "grf_vertical_right"], n_points=51)
    assert set(coarse.mean) == {"knee_angle_r", "grf_vertical_right"} and coarse.mean[
        "knee_angle_r"
    ].shape == (51,)
    np.testing.assert_allclose(coarse.mean["knee_angle_r"], human.mean["knee_angle_r"][::2], atol=1e-12)


def test_threshold_crossings_and_cycle_cutting_on_known_strikes():
    """Half-sine stance forces from known heel strikes: the 20 N crossings come back to the
    sample's interpolation error, and only the complete cycles are cut, each 0..100 %."""
    dt, period, stance = 1.0 / 600.0, 1.2, 0.75
    t = np.arange(0.0, 5.0, dt)
    onsets = np.arange(0.3, 5.0, period)  # 0.3, 1.5, 2.7, 3.9 s
    force = np.zeros_like(t)
    for a in onsets:
        inside = (t >= a) & (t <= a + stance)
        force[inside] = 800.0 * np.sin(np.pi * (t[inside] - a) / stance)
    lead = np.arcsin(20.0 / 800.0) * stance / np.pi  # time from onset to 20 N
    strikes = threshold_crossings(t, force, 20.0)
    offs = threshold_crossings(t, force, 20.0, rising=False)
    np.testing.assert_allclose(strikes, onsets + lead, atol=2e-4)
    np.testing.assert_allclose(offs, onsets + stance - lead, atol=2e-4)
    values = np.stack([t, np.cos(2 * np.pi * (t - strikes[0]) / period)], axis=1)
    cycles = cut_cycles(t, values, strikes, n_points=101)
    assert cycles.shape == (3, 101, 2)  # 4 strikes in the span, 3 complete cycles
    np.testing.assert_allclose(cycles[:, 0, 0], strikes[:3], atol=1e-9)
    np.testing.assert_allclose(cycles[:, -1, 0], strikes[1:], atol=1e-9)
    one_cycle = np.cos(np.linspace(0, 2 * np.pi, 101))
    np.testing.assert_allclose(cycles[..., 1], np.tile(one_cycle, (3, 1)), atol=2e-3)
    assert cut_cycles(t[t < 2.0], values[t < 2.0], strikes).shape[0] == 1  # 2.9 s lies outside


def test_chatter_within_min_interval_is_one_crossing():
    t = np.arange(0.0, 1.0, 0.01)
    force = np.where((t > 0.2) & (t < 0.6), 100.0, 0.0)
    force[25] = 0.0  # a one-sample drop inside the stance
    assert threshold_crossings(t, force, 20.0).size == 1


def _write_mot(path: Path, columns: dict[str, np.ndarray]) -> None:
    names = list(columns)
    rows = np.stack([columns[n] for n in names], axis=1)
    body = "\n".join("\t".join(f"{x:.8f}" for x in row) for row in rows)
    path.write_text(f"{path.name}\nversion=1\nendheader\n" + "\t".join(names) + "\n" + body + "\n")


def test_regeneration_script_on_synthetic_mot_files(tmp_path):
    """tools/make_opensim_reference.py: knee sign flipped, degrees to rad, OpenSim axes to the
    simulation's (medial_lateral = -z), newtons to body weights, cycles from each side's strikes."""
    spec = importlib.util.spec_from_file_location("make_ref", ROOT / "tools" / "make_opensim_reference.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    period, t_ik, t_grf = 1.0, np.arange(0.0, 3.5, 1 / 60), np.arange(0.0, 4.0, 1 / 600)
    ik = {"time": t_ik}
    for side, shift in (("r", 0.0), ("l", 0.5)):
        phase = (t_ik - 0.2 - shift) / period
        for joint in VALIDATED_JOINTS:
            ik[f"{joint}_{side}"] = 30.0 * np.sin(2 * np.pi * phase)
    grf = {"time": t_grf}
    weight = MASS * 9.81
    for prefix, shift in (("ground_force_", 0.0), ("1_ground_force_", 0.5)):
        phase = ((t_grf - 0.2 - shift) / period) % 1.0
        stance = phase < 0.6
        grf[f"{prefix}vx"] = np.where(stance, 0.1 * weight, 0.0)
        grf[f"{prefix}vy"] = np.where(stance, weight * np.sin(np.pi * phase / 0.6), 0.0)
        grf[f"{prefix}vz"] = np.where(stance, 0.05 * weight, 0.0)
    _write_mot(tmp_path / "ik.mot", ik)
    _write_mot(tmp_path / "grf.mot", grf)
    out = tmp_path / "ref.csv"
    tool.main(["--ik", str(tmp_path / "ik.mot"), "--grf", str(tmp_path / "grf.mot"), "--out", str(out)])
    ref = load_cycle_csv(out)
    assert ref.n_cycles == 2  # right strikes 0.2, 1.2, 2.2, 3.2 s; left 0.7 ... 2.7 s inside 0-3.5 s
    lead = np.arcsin(20.0 / weight) * 0.6 / np.pi  # the 20 N crossing after each onset (cycles)
    expect = np.radians(30.0) * np.sin(2 * np.pi * (lead + np.linspace(0.0, 1.0, 101)))
    for side in ("r", "l"):
        np.testing.assert_allclose(ref.mean[f"hip_flexion_{side}"], expect, atol=2e-3)
        np.testing.assert_allclose(ref.mean[f"knee_angle_{side}"], -expect, atol=2e-3)
    assert ref.mean["grf_anterior_posterior_right"][20] == pytest.approx(0.1, abs=1e-6)
    assert ref.mean["grf_medial_lateral_right"][20] == pytest.approx(-0.05, abs=1e-6)
    assert ref.mean["grf_vertical_left"][30] == pytest.approx(np.sin(np.pi * (0.3 + lead) / 0.6), abs=2e-3)
    assert "cycles: 2 right + 2 left" in out.read_text()


def _human_walk(
    human, cycle: float = 1.2, left_at: float = 0.55, n: int = 4, dt: float = 0.002
) -> Trajectory:
    """A trajectory that walks the human curves exactly, the left leg ``left_at`` of a cycle late."""
    t = np.arange(0.0, n * cycle + 1e-9, dt)

    def periodic(curve: np.ndarray, shift: float) -> np.ndarray:
        return np.interp(((t / cycle - shift) % 1.0) * 100.0, human.phase, curve)

    names = [f"{j}_{s}" for s in ("r", "l") for j in VALIDATED_JOINTS]
    angles = np.stack([periodic(human.mean[v], 0.0 if v.endswith("_r") else left_at) for v in names], 1)
    grf = np.zeros((t.size, 3, 2))
    for k, (foot, shift) in enumerate((("right", 0.0), ("left", left_at))):
        for a, axis in enumerate(GRF_AXES):
            grf[:, a, k] = periodic(human.mean[f"grf_{axis}_{foot}"], shift) * MASS * 9.81
    return Trajectory(
        time=t,
        pelvis_x=1.1 * t,
        metabolic_power=np.full(t.size, 300.0),
        body_mass=MASS,
        heel_strikes=np.round(np.arange(n) * cycle / dt).astype(int),
        joint_angles=angles,
        joint_names=names,
        grf=grf,
    )


def test_each_side_over_its_own_cycle_scores_the_human_walk_perfectly(human):
    traj = _human_walk(human)
    options = CycleOptions(skip_time=0.0, skip_cycles=0, n_cycles=3)
    pairs = left_cycles(traj, options)
    np.testing.assert_allclose(traj.time[pairs[:, 0]], 1.2 * (np.arange(3) + 0.55), atol=0.005)
    sim = side_profiles(traj, options, segment_cycles(traj, options))
    from exoplore.analysis.references import builtin_cycle_reference

    target = builtin_cycle_reference(traj.joint_names, 101, own_strike=True)
    rows = {r["variable"]: r for r in validation_rows(sim, human, target)}
    assert list(rows) == validated_variables()  # every joint of both legs and every GRF axis
    for name, row in rows.items():
        assert {"human_nrmse", "human_r", "human_ndtw", "target_nrmse", "target_r", "target_ndtw"} <= set(row)
        assert row["human_r"] > 0.998 and row["human_nrmse"] < 0.02, (name, row)
    for name in ("hip_flexion_l", "knee_angle_r", "ankle_angle_l"):
        assert 0.3 < rows[name]["target_r"] < 1.0  # the reference gait is another walk
        assert rows[name]["target_vs_human_r"] == pytest.approx(rows[name]["target_r"], abs=2e-3)
    for name in ("hip_adduction_r", "hip_rotation_l", "grf_vertical_right"):
        assert np.isnan(rows[name]["target_r"])  # the reference gait has no such curve
    features = {(f["feature"], f["side"]): f for f in gait_features(sim, traj.body_mass, human)}
    for side in ("r", "l"):
        assert features[("stance_pct", side)]["sim"] == pytest.approx(
            features[("stance_pct", side)]["human"], abs=1
        )
        phase = features[("ankle_min_phase_pct", side)]
        assert phase["sim"] == pytest.approx(phase["human"], abs=1) and phase["human"] == pytest.approx(
            67, abs=1.5
        )
        assert features[("ankle_min_deg", side)]["unit"] == "deg"


def test_without_grf_the_left_side_is_left_out():
    t = np.arange(0.0, 4.0, 0.01)
    traj = Trajectory(
        time=t,
        pelvis_x=t,
        metabolic_power=np.ones(t.size),
        body_mass=70.0,
        heel_strikes=np.arange(0, t.size, 100),
        joint_angles=np.stack([np.sin(t), np.cos(t)], 1),
        joint_names=["knee_angle_r", "knee_angle_l"],
    )
    sim = side_profiles(traj, CycleOptions(skip_time=0.0, skip_cycles=0, n_cycles=3))
    assert list(sim) == ["knee_angle_r"]


# --- the second reference: Schreiber & Moissenet 2019, 16 adults at their self-selected speed ---------
# Per-participant numbers computed from the source .c3d files at their own rates (markers 100 Hz
# between the plate heel strike and the next Foot Strike event, plate force 1500 Hz), no
# resampling, then averaged over the 16 participants: (right, left).
SCHREIBER_ANKLE_MIN_DEG = (-9.17, -10.60)  # sd 5.2 / 6.5 across participants
SCHREIBER_ANKLE_MIN_PCT = (64.57, 64.59)
SCHREIBER_KNEE_PEAK_DEG = (60.89, 59.60)
SCHREIBER_KNEE_PEAK_PCT = (72.15, 72.53)
SCHREIBER_STANCE_PCT = (61.95, 61.24)
SCHREIBER_MASS = 70.9  # kg, mean of the participants' SUBJECT:weight


@pytest.fixture(scope="module")
def schreiber():
    return human_cycle_reference(dataset="schreiber2019")


def _blocks(path) -> dict[str, np.ndarray]:
    """Each column of a shipped file as [cycles, 101] (one block per participant)."""
    lines = [line for line in Path(path).read_text().splitlines() if line and not line.startswith("#")]
    header = lines[0].split(",")
    data = np.array([[float(x) for x in line.split(",")] for line in lines[1:]])
    return {name: data[:, j].reshape(-1, 101) for j, name in enumerate(header)}


def test_schreiber_file_has_every_channel_and_its_provenance(schreiber):
    assert HUMAN_DATASETS["schreiber2019"][0] == SCHREIBER_CYCLE_FILE
    assert set(schreiber.mean) == set(validated_variables()) and schreiber.n_cycles == 16
    assert schreiber.body_mass == pytest.approx(SCHREIBER_MASS, abs=0.05) and "Schreiber" in schreiber.source
    notes = read_comments(SCHREIBER_CYCLE_FILE)
    for key in ("source", "license", "citation", "participants", "subject mass", "walking speed", "cut"):
        assert key in notes, key
    assert "7734767" in notes["source"] and "10.1038/s41597-019-0124-4" in notes["citation"]
    assert "CC BY 4.0" in notes["license"] and "GPL" in notes["license"]  # the open licence question
    assert notes["participants"].startswith("16 (") and notes["walking speed"].startswith("1.12 m/s")
    joints = [v for v in schreiber.mean if not v.startswith("grf_")]
    assert all(np.abs(schreiber.mean[v]).max() < np.pi / 2 for v in joints)  # radians
    assert all(np.all(schreiber.sd[v] > 0) for v in joints)  # spread across participants
    assert human_cycle_reference().n_cycles == 2  # the default stays OpenSim subject01


def test_schreiber_ankle_push_off_knee_swing_and_stance(schreiber):
    blocks = _blocks(SCHREIBER_CYCLE_FILE)
    for k, (side, foot) in enumerate((("r", "right"), ("l", "left"))):
        per_person = np.degrees(blocks[f"ankle_angle_{side}"])
        assert per_person.min(axis=1).mean() == pytest.approx(SCHREIBER_ANKLE_MIN_DEG[k], abs=0.2)
        assert per_person.argmin(axis=1).mean() == pytest.approx(SCHREIBER_ANKLE_MIN_PCT[k], abs=0.6)
        knee = np.degrees(blocks[f"knee_angle_{side}"])
        assert knee.max(axis=1).mean() == pytest.approx(SCHREIBER_KNEE_PEAK_DEG[k], abs=0.2)
        assert knee.argmax(axis=1).mean() == pytest.approx(SCHREIBER_KNEE_PEAK_PCT[k], abs=0.6)
        # the group's mean curve: push-off a little shallower than the mean of the minima
        value, phase = curve_minimum(schreiber.mean[f"ankle_angle_{side}"])
        assert SCHREIBER_ANKLE_MIN_DEG[k] <= np.degrees(value) < -8.0 and phase == pytest.approx(65, abs=1.5)
        mean_knee = np.degrees(schreiber.mean[f"knee_angle_{side}"])
        assert 59.0 < mean_knee.max() < 61.0 and np.argmax(mean_knee) == pytest.approx(72.5, abs=1.5)
        contact = 20.0 / (SCHREIBER_MASS * 9.81)
        per_person = [stance_percent(v, contact) for v in blocks[f"grf_vertical_{foot}"]]
        assert np.mean(per_person) == pytest.approx(SCHREIBER_STANCE_PCT[k], abs=1.0)  # 1 % steps
        # the mean curve stays loaded until the last participant's toe-off: a little longer
        assert (
            SCHREIBER_STANCE_PCT[k] <= stance_percent(schreiber.mean[f"grf_vertical_{foot}"], contact) <= 64
        )


def test_schreiber_grf_shape_and_body_weight(schreiber):
    for foot in ("right", "left"):
        v = schreiber.mean[f"grf_vertical_{foot}"]
        assert 1.0 < v[5:30].max() < 1.1 and 14 <= 5 + np.argmax(v[5:30]) <= 18
        assert 1.08 < v[40:60].max() < 1.16 and 45 <= 40 + np.argmax(v[40:60]) <= 52
        assert 0.75 < v[20:45].min() < 0.86 and v[66:95].max() < 0.01  # mid-stance valley, swing
        ap = schreiber.mean[f"grf_anterior_posterior_{foot}"]
        assert ap[5:20].min() < -0.1 and ap[45:60].max() > 0.12  # braking, then propulsion
    assert schreiber.mean["grf_medial_lateral_right"][10:50].mean() > 0.02  # right foot pushed left
    assert schreiber.mean["grf_medial_lateral_left"][10:50].mean() < -0.02
    total = sum(schreiber.mean[f"grf_vertical_{f}"][:-1].mean() for f in ("right", "left"))
    assert total == pytest.approx(1.0, abs=0.03)


def test_human_dataset_is_picked_by_name():
    with pytest.raises(ValueError, match="unknown human dataset"):
        human_cycle_reference(dataset="winter1991")
    with pytest.raises(ValueError, match="not both"):
        human_cycle_reference(path=HUMAN_CYCLE_FILE, dataset="schreiber2019")
    named = human_cycle_reference(["knee_angle_r"], dataset="opensim_subject01")
    np.testing.assert_allclose(
        named.mean["knee_angle_r"], human_cycle_reference(["knee_angle_r"]).mean["knee_angle_r"]
    )


def _schreiber_tool():
    spec = importlib.util.spec_from_file_location("make_sm", ROOT / "tools" / "make_schreiber_reference.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    return tool


def _rz(a):
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])


def _rx(a):
    return np.array([[1.0, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])


def _ry(a):
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1.0, 0], [-np.sin(a), 0, np.cos(a)]])


def test_marker_model_recovers_known_joint_angles():
    """Markers placed from known joint angles (model convention, both legs) in a rotated, moved
    laboratory frame: the script's ISB model gives the angles back, and their signs mean what the
    model's do (hip flexion puts the knee ahead, knee flexion the ankle behind, dorsiflexion the toes up)."""
    tool = _schreiber_tool()
    deg = np.radians
    want = {
        "hip_flexion": 30.0,
        "hip_adduction": 8.0,
        "hip_rotation": 12.0,
        "knee_angle": 40.0,
        "ankle_angle": -15.0,
    }
    lab = _rz(deg(20)) @ _rx(deg(-90))  # pelvis axes (forward, up, right) in a Z-up lab, turned
    shift = np.array([300.0, -200.0, 900.0])
    ias, ips = 125.0, 45.0

    def put(local):
        return (lab @ np.asarray(local, float) + shift)[None, :]

    m = {
        "R_IAS": put([0, 0, ias]),
        "L_IAS": put([0, 0, -ias]),
        "R_IPS": put([-160, 20, ips]),
        "L_IPS": put([-160, 20, -ips]),
    }
    pelvis_rot, _ = tool.pelvis_frame(m["R_IAS"], m["L_IAS"], m["R_IPS"], m["L_IPS"])
    hjc = tool.hip_centres(m)
    geometry = {}
    for side, sign in (("r", 1.0), ("l", -1.0)):
        f_rel = (
            _rz(deg(want["hip_flexion"]))
            @ _rx(sign * deg(want["hip_adduction"]))
            @ _ry(sign * deg(want["hip_rotation"]))
        )
        femur = pelvis_rot[0] @ f_rel
        tibia = femur @ _rz(-deg(want["knee_angle"]))
        foot = tibia @ _rz(deg(want["ankle_angle"]))
        h = hjc[side][0]
        kjc = h + femur @ [0, -420, 0]
        ajc = kjc + tibia @ [0, -400, 0]
        fcc = ajc + foot @ [-50, -45, 0]
        fm2 = fcc + foot @ [190, 0, 0]
        s = side.upper() + "_"
        m[s + "FLE"], m[s + "FME"] = (
            (kjc + femur @ [0, 0, sign * 50])[None],
            (kjc - femur @ [0, 0, sign * 50])[None],
        )
        m[s + "FAL"], m[s + "TAM"] = (
            (ajc + tibia @ [0, 0, sign * 35])[None],
            (ajc - tibia @ [0, 0, sign * 35])[None],
        )
        m[s + "FCC"], m[s + "FM2"] = fcc[None], fm2[None]
        m[s + "FM1"], m[s + "FM5"] = (
            (fm2 - foot @ [0, 0, sign * 30])[None],
            (fm2 + foot @ [0, 0, sign * 30])[None],
        )
        inv = pelvis_rot[0].T  # back to pelvis axes: x forward, y up
        geometry[side] = (inv @ (kjc - h), inv @ (ajc - kjc), inv @ (fm2 - fcc))
    angles = tool.joint_angles(m)
    for side in ("r", "l"):
        for joint, value in want.items():
            assert np.degrees(angles[f"{joint}_{side}"][0]) == pytest.approx(value, abs=1e-6), (joint, side)
        thigh, shank, foot_line = geometry[side]
        assert thigh[0] > 0 and shank[0] < 0  # knee ahead of the hip (flexion), ankle behind the knee
    # dorsiflexion positive: more dorsiflexion lifts the toes relative to the shank
    assert tool.cardan_zxy(_rz(deg(10.0))[None])[0][0] == pytest.approx(deg(10.0))


def test_plate_corners_give_the_plate_axes():
    """The dataset's first plate (corners in mm) has x along laboratory +Y, y along +X, z down."""
    tool = _schreiber_tool()
    corners = np.array([[510.0, 464, -2], [510, 0, -2], [0, 0, -2], [0, 464, -2]])
    np.testing.assert_allclose(tool.plate_rotation(corners), [[0, 1, 0], [1, 0, 0], [0, 0, -1]], atol=1e-12)
