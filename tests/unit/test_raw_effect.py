"""The surrogate-free exo-effect estimate (exoplore/optimize/raw_effect.py) on data whose effect is known."""

import numpy as np
import pytest

from exoplore.optimize.raw_effect import exo_effect_by_delay, gait_polynomial

EDGES = [0.0, 0.05, 0.1, 0.2]
TRUE_CHANGE = np.array([-10.0, -3.0, 2.0])  # percent at the full gain, per delay bin


def dataset(n: int = 3000, noise: float = 0.02, seed: int = 0) -> dict[str, np.ndarray]:
    """log CoT = a gait bowl (a cubic in the ratios) + log(1 + change_b / 100) * kappa / 21 + noise."""
    rng = np.random.default_rng(seed)
    s, c = rng.uniform(0.2, 1.4, n), rng.uniform(0.7, 1.4, n)
    k, d = rng.uniform(0, 21, n), rng.uniform(0, 0.2, n)
    gait = -3.5 + 0.8 * (s - 1.0) ** 2 + 0.5 * (c - 1.0) ** 2 - 0.3 * s * c + 0.2 * s**3
    slope = np.log1p(TRUE_CHANGE / 100)[np.clip(np.searchsorted(EDGES, d, side="right") - 1, 0, 2)]
    return {
        "stride_ratio": s,
        "cadence_ratio": c,
        "kappa": k,
        "delay": d,
        "cot": np.exp(gait + slope * k / 21 + rng.normal(0, noise, n)),
    }


def test_the_known_change_per_delay_bin_is_recovered_within_its_standard_error():
    rows = exo_effect_by_delay(dataset(), EDGES, kappa_max=21.0)
    assert [r["n"] for r in rows] == pytest.approx([750, 750, 1500], rel=0.1)
    for row, truth in zip(rows, TRUE_CHANGE, strict=True):
        assert abs(row["change_pct"] - truth) < 3 * row["change_se_pct"] + 1e-9, row
        assert 0.05 < row["change_se_pct"] < 1.0  # 2% noise over ~750 samples
    assert rows[0]["residual_sd"] == pytest.approx(0.02, rel=0.1)


def test_without_the_gait_terms_the_gait_bowl_would_leak_into_the_exo_slopes():
    """The gait polynomial is what separates the two: a degree-0 "gait" misfits (larger residual)."""
    full = exo_effect_by_delay(dataset(), EDGES, kappa_max=21.0)
    none = exo_effect_by_delay(dataset(), EDGES, kappa_max=21.0, gait_degree=0)
    assert none[0]["residual_sd"] > 3 * full[0]["residual_sd"]


def test_gait_polynomial_has_every_monomial_up_to_the_degree():
    s, c = np.array([2.0]), np.array([3.0])
    assert sorted(gait_polynomial(s, c, 2)[0]) == sorted([1, 3, 9, 2, 6, 4])


def test_a_bin_without_samples_is_nan_and_bad_inputs_are_refused():
    data = dataset(n=400)
    rows = exo_effect_by_delay(data, [0.0, 0.1, 0.2, 0.5], kappa_max=21.0)
    assert rows[2]["n"] == 0 and np.isnan(rows[2]["change_pct"])
    with pytest.raises(ValueError, match="delay_edges"):
        exo_effect_by_delay(data, [0.1, 0.0], kappa_max=21.0)
    with pytest.raises(ValueError, match="kappa_max"):
        exo_effect_by_delay(data, EDGES, kappa_max=0.0)
    with pytest.raises(ValueError, match="no column"):
        exo_effect_by_delay({"kappa": data["kappa"]}, EDGES, kappa_max=21.0)


def test_optimize_splits_a_cot_change_into_walked_speed_and_metabolic_power(tmp_path):
    """optimize.py's raw_exo_effect with measured speeds: a walker whose assistance only makes it
    walk faster at the same power (speed x 1.1 at the full gain, power unchanged) shows a CoT change
    of 1 / 1.1 - 1 = -9.1%, a speed change of +10% and a power change of 0 in every bin."""
    from exoplore.apps.optimize import raw_exo_effect
    from exoplore.optimize.dataset import CoTDataset, DatasetSpec
    from exoplore.optimize.speed import target_speed

    cols = dataset(noise=0.0)  # its gait and exo inputs; the CoT is replaced below
    measured = target_speed(cols["stride_ratio"], cols["cadence_ratio"]) * 1.1 ** (cols["kappa"] / 21)
    power = np.exp(-3.5 + 0.8 * (cols["stride_ratio"] - 1.0) ** 2)  # depends on the gait only
    cols["cot"], cols["index"] = power / measured, np.arange(power.size)  # CoT = power / speed
    spec = DatasetSpec(n_samples=power.size, bounds={"kappa": [0.0, 21.0], "delay": [0.0, 0.2]})
    data = CoTDataset(("stride_ratio", "cadence_ratio", "kappa", "delay"), cols, spec)
    rows = raw_exo_effect(data, tmp_path, measured)
    for r in rows:
        assert r["change_pct"] == pytest.approx(100 * (1 / 1.1 - 1), abs=0.3)
        assert r["speed_change_pct"] == pytest.approx(10.0, abs=0.3)
        assert r["power_change_pct"] == pytest.approx(0.0, abs=0.3)
    assert (tmp_path / "raw_exo_effect.csv").read_text().splitlines()[0].count("power_change_pct") == 1
