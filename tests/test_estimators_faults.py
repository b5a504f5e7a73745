"""Estimators that are never silently wrong: telemetry faults, configured
sensors, the small-angle validity guard, non-finite estimates and memory.

Every record is synthesised from the truth model with a fixed seed; the
faults are injected into it by hand: a gap of 5 s without any sample, rows
that repeat a time stamp (with their own noise), and 10-sigma outliers on
the gyro and on the attitude sensor.  The filters must bridge the gap by
prediction, fuse repeated rows one after the other, gate the outliers out
(counting them), and keep their error inside their own 3-sigma band.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import spinaxis
from spinaxis.cli import main
from spinaxis.errors import ModelError, ScenarioError, ValidityWarning
from spinaxis.estimators import (
    REQUIRED_COLUMNS,
    KalmanEstimator,
    Measurements,
    SyntheticRun,
    UnscentedEstimator,
    estimate,
    synthesize,
    truth_states,
)
from spinaxis.estimators.io import write_measurements
from spinaxis.estimators.measurement import FUSED_COLUMNS
from spinaxis.scenario import CONSTANT_MASS_TOML, loads_scenario

#: 20 s of the constant-mass example: the prior is the truth's mean (torque 18 +- 20 N m).
SCENARIO = loads_scenario(CONSTANT_MASS_TOML.replace("duration = 60.0 ", "duration = 20.0 "))
GYRO_NOISE, ATTITUDE_NOISE = 1e-4, 1e-3  # [sensors] defaults, rad/s and rad
SEED = 11
GAP = (8.0, 13.0)  # s, no sample at all
REPEATED = (3.0, 15.0, 16.4)  # s, each row repeated with its own noise
GYRO_OUTLIERS = (4.02, 6.5, 14.02, 17.3)  # s, gyro_p += 10 sigma
ATTITUDE_OUTLIERS = (5.0, 16.0)  # s, att_psi -= 10 sigma
CHECKED = ("p", "q", "psi", "phi", "M1", "M2")


def _faulty_record():
    """The synthetic run with the faults injected; its truth at the new rows."""
    run = synthesize(SCENARIO, seed=SEED)
    meas, truth = run.measurements, run.truth
    rng = np.random.default_rng(SEED + 1)
    keep = ~((meas.t >= GAP[0]) & (meas.t < GAP[1]))
    t = list(meas.t[keep])
    data = {c: list(meas.column(c)[keep]) for c in meas.columns}
    states = list(truth[keep])
    for stamp in sorted(REPEATED, reverse=True):
        k = t.index(stamp)
        t.insert(k + 1, stamp)
        states.insert(k + 1, states[k])
        for c in data:
            value = data[c][k]
            if np.isfinite(value):
                noise = GYRO_NOISE if c.startswith("gyro") else ATTITUDE_NOISE
                value = value + noise * rng.standard_normal()  # a second, independent reading
            data[c].insert(k + 1, value)
    t = np.array(t)
    for stamp in GYRO_OUTLIERS:
        data["gyro_p"][int(np.flatnonzero(t == stamp)[0])] += 10.0 * GYRO_NOISE
    for stamp in ATTITUDE_OUTLIERS:
        data["att_psi"][int(np.flatnonzero(t == stamp)[0])] -= 10.0 * ATTITUDE_NOISE
    faulty = Measurements(t, data, source="<faulty>")
    return faulty, np.array(states), run


def _truth(est, states, run):
    """True values of the estimate's states at its rows (:func:`truth_states` on the faulty rows)."""
    record = Measurements(est.t, {c: np.zeros(est.t.size) for c in REQUIRED_COLUMNS[1:]})
    return truth_states(est, SyntheticRun(record, states, run.scenario, run.bias))


@pytest.fixture(scope="module")
def faulty():
    return _faulty_record()


@pytest.fixture(scope="module", params=["kf", "ukf"])
def faulty_estimate(request, faulty):
    meas, states, run = faulty
    kind = request.param
    est = (KalmanEstimator if kind == "kf" else UnscentedEstimator)(SCENARIO).run(meas)
    return kind, est, _truth(est, states, run)


def _rows(t, stamps):
    return np.flatnonzero(np.isin(t, stamps))


def test_outliers_are_gated_counted_and_not_fused(faulty_estimate) -> None:
    kind, est, _truth_values = faulty_estimate
    assert est.info.outliers == {"gyro": len(GYRO_OUTLIERS), "att": len(ATTITUDE_OUTLIERS)}, kind
    assert est.info.to_dict()["outliers"] == est.info.outliers and est.info.gate == 7.5
    gyro_p_bit, att_psi_bit = 1 << FUSED_COLUMNS.index("gyro_p"), 1 << FUSED_COLUMNS.index("att_psi")
    for stamp in GYRO_OUTLIERS:
        k = int(np.flatnonzero(est.t == stamp)[0])
        assert est.rejected[k] & gyro_p_bit
        # Not fused: the gyro's two columns are left out, the attitude (if any) fused alone.
        assert est.nis_dof[k] in (0, 2) and not est.rejected[k] & att_psi_bit
    for stamp in ATTITUDE_OUTLIERS:
        k = int(np.flatnonzero(est.t == stamp)[0])
        assert est.rejected[k] & att_psi_bit and est.nis_dof[k] == 2  # the gyro alone
    assert np.count_nonzero(est.rejected) == len(GYRO_OUTLIERS) + len(ATTITUDE_OUTLIERS)


def test_faults_keep_the_error_inside_the_three_sigma_band(faulty_estimate) -> None:
    kind, est, truth_values = faulty_estimate
    assert np.all(np.isfinite(est.x)) and np.all(np.isfinite(est.P))
    index = [est.names.index(n) for n in CHECKED]
    z = np.abs(est.x[:, index] - truth_values[:, index]) / est.sd[:, index]
    # Each fault and the rows right after it: inside 3 sigma on every checked state.
    after_gap = int(np.flatnonzero(est.t >= GAP[1])[0])
    faults = np.concatenate(
        [_rows(est.t, REPEATED), _rows(est.t, GYRO_OUTLIERS), _rows(est.t, ATTITUDE_OUTLIERS), [after_gap - 1]]
    )
    near = np.unique(np.concatenate([faults + d for d in range(4)]))
    assert np.max(z[near]) < 3.0, (kind, np.max(z[near], axis=0))
    # Over the whole run: 3 sigma holds about 99.7 % of the time for a consistent filter.
    assert np.mean(z > 3.0) < 0.01, (kind, np.mean(z > 3.0, axis=0))
    assert np.max(z[-1]) < 3.0


def test_a_gap_is_bridged_by_one_prediction(faulty_estimate) -> None:
    kind, est, truth_values = faulty_estimate
    k = int(np.flatnonzero(est.t >= GAP[1])[0])
    assert est.t[k] - est.t[k - 1] == pytest.approx(5.02, abs=1e-9)
    # One prediction over 5 s: the model is exact, so the bands hold (they do not
    # shrink), and the truth lies inside them.
    sd_prior = np.sqrt(np.diagonal(est.P_prior[k]))
    assert np.all(sd_prior >= est.sd[k - 1] * (1 - 1e-9)), kind
    z = np.abs(est.x_prior[k] - truth_values[k]) / sd_prior
    assert np.max(z) < 3.0, (kind, z)


def test_a_gap_grows_the_torque_band_by_its_random_walk(faulty) -> None:
    meas, _states, _run = faulty
    walk = 0.05  # N m / sqrt(s)
    est = KalmanEstimator(SCENARIO, torque_walk=walk).run(meas)
    k = int(np.flatnonzero(est.t >= GAP[1])[0])
    dt = est.t[k] - est.t[k - 1]
    for name in ("M1", "M2"):
        i = est.names.index(name)
        # The torques are random walks: their variance grows by walk^2 dt over the step.
        assert est.P_prior[k, i, i] == pytest.approx(est.P[k - 1, i, i] + walk**2 * dt, rel=1e-9)


def test_repeated_times_are_each_fused_in_order_without_a_prediction(faulty, faulty_estimate) -> None:
    kind, est, _truth_values = faulty_estimate
    for stamp in REPEATED:
        first, second = _rows(est.t, [stamp])
        assert est.nis_dof[first] > 0 and est.nis_dof[second] > 0
        np.testing.assert_array_equal(est.x_prior[second], est.x[first])  # no step between them
        np.testing.assert_array_equal(est.P_prior[second], est.P[first])
        assert np.all(est.sd[second] <= est.sd[first] * (1 + 1e-12))  # a second reading only adds information
    # Deterministic: the same record gives the same estimates.
    again = (KalmanEstimator if kind == "kf" else UnscentedEstimator)(SCENARIO).run(faulty[0])
    np.testing.assert_array_equal(again.x, est.x)


def test_without_the_gate_the_outliers_are_fused(faulty) -> None:
    meas, _states, _run = faulty
    est = KalmanEstimator(SCENARIO, gate=0.0).run(meas)
    assert est.info.outliers == {"gyro": 0, "att": 0} and not est.rejected.any()
    k = _rows(est.t, GYRO_OUTLIERS)
    assert np.all(est.nis[k] > 60.8)  # what the gate (60.8 for two columns) keeps out


def test_a_run_of_failing_samples_is_model_error_and_is_fused_with_a_warning() -> None:
    # Three successive gyro samples 10 sigma off: the first is an outlier; from the
    # second on the disagreement persists, so the filter, not the gyro, is suspect.
    run = synthesize(SCENARIO, seed=SEED, duration=6.0)
    meas = run.measurements
    data = {c: meas.column(c).copy() for c in meas.columns}
    burst = np.flatnonzero(np.isin(meas.t, (5.0, 5.02, 5.04)))
    data["gyro_p"][burst] += 10.0 * GYRO_NOISE
    with pytest.warns(UserWarning, match="successive sample time"):
        est = KalmanEstimator(SCENARIO).run(Measurements(meas.t, data))
    assert est.info.outliers["gyro"] == 1 and est.info.persistent == {"gyro": 2, "att": 0}
    assert est.rejected[burst].tolist() == [3, 0, 0]  # gyro_p and gyro_q at 5.0 s only
    assert np.all(est.nis_dof[burst[1:]] >= 2)


def test_a_non_finite_step_is_refused_naming_its_time(monkeypatch) -> None:
    kf = KalmanEstimator(SCENARIO)
    run = synthesize(SCENARIO, seed=SEED, duration=1.0)
    original = kf._predict

    def broken(t0, t1, control=None):
        f = original(t0, t1, control)
        if t1 > 0.5:
            kf.filter.x[0, 0] = np.nan
        return f

    monkeypatch.setattr(kf, "_predict", broken)
    with pytest.raises(ModelError, match=r"not finite at t = 0\.52 s"):
        kf.run(run.measurements)


# -- configured sensors are fused, or refused -----------------------------------------


VELOCITY_SENSOR = CONSTANT_MASS_TOML + "[sensors]\nvelocity_rate = 1.0\n"


@pytest.mark.parametrize(
    ("extra", "kind", "field"),
    [
        ("", "kf", "sensors.velocity_rate, estimator.velocity"),
        ("[estimator]\nvelocity = false\n", "kf", "sensors.velocity_rate, estimator.velocity"),
        ("", "ukf", "sensors.velocity_rate, estimator.filter"),
    ],
)
def test_a_velocity_sensor_the_filter_cannot_fuse_is_refused(extra, kind, field) -> None:
    scenario = loads_scenario(VELOCITY_SENSOR + extra)
    with pytest.raises(ScenarioError) as info:
        spinaxis.estimators.make_filter(scenario, kind=kind)
    assert info.value.field == field and "1 Hz" in info.value.reason


def test_the_closed_loop_refuses_the_unfused_velocity_sensor() -> None:
    from spinaxis.controllers.feedback import closed_loop

    with pytest.raises(ScenarioError) as info:
        closed_loop(loads_scenario(VELOCITY_SENSOR), "lqr")
    assert info.value.field == "sensors.velocity_rate, estimator.velocity"


def test_the_estimate_command_exits_2_naming_both_keys(tmp_path, capsys) -> None:
    scenario_path = tmp_path / "prior.toml"
    scenario_path.write_text(VELOCITY_SENSOR, encoding="utf-8")
    meas_path = tmp_path / "meas.csv"
    write_measurements(synthesize(loads_scenario(VELOCITY_SENSOR), seed=1, duration=2.0).measurements, meas_path)
    status = main(["estimate", str(meas_path), "--scenario", str(scenario_path), "--out", str(tmp_path / "e.csv")])
    err = capsys.readouterr().err.splitlines()
    assert status == 2 and len(err) == 1
    assert err[0].startswith("spinaxis: error: sensors.velocity_rate, estimator.velocity: ")
    assert not (tmp_path / "e.csv").exists()


def test_a_configured_velocity_sensor_is_fused() -> None:
    scenario = loads_scenario(VELOCITY_SENSOR + "[estimator]\nvelocity = true\n")
    run = synthesize(scenario, seed=3, duration=5.0)
    est = estimate(run.measurements, scenario)
    velocity_rows = np.isfinite(run.measurements.column("vel_x"))
    assert velocity_rows.sum() == 6 and np.all(est.nis_dof[velocity_rows] == 6)
    assert est.info.ignored_columns == ("gyro_r",)


def test_gyro_r_is_not_read(capsys, tmp_path) -> None:
    run = synthesize(SCENARIO, seed=5, duration=3.0)
    meas = run.measurements
    moved = Measurements(meas.t, {**meas.data, "gyro_r": meas.column("gyro_r") + 1.0})  # 1 rad/s off the spin
    for kind in ("kf", "ukf"):
        a, b = estimate(meas, SCENARIO, kind=kind), estimate(moved, SCENARIO, kind=kind)
        np.testing.assert_array_equal(a.x, b.x)
        np.testing.assert_array_equal(a.P, b.P)
        assert a.info.ignored_columns == ("gyro_r",)
    assert "gyro_r" not in FUSED_COLUMNS
    path = tmp_path / "meas.csv"
    write_measurements(meas, path)
    assert main(["estimate", str(path), "--out", str(tmp_path / "e.csv"), "--quiet"]) == 0
    assert "not fused: gyro_r (the spin is known, not estimated)" in capsys.readouterr().out


# -- the small-angle validity guard -------------------------------------------------------


def test_a_run_outside_the_small_angle_domain_warns_and_is_recorded() -> None:
    # No spin at all: the 18 N m torque tumbles the body to about 0.6 rad in 8 s.
    text = CONSTANT_MASS_TOML.replace("rates = [0.01, 0.005, 6.2832]", "rates = [0.01, 0.005, 0.0]")
    scenario = loads_scenario(text.replace("duration = 60.0 ", "duration = 8.0 "))
    run = synthesize(scenario, seed=2)
    assert np.max(np.abs(run.truth[:, 3:5])) > 0.4
    for kind in ("kf", "ukf"):
        with pytest.warns(ValidityWarning, match="attitude") as caught:
            est = estimate(run.measurements, scenario, kind=kind)
        assert "attitude" in caught[0].message.quantities
        guard = est.info.validity
        assert guard.flagged and "attitude" in guard.quantities() and guard.attitude > 0.01
        assert est.info.to_dict()["validity"]["flagged"] == list(guard.quantities())


def test_a_run_inside_the_domain_does_not_warn() -> None:
    run = synthesize(SCENARIO, seed=2, duration=5.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ValidityWarning)
        est = estimate(run.measurements, SCENARIO)
    assert not est.info.validity.flagged and est.info.validity.attitude < 1e-3


def test_a_prior_tilt_beyond_the_limit_is_refused() -> None:
    scenario = loads_scenario(CONSTANT_MASS_TOML.replace("angles = [0.0, 0.0, 0.0]", "angles = [0.6, 0.0, 0.0]"))
    for kind in ("kf", "ukf"):
        with pytest.raises(ScenarioError) as info:
            spinaxis.estimators.make_filter(scenario, kind=kind)
        assert info.value.field == "initial.psi, initial.phi"


# -- resources -------------------------------------------------------------------------------


def test_synth_refuses_a_record_that_cannot_fit(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.setenv("SPINAXIS_MEMORY_LIMIT", "1M")  # the 60 s default needs about 3.6 MiB
    with pytest.raises(ScenarioError) as info:
        synthesize(spinaxis.example_scenario("constant-mass"), seed=1)
    assert info.value.field == "sensors.gyro_rate" and "limit of 1.00 MiB" in info.value.reason
    out = tmp_path / "meas.csv"
    assert main(["synth", "--out", str(out)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("spinaxis: error: sensors.gyro_rate: needs about ")
    assert "time.duration" in err[0] and not out.exists()
    # A short record fits.
    assert len(synthesize(spinaxis.example_scenario("constant-mass"), seed=1, duration=0.5).measurements) == 26


def test_a_filter_run_that_cannot_fit_is_refused(monkeypatch) -> None:
    run = synthesize(SCENARIO, seed=1, duration=2.0)
    monkeypatch.setenv("SPINAXIS_MEMORY_LIMIT", "10K")  # 101 rows of 6x6 covariances need about 90 KiB
    with pytest.raises(ScenarioError) as info:
        KalmanEstimator(SCENARIO).run(run.measurements)
    assert info.value.field == "<synthetic>" and "in pieces" in info.value.reason
