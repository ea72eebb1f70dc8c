"""Sampling boxes: LHS stratification and seeding, scaling to bounds, grid, bad input."""

import numpy as np
import pytest

from exoplore.optimize.lhs import DEFAULT_BOUNDS, Box, latin_hypercube, sample_box, uniform_grid

BOUNDS = {"stride_ratio": (0.2, 1.4), "kappa": (0.0, 21.0), "offset": (-3.0, -1.0)}


@pytest.mark.parametrize("n", [1, 7, 200])
def test_exactly_one_sample_per_stratum_per_dimension(n):
    x = latin_hypercube(BOUNDS, n, seed=3)
    assert x.shape == (n, 3)
    for j, (lo, hi) in enumerate(BOUNDS.values()):
        strata = np.floor((x[:, j] - lo) / (hi - lo) * n).astype(int)  # which of n equal intervals
        assert sorted(strata) == list(range(n)), f"dimension {j} has strata {sorted(strata)}"


def test_samples_stay_in_bounds_and_fill_them():
    x = latin_hypercube(BOUNDS, 500, seed=0)
    lo, hi = np.array([b[0] for b in BOUNDS.values()]), np.array([b[1] for b in BOUNDS.values()])
    assert np.all(x >= lo) and np.all(x <= hi)
    # With 500 strata the extreme samples sit in the first/last stratum: within one width/500.
    np.testing.assert_array_less(x.min(0) - lo, (hi - lo) / 500)
    np.testing.assert_array_less(hi - x.max(0), (hi - lo) / 500)


def test_same_seed_same_design_different_seed_different():
    a, b, c = (latin_hypercube(DEFAULT_BOUNDS, 64, seed=s) for s in (42, 42, 43))
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_box_unit_round_trip():
    box = Box.from_mapping(BOUNDS)
    u = np.array([[0.0, 0.5, 1.0]])
    np.testing.assert_allclose(box.from_unit(u), [[0.2, 10.5, -1.0]])
    np.testing.assert_allclose(box.to_unit(box.from_unit(u)), u)
    assert box.interval("kappa") == (0.0, 21.0)


@pytest.mark.parametrize(
    ("bounds", "message"),
    [
        ({"kappa": (21.0, 0.0)}, r"bounds\['kappa'\]=\[21.0, 0.0\].*low < high"),
        ({"delay": (0.5, 0.5)}, r"bounds\['delay'\]=\[0.5, 0.5\]"),
        ({"kappa": (0.0, float("inf"))}, r"bounds\['kappa'\].*finite"),
        ({"kappa": (0.0,)}, r"bounds\['kappa'\]=\(0.0,\).*\[low, high\] pair"),
        ({"cot": (0.0, 1.0)}, r"bounds name 'cot' is not allowed"),
        ({}, r"bounds=\{\} is not allowed"),
    ],
)
def test_bad_bounds_name_the_value(bounds, message):
    with pytest.raises(ValueError, match=message):
        latin_hypercube(bounds, 10, seed=0)


@pytest.mark.parametrize("n", [0, -5, 2.5, True])
def test_bad_sample_count_names_the_value(n):
    with pytest.raises(ValueError, match=rf"n_samples={n!r} is not allowed"):
        latin_hypercube(DEFAULT_BOUNDS, n, seed=0)


def test_uniform_grid_has_every_combination_including_the_ends():
    x = uniform_grid({"a": (0, 1), "b": (10, 20)}, [3, 2])
    assert x.shape == (6, 2)
    assert {tuple(r) for r in x} == {(a, b) for a in (0.0, 0.5, 1.0) for b in (10.0, 20.0)}


def test_grid_method_needs_a_power_of_points_per_dim():
    assert sample_box(DEFAULT_BOUNDS, 3**4, method="grid").shape == (81, 4)
    with pytest.raises(ValueError, match=r"n_samples=100 is not allowed for method 'grid'.*e.g. 16, 81, 256"):
        sample_box(DEFAULT_BOUNDS, 100, method="grid")
    with pytest.raises(ValueError, match="points_per_dim=1"):
        uniform_grid(DEFAULT_BOUNDS, 1)


def test_unknown_method_lists_the_registered_ones():
    with pytest.raises(KeyError, match="unknown sampling method 'sobol'; registered: grid, lhs"):
        sample_box(DEFAULT_BOUNDS, 8, method="sobol")
