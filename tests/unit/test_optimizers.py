"""Objective and optimisers: exact optima on analytic landscapes, a fitted surrogate on noisy data
with outliers (Huber vs MSE), the lambda_1 / lambda_2 terms, and the optimize.py pipeline."""

import csv
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from exoplore.optimize.lhs import DEFAULT_BOUNDS, latin_hypercube
from exoplore.optimize.objective import SpeedSweepObjective
from exoplore.optimize.optimizers import OPTIMIZERS, total_variation
from exoplore.optimize.speed import SPEED_PER_RATIO
from exoplore.optimize.surrogate import FitConfig, fit_surrogate
from exoplore.optimize.synthetic import SyntheticLandscape
from exoplore.registry import build

torch.set_num_threads(1)
NAMES = tuple(DEFAULT_BOUNDS)
SPEEDS = np.linspace(0.7, 1.4, 6)
WIDTH = {"kappa": 21.0, "delay": 0.5}


def max_error(result, truth):
    """Largest optimum error per parameter as a fraction of the box width."""
    return {k: float(np.abs(getattr(result, k) - truth[k]).max() / w) for k, w in WIDTH.items()}


@pytest.mark.parametrize(
    ("name", "kwargs"),
    [("slsqp", {"n_starts": 3}), ("trust-constr", {"n_starts": 1}), ("adam", {"n_starts": 32, "steps": 300})],
)
def test_optimisers_find_the_known_optimum_of_the_exact_landscape(name, kwargs):
    land = SyntheticLandscape()
    speeds = SPEEDS[:4] if name == "trust-constr" else SPEEDS
    obj = SpeedSweepObjective(land.module(), speeds, DEFAULT_BOUNDS)
    res = build(OPTIMIZERS, {"name": name, **kwargs})(obj)
    truth = land.optimum(speeds)
    err = max_error(res, truth)
    assert err["kappa"] < 0.01 and err["delay"] < 0.01, err
    np.testing.assert_allclose(res.stride_ratio, truth["stride_ratio"], atol=0.02)
    # The speed constraint holds: stride * cadence * 1.34 / 1.1 = v.
    np.testing.assert_allclose(res.stride_ratio * res.cadence_ratio * SPEED_PER_RATIO, speeds, atol=1e-6)
    assert res.n_feasible >= 1 and res.objective == pytest.approx(float(res.cot.sum()), abs=1e-9)


def test_fixed_gait_optimises_only_kappa_and_delay():
    land = SyntheticLandscape()
    stride = np.full(SPEEDS.size, 1.0)
    cadence = SPEEDS / SPEED_PER_RATIO / stride
    obj = SpeedSweepObjective(
        land.module(), SPEEDS, DEFAULT_BOUNDS, gait="fixed", stride_ratio=stride, cadence_ratio=cadence
    )
    assert obj.lower.shape == (SPEEDS.size, 2)
    res = OPTIMIZERS.get("slsqp")(n_starts=2)(obj)
    assert max(max_error(res, land.optimum(SPEEDS)).values()) < 0.01  # separable: same kappa*, delay*
    np.testing.assert_array_equal(res.stride_ratio, stride)
    with pytest.raises(ValueError, match=r"fixed gait does not reach speeds \[0.7"):
        SpeedSweepObjective(
            land.module(),
            SPEEDS,
            DEFAULT_BOUNDS,
            gait="fixed",
            stride_ratio=stride,
            cadence_ratio=np.ones(SPEEDS.size),
        )


def test_objective_value_by_hand():
    land = SyntheticLandscape()
    obj = SpeedSweepObjective(
        land.module(), [0.8, 1.0, 1.2], DEFAULT_BOUNDS, lambda_1=0.3, lambda_2=0.7, abs_eps=1e-3
    )
    rng = np.random.default_rng(0)
    z = obj.from_unit(torch.as_tensor(rng.random((3, 3)))).numpy()
    cot = land.clean({"stride_ratio": z[:, 0], "cadence_ratio": z[:, 1], "kappa": z[:, 2], "delay": z[:, 3]})
    sabs = lambda a: np.sqrt(a * a + 1e-6) - 1e-3
    k, d = z[:, 2] / 21, z[:, 3] / 0.5
    expected = cot.sum() + 0.3 * sabs(k).sum() + 0.7 * (sabs(np.diff(k)) + sabs(np.diff(d))).sum()
    assert float(obj.value(torch.as_tensor(z))) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("cot_scale", [1.0, 0.5])
def test_lambda_1_shifts_the_gain_by_the_analytic_amount(cot_scale):
    """Per speed (a/s)((k - k*)/21)^2 + lambda_1 k/21 is minimal at k* - lambda_1 * s * 21 / (2a):
    the CoT term in units of ``cot_scale`` s, the lambdas unchanged."""
    land = SyntheticLandscape(kappa_curvature=2.0)
    obj = SpeedSweepObjective(land.module(), SPEEDS, DEFAULT_BOUNDS, lambda_1=0.1, cot_scale=cot_scale)
    res = OPTIMIZERS.get("slsqp")(n_starts=2)(obj)
    expected = land.kappa_star(SPEEDS) - 0.1 * cot_scale * 21 / (2 * 2.0)
    np.testing.assert_allclose(res.kappa, expected, atol=0.02)


@pytest.mark.parametrize("cot_scale", [0.0, -1.0, float("nan")])
def test_a_cot_scale_that_is_not_a_positive_number_is_refused(cot_scale):
    land = SyntheticLandscape()
    with pytest.raises(ValueError, match="cot_scale"):
        SpeedSweepObjective(land.module(), SPEEDS, DEFAULT_BOUNDS, cot_scale=cot_scale)


class TwoWells(nn.Module):
    """Ambiguous valley: three equal wells in kappa (period 7 Nm) and a tilt whose sign flips at
    v = 1.05, so the best well per speed jumps from kappa ~ 17.5 to ~ 3.5 Nm."""

    input_names = NAMES

    def forward(self, x):
        s, c, k, d = x.unbind(-1)
        v = s * c * SPEED_PER_RATIO
        return (
            3
            + 0.03 * torch.cos(2 * math.pi * k / 7)
            + 0.004 * (v - 1.05) * (k - 10.5) / 7
            + 2 * ((d - 0.25) / 0.5) ** 2
            + 0.8 * (torch.log(s) - torch.log(c)) ** 2
        )


def test_lambda_2_removes_speed_to_speed_jumps_on_an_ambiguous_valley():
    speeds = np.linspace(0.6, 1.5, 16)
    tv = {}
    for lam2 in (0.0, 0.05):
        obj = SpeedSweepObjective(TwoWells(), speeds, DEFAULT_BOUNDS, lambda_2=lam2)
        res = OPTIMIZERS.get("slsqp")(n_starts=6)(obj)
        tv[lam2] = total_variation(res.kappa)
    print("TV(kappa) by lambda_2:", tv)
    assert tv[0.0] > 10.0, f"without lambda_2 the optimum should jump between wells (TV {tv[0.0]:.2f} Nm)"
    assert tv[0.05] < 0.1 * tv[0.0], tv


def test_conditions_hold_extra_inputs_fixed():
    land = SyntheticLandscape()

    class WithSeverity(nn.Module):
        input_names = (*NAMES, "severity")

        def forward(self, x):  # severity moves the best gain up by 10 Nm per unit
            cols = {n: x[..., i] for i, n in enumerate(NAMES)}
            cols["kappa"] = cols["kappa"] - 10 * x[..., 4]
            return land.clean(cols)

    obj = SpeedSweepObjective(WithSeverity(), SPEEDS, DEFAULT_BOUNDS, conditions={"severity": 0.3})
    res = OPTIMIZERS.get("slsqp")(n_starts=2)(obj)
    np.testing.assert_allclose(res.kappa, land.kappa_star(SPEEDS) + 3.0, atol=0.1)
    with pytest.raises(ValueError, match=r"missing conditions: \['severity'\]"):
        SpeedSweepObjective(WithSeverity(), SPEEDS, DEFAULT_BOUNDS)


def test_constraint_derivatives_match_autograd():
    obj = SpeedSweepObjective(SyntheticLandscape().module(), SPEEDS[:3], DEFAULT_BOUNDS)
    z = obj.from_unit(torch.rand(3, 3, dtype=torch.float64)) + 0.01
    jac = torch.autograd.functional.jacobian(lambda t: obj.speed_residual(t.reshape(3, 4)), z.reshape(-1))
    np.testing.assert_allclose(obj.speed_residual_jacobian(z.numpy().reshape(-1)), jac.numpy(), rtol=1e-12)
    w = torch.tensor([0.5, -1.0, 2.0], dtype=torch.float64)
    hess = torch.autograd.functional.hessian(
        lambda t: (w * obj.speed_residual(t.reshape(3, 4))).sum(), z.reshape(-1)
    )
    np.testing.assert_allclose(obj.speed_residual_hessian(w.numpy()), hess.numpy(), atol=1e-12)


def test_bad_settings_fail_with_what_is_allowed():
    model = SyntheticLandscape().module()
    with pytest.raises(
        ValueError, match=r"speed=3.0 m/s cannot be reached.*allowed speeds: \[0.171, 2.388\]"
    ):
        SpeedSweepObjective(model, [1.0, 3.0], DEFAULT_BOUNDS)
    with pytest.raises(ValueError, match="gait='walk' is not allowed; allowed: free, fixed"):
        SpeedSweepObjective(model, [1.0], DEFAULT_BOUNDS, gait="walk")
    with pytest.raises(ValueError, match="lambda_2=-1 is not allowed"):
        SpeedSweepObjective(model, [1.0], DEFAULT_BOUNDS, lambda_2=-1)
    with pytest.raises(KeyError, match="unknown optimiser 'lbfgs'; registered: adam, slsqp, trust-constr"):
        build(OPTIMIZERS, "lbfgs")
    with pytest.raises(ValueError, match="n_starts=0 is not allowed"):
        build(OPTIMIZERS, {"name": "slsqp", "n_starts": 0})


def noisy_data_with_outliers(seed=1, n=3000):
    land = SyntheticLandscape(noise=0.03, outlier_fraction=0.03, outlier_scale=5.0)
    x = latin_hypercube(DEFAULT_BOUNDS, n, seed)
    y = land.noisy({k: x[:, i] for i, k in enumerate(NAMES)}, np.random.default_rng(seed + 10))
    return land, x, y


def test_surrogate_recovers_the_optimum_and_huber_beats_mse_on_outliers():
    """Noisy landscape, 3 % one-sided outliers (more at high gain): the Huber surrogate's optimum
    is within 5 % of the box width of the truth, and Huber is closer than MSE on both the
    held-out clean CoT and the optimum."""
    land, x, y = noisy_data_with_outliers()
    xt = latin_hypercube(DEFAULT_BOUNDS, 2000, seed=99)
    clean = land.clean({k: xt[:, i] for i, k in enumerate(NAMES)})
    truth = land.optimum(SPEEDS)
    rmse, err = {}, {}
    for loss in ("huber", "mse"):
        fit = fit_surrogate(
            x,
            y,
            NAMES,
            hidden=[64, 64],
            config=FitConfig(epochs=300, lambda_grad=0.01, loss=loss, patience=None),
        )
        rmse[loss] = float(np.sqrt(np.mean((fit.model.predict(xt) - clean) ** 2)))
        res = OPTIMIZERS.get("slsqp")(n_starts=2)(SpeedSweepObjective(fit.model, SPEEDS, DEFAULT_BOUNDS))
        err[loss] = max_error(res, truth)
    print("held-out clean RMSE:", rmse, "optimum error / box width:", err)
    assert err["huber"]["kappa"] < 0.05 and err["huber"]["delay"] < 0.05, err
    assert rmse["huber"] < 0.9 * rmse["mse"], rmse
    assert max(err["huber"].values()) < max(err["mse"].values()), err


def test_optimize_app_writes_table_figures_and_surrogate(tmp_path):
    """Compose the real conf/optimize.yaml, shrink it, and run the pipeline end to end."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from exoplore.apps.optimize import run_optimize
    from exoplore.optimize.surrogate import load_surrogate

    conf_dir = str(Path(__file__).resolve().parents[2] / "conf")
    landscape = tmp_path / "exo_landscape.csv"  # two measured cells, as report.py writes them
    landscape.write_text(
        "stride_ratio,cadence_ratio,kappa,delay,cot_change_pct_mean,cot_change_pct_se\n"
        "1.0,1.0,10,0.0,-3.0,0.4\n1.0,1.0,10,0.3,4.0,0.4\n"
    )
    with initialize_config_dir(config_dir=conf_dir, version_base="1.3"):
        cfg = compose(
            "optimize",
            overrides=[
                f"check_landscape=[{landscape}]",
                "dataset.path=synthetic",
                "dataset.synthetic.n_samples=1500",
                "surrogate.epochs=40",
                "surrogate.hidden=[32,32]",
                "surrogate.device=cpu",
                "optimizer.n_starts=2",
                "figure.lambda_grads=[0.01]",
                "figure.grid=11",
            ],
        )
    summary = run_optimize(OmegaConf.to_container(cfg, resolve=True), tmp_path)
    for name in (
        "optimum.csv",
        "landscape.png",
        "landscape.csv",
        "optimum_vs_speed.png",
        "optimum_vs_speed.csv",
        "surrogate.pt",
        "summary.json",
        "raw_exo_effect.csv",
        "surrogate_vs_direct.csv",
        "surrogate_vs_direct.png",
    ):
        assert (tmp_path / name).is_file(), name
    assert summary["landscape_check"]["n_cells"] == 2  # both cells lie in the synthetic box
    assert len(summary["raw_exo_effect"]) == 4  # the surrogate-free check, one row per delay bin
    table = np.genfromtxt(tmp_path / "optimum.csv", delimiter=",", names=True)
    assert table.size == 16 and np.all((table["kappa"] >= 0) & (table["kappa"] <= 21))
    np.testing.assert_allclose(table["speed"], np.linspace(0.6, 1.5, 16), atol=1e-6)
    assert summary["n_nan_dropped"] > 0  # the synthetic dataset includes failed rollouts
    assert summary["cot_unit"] == "synthetic landscape units"
    for name in ("optimum.csv", "landscape.csv", "optimum_vs_speed.csv"):  # each names its CoT's unit
        with (tmp_path / name).open(newline="") as fh:
            assert {r["cot_unit"] for r in csv.DictReader(fh)} == {"synthetic landscape units"}, name
    model, meta = load_surrogate(tmp_path / "surrogate.pt")
    assert model.input_names == NAMES and meta["dataset_spec"]["n_samples"] == 1500
    # the baseline: the saved surrogate itself at each optimal gait with the exo off
    x = np.stack([table["stride_ratio"], table["cadence_ratio"], np.zeros(16), np.zeros(16)], axis=1)
    np.testing.assert_allclose(table["cot_unassisted"], model.predict(x), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(
        table["reduction_pct"], 100 * (1 - table["cot"] / table["cot_unassisted"]), atol=1e-3
    )
    with initialize_config_dir(config_dir=conf_dir, version_base="1.3"):
        bad = compose("optimize", overrides=["dataset.path=synthetic", "optimizer.name=newton"])
    with pytest.raises(ValueError, match="optimizer: unknown optimiser 'newton'"):  # before any work
        run_optimize(OmegaConf.to_container(bad, resolve=True), tmp_path / "bad")
