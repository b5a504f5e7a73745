"""The optimiser on a burning body: predictor, acceptance, burn-time robustness, trade study.

Independent references: the burning truth model (``spinaxis.truth.propagate_schedule``
with ``burn=``, run again here with the motor stretched here by
``Propulsion.with_burn_time``), the numpy burn predictor
(``spinaxis.analytic.final_state`` with ``burn=``) on a schedule overlaid
here, and the frozen linear matrices of ``spinaxis.linear``.

The trade study runs the default 40 segments (1.5 s, three half spin periods
each) at the three smaller dispersions of the default trade (the 3 % point,
with its 41 burn-time samples, is left to notebook 06 for its cost); its
designs and their truth-model checks across the burn-time interval take a
few minutes.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from spinaxis import analytic, linear, truth
from spinaxis.cli import main
from spinaxis.controllers import OptimisationError, design_problem, optimise
from spinaxis.controllers.design.cli import format_report
from spinaxis.controllers.design.decisions import segment_profile
from spinaxis.controllers.design.predictors import (
    _burning_condensed_map,
    _condensed_map,
    condensed_map,
    segment_predictor,
)
from spinaxis.controllers.design.robustness import TRADE_DISPERSIONS, burn_time_trade
from spinaxis.controllers.design.shooting import burning_rhs
from spinaxis.controllers.design.verification import evaluate_profile
from spinaxis.errors import ScenarioError
from spinaxis.model import overlay
from spinaxis.scenario import DEFAULT_SCENARIO_TOML, default_scenario, example_scenario, loads_scenario
from spinaxis.trajectory import metrics_from_state

#: The default tolerances: coning rad/s, drift m/s, pointing rad.
TOLERANCES = {"coning": 1e-5, "drift": 1e-3, "pointing": 1e-4}


def _truth_metrics(scenario, profile, *, stretch=0.0, end=None):
    """Truth-model metrics at ``end`` (default: the horizon) of the scenario with its burn
    stretched by ``1 + stretch``, the control profile added and zero control after it."""
    motor = scenario.propulsion.with_burn_time(stretch) if stretch else scenario.propulsion
    burn = motor.kernel(scenario.body.as_tuple())
    end = scenario.duration if end is None else end
    schedule = overlay(scenario.schedule().kernel(), profile, end=end)
    states = truth.propagate_schedule(
        scenario.initial.as_tuple(), scenario.body.as_tuple(), schedule, np.array([0.0, end]), burn=burn
    ).stack()
    now = burn.at(end)
    body = (*(float(d) for d in now.inertia), scenario.body.lam, float(now.mass))
    return metrics_from_state(states[0], states[-1], body)


#: The dispersions of the trade fixture.
DISPERSIONS = TRADE_DISPERSIONS[:3]


@pytest.fixture(scope="module")
def trade():
    return burn_time_trade(default_scenario(), DISPERSIONS)


# -- the predictor ---------------------------------------------------------------


def test_burn_condensed_map_is_the_exact_affine_burn_predictor():
    scenario = default_scenario()
    problem = design_problem(scenario, segments=12)
    case = problem.cases[0]
    c, J = condensed_map(problem, case)
    rng = np.random.default_rng(20240617)
    for _ in range(3):
        u = rng.uniform(-50.0, 50.0, J.shape[1])
        schedule = overlay(scenario.schedule().kernel(), segment_profile(problem, u))
        reference = np.array(analytic.final_state(problem.state0, case.body, schedule, burn=scenario.burn()))
        np.testing.assert_allclose(c + J @ u, reference, rtol=1e-10, atol=1e-10 * np.max(np.abs(reference)))
    # The chained form: analytic.final_state with symbolic torques, the same map.
    chained = segment_predictor(problem, case)
    np.testing.assert_allclose(np.array(chained(u)).ravel(), c + J @ u, rtol=1e-12, atol=1e-9)


def test_burn_predictor_follows_the_burning_truth_model():
    # A seeded profile on the burning default: rates to 1e-9 rad/s, velocity
    # to 1e-3 m/s (the small-angle error the truth-model correction removes).
    scenario = default_scenario()
    problem = design_problem(scenario)
    u = np.random.default_rng(3).uniform(-20.0, 20.0, 80)
    c, J = condensed_map(problem, problem.cases[0])
    profile = segment_profile(problem, u)
    schedule = overlay(scenario.schedule().kernel(), profile)
    states = truth.propagate_schedule(
        problem.state0, problem.bodies[0], schedule, np.array([0.0, 60.0]), burn=scenario.burn()
    ).stack()
    error = c + J @ u - states[-1]
    assert np.max(np.abs(error[:2])) < 1e-9
    assert np.max(np.abs(error[6:8])) < 1e-3


def test_spin_changing_map_with_constant_coefficients_is_the_seed_closed_form():
    # Two independent closed forms of the constant-mass example: the seed's
    # (condensed per piece) and the adiabatic one of spinaxis.burn.
    problem = design_problem(example_scenario("constant-mass"), segments=8)
    body = problem.bodies[0]
    c0, J0 = _condensed_map(problem, body)
    c1, J1 = _burning_condensed_map(problem, body, None, problem.duration)
    np.testing.assert_allclose(c1, c0, rtol=1e-9, atol=1e-9 * np.max(np.abs(c0)))
    np.testing.assert_allclose(J1, J0, rtol=1e-7, atol=1e-9 * np.max(np.abs(J0)))


def test_time_varying_linear_model_is_the_frozen_linear_model_at_each_instant():
    import casadi as ca

    scenario = default_scenario()
    body, burn = scenario.body.as_tuple(), scenario.burn()
    rng = np.random.default_rng(11)
    x, r, t = ca.SX.sym("x", 10), ca.SX.sym("r"), ca.SX.sym("t")
    for when in rng.uniform(0.0, 60.0, 5):
        load = tuple(rng.normal(size=6) * [5.0, 5.0, 0.0, 20.0, 20.0, 100.0])
        piece = tuple(float(v) for v in burn.piece(when))
        dx, dr = burning_rhs(body, burn, x, r, t, load, piece)
        fun = ca.Function("rhs", [x, r, t], [dx, ca.jacobian(dx, x), dr])
        spin = 6.5
        value, jac, spin_rate = (np.array(v, dtype=float) for v in fun(np.zeros(10), spin, when))
        body_t, load_t, drag = linear.frozen(body, burn, load, when)
        A, B = linear.matrices(body_t, spin, (*load_t[:2], 0.0, *load_t[3:]), drag=drag)
        np.testing.assert_allclose(jac, A, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(value.ravel(), B @ np.r_[load_t[:2], load_t[3:]], rtol=1e-12, atol=1e-15)
        assert float(spin_rate.item()) == pytest.approx((load_t[2] - drag[2] * spin) / body_t[2], rel=1e-12)


# -- acceptance on the burning default -------------------------------------------


def test_burn_design_meets_the_tolerances_on_the_burning_truth(default_design):
    scenario = default_scenario()
    verified = _truth_metrics(scenario, default_design.profile)
    for name, tol in TOLERANCES.items():
        assert verified[name] <= tol, name
        assert default_design.summary["verified"][name] == pytest.approx(float(verified[name]), rel=1e-6)
    summary = default_design.summary
    assert summary["burn"]["burnout_s"] == 60.0 and summary["burn"]["propellant_kg"] == pytest.approx(246.84, 1e-4)
    assert "on the burn" in format_report(summary).splitlines()[0]
    assert summary["uncontrolled"]["coning"] / summary["verified"]["coning"] >= 100.0


def test_nutation_is_taken_with_the_body_and_spin_at_burnout():
    # The nutation angle atan(|(D1 p, D2 q)| / (D3 r + lam)) of the burnt-out
    # body (850/1400 kg m^2, the spin raised by the burn), not of the body at ignition.
    scenario = default_scenario()
    result = optimise(scenario, solver="qp", terminal={"nutation": 1e-6, "drift": 1e-3})
    verified = _truth_metrics(scenario, result.profile)
    assert verified["nutation"] <= 1e-6 and verified["drift"] <= 1e-3
    assert result.verified.nutation == pytest.approx(float(verified["nutation"]), rel=1e-6)
    case = result.problem.cases[0]
    assert case.final_body[:3] == pytest.approx((850.0, 850.0, 1400.0), rel=1e-9)


def test_constant_mass_design_misses_on_the_burning_truth():
    design = optimise(example_scenario("constant-mass"), solver="qp")
    flown = _truth_metrics(default_scenario(), design.profile)
    assert flown["coning"] > 10 * TOLERANCES["coning"] and flown["drift"] > 10 * TOLERANCES["drift"]
    # evaluate_profile on the burning problem is that run.
    metrics = evaluate_profile(design_problem(default_scenario()), design.profile)[0]
    assert metrics.coning == pytest.approx(float(flown["coning"]), rel=1e-6)
    assert metrics.drift == pytest.approx(float(flown["drift"]), rel=1e-6)


def test_demo_step_designs_on_the_burn(demo):
    out, result = demo
    assert result.returncode == 0, result.stderr
    report = result.stdout.split("[optimiser]", 1)[1].split("\n[", 1)[0]
    assert "on the burn" in report.strip().splitlines()[0]
    summary = json.loads((out / "optimiser_summary.json").read_text())
    assert summary["verified"]["coning"] <= TOLERANCES["coning"]
    names = (
        "optimiser_profile.csv",
        "optimiser_coning.png",
        "optimiser_burn_coning.png",
        "optimiser_burn_interval.png",
    )
    assert all((out / name).exists() for name in names)
    # The three designs on the burning truth across +-3 sigma of a 1 % burn time: the
    # constant-mass one misses everywhere, the burn-aware one meets at the nominal burn
    # only, and the robust one, the best there is over the interval, misses 1e-5 rad/s too.
    burn = json.loads((out / "optimiser_burn.json").read_text())
    nominal, worst = burn["nominal"], burn["worst"]
    assert nominal["constant-mass design"]["coning"] > 100 * TOLERANCES["coning"]
    assert nominal["constant-mass design"]["drift"] > 100 * TOLERANCES["drift"]
    assert nominal["burn-aware design"]["coning"] <= TOLERANCES["coning"]
    assert worst["burn-aware design"]["coning"] > 100 * TOLERANCES["coning"]
    assert TOLERANCES["coning"] < worst["robust design"]["coning"] < worst["burn-aware design"]["coning"]
    assert burn["met"] == {name: False for name in burn["designs"]}
    assert burn["robust"]["failures"][0]["tolerance"] == "coning"
    assert burn["effort"]["robust design"] > burn["effort"]["burn-aware design"]
    # The curves: every design over the same errors, at least 25 inside the interval.
    curves = burn["curves"]
    errors = curves["robust design"]["burn_time"]
    assert len(errors) >= 27 and errors[0] == pytest.approx(-0.03) and errors[-1] == pytest.approx(0.03)
    for name in burn["designs"]:
        assert curves[name]["burn_time"] == errors
        assert max(curves[name]["coning"]) <= worst[name]["coning"]
    assert max(curves["burn-aware design"]["coning"]) == worst["burn-aware design"]["coning"]
    assert report.count("misses the tolerances") == 3 and "cannot meet coning 1e-05" in report


# -- settings and refusals -------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("[control.robust]\nburn_time = -0.01\n", ">= 0"),
        ("[control.robust]\nburn_time = 0.4\n", "level * burn_time"),
    ],
)
def test_bad_burn_time_names_the_field(text, reason, tmp_path, capsys):
    with pytest.raises(ScenarioError) as info:
        loads_scenario(DEFAULT_SCENARIO_TOML + text)
    assert info.value.field == "control.robust.burn_time" and reason in info.value.reason
    path = tmp_path / "bad.toml"
    path.write_text(DEFAULT_SCENARIO_TOML + text, encoding="utf-8")
    assert main(["optimise", str(path), "--out", str(tmp_path / "p.csv"), "--summary", str(tmp_path / "s.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "control.robust.burn_time" in err[0]


def test_burn_time_without_a_burn_and_pulses_with_a_burn_are_refused(tmp_path, capsys):
    with pytest.raises(ScenarioError) as info:
        design_problem(example_scenario("constant-mass"), robust={"burn_time": 0.01})
    assert info.value.field == "control.robust.burn_time" and "[propulsion]" in info.value.reason
    with pytest.raises(ScenarioError) as info:
        design_problem(default_scenario(), mode="pulses")
    assert info.value.field == "control.mode" and "burn" in info.value.reason
    path = tmp_path / "pulses.toml"
    path.write_text(DEFAULT_SCENARIO_TOML + '[control]\nmode = "pulses"\n', encoding="utf-8")
    assert main(["optimise", str(path), "--out", str(tmp_path / "p.csv"), "--summary", str(tmp_path / "s.json")]) == 2
    assert "control.mode" in capsys.readouterr().err


def test_burn_time_corners_are_checked_at_their_burnouts():
    scenario = default_scenario()
    problem = design_problem(scenario, robust={"burn_time": 0.01, "inertia": 0.02})
    samples = sorted({case.burn_time for case in problem.cases})
    assert samples[0] == pytest.approx(-0.03) and samples[-1] == pytest.approx(0.03)
    # Every inertia corner at every burn-time sample (0 among them), and the nominal body.
    assert len({case.corner for case in problem.cases}) == 1 + 2**3 * len(samples)
    by_label = {case.label: case for case in problem.cases}
    early, late = by_label["D1- D2- D3- burn-3%, t = 58.2 s"], by_label["D1- D2- D3- burn+3%, t = 61.8 s"]
    assert early.time == pytest.approx(58.2) and late.time == pytest.approx(61.8)
    assert by_label["D1- D2- D3- burn-3%"].time == 60.0 and early.burn_time == pytest.approx(-0.03)
    # The corner's motor: burn time stretched, burnout inertias scaled like those at ignition.
    assert early.motor.burnout == pytest.approx(scenario.propulsion.with_burn_time(-0.03).burnout, rel=1e-12)
    np.testing.assert_allclose(early.motor.inertia_burnout, 0.94 * np.array([850.0, 850.0, 1400.0]), rtol=1e-12)
    np.testing.assert_allclose(early.body[:3], 0.94 * np.array([1000.0, 1000.0, 1600.0]), rtol=1e-12)
    # The body of the metrics is the one at the case's time: the burnout inertias there.
    np.testing.assert_allclose(early.final_body[:3], early.motor.inertia_burnout, rtol=1e-9)
    assert early.final_body[4] == pytest.approx(1200.0 - scenario.propulsion.propellant_mass(), rel=1e-9)
    assert problem.cases[0].label == "nominal" and problem.cases[0].final_spin > problem.r0  # jet damping spins up


# -- burn-time robustness and the trade study ------------------------------------


def _burnout_period(scenario):
    """Body nutation period at burnout from the burning truth model's spin there: D1 = D2, so
    Omega = ((D3 - D1) r + lam) / D1 with the burnout inertias."""
    burn = scenario.burn()
    end = scenario.propulsion.burnout
    states = truth.propagate_schedule(
        scenario.initial.as_tuple(),
        scenario.body.as_tuple(),
        scenario.schedule().kernel(),
        np.array([0.0, end]),
        burn=burn,
    ).stack()
    d1, _, d3 = scenario.propulsion.inertia_burnout
    omega = ((d3 - d1) * states[-1][2] + scenario.body.lam) / d1
    return 2.0 * np.pi / omega


@pytest.mark.parametrize("dispersion", [0.001, 0.01])
def test_burn_time_samples_move_the_burnout_by_an_eighth_of_a_nutation_period(dispersion):
    from spinaxis.controllers.design.problem import MAX_BURN_TIME_SAMPLES

    scenario = default_scenario()
    problem = design_problem(scenario, robust={"burn_time": dispersion})
    corners = {case.corner: case for case in problem.cases}
    burnouts = np.sort([case.motor.burnout for case in corners.values()])
    period = _burnout_period(scenario)
    assert 1.2 < period < 1.5  # about 1.36 s: r = 7.4 rad/s, (1400 - 850) / 850
    assert burnouts[0] == pytest.approx(60.0 * (1 - 3 * dispersion)) and burnouts[-1] == pytest.approx(
        60.0 * (1 + 3 * dispersion)
    )
    # At most an eighth of a period apart (the nominal burn among them), and not needlessly finer.
    steps = np.diff(burnouts)
    assert period / 16 < np.max(steps) <= period / 8 * (1 + 1e-3)
    assert len(burnouts) <= MAX_BURN_TIME_SAMPLES


def test_burn_time_samples_stop_at_the_cap():
    from spinaxis.controllers.design.problem import MAX_BURN_TIME_SAMPLES, burn_time_samples
    from spinaxis.controllers.design.settings import RobustSection

    samples = burn_time_samples(RobustSection(burn_time=0.03), period=0.1, burnout=60.0)
    assert samples.size == MAX_BURN_TIME_SAMPLES and samples[0] == pytest.approx(-0.09) and samples[-1] == 0.09
    assert burn_time_samples(RobustSection(burn_time=1e-6), period=1.3, burnout=60.0).size == 2


def _dense_worst(scenario, result, interior=25):
    """Worst truth-model coning and drift at ``interior`` burn-time errors inside the design's
    interval, placed between the grid of the package's own interval check, each taken at its
    burnout and at the end of its horizon (run here, independently of the package's check)."""
    robust = result.problem.settings.robust
    half = robust.level * robust.burn_time
    grid = np.linspace(-half, half, interior + 2)
    errors = 0.5 * (grid[:-1] + grid[1:])[:interior]
    worst = {"coning": 0.0, "drift": 0.0}
    for e in errors:
        burnout = scenario.propulsion.with_burn_time(e).burnout
        for end in {burnout, max(60.0, burnout)}:
            m = _truth_metrics(scenario, result.profile, stretch=e, end=end)
            for name in worst:
                worst[name] = max(worst[name], float(m[name]))
    return worst


def test_the_reported_worst_case_is_the_dense_truth_checks(trade):
    # The 1 % design holds its tolerances at the burn-time samples; flown at 25 errors between
    # them on the truth model, the worst case stays within 20 % of what the summary reports,
    # and of the samples' own worst case (the sampling bound of burn_time_samples).
    point = next(p for p in trade if p.dispersion == 0.01)
    result = point.result
    summary = result.summary["robust"]
    dense = _dense_worst(default_scenario(), result)
    samples = {name: max(getattr(b.verified, name) for b in result.bodies) for name in dense}
    for name, value in dense.items():
        assert summary["worst_verified"][name] == pytest.approx(value, rel=0.2), name
        assert samples[name] == pytest.approx(value, rel=0.2), name
        assert summary["worst_verified"][name] >= samples[name]
    interval = summary["interval"]
    assert interval["interior"] >= 25 and interval["burn_time"] == pytest.approx([-0.03, 0.03])
    for name in ("coning", "drift"):
        where = interval["worst"][name]
        assert -0.03 <= where["burn_time"] <= 0.03 and where["value"] <= summary["worst_verified"][name]
    assert summary["met"] == all(summary["worst_verified"][k] <= v for k, v in result.problem.tolerances.items())


def test_the_trade_is_monotone_in_the_dispersion(trade):
    # A wider burn-time interval contains the narrower one, so the best worst case cannot fall.
    coning = [p.coning for p in trade]
    assert all(b > a for a, b in zip(coning, coning[1:])), coning
    assert coning[0] > 1e-5  # none meets 1e-5 rad/s over its interval
    # The drift tolerance is active at every point; between the samples it is missed by a few per cent.
    assert all(1e-3 * 0.98 <= p.drift <= 1e-3 * 1.2 for p in trade), [p.drift for p in trade]


def test_trade_study_covers_the_requested_dispersions(trade):
    assert [p.dispersion for p in trade] == list(DISPERSIONS) == [0.001, 0.003, 0.01]
    for point in trade:
        assert point.requested == TOLERANCES and point.result is not None
        lo, hi = point.burnouts
        assert lo == pytest.approx(60.0 * (1 - 3 * point.dispersion)) and hi == pytest.approx(
            60.0 * (1 + 3 * point.dispersion)
        )
        assert point.cost > point.nominal_cost > 0.0 and point.robustness_cost > 1.0
        assert point.to_dict()["robustness_cost"] == point.robustness_cost


def test_trade_points_hold_at_every_sample_on_the_truth_model(trade):
    # Every case meets the point's tolerances on the package's truth runs; the nominal case,
    # the two ends and two seeded cases of each point are flown again here (all of them would
    # take a minute at the 41 samples of 3 %).
    scenario = default_scenario()
    rng = np.random.default_rng(7)
    for point in trade:
        result = point.result
        cases = result.problem.cases
        chosen = {0, 1, len(cases) - 1, *rng.choice(np.arange(2, len(cases) - 1), 2, replace=False).tolist()}
        for k, (case, body) in enumerate(zip(cases, result.bodies)):
            for name, tol in point.tolerances.items():
                assert getattr(body.verified, name) <= tol, (point.dispersion, case.label, name)
            if k in chosen:
                stretch = 0.0 if case.burn_time is None else case.burn_time
                verified = _truth_metrics(scenario, result.profile, stretch=stretch, end=case.time)
                for name in point.tolerances:
                    assert getattr(body.verified, name) == pytest.approx(float(verified[name]), rel=1e-5)
        # The point reports the worst case over the samples and the interval check.
        flown = [b.verified for b in result.bodies] + list(result.interval.metrics)
        assert point.coning == max(m.coning for m in flown) and point.drift == max(m.drift for m in flown)


def test_trade_points_that_miss_name_the_tolerance_and_its_best_value(trade):
    missed = [point for point in trade if not point.met]
    assert missed, "the trade study is expected to find a dispersion where a tolerance cannot be met"
    for point in missed:
        first = point.failures[0]
        assert first.tolerance in TOLERANCES and first.best > TOLERANCES[first.tolerance]
        assert f"the {first.tolerance} tolerance" in first.message and "best achievable" in first.message
        # The reported design meets the relaxed tolerance at its best achievable value at
        # every burn-time sample, and within 20 % of it between them.
        assert point.tolerances[first.tolerance] == pytest.approx(first.best * 1.05 / 0.99, rel=0.2)
        samples = max(getattr(b.verified, first.tolerance) for b in point.result.bodies)
        assert samples <= point.tolerances[first.tolerance]
        assert getattr(point, first.tolerance) <= 1.2 * point.tolerances[first.tolerance]


def test_robust_design_costs_more_than_the_nominal_one(trade, default_design):
    point = next(p for p in trade if p.dispersion == 0.01)
    result = point.result
    # The nominal design it is compared with is held to the same (relaxed) tolerances.
    relaxed = optimise(default_scenario(), verify=False, terminal=point.tolerances)
    assert result.nominal_cost == pytest.approx(relaxed.cost, rel=1e-6) and result.cost > 5 * result.nominal_cost
    assert result.summary["robust"]["robustness_cost"] == pytest.approx(result.cost / result.nominal_cost)
    assert "robustness costs effort" in format_report(result.summary)
    cases = result.summary["robust"]["cases"]
    assert [c["body"] for c in cases[:4]] == ["nominal", "burn-3%", "burn-3%, t = 58.2 s", "burn-2.727%"]
    assert cases[-1]["body"] == "burn+3%, t = 61.8 s" and cases[-1]["time"] == pytest.approx(61.8)
    # Samples before burnout at 60 s are checked at their burnout too, the later ones at it only.
    early = [c for c in cases if c["burn_time"] < 0.0]
    assert len(early) == 2 * len([c for c in cases if c["burn_time"] > 0.0])
    # The nominal design misses at the burn-time samples.
    nominal = evaluate_profile(result.problem, default_design.profile)
    assert max(m.coning for m in nominal) > TOLERANCES["coning"]


def test_an_infeasible_burn_time_design_names_the_tolerance(trade):
    with pytest.raises(OptimisationError) as info:
        optimise(default_scenario(), robust={"burn_time": 0.001}, verify=False)
    assert info.value.tolerance == "coning" and info.value.best > 1e-5
    assert "best achievable coning" in str(info.value)
    # Over the whole interval no dispersion of the trade meets 1e-5 rad/s within 50 N m.
    assert not any(p.met for p in trade)
    assert all(p.failures[0].tolerance == "coning" and p.failures[0].best > 1e-4 for p in trade)


def test_the_design_carries_the_small_angle_estimate_of_its_run(default_design):
    """The guard on the designed run: within the domain on the default burn
    (a few 1e-4 of the attitude's motion), recorded in the summary."""
    v = default_design.validity
    assert v is not None and not v.quantities()
    assert 1e-5 < v.attitude < 1e-2
    assert default_design.summary["validity"]["flagged"] == []


def test_a_design_outside_the_domain_warns_naming_the_quantity():
    from spinaxis.errors import ValidityWarning

    scenario = example_scenario("constant-mass")
    slow = dataclasses.replace(scenario, initial=dataclasses.replace(scenario.initial, rates=(0.05, 0.02, 0.6)))
    with pytest.warns(ValidityWarning, match="attitude"):
        result = optimise(slow, solver="qp", terminal={"coning": 1e-3, "drift": 1.0, "pointing": 1.5})
    assert "attitude" in result.validity.quantities()


def test_cli_says_met_only_when_the_interval_meets_the_tolerances(trade, tmp_path, capsys, monkeypatch):
    # The 1 % robust design, held to the requested tolerances (1e-5 rad/s) it misses over
    # the interval: the summary reports the worst case and the command exits 3 naming it;
    # held to tolerances just above its worst case, it exits 0 and says they are met.
    import spinaxis.controllers.design.optimise as module

    result = next(p for p in trade if p.dispersion == 0.01).result

    def held_to(tolerances):
        return dataclasses.replace(
            result,
            problem=dataclasses.replace(result.problem, tolerances=tolerances),
            interval=dataclasses.replace(result.interval, tolerances=tolerances),
        )

    above = {k: 1.01 * result.worst_verified[k] for k in TOLERANCES}
    args = ["optimise", "--out", str(tmp_path / "p.csv"), "--summary", str(tmp_path / "s.json"), "--quiet"]
    for design, status in ((held_to(dict(TOLERANCES)), 3), (held_to(above), 0)):
        monkeypatch.setattr(module, "optimise", lambda scenario, _design=design, **_: _design)
        assert main(args) == status
        out, err = capsys.readouterr()
        summary = json.loads((tmp_path / "s.json").read_text())["robust"]
        assert summary["met"] is (status == 0) and summary["interval"]["met"] is (status == 0)
        if status == 3:
            worst = summary["interval"]["worst"]["coning"]
            assert "tolerances missed" in out
            line = err.strip().splitlines()[-1]
            assert "coning" in line and f"{worst['value']:.3g}" in line and "burn-time interval" in line
        else:
            assert "tolerances met" in out and err == ""
