"""Metabolic models against hand computations of their published formulas."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

import exoplore.mee as M
from exoplore.config import GROUP_VALIDATORS, ConfigError

torch.set_num_threads(1)
CONF = Path(__file__).resolve().parents[2] / "conf" / "mee"


@pytest.fixture(scope="module")
def myolegs():
    import myo_sim

    return myo_sim.load_spec("myolegs").compile()


def state(**values) -> dict[str, torch.Tensor]:
    return {k: torch.tensor(v, dtype=torch.float32) for k, v in values.items()}


def test_alpha_beta_equals_hand_sum():
    masses, a = [0.5, 1.2, 0.3], [0.2, 0.5, 0.9]
    table = M.MuscleTable.from_arrays([1000.0] * 3, [0.1] * 3, mass=masses)
    st = state(activation=[a, [0.0, 0.0, 1.0]])
    rate = M.AlphaBetaMEE(table)(st)
    hand = [0.5**1.5 * 0.2 + 1.2**1.5 * 0.5 + 0.3**1.5 * 0.9, 0.3**1.5]
    torch.testing.assert_close(rate, torch.tensor(hand), rtol=1e-6, atol=1e-7)
    rate = M.AlphaBetaMEE(table, alpha=2.0, beta=1.5)(st)
    torch.testing.assert_close(rate[0], torch.tensor(0.25 * 0.2**1.5 + 1.44 * 0.5**1.5 + 0.09 * 0.9**1.5))


def test_sum_squared():
    table = M.MuscleTable.from_arrays([1000.0, 1000.0], [0.1, 0.1], mass=[2.0, 3.0])
    st = state(activation=[[0.5, 0.2]])
    assert M.SumSquaredMEE(table)(st).item() == pytest.approx(0.25 + 0.04)
    assert M.SumSquaredMEE(table, mass_weighted=True)(st).item() == pytest.approx(0.5 + 0.12)


def test_muscle_table_from_myolegs(myolegs):
    table = M.MuscleTable.from_mujoco(myolegs)
    assert table.num_muscles == 80
    i = table.names.index("soleus_r")
    assert table.f_max[i].item() == pytest.approx(5322.19, rel=1e-5)  # docs/method.md sec. 14 example
    assert table.l0[i].item() == pytest.approx(0.044, abs=5e-4)
    # m = rho F L0 / sigma with rho = 1059.7 kg/m^3, sigma = 0.25 MPa
    assert table.mass[i].item() == pytest.approx(1059.7 * 5322.19 * table.l0[i].item() / 0.25e6, rel=1e-5)


def test_force_length_matches_mujoco(myolegs):
    i = mujoco.mj_name2id(myolegs, mujoco.mjtObj.mjOBJ_ACTUATOR, "soleus_r")
    prm, lr, acc0 = myolegs.actuator_gainprm[i][:9], myolegs.actuator_lengthrange[i], myolegs.actuator_acc0[i]
    l_opt, slack = M.muscle_geometry(prm, lr)
    l_norm = np.linspace(0.05, 3.6, 200)
    mj = np.array([-mujoco.mju_muscleGain(x * l_opt + slack, 0.0, lr, acc0, prm) / prm[2] for x in l_norm])
    ours = M.active_force_length(torch.tensor(l_norm), torch.tensor(prm[4]), torch.tensor(prm[5])).numpy()
    np.testing.assert_allclose(ours, mj, atol=1e-9)
    # the same function on numpy input (the physics side's muscle gain uses it so)
    np.testing.assert_allclose(M.active_force_length(l_norm, prm[4], prm[5]), mj, atol=1e-9)


# Two muscles: (0) shortening at l = 0.8 L0; (1) lengthening at l = 1.2 L0.
TWO = dict(
    f_max=[1000.0, 2000.0],
    l0=[0.1, 0.05],
    mass=[0.5, 0.4],
    slow_twitch=[0.5, 0.7],
    vmax=[10.0, 10.0],
    fl_lmin=[0.5, 0.5],
    fl_lmax=[1.6, 1.6],
)
TWO_STATE = dict(
    activation=[[0.6, 0.3]],
    excitation=[[0.6, 0.5]],
    fiber_length=[[0.08, 0.06]],
    fiber_velocity=[[-0.2, 0.1]],
    active_force=[[300.0, 500.0]],
    passive_force=[[0.0, 50.0]],
)


def fl_mujoco(x: float) -> float:
    """Active force-length of the test muscles (lmin 0.5, lmax 1.6) by the MuJoCo formula."""
    a, b = 0.75, 1.3
    if x <= a:
        return 0.5 * ((x - 0.5) / (a - 0.5)) ** 2
    if x <= 1.0:
        return 1 - 0.5 * ((1 - x) / (1 - a)) ** 2
    if x <= b:
        return 1 - 0.5 * ((x - 1) / (b - 1)) ** 2
    return 0.5 * ((1.6 - x) / (1.6 - b)) ** 2


def bhargava_hand(m, r, u, a, ln, v, f_ce, f_max, negative_work=True, floor_total=True):
    """Bhargava et al. 2004 for one muscle, scalar, straight from the paper's equations."""
    us, uf = r * math.sin(math.pi / 2 * u), (1 - r) * (1 - math.cos(math.pi / 2 * u))
    act = m * (40 * us + 133 * uf)
    g = 0.5 if ln <= 0.5 else (ln if ln <= 1 else (3 - 2 * ln if ln <= 1.5 else 0.0))
    maint = m * g * (74 * us + 111 * uf)
    f_iso = a * fl_mujoco(ln) * f_max
    alpha = 0.16 * f_iso + 0.18 * f_ce if v <= 0 else 0.157 * f_ce
    heat = max(act + maint - alpha * v, 1.0 * m)
    work = -f_ce * v if (v <= 0 or negative_work) else 0.0
    return max(heat + work, 0.0) if floor_total else heat + work


def test_bhargava2004_hand_computation():
    table = M.MuscleTable.from_arrays(**TWO)
    rate = M.Bhargava2004MEE(table).per_muscle(state(**TWO_STATE))[0]
    # muscle 0 worked out: u_s = .5 sin(.3 pi) = .404508, u_f = .5 (1 - cos(.3 pi)) = .206107,
    # A = .5 (40 u_s + 133 u_f) = 21.7963, M = .5 * g(.8)=.8 * (74 u_s + 111 u_f) = 21.1246,
    # F_iso = .6 * f_L(.8)=.68 * 1000 = 408, S = (0.16*408 + 0.18*300) * 0.2 = 23.856, W = 300*.2 = 60
    assert rate[0].item() == pytest.approx(21.79631 + 21.12462 + 23.856 + 60.0, rel=1e-5)
    args = (0.4, 0.7, 0.5, 0.3, 1.2, 0.1, 500.0, 2000.0)
    # lengthening muscle: negative work (-50 W) exceeds its heat, so the total floors at 0 ...
    assert rate[1].item() == pytest.approx(bhargava_hand(*args), abs=1e-6) == 0.0
    # ... is negative without the floor, and is the heat alone without negative work
    raw = M.Bhargava2004MEE(table, forbid_negative_total=False).per_muscle(state(**TWO_STATE))[0]
    assert raw[1].item() == pytest.approx(bhargava_hand(*args, floor_total=False), rel=1e-5)
    assert raw[1].item() < 0
    no_neg = M.Bhargava2004MEE(table, include_negative_work=False).per_muscle(state(**TWO_STATE))[0]
    heat = bhargava_hand(*args, negative_work=False)
    assert no_neg[1].item() == pytest.approx(heat, rel=1e-5) == raw[1].item() + 50.0


def test_bhargava2004_minimum_heat_rate():
    table = M.MuscleTable.from_arrays(**TWO)
    rest = state(
        activation=[[0.0, 0.0]],
        excitation=[[0.01, 0.0]],
        fiber_length=[[0.1, 0.05]],
        fiber_velocity=[[0.0, 0.0]],
        active_force=[[0.0, 0.0]],
    )
    torch.testing.assert_close(M.Bhargava2004MEE(table)(rest), torch.tensor([0.5 + 0.4]))  # 1 W/kg floor
    us, uf = 0.5 * math.sin(math.pi / 200), 0.5 * (1 - math.cos(math.pi / 200))
    unclamped = M.Bhargava2004MEE(table, min_heat_rate=0.0)(rest).item()
    assert unclamped == pytest.approx(0.5 * (40 * us + 133 * uf) + 0.5 * 1.0 * (74 * us + 111 * uf), rel=1e-4)


def umberger_hand(m, r, u, a, ln, v, l_opt, f_ce, vmax=10.0):
    """Umberger et al. 2003 / Umberger 2010 for one muscle, scalar, W."""
    big_a = u if u > a else (u + a) / 2
    h0 = 128 * (1 - r) + 25
    f_l = fl_mujoco(ln)
    h_am = 1.5 * big_a**0.6 * (h0 if ln <= 1 else 0.4 * h0 + 0.6 * h0 * f_l)
    vbar = v / l_opt
    a_st, a_ft = 100 / (vmax / 2.5), 153 / vmax
    if vbar <= 0:
        h_sl = 1.5 * big_a**2 * (min(100.0, -a_st * vbar) * r - a_ft * vbar * (1 - r))
    else:
        h_sl = 1.5 * big_a * 0.3 * a_st * vbar
    if ln > 1:
        h_sl *= f_l
    w = -f_ce * v / m if v <= 0 else 0.0
    return m * (max(h_am + h_sl, 1.0) + w)


def test_umberger2010_hand_computation():
    table = M.MuscleTable.from_arrays(**TWO)
    rate = M.Umberger2010MEE(table).per_muscle(state(**TWO_STATE))[0]
    # muscle 0 worked out: A = u = .6; h_AM = 1.5 * .6^.6 * 89 = 98.2590; vbar = -2 L0/s,
    # a_ST = 25, a_FT = 15.3: h_SL = 1.5 * .36 * (50*.5 + 15.3*2*.5) = 21.762; w = 60/.5 = 120 W/kg
    assert rate[0].item() == pytest.approx(0.5 * (1.5 * 0.6**0.6 * 89 + 21.762 + 120.0), rel=1e-5)
    assert rate[1].item() == pytest.approx(umberger_hand(0.4, 0.7, 0.5, 0.3, 1.2, 0.1, 0.05, 500.0), rel=1e-5)
    # fast shortening hits the 100 W/kg cap on the slow-twitch term
    fast = dict(TWO_STATE, fiber_velocity=[[-0.9, -0.9]])
    rate = M.Umberger2010MEE(table).per_muscle(state(**fast))[0]
    hand = umberger_hand(0.4, 0.7, 0.5, 0.3, 1.2, -0.9, 0.05, 500.0)
    assert rate[1].item() == pytest.approx(hand, rel=1e-5)


def test_batched_physiological_models_on_myolegs(myolegs):
    table = M.MuscleTable.from_mujoco(myolegs)
    g = torch.Generator().manual_seed(0)
    n, m = 64, table.num_muscles
    a = torch.rand(n, m, generator=g)
    l0, f_max = (torch.tensor(x, dtype=torch.float32) for x in (table.l0, table.f_max))
    length = l0 * (0.6 + 0.8 * torch.rand(n, m, generator=g))
    st = {
        "activation": a,
        "excitation": a,
        "fiber_length": length,
        "fiber_velocity": 0.2 * (torch.rand(n, m, generator=g) - 0.5),
        "active_force": a * f_max,
    }
    for name in ("bhargava2004", "umberger2010"):
        rate = M.make_metabolic_model(name, table)(st)
        assert rate.shape == (n,) and torch.isfinite(rate).all() and (rate > 0).all()


def test_configs_validate_and_override():
    assert GROUP_VALIDATORS["mee"] is M.validate_mee_config
    for path in sorted(CONF.glob("*.yaml")):
        M.validate_mee_config(OmegaConf.to_container(OmegaConf.load(path)))
    cfg = OmegaConf.merge(
        {"mee": OmegaConf.load(CONF / "alpha_beta.yaml")},
        OmegaConf.from_dotlist(["mee.alpha=2.0", "mee.beta=1.5"]),
    )
    model = M.make_metabolic_model(OmegaConf.to_container(cfg.mee), M.MuscleTable.from_arrays([1.0], [1.0]))
    assert (model.alpha, model.beta) == (2.0, 1.5)


@pytest.mark.parametrize(
    "cfg, message",
    [
        ({"name": "alphabeta"}, r"unknown metabolic model 'alphabeta'; registered: alpha_beta, bhargava2004"),
        ({"name": "alpha_beta", "gamma": 1.0}, r"unknown option 'gamma'.*allowed: alpha, beta"),
        ({"name": "alpha_beta", "alpha": -1.0}, r"mee.alpha=-1.0"),
        ({"name": "umberger2010", "muscles": 3}, r"unknown option 'muscles'"),
    ],
)
def test_config_errors(cfg, message):
    with pytest.raises(ConfigError, match=message):
        M.validate_mee_config(cfg)


def test_missing_state_key_names_it():
    model = M.Bhargava2004MEE(M.MuscleTable.from_arrays([1.0], [1.0]))
    with pytest.raises(KeyError, match="needs muscle state 'excitation'"):
        model(state(activation=[[0.1]]))
