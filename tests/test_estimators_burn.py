"""The estimators on a burning body (docs/theory/burn.md): synthetic data from the burning
truth model, the kf's transition frozen per step, the spin it holds, and
the keys that only some filters or scenarios accept.

The reference is the burning truth model (:func:`spinaxis.truth.propagate_schedule`
with ``burn=``), and the rocket equation for the axial velocity."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

import spinaxis
from spinaxis import truth
from spinaxis.cli import main
from spinaxis.errors import ScenarioError
from spinaxis.estimators import (
    EstimationProblem,
    KalmanEstimator,
    UnscentedEstimator,
    disperse,
    read_estimates,
    synthesize,
    write_measurements,
)
from spinaxis.estimators.process import BurningTransition
from spinaxis.propulsion import G0
from spinaxis.scenario import DEFAULT_SCENARIO_TOML, loads_scenario

BURN = spinaxis.default_scenario()


def _truth(scenario, t):
    return truth.propagate_schedule(
        scenario.initial.as_tuple(), scenario.body.as_tuple(), scenario.schedule().kernel(), t, burn=scenario.burn()
    )


def test_synth_samples_the_burning_truth() -> None:
    run = synthesize(BURN, seed=4, duration=10.0)
    # Axial velocity: the rocket equation v3 = g0 isp ln(m0 / m); the 3.5 mrad
    # tilt and the coning change it by less than 1e-5 of itself.
    mass = BURN.burn().at(run.measurements.t).mass
    rocket = G0 * BURN.propulsion.isp * np.log(BURN.body.mass / mass)
    np.testing.assert_allclose(run.truth[1:, 8], rocket[1:], rtol=1e-5)
    # The spin rises as D3 falls, against the exit flow's damping.
    assert run.truth[-1, 2] > run.truth[0, 2] * 1.01


def test_disperse_keeps_the_motor_and_moves_the_nozzle() -> None:
    prior = loads_scenario(DEFAULT_SCENARIO_TOML + "[estimator]\nfilter = 'ukf'\nnozzle_sigma = 0.05\n")
    drawn = disperse(prior, seed=3)
    shift = np.subtract(drawn.propulsion.nozzle_distance, prior.propulsion.nozzle_distance)
    assert shift[0] == pytest.approx(shift[1], abs=1e-15) and 0.0 < abs(shift[0]) < 0.25
    assert drawn.propulsion.thrust == prior.propulsion.thrust and drawn.burn() is not None
    # Without a nozzle sigma the motor is the prior's.
    assert disperse(BURN, seed=3).propulsion == BURN.propulsion


def test_kf_predicts_the_burning_truth() -> None:
    """The whole burn (60 s with the tail-off) predicted in 0.05 s steps without
    updates, from the true state with the true torque: the frozen-per-step kf
    follows the burning truth to a small fraction of the sensor noise (gyro
    1e-4 rad/s, attitude 1e-3 rad).  Measured: rates 8e-6 rad/s (the frozen
    steps' O(dt^2), 1e-6 at 0.02 s steps), angles 1.6e-6 rad (small-angle)."""
    kf = KalmanEstimator(BURN)
    t = np.arange(1201) * 0.05
    x = np.empty((t.size, kf.problem.n))
    x[0] = kf.filter.x[:, 0]
    for k in range(1, t.size):
        kf.predict(float(t[k]))
        x[k] = kf.filter.x[:, 0]
    ref = _truth(BURN, t)
    for name, tol in (("p", 2e-5), ("q", 2e-5), ("psi", 5e-6), ("phi", 5e-6)):
        err = np.max(np.abs(x[:, kf.names.index(name)] - getattr(ref, name)))
        assert err < tol, (name, err)


def test_a_step_across_a_thrust_row_is_split_there() -> None:
    kf = KalmanEstimator(BURN)
    model = kf.model
    f, c, _q = model.step(56.99, 57.01)
    f1, c1, _ = model.step(56.99, 57.0)
    f2, c2, _ = model.step(57.0, 57.01)
    np.testing.assert_allclose(f, f2 @ f1, rtol=0, atol=1e-15)
    np.testing.assert_allclose(c, f2 @ c1 + c2, rtol=0, atol=1e-14)
    assert kf.problem.spans(56.99, 57.01) == [(56.99, 57.0, 0), (57.0, 57.01, 0)]


def test_the_known_misalignment_torque_drives_the_prediction() -> None:
    """The thrust's torque (12 kN on a 1.5 mm offset and a 3.5 mrad tilt at
    1.2 m: 18 and -50.4 N m) is in the forcing, not in the torque states."""
    kf = KalmanEstimator(BURN)
    f, c, _q = kf.model.step(0.0, 0.02)
    dyn = [kf.names.index(n) for n in ("p", "q")]
    torque = [kf.names.index(n) for n in ("M1", "M2")]
    # c on the rates = G[:, M] times the misalignment torque, to first order in dt.
    expected = f[np.ix_(dyn, torque)] @ np.array([12000.0 * 0.0015, -12000.0 * 1.2 * 0.0035])
    np.testing.assert_allclose(c[dyn], expected, rtol=2e-3)
    assert np.all(c[torque] == 0.0)


def test_coast_steps_are_cached_per_dt() -> None:
    text = DEFAULT_SCENARIO_TOML.replace("duration = 60.0 ", "duration = 62.0 ")
    kf = KalmanEstimator(loads_scenario(text))
    kf.predict(60.02)
    kf.predict(60.04)
    kf.predict(60.06)
    coast = [key for key in kf.model.cache if key[0] == "coast"]
    assert len(coast) == 1 and coast[0][1] == 2  # after the thrust table's last row


def test_nozzle_sigma_is_refused_where_it_cannot_be_estimated() -> None:
    with pytest.raises(ScenarioError, match=r"estimator\.nozzle_sigma: the kf cannot estimate"):
        KalmanEstimator(BURN, nozzle_sigma=0.1)
    constant = spinaxis.example_scenario("constant-mass")
    with pytest.raises(ScenarioError, match=r"estimator\.nozzle_sigma: needs a \[propulsion\]"):
        EstimationProblem.from_scenario(constant, kind="ukf", nozzle_sigma=0.1)
    with pytest.raises(ScenarioError, match=r"estimator\.nozzle_sigma"):
        loads_scenario(DEFAULT_SCENARIO_TOML + "[estimator]\nnozzle_sigma = -1.0\n").settings(
            spinaxis.estimators.EstimatorSection
        )
    ukf = EstimationProblem.from_scenario(BURN, kind="ukf", nozzle_sigma=0.1)
    assert ukf.names[-1] == "nozzle" and ukf.x0[-1] == 1.2 and ukf.P0[-1, -1] == pytest.approx(0.01)


def test_the_spin_is_the_burning_truths() -> None:
    t = np.linspace(0.0, 60.0, 61)
    spin = EstimationProblem.from_scenario(BURN).spin
    np.testing.assert_allclose(spin.rate(t), _truth(BURN, t).r, rtol=1e-12)
    # Without the motor the spin is the constant r0.
    still = EstimationProblem.from_scenario(dataclasses.replace(BURN, propulsion=None)).spin
    assert still.constant and still.rate(30.0) == BURN.initial.rates[2]


def test_ukf_recovers_the_nozzle_distance() -> None:
    """40 s of the burning default's truth (nozzle 1.2 m at ignition, 1.1 m at
    burnout) with the default sensors: 50 Hz gyro (1e-4 rad/s) and 10 Hz
    attitude (1e-3 rad).  The prior starts 10 % off (1.32 m, the burnout
    value shifted with it to 1.21 m) with a 0.2 m sigma; the ukf, estimating
    the nozzle distance with the torques, ends within 2 % (24 mm) of the
    truth, and within 3 of its own sigmas (about 6 mm)."""
    run = synthesize(BURN, seed=5, duration=40.0)
    motor = dataclasses.replace(BURN.propulsion, nozzle_distance=(1.32, 1.21))
    prior = dataclasses.replace(BURN, propulsion=motor)
    est = UnscentedEstimator(prior, nozzle_sigma=0.2).run(run.measurements)
    value, sigma = est.value("nozzle")[-1], est.sigma("nozzle")[-1]
    assert abs(value - 1.2) < 0.02 * 1.2, (value, sigma)
    assert abs(value - 1.2) < 3.0 * sigma and sigma < 0.01, (value, sigma)
    assert est.names == ("p", "q", "psi", "phi", "M1", "M2", "nozzle")


# -- the commands on a burning scenario ------------------------------------------


def test_synth_and_estimate_commands_on_a_burn(tmp_path, capsys) -> None:
    scenario = tmp_path / "burn.toml"
    scenario.write_text(
        DEFAULT_SCENARIO_TOML.replace("duration = 60.0 ", "duration = 4.0 ") + "[estimator]\nnozzle_sigma = 0.05\n",
        encoding="utf-8",
    )
    meas = tmp_path / "m.csv"
    assert main(["synth", str(scenario), "--seed", "2", "--disperse", "--out", str(meas)]) == 0
    drawn = re.search(r"nozzle distance = ([0-9.]+) m", capsys.readouterr().out)
    assert drawn and abs(float(drawn.group(1)) - 1.2) < 0.25  # 5 sigma of the prior
    est = tmp_path / "e.csv"
    assert main(["estimate", str(meas), "--scenario", str(scenario), "--filter", "ukf", "--out", str(est)]) == 0
    assert "nozzle = " in capsys.readouterr().out
    header = est.read_text(encoding="utf-8").splitlines()[0].split(",")
    names = ["p", "q", "psi", "phi", "M1", "M2", "nozzle"]
    assert header == ["t", *names, "lam", *(f"sd_{n}" for n in names), "sd_lam", "nis"]
    # The kf on the same burn: the header of a constant-mass run.
    kf_est = tmp_path / "kf.csv"
    assert main(["estimate", str(meas), "--out", str(kf_est)]) == 0
    header = kf_est.read_text(encoding="utf-8").splitlines()[0].split(",")
    names = ["p", "q", "psi", "phi", "M1", "M2"]
    assert header == ["t", *names, *(f"sd_{n}" for n in names), "nis"]
    assert len(read_estimates(kf_est)["t"]) == 201


@pytest.mark.parametrize(
    ("extra", "reason"),
    [
        ("nozzle_sigma = -0.1\n", "estimator.nozzle_sigma: "),
        ("nozzle_sigma = 0.1\n", "estimator.nozzle_sigma: the kf cannot estimate the nozzle distance"),
    ],
)
def test_a_bad_nozzle_sigma_exits_2_naming_the_key(tmp_path, capsys, extra, reason) -> None:
    scenario = tmp_path / "burn.toml"
    scenario.write_text(
        DEFAULT_SCENARIO_TOML.replace("duration = 60.0 ", "duration = 0.2 ") + "[estimator]\n" + extra,
        encoding="utf-8",
    )
    meas = tmp_path / "m.csv"
    write_measurements(synthesize(BURN, seed=1, duration=0.2).measurements, meas)
    assert main(["estimate", str(meas), "--scenario", str(scenario), "--out", str(tmp_path / "e.csv")]) == 2
    err = capsys.readouterr().err
    assert reason in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    ("a", "dt", "frozen", "tol"),
    [
        (30.0, 0.02, False, 5e-6),  # the burn's closed form
        (57.0, 0.05, False, 5e-6),  # the tail-off
        (30.0, 0.005, True, 5e-6),  # too short for it: the frozen linear model
        (57.0 - 1e-9, 1e-9, True, 1e-4),  # a sliver before a thrust row
    ],
)
def test_the_ukf_transition_of_a_burn_follows_the_truth(a, dt, frozen, tol) -> None:
    """Three sigma-point-like states with different lam, torques and nozzle
    distances over one piece, against the burning truth model (rtol 1e-12):
    the error as a fraction of the piece's motion of each state (the truth's
    small-angle nonlinearity is below 1e-6 of it here)."""
    problem = EstimationProblem.from_scenario(BURN, kind="ukf", lam_sigma=50.0, nozzle_sigma=0.1)
    transition = BurningTransition(problem)
    x4 = np.array([[0.01, 0.005, 1e-3, -5e-4], [-0.004, 0.008, 0.0, 2e-3], [0.0, -0.01, -1e-3, 0.0]])
    torque = np.array([[0.0, 0.0], [5.0, -3.0], [-8.0, 2.0]])
    lam = np.array([0.0, 40.0, -60.0])
    shift = np.array([0.0, 0.08, -0.1])
    got = transition.propagate(x4, torque, lam, shift, a, a + dt, (0.0,) * 6)
    assert transition.short(a, a + dt) is frozen and transition.frozen_pieces == int(frozen)
    r = problem.spin.rate(a)
    for i in range(3):
        motor = dataclasses.replace(BURN.burn(), le0=1.2 + shift[i], le_bo=1.1 + shift[i])
        body = (*BURN.body.as_tuple()[:3], lam[i], BURN.body.mass)
        state = (x4[i, 0], x4[i, 1], r, x4[i, 2], x4[i, 3], *(0.0,) * 7)
        load = (torque[i, 0], torque[i, 1], 0.0, 0.0, 0.0, 0.0)
        ref = truth.propagate_schedule(state, body, [(a, a + dt, load)], [a + dt], burn=motor, rtol=1e-12, atol=1e-15)
        ref4 = np.array([ref.p[0], ref.q[0], ref.psi[0], ref.phi[0]])
        motion = np.abs(ref4 - x4[i]).max()
        # Plus the round-off of the state itself (the sliver moves it by 1e-11).
        bound = tol * motion + 1e-13 * np.abs(x4[i]).max()
        assert np.abs(got[i] - ref4).max() < bound, (i, np.abs(got[i] - ref4) / motion)
