"""Reward terms against hand computations of the authors' formulas (docs/method.md sec. 7).

Every expected value below is worked out with ``math`` from the formula, independently of the
code under test; composition, the weight curriculum, the conf files (through Hydra) and the
config errors follow.
"""

from __future__ import annotations

import math

import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict

import exoplore.rewards as R
from exoplore.config import GROUP_VALIDATORS, ConfigError, validate
from exoplore.rewards import keys

torch.set_num_threads(1)
DEG = math.pi / 180.0
EXP = math.exp


def make_td(**info: list) -> TensorDict:
    """Step TensorDict from per-key python lists (batch = first dim), float32 like the env writes."""
    tensors = {k: torch.tensor(v, dtype=torch.float32) for k, v in info.items()}
    n = next(iter(tensors.values())).shape[0]
    return TensorDict({"info": TensorDict(tensors, batch_size=[n])}, batch_size=[n])


def close(value: torch.Tensor, expected: list[float], atol: float = 1e-7, rtol: float = 1e-5) -> None:
    """float32 result vs float64 hand values; pass ``atol=0`` where the expected values are tiny."""
    assert value.dtype == torch.float32
    torch.testing.assert_close(
        value.double(), torch.tensor(expected, dtype=torch.float64), atol=atol, rtol=rtol
    )


def falloff(x: float, k: float = 4.0, floor: float = 0.1) -> float:
    """The head factor beyond its threshold: ``floor + (1 - floor) exp(-k x^2)``."""
    return floor + (1.0 - floor) * EXP(-k * x * x)


def head_lin(a_lat: float, a_vert: float, a_fwd: float) -> float:
    """``|head_rel_acc * (2, 0.5, 0.5)| / 30``."""
    return math.sqrt((2.0 * a_lat) ** 2 + (0.5 * a_vert) ** 2 + (0.5 * a_fwd) ** 2) / 30.0


# ------------------------------------------------------------------------------------- vel
def test_velocity_kernel_dead_band_and_lateral():
    # target 1.5 -> dead band 0.15 * 1.5 = 0.225 m/s on |vbar - (target, 0)|
    td = make_td(
        forward_velocity=[1.0, 1.45, 1.3, 1.5, 0.1, 2.0],
        lateral_velocity=[0.0, 0.0, 0.2, 0.3, 0.0, 0.0],
        target_velocity=[1.5, 1.5, 1.5, 1.5, 0.0, 1.5],
    )
    hand = [
        EXP(-10 * 0.5**2),  # 0.5 m/s slow, outside the band: exp(-2.5)
        1.0,  # 0.05 m/s, inside the band
        EXP(-10 * (0.2**2 + 0.2**2)),  # 0.2 and 0.2 are each inside; in quadrature 0.283 is not
        EXP(-10 * 0.3**2),  # lateral only
        EXP(-10 * 0.1**2),  # target 0: no band
        EXP(-10 * 0.5**2),  # too fast counts as too slow
    ]
    close(R.VelocityReward()(td), hand)
    assert hand[0] == pytest.approx(EXP(-2.5))
    close(
        R.VelocityReward(k_vel=40.0)(td),
        [EXP(-40 * 0.25), 1.0, EXP(-40 * 0.08), EXP(-40 * 0.09), EXP(-40 * 0.01), EXP(-40 * 0.25)],
    )
    close(R.VelocityReward(dead_band_frac=0.0)(td)[1:2], [EXP(-10 * 0.05**2)])
    close(R.VelocityReward(dead_band_frac=0.4)(td), [1.0, 1.0, 1.0, 1.0, EXP(-0.1), 1.0])


# ------------------------------------------------------------------------------------ step
def test_step_margin_miss_floor_lateral_and_contact():
    # stride 1.0: forward margin 0.15 m, lateral tolerance 0.01 m
    td = make_td(
        step_error=[
            [0.1, 0.0],
            [0.2, 0.0],
            [4.0, 0.0],
            [0.1, 0.05],
            [-0.1, -0.05],
            [0.1, 0.005],
            [0.0, 0.0],
            [0.0, 0.05],
            [0.25, 0.0],
            [0.2, 0.41],
        ],
        target_stride=[1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 2.0, 1.0],
        contact_mismatch=[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0],
    )
    hand = [
        1.0,  # forward error inside the margin counts 0
        EXP(-2.5 * 0.45**2),  # beyond the margin: counts as max(0.2, 3 x 0.15) = 0.45 (impl)
        EXP(-2.5 * 4.0**2),  # beyond and larger than the floor: counts as itself
        EXP(-2.5 * 0.05**2),  # lateral: the whole error once above 0.01 x stride (impl)
        EXP(-2.5 * 0.05**2),  # signs do not matter
        1.0,  # lateral inside the tolerance
        0.75,  # contact mismatch
        0.75 * EXP(-2.5 * 0.05**2),
        1.0,  # stride 2.0: margin 0.3 > 0.25
        EXP(-2.5 * (0.45**2 + 0.41**2)),  # both errors, in quadrature
    ]
    close(R.StepReward()(td), hand, atol=0.0)
    assert hand[1] == pytest.approx(0.6028, abs=1e-4)  # one missed step still scores ~0.6 at stride 1
    close(R.StepReward(miss_floor=0.5)(td)[1:3], [EXP(-2.5 * 0.2**2), EXP(-2.5 * 16)], atol=0.0)
    close(R.StepReward(margin_frac=0.25)(td)[1:2], [1.0])
    close(R.StepReward(mismatch_factor=0.5)(td)[6:8], [0.5, 0.5 * EXP(-2.5 * 0.05**2)])
    close(R.StepReward(k_step=1.0, lateral_tol_frac=0.0)(td)[3:4], [EXP(-(0.05**2))])


# ------------------------------------------------------------------------------------ head
def test_head_factors_thresholds_and_first_cycle_gate():
    rel = [
        [0.0, 0.0, 0.0],
        [0.15, 0.0, 0.0],
        [0.3, 0.0, 0.0],
        [0.0, 0.0, 1.2],
        [0.0, 0.6, 0.0],
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0],
        [3.0, 4.0, 12.0],
        [3.0, 4.0, 12.0],
        [1e4, 0.0, 0.0],
    ]
    ang = [0.0, 0.0, 0.0, 0.0, 0.0, 20.0, 25.0, -25.0, 0.0, 0.0, 300.0, 300.0, 0.0]
    rot = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.017, -0.5, 0.3, 0.3, 0.0]
    cycle = [1.0] * 11 + [0.0, 1.0]
    td = make_td(head_rel_acc=rel, head_ang_acc=ang, head_angle=rot, cycle_complete=cycle)
    assert head_lin(0.15, 0, 0) == pytest.approx(0.01)
    assert head_lin(3, 4, 12) == pytest.approx(math.sqrt(76) / 30)
    hand = [
        1.0,
        1.0,  # lin = 0.3 / 30 = 0.010 < 0.0105
        falloff(0.02),  # lin = 0.6 / 30 = 0.020
        falloff(0.02),  # forward weight 0.5: 1.2 forward = 0.3 lateral
        1.0,  # vertical weight 0.5: 0.6 -> 0.3 / 30 = 0.010
        1.0,  # ang = 20 / 500 = 0.040 < 0.045
        falloff(0.05),  # ang = 25 / 500
        falloff(0.05),  # by magnitude
        1.0,  # rot 0.017 < 0.018
        falloff(0.5),  # rot by magnitude
        falloff(math.sqrt(76) / 30) * falloff(0.6) * falloff(0.3),  # all three factors multiply
        1.0,  # first gait cycle not complete
        0.1,  # huge acceleration: the factor's floor
    ]
    close(R.HeadReward()(td), hand)
    close(R.HeadReward(lambda_lin=0.03)(td)[2:4], [1.0, 1.0])
    close(R.HeadReward(k_alive=0.0)(td)[12:13], [0.0])
    close(R.HeadReward(k_head=1.0)(td)[9:10], [falloff(0.5, k=1.0)])
    close(R.HeadReward(lin_weights=(1.0, 1.0, 1.0), lin_scale=1.0)(td)[4:5], [falloff(0.6)])


# ------------------------------------------------------------------------------------ sway
def test_sway_linear_excess_beyond_bands():
    # bodies (pelvis, spine, foot), bands 10, 3, 12 degrees
    body = [
        [9 * DEG, -2.9 * DEG, 11 * DEG],
        [0.0, 3.5 * DEG, 0.0],
        [15 * DEG, 5 * DEG, -20 * DEG],
        [0.3, 0.0, 0.0],
        [0.0, 0.0, 2.0 + 12 * DEG],
        [1.0, 1.0, 1.0],
    ]
    ref = [[0.0] * 3, [0.0] * 3, [0.0] * 3, [0.1, 0.0, 0.0], [0.0] * 3, [0.0] * 3]
    td = make_td(body_angle=body, body_angle_ref=ref, cycle_complete=[1.0] * 5 + [0.0])
    hand = [
        1.0,  # inside every band
        EXP(-1.5 * 0.5 * DEG),  # spine 0.5 deg past its band
        EXP(-1.5 * (5 + 2 + 8) * DEG),  # per-body excesses add up
        EXP(-1.5 * (0.2 - 10 * DEG)),  # deviation from the reference, not from zero
        EXP(-1.5 * 2.0),  # linear in the excess: exp(-3), not exp(-6)
        1.0,  # first gait cycle not complete
    ]
    close(R.SwayReward()(td), hand)
    close(R.SwayReward(delta_spine=4.0)(td)[1:2], [1.0])
    close(R.SwayReward(k_sway=3.0)(td)[2:3], [EXP(-3.0 * 15 * DEG)])
    close(
        R.SwayReward(delta_pelvis=0.0, delta_spine=0.0, delta_foot=0.0)(td)[0:1],
        [EXP(-1.5 * (9 + 2.9 + 11) * DEG)],
    )


# ------------------------------------------------------------------------------------- arm
def test_arm_floor_and_cap():
    td = make_td(
        arm_q=[[0.1, -0.1], [0.3, 0.0], [0.05, 0.05], [3.0, 0.0], [0.1, 0.2]],
        arm_q_ref=[[0.1, -0.1], [0.1, 0.1], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]],
    )
    raw = [0.1 + 0.9 * EXP(-10 * s) for s in (0.0, 0.2**2 + 0.1**2, 2 * 0.05**2, 9.0, 0.1**2 + 0.2**2)]
    hand = [min(0.9, r) for r in raw]
    assert hand[0] == 0.9 and hand[2] == 0.9 and raw[2] > 0.9  # the cap binds at small errors
    assert hand[3] == pytest.approx(0.1)  # the floor
    close(R.ArmReward()(td), hand)
    close(R.ArmReward(cap=1.0)(td)[0:3], raw[0:3])
    close(R.ArmReward(floor=0.0)(td)[3:5], [EXP(-90), EXP(-0.5)])  # 0 + (1 - 0) exp(-10 s)
    close(R.ArmReward(k_arm=1.0)(td)[1:4], [0.9, 0.9, 0.1 + 0.9 * EXP(-9.0)])  # capped, capped, s = 9
    # three joints, the sum runs over all of them
    td3 = make_td(arm_q=[[0.1, 0.2, 0.3]], arm_q_ref=[[0.0, 0.0, 0.0]])
    close(R.ArmReward()(td3), [0.1 + 0.9 * EXP(-10 * 0.14)])


# ---------------------------------------------------------------------------------- energy
def test_energy_piecewise_linear_and_floor():
    es = [0.0, 2.0, 3.9, 4.0, 6.0, 8.0, 10.0, 20.0]
    td = make_td(mee_rate=es)
    piecewise = [1 - e / 5 if e < 4 else 0.4 - e / 20 for e in es]
    linear = [1 - 0.2 * e for e in es]
    assert piecewise[3] == pytest.approx(1 - 4 / 5)  # continuous at the break
    close(R.EnergyReward()(td), [max(0.0, r) for r in piecewise])  # default: piecewise, floor 0
    close(R.EnergyReward(curve="piecewise", floor=None)(td), piecewise)
    close(R.EnergyReward(curve="linear")(td), [max(0.0, r) for r in linear])
    close(R.EnergyReward(curve="linear", floor=None)(td), linear)
    close(R.EnergyReward(curve="linear", k_energy=0.1, floor=None)(td)[4:5], [0.4])
    close(R.EnergyReward(floor=0.05)(td)[5:], [0.05, 0.05, 0.05])
    close(R.EnergyReward(energy_break=2.0, k_energy_high=0.1, floor=None)(td)[4:5], [0.6 - 0.1 * 4])
    assert (R.EnergyReward()(make_td(mee_rate=[1e6, 1e30])) == 0).all()


# ------------------------------------------------------------------------------ hei/assist
# kappa 15 Nm -> k = 0.5, 5k = 2.5; kappa 6 -> 5k = 1; kappa 30 -> 5k = 5; kappa 0 / 1e-9: exo off
HEI_TD = dict(
    exo_power=[
        [-2.0, 3.0],
        [1.0, 2.0],
        [-4.0, -1.0],
        [-4.0, -1.0],
        [-1e-3, 0.0],
        [-1e6, -1e6],
        [-0.5, 0.0],
        [-5.0, 5.0],
    ],
    kappa=[15.0, 15.0, 6.0, 0.0, 1e-9, 21.0, 30.0, 0.0],
)
ON = [True, True, True, False, False, True, True, False]


def test_hei_multiplicative_and_additive():
    td = make_td(**HEI_TD)
    mult = [
        (EXP(-2 / 2.5) + 1) / 2,
        1.0,
        (EXP(-4) + EXP(-1)) / 2,
        1.0,
        1.0,
        (EXP(-1e6 / 3.5) + EXP(-1e6 / 3.5)) / 2,
        (EXP(-0.5 / 5) + 1) / 2,
        1.0,
    ]
    add = [
        (max(0.0, 1 - 2 / 2.5) + 1) / 2,
        1.0,
        (max(0.0, 1 - 4) + max(0.0, 1 - 1)) / 2,
        0.0,
        0.0,
        0.0,
        (1 - 0.5 / 5 + 1) / 2,
        0.0,
    ]
    close(R.HEIReward()(td), mult)
    close(R.HEIReward(form="additive")(td), add)
    for r in (R.HEIReward()(td), R.HEIReward(form="additive")(td)):
        assert torch.isfinite(r).all() and (r >= 0).all() and (r <= 1).all()
    # z_scale enters as z_scale * kappa / 30 N m
    close(R.HEIReward(z_scale=10.0)(td)[0:1], [(EXP(-2 / 5) + 1) / 2])
    # the paper's unbounded 1 + (1/kappa) sum min(0, P) would be -1e6 here; both forms stay in [0, 1]
    huge = make_td(exo_power=[[-1e30, -1e30]], kappa=[1.0])
    close(R.HEIReward()(huge), [0.0])
    close(R.HEIReward(form="additive")(huge), [0.0])


def test_assist_exponential_linear_and_none():
    td = make_td(**HEI_TD)
    expo = [
        (0.5 + 0.5 * EXP(3 / 2.5)) / 2,
        (0.5 * EXP(1 / 2.5) + 0.5 * EXP(2 / 2.5)) / 2,
        0.5,
        0.0,
        0.0,
        0.5,
        0.5,
        0.0,
    ]
    lin = [(0 + 3 / 2.5) / 2, (1 / 2.5 + 2 / 2.5) / 2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    close(R.AssistReward(form="exponential")(td), expo)
    close(R.AssistReward()(td), lin)
    close(R.AssistReward(form="exponential", z_scale=1.0)(td)[1:2], [(0.5 * EXP(2.0) + 0.5 * EXP(4.0)) / 2])
    off = ~torch.tensor(ON)
    assert (R.AssistReward(form="exponential")(td)[off] == 0).all()
    close(R.NoReward()(td), [0.0] * 8)


# ------------------------------------------------------------------- gait product, composer
# Three sims: a clean step (every factor 1), a sloppy one, and a missed step in the first cycle.
HAND = dict(
    step_error=[[0.05, 0.005], [0.1, 0.05], [0.5, 0.0]],
    target_stride=[1.2, 1.0, 1.0],
    contact_mismatch=[0.0, 1.0, 0.0],
    forward_velocity=[1.30, 1.0, 1.2],
    lateral_velocity=[0.05, 0.0, 0.0],
    target_velocity=[1.35, 1.5, 1.2],
    head_rel_acc=[[0.1, 0.2, 0.2], [3.0, 4.0, 12.0], [5.0, 5.0, 5.0]],
    head_ang_acc=[10.0, 25.0, 400.0],
    head_angle=[0.01, -0.3, 0.6],
    cycle_complete=[1.0, 1.0, 0.0],
    body_angle=[[0.1, 0.02, 0.15], [15 * DEG, 5 * DEG, -20 * DEG], [0.5, 0.5, 0.5]],
    body_angle_ref=[[0.0] * 3] * 3,
    arm_q=[[0.1, -0.1], [0.3, 0.0], [3.0, 0.0]],
    arm_q_ref=[[0.1, -0.1], [0.1, 0.1], [0.0, 0.0]],
    mee_rate=[2.0, 6.0, 10.0],
    exo_power=[[1.0, 2.0], [-2.0, 3.0], [-4.0, -1.0]],
    kappa=[15.0, 15.0, 0.0],
    foot_pos=[[0.0] * 3] * 3,
    foot_target=[[0.0] * 3] * 3,
)
STEP = [1.0, 0.75 * EXP(-2.5 * 0.05**2), EXP(-2.5 * 0.5**2)]
VEL = [1.0, EXP(-10 * 0.25), 1.0]
HEAD = [1.0, falloff(math.sqrt(76) / 30) * falloff(0.05) * falloff(0.3), 1.0]
SWAY = [1.0, EXP(-1.5 * 15 * DEG), 1.0]
GAIT = [STEP[i] * VEL[i] * HEAD[i] * SWAY[i] for i in range(3)]
ARM = [0.9, 0.1 + 0.9 * EXP(-10 * 0.05), 0.1 + 0.9 * EXP(-90)]
ENERGY = [1 - 2 / 5, 0.4 - 6 / 20, 0.0]
HEI = [1.0, (EXP(-2 / 2.5) + 1) / 2, 1.0]


def test_gait_product_parts_and_options():
    td = make_td(**HAND)
    value, parts = R.GaitReward().forward_with_parts(td)
    close(value, GAIT, atol=0.0)
    assert list(parts) == ["step", "vel", "head", "sway"]
    for name, hand in zip(parts, (STEP, VEL, HEAD, SWAY), strict=True):
        close(parts[name], hand, atol=0.0)
    close(R.GaitReward(parts=["step", "vel"])(td), [STEP[i] * VEL[i] for i in range(3)], atol=0.0)
    # constants are routed to the part that takes them
    close(R.GaitReward(k_vel=40.0)(td)[1:2], [STEP[1] * EXP(-40 * 0.25) * HEAD[1] * SWAY[1]])
    close(R.GaitReward(miss_floor=4.0)(td)[2:3], [EXP(-2.5 * 0.6**2) * VEL[2] * HEAD[2] * SWAY[2]])
    with pytest.raises(ConfigError, match="unknown option 'sigma_vel'.*allowed: parts, .*k_step.*k_vel"):
        R.GaitReward(sigma_vel=1.0)
    with pytest.raises(ConfigError, match="registered: .*arm.*step"):
        R.GaitReward(parts=["step", "stepp"])
    with pytest.raises(ConfigError, match="parts=\\['gait'\\]"):
        R.GaitReward(parts=["gait"])


def reward_cfg(compose, option: str) -> dict:
    """The ``reward`` group as train.py composes it (``reward=<option>``, Hydra defaults applied)."""
    return OmegaConf.to_container(compose([f"reward={option}"]).reward, resolve=True)


@pytest.mark.parametrize(
    "iteration, w_arm, w_energy",
    [
        (0, 0.1, 0.1),
        (2000, 0.1, 0.1),
        (2500, 0.55, 0.225),
        (2750, 0.775, 0.2875),
        (3000, 1.0, 0.35),
        (10000, 1.0, 0.35),
    ],
)
def test_composer_weighted_sum_with_curriculum(compose, iteration, w_arm, w_energy):
    td = make_td(**HAND)
    composer = R.RewardComposer.from_config(reward_cfg(compose, "hei"))
    composer.set_iteration(iteration)
    assert composer.weights == pytest.approx({"gait": 2.0, "arm": w_arm, "energy": w_energy, "hei": 0.1})
    total, parts = composer(td)
    assert total.shape == (3, 1) and total.dtype == torch.float32
    hand = [2.0 * GAIT[i] + w_arm * ARM[i] + w_energy * ENERGY[i] + 0.1 * HEI[i] for i in range(3)]
    close(total[:, 0], hand)
    close(parts["gait"], GAIT, atol=0.0)
    close(parts["gait/step"], STEP, atol=0.0)
    close(parts["gait/head"], HEAD)
    close(parts["gait/sway"], SWAY)
    close(parts["arm"], ARM)
    close(parts["energy"], ENERGY)
    close(parts["hei"], HEI)


def test_weight_ramp():
    ramp = R.WeightRamp(start=0.1, end=1.0, from_iter=2000, to_iter=3000)
    assert [ramp(i) for i in (0, 2000, 2250, 3000, 5000)] == pytest.approx([0.1, 0.1, 0.325, 1.0, 1.0])
    assert R.WeightRamp(start=2.0, end=2.0, from_iter=5, to_iter=5)(5) == 2.0


def extreme_step(n: int, seed: int) -> TensorDict:
    """A contract TensorDict with random and extreme metabolic rates and exo powers."""
    td = keys.synthetic_step(n, num_arm_joints=6, seed=seed)
    g = torch.Generator().manual_seed(seed)
    mee = torch.rand(n, generator=g) * 10.0 ** torch.randint(0, 7, (n,), generator=g)
    power = (torch.rand(n, 2, generator=g) - 0.5) * 2.0 * 10.0 ** torch.randint(0, 7, (n, 2), generator=g)
    gain = torch.rand(n, generator=g) * 21.0
    gain[::4] = 0.0
    mee[:2] = torch.tensor([0.0, 1e6])
    power[:4] = torch.tensor([[-1e6, -1e6], [1e6, -1e6], [0.0, 0.0], [-1e6, 0.0]])
    td["info", "mee_rate"], td["info", "exo_power"], td["info", "kappa"] = mee, power, gain
    return td


@pytest.mark.parametrize("option", ["hei", "assist", "none", "base"])
def test_conf_files_compose_and_step_reward_never_negative(compose, option):
    composer = R.RewardComposer.from_config(reward_cfg(compose, option))
    assert composer.weights["gait"] == 2.0
    for seed in range(3):
        tds = [keys.synthetic_step(64, num_arm_joints=6, seed=seed), extreme_step(64, seed)]
        for td, iteration in zip(tds * 3, (0, 0, 2500, 2500, 5000, 5000), strict=True):
            keys.check_step_td(td, composer.in_keys)
            composer.set_iteration(iteration)
            total, parts = composer(td)
            assert total.shape == (64, 1) and not torch.isnan(total).any()
            # gait, arm (>= its 0.1 floor), energy (floor 0) and the device term are all >= 0
            assert (total >= 0.1 * composer.weights["arm"] - 1e-6).all(), (option, seed, iteration)
            assert (parts["energy"] >= 0).all() and (parts["arm"] >= 0.1 - 1e-6).all()
            if option != "assist":  # 0.5 exp(P / 5k) overflows for unphysical P (see extreme_step)
                assert torch.isfinite(total).all()
    if option in ("hei", "assist", "none"):
        assert set(parts.keys()) >= {"gait", "arm", "energy", "hei", "gait/step", "gait/sway"}


def test_reward_options_share_base_through_hydra_defaults(compose):
    hei, assist, none, base = (reward_cfg(compose, o) for o in ("hei", "assist", "none", "base"))
    for cfg in (hei, assist, none, base):
        assert "defaults" not in cfg and cfg["combine"] == "sum"
        assert cfg["curriculum"] == base["curriculum"]
        assert {k: v for k, v in cfg["terms"].items() if k != "hei"} == base["terms"]
    assert set(base["terms"]) == {"gait", "arm", "energy"}
    assert base["terms"]["energy"]["curve"] == "piecewise" and base["terms"]["gait"]["weight"] == 2.0
    assert hei["terms"]["hei"] == {
        "name": "hei",
        "weight": 0.1,
        "form": "multiplicative",
        "z_scale": 5.0,
    }
    assert assist["terms"]["hei"]["name"] == "assist" and assist["terms"]["hei"]["form"] == "linear"
    assert none["terms"]["hei"] == {"name": "none", "weight": 0.0}
    td = keys.synthetic_step(16, num_arm_joints=6)
    assert (R.RewardComposer.from_config(none)(td)[1]["hei"] == 0).all()
    # an override on top of a composed option keeps the rest
    cfg = compose(["reward=assist", "reward.terms.hei.form=linear"])
    assert cfg.reward.terms.hei.name == "assist" and cfg.reward.terms.hei.form == "linear"


def test_conf_files_validate_at_startup(compose):
    assert GROUP_VALIDATORS["reward"] is R.validate_reward_config
    for option in ("hei", "assist", "none", "base"):
        validate(compose([f"reward={option}"]))
    with pytest.raises(ConfigError, match="unknown reward 'heii'; registered:"):
        validate(compose(["reward.terms.hei.name=heii"]))
    with pytest.raises(ConfigError, match="unknown option 'k_stepp'.*allowed: parts, .*k_step"):
        validate(compose(["+reward.terms.gait.k_stepp=1.0"]))
    with pytest.raises(ConfigError, match="hei.form='mult' is not allowed; allowed: multiplicative, add"):
        validate(compose(["reward.terms.hei.form=mult"]))


# ------------------------------------------------------------------------ plug-ins, errors
def test_composer_product_and_plugins():
    td = make_td(**HAND)
    cfg = {
        "combine": "product",
        "terms": {
            "mine": {"_target_": "tests.plugins.my_reward.MyTerm", "scale": 2.0, "weight": 2.0},
            "vel": {"name": "vel", "weight": 0.5},
        },
    }
    total, parts = R.RewardComposer.from_config(cfg)(td)
    close(parts["mine"], [2.6, 2.0, 2.4])
    close(total[:, 0], [2.6**2, 2.0**2 * VEL[1] ** 0.5, 2.4**2])
    # plug-in by registering: importing the module registered 'test_plugin_speed'
    cfg = {"terms": {"speed": {"name": "test_plugin_speed", "weight": 3.0}}}
    total, _ = R.RewardComposer.from_config(cfg)(td)
    close(total[:, 0], [-3 * 0.05, -3 * 0.5, 0.0])


@pytest.mark.parametrize(
    "cfg, message",
    [
        (
            {"terms": {"g": {"name": "gaitt"}}},
            r"unknown reward 'gaitt'; registered: .*arm, assist.*gait.*hei",
        ),
        (
            {"terms": {"g": {"name": "step", "sigma_step": 1.0}}},
            r"reward.terms.g: unknown option 'sigma_step' for StepReward; "
            r"allowed: k_step, margin_frac, miss_floor",
        ),
        ({"terms": {"g": {"name": "gait", "sigma_vel": 3.162}}}, r"unknown option 'sigma_vel'.*k_vel"),
        ({"terms": {"g": {"name": "head", "lambda_r": 0.018}}}, r"unknown option 'lambda_r'.*lambda_rot"),
        (
            {"terms": {"g": {"_target_": "tests.plugins.my_reward.MyTerm", "scal": 1.0}}},
            r"unknown option 'scal'",
        ),
        ({"terms": {"g": {"_target_": "tests.plugins.nothere.X"}}}, r"cannot be imported"),
        ({"terms": {"g": {"weight": 1.0}}}, r"needs 'name'"),
        ({"terms": {"g": {"name": "step", "weight": float("nan")}}}, r"weight=nan is not allowed"),
        (
            {"terms": {"g": "step"}, "curriculum": {"arm": {"start": 0.1, "from_iter": 0, "to_iter": 1}}},
            r"curriculum.arm is not a term",
        ),
        (
            {"terms": {"g": "step"}, "curriculum": {"g": {"start": 0.1, "from_iter": 5, "to_iter": 1}}},
            r"from_iter=5, to_iter=1",
        ),
        (
            {"terms": {"g": "step"}, "curriculum": {"g": {"start": 0.1, "from": 0, "to_iter": 1}}},
            r"curriculum.g: unknown option 'from'",
        ),
        ({"terms": {"g": "step"}, "combine": "max"}, r"combine='max'"),
        ({"terms": {"g": "step"}, "scale": 2}, r"reward: unknown option 'scale'"),
        (
            {"terms": {"g": {"name": "step", "k_step": -1.0}}},
            r"reward.step.k_step=-1.0 is not allowed; allowed",
        ),
        ({"terms": {"g": {"name": "gait", "k_vel": -10.0}}}, r"reward.vel.k_vel=-10.0 is not allowed"),
        ({"terms": {"g": {"name": "head", "k_head": 0.0}}}, r"reward.head.k_head=0.0 is not allowed"),
        ({"terms": {"g": {"name": "sway", "k_sway": -1.5}}}, r"reward.sway.k_sway=-1.5 is not allowed"),
        ({"terms": {"g": {"name": "arm", "k_arm": -10.0}}}, r"reward.arm.k_arm=-10.0 is not allowed"),
        ({"terms": {"g": {"name": "energy", "k_energy": -0.2}}}, r"k_energy=-0.2.*allowed: >= 0"),
        ({"terms": {"g": {"name": "hei", "z_scale": -5.0}}}, r"reward.hei.z_scale=-5.0 is not allowed"),
        ({"terms": {"g": {"name": "assist", "kappa_eps": 0.0}}}, r"reward.assist.kappa_eps=0.0"),
        (
            {"terms": {"g": {"name": "hei", "form": "mult"}}},
            r"reward.hei.form='mult' is not allowed; allowed: multiplicative, additive",
        ),
        (
            {"terms": {"g": {"name": "assist", "form": "additive"}}},
            r"reward.assist.form='additive' is not allowed; allowed: linear, exponential",
        ),
        (
            {"terms": {"g": {"name": "energy", "curve": "cubic"}}},
            r"curve='cubic' is not allowed; allowed: lin",
        ),
        ({"terms": {"g": {"name": "step", "mismatch_factor": 1.5}}}, r"mismatch_factor=1.5"),
        ({"terms": {"g": {"name": "vel", "dead_band_frac": -0.1}}}, r"dead_band_frac=-0.1"),
        ({"terms": {"g": {"name": "arm", "floor": 0.95}}}, r"floor=0.95, cap=0.9 are not allowed"),
        ({"terms": {"g": {"name": "sway", "delta_spine": -3.0}}}, r"sway deltas .* are not allowed"),
        ({"terms": {"g": {"name": "head", "lin_weights": [2.0, 0.5]}}}, r"lin_weights=\[2.0, 0.5\]"),
    ],
)
def test_config_errors_name_the_problem(cfg, message):
    with pytest.raises(ConfigError, match=message):
        R.RewardComposer.from_config(cfg)


def test_key_contract_check():
    td = keys.synthetic_step(4)
    keys.check_step_td(td)
    del td["info", "kappa"]
    td["info", "mee_rate"] = torch.zeros(4, 2)
    td["info", "head_angle"] = torch.zeros(4, dtype=torch.float64)
    with pytest.raises(
        KeyError,
        match=r"head_angle'\): dtype torch.float64, expected torch.float32.*"
        r"mee_rate'\): shape \[4, 2\], expected \[N\].*kappa'\): missing",
    ):
        keys.check_step_td(td)
    with pytest.raises(KeyError, match=r"\('info', 'nope'\): not a documented key"):
        keys.check_step_td(td, [("info", "nope")])
    with pytest.raises(KeyError, match="kappa.*contract: exoplore/rewards/keys.py"):
        R.HEIReward()(td)
