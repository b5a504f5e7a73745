"""Closed loop on a burning plant: the [truth] motor, the burning predictor, the horizon past the end.

The reference is the burning truth model (:func:`spinaxis.truth.propagate_schedule`
with ``burn=``).  The acceptance scenario is the burning default with a
plant that burns differently from the model: its transverse inertias 3 % off
at ignition (D1 +3 %, D2 -3 %) and at burnout (875 and 825 instead of
850 kg m^2), an unknown disturbance torque of 2.7 N m, sensor noise and the
1 Hz velocity sensor of ``tests/test_closedloop.py``.
"""

from __future__ import annotations

import numpy as np
import pytest
from clirun import run_cli
from test_closedloop import VELOCITY_SENSOR

import spinaxis
from spinaxis import analytic, truth
from spinaxis.controllers.feedback import ClosedLoop, closed_loop
from spinaxis.controllers.feedback.horizon import REGULATED_STATE, ModelGrid
from spinaxis.controllers.feedback.mpc import CondensedPredictor, MPCController
from spinaxis.controllers.feedback.plant import truth_plant
from spinaxis.controllers.feedback.regulation import Regulation
from spinaxis.controllers.feedback.settings import PROPULSION_KEYS
from spinaxis.errors import ScenarioError
from spinaxis.scenario import CONSTANT_MASS_TOML, DEFAULT_SCENARIO_TOML, loads_scenario
from spinaxis.trajectory import metrics_from_state

SEED = 1
SCALES = (1e-4, 1e-3, 1e-2, 20.0)  # the [loop] defaults: rad/s, rad, m/s, N m
PERIOD = 0.2  # s, the default 5 Hz
BURN_MISMATCH = (
    DEFAULT_SCENARIO_TOML
    + """
[truth]
inertia = [1030.0, 970.0, 1600.0]
inertia_burnout = [875.0, 825.0, 1400.0]
torque = [2.7, 0.0, 0.0]
"""
    + VELOCITY_SENSOR
)
#: The truth burning 3 % longer at the same impulse (the burn-time dispersion of docs/theory/burn.md, e = 0.03).
LONGER = "[[0.0, 11650.485436893203], [58.71, 11650.485436893203], [61.8, 0.0]]"
#: That plant flown to 65 s: both motors are out at the end (the model at 60 s, the plant at 61.8 s),
#: and the kf lets its torque estimate walk (0.1 N m/sqrt(s)), since the unknown torque now changes
#: with the two thrust curves.
LONGER_BURN = (
    DEFAULT_SCENARIO_TOML.replace("duration = 60.0", "duration = 65.0")
    + f"""
[truth]
inertia = [1030.0, 970.0, 1600.0]
torque = [2.7, 0.0, 0.0]
thrust = {LONGER}
"""
    + VELOCITY_SENSOR
    + "torque_walk = 0.1\n"
)


@pytest.fixture(scope="module")
def mismatch():
    return loads_scenario(BURN_MISMATCH)


@pytest.fixture(scope="module")
def runs(mismatch):
    return {kind: closed_loop(mismatch, kind, seed=SEED) for kind in ("mpc", "lqr")}


# -- the [truth] motor ----------------------------------------------------------


def test_truth_motor_keys_change_only_the_plant():
    sc = loads_scenario(DEFAULT_SCENARIO_TOML + f"[truth]\nthrust = {LONGER}\nnozzle_distance = [1.08, 0.99]\n")
    plant = truth_plant(sc)
    expected = sc.propulsion.with_burn_time(0.03)
    np.testing.assert_allclose(plant.propulsion.thrust, expected.thrust, rtol=1e-12)
    assert plant.propulsion.total_impulse() == pytest.approx(sc.propulsion.total_impulse(), rel=1e-12)
    assert plant.propulsion.nozzle_distance == (1.08, 0.99)
    assert plant.propulsion.isp == sc.propulsion.isp and plant.propulsion.thrust_tilt == sc.propulsion.thrust_tilt
    assert sc.propulsion.nozzle_distance == (1.2, 1.1)  # the model keeps its motor
    assert plant.burn.le0 == 1.08 and sc.burn().le0 == 1.2


BAD_MOTOR = [
    ("thrust = [[0.0, 1.0], [0.0, 2.0]]", "truth.thrust"),
    ("thrust = [[0.0, -1.0], [1.0, 2.0]]", "truth.thrust"),
    ("isp = -290.0", "truth.isp"),
    ("inertia_burnout = [100.0, 100.0, 900.0]", "truth.inertia_burnout"),
    ("nozzle_distance = [1.2]", "truth.nozzle_distance"),
    ("exit_radius2 = -0.05", "truth.exit_radius2"),
    ("thrust_offset = [0.0, 0.0, 1.0]", "truth.thrust_offset"),
    ('thrust_tilt = ["a", 0.0]', "truth.thrust_tilt"),
]


def test_every_motor_key_has_a_bad_input_case():
    assert {field.removeprefix("truth.") for _line, field in BAD_MOTOR} == set(PROPULSION_KEYS)


@pytest.mark.parametrize("line, field", BAD_MOTOR)
def test_bad_truth_motor_key_names_the_field(tmp_path, line, field):
    text = DEFAULT_SCENARIO_TOML + f"[truth]\n{line}\n"
    with pytest.raises(ScenarioError) as err:
        loads_scenario(text)
    assert err.value.field == field
    _assert_cli_refuses(tmp_path, text, field)


@pytest.mark.parametrize(
    "text, field",
    [
        (CONSTANT_MASS_TOML + "[truth]\nisp = 250.0\n", "truth.isp"),  # no [propulsion] to override
        (DEFAULT_SCENARIO_TOML + "[truth]\nisp = 20.0\n", "truth.isp"),  # burns more than the mass
        (DEFAULT_SCENARIO_TOML + "[truth]\nthrust = [[0.0, 1e6], [60.0, 1e6]]\n", "truth.thrust"),
    ],
)
def test_truth_motor_the_plant_cannot_carry_is_refused(tmp_path, text, field):
    scenario = loads_scenario(text)  # each table is valid on its own
    with pytest.raises(ScenarioError) as err:
        ClosedLoop(scenario, "none")
    assert err.value.field == field
    _assert_cli_refuses(tmp_path, text, field)


def _assert_cli_refuses(tmp_path, text, field):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    command = [
        "closed-loop",
        str(path),
        "--quiet",
        "--out",
        str(tmp_path / "r.csv"),
        "--summary",
        str(tmp_path / "s.json"),
    ]
    proc = run_cli(*command, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert field in proc.stderr and proc.stderr.count("\n") == 1


def test_the_plant_flies_its_own_burn():
    sc = loads_scenario(
        DEFAULT_SCENARIO_TOML.replace("duration = 60.0", "duration = 4.0") + f"[truth]\nthrust = {LONGER}\n"
    )
    res = closed_loop(sc, "none", seed=SEED, uncontrolled=False)
    edges = res.control_times
    sched = [(float(a), float(b), res.truth_schedule[0][2]) for a, b in zip(edges[:-1], edges[1:])]
    state0 = tuple(res.truth[0])
    plant = truth.propagate_schedule(state0, res.truth_body, sched, res.t, burn=res.truth_burn).stack()
    np.testing.assert_allclose(res.truth, plant, rtol=0, atol=1e-12 * np.abs(plant).max())
    model = truth.propagate_schedule(state0, res.truth_body, sched, res.t, burn=sc.burn()).stack()
    assert abs(model[-1, 8] - res.truth[-1, 8]) > 0.5  # m/s: 3 % less thrust over 4 s, not the model's


# -- the burning predictor ------------------------------------------------------


def _truth_horizon(grid, body, burn, k, z, md, u, count):
    """The regulated state at the end of each segment, by the burning truth (velocity in inertial axes)."""
    r, theta = grid.spin(k)
    state = (z[0], z[1], r, z[2], z[3], theta, z[4], z[5], 0.0, 0.0, 0.0, 0.0)
    end = grid.duration
    sched = []
    for j in range(count):
        a = (k + j) * PERIOD
        inside = a < end - 1e-9
        torque = (md[0] + u[2 * j], md[1] + u[2 * j + 1]) if inside else (0.0, 0.0)
        sched.append((a, a + PERIOD, (*torque, 0.0, 0.0, 0.0, 0.0)))
    times = np.array([b for _a, b, _ld in sched])
    x = truth.propagate_schedule(state, body, sched, times, burn=burn).stack()
    return x[:, list(REGULATED_STATE)]


@pytest.mark.parametrize("k", [50, 280, 295])  # s: 10 (full thrust), 56 (across the tail-off), 59 (past the end)
def test_horizon_predictor_is_the_burning_truth(k):
    sc = spinaxis.default_scenario()
    body, burn = sc.body.as_tuple(), sc.burn()
    grid = ModelGrid(body, sc.initial.as_tuple(), sc.schedule().kernel(), burn, PERIOD)
    rng = np.random.default_rng(SEED)
    z = np.r_[1e-3 * rng.standard_normal(4), 0.1 * rng.standard_normal(2)]
    md, u = rng.standard_normal(2), 20.0 * rng.standard_normal(42)
    hz = grid.horizon(k, 21)
    u = u * np.repeat(hz.active, 2)  # the torquers stop at the end of the run
    predicted = (hz.c + hz.Js @ z + hz.Jd @ md + hz.Ju @ u).reshape(21, 6)
    reference = _truth_horizon(grid, body, burn, k, z, md, u, 21)
    # Stated tolerance, against each quantity's size over the horizon: 1e-4 (the small-angle limit of the
    # attitude, docs/theory/burn.md; rates and velocity are closer, 1e-8 and 1e-5).
    scale = np.abs(reference).max(axis=0)
    np.testing.assert_array_less(np.abs(predicted - reference).max(axis=0), 1e-4 * scale)
    if k == 295:
        assert hz.active.tolist() == [True] * 5 + [False] * 16


def test_horizon_inside_a_constant_mass_run_is_the_seed_closed_form():
    sc = spinaxis.example_scenario("constant-mass")
    body, sched = sc.body.as_tuple(), sc.schedule().kernel()
    grid = ModelGrid(body, sc.initial.as_tuple(), sched, None, PERIOD)
    hz = grid.horizon(0, 20)  # from theta = 0: the frame of the seed predictor
    old = CondensedPredictor(body, sc.initial.rates[2], sched[0][2][3:], PERIOD, 20)
    rows = np.add.outer(12 * np.arange(20), np.array(REGULATED_STATE)).ravel()
    np.testing.assert_allclose(hz.c, old.c[rows], rtol=0, atol=1e-14)
    np.testing.assert_allclose(hz.Js, old.Js[rows][:, :6], rtol=0, atol=1e-12)
    np.testing.assert_allclose(hz.Ju, old.Ju[rows], rtol=0, atol=1e-15)
    np.testing.assert_allclose(hz.Jd, old.Jd[rows], rtol=0, atol=1e-15)


def test_past_the_end_the_model_coasts_and_its_force_velocity_stops():
    sc = spinaxis.example_scenario("constant-mass")
    reg = Regulation(sc.body.as_tuple(), sc.initial.as_tuple(), sc.schedule().kernel(), SCALES, period=PERIOD)
    grid = reg.model
    inside, past = grid.segment(grid.last_active), grid.segment(grid.last_active + 1)
    assert inside.active and not past.active
    np.testing.assert_array_equal(past.B, 0.0)
    np.testing.assert_array_equal(past.c, 0.0)  # no force, no torque: nothing moves from rest
    assert np.abs(inside.c[4:]).max() > 1e-3  # m/s: 42 N over 0.2 s inside the run
    assert reg.force_velocity(70.0) == reg.force_velocity(60.0)
    assert grid.force_velocity(65.0) == grid.force_velocity(60.0)
    # The grid's quadrature of w_f is the regulation's closed form (to 1e-9 of it).
    for t in (33.3, 60.0):
        assert abs(grid.force_velocity(t) - reg.force_velocity(t)) < 1e-9 * abs(reg.force_velocity(t))


# -- the horizon past the end, before and after -----------------------------------


def _fly_exact_state(scenario, past_end, plant):
    """The MPC at 5 Hz with the one-period delay on the exact state and disturbance; terminal metrics."""
    body, burn = scenario.body.as_tuple(), scenario.burn()
    s0, sched = np.array(scenario.initial.as_tuple()), scenario.schedule().kernel()
    load = sched[0][2]
    reg = Regulation(body, s0, sched, SCALES, burn=burn, period=PERIOD)
    mpc = MPCController(reg, [50.0, 50.0], PERIOD, 20, True, past_end=past_end)
    x, pending = s0.copy(), np.zeros(2)
    for k in range(int(round(scenario.duration / PERIOD))):
        t = k * PERIOD
        applied, pending = pending, np.clip(mpc.command(t, x, load[:2], pending), -50.0, 50.0)
        seg = [(t, t + PERIOD, (load[0] + applied[0], load[1] + applied[1], *load[2:]))]
        if plant == "model":
            x = np.array(analytic.final_state(tuple(x), body, seg, burn=burn), dtype=float)
        else:
            x = truth.propagate_schedule(tuple(x), body, seg, np.array([t + PERIOD]), burn=burn).stack()[-1]
    return metrics_from_state(s0, x, body)


def test_consistent_horizon_on_the_exact_linear_plant():
    # Constant mass, the plant is the model's closed form: the held horizon (force on past the end,
    # drift reference stopped) leaves 2.1e-5 rad/s of coning; the consistent one nulls it.
    sc = spinaxis.example_scenario("constant-mass")
    held, coast = (_fly_exact_state(sc, past_end, "model") for past_end in ("hold", "coast"))
    assert 1.5e-5 < held["coning"] < 3e-5
    assert coast["coning"] < 1e-7 and held["coning"] > 100.0 * coast["coning"]
    assert coast["drift"] < held["drift"] < 3e-3


def test_consistent_horizon_on_the_burning_truth():
    sc = spinaxis.default_scenario()
    held, coast = (_fly_exact_state(sc, past_end, "truth") for past_end in ("hold", "coast"))
    assert coast["coning"] < 1e-7 and held["coning"] > 10.0 * coast["coning"]
    assert coast["drift"] < 1e-2


# -- acceptance on the mismatched burning plant ---------------------------------


def test_mpc_nulls_coning_and_drift_on_a_plant_that_burns_differently(runs):
    res = runs["mpc"]
    assert res.reduction.coning >= 100.0, res.metrics
    assert res.reduction.drift >= 30.0, res.metrics
    assert res.truth_body[:3] == (1030.0, 970.0, 1600.0) and res.truth_burn.inertia_bo[:2] == (875.0, 825.0)


def test_lqr_designed_at_ignition_controls_the_burn_but_not_to_100x(runs):
    # One design frozen at ignition: the spin rises 13 % and the transverse inertia falls 15 % through
    # the burn, and the piecewise-constant torque cannot follow the tail-off's ramp without a model of it.
    # Stated tolerance of what it reaches: 30x on coning and drift (measured 46x and 3700x).
    res = runs["lqr"]
    assert res.reduction.coning >= 30.0 and res.reduction.drift >= 30.0, res.metrics
    assert res.metrics.coning > runs["mpc"].metrics.coning
    assert res.lqr.stable


@pytest.mark.parametrize("kind, coning", [("mpc", 100.0), ("lqr", 30.0)])
def test_closed_loop_on_a_plant_that_burns_three_percent_longer(kind, coning):
    # Stated tolerances: 100x (MPC) and 30x (LQR, designed at ignition) on coning, 30x on drift
    # (measured 111x and 316x for the MPC, 64x and 540x for the LQR).  Flown only to the model's
    # burnout (60 s) the plant still thrusts 6.8 kN at the end and no controller reduces the coning.
    res = closed_loop(loads_scenario(LONGER_BURN), kind, seed=SEED)
    assert res.reduction.coning >= coning and res.reduction.drift >= 30.0, res.metrics
    assert res.truth_burn.burnout == pytest.approx(61.8) and res.truth_burn.total_impulse == pytest.approx(
        loads_scenario(LONGER_BURN).burn().total_impulse, rel=1e-12
    )


def test_mpc_statistics_and_plant_on_the_burning_default(runs):
    res = runs["mpc"]
    assert res.mpc.solves == res.periods == 300
    saved = res.to_dict()
    assert saved["truth_body"] == [1030.0, 970.0, 1600.0, 0.0, 1200.0] and saved["truth_torque"] == [2.7, 0.0, 0.0]
    # The nutation is taken with the plant's inertias at the end of the run (burnout).
    final = res.truth_burn.at(res.duration)
    body_end = (final.inertia[0], final.inertia[1], final.inertia[2], 0.0, final.mass)
    assert res.metrics.nutation == pytest.approx(metrics_from_state(res.truth[0], res.truth[-1], body_end)["nutation"])


def test_cli_flies_the_burning_default(tmp_path):
    out, summary = tmp_path / "run.csv", tmp_path / "summary.json"
    proc = run_cli("closed-loop", "--quiet", "--out", str(out), "--summary", str(summary), timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "closed loop (mpc), 300 periods at 5 Hz" in proc.stdout
    import json

    data = json.loads(summary.read_text())
    assert data["reduction"]["coning"] >= 100.0 and data["controller_summary"]["solves"] == 300
