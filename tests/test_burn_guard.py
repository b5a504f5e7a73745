"""The burn predictor's truncation estimate as a guard (spinaxis.burn.series, spinaxis.analytic).

The estimate decides whether the closed form of a burn (or of a changing
spin) is returned or refused (:data:`spinaxis.guard.SERIES_LIMIT`).  These
tests check that it cannot be fooled: a NaN is no estimate (infinite, not
zero), no RuntimeWarning escapes the kernels, and every result the closed
form accepts is within its own reported error estimate of the truth model
(``spinaxis.truth`` at rtol 1e-10), over a sweep of the initial spin on a
constant-mass body, the default burn and a body spun up by an axial torque,
with and without its rotor.  The reported estimate is the small-angle one
(``traj.validity``) plus the truncation as a fraction of the same motion
(:mod:`spinaxis.burn.accuracy`, ``docs/theory/burn.md``, eq.
(eq-burn-reported)); refusal is monotone in the spin.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

import spinaxis
from spinaxis import analytic, validity
from spinaxis import burn as adiabatic
from spinaxis.burn.series import Calculus, SeriesItem
from spinaxis.errors import ModelError, ValidityWarning
from spinaxis.scenario import loads_scenario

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
    _out, error = adiabatic.final_state(
        state0, SPIN_BODY, [(0.0, 10.0, (np.nan, 0.0, 1e-3, 0.0, 0.0, 0.0))], check=False
    )
    assert error == np.inf
    _out, error = adiabatic.final_state(state0, SPIN_BODY, [(0.0, 10.0, (0.0, 0.0, 1e-3, 0.0, 0.0, 0.0))], check=False)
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
        # The kernels' raw results (check=False): their own rule would refuse them.
        final, error = adiabatic.final_state(state0, body, schedule, burn=burn, check=False)
        samples, sampled_error = adiabatic.propagate_schedule(state0, body, schedule, t, burn=burn)
        # Refused or finite: a non-finite state comes with a truncation estimate past the limit.
        for states, estimate in ((final, error), (samples, sampled_error)):
            finite = all(np.all(np.isfinite(v)) for v in states)
            assert finite or not float(np.max(estimate)) < analytic.SERIES_LIMIT
        with pytest.raises(ModelError):
            analytic.final_state(state0, body, schedule, burn=burn)
        with pytest.raises(ModelError):
            analytic.propagate_schedule(state0, body, schedule, t, burn=burn)


#: Initial spins of the sweep, rad/s: no spin up to the nominal spin of the default scenario, densest
#: where the gyrostat without a rotor is refused (0.026 rad/s and below, eq. (eq-burn-reach)).
SPINS = (0.0, 1e-9, 1e-6, 1e-4, 1e-3, 0.01, 0.02, 0.025, 0.03, 0.1, 0.3, 1.0, 6.2832)
#: Slack for the reference's own error, as a fraction of the motion: the truth model at rtol 1e-10
#: differs from the closed form by at most 2e-10 of the motion where both are exact (the rates of a
#: symmetric body at constant mass).
REFERENCE = 1e-8
#: Spins that must be accepted: the default burn at 0.1 rad/s (its tail-off series' last term is 1.14
#: times its first, over an interval that reaches 0.54 of its quasi-static scale in a run that reaches
#: all of it), and every case at the nominal spin.
ACCEPTED = {"burn": 0.1}

#: The axial-torque body: a gyrostat spun up by 1e-3 N m with a transverse force.
AXIAL = """[body]
inertia = [10.0, 10.0, 16.0]
rotor_momentum = 1.5
mass = 100.0
[loads]
torque = [0.0, 0.0, 1e-3]
force = [1.25, 0.0, 0.0]
[time]
duration = 10.0
steps = 201
"""
#: The same body without its rotor: at 0.01 rad/s its nutation (0.006 rad/s) turns 0.09 rad in the
#: 10 s run, and the closed form used to be accepted 1.02 times its attitude motion off.
NO_ROTOR = AXIAL.replace("rotor_momentum = 1.5", "rotor_momentum = 0.0")


def _sweep_case(name):
    if name == "constant-mass":  # the seed's closed form (no burn predictor): 10 s of the example
        return dataclasses.replace(spinaxis.example_scenario("constant-mass"), duration=10.0, steps=401)
    if name == "burn":  # the default burn and 10 s of coast
        return dataclasses.replace(spinaxis.default_scenario(), duration=70.0, steps=701)
    return loads_scenario(AXIAL if name == "axial" else NO_ROTOR)


def _with_spin(base, r0):
    return dataclasses.replace(base, initial=dataclasses.replace(base.initial, rates=(0.01, 0.005, r0)))


def _measured(closed, reference):
    """Largest error of rates, attitude and velocity over the run, as fractions of their motion."""
    out = {}
    for name, k in zip(validity.QUANTITIES, (0, 3, 6)):
        got, ref = closed[:, k] + 1j * closed[:, k + 1], reference[:, k] + 1j * reference[:, k + 1]
        out[name] = np.max(np.abs(got - ref)) / np.max(np.abs(ref - ref[0]))
    axial = np.max(np.abs(closed[:, 8] - reference[:, 8])) / np.ptp(reference[:, 8])
    out["velocity"] = max(out["velocity"], axial)
    return out


def _reported(closed):
    """The error the run reports, ``closed.validity``: its small-angle estimate plus its truncation
    (eq. (eq-burn-reported); :func:`test_of_run_reports_the_small_angle_estimate_plus_the_truncation`)."""
    return {name: float(getattr(closed.validity, name)) for name in validity.QUANTITIES}


@pytest.mark.parametrize("name", ["constant-mass", "burn", "axial", "no-rotor"])
def test_every_accepted_spin_is_within_its_own_estimate_and_refusal_is_monotone(name) -> None:
    # The error the closed form reports is its small-angle estimate (traj.validity, a fraction of the
    # motion of each quantity) plus the burn predictor's truncation estimate (traj.meta) as a fraction
    # of the same motion (spinaxis.burn.accuracy): the rates of a symmetric body have no small-angle
    # term, their error in a burn is the truncation.
    base = _sweep_case(name)
    accepted = []
    for r0 in SPINS:
        scenario = _with_spin(base, r0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ValidityWarning)
            try:
                closed = spinaxis.simulate(scenario, model="analytic")
            except ModelError as exc:
                assert "initial.rates[2]" in str(exc)
                accepted.append(False)
                continue
        accepted.append(True)
        reference = spinaxis.simulate(scenario, model="numeric", rtol=1e-10, atol=1e-12)
        measured = _measured(closed.states, reference.states)
        reported = _reported(closed)
        for quantity in validity.QUANTITIES:
            bound = float(reported[quantity])
            assert measured[quantity] <= bound + REFERENCE, (r0, quantity, measured[quantity], bound)
    assert accepted[-1], "the nominal spin must be accepted"
    if name in ACCEPTED:
        assert accepted[SPINS.index(ACCEPTED[name])], f"{name} refused at {ACCEPTED[name]} rad/s"
    first = accepted.index(True)
    assert all(accepted[first:]), f"refused above an accepted spin: {dict(zip(SPINS, accepted))}"


def test_a_diverging_series_on_a_run_short_against_its_nutation_is_refused() -> None:
    # The body without a rotor at 0.01 rad/s for 10 s: one interval, whose series' last term is 10
    # times its first.  Weighted by the interval's reach (then 2 T min |Lambda| = 0.09) that read as
    # 0.87 and was accepted, 1.02 times the attitude's motion and 1e3 times the axial velocity's off
    # the truth model.  The run reaches no more of its quasi-static scale than its one interval (now
    # 2 T min(|Lambda| + |r|) = 0.19), so its estimate is the unweighted ratio (eq. (eq-burn-reach)).
    scenario = _with_spin(loads_scenario(NO_ROTOR), 0.01)
    with pytest.raises(ModelError, match=r"series diverges.*initial\.rates\[2\]"):
        spinaxis.simulate(scenario, model="analytic")
    state0, body, schedule = scenario.initial.as_tuple(), scenario.body.as_tuple(), scenario.schedule().kernel()
    _final, error = adiabatic.final_state(state0, body, schedule, check=False)
    (a, b, load) = schedule[0]
    coef = adiabatic.coefficients(state0[2], body, load, None, a, b)
    assert coef.reach < 0.25 and float(error) == float(coef.error / coef.reach) > 5.0


def test_a_tail_off_piece_is_weighted_by_its_reach_in_a_run_that_reaches_its_scale() -> None:
    # The default burn at 0.1 rad/s: the 57 s burn reaches the whole of its quasi-static scale, the 3 s
    # tail-off 0.54 of it, so the run's estimate is the tail-off's ratio (1.14) times 0.54 (eq.
    # (eq-burn-reach)): accepted, and flagged by its small-angle estimate.
    scenario = _with_spin(_sweep_case("burn"), 0.1)
    state0, body, burn = scenario.initial.as_tuple(), scenario.body.as_tuple(), scenario.burn()
    schedule = scenario.schedule().kernel()
    _final, error = adiabatic.final_state(state0, body, schedule, burn=burn)
    reaches, errors, state = [], [], tuple(np.asarray(x, dtype=float) for x in state0)
    for a, b, load in adiabatic.intervals(schedule, burn)[:2]:  # the burn and the tail-off
        coef = adiabatic.coefficients(state[2], body, load, burn, a, b)
        reaches.append(float(coef.reach))
        errors.append(float(coef.error))
        state = tuple(adiabatic.propagate_interval(coef, state))
    assert reaches[0] == 1.0 and 0.3 < reaches[1] < 0.8
    assert 1.0 < errors[1] / reaches[1] < 1.5  # the tail-off's own ratio: diverging there
    assert float(error) == max(errors) < analytic.SERIES_LIMIT


def test_a_series_cut_to_its_leading_term_at_a_slow_spin_is_refused() -> None:
    # r0 = 1e-9 rad/s on the axial-torque body: round-off cuts the spin's series (phase rate i r) to
    # its leading term; counted as exact, the estimate was the Chebyshev tail of r (0.99999 < 1) and
    # the closed form was accepted with v2 = 1.25e7 m/s.  Its first term left out is 1e13 times the
    # leading one.
    scenario = loads_scenario(AXIAL.replace("[time]", "[initial]\nrates = [0.01, 0.005, 1e-9]\n[time]"))
    with pytest.raises(ModelError, match=r"series diverges.*initial\.rates\[2\]"):
        spinaxis.simulate(scenario, model="analytic")
    state0, body = scenario.initial.as_tuple(), scenario.body.as_tuple()
    _final, error = adiabatic.final_state(state0, body, scenario.schedule().kernel(), check=False)
    assert error > 1e6


def test_a_short_step_cut_to_its_leading_term_still_sizes_its_truncation() -> None:
    # A microsecond inside the default burn at its nominal spin: the series keep their leading term
    # only, and the first term left out, relative to the leading one, is the estimate: small, and not
    # zero.  In units of the interval's quasi-static scale (Coefficients.error, times the reach
    # 2 T (|Lambda| + |r|) = 1e-5) it is below 1e-7; as a fraction of the step's own motion (the run is
    # that one step) it is the ratio itself, 2e-3.
    scenario = spinaxis.default_scenario()
    body, burn, state0 = scenario.body.as_tuple(), scenario.burn(), scenario.initial.as_tuple()
    step = (30.0, 30.0 + 1e-6, (0.0,) * 6)
    _final, error = adiabatic.final_state(state0, body, [step], burn=burn)
    coef = adiabatic.coefficients(state0[2], body, step[2], burn, step[0], step[1])
    assert 1e-12 < float(coef.error) < 1e-7 and 1e-6 < float(coef.reach) < 1e-4
    assert float(error) == float(coef.error / coef.reach)
    assert 1e-4 < float(error) < 1e-2


def test_the_reported_truncation_counts_the_tilt_carried_scale_of_the_velocity() -> None:
    # eq. (eq-burn-reported) on a hand-made run: a tilt of 0.1 rad held for 10 s under a transverse
    # force of 1 N on 100 kg, the axial velocity moving 1e-3 m/s and the transverse one 0.1 m/s.
    t = np.linspace(0.0, 10.0, 11)
    states = np.zeros((12, t.size))
    states[3] = 0.1  # psi, rad
    states[6] = 0.01 * t  # v1, m/s
    states[8] = 1e-4 * t  # v3, m/s
    schedule = [(0.0, 10.0, (0.0, 0.0, 0.0, 1.0, 0.0, 0.0))]
    fractions = adiabatic.truncation_fractions(t, states, 0.01, SPIN_BODY, schedule)
    assert fractions["rates"] == fractions["attitude"] == 0.01
    # v3: 0.01 (1e-3 + 0.1 * 1 N / 100 kg * 10 s) / 1e-3 = 0.11; w carries no axial force: 0.01.
    np.testing.assert_allclose(fractions["velocity"], 0.11, rtol=1e-12)
    assert adiabatic.truncation_fractions(t, states, np.nan, SPIN_BODY, schedule)["velocity"] == np.inf
    assert adiabatic.truncation_fractions(t, states, 0.0, SPIN_BODY, schedule)["velocity"] == 0.0
    small_angle = validity.Validity(rates=0.0, attitude=0.02, velocity=0.5, threshold=validity.THRESHOLD)
    reported = adiabatic.reported_error(small_angle, fractions)
    np.testing.assert_allclose([reported[q] for q in validity.QUANTITIES], [0.01, 0.03, 0.61], rtol=1e-12)


def test_of_run_reports_the_small_angle_estimate_plus_the_truncation() -> None:
    # The default burn at 0.3 rad/s of spin: a truncation of a few per cent, on the run's own samples.
    scenario = _with_spin(spinaxis.default_scenario(), 0.3)
    report: dict = {}
    body, schedule, burn = scenario.body.as_tuple(), scenario.schedule().kernel(), scenario.burn()
    t = scenario.time_grid()
    states = analytic.propagate_schedule(scenario.initial.as_tuple(), body, schedule, t, burn=burn, report=report)
    assert report["truncation"] > 1e-3
    small = validity.of_run(t, states, body, schedule, burn=burn)
    total = validity.of_run(t, states, body, schedule, burn=burn, truncation=report["truncation"])
    parts = adiabatic.truncation_fractions(t, states, report["truncation"], body, schedule, burn=burn)
    expected = adiabatic.reported_error(small, parts)
    for name in validity.QUANTITIES:
        assert float(getattr(total, name)) == pytest.approx(float(expected[name]), rel=1e-14)
        assert float(getattr(total, name)) > float(getattr(small, name))
    assert validity.of_run(t, states, body, schedule, burn=burn, truncation=0.0) == small
