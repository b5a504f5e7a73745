"""The one rule of the closed-form entry points (spinaxis.guard), at each of them.

The default burn at an initial spin of 1e-3 rad/s is far outside the burning
closed form's domain: its adiabatic series diverges (truncation estimate 125
times the leading term) and the final attitude it returns is 1.1e9 rad
against -0.28 rad of the truth model.  Every entry point must refuse it
naming ``initial.rates[2]``; the default scenario itself (truncation 4e-5)
must be accepted without a warning and
agree with the trajectory's final sample; ``check=False`` must skip the rule.
"""

from __future__ import annotations

import dataclasses
import warnings

import casadi as ca
import numpy as np
import pytest

import spinaxis
from spinaxis import analytic, guard, truth
from spinaxis import burn as adiabatic
from spinaxis import montecarlo as mc
from spinaxis.errors import ModelError, ScenarioError, ValidityWarning
from spinaxis.montecarlo import batch, screen
from spinaxis.scenario import DEFAULT_SCENARIO_TOML, loads_scenario

DEFAULT = spinaxis.default_scenario()
BODY = DEFAULT.body.as_tuple()
SCHEDULE = DEFAULT.schedule().kernel()
BURN = DEFAULT.burn()
FIELD = r"initial\.rates\[2\]"
#: The spin of the refused cases, rad/s.
SLOW = 1e-3


def _with_spin(r0):
    return (*DEFAULT.initial.as_tuple()[:2], r0, *DEFAULT.initial.as_tuple()[3:])


def _slow_scenario(r0=SLOW, **changes):
    initial = dataclasses.replace(DEFAULT.initial, rates=(0.01, 0.005, r0))
    return dataclasses.replace(DEFAULT, initial=initial, **changes)


def test_the_slow_burn_is_refused_by_every_final_state_entry_point() -> None:
    state0 = _with_spin(SLOW)
    with pytest.raises(ModelError, match=FIELD):
        analytic.final_state(state0, BODY, SCHEDULE, burn=BURN)
    with pytest.raises(ModelError, match=FIELD):
        adiabatic.final_state(state0, BODY, SCHEDULE, burn=BURN)
    with pytest.raises(ModelError, match=FIELD):
        adiabatic.affine_map(state0, BODY, SCHEDULE, [("state", 0), ("load", 0, 1)], burn=BURN)
    symbolic = (ca.SX.sym("p0"), *state0[1:])
    with pytest.raises(ModelError, match=FIELD):
        analytic.final_state(symbolic, BODY, SCHEDULE, burn=BURN)  # the affine map behind the expression
    with pytest.raises(ModelError, match=FIELD):
        analytic.propagate_schedule(state0, BODY, SCHEDULE, np.linspace(0.0, 60.0, 7), burn=BURN)


def test_a_slow_spin_up_by_an_axial_torque_is_refused_by_propagate() -> None:
    # The gyrostat of docs/guide/limits.md spun up by 1e-3 N m from 1e-9 rad/s: the series diverges.
    body = (10.0, 10.0, 16.0, 1.5, 100.0)
    state0 = (0.01, 0.005, 1e-9) + (0.0,) * 9
    load = (0.0, 0.0, 1e-3, 1.25, 0.0, 0.0)
    with pytest.raises(ModelError, match=FIELD):
        analytic.propagate(state0, body, load, np.array([0.0, 5.0, 10.0]))
    with pytest.raises(ModelError, match=FIELD):
        analytic.final_state(state0, body, [(0.0, 10.0, load)])
    # The switch: the same call returns the diverged numbers as they are.
    out = analytic.propagate(state0, body, load, np.array([0.0, 5.0, 10.0]), check=False)
    assert out.p.shape == (3,)


def test_the_default_scenario_is_accepted_and_agrees_with_the_trajectory() -> None:
    state0 = DEFAULT.initial.as_tuple()
    t = np.linspace(0.0, DEFAULT.duration, 5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no validity flag on the default scenario either
        trajectory = analytic.propagate_schedule(state0, BODY, SCHEDULE, t, burn=BURN).stack()[-1]
        final = analytic.final_state(state0, BODY, SCHEDULE, burn=BURN).stack()
        kernel, error = adiabatic.final_state(state0, BODY, SCHEDULE, burn=BURN)
        slots = [("state", 0), ("state", 3), ("load", 0, 1)]
        base, jac = adiabatic.affine_map(state0, BODY, SCHEDULE, slots, burn=BURN)
    assert 0.0 < float(error) < 1e-3
    motion = np.maximum(np.abs(trajectory - np.asarray(state0)), 1e-300)
    # The chained final state and the sampled trajectory take the same intervals: round-off apart.
    np.testing.assert_allclose(final, trajectory, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(kernel.stack(), trajectory, rtol=1e-9, atol=1e-12)
    values = np.array([state0[0], state0[3], SCHEDULE[0][2][1]])
    assert np.all(np.abs(base + jac @ values - trajectory) <= 1e-9 * motion + 1e-12)


def test_the_switch_skips_the_rule() -> None:
    state0 = _with_spin(SLOW)
    out = analytic.final_state(state0, BODY, SCHEDULE, burn=BURN, check=False)
    assert abs(float(out.psi)) > 1e6  # the number the rule refuses: the truth is -0.28 rad
    report: dict = {}
    analytic.final_state(state0, BODY, SCHEDULE, burn=BURN, check=False, report=report)
    assert report["truncation"] > analytic.SERIES_LIMIT
    kernel, error = adiabatic.final_state(state0, BODY, SCHEDULE, burn=BURN, check=False)
    assert float(error) > analytic.SERIES_LIMIT and kernel.psi == out.psi
    base, _jac = adiabatic.affine_map(state0, BODY, SCHEDULE, [("state", 0)], burn=BURN, check=False)
    assert abs(base[3]) > 1e6


def test_past_the_threshold_the_result_is_flagged_not_refused() -> None:
    # 0.3 rad/s: the truncation is a few per cent, the series below the limit.
    state0 = _with_spin(0.3)
    with pytest.warns(ValidityWarning) as record:
        out = analytic.final_state(state0, BODY, SCHEDULE, burn=BURN)
    assert np.isfinite(float(out.psi))
    flagged = {name for w in record for name in w.message.quantities}
    assert flagged == {"series"}, flagged
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        analytic.final_state(state0, BODY, SCHEDULE, burn=BURN, threshold=1e3)  # a threshold above both


def test_a_constant_mass_overflow_is_refused_and_the_switch_returns_it() -> None:
    body = (1000.0, 600.0, 800.0, 0.0, 10.0)  # intermediate-axis spin: grows like exp(13 t)
    state0 = (0.1, 0.0, 50.0) + (0.0,) * 9
    schedule = [(0.0, 1000.0, (0.0,) * 6)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        with pytest.raises(ModelError, match="overflowed"):
            analytic.final_state(state0, body, schedule)
        out = analytic.final_state(state0, body, schedule, check=False)
    assert not np.isfinite(float(out.p))


def test_the_rule_names_the_first_offending_case_of_a_batch() -> None:
    spins = np.array([6.2832, 6.0, SLOW, 5.0])
    state0 = (0.01, 0.005, spins, *DEFAULT.initial.as_tuple()[3:])
    with pytest.raises(ModelError, match=FIELD + r"\) \(case 2 of 4, 1 cases\)"):
        analytic.final_state(state0, BODY, SCHEDULE, burn=BURN)
    with pytest.raises(ModelError, match="flag"):
        guard.closed_form(tuple(np.zeros(12)), flag="loud")


def test_the_monte_carlo_refuses_a_study_whose_nominal_case_diverges() -> None:
    with pytest.raises(ModelError, match=FIELD):
        mc.run(_slow_scenario(), cases=8)


def test_the_monte_carlo_counts_a_truncation_past_the_threshold_as_flagged() -> None:
    # 0.1 rad/s: the series holds (truncation 0.24 < 1) but its own error flags the case.
    plan = mc.make_plan(_slow_scenario(0.1), cases=4)
    cases = mc.case_inputs(plan, {})
    report: dict = {}
    t = screen.validity_times(plan)
    analytic.propagate_schedule(
        cases.state0, cases.body, cases.schedule, t, burn=cases.burn, report=report, check=False
    )
    estimate = screen.case_validity(plan, cases)
    assert report["truncation"] > plan.validity_threshold
    for name in ("rates", "attitude", "velocity"):
        assert float(getattr(estimate, name)) >= report["truncation"]
    fractions = batch.burn_fractions(plan, {"r": np.zeros(2)})
    assert np.all(fractions >= report["truncation"] * (1.0 - 1e-9))


def test_the_optimiser_refuses_the_slow_burn_naming_the_spin() -> None:
    from spinaxis.controllers.design.optimise import optimise

    with pytest.raises(ModelError, match=FIELD):
        optimise(_slow_scenario(), verify=False)


def test_the_mpc_refuses_the_slow_burn_naming_the_spin() -> None:
    from spinaxis.controllers.feedback.loop import closed_loop

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ValidityWarning)
        with pytest.raises(ModelError, match=FIELD + r".*loop\.outside_domain"):
            closed_loop(_slow_scenario(duration=2.0, steps=21), seed=0)


def _loop_scenario(mode, spin):
    text = DEFAULT_SCENARIO_TOML.replace("rates = [0.01, 0.005, 6.2832]", f"rates = [0.01, 0.005, {spin!r}]")
    text = text.replace("duration = 60.0", "duration = 2.0").replace("steps = 2001", "steps = 21")
    return loads_scenario(text + f'[loop]\noutside_domain = "{mode}"\n')


def test_the_mpc_falls_back_to_the_truth_model_with_a_warning() -> None:
    from spinaxis.controllers.feedback.loop import closed_loop

    with pytest.warns(ValidityWarning, match="MPC's closed form leaves its domain"):
        result = closed_loop(_loop_scenario("truth", SLOW), seed=0)
    result.check_finite()
    assert np.all(np.isfinite(result.applied))


def test_the_truth_models_map_agrees_with_the_closed_forms_in_its_domain() -> None:
    # The default burn at its nominal spin, one control period: the central differences of the
    # truth model against the exact affine map of the closed form.  They differ by the closed form's
    # own error (1.1e-6 of the largest entry, in the velocity's response to the attitude), the
    # curvature of the steps and the truth's tolerance (1e-10).
    from spinaxis.controllers.feedback.horizon import REGULATED_STATE, ModelGrid

    grid = ModelGrid(BODY, DEFAULT.initial.as_tuple(), SCHEDULE, BURN, 0.2, outside_domain="truth")
    closed = grid.segment(0)
    state = (0.0, 0.0, DEFAULT.initial.as_tuple()[2]) + (0.0,) * 9
    schedule = [(0.0, 0.2, (0.0,) * 6)]
    base, jac = grid._truth_map(state, schedule, 8)
    rows = list(REGULATED_STATE)
    np.testing.assert_allclose(jac[rows, :6], closed.A, rtol=0.0, atol=3e-6 * np.abs(closed.A).max())
    np.testing.assert_allclose(jac[rows, 6:], closed.B, rtol=0.0, atol=1e-5 * np.abs(closed.B).max())
    assert grid.truth_segments == 0  # in the domain: the closed form's map was taken


def test_a_bad_loop_outside_domain_is_refused_naming_the_field() -> None:
    from spinaxis.controllers.feedback.settings import LoopSection

    with pytest.raises(ScenarioError) as info:
        loads_scenario(DEFAULT_SCENARIO_TOML + '[loop]\noutside_domain = "truth model"\n').settings(LoopSection)
    assert info.value.field == "loop.outside_domain"


# The ukf's process model over 20 s of the burn at 0.01 rad/s: the series holds (28 % truncation)
# but the attitude bound is 740 times the motion (the closed form gives psi = -28 rad).
UKF_PIECE = (0.0, 20.0)
UKF_POINTS = np.array([[0.01, 0.005, 1e-3, -5e-4], [-0.004, 0.008, 0.0, 2e-3]])
UKF_TORQUE = np.array([[0.0, 0.0], [5.0, -3.0]])
UKF_LAM = np.array([0.0, 40.0])


def _ukf_transition(mode):
    from spinaxis.estimators import EstimationProblem
    from spinaxis.estimators.process import BurningTransition

    problem = EstimationProblem.from_scenario(_slow_scenario(0.01), kind="ukf", outside_domain=mode)
    return problem, BurningTransition(problem)


def test_the_ukf_process_refuses_outside_its_domain_by_default() -> None:
    _problem, transition = _ukf_transition("refuse")
    with pytest.raises(ModelError, match=r"estimator\.outside_domain"):
        transition.propagate(UKF_POINTS, UKF_TORQUE, UKF_LAM, None, *UKF_PIECE, (0.0,) * 6)


def test_the_ukf_process_falls_back_to_the_truth_model_with_a_warning() -> None:
    problem, transition = _ukf_transition("truth")
    with pytest.warns(ValidityWarning, match="truth model"):
        got = transition.propagate(UKF_POINTS, UKF_TORQUE, UKF_LAM, None, *UKF_PIECE, (0.0,) * 6)
    assert transition.truth_pieces == 1
    a, b = UKF_PIECE
    for i in range(2):
        body = (*BODY[:3], UKF_LAM[i], BODY[4])
        state = (UKF_POINTS[i, 0], UKF_POINTS[i, 1], problem.spin.rate(a), UKF_POINTS[i, 2], UKF_POINTS[i, 3])
        load = (UKF_TORQUE[i, 0], UKF_TORQUE[i, 1], 0.0, 0.0, 0.0, 0.0)
        ref = truth.propagate_schedule((*state, *(0.0,) * 7), body, [(a, b, load)], [b], burn=BURN, rtol=1e-12)
        expected = np.array([ref.p[0], ref.q[0], ref.psi[0], ref.phi[0]])
        np.testing.assert_allclose(got[i], expected, rtol=1e-6, atol=1e-9)


def test_a_bad_outside_domain_is_refused_naming_the_field() -> None:
    text = DEFAULT_SCENARIO_TOML + '[estimator]\nfilter = "ukf"\noutside_domain = "maybe"\n'
    with pytest.raises(ScenarioError) as info:
        from spinaxis.estimators.settings import EstimatorSection

        loads_scenario(text).settings(EstimatorSection)
    assert info.value.field == "estimator.outside_domain"
