"""Closed loop: truth plant with mismatch, kf, MPC / LQR / open loop, actuators.

Every run is seeded. The "mismatch" scenario is the default scenario with the
plant's inertias 3 % off the model (D1 +3 %, D2 -3 %, D3 +3 %), its
disturbance torque 15 % off (20.7 instead of 18 N m) and sensor noise; it
adds a 1 Hz transverse velocity sensor (ranging/GNSS, 0.01 m/s), because with
attitude and gyro alone the terminal drift is limited by the integrated
attitude noise to about 0.02 m/s (docs/guide/closed-loop.md, "Measured").
"""

from __future__ import annotations

import numpy as np
import pytest
from clirun import run_cli

from spinaxis import analytic, truth
from spinaxis.controllers.feedback import closed_loop
from spinaxis.controllers.feedback.actuators import Actuators
from spinaxis.controllers.feedback.io import read_run, write_run, write_summary
from spinaxis.controllers.feedback.lqr import design_lqr
from spinaxis.controllers.feedback.mpc import CondensedPredictor
from spinaxis.controllers.feedback.regulation import Regulation
from spinaxis.errors import ModelError, ScenarioError
from spinaxis.scenario import CONSTANT_MASS_TOML, loads_scenario

#: The 1 Hz transverse velocity sensor and the kf's velocity state.
VELOCITY_SENSOR = """
[sensors]
velocity_rate = 1.0
velocity_noise = 0.01
[estimator]
velocity = true
velocity_sigma = 0.01
"""
MISMATCH = (
    CONSTANT_MASS_TOML + "\n[truth]\ninertia = [1030.0, 970.0, 1648.0]\ntorque = [20.7, 0.0, 0.0]" + VELOCITY_SENSOR
)
SEED = 1


@pytest.fixture(scope="module")
def scenario():
    return loads_scenario(MISMATCH)


@pytest.fixture(scope="module")
def runs(scenario):
    return {kind: closed_loop(scenario, kind, seed=SEED) for kind in ("mpc", "lqr", "open")}


@pytest.mark.parametrize("kind", ["mpc", "lqr"])
def test_feedback_nulls_coning_and_drift_under_mismatch(runs, kind):
    res = runs[kind]
    assert res.reduction.coning >= 100.0, res.metrics
    assert res.reduction.drift >= 30.0, res.metrics
    # The plant really is not the model.
    s = res.summary
    assert s["truth_body"][:3] == [1030.0, 970.0, 1648.0]
    assert s["truth_torque"] == [20.7, 0.0, 0.0]


def test_open_loop_is_measurably_worse_than_mpc(runs):
    mpc, opened = runs["mpc"].metrics, runs["open"].metrics
    assert opened.coning > 10.0 * mpc.coning
    assert opened.drift > 2.0 * mpc.drift


@pytest.mark.parametrize("kind", ["mpc", "lqr"])
def test_on_off_thrusters_meet_the_looser_tolerance(scenario, kind):
    # Stated tolerance for on-off torquers (0.5 N m s bit, PWM): 10x below uncontrolled.
    res = closed_loop(scenario, kind, seed=SEED, min_impulse=0.5)
    assert res.reduction.coning >= 10.0 and res.reduction.drift >= 10.0, res.metrics
    levels = np.unique(np.abs(res.applied[:-1]).round(9))
    assert set(levels) <= {0.0, 50.0}  # on-off only


def test_controller_disabled_reproduces_the_uncontrolled_truth(scenario):
    res = closed_loop(scenario, "none", seed=SEED, uncontrolled=False)
    assert not res.applied.any() and not res.command.any()
    # The uncontrolled plant over the same segments (restarted at each control period).
    edges = res.control_times
    sched = [(float(a), float(b), res.truth_schedule[0][2]) for a, b in zip(edges[:-1], edges[1:])]
    ref = truth.propagate_schedule(tuple(res.truth[0]), res.truth_body, sched, res.t).stack()
    np.testing.assert_allclose(res.truth, ref, rtol=0, atol=1e-12 * np.maximum(1.0, np.abs(ref)).max())
    # And one uninterrupted integration, to the integrator's tolerance.
    one = truth.propagate_schedule(tuple(res.truth[0]), res.truth_body, res.truth_schedule, res.t).stack()
    assert np.max(np.abs(one[:, :5] - res.truth[:, :5])) < 1e-8


def test_lqr_gain_stabilises_the_linear_model_and_the_plant(scenario, runs):
    reg = Regulation(
        scenario.body.as_tuple(), scenario.initial.as_tuple(), scenario.schedule().kernel(), (1e-4, 1e-3, 1e-2, 20.0)
    )
    design = design_lqr(reg, 0.2)
    eig = np.linalg.eigvals(design.A - design.B @ design.K)  # independent of control's own poles
    assert np.all(eig.real < 0.0)
    np.testing.assert_allclose(np.sort_complex(eig), np.sort_complex(design.poles), rtol=1e-8)
    assert np.max(np.abs(design.discrete_poles)) < 1.0
    lqr = runs["lqr"].lqr
    assert lqr.poles.shape == (6,) and lqr.poles.dtype.kind == "c" and lqr.stable
    np.testing.assert_allclose(np.sort_complex(lqr.poles), np.sort_complex(design.poles), rtol=1e-8)
    assert lqr.discrete_margins["M1"].phase_margin_deg > 20.0
    # Truth plant: coning decays from its initial 1.1e-2 rad/s and stays down.
    x = runs["lqr"].truth
    coning = np.hypot(x[:, 0], x[:, 1])
    assert coning[-1] < 1e-2 * coning[0]
    assert np.max(coning[x.shape[0] // 2 :]) < 1e-3 * 5


def test_mpc_predictor_is_the_closed_form(scenario):
    body = scenario.body.as_tuple()
    force = scenario.schedule().kernel()[0][2][3:]
    pred = CondensedPredictor(body, 6.2832, force, 0.2, 5)
    rng = np.random.default_rng(3)
    s10 = np.r_[1e-3 * rng.standard_normal(4), rng.standard_normal(6)]
    md, u = rng.standard_normal(2), 10 * rng.standard_normal(10)
    X = pred.predict(s10, md, u)
    state = (s10[0], s10[1], 6.2832, s10[2], s10[3], 0.0, *s10[4:])
    sched = [(0.2 * j, 0.2 * (j + 1), (md[0] + u[2 * j], md[1] + u[2 * j + 1], 0.0, *force)) for j in range(5)]
    ref = np.array(analytic.propagate_schedule(state, body, sched, 0.2 * np.arange(1, 6)))
    np.testing.assert_allclose(X, ref, rtol=1e-9, atol=1e-12)


def test_pwm_preserves_the_impulse_and_drops_pulses_below_the_bit():
    act = Actuators([50.0, 50.0], 0.2, min_impulse=0.5)
    pieces = act.pieces([20.0, -1.0], 1.0)  # M2: 0.2 N m s < 0.5 N m s bit
    impulse = sum((b - a) * m for a, b, m in pieces)
    np.testing.assert_allclose(impulse, [4.0, 0.0], atol=1e-12)
    assert pieces[0][0] == 1.0 and abs(pieces[-1][1] - 1.2) < 1e-15
    np.testing.assert_allclose(Actuators([50.0, 0.0], 0.2).saturate([80.0, 3.0]), [50.0, 0.0])
    with pytest.raises(ModelError, match="non-finite"):
        act.saturate([np.nan, 0.0])
    with pytest.raises(ModelError, match="min_impulse"):
        Actuators([50.0, 50.0], 0.2, min_impulse=20.0)


def test_run_csv_replays_the_plant(tmp_path, runs, scenario):
    res = runs["mpc"]
    path = write_run(res, tmp_path / "run.csv")
    data = read_run(path)
    assert list(data)[:13] == ["t", "p", "q", "r", "psi", "phi", "theta", "vx", "vy", "vz", "x", "y", "z"]
    assert list(data)[-4:] == ["cmd_M1", "cmd_M2", "app_M1", "app_M2"]
    assert any(c.startswith("est_") for c in data)
    t = data["t"]
    load = res.truth_schedule[0][2]
    sched = [
        (t[k], t[k + 1], (load[0] + data["app_M1"][k], load[1] + data["app_M2"][k], *load[2:]))
        for k in range(t.size - 1)
    ]
    state0 = tuple(data[c][0] for c in ("p", "q", "r", "psi", "phi", "theta", "vx", "vy", "vz", "x", "y", "z"))
    final = truth.propagate_schedule(state0, res.truth_body, sched, t[-1:]).stack()[-1]
    np.testing.assert_allclose(final[:2], res.truth[-1, :2], atol=1e-8)
    np.testing.assert_allclose(final[6:8], res.truth[-1, 6:8], atol=1e-7)
    import json

    summary = json.loads(write_summary(res, tmp_path / "s.json").read_text())
    for key in ("terminal", "uncontrolled", "control_effort_Nms", "peak_torque_Nm", "nees_final", "controller_summary"):
        assert key in summary
    assert summary["controller_summary"]["solve_time_median_s"] > 0.0
    assert summary["controller_summary"]["solve_time_median_s"] == res.mpc.solve_time_median_s


@pytest.mark.parametrize(
    "section, field",
    [
        ('[loop]\ncontroller = "pid"\n', "loop.controller"),
        ("[loop]\ncontrol_rate = -5.0\n", "loop.control_rate"),
        ("[loop]\nhorizon = 0\n", "loop.horizon"),
        ('[loop]\nmin_impulse = "big"\n', "loop.min_impulse"),
        ("[truth]\ninertia = [1.0, 1.0, 5.0]\n", "truth.inertia"),
        ("[truth]\ntorque = [1.0, 2.0]\n", "truth.torque"),
        ("[truth]\nmass = 3.0\n", "truth.mass"),
    ],
)
def test_bad_loop_and_truth_input_names_the_field(tmp_path, section, field):
    with pytest.raises(ScenarioError) as err:
        loads_scenario(CONSTANT_MASS_TOML + section)
    assert err.value.field == field
    path = tmp_path / "bad.toml"
    path.write_text(CONSTANT_MASS_TOML + section)
    proc = run_cli("closed-loop", str(path), "--out", str(tmp_path / "r.csv"), "--summary", str(tmp_path / "s.json"))
    assert proc.returncode == 2
    assert field in proc.stderr and proc.stderr.count("\n") == 1


def test_closed_loop_keyword_overrides_are_validated(scenario):
    with pytest.raises(ScenarioError) as err:
        closed_loop(scenario, "lqr", control_rate=0.0)
    assert err.value.field == "loop.control_rate"


def test_a_control_period_longer_than_the_run_names_the_rate(scenario):
    with pytest.raises(ScenarioError) as err:
        closed_loop(scenario, "lqr", control_rate=0.01)  # 100 s for a 60 s run
    assert err.value.field == "loop.control_rate" and "longer than time.duration" in err.value.reason


def test_default_sensors_drift_is_noise_limited_but_controlled():
    # Without a velocity sensor the drift is dead-reckoned from the attitude
    # estimate; stated tolerance there: 10x below uncontrolled (coning 100x).
    sc = loads_scenario(CONSTANT_MASS_TOML + "[truth]\ninertia = [1030.0, 970.0, 1648.0]\ntorque = [20.7, 0.0, 0.0]\n")
    res = closed_loop(sc, "lqr", seed=SEED)
    assert res.reduction.coning >= 100.0 and res.reduction.drift >= 10.0, res.metrics


def test_a_run_that_cannot_fit_in_memory_is_refused_before_it_starts(scenario, monkeypatch):
    # 60 s at 50 + 10 Hz of samples and 5 Hz of control: about 3900 rows, some 14 MB; allow 1 MB.
    monkeypatch.setenv("SPINAXIS_MEMORY_LIMIT", "1M")
    with pytest.raises(ScenarioError) as err:
        closed_loop(scenario, "lqr")
    assert err.value.field == "time.duration" and "memory" in err.value.reason
