"""A decay rate beyond what the sampling resolves is flagged, refused by 'auto', never silent.

Case: two modes in noisy data whose first sample is off (a trigger artefact),
fitted with three pairs.  The third pair can only fit the first sample: a
pair that decays within one sample.  An unbounded parametrisation sent such
a pair to sigma ~ 1e20 1/s; the bound sigma < pi/T_min keeps it finite and
the flag DECAY_UNRESOLVED marks the fit inadmissible.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_expfit_synth import coefficients, grid, model

import expfit
from expfit import FitFlag, FitResult

T = 0.01
SIG = np.array([1.5, 4.0])
OM = np.array([12.0, 30.0])


@pytest.fixture(scope="module")
def data():
    t = grid(150, T)
    Y = model(t, coefficients(6, 2, 3), SIG, OM)
    rng = np.random.default_rng(1)
    Y = Y + 0.002 * np.std(Y) * rng.normal(size=Y.shape)
    Y[:, 0] += 0.05 * np.std(Y) * rng.normal(size=6)
    return t, Y


def test_spurious_fast_decay_is_flagged_and_inadmissible(data):
    t, Y = data
    f = expfit.fit(t, Y, 3)
    bound = np.pi / T
    assert f.info["sigma_max"] == pytest.approx(bound)
    assert np.all(f.sigma < bound)  # finite, inside the parametrisation
    fast = int(np.argmax(f.sigma))
    assert f.sigma[fast] > 0.5 * bound  # the spurious pair decays by > 80 % per sample
    assert FitFlag.DECAY_UNRESOLVED in f.flags
    assert not f.admissible
    assert any("decays faster than the sampling resolves" in w for w in f.warnings)
    # the two real modes are still there
    real = np.delete(np.arange(3), fast)
    np.testing.assert_allclose(f.omega[real], OM, rtol=1e-3)
    # flags survive JSON
    g = FitResult.from_json(f.to_json())
    assert g.flags == f.flags and not g.admissible


def test_auto_order_refuses_the_spurious_order(data):
    t, Y = data
    f = expfit.fit(t, Y, "auto", max_pairs=4)
    assert f.n_pairs == 2 and f.admissible
    rows = {r["n_pairs"]: r for r in f.order_selection}
    assert not rows[3]["admissible"] and rows[3]["verdict"].startswith("rejected")
    assert "decay_unresolved" in rows[3]["flags"] or any(
        FitFlag(x).disqualifying for x in rows[3]["flags"]
    )


def test_start_beyond_the_decay_bound_is_refused(data):
    t, Y = data
    with pytest.raises(ValueError, match="below the decay bound"):
        expfit.fit(t, Y, 2, initial=(np.array([1.5, 400.0]), OM))
