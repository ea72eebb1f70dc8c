"""The evaluation apps end to end: rollout.py and pws.py (incl. select mode) on a tiny generator."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from exoplore.analysis.pws import eval_pws, read_pws_json, write_pws_json
from exoplore.apps.pws import run_pws  # also stores pws_schema
from exoplore.apps.rollout import write_cycle_figures  # also stores rollout_schema
from exoplore.rollout.cycles import CycleOptions, gait_measures
from exoplore.rollout.runner import RolloutOptions, RolloutResult, commanded_gait, normalize_samples
from exoplore.rollout.trajectory import Trajectory, load_trajectory
from exoplore.sim.reference_gait import ReferenceGait

torch.set_num_threads(1)
ROOT = Path(__file__).resolve().parents[2]
TINY = ["env.num_envs=4", "env.physics_threads=1", "rollout.duration_s=2.0", "logger=none"]


def _app(script: str, overrides: list[str], run_dir: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, str(ROOT / script), *overrides, f"hydra.run.dir={run_dir}"],
        env=env,
        capture_output=True,
        text=True,
        timeout=180,
        cwd=ROOT,
    )


def test_rollout_app_end_to_end(generator_path, tmp_path):
    run = _app(
        "rollout.py",
        [
            f"generator={generator_path}",
            *TINY,
            "samples=[{stride_ratio: 1.0, cadence_ratio: 1.0, kappa: 5, delay: 0.1},"
            "{stride_ratio: 0.8, cadence_ratio: 1.2}]",
            "video.enabled=true",
            "video.sample=1",
            "video.format=gif",
            "video.width=64",
            "video.height=48",
            "video.fps=10",
        ],
        tmp_path,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    trajs = [load_trajectory(tmp_path / "trajectories" / f"sample_{i}") for i in range(2)]
    assert trajs[1].meta["env_params"]["cadence_ratio"] == pytest.approx(1.2)
    assert trajs[0].meta["sample"]["kappa"] == 5 and trajs[0].meta["env_params"]["kappa"] == pytest.approx(5)
    rows = list(csv.DictReader((tmp_path / "measures.csv").open()))
    assert [r["status"] for r in rows] == ["fell", "fell"]  # untrained: both fall, both reported
    assert float(rows[0]["commanded_speed"]) == pytest.approx(0.67 * 2 / 1.1)
    assert {(r["cot_unit"], r["cot_per_kg_unit"]) for r in rows} == {
        ("alpha_beta units/m", "alpha_beta units/kg/m")  # the generator's mee
    }
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["n_samples"] == 2 and summary["n_fell"] == 2 and summary["n_valid"] == 0
    printed = run.stdout + run.stderr
    assert "sample 0: fell at" in printed and "(commanded 1.22 m/s)" in printed  # 0.67 m x 1.82 Hz
    import imageio.v3 as iio

    frames = iio.imread(summary["files"]["video"])
    assert frames.shape[1:] == (48, 64, 3) and len(frames) >= 2 and frames.std() > 5.0


def test_pws_app_reports_a_generator_without_valid_rollouts(generator_path, tmp_path):
    run = _app(
        "pws.py",
        [f"generator={generator_path}", *TINY, "grid.stride_ratio=[0.8,1.0]", "grid.cadence_ratio=[0.9,1.1]"],
        tmp_path,
    )
    assert run.returncode != 0 and "none of the 4 grid rollouts is valid (4 fell" in run.stderr
    rows = list(csv.DictReader((tmp_path / "pws_points.csv").open()))
    assert [(float(r["stride_ratio"]), float(r["cadence_ratio"])) for r in rows] == [
        (0.8, 0.9),
        (0.8, 1.1),
        (1.0, 0.9),
        (1.0, 1.1),
    ]
    assert all(r["status"] == "fell" for r in rows) and not (tmp_path / "pws.json").exists()
    assert {r["cot_per_kg_unit"] for r in rows} == {"alpha_beta units/kg/m"}


def test_config_errors_name_the_key(tmp_path):
    run = _app("rollout.py", ["generator=x.pt", "rollout.n_cycles=0"], tmp_path)
    assert run.returncode != 0 and "rollout.n_cycles=0 is not allowed" in run.stderr
    run = _app("rollout.py", ["generator=x.pt", "human_data=winter"], tmp_path)
    assert run.returncode != 0 and "human_data='winter' is not allowed" in run.stderr
    assert "opensim_subject01, schreiber2019" in run.stderr
    run = _app("pws.py", [], tmp_path)
    assert run.returncode != 0 and "exactly one of generator=PATH or select=MULTIRUN_DIR" in run.stderr


# ----------------------------------------------------------------- PWS success path and Alg. 1
def _bowl_rollout(v_star: float):
    """A stand-in for the runner: every grid point valid, CoT = 3.3 + 4 (v - v_star)^2 at the commanded v."""

    def fake(generator, cfg, samples, options=None, progress=True, **_):
        cols = normalize_samples(samples)
        L, f = commanded_gait(cols)
        measures = []
        for v in L * f:
            t = np.arange(0.0, 4.0, 0.02)
            power = (3.3 + 4 * (v - v_star) ** 2) * 70.0 * v  # W = J/kg/m * kg * m/s
            traj = Trajectory(
                time=t,
                pelvis_x=v * t,
                metabolic_power=np.full(t.size, power),
                body_mass=70.0,
                heel_strikes=np.arange(0, t.size, 50),
            )
            measures.append(gait_measures(traj, CycleOptions(skip_time=0, skip_cycles=0, n_cycles=3)))
        return RolloutResult(samples=cols, trajectories=[], measures=measures, options=RolloutOptions())

    return fake


def _compose_pws(overrides):
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose("pws", overrides)


def test_pws_writes_json_at_the_grid_argmin(generator_path, tmp_path):
    cfg = _compose_pws(
        [f"generator={generator_path}", "grid.stride_ratio=[0.8,1.0,1.2]", "grid.cadence_ratio=[0.9,1.0,1.1]"]
    )
    out = run_pws(cfg, tmp_path, rollout_fn=_bowl_rollout(1.2), progress=False)
    strides, cadences = np.meshgrid([0.8, 1.0, 1.2], [0.9, 1.0, 1.1], indexing="ij")
    speeds = (strides * 0.67) * (2 * cadences / 1.1)
    expected = speeds.ravel()[np.argmin((speeds.ravel() - 1.2) ** 2)]
    doc = read_pws_json(tmp_path / "pws.json")
    assert out["pws"] == pytest.approx(expected) and doc["pws"] == pytest.approx(expected)
    assert doc["cot_min"] == pytest.approx(3.3 + 4 * (expected - 1.2) ** 2, rel=1e-6)
    assert (tmp_path / "pws_curve.png").stat().st_size > 0 and (tmp_path / "pws_curve.csv").is_file()


def test_pws_phases_average_each_grid_point_over_its_start_phases(generator_path, tmp_path):
    """Two start phases whose CoT offsets cancel: the mean is the bowl's, so the argmin is the
    bowl's minimum although each phase alone would pick another point; a point valid in only one
    of two phases still counts (half), one valid in none is dropped."""
    bowl = _bowl_rollout(1.2)
    speeds = np.array([0.8, 1.0, 1.2]) * 0.67 * 2 / 1.1  # stride ratios at cadence 1.0
    offset = {0.0: np.array([0.0, 0.3, -0.3]), 0.5: np.array([0.0, -0.3, 0.3])}  # J/kg/m per point
    seen = []

    def fake(generator, cfg, samples, options=None, progress=True, **kw):
        result = bowl(generator, cfg, samples, options, progress, **kw)
        seen.append(options.phase0)
        for m, extra in zip(result.measures, offset[options.phase0], strict=True):
            m.cot_per_kg += extra
        if options.phase0 == 0.5:  # the slowest point falls from this phase
            result.measures[0].valid = False
        return result

    cfg = _compose_pws(
        [
            f"generator={generator_path}",
            "grid.stride_ratio=[0.8,1.0,1.2]",
            "grid.cadence_ratio=[1.0]",
            "phases=[0,0.5]",
        ]
    )
    out = run_pws(cfg, tmp_path, rollout_fn=fake, progress=False)
    assert seen == [0.0, 0.5]
    bowl_cot = 3.3 + 4 * (speeds - 1.2) ** 2
    assert out["pws"] == pytest.approx(speeds[np.argmin(bowl_cot)])  # 1.22 m/s; phase 0 alone: 1.46
    doc = read_pws_json(tmp_path / "pws.json")
    assert doc["cot_min"] == pytest.approx(bowl_cot.min(), rel=1e-6)
    rows = list(csv.DictReader((tmp_path / "pws_points.csv").open()))
    assert [float(r["phase0"]) for r in rows] == [0.0] * 3 + [0.5] * 3
    # the slow point keeps its phase-0 CoT (one valid run of two); its CoT is the bowl's there
    assert sorted(pt["cot"] for pt in doc["points"]) == pytest.approx(sorted(bowl_cot), rel=1e-6)
    assert doc["meta"]["phases"] == [0.0, 0.5]


def test_select_mode_evaluates_missing_jobs_then_picks_alpha_beta(generator_path, tmp_path):
    root = tmp_path / "multirun"
    jobs = {"0_a": (1.5, 1.0, 1.22), "1_b": (2.0, 1.0, 0.95), "2_c": (1.0, 1.0, None)}
    for name, (alpha, beta, pws) in jobs.items():
        job = root / name
        (job / ".hydra").mkdir(parents=True)
        job_cfg = {"mee": {"name": "alpha_beta", "alpha": alpha, "beta": beta}, "seed": 0}
        OmegaConf.save(OmegaConf.create(job_cfg), job / ".hydra" / "config.yaml")
        if pws is None:  # trained but not evaluated yet: pws.py select evaluates it
            (job / "generator.pt").write_bytes(generator_path.read_bytes())
        else:
            write_pws_json(job, eval_pws([pws / 1.8], [1.8], [3.3], bin_width=None))
    cfg = _compose_pws([f"select={root}", "grid.stride_ratio=[1.0,1.2]", "grid.cadence_ratio=[1.0]"])
    summary = run_pws(cfg, tmp_path / "out", rollout_fn=_bowl_rollout(1.6), progress=False)
    new = read_pws_json(root / "2_c" / "pws.json")["pws"]
    assert new == pytest.approx(1.2 * 0.67 * 2 / 1.1)  # the grid point nearest 1.6 m/s
    assert (summary["alpha"], summary["beta"]) == (1.5, 1.0)  # 1.22 m/s is the closest to 1.25
    assert summary["evaluated"] == [{"job_dir": str(root / "2_c"), "status": "ok"}]
    assert (tmp_path / "out" / "mee_selection.csv").is_file()
    assert (tmp_path / "out" / "selection.json").is_file()


def test_cycle_figures_of_a_valid_rollout(tmp_path):
    t = np.arange(0.0, 5.0, 0.02)
    phase = 2 * np.pi * t / 1.0
    names = ["hip_flexion_r", "knee_angle_r", "lumbar_extension"]
    traj = Trajectory(
        time=t,
        pelvis_x=1.2 * t,
        metabolic_power=np.full(t.size, 300.0),
        body_mass=70.0,
        heel_strikes=np.arange(0, t.size, 50),
        joint_angles=np.stack([np.sin(phase + k) for k in range(3)], 1),
        joint_names=names,
        activations=np.abs(np.sin(phase))[:, None] * np.ones((1, 4)),
        muscle_names=["a", "b", "c", "d"],
    )
    opts = RolloutOptions(skip_time=0.0, skip_cycles=0, n_cycles=3)
    res = RolloutResult(
        samples={}, trajectories=[traj], measures=[gait_measures(traj, opts.cycle_options())], options=opts
    )
    files, _ = write_cycle_figures(res, 0, tmp_path)
    header = next(csv.reader((tmp_path / "kinematics_0.csv").open()))
    assert header == [
        "phase",
        "hip_flexion_r_sim_mean",
        "hip_flexion_r_sim_sd",
        "hip_flexion_r_ref_mean",
        "hip_flexion_r_ref_sd",
        "hip_flexion_r_target",
        "knee_angle_r_sim_mean",
        "knee_angle_r_sim_sd",
        "knee_angle_r_ref_mean",
        "knee_angle_r_ref_sd",
        "knee_angle_r_target",
    ]  # the validated joints it has, in degrees
    rows = np.loadtxt(tmp_path / "kinematics_0.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(rows[:, 1], np.degrees(np.sin(2 * np.pi * rows[:, 0] / 100)), atol=0.2)
    # the human band is the OpenSim subject (19.0 deg hip flexion at right heel strike), the
    # target the reference gait (+28.2 deg there)
    assert rows[0, 3] == pytest.approx(19.0, abs=0.1)
    assert rows[0, 5] == pytest.approx(28.2, abs=0.1)
    assert files["activations"].stat().st_size > 0


def test_validation_against_the_target(tmp_path):
    """A rollout that walks exactly the reference gait scores R = 1, NRMSE = NDTW = 0 against its
    target; a constant 5 deg offset on the knee gives NRMSE = offset / range of the reference and
    still R = 1. Its human scores are there too, and below 1."""
    cycle, dt = 1.1, 0.002
    t = np.arange(0.0, 4 * cycle + 1e-9, dt)
    names = ["hip_flexion_r", "knee_angle_r", "ankle_angle_r"]
    pose = ReferenceGait(names).pose(t / cycle)
    offset = np.radians(5.0)
    pose[:, 1] += offset
    traj = Trajectory(
        time=t,
        pelvis_x=1.22 * t,
        metabolic_power=np.full(t.size, 300.0),
        body_mass=70.0,
        heel_strikes=np.round(np.arange(4) * cycle / dt).astype(int),
        joint_angles=pose,
        joint_names=names,
        activations=np.full((t.size, 2), 0.1),
        muscle_names=["a", "b"],
    )
    opts = RolloutOptions(skip_time=0.0, skip_cycles=0, n_cycles=3)
    res = RolloutResult(
        samples={}, trajectories=[traj], measures=[gait_measures(traj, opts.cycle_options())], options=opts
    )
    files, rows = write_cycle_figures(res, 0, tmp_path)
    by_joint = {r["variable"]: r for r in rows}
    assert list(by_joint) == names
    for joint in ("hip_flexion_r", "ankle_angle_r"):
        assert by_joint[joint]["target_r"] == pytest.approx(1.0, abs=1e-4)
        assert by_joint[joint]["target_nrmse"] == pytest.approx(0.0, abs=2e-3)
        assert by_joint[joint]["target_ndtw"] == pytest.approx(0.0, abs=2e-3)
    knee = ReferenceGait(["knee_angle_r"]).pose(np.linspace(0, 1, 101))[:, 0]
    assert by_joint["knee_angle_r"]["target_r"] == pytest.approx(1.0, abs=1e-4)
    assert by_joint["knee_angle_r"]["target_nrmse"] == pytest.approx(offset / np.ptp(knee), rel=0.02)
    for row in rows:
        assert 0.0 < row["human_r"] < 0.999 and row["human_nrmse"] > 0.01
    written = list(csv.DictReader(files["validation"].open()))
    assert [r["variable"] for r in written] == names


def test_groups_from_app_replace_the_generators_measuring_groups(generator_path):
    """groups_from_app=[mee] measures with this app's metabolic model; the policy's groups stay the
    generator's; a group that would change what the policy sees is refused, naming the allowed."""
    from exoplore.apps.generator import load_checked_generator, simulation_config, validate_eval

    generator = load_checked_generator(generator_path)
    stored = OmegaConf.create(generator.meta["config"])
    cfg = _compose_pws(
        [f"generator={generator_path}", "groups_from_app=[mee]", "mee=umberger2010", "env.num_envs=3"]
    )
    sim = simulation_config(cfg, generator)
    assert sim.mee.name == "umberger2010" and stored.mee.name == "alpha_beta"
    assert sim.env.horizon_s == stored.env.horizon_s and sim.env.num_envs == 3  # the rest as trained
    assert (
        simulation_config(
            _compose_pws([f"generator={generator_path}", "mee=umberger2010"]), generator
        ).mee.name
        == "alpha_beta"
    )  # without it: the generator's own
    bad = _compose_pws([f"generator={generator_path}", "groups_from_app=[env]"])
    refused = r"groups_from_app=\['env'\] is not allowed; allowed: a list of mee, reward"
    with pytest.raises(ValueError, match=refused):
        validate_eval(bad)


def test_cot_units_follow_the_metabolic_model():
    from exoplore.mee.base import cot_unit

    assert cot_unit("umberger2010") == cot_unit("bhargava2004") == "J/kg/m"
    assert cot_unit("alpha_beta") == "alpha_beta units/kg/m"
    assert cot_unit("sum_squared") == "sum_squared units/kg/m"


def test_the_closing_line_of_a_sample_gives_speed_and_cot_with_their_units():
    from exoplore.apps.rollout import closing_line

    row = {
        "valid": True,
        "fell": False,
        "status": "ok",
        "fall_time": float("nan"),
        "commanded_speed": 1.2545,
        "speed": 1.3012,
        "cot_per_kg": 8.9231,
        "step_length": 0.7149,
        "cadence_spm": 109.2,
        "n_cycles": 10,
    }
    assert closing_line(row, "J/kg/m") == (
        "1.30 m/s (commanded 1.25 m/s), CoT 8.92 J/kg/m, step 0.71 m at 109 steps/min, 10 cycles"
    )
    fell = row | {"valid": False, "fell": True, "status": "fell", "fall_time": 2.34}
    assert closing_line(fell, "J/kg/m") == "fell at 2.3 s (commanded 1.25 m/s)"
