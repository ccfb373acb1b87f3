"""Bad input gives a ValueError that says what and where."""

from __future__ import annotations

import numpy as np
import pytest
from test_expfit_synth import OMEGA, SIGMA, synth

import expfit


def _data():
    return synth(m=4)


@pytest.mark.parametrize("value, match", [(np.nan, r"Y\[2, 10\] is nan"), (np.inf, "inf")])
def test_non_finite_data(value, match):
    t, Y = _data()
    Y[2, 10] = value
    with pytest.raises(ValueError, match=match):
        expfit.fit(t, Y, 3)


def test_non_finite_time():
    t, Y = _data()
    t[5] = np.nan
    with pytest.raises(ValueError, match=r"t\[5\].*finite"):
        expfit.fit(t, Y, 3)


def test_time_not_increasing():
    t, Y = _data()
    t[7] = t[6]
    with pytest.raises(ValueError, match=r"strictly increasing: t\[7\]"):
        expfit.fit(t, Y, 3)


def test_non_uniform_needs_initial():
    t, Y = _data()
    t = t * (1 + 0.1 * np.linspace(0, 1, t.size))  # stretched grid, still increasing
    with pytest.raises(ValueError, match="not uniformly sampled.*initial="):
        expfit.fit(t, Y, 3)
    f = expfit.fit(t, Y, 3, initial=(SIGMA, OMEGA))  # accepted with a start
    assert f.n_pairs == 3


def test_too_few_samples_for_parameters():
    t, Y = synth(m=1, n=12)  # 12 values, 6 + 7 parameters
    with pytest.raises(ValueError, match="fewer samples"):
        expfit.fit(t, Y, 3)


def test_order_too_large_for_record():
    t, Y = synth(m=4, n=10)
    with pytest.raises(ValueError, match="too large for the record"):
        expfit.fit(t, Y, 5)


@pytest.mark.parametrize("row, what", [(0.0, "all zero"), (3.0, "every sample equals 3.0")])
def test_zero_or_constant_channel(row, what):
    t, Y = _data()
    Y[1] = row
    with pytest.raises(ValueError, match=f"channel 1 is constant.*{what}"):
        expfit.fit(t, Y, 3)


@pytest.mark.parametrize(
    "t_shape, y_shape, match",
    [
        ((76, 1), (4, 76), "1-D"),
        ((76,), (4, 75), r"shapes inconsistent.*\(m, 76\)"),
        ((76,), (2, 4, 76), "Y must be 2-D"),
    ],
)
def test_wrong_shapes(t_shape, y_shape, match):
    with pytest.raises(ValueError, match=match):
        expfit.fit(np.arange(np.prod(t_shape)).reshape(t_shape) * 0.02, np.ones(y_shape), 3)


def test_block_lists_must_match():
    t, Y = _data()
    with pytest.raises(ValueError, match="same length"):
        expfit.fit([t, t], [Y], 3)


@pytest.mark.parametrize(
    "groups, match",
    [
        ([(0, 9)], "names channel 9"),
        ([(0, 1), (1, 2)], "also in tie group 0"),
        ([(0, 0)], "twice"),
        ([(2,)], "at least two"),
        ([(0, 1.5)], "not a channel"),
        ("01", "sequence"),
    ],
)
def test_bad_tie_groups(groups, match):
    t, Y = _data()
    with pytest.raises(ValueError, match=match):
        expfit.fit(t, Y, 3, tie_groups=groups)


@pytest.mark.parametrize("n_pairs", [0, -1, 2.5, "three", True, None])
def test_bad_n_pairs(n_pairs):
    t, Y = _data()
    with pytest.raises(ValueError, match="n_pairs"):
        expfit.fit(t, Y, n_pairs)


def test_bad_initial():
    t, Y = _data()
    with pytest.raises(ValueError, match="n_pairs=3 entries"):
        expfit.fit(t, Y, 3, initial=(SIGMA[:2], OMEGA[:2]))
    with pytest.raises(ValueError, match="sigma > 0"):
        expfit.fit(t, Y, 3, initial=(-SIGMA, OMEGA))
    with pytest.raises(ValueError, match="pi/T"):
        expfit.fit(t, Y, 3, initial=(SIGMA, OMEGA * 100))


def test_bad_max_pairs():
    t, Y = _data()
    with pytest.raises(ValueError, match="max_pairs"):
        expfit.fit(t, Y, "auto", max_pairs=0)
