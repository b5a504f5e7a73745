"""The small-angle models' estimate of their own error, against the truth model.

References are independent of the estimate: the nonlinear truth model
(``solve_ivp`` at rtol 1e-10) on seeded random bodies and loads, and on
burns.  The estimate must bound the measured error within the stated
calibration (at most 1.3x over it) and flag every case whose measured error
passes 1 % of its motion.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
from clirun import run_cli

import spinaxis
from spinaxis import analytic, truth, validity
from spinaxis.errors import ModelError, ScenarioError, ValidityWarning
from spinaxis.propulsion import Propulsion

#: The measured error may reach at most this fraction of the estimate (the
#: calibration: 1.43 / 1.5 over 297 random cases).
CALIBRATION = 1.0


def _measured(closed, reference):
    """Measured errors as fractions of the motion (rates, attitude, velocity)."""

    def complex_pair(s, k):
        return s[:, k] + 1j * s[:, k + 1]

    out = []
    for k in (0, 3, 6):
        ref = complex_pair(reference, k)
        out.append(np.max(np.abs(complex_pair(closed, k) - ref)) / np.max(np.abs(ref - ref[0])))
    out[2] = max(out[2], np.max(np.abs(closed[:, 8] - reference[:, 8])) / np.ptp(reference[:, 8]))
    return dict(zip(validity.QUANTITIES, out))


def _random_case(rng):
    d1 = 1000.0
    d2 = d1 * (1 + rng.uniform(-0.05, 0.05))
    d3 = d1 * rng.choice([rng.uniform(0.3, 0.9), rng.uniform(1.1, 1.8)])
    lam = float(rng.choice([0.0, rng.uniform(-200, 200)]))
    r0 = 10 ** rng.uniform(-0.5, 1.0) * rng.choice([1, -1])
    amplitude = 10 ** rng.uniform(-3.5, -0.3) * abs(r0)
    angle = rng.uniform(0, 2 * np.pi)
    psi0, phi0 = 10 ** rng.uniform(-4, -0.7) * rng.standard_normal(2) / 1.4
    torque = 10 ** rng.uniform(-2, 1.5) * rng.standard_normal(2)
    force = np.r_[50 * rng.standard_normal(2), rng.uniform(0, 12000)]
    duration = rng.uniform(20, 80)
    body = (d1, d2, d3, lam, 1200.0)
    state0 = (amplitude * np.cos(angle), amplitude * np.sin(angle), r0, psi0, phi0, 0, 0, 0, 0, 0, 0, 0)
    return state0, body, [(0.0, duration, (*torque, 0.0, *force))], np.linspace(0, duration, 1501)


def test_estimate_bounds_the_error_on_random_constant_mass_cases() -> None:
    rng = np.random.default_rng(20261215)
    flagged_right = 0
    for _ in range(30):
        state0, body, schedule, t = _random_case(rng)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            closed = analytic.propagate_schedule(state0, body, schedule, t)
        reference = truth.propagate_schedule(
            state0, body, schedule, t, rtol=1e-10, atol=1e-12, kinematics="quaternion"
        ).stack()
        estimate = validity.of_run(t, closed, body, schedule)
        measured = _measured(closed.stack(), reference)
        for name in validity.QUANTITIES:
            got = float(getattr(estimate, name))
            assert measured[name] <= CALIBRATION * got + 1e-9, (name, measured[name], got)
            if measured[name] > validity.THRESHOLD:
                assert name in estimate.quantities()
                flagged_right += 1
    assert flagged_right >= 5  # the sample reaches outside the domain too


@pytest.mark.parametrize(
    ("thrust", "duration", "r0"),
    [
        (((0.0, 12000.0), (57.0, 12000.0), (60.0, 0.0)), 60.0, 6.2832),  # the default burn
        (((0.0, 60000.0), (10.0, 60000.0), (11.0, 0.0)), 15.0, 6.2832),  # short, high thrust
        (((0.0, 4000.0), (145.0, 4000.0), (150.0, 0.0)), 150.0, 3.0),  # long, spin rising
    ],
)
def test_estimate_matches_the_error_of_a_burn(thrust, duration, r0) -> None:
    body = (1000.0, 1000.0, 1600.0, 0.0, 1200.0)
    motor = Propulsion(thrust, 285.0, (860.0, 860.0, 1420.0), (1.2, 1.1), 0.05, (0.0, 0.0015), (0.0035, 0.0))
    burn = motor.kernel(body)
    state0 = (0.01, 0.005, r0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    schedule = [(0.0, duration, (0.0,) * 6)]
    t = np.linspace(0, duration, 3001)
    closed = analytic.propagate_schedule(state0, body, schedule, t, burn=burn)
    reference = truth.propagate_schedule(state0, body, schedule, t, burn=burn, rtol=1e-11, atol=1e-13).stack()
    estimate = validity.of_run(t, closed, body, schedule, burn=burn)
    measured = _measured(closed.stack(), reference)
    # The small-angle error is the whole error of attitude and velocity here:
    # the bare estimate equals it within 5 %.
    for name in ("attitude", "velocity"):
        assert float(getattr(estimate, name)) / validity.SAFETY == pytest.approx(measured[name], rel=0.05)
    assert not estimate.quantities()


def _with_initial(rates=None, angles=None, scenario=None):
    scenario = spinaxis.example_scenario("constant-mass") if scenario is None else scenario
    state = scenario.initial
    fields = {}
    if rates is not None:
        fields["rates"] = tuple(rates)
    if angles is not None:
        fields["angles"] = (*angles, 0.0)
    return dataclasses.replace(scenario, initial=dataclasses.replace(state, **fields))


def test_no_spin_is_flagged_naming_the_quantity() -> None:
    scenario = _with_initial(rates=(0.01, 0.005, 0.0))
    with pytest.warns(ValidityWarning, match="attitude error estimate") as caught:
        traj = spinaxis.simulate(scenario, model="analytic")
    assert "attitude" in caught[0].message.quantities
    assert "--model numeric" in str(caught[0].message)
    assert traj.validity.attitude > 0.1 and traj.validity.flagged


def test_the_default_burn_is_valid_and_carries_its_estimate() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error", ValidityWarning)
        traj = spinaxis.simulate(spinaxis.default_scenario(), model="analytic")
    # The bare first-order estimate (the factor is the calibration's): 3.5e-4 of the motion.
    assert 5e-6 < traj.validity.attitude / validity.SAFETY < 5e-4
    assert not traj.validity.quantities()
    assert spinaxis.simulate(spinaxis.default_scenario(), model="numeric").validity is None


def test_a_singular_case_stays_valid_when_the_estimate_says_so() -> None:
    # No spin (the r0 = 0 case of docs/theory/seed-model.md) over a short run with small rates.
    scenario = _with_initial(rates=(1e-4, 0.0, 0.0))
    short = np.linspace(0.0, 0.5, 101)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ValidityWarning)
        traj = spinaxis.simulate(scenario, model="analytic", t=short)
    assert traj.validity.attitude < validity.THRESHOLD


def test_threshold_is_configurable_and_checked() -> None:
    scenario = _with_initial(rates=(0.01, 0.005, 0.0))
    with warnings.catch_warnings():
        warnings.simplefilter("error", ValidityWarning)
        traj = spinaxis.simulate(scenario, model="analytic", validity_threshold=1e3 - 1)
    assert traj.validity.threshold == 1e3 - 1
    with pytest.raises(ModelError, match="validity_threshold"):
        spinaxis.simulate(scenario, validity_threshold=0.0)


@pytest.mark.parametrize("model", ["analytic", "linear"])
def test_a_tilt_beyond_the_limit_is_refused(model) -> None:
    scenario = _with_initial(angles=(1.6, 0.0))
    with pytest.raises(ScenarioError, match=r"initial.psi.*0.5 rad"):
        spinaxis.simulate(scenario, model=model)


def test_cli_warns_in_one_line_and_refuses_a_large_tilt(tmp_path) -> None:
    text = spinaxis.scenario.CONSTANT_MASS_TOML
    (tmp_path / "spin0.toml").write_text(text.replace("[0.01, 0.005, 6.2832]", "[0.01, 0.005, 0.0]"))
    (tmp_path / "tilt.toml").write_text(text.replace("angles = [0.0, 0.0, 0.0]", "angles = [1.6, 0.0, 0.0]"))
    flagged = run_cli("simulate", "spin0.toml", "--out", "a.csv", cwd=tmp_path)
    assert flagged.returncode == 0, flagged.stderr
    warning_lines = [line for line in flagged.stderr.splitlines() if line.startswith("spinaxis: warning:")]
    assert len(warning_lines) == 1 and "--model numeric" in warning_lines[0]
    assert "Traceback" not in flagged.stderr
    refused = run_cli("simulate", "tilt.toml", "--out", "b.csv", cwd=tmp_path)
    assert refused.returncode == 2
    assert refused.stderr.strip().splitlines() == [refused.stderr.strip()]
    assert "initial.psi" in refused.stderr and not (tmp_path / "b.csv").exists()


@pytest.mark.parametrize("spin", [0.0, 0.01])
def test_a_burn_without_spin_is_refused_where_its_series_diverges(spin) -> None:
    # The burning closed form follows the nutation adiabatically: with (almost) no spin its series
    # diverges, and the result would be far off (0.01 rad/s: 3e7 times the attitude's motion).
    scenario = _with_initial(rates=(0.01, 0.005, spin), scenario=spinaxis.default_scenario())
    with pytest.raises(ModelError, match=r"series diverges.*initial\.rates\[2\].*--model numeric"):
        spinaxis.simulate(scenario, model="analytic")


def test_a_burn_with_slow_spin_still_runs_and_is_flagged() -> None:
    # 0.1 rad/s: the series converges (its truncation estimate is about 0.24) and the guard flags.
    scenario = _with_initial(rates=(1e-4, 5e-5, 0.1), scenario=spinaxis.default_scenario())
    with pytest.warns(ValidityWarning):
        traj = spinaxis.simulate(scenario, model="analytic")
    assert traj.meta["truncation"] < analytic.SERIES_LIMIT and traj.validity.flagged


def test_the_numeric_model_names_the_angle_beyond_its_euler_limit() -> None:
    scenario = _with_initial(angles=(1.6, 0.0))
    with pytest.raises(ScenarioError, match="quaternion") as info:
        spinaxis.simulate(scenario, model="numeric")
    assert info.value.field == "initial.angles"
    traj = spinaxis.simulate(scenario, model="numeric", kinematics="quaternion", t=[0.0, 1.0])
    # The same tilt of the spin axis, whichever 3-1-2 angles the quaternion maps back to.
    assert np.cos(traj.psi[0]) * np.cos(traj.phi[0]) == pytest.approx(np.cos(1.6), rel=1e-12)


def test_an_estimate_over_several_cases_is_each_case_own() -> None:
    # Cases of different nutation rates stacked on a trailing axis: each keeps the running
    # mean over its own nutation period, so the batch gives what each case gives alone.
    rng = np.random.default_rng(7)
    t = np.linspace(0.0, 40.0, 1501)
    runs = []
    for d3 in (1300.0, 1600.0, 1900.0):  # nutation about 1.9, 3.8 and 5.7 rad/s at 6.3 rad/s of spin
        state0, _, schedule, _ = _random_case(rng)
        body = (1000.0, 1030.0, d3, 0.0, 1200.0)
        schedule = [(0.0, 40.0, schedule[0][2])]
        state0 = (*state0[:2], 6.3, *state0[3:])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            runs.append((body, schedule, analytic.propagate_schedule(state0, body, schedule, t)))
    alone = [validity.of_run(t, states, body, schedule) for body, schedule, states in runs]
    stacked = [np.stack([states[i] for _, _, states in runs], axis=1) for i in range(12)]
    inertia = [np.array([body[k] for body, _, _ in runs]) for k in range(3)]
    force = [np.array([schedule[0][2][3 + k] for _, schedule, _ in runs]) for k in range(3)]
    together = validity.estimate(t, stacked, inertia, force, 1200.0, lam=0.0)
    for name in validity.QUANTITIES:
        expected = [float(getattr(one, name)) for one in alone]
        np.testing.assert_allclose(getattr(together, name), expected, rtol=1e-12, atol=0.0)


@pytest.mark.parametrize(("end", "spin"), [(1e-300, 1e-12), (1e-300, 1e3), (61e-320, 6.2832), (10.0, 1e-310)])
def test_the_estimate_takes_a_nutation_period_of_more_samples_than_a_float_holds(end, spin) -> None:
    # 2 pi / (nutation rate x sample step) overflows to infinity here; converted to an integer it
    # raised OverflowError.  The whole run is then one averaging window: the transverse rates are
    # held, so the estimate is finite and below the threshold.
    body = (10.0, 10.0, 16.0, 0.0, 100.0)
    t = np.linspace(0.0, end, 11)
    state0 = (0.01, 0.005, spin, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    states = analytic.propagate_schedule(state0, body, [(0.0, end, (0.0,) * 6)], t)
    estimate = validity.of_run(t, states, body, [(0.0, end, (0.0,) * 6)])
    assert np.isfinite(estimate.worst) and not estimate.flagged


def _asymmetric_run():
    body = (10.0, 10.5, 16.0, 1.5, 100.0)
    t = np.linspace(0.0, 10.0, 201)
    schedule = [(0.0, 10.0, (0.1, 0.0, 0.0, 1.0, 0.0, 10.0))]
    state0 = (0.01, 0.005, 2.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    states = [np.array(x) for x in analytic.propagate_schedule(state0, body, schedule, t)]
    return body, t, schedule, state0, states


@pytest.mark.parametrize(("component", "quantity"), [(0, "rates"), (3, "attitude"), (6, "velocity"), (8, "velocity")])
def test_a_nan_in_the_trajectory_is_an_infinite_estimate_not_a_zero_one(component, quantity) -> None:
    # A NaN failed both "motion > 0" and "error > 0" and became a ratio of 0: p NaN at one sample
    # gave rates 0 and the run was not flagged.
    body, t, schedule, _state0, states = _asymmetric_run()
    clean = validity.of_run(t, states, body, schedule)
    assert not clean.flagged and 0.0 < getattr(clean, quantity) < validity.THRESHOLD
    states[component][50] = np.nan
    with np.errstate(invalid="ignore"):
        estimate = validity.of_run(t, states, body, schedule)
    assert getattr(estimate, quantity) == np.inf and estimate.flagged and quantity in estimate.quantities()


@pytest.mark.parametrize(("component", "quantity"), [(0, "rates"), (3, "attitude"), (8, "velocity")])
def test_a_nan_end_state_is_an_infinite_endpoint_bound(component, quantity) -> None:
    body, _t, _schedule, state0, states = _asymmetric_run()
    end = [x[-1] for x in states]
    assert np.isfinite(getattr(validity.endpoint_bound(state0, end, body, 10.0), quantity))
    end[component] = np.nan
    assert getattr(validity.endpoint_bound(state0, end, body, 10.0), quantity) == np.inf
