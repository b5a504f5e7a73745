"""The torque-profile optimiser end to end.

Independent references: the multiple-shooting baseline (a CasADi integrator
over the linearised equations, no closed form), the nonlinear truth model
(``spinaxis.truth.propagate_schedule``, run again here rather than read from the
summary), and the uncontrolled truth run.
"""

import importlib
import json

import numpy as np
import pytest

from spinaxis import analytic, truth
from spinaxis.cli import main
from spinaxis.controllers import OptimisationError, design_problem, optimise
from spinaxis.controllers.design.io import read_warm_start, write_result
from spinaxis.controllers.design.shooting import solve_multiple_shooting
from spinaxis.controllers.design.verification import TerminalMetrics
from spinaxis.errors import InputFileError
from spinaxis.model import overlay
from spinaxis.quantities import METRIC_NAMES
from spinaxis.scenario import CONSTANT_MASS_TOML, example_scenario, loads_scenario
from spinaxis.torque_profile import PROFILE_COLUMNS, read_profile
from spinaxis.trajectory import metrics_from_state

SUMMARY_KEYS = {"solver", "status", "iterations", "wall_time_s", "cost", "predicted", "verified", "uncontrolled"}
#: The keys of summary.json, in file order (robust designs add "robust").
SUMMARY_ORDER = [
    "solver",
    "status",
    "iterations",
    "wall_time_s",
    "cost",
    "predicted",
    "verified",
    "uncontrolled",
    "solve_time_s",
    "cost_kind",
    "cost_unit",
    "mode",
    "segments",
    "pulses",
    "axes",
    "max_torque",
    "impulse_budget",
    "impulse",
    "tolerances",
    "margin",
    "corrections",
    "validity",
]


class Recorder:
    """A progress callback that keeps every call."""

    def __init__(self):
        self.calls = []

    def __call__(self, stage, done, total):
        self.calls.append((stage, done, total))

    def stage(self, name):
        return [(done, total) for stage, done, total in self.calls if stage == name]


def _scenario(duration=None, rates=None, extra=""):
    text = CONSTANT_MASS_TOML
    if duration is not None:
        text = text.replace("duration = 60.0 ", f"duration = {duration} ")
    if rates is not None:
        text = text.replace("rates = [0.01, 0.005, 6.2832]", f"rates = {rates}")
    return loads_scenario(text + extra)


def _truth_metrics(scenario, result, body5):
    """Terminal metrics of the truth model run here, disturbance plus profile."""
    schedule = overlay(scenario.schedule().kernel(), result.profile)
    states = truth.propagate_schedule(
        scenario.initial.as_tuple(), body5, schedule, np.array([0.0, scenario.duration])
    ).stack()
    return metrics_from_state(states[0], states[-1], body5)


# -- the default scenario -------------------------------------------------------


def test_default_scenario_meets_the_tolerances_on_the_truth_model(constant_mass_design):
    scenario = example_scenario("constant-mass")
    summary = constant_mass_design.summary
    assert SUMMARY_KEYS <= set(summary)
    assert summary["solver"] == "ipopt" and summary["status"] == "Solve_Succeeded"
    tolerances = {"coning": 1e-5, "drift": 1e-3, "pointing": 1e-4}
    verified = _truth_metrics(scenario, constant_mass_design, scenario.body.as_tuple())
    for name, tol in tolerances.items():
        assert summary["predicted"][name] <= tol
        assert verified[name] <= tol
        assert summary["verified"][name] == pytest.approx(float(verified[name]), rel=1e-6)


def test_predicted_metrics_are_the_numpy_closed_form_of_the_profile(constant_mass_design):
    scenario = example_scenario("constant-mass")
    schedule = overlay(scenario.schedule().kernel(), constant_mass_design.profile)
    final = analytic.final_state(scenario.initial.as_tuple(), scenario.body.as_tuple(), schedule)
    expected = metrics_from_state(scenario.initial.as_tuple(), final, scenario.body.as_tuple())
    for name, value in constant_mass_design.summary["predicted"].items():
        assert value == pytest.approx(float(expected[name]), rel=1e-9, abs=1e-15)


def test_typed_result_holds_the_summary_figures(constant_mass_design):
    result = constant_mass_design
    summary = result.summary
    assert list(summary) == SUMMARY_ORDER and result.to_dict() == summary
    for name in METRIC_NAMES:
        assert getattr(result.verified, name) == summary["verified"][name]
        assert getattr(result.predicted, name) == summary["predicted"][name]
        assert getattr(result.uncontrolled, name) == summary["uncontrolled"][name]
    assert isinstance(result.verified, TerminalMetrics) and list(result.verified.to_dict()) == list(METRIC_NAMES)
    assert [result.solver, result.status, result.iterations] == [summary[k] for k in ("solver", "status", "iterations")]
    assert result.wall_time_s == summary["wall_time_s"] > 0.0 and result.corrections == summary["corrections"]
    # Effort and impulse against the profile rows, summed here.
    widths = result.profile[:, 1] - result.profile[:, 0]
    effort = float(np.sum(widths * np.sum(result.profile[:, 2:] ** 2, axis=1)))
    impulse = float(np.sum(widths * np.sum(np.abs(result.profile[:, 2:]), axis=1)))
    assert result.cost == summary["cost"] == pytest.approx(effort, rel=1e-12) and result.effort == result.cost
    assert result.impulse == summary["impulse"] == pytest.approx(impulse, rel=1e-12)
    assert result.corners == [] and "robust" not in summary


def test_default_scenario_reduces_coning_1000x_and_drift_100x(constant_mass_design):
    summary = constant_mass_design.summary
    assert summary["uncontrolled"]["coning"] / summary["verified"]["coning"] >= 1000.0
    assert summary["uncontrolled"]["drift"] / summary["verified"]["drift"] >= 100.0


def test_profile_respects_the_torque_bounds_and_tiles_the_horizon(constant_mass_design):
    profile = constant_mass_design.profile
    assert profile.shape == (40, 4)
    assert np.all(np.abs(profile[:, 2:]) <= 50.0)
    assert profile[0, 0] == 0.0 and profile[-1, 1] == pytest.approx(60.0)
    np.testing.assert_array_equal(profile[1:, 0], profile[:-1, 1])


def test_qp_path_reaches_the_ipopt_optimum(constant_mass_design):
    qp = optimise(example_scenario("constant-mass"), verify=False, solver="qp")
    assert qp.summary["solver"].startswith("qp")
    assert qp.summary["iterations"] <= 10  # QP solves
    assert qp.summary["cost"] == pytest.approx(constant_mass_design.summary["cost"], rel=1e-6)
    np.testing.assert_allclose(qp.profile[:, 2:], constant_mass_design.profile[:, 2:], atol=1e-4)


def test_warm_start_reaches_the_same_optimum_in_fewer_iterations(constant_mass_design):
    again = optimise(example_scenario("constant-mass"), verify=False, warm_start=constant_mass_design)
    assert again.summary["iterations"] < constant_mass_design.summary["iterations"]
    assert again.summary["cost"] == pytest.approx(constant_mass_design.summary["cost"], rel=1e-7)
    from_rows = optimise(example_scenario("constant-mass"), verify=False, warm_start=constant_mass_design.profile)
    assert from_rows.summary["cost"] == pytest.approx(constant_mass_design.summary["cost"], rel=1e-7)


# -- the multiple-shooting baseline --------------------------------------------


def test_closed_form_and_multiple_shooting_reach_the_same_optimum():
    scenario = _scenario(duration=15.0, extra="[control]\nsegments = 10\n")
    closed = optimise(scenario, verify=False)
    # The shooting chains integrate the linearised equations with CasADi's fixed-step RK4 (200 steps
    # a piece, its default): an integration independent of the closed form, accurate to about 2e-7 of
    # the cost here, and six times cheaper than CVODES with its second-order sensitivities.
    baseline = solve_multiple_shooting(design_problem(scenario), integrator="rk")
    assert baseline["success"]
    assert baseline["cost"] == pytest.approx(closed.summary["cost"], rel=1e-6)
    np.testing.assert_allclose(baseline["torques"], closed.decision, atol=1e-4 * 50.0)
    # The chained closed form inside the NLP (not condensed) is the same problem too.
    chained = optimise(scenario, verify=False, condensed=False)
    assert chained.summary["cost"] == pytest.approx(closed.summary["cost"], rel=1e-7)


# -- single axis, pulses, fuel, budget -----------------------------------------


def test_single_axis_meets_coning_and_drift():
    scenario = example_scenario("constant-mass")
    result = optimise(scenario, axes=["x"], segments=240, terminal={"coning": 1e-5, "drift": 1e-3}, solver="qp")
    assert np.all(result.profile[:, 3] == 0.0)
    verified = _truth_metrics(scenario, result, scenario.body.as_tuple())
    assert verified["coning"] <= 1e-5 and verified["drift"] <= 1e-3


def test_single_axis_on_half_spin_period_segments_is_infeasible_with_a_hint():
    # 120 segments of 0.5 s: every segment turns the x torque through half a
    # revolution, so the inertial impulses line up on one axis.
    with pytest.raises(OptimisationError, match="half spin") as info:
        optimise(example_scenario("constant-mass"), axes=["x"], segments=120, solver="qp")
    assert info.value.tolerance is not None


def test_pulse_mode_meets_coning_and_drift():
    scenario = _scenario(duration=20.0)
    progress = Recorder()
    result = optimise(
        scenario, mode="pulses", axes=["x"], pulses=2, terminal={"coning": 1e-5, "drift": 1e-3}, progress=progress
    )
    starts = progress.stage("starts")
    assert starts and starts[-1][0] == starts[-1][1] >= 16  # every surrogate start reported, the last one done
    assert [done for done, _ in starts] == list(range(1, len(starts) + 1))
    assert result.summary["mode"] == "pulses" and len(result.pulses) == 2
    for pulse in result.pulses:
        assert abs(pulse["torque"]) == 50.0 and 0.0 <= pulse["t_on"] <= pulse["t_off"] <= 20.0
    assert set(np.unique(np.abs(result.profile[:, 2]))) <= {0.0, 50.0}
    verified = _truth_metrics(scenario, result, scenario.body.as_tuple())
    assert verified["coning"] <= 1e-5 and verified["drift"] <= 1e-3
    uncontrolled = result.summary["uncontrolled"]
    assert uncontrolled["coning"] / verified["coning"] >= 1000.0


def test_fuel_cost_uses_less_fuel_than_the_effort_design(constant_mass_design):
    fuel = optimise(example_scenario("constant-mass"), verify=False, cost="fuel")
    assert fuel.summary["cost_unit"] == "N m s"
    assert fuel.summary["cost"] == pytest.approx(fuel.summary["impulse"], rel=1e-12)
    assert fuel.summary["cost"] < constant_mass_design.summary["impulse"]
    for name, tol in {"coning": 1e-5, "drift": 1e-3, "pointing": 1e-4}.items():
        assert fuel.summary["predicted"][name] <= tol


def test_impulse_budget_is_respected(constant_mass_design):
    budget = 0.9 * constant_mass_design.summary["impulse"]
    result = optimise(example_scenario("constant-mass"), verify=False, impulse_budget=budget)
    assert result.summary["impulse"] <= budget * (1 + 1e-6)
    assert result.summary["cost"] >= constant_mass_design.summary["cost"]
    qp = optimise(example_scenario("constant-mass"), verify=False, impulse_budget=budget, solver="qp")
    assert qp.summary["impulse"] <= budget * (1 + 1e-9)
    assert qp.summary["cost"] == pytest.approx(result.summary["cost"], rel=1e-5)


# -- robust design ---------------------------------------------------------------


def test_robust_design_meets_the_tolerances_at_the_3_sigma_corners():
    # No separation nutation: the thrust-offset torque is the disturbance.
    scenario = _scenario(rates="[0.0, 0.0, 6.2832]")
    progress = Recorder()
    result = optimise(scenario, robust={"inertia": 0.03}, solver="qp", progress=progress)
    cases = result.summary["robust"]["cases"]
    assert len(cases) == 9
    # One truth run per body, reported as it finishes (a correction would repeat the stage).
    assert progress.stage("corners")[:9] == [(k, 9) for k in range(1, 10)]
    assert progress.stage("uncontrolled") == [(k, 9) for k in range(1, 10)]
    assert [c.to_dict() for c in result.corners] == cases and result.corners[0].body == "nominal"
    for name in result.problem.tolerances:
        assert result.worst_verified[name] == max(getattr(c.verified, name) for c in result.corners)
        assert result.summary["robust"]["worst_verified"][name] == result.worst_verified[name]
    nominal = optimise(scenario, verify=False, solver="qp")
    assert result.summary["cost"] > nominal.summary["cost"]  # robustness costs effort
    tolerances = result.problem.tolerances
    for body5, label in zip(result.problem.bodies, result.problem.labels):
        if label == "nominal":
            continue
        d = scenario.body.inertia
        assert sorted(np.round(np.array(body5[:3]) / np.array(d), 12)) == sorted(
            [1.0 + 0.09 if f"D{i + 1}+" in label else 1.0 - 0.09 for i in range(3)]
        )
        verified = _truth_metrics(scenario, result, body5)
        for name, tol in tolerances.items():
            assert verified[name] <= tol, (label, name)


# -- failures --------------------------------------------------------------------


def test_an_infeasible_tolerance_gives_a_clear_error():
    with pytest.raises(OptimisationError) as info:
        optimise(example_scenario("constant-mass"), terminal={"coning": 1e-5, "drift": 1e-3}, max_torque=[0.2, 0.2])
    message = str(info.value)
    assert "\n" not in message
    assert "Infeasible_Problem_Detected" in message and info.value.status == "Infeasible_Problem_Detected"
    assert info.value.tolerance in ("coning", "drift") and f"the {info.value.tolerance} tolerance" in message
    assert info.value.exit_code == 3


def test_cli_exits_3_with_one_stderr_line(tmp_path, capsys):
    path = tmp_path / "tight.toml"
    path.write_text(
        "[body]\ninertia = [1000.0, 1000.0, 1600.0]\nmass = 1200.0\n[control]\nmax_torque = [0.2, 0.2]\n",
        encoding="utf-8",
    )
    status = main(["optimise", str(path), "--out", str(tmp_path / "p.csv"), "--summary", str(tmp_path / "s.json")])
    captured = capsys.readouterr()
    assert status == 3
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("spinaxis: error: optimisation failed")
    assert "tolerance" in lines[0] and "Traceback" not in captured.err
    assert not (tmp_path / "p.csv").exists()


def test_truth_model_corrections_fix_a_model_error(monkeypatch):
    module = importlib.import_module("spinaxis.controllers.design.verification")
    original = module.truth_final_states

    def biased(problem, schedule, **options):  # the "truth" drifts 3e-4 m/s more along v1
        finals = original(problem, schedule, **options)
        return [f + np.r_[np.zeros(6), 3e-4, np.zeros(5)] for f in finals]

    monkeypatch.setattr(module, "truth_final_states", biased)
    result = optimise(example_scenario("constant-mass"), solver="qp")
    assert result.summary["corrections"] >= 1
    assert result.summary["verified"]["drift"] <= 1e-3
    with pytest.raises(OptimisationError, match="truth model") as info:
        optimise(example_scenario("constant-mass"), solver="qp", corrections=0)
    assert info.value.status == "verification_failed" and info.value.tolerance == "drift"
    assert info.value.result is not None


# -- files -----------------------------------------------------------------------


def test_profile_and_summary_files(tmp_path, constant_mass_design):
    csv_path, json_path = write_result(constant_mass_design, tmp_path / "profile.csv", tmp_path / "s.json")
    with open(csv_path, encoding="utf-8") as handle:
        assert handle.readline().strip() == ",".join(PROFILE_COLUMNS)
    np.testing.assert_array_equal(read_warm_start(csv_path), constant_mass_design.profile)
    summary = json.loads(open(json_path, encoding="utf-8").read())
    assert SUMMARY_KEYS <= set(summary) and list(summary) == SUMMARY_ORDER
    assert set(summary["verified"]) == {"coning", "nutation", "pointing", "drift", "vpe"}
    assert summary["verified"] == constant_mass_design.verified.to_dict()


def test_a_warm_start_file_with_a_gap_is_refused(tmp_path):
    path = tmp_path / "gap.csv"
    path.write_text("t_start,t_end,M1,M2\n0,2,1.5,0\n3,4,0,-1\n", encoding="utf-8")
    with pytest.raises(InputFileError, match="previous t_end"):
        read_warm_start(path)


def test_cli_writes_profile_summary_and_figure(tmp_path, capsys):
    out, summary, plot = tmp_path / "profile.csv", tmp_path / "summary.json", tmp_path / "fig.png"
    argv = ["optimise", "--solver", "qp", "--out", str(out), "--summary", str(summary), "--plot", str(plot)]
    status = main(argv + ["--quiet"])
    assert status == 0
    captured = capsys.readouterr()
    assert "coning" in captured.out and "uncontrolled" in captured.out and captured.err == ""
    assert read_profile(out, contiguous=True).array().shape == (40, 4)
    assert json.loads(summary.read_text(encoding="utf-8"))["status"] == "Solve_Succeeded"
    assert plot.stat().st_size > 10_000
