"""Every figure function writes a non-empty PNG and the CSV of what it plots."""

import csv

import numpy as np
import pytest

from exoplore.analysis.figures import (
    plot_activation_heatmap,
    plot_cycle_curves,
    plot_hei_vs_speed,
    plot_pws_curves,
    plot_pws_selection,
    plot_speed_measures,
)
from exoplore.analysis.metrics import compare
from exoplore.analysis.pws import eval_pws_grid
from exoplore.analysis.references import CycleReference, SpeedReference

PHASE = np.linspace(0, 1, 101)


def read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.reader(fh))


def check_files(files):
    assert files["png"].suffix == ".png" and files["png"].stat().st_size > 2000
    assert files["png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert files["csv"].stat().st_size > 0
    return read_csv(files["csv"])


def test_speed_measures(tmp_path):
    rng = np.random.default_rng(1)
    v = rng.uniform(0.6, 1.8, 30)
    cond = {
        "sim": {
            "speed": v,
            "cot_per_kg": 2.0 / v + 1.3 * v,
            "step_length": 0.5 * v**0.5,
            "cadence_hz": v / (0.5 * v**0.5),
        }
    }
    rows = check_files(plot_speed_measures(cond, tmp_path / "speed.png"))
    assert rows[0] == ["series", "variable", "speed", "value"]
    sim_rows = [r for r in rows[1:] if r[0] == "sim"]
    assert len(sim_rows) == 90  # 30 samples x 3 panels
    human = [r for r in rows[1:] if r[0].startswith("human")]
    assert {r[1] for r in human} == {"cot_per_kg", "step_length", "cadence_hz"}
    with pytest.raises(ValueError, match="has no 'cadence_hz'"):
        plot_speed_measures({"x": {"speed": v, "cot_per_kg": v, "step_length": v}}, tmp_path / "bad.png")


def test_cycle_curves_with_reference(tmp_path):
    rng = np.random.default_rng(2)
    sim = {
        "hip_flexion": 0.4 * np.sin(2 * np.pi * PHASE)[None] + 0.02 * rng.normal(size=(10, 101)),
        "knee_flexion": 0.6 * np.sin(np.pi * PHASE)[None] ** 2 + 0.02 * rng.normal(size=(10, 101)),
    }
    ref = CycleReference(
        phase=PHASE * 100,
        mean={"hip_flexion": 0.45 * np.sin(2 * np.pi * PHASE + 0.1)},
        sd={"hip_flexion": np.full(101, 0.05)},
        n_cycles=1,
        source="test",
    )
    files = plot_cycle_curves(sim, tmp_path / "kin.png", reference=ref, scale=180 / np.pi, ylabel="deg")
    rows = check_files(files)
    assert rows[0] == [
        "phase",
        "hip_flexion_sim_mean",
        "hip_flexion_sim_sd",
        "hip_flexion_ref_mean",
        "hip_flexion_ref_sd",
        "knee_flexion_sim_mean",
        "knee_flexion_sim_sd",
    ]
    assert len(rows) == 102
    hip = np.array([float(r[1]) for r in rows[1:]])
    np.testing.assert_allclose(hip, 180 / np.pi * sim["hip_flexion"].mean(axis=0))
    # the metrics the panel title shows are those of the plotted mean curves
    m = compare(sim["hip_flexion"].mean(axis=0), ref.mean["hip_flexion"])
    assert m["r"] > 0.9


def test_activation_heatmap(tmp_path):
    names = ["glmax_r", "vasti_r", "soleus_r", "tibant_r"]
    acts = np.clip(np.stack([np.sin(2 * np.pi * (PHASE + k / 4)) for k in range(4)], axis=1), 0, 1)
    rows = check_files(plot_activation_heatmap(np.stack([acts, acts]), names, tmp_path / "act.png"))
    assert rows[0] == ["phase", *names] and len(rows) == 102
    np.testing.assert_allclose([float(x) for x in rows[51][1:]], acts[50])
    with pytest.raises(ValueError, match="M=3 muscles"):
        plot_activation_heatmap(acts, names[:3], tmp_path / "bad.png")


def test_hei_vs_speed(tmp_path):
    v = np.array([0.56, 0.83, 1.11, 1.39])
    w = v[::-1]  # unsorted input
    conds = {
        name: {
            "speed": w,
            "rms_moment": s * w,
            "mean_assist_power": s * w * (2 - w),
            "mean_resist_power": -s * (w - 1) ** 2,
        }
        for name, s in (("r_HEI", 1.0), ("r_assist", 0.8), ("no r_HEI", 0.6))
    }
    ref = SpeedReference(speed=v, values={"rms_moment": 1.1 * v}, source="human test")
    rows = check_files(plot_hei_vs_speed(conds, tmp_path / "hei.png", reference=ref))
    assert rows[0] == ["condition", "speed", "rms_moment", "mean_assist_power", "mean_resist_power"]
    hei = [r for r in rows[1:] if r[0] == "r_HEI"]
    assert [float(r[1]) for r in hei] == pytest.approx(list(v))  # sorted by speed
    assert len(rows) == 1 + 3 * 4 + 4


def test_pws_figures(tmp_path):
    res = {
        "alpha=1.5": eval_pws_grid(
            lambda L, f: 3.3 + 2 * (L * f - 1.3) ** 2, np.linspace(0.4, 0.9, 6), np.linspace(1.5, 2.5, 6)
        ),
        "alpha=1.0": eval_pws_grid(
            lambda L, f: 3.0 + 2 * (L * f - 1.6) ** 2, np.linspace(0.4, 0.9, 6), np.linspace(1.5, 2.5, 6)
        ),
    }
    rows = check_files(plot_pws_curves(res, tmp_path / "pws_curves.png", cot_unit="alpha_beta units/kg/m"))
    pws_rows = {r[0]: float(r[2]) for r in rows[1:] if r[1] == "pws"}
    assert pws_rows["alpha=1.5"] == pytest.approx(res["alpha=1.5"].pws)
    units = {r[0]: r[4] for r in rows[1:] if r[1] == "cot"}  # the simulated CoT's unit, the human's J/kg/m
    assert (
        units["alpha=1.5"] == "alpha_beta units/kg/m"
        and units[next(k for k in units if "human" in k)] == "J/kg/m"
    )
    pairs = [
        {"alpha": a, "beta": b, "n_runs": 2, "pws_mean": 1.9 - 0.4 * a + 0.02 * b, "pws_sd": 0.03}
        for a in (1.0, 1.5, 2.0)
        for b in (1.0, 2.0)
    ]
    rows = check_files(plot_pws_selection(pairs, tmp_path / "sel.png", selected=(1.5, 1.0)))
    assert rows[0] == ["alpha", "beta", "n_runs", "pws_mean", "pws_sd"] and len(rows) == 7
