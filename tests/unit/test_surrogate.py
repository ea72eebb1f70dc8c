"""Surrogate MLP, its losses and penalties, fit loop, save/load, and the exact-GP baseline."""

import math
import sys

import numpy as np
import pytest
import torch
from torch import nn

from exoplore.optimize.lhs import DEFAULT_BOUNDS, latin_hypercube
from exoplore.optimize.losses import SURROGATE_LOSSES, gradient_penalty, weight_penalties
from exoplore.optimize.surrogate import (
    FitConfig,
    Surrogate,
    _scheduler,
    fit_surrogate,
    load_surrogate,
    save_surrogate,
    surrogate_loss,
)
from exoplore.optimize.synthetic import SyntheticLandscape
from exoplore.registry import build

torch.set_num_threads(1)
NAMES = list(DEFAULT_BOUNDS)


def tiny_net():
    torch.manual_seed(0)
    return nn.Sequential(nn.Linear(3, 5), nn.Tanh(), nn.Linear(5, 4), nn.GELU(), nn.Linear(4, 1)).double()


def test_gradient_penalty_equals_finite_difference_estimate():
    net = tiny_net()
    x = torch.randn(7, 3, dtype=torch.float64)
    h = 1e-6
    grads = torch.zeros_like(x)
    with torch.no_grad():
        for j in range(3):  # central differences, one input dimension at a time
            e = torch.zeros(3, dtype=torch.float64)
            e[j] = h
            grads[:, j] = (net(x + e) - net(x - e)).squeeze(-1) / (2 * h)
    expected = float(grads.pow(2).sum(1).mean())
    assert gradient_penalty(net, x).item() == pytest.approx(expected, rel=1e-7)


def test_gradient_penalty_trains_the_weights_double_backward():
    """d(penalty)/d(weight) from create_graph=True matches a finite difference in that weight."""
    net = tiny_net()
    x = torch.randn(6, 3, dtype=torch.float64)
    gradient_penalty(net, x).backward()
    w = net[0].weight
    analytic = float(w.grad[1, 2])
    h = 1e-6
    with torch.no_grad():
        w[1, 2] += h
    up = gradient_penalty(net, x).item()
    with torch.no_grad():
        w[1, 2] -= 2 * h
    down = gradient_penalty(net, x).item()
    assert analytic == pytest.approx((up - down) / (2 * h), rel=1e-5)


def test_fit_loss_is_data_plus_weighted_penalties():
    model = Surrogate(["a", "b", "c"], hidden=[8, 8]).double()
    z = torch.randn(10, 3, dtype=torch.float64)
    t = torch.randn(10, dtype=torch.float64)
    cfg = FitConfig(lambda_grad=0.3, lambda_l1=0.02, lambda_l2=0.01)
    total, data = surrogate_loss(model, nn.HuberLoss(), z, t, cfg)
    l1 = sum(m.weight.abs().sum() for m in model.net if isinstance(m, nn.Linear))
    l2 = sum(m.weight.pow(2).sum() for m in model.net if isinstance(m, nn.Linear))
    expected = data + 0.3 * gradient_penalty(model.net, z) + 0.02 * l1 + 0.01 * l2
    assert total.item() == pytest.approx(expected.item(), rel=1e-12)


def test_weight_penalties_by_hand():
    net = nn.Sequential(nn.Linear(2, 2), nn.Tanh(), nn.Linear(2, 1))
    with torch.no_grad():
        net[0].weight.copy_(torch.tensor([[1.0, -2.0], [0.5, 0.0]]))
        net[2].weight.copy_(torch.tensor([[-3.0, 1.0]]))
        net[0].bias.fill_(100.0)  # biases are not penalised
    l1, l2 = weight_penalties(net)
    assert l1.item() == pytest.approx(1 + 2 + 0.5 + 3 + 1)
    assert l2.item() == pytest.approx(1 + 4 + 0.25 + 9 + 1)


@pytest.mark.parametrize(
    ("spec", "r", "expected"),
    [
        ({"name": "huber", "delta": 1.0}, 0.5, 0.125),  # 0.5 r^2
        ({"name": "huber", "delta": 1.0}, 3.0, 2.5),  # delta (|r| - delta/2)
        ("mse", 3.0, 9.0),
        ({"name": "pseudo_huber", "delta": 2.0}, 3.0, 4 * (math.sqrt(1 + 2.25) - 1)),
        ({"name": "cauchy", "scale": 2.0}, 3.0, 2 * math.log(1 + 2.25)),
    ],
)
def test_registered_losses_by_hand(spec, r, expected):
    loss = build(SURROGATE_LOSSES, spec)
    assert float(loss(torch.tensor([r]), torch.tensor([0.0]))) == pytest.approx(expected)


def test_loss_registry_and_bad_parameters():
    assert {"huber", "mse", "pseudo_huber", "cauchy"} <= set(SURROGATE_LOSSES.names())
    with pytest.raises(KeyError, match="unknown surrogate loss 'l1'; registered: cauchy, huber, mse"):
        build(SURROGATE_LOSSES, "l1")
    with pytest.raises(ValueError, match="delta=0 is not allowed"):
        build(SURROGATE_LOSSES, {"name": "huber", "delta": 0})


def test_lr_schedules_run_from_lr_init_to_lr_end():
    for schedule in ("exponential", "cosine"):
        opt = torch.optim.Adam([torch.zeros(1, requires_grad=True)], lr=0.1)
        sched = _scheduler(opt, FitConfig(schedule=schedule), steps=50)
        lrs = []
        for _ in range(50):
            lrs.append(opt.param_groups[0]["lr"])
            opt.step()
            sched.step()
        assert lrs[0] == pytest.approx(0.1) and lrs[-1] == pytest.approx(5e-4, rel=1e-6), schedule
        assert all(a >= b for a, b in zip(lrs, lrs[1:], strict=False)), schedule
    mid = 0.1 * (5e-4 / 0.1) ** (25 / 49)  # exponential is geometric: log-linear in the step
    opt = torch.optim.Adam([torch.zeros(1, requires_grad=True)], lr=0.1)
    sched = _scheduler(opt, FitConfig(schedule="exponential"), steps=50)
    for _ in range(25):
        opt.step()
        sched.step()
    assert opt.param_groups[0]["lr"] == pytest.approx(mid, rel=1e-6)


def smooth_data(n=600, seed=0):
    x = latin_hypercube(DEFAULT_BOUNDS, n, seed)
    cols = {k: x[:, i] for i, k in enumerate(NAMES)}
    return x, SyntheticLandscape(noise=0.01).noisy(cols, np.random.default_rng(seed))


def test_standardisation_lives_in_buffers_and_the_fit_learns():
    x, y = smooth_data()
    res = fit_surrogate(
        x, y, NAMES, hidden=[32, 32], config=FitConfig(epochs=150, val_fraction=0.2, patience=None)
    )
    m = res.model
    assert {"x_mean", "x_std", "y_mean", "y_std"} <= set(m.state_dict())
    # Statistics are those of the training split (80 %), not all data, but close to them.
    np.testing.assert_allclose(m.x_mean.numpy(), x.mean(0), rtol=0.1, atol=0.02)
    assert float(m.y_std) == pytest.approx(y.std(), rel=0.1)
    xt = torch.as_tensor(x[:5], dtype=torch.float32)
    manual = m.net((xt - m.x_mean) / m.x_std).squeeze(-1) * m.y_std + m.y_mean
    torch.testing.assert_close(m(xt), manual)
    assert res.val_rmse < 0.5 * y.std(), "the fit should explain most of the variance"
    assert res.history["val_loss"][-1] < res.history["val_loss"][0]


def test_early_stopping_keeps_the_best_epoch():
    x, y = smooth_data(300)
    rng = np.random.default_rng(1)
    y_noise = rng.standard_normal(len(y))  # pure noise: validation cannot keep improving
    cfg = FitConfig(
        epochs=2000, lambda_grad=0, lambda_l1=0, lambda_l2=0, lr_init=0.01, patience=40, eval_every=5
    )
    res = fit_surrogate(x, y_noise, NAMES, hidden=[64, 64], config=cfg)
    assert res.epochs_run < 2000 and res.epochs_run - res.best_epoch >= 40
    assert res.val_loss == pytest.approx(min(res.history["val_loss"]))


def test_save_load_round_trip_is_atomic(tmp_path):
    x, y = smooth_data(200)
    res = fit_surrogate(x, y, NAMES, hidden=[16, 8], activations="tanh", config=FitConfig(epochs=20))
    path = save_surrogate(res.model, tmp_path / "s.pt", {"val_rmse": res.val_rmse, "note": "test"})
    assert [p.name for p in tmp_path.iterdir()] == ["s.pt"]
    model, meta = load_surrogate(path)
    assert meta == {"val_rmse": res.val_rmse, "note": "test"}
    assert model.hidden == [16, 8] and model.activations == ["tanh", "tanh"]
    np.testing.assert_array_equal(model.predict(x[:20]), res.model.predict(x[:20]))
    torch.save({"x": 1}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="is not a saved surrogate"):
        load_surrogate(tmp_path / "other.pt")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"epochs": 0}, "surrogate.epochs=0"),
        ({"lr_end": 0.5}, r"surrogate.lr_end=0.5.*\(0, lr_init=0.1\]"),
        ({"schedule": "step"}, "surrogate.schedule='step'"),
        ({"lambda_grad": -1}, "surrogate.lambda_grad=-1"),
    ],
)
def test_bad_fit_settings_name_the_key(kwargs, message):
    with pytest.raises(ValueError, match=message):
        FitConfig(**kwargs)


def test_bad_architecture_and_data():
    with pytest.raises(ValueError, match="activations=.*'swish'"):
        Surrogate(NAMES, hidden=[8], activations=["swish"])
    x, y = smooth_data(50)
    y[3] = np.nan
    with pytest.raises(ValueError, match="NaN or inf"):
        fit_surrogate(x, y, NAMES, config=FitConfig(epochs=1))


def test_gp_import_error_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "gpytorch", None)  # makes `import gpytorch` raise ImportError
    from exoplore.optimize.gp import ExactGPSurrogate

    with pytest.raises(ImportError, match=r"pip install exoplore\[gp\]"):
        ExactGPSurrogate(np.zeros((3, 4)), np.zeros(3), NAMES)


def test_exact_gp_fits_and_is_differentiable():
    pytest.importorskip("gpytorch")
    from exoplore.optimize.gp import fit_exact_gp

    x, y = smooth_data(300)
    gp = fit_exact_gp(x, y, NAMES, iters=30)
    xt = latin_hypercube(DEFAULT_BOUNDS, 200, seed=9)
    clean = SyntheticLandscape().clean({k: xt[:, i] for i, k in enumerate(NAMES)})
    assert np.sqrt(np.mean((gp.predict(xt) - clean) ** 2)) < 0.2 * clean.std()
    xg = torch.tensor(xt[:4], dtype=torch.float64, requires_grad=True)
    gp(xg).sum().backward()
    h, e = 1e-5, torch.zeros(4, dtype=torch.float64)
    e[2] = h
    with torch.no_grad():
        fd = (gp(xg[:1] + e) - gp(xg[:1] - e)) / (2 * h)
    assert float(xg.grad[0, 2]) == pytest.approx(float(fd), rel=1e-4, abs=1e-8)


def test_a_log_cot_surrogate_fits_log_cot_and_predicts_cot(tmp_path):
    """target=log_cot: the buffers hold log-CoT statistics, forward is exp of the network's
    output, val_rmse is in CoT units, and the target survives a save/load."""
    x, y = smooth_data(400)
    y = np.exp(0.3 * (y - y.mean()) / y.std()) * 0.03  # a positive, CoT-like target
    res = fit_surrogate(
        x, y, NAMES, hidden=[32, 32], config=FitConfig(epochs=150, val_fraction=0.2), target="log_cot"
    )
    m = res.model
    assert float(m.y_mean) == pytest.approx(np.log(y).mean(), abs=0.05)
    xt = torch.as_tensor(x[:5], dtype=torch.float32)
    manual = (m.net((xt - m.x_mean) / m.x_std).squeeze(-1) * m.y_std + m.y_mean).exp()
    torch.testing.assert_close(m(xt), manual)
    assert res.val_rmse < 0.5 * y.std()  # CoT units: comparable with the data's own spread
    model, _ = load_surrogate(save_surrogate(m, tmp_path / "s.pt"))
    assert model.target == "log_cot"
    np.testing.assert_array_equal(model.predict(x[:20]), m.predict(x[:20]))
    with pytest.raises(ValueError, match="every CoT > 0"):
        fit_surrogate(x, y - 1.0, NAMES, config=FitConfig(epochs=1), target="log_cot")
    with pytest.raises(ValueError, match="surrogate.target='log'"):
        Surrogate(NAMES, target="log")


def test_a_surrogate_saved_before_the_log_target_loads_as_a_cot_surrogate(tmp_path):
    x, y = smooth_data(100)
    res = fit_surrogate(x, y, NAMES, hidden=[8, 8], config=FitConfig(epochs=5))
    path = save_surrogate(res.model, tmp_path / "s.pt")
    payload = torch.load(path, weights_only=True)
    del payload["target"]  # the older format had no such key
    torch.save(payload, path)
    model, _ = load_surrogate(path)
    assert model.target == "cot"
    np.testing.assert_array_equal(model.predict(x[:10]), res.model.predict(x[:10]))
