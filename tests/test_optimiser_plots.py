"""Figures of the optimiser: units on every axis, log axes over the decades the data reach.

The inputs are synthetic (no solve): a drift that is exactly zero at t = 0,
as in every run, used to stretch the log axis to 1e14 when the zero was
drawn as 1e-300.
"""

from types import SimpleNamespace

import numpy as np
import pytest

from spinaxis.controllers.design import plots


def _trajectory(t, coning, drift):
    velocity = np.column_stack([drift, np.zeros_like(t), 100.0 * t])
    return SimpleNamespace(t=t, p=coning, q=np.zeros_like(t), velocity=velocity)


@pytest.fixture
def figure_inputs():
    t = np.linspace(0.0, 60.0, 601)
    uncontrolled = _trajectory(t, 1e-2 * (1.5 + np.sin(t)), 0.8 * t / 60.0)
    controlled = _trajectory(t, 1e-2 * (1.0 - t / 60.0) + 2e-6, 0.1 * np.sin(np.pi * t / 60.0) + 5e-4 * (t > 0))
    problem = SimpleNamespace(
        disturbance=((0.0, 60.0, (18.0, 0.0, 0.0, 42.0, 0.0, 12000.0)),),
        max_torque=(50.0, 50.0),
        mode="segments",
        cost="effort",
        tolerances={"coning": 1e-5, "drift": 1e-3},
    )
    edges = np.linspace(0.0, 60.0, 5)
    profile = np.column_stack([edges[:-1], edges[1:], [1.0, -2.0, 3.0, 0.5], [0.0, 1.0, -1.0, 2.0]])
    return SimpleNamespace(problem=problem, profile=profile), controlled, uncontrolled


def _decades(low, high):
    return np.log10(high) - np.log10(low)


def test_log_axes_span_only_the_decades_the_data_reach(figure_inputs):
    result, controlled, uncontrolled = figure_inputs
    fig = plots.make_optimisation_figure(result, controlled, uncontrolled)
    torque, coning, drift = fig.axes
    assert coning.get_yscale() == drift.get_yscale() == "log"
    # Drift: zero at t = 0; the data after it run from 5e-4 m/s (the controlled terminal value) to 0.8 m/s.
    low, high = drift.get_ylim()
    assert 5e-4 / 2 <= low <= 5e-4 and 0.8 <= high <= 0.8 * 2
    assert _decades(low, high) < 4.0
    # Coning: from the controlled terminal value 2e-6 rad/s (below the tolerance) to 2.5e-2 rad/s.
    low, high = coning.get_ylim()
    assert 2e-6 / 2 <= low <= 2e-6 and 2.5e-2 <= high <= 2.5e-2 * 2


def test_every_axis_has_a_unit(figure_inputs):
    result, controlled, uncontrolled = figure_inputs
    fig = plots.make_optimisation_figure(result, controlled, uncontrolled)
    for ax in fig.axes:
        assert ax.get_xlabel() == "t (s)"
        assert ax.get_ylabel().endswith(("(N m)", "(rad/s)", "(m/s)")), ax.get_ylabel()


def test_corners_figure_has_units_and_data_bounded_log_axes():
    labels = ["nominal", "D1+", "D1-"]
    designs = {
        "nominal design": [
            {"coning": 2e-6, "drift": 4e-4},
            {"coning": 3e-4, "drift": 2e-2},
            {"coning": 0.0, "drift": 1e-2},
        ],
        "robust design": [
            {"coning": 1e-6, "drift": 5e-4},
            {"coning": 8e-6, "drift": 9e-4},
            {"coning": 7e-6, "drift": 8e-4},
        ],
    }
    fig = plots.make_corners_figure(labels, designs, {"coning": 1e-5, "drift": 1e-3})
    coning, drift = fig.axes
    assert coning.get_ylabel() == "coning (rad/s)" and drift.get_ylabel() == "drift (m/s)"
    assert drift.get_xlabel() != ""
    low, high = coning.get_ylim()  # an exact zero is not drawn and does not stretch the axis
    assert 1e-6 / 2 <= low <= 1e-6 and 3e-4 <= high <= 3e-4 * 2
    low, high = drift.get_ylim()
    assert 4e-4 / 2 <= low <= 4e-4 and 2e-2 <= high <= 2e-2 * 2


def test_interval_figure_draws_a_curve_per_design_and_the_tolerance():
    errors = np.linspace(-0.03, 0.03, 7)
    curves = {
        "burn-aware design": {
            "burn_time": errors,
            "coning": 2e-3 * np.abs(np.cos(40 * errors)),
            "drift": 0.04 + 0 * errors,
        },
        "robust design": {"burn_time": errors, "coning": 1e-3 + 0 * errors, "drift": 9e-4 + 0 * errors},
    }
    fig = plots.make_interval_figure(curves, {"coning": 1e-5, "drift": 1e-3})
    coning, drift = fig.axes
    assert coning.get_ylabel() == "coning (rad/s)" and drift.get_ylabel() == "drift (m/s)"
    assert drift.get_xlabel() == "burn-time error (% of the nominal burn time)"
    for ax in (coning, drift):
        lines = {line.get_label(): line for line in ax.get_lines()}
        assert set(lines) == {"burn-aware design", "robust design", "tolerance"}
        np.testing.assert_allclose(lines["robust design"].get_xdata(), 100 * errors)
    low, high = coning.get_ylim()  # from the tolerance to the largest value
    assert 1e-5 / 2 <= low <= 1e-5 and 2e-3 <= high <= 2e-3 * 2


def test_trade_figure_has_units_and_log_axes_over_the_data():
    from spinaxis.controllers.design.robustness import TradePoint

    def point(dispersion, met, coning, drift, cost):
        return TradePoint(
            dispersion=dispersion,
            level=3.0,
            burnouts=(60.0 * (1 - 3 * dispersion), 60.0 * (1 + 3 * dispersion)),
            met=met,
            requested={"coning": 1e-5, "drift": 1e-3},
            tolerances={"coning": 1e-5 if met else coning * 1.1, "drift": 1e-3},
            coning=coning,
            drift=drift,
            pointing=None,
            cost=cost,
            nominal_cost=600.0,
            cost_kind="effort",
            cost_unit="N^2 m^2 s",
        )

    points = [point(0.001, False, 1.3e-4, 9e-4, 7.7e4), point(0.01, True, 9.9e-6, 9.9e-4, 1.6e4)]
    fig = plots.make_trade_figure(points)
    coning, drift, effort = fig.axes
    assert coning.get_ylabel() == "worst coning (rad/s)" and drift.get_ylabel() == "worst drift (m/s)"
    assert effort.get_ylabel() == "effort (N^2 m^2 s)" and effort.get_xlabel().endswith("(%)")
    assert effort.get_xscale() == "log" and coning.get_yscale() == "log"
    low, high = effort.get_xlim()  # 0.1 % to 1 %: one decade and the margins
    assert 0.1 / 2 <= low <= 0.1 and 1.0 <= high <= 2.0
    low, high = coning.get_ylim()  # from the met design's 9.9e-6 to the relaxed 1.3e-4 rad/s
    assert 9.9e-6 / 2 <= low <= 9.9e-6 and 1.3e-4 <= high <= 1.3e-4 * 2
    low, high = effort.get_ylim()  # nominal 600 to robust 7.7e4
    assert 600.0 / 2 <= low <= 600.0 and 7.7e4 <= high <= 7.7e4 * 2
