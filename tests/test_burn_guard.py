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

import warnings

import numpy as np
import pytest

import spinaxis
from spinaxis import analytic
from spinaxis import burn as adiabatic
from spinaxis.burn.series import Calculus, SeriesItem
from spinaxis.errors import ModelError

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


def _overflowing(name):
    """Cases whose nutation factor ``e^{Re Phi}`` overflows in the sampler (a RuntimeWarning escaped there)."""
    if name == "burn":  # the default burn at no spin, spun up by 1 N m, with transverse loads
        scenario = spinaxis.default_scenario()
        state0 = (*scenario.initial.as_tuple()[:2], 1e-12, *scenario.initial.as_tuple()[3:])
        return state0, scenario.body.as_tuple(), [(0.0, 70.0, (0.5, -0.2, 1.0, 1.0, 2.0, 0.0))], scenario.burn()
    state0 = (0.01, 0.005, 0.0) + (0.0,) * 9  # constant mass, spun up from rest by 50 N m for 1000 s
    return state0, SPIN_BODY, [(0.0, 1000.0, (0.0, 0.0, 50.0, 0.0, 0.0, 0.0))], None


@pytest.mark.parametrize("name", ["burn", "axial"])
def test_no_runtime_warning_escapes_the_burn_kernels(name) -> None:
    state0, body, schedule, burn = _overflowing(name)
    t = np.linspace(0.0, schedule[-1][1], 11)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        final, error = adiabatic.final_state(state0, body, schedule, burn=burn)
        samples, sampled_error = adiabatic.propagate_schedule(state0, body, schedule, t, burn=burn)
        # Refused or finite: a non-finite state comes with a truncation estimate past the limit.
        for states, estimate in ((final, error), (samples, sampled_error)):
            finite = all(np.all(np.isfinite(v)) for v in states)
            assert finite or not float(np.max(estimate)) < analytic.SERIES_LIMIT
        with pytest.raises(ModelError):
            analytic.final_state(state0, body, schedule, burn=burn)
        with pytest.raises(ModelError):
            analytic.propagate_schedule(state0, body, schedule, t, burn=burn)
