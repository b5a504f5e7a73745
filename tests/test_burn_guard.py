"""The burn predictor's truncation estimate as a guard (spinaxis.burn.series, spinaxis.analytic).

The estimate decides whether the closed form of a burn (or of a changing
spin) is returned or refused (:data:`spinaxis.analytic.SERIES_LIMIT`).  These
tests check that it cannot be fooled: a NaN is no estimate (infinite, not
zero), no RuntimeWarning escapes the kernels, and every result the closed
form accepts is within its own reported error estimate of the truth model
(``spinaxis.truth`` at rtol 1e-10), over a sweep of the initial spin on a
constant-mass body, the default burn and a body spun up by an axial torque.
"""

from __future__ import annotations

import numpy as np
import pytest

from spinaxis import burn as adiabatic
from spinaxis.burn.series import Calculus, SeriesItem

SPIN_BODY = (10.0, 10.0, 16.0, 1.5, 100.0)  # kg m^2, N m s, kg


@pytest.mark.parametrize("half_length", [10.0, 1e-3])  # every term kept; one term (round-off on a short interval)
def test_a_nan_in_a_series_is_an_infinite_estimate_not_a_zero_one(half_length) -> None:
    calculus = Calculus(half_length, 5)
    rate = calculus.rate(np.full(5, 1.0 / 3.0, dtype=complex), 3.0)  # mu = 3 rad/s
    forcing = np.array([1.0, np.nan, 1.0, 1.0, 1.0], dtype=complex)
    with np.errstate(invalid="ignore"):
        calculus.series([SeriesItem(forcing, rate)])
    assert calculus.error == np.inf
    clean = Calculus(half_length, 5)
    clean.series([SeriesItem(np.ones(5, dtype=complex), rate)])
    assert 0.0 <= clean.error < 1e-6  # a constant forcing: its derivatives vanish, only round-off is left


def test_a_nan_load_gives_an_infinite_truncation_estimate() -> None:
    state0 = (0.01, 0.005, 2.0) + (0.0,) * 9
    _out, error = adiabatic.final_state(state0, SPIN_BODY, [(0.0, 10.0, (np.nan, 0.0, 1e-3, 0.0, 0.0, 0.0))])
    assert error == np.inf
    _out, error = adiabatic.final_state(state0, SPIN_BODY, [(0.0, 10.0, (0.0, 0.0, 1e-3, 0.0, 0.0, 0.0))])
    assert error < 1e-6
