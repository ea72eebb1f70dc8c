"""NRMSE, Pearson R and normalised DTW against hand-computed values and dtw-python."""

import math

import numpy as np
import pytest
from dtw import dtw as dtw_python

from exoplore.analysis.metrics import compare, compare_curves, dtw, ndtw, nrmse, pearson_r


def test_nrmse_and_r_by_hand():
    sim, exp = [1.0, 2.0, 3.0], [1.0, 3.0, 2.0]
    # errors 0, -1, 1 -> RMSE sqrt(2/3); experimental range 2
    assert nrmse(sim, exp) == pytest.approx(math.sqrt(2 / 3) / 2)
    # centred: (-1, 0, 1) . (-1, 1, 0) = 1; norms sqrt(2) each -> 0.5
    assert pearson_r(sim, exp) == pytest.approx(0.5)
    assert pearson_r([1, 2, 3], [6, 4, 2]) == pytest.approx(-1.0)
    assert pearson_r([1, 2, 3], [10, 20, 30]) == pytest.approx(1.0)  # scale-free
    # the range of the *experimental* curve normalises
    assert nrmse([0.0, 0.0], [0.0, 4.0]) == pytest.approx(math.sqrt(8) / 4)
    # batched along the last axis
    out = nrmse(np.array([sim, exp]), np.array([exp, exp]))
    np.testing.assert_allclose(out, [math.sqrt(2 / 3) / 2, 0.0])


def test_dtw_by_hand():
    # cost |x_i - y_j|: rows [0 2], [1 1], [2 0]; D = [[0 2], [1 1], [3 1]]; path (0,0),(1,0),(2,1)
    res = dtw([0.0, 1.0, 2.0], [0.0, 2.0])
    assert res.distance == pytest.approx(1.0)
    assert res.path_length == 3
    np.testing.assert_array_equal(res.path, [[0, 0], [1, 0], [2, 1]])
    assert ndtw([0.0, 1.0, 2.0], [0.0, 2.0]) == pytest.approx(1.0 / (2.0 * 3))
    # a time shift is absorbed by warping (DTW 0) but not by NRMSE
    x, y = [0.0, 0.0, 1.0, 2.0, 3.0], [0.0, 1.0, 2.0, 3.0, 3.0]
    res = dtw(x, y)
    assert res.distance == 0.0 and res.path_length == 6
    assert ndtw(x, y) == 0.0 and nrmse(x, y) == pytest.approx(math.sqrt(3 / 5) / 3)  # errors 0,-1,-1,-1,0
    # equal curves: diagonal path of n cells
    assert dtw([1.0, 5.0, 2.0], [1.0, 5.0, 2.0]).path_length == 3
    # NDTW = distance / (range(exp) * K): sim [0, 1], exp [0, 3]: path (0,0),(1,1), cost 0 + 2
    assert ndtw([0.0, 1.0], [0.0, 3.0]) == pytest.approx(2.0 / (3.0 * 2))


def test_ndtw_matches_dtw_python_on_random_curves():
    rng = np.random.default_rng(0)
    for n, m in [(101, 101), (60, 101), (101, 37), (5, 9)]:
        for _ in range(3):
            x = np.cumsum(rng.normal(size=n))
            y = np.cumsum(rng.normal(size=m))
            ours = dtw(x, y)
            ref = dtw_python(x, y, step_pattern="symmetric1")
            assert ours.distance == pytest.approx(ref.distance, rel=1e-10)
            assert ours.path_length == len(ref.index1)
            np.testing.assert_array_equal(ours.path[:, 0], ref.index1)
            np.testing.assert_array_equal(ours.path[:, 1], ref.index2)
            expected = ref.distance / ((y.max() - y.min()) * len(ref.index1))
            assert ndtw(x, y) == pytest.approx(expected, rel=1e-10)


def test_compare_and_errors():
    phase = np.linspace(0, 2 * np.pi, 101)
    sim, exp = np.sin(phase), 1.1 * np.sin(phase + 0.1)
    row = compare(sim, exp)
    assert set(row) == {"nrmse", "r", "ndtw"} and row["r"] > 0.99 and row["ndtw"] < row["nrmse"]
    rows = compare_curves({"hip": sim, "knee": sim, "only_sim": sim}, {"hip": exp, "knee": exp})
    assert [r["variable"] for r in rows] == ["hip", "knee"]
    with pytest.raises(ValueError, match="constant"):
        nrmse([1.0, 2.0], [3.0, 3.0])
    with pytest.raises(ValueError, match="shape"):
        nrmse([1.0, 2.0], [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="zero variance"):
        pearson_r([1.0, 1.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="finite"):
        ndtw([np.nan, 1.0], [0.0, 1.0])
    with pytest.raises(ValueError, match="no common"):
        compare_curves({"a": sim}, {"b": exp})
