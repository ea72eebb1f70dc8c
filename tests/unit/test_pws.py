"""evalPWS (Alg. 2), the (alpha, beta) selection of Alg. 1 on a fake multirun, MRR, Benefit and
the human references / CSV loaders."""

import json

import numpy as np
import pytest

from exoplore.analysis.pws import (
    PWSFitError,
    benefit_table,
    eval_pws,
    eval_pws_grid,
    lower_envelope,
    metabolic_reduction_rate,
    read_pws_json,
    select_mee_params,
    write_pws_json,
    write_selection,
)
from exoplore.analysis.references import (
    METABOLIC_REDUCTIONS,
    PWS_HUMAN,
    RALSTON_A,
    RALSTON_B,
    WHITTINGTON_THELEN_2009,
    ReferenceFormatError,
    builtin_speed_reference,
    load_cycle_csv,
    load_speed_csv,
    ralston_cot,
    ralston_from_minimum,
    ralston_minimum,
)

L_GRID = np.linspace(0.40, 0.90, 11)  # contains 0.65
F_GRID = np.linspace(1.50, 2.50, 11)  # contains 2.00


def bowl(L, f):
    """CoT with its minimum 3.3 at L = 0.65 m, f = 2.0 steps/s (v = 1.3 m/s)."""
    return 3.3 + 2.0 * (L * f - 1.3) ** 2 + 4.0 * (L - 0.65) ** 2


def test_argmin_finds_known_minimum():
    res = eval_pws_grid(bowl, L_GRID, F_GRID)
    assert res.pws == pytest.approx(1.3) and res.cot_min == pytest.approx(3.3)
    assert res.step_length == pytest.approx(0.65) and res.step_frequency == pytest.approx(2.0)
    assert res.method == "argmin" and res.n_invalid == 0
    # same through the point-list entry
    L, f = np.meshgrid(L_GRID, F_GRID, indexing="ij")
    assert eval_pws(L, f, bowl(L, f)).pws == res.pws
    # curve: increasing speeds, each point the minimum of its 0.05 m/s bin
    v, c = res.curve_speed, res.curve_cot
    assert np.all(np.diff(v) > 0)
    all_v, all_c = (L * f).ravel(), bowl(L, f).ravel()
    for vi, ci in zip(v, c, strict=True):
        in_bin = np.floor(all_v / 0.05) == np.floor(vi / 0.05)
        assert ci == all_c[in_bin].min()
    assert len(v) == len(np.unique(np.floor(all_v / 0.05)))
    v_all, _ = lower_envelope(all_v, all_c, None)
    assert len(v_all) == all_v.size


def test_failed_rollouts_are_ignored_and_counted():
    L, f = np.meshgrid(L_GRID, F_GRID, indexing="ij")
    cot = bowl(L, f)
    cot[5, 5] = np.nan  # the true minimum fell
    cot[0, 0] = np.inf
    res = eval_pws(L, f, cot)
    assert res.n_invalid == 2 and res.pws != pytest.approx(1.3)
    expected = np.nanargmin(np.where(np.isfinite(cot), cot, np.nan))
    assert res.pws == pytest.approx((L * f).ravel()[expected])
    with pytest.raises(ValueError, match="no finite CoT"):
        eval_pws([0.5], [2.0], [np.nan])
    with pytest.raises(ValueError, match="method"):
        eval_pws([0.5], [2.0], [3.0], method="spline")


def test_smoothed_variants_recover_off_grid_minimum():
    a, b = ralston_from_minimum(1.27, 3.3)
    res = eval_pws_grid(lambda L, f: ralston_cot(L * f, a, b), L_GRID, F_GRID, method="ralston")
    assert res.pws == pytest.approx(1.27, rel=1e-9) and res.cot_min == pytest.approx(3.3, rel=1e-9)
    assert res.fit["a"] == pytest.approx(a) and res.fit["b"] == pytest.approx(b)
    argmin = eval_pws_grid(lambda L, f: ralston_cot(L * f, a, b), L_GRID, F_GRID)
    assert argmin.pws != pytest.approx(1.27, abs=1e-6)  # the grid has no point at 1.27 m/s
    quad = eval_pws_grid(lambda L, f: 3.0 + 2.0 * (L * f - 1.22) ** 2, L_GRID, F_GRID, method="quadratic")
    assert quad.pws == pytest.approx(1.22, rel=1e-9) and quad.cot_min == pytest.approx(3.0, rel=1e-9)
    with pytest.raises(PWSFitError, match="outside the measured speeds"):
        eval_pws_grid(lambda L, f: 5.0 - L * f, L_GRID, F_GRID, method="quadratic")


def test_pws_json_roundtrip_and_errors(tmp_path):
    res = eval_pws_grid(bowl, L_GRID, F_GRID)
    p = write_pws_json(tmp_path / "job", res, meta={"checkpoint": "x.pt"})
    assert p.name == "pws.json"
    doc = read_pws_json(p)
    assert doc["pws"] == pytest.approx(1.3) and doc["n_points"] == 121 and doc["meta"]["checkpoint"] == "x.pt"
    assert [pt["speed"] for pt in doc["curve"]] == pytest.approx(list(res.curve_speed))
    p.write_text(json.dumps({**doc, "pws": -1}))
    with pytest.raises(ValueError, match="pws=-1"):
        read_pws_json(p)
    p.write_text("{")
    with pytest.raises(ValueError, match="not valid JSON"):
        read_pws_json(p)


PAIR_PWS = {
    (1.0, 1.0): 1.55,
    (1.0, 2.0): 1.50,
    (1.5, 1.0): 1.27,
    (1.5, 2.0): 1.20,
    (2.0, 1.0): 0.95,
    (2.0, 2.0): 0.90,
}


def fake_multirun(root):
    """Hydra-like sweep dir: <root>/<n>/.hydra/config.yaml + pws.json, two seeds per pair."""
    job = 0
    for (alpha, beta), pws in PAIR_PWS.items():
        for seed, noise in ((0, -0.02), (1, 0.02)):
            d = root / str(job)
            (d / ".hydra").mkdir(parents=True)
            (d / ".hydra" / "config.yaml").write_text(
                f"seed: {seed}\nmee:\n  name: alpha_beta\n  alpha: {alpha}\n  beta: {beta}\n"
            )
            target = pws + noise  # a 3-point sweep whose minimum is at this speed
            res = eval_pws([0.5, target / 2.0, 0.8], [2.0, 2.0, 2.0], [4.0, 3.0, 4.0])
            write_pws_json(d, res)
            job += 1
    d = root / str(job)  # a job that never wrote its result
    (d / ".hydra").mkdir(parents=True)
    (d / ".hydra" / "config.yaml").write_text("seed: 0\nmee:\n  alpha: 3.0\n  beta: 1.0\n")
    (root / "multirun.yaml").write_text("hydra: {}\n")


def test_mee_selection_picks_pair_closest_to_human_pws(tmp_path):
    fake_multirun(tmp_path / "sweep")
    sel = select_mee_params(tmp_path / "sweep")
    assert (sel.alpha, sel.beta) == (1.5, 1.0)
    assert sel.pws == pytest.approx(1.27) and sel.error == pytest.approx(0.02) and sel.v_real == PWS_HUMAN
    assert len(sel.pairs) == 6 and all(p["n_runs"] == 2 for p in sel.pairs)
    assert {(p["alpha"], p["beta"]): p["pws_mean"] for p in sel.pairs} == pytest.approx(PAIR_PWS)
    assert sel.pairs[0]["pws_sd"] == pytest.approx(0.04 / np.sqrt(2))
    missing = [j for j in sel.jobs if j["status"] != "ok"]
    assert len(missing) == 1 and missing[0]["alpha"] == 3.0 and "missing pws.json" in missing[0]["status"]
    assert [j["job_dir"] for j in sel.jobs][:3] == ["0", "1", "2"] and sel.jobs[-1]["job_dir"] == "12"
    # another target speed picks another pair
    assert (select_mee_params(tmp_path / "sweep", v_real=0.92).alpha) == 2.0
    files = write_selection(sel, tmp_path / "report")
    lines = files["pairs"].read_text().splitlines()
    assert lines[0].startswith("alpha,beta,n_runs,pws_mean,pws_sd,abs_error,selected") and len(lines) == 7
    assert (
        sum(line.endswith("True") for line in lines) == 1
        and "1.5,1.0,2," in [x for x in lines if x.endswith("True")][0]
    )
    assert len(files["jobs"].read_text().splitlines()) == 14
    assert files["png"].stat().st_size > 1000 and files["csv"].stat().st_size > 0


def test_mee_selection_errors(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        select_mee_params(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no Hydra job"):
        select_mee_params(tmp_path / "empty")
    d = tmp_path / "bad" / "0" / ".hydra"
    d.mkdir(parents=True)
    (d / "config.yaml").write_text("mee:\n  name: bhargava\n")
    with pytest.raises(ValueError, match="mee.alpha"):
        select_mee_params(tmp_path / "bad")


def test_metabolic_reduction_rate_and_benefit():
    assert metabolic_reduction_rate(3.46, 4.0) == pytest.approx(0.135)
    np.testing.assert_allclose(metabolic_reduction_rate([4.0, 5.0], 4.0), [0.0, -0.25])
    #          gait A (0.6, 2.0): kappa 0 -> 3.9, 4.1 (mean 4.0); kappa 5 -> 3.8; kappa 10 -> 3.5 (best)
    #          gait B (0.5, 1.8): no kappa = 0 run; gait C (0.7, 2.2): a failed kappa>0 rollout only
    L = [0.6, 0.6, 0.6, 0.6, 0.5, 0.7, 0.7]
    f = [2.0, 2.0, 2.0, 2.0, 1.8, 2.2, 2.2]
    k = [0.0, 0.0, 5.0, 10.0, 5.0, 0.0, 8.0]
    dt = [0.0, 0.1, 0.2, 0.25, 0.1, 0.0, 0.3]
    cot = [3.9, 4.1, 3.8, 3.5, 3.0, 4.4, np.nan]
    rows = {(r["step_length"], r["step_frequency"]): r for r in benefit_table(L, f, k, cot, delay=dt)}
    a = rows[(0.6, 2.0)]
    assert a["cot0"] == pytest.approx(4.0) and a["benefit"] == pytest.approx(0.5)
    assert a["normalized_benefit"] == pytest.approx(0.125)
    assert a["kappa_best"] == 10.0 and a["delay_best"] == 0.25
    assert rows[(0.5, 1.8)]["status"] == "no kappa=0 run" and np.isnan(rows[(0.5, 1.8)]["benefit"])
    assert rows[(0.7, 2.2)]["status"] == "no kappa>0 run"
    with pytest.raises(ValueError, match="same length"):
        benefit_table([0.6], [2.0], [0.0, 1.0], [3.0])


def test_builtin_references():
    v_star, c_min = ralston_minimum()
    assert RALSTON_A == pytest.approx(2.0223, rel=1e-4) and RALSTON_B == pytest.approx(1.3305, rel=1e-4)
    assert 1.2 <= v_star <= 1.4 and c_min == pytest.approx(3.3, abs=0.05)
    # the minimum of the sampled curve agrees with the closed form
    v = np.linspace(0.5, 2.0, 15001)
    assert v[np.argmin(ralston_cot(v))] == pytest.approx(v_star, abs=1e-4)
    a, b = ralston_from_minimum(1.3, 3.3)
    assert ralston_minimum(a, b) == pytest.approx((1.3, 3.3))
    wt = WHITTINGTON_THELEN_2009
    np.testing.assert_allclose(wt["step_length"] * wt["cadence_hz"], wt["speed"], rtol=0.01)
    ref = builtin_speed_reference()
    assert set(ref.values) == {"step_length", "cadence_hz", "cot_per_kg"} and "Whittington" in ref.source
    assert METABOLIC_REDUCTIONS["gems_level"].low == -0.135


def test_cycle_csv_loader(tmp_path):
    phase = np.linspace(0, 100, 101)
    one = tmp_path / "one.csv"
    rows = ["# normative hip and knee", "phase,hip,hip_sd,knee"]
    rows += [f"{p},{np.sin(p / 16):.6f},0.1,{p / 100:.6f}" for p in phase]
    one.write_text("\n".join(rows) + "\n")
    ref = load_cycle_csv(one, required=["hip", "knee"])
    assert ref.n_cycles == 1 and ref.mean["knee"][-1] == pytest.approx(1.0)
    assert ref.sd["hip"] == pytest.approx(np.full(101, 0.1)) and "knee" not in ref.sd
    # two stacked cycles -> mean and sample sd across them
    two = tmp_path / "two.csv"
    two.write_text("knee\n" + "\n".join(["1.0"] * 101 + ["3.0"] * 101) + "\n")
    ref2 = load_cycle_csv(two)
    assert ref2.n_cycles == 2 and ref2.mean["knee"] == pytest.approx(np.full(101, 2.0))
    assert ref2.sd["knee"] == pytest.approx(np.full(101, np.sqrt(2.0)))
    bad = tmp_path / "bad.csv"
    bad.write_text("knee\n" + "\n".join(["1.0"] * 100) + "\n")
    with pytest.raises(ReferenceFormatError, match="100 data rows is not a multiple of 101"):
        load_cycle_csv(bad)
    bad.write_text("knee\n" + "\n".join(["1.0"] * 50 + ["x"] + ["1.0"] * 50) + "\n")
    with pytest.raises(ReferenceFormatError, match=r"line 52, column 'knee': 'x' is not a number"):
        load_cycle_csv(bad)
    with pytest.raises(ReferenceFormatError, match=r"missing columns \['ankle'\]"):
        load_cycle_csv(one, required=["ankle"])
    bad.write_text("knee,hip_sd\n" + "\n".join(["1.0,0.1"] * 101) + "\n")
    with pytest.raises(ReferenceFormatError, match="no matching variable"):
        load_cycle_csv(bad)
    bad.write_text("phase,knee\n" + "\n".join(f"{p * 2},1" for p in phase) + "\n")
    with pytest.raises(ReferenceFormatError, match="phase column"):
        load_cycle_csv(bad)


def test_speed_csv_loader(tmp_path):
    p = tmp_path / "speeds.csv"
    p.write_text("speed,cot,cot_sd\n1.5,3.6,0.2\n0.8,4.1,0.3\n1.2,3.3,0.1\n")
    ref = load_speed_csv(p, required=["cot"])
    np.testing.assert_allclose(ref.speed, [0.8, 1.2, 1.5])
    np.testing.assert_allclose(ref.values["cot"], [4.1, 3.3, 3.6])
    np.testing.assert_allclose(ref.sd["cot"], [0.3, 0.1, 0.2])
    p.write_text("velocity,cot\n1.0,3.0\n")
    with pytest.raises(ReferenceFormatError, match="needs a 'speed' column"):
        load_speed_csv(p)
    p.write_text("speed,cot\n1.0,3.0,9\n")
    with pytest.raises(ReferenceFormatError, match="line 2 has 3 cells"):
        load_speed_csv(p)
    p.write_text("speed,cot\n0.0,3.0\n")
    with pytest.raises(ReferenceFormatError, match="speed must be > 0"):
        load_speed_csv(p)
    with pytest.raises(ReferenceFormatError, match="not found"):
        load_speed_csv(tmp_path / "nope.csv")
