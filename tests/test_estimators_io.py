"""Measurement and estimate files, and the ``synth`` / ``estimate`` commands."""

from __future__ import annotations

import numpy as np
import pytest
from clirun import run_cli

import spinaxis
from spinaxis.cli import main
from spinaxis.errors import InputFileError
from spinaxis.estimators import (
    Measurements,
    estimate,
    read_estimates,
    read_measurements,
    sample_times,
    synthesize,
    write_estimates,
    write_measurements,
)
from spinaxis.scenario import CONSTANT_MASS_TOML, loads_scenario

HEADER = "t,gyro_p,gyro_q,gyro_r,att_psi,att_phi\n"
GOOD_ROWS = "0.0,0.01,0.005,6.2832,0.0,0.0\n0.02,0.0099,0.0051,6.2832,,\n"


# -- synthesis --------------------------------------------------------------------


def test_each_sensor_samples_at_its_own_rate() -> None:
    text = CONSTANT_MASS_TOML + "[sensors]\ngyro_rate = 40.0\nattitude_rate = 7.0\nvelocity_rate = 0.5\n"
    run = synthesize(loads_scenario(text), seed=1, duration=3.0)
    meas = run.measurements
    np.testing.assert_array_equal(
        meas.t, np.unique(np.concatenate([sample_times(3.0, 40.0), sample_times(3.0, 7.0), sample_times(3.0, 0.5)]))
    )
    assert meas.count("gyro_p") == 121 and meas.count("att_psi") == 22 and meas.count("vel_x") == 2
    gyro_rows = np.isin(meas.t, sample_times(3.0, 40.0))
    np.testing.assert_array_equal(np.isfinite(meas.column("gyro_q")), gyro_rows)
    assert meas.columns == ("gyro_p", "gyro_q", "gyro_r", "att_psi", "att_phi", "vel_x", "vel_y")


def test_synthetic_noise_and_bias_have_the_scenario_statistics() -> None:
    text = CONSTANT_MASS_TOML + "[sensors]\ngyro_bias = [1e-3, -2e-3, 5e-4]\n"
    run = synthesize(loads_scenario(text), seed=5)
    meas = run.measurements
    gyro = np.column_stack([meas.column(c) for c in ("gyro_p", "gyro_q", "gyro_r")]) - run.truth[:, 0:3]
    np.testing.assert_allclose(gyro.mean(axis=0), [1e-3, -2e-3, 5e-4], rtol=0, atol=1e-5)  # 4 sigma of the mean
    np.testing.assert_allclose(gyro.std(axis=0), 1e-4, rtol=0.05)
    rows = np.isfinite(meas.column("att_psi"))
    att = np.column_stack([meas.column("att_psi"), meas.column("att_phi")])[rows] - run.truth[rows, 3:5]
    np.testing.assert_allclose(att.std(axis=0), 1e-3, rtol=0.1)


def test_a_seed_gives_the_same_file_and_another_seed_another() -> None:
    sc = spinaxis.example_scenario("constant-mass")
    a = synthesize(sc, seed=3, duration=1.0).measurements
    b = synthesize(sc, seed=3, duration=1.0).measurements
    c = synthesize(sc, seed=4, duration=1.0).measurements
    np.testing.assert_array_equal(a.column("gyro_p"), b.column("gyro_p"))
    assert not np.array_equal(a.column("gyro_p"), c.column("gyro_p"))


# -- files ------------------------------------------------------------------------


def test_measurement_files_round_trip_with_empty_fields(tmp_path) -> None:
    meas = synthesize(spinaxis.example_scenario("constant-mass"), seed=2, duration=1.0).measurements
    path = write_measurements(meas, tmp_path / "meas.csv")
    lines = path.read_text(encoding="utf-8").splitlines()
    assert lines[0] == HEADER.strip()
    assert lines[2].endswith(",,")  # t = 0.02: gyro only, the attitude fields are empty
    back = read_measurements(path)
    np.testing.assert_array_equal(back.t, meas.t)
    for column in meas.columns:
        np.testing.assert_array_equal(back.column(column), meas.column(column))


def test_columns_may_come_in_any_order(tmp_path) -> None:
    path = tmp_path / "m.csv"
    path.write_text("att_phi,t,gyro_r,gyro_q,gyro_p,att_psi\n0.5,0.0,6.0,0.2,0.1,0.4\n", encoding="utf-8")
    meas = read_measurements(path)
    assert meas.t.tolist() == [0.0] and meas.column("gyro_p").tolist() == [0.1]
    assert meas.column("att_phi").tolist() == [0.5]


def test_estimate_files_hold_names_sigmas_and_nis(tmp_path) -> None:
    run = synthesize(spinaxis.example_scenario("constant-mass"), seed=2, duration=1.0)
    est = estimate(run.measurements, kind="ukf")
    path = write_estimates(est, tmp_path / "est.csv")
    header = path.read_text(encoding="utf-8").splitlines()[0].split(",")
    assert header == [
        "t",
        "p",
        "q",
        "psi",
        "phi",
        "M1",
        "M2",
        "lam",
        "sd_p",
        "sd_q",
        "sd_psi",
        "sd_phi",
        "sd_M1",
        "sd_M2",
        "sd_lam",
        "nis",
    ]
    table = read_estimates(path)
    np.testing.assert_array_equal(table["M1"], est.value("M1"))
    np.testing.assert_array_equal(table["sd_psi"], est.sigma("psi"))
    np.testing.assert_array_equal(table["sd_lam"], 0.0)  # lam fixed: lam_sigma = 0
    np.testing.assert_array_equal(table["nis"], est.nis)


MALFORMED = [
    pytest.param("", 1, None, "empty file", id="empty"),
    pytest.param("t,gyro_p,gyro_r,att_psi,att_phi\n0,1,2,3,4\n", 1, 3, "missing column 'gyro_q'", id="missing-column"),
    pytest.param("t,gyro_p,gyro_q,gyro_r,att_psi,att_phi,temp\n", 1, 7, "unknown column 'temp'", id="unknown-column"),
    pytest.param("t,gyro_p,gyro_q,gyro_r,att_psi,gyro_p\n", 1, 6, "duplicate column 'gyro_p'", id="duplicate"),
    pytest.param("t,gyro_p,gyro_q,gyro_r,att_psi,att_phi,vel_x\n", 1, 8, "missing column 'vel_y'", id="half-velocity"),
    pytest.param(HEADER + GOOD_ROWS + "0.04,0.01,abc,6.28,,\n", 4, 3, "gyro_q: 'abc' is not a number", id="text"),
    pytest.param(HEADER + GOOD_ROWS + "0.04,0.01,0.005,6.28,nan,\n", 4, 5, "must be a finite number", id="nan"),
    pytest.param(
        HEADER + GOOD_ROWS + "0.02,0.01,0.005,6.28,,\n", 4, 1, "is not after the previous", id="repeated-time"
    ),
    pytest.param(HEADER + GOOD_ROWS + "0.01,0.01,0.005,6.28,,\n", 4, 1, "times must increase strictly", id="backwards"),
    pytest.param(HEADER + GOOD_ROWS + "0.04,0.01,0.005\n", 4, 4, "expected 6 fields", id="short-row"),
    pytest.param(HEADER + GOOD_ROWS + ",0.01,0.005,6.28,,\n", 4, 1, "empty time", id="empty-time"),
    pytest.param(HEADER, 2, None, "no samples", id="no-rows"),
]


@pytest.mark.parametrize(("text", "line", "column", "reason"), MALFORMED)
def test_malformed_measurement_files_name_line_and_column(tmp_path, text, line, column, reason) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(InputFileError) as info:
        read_measurements(path)
    error = info.value
    assert (error.line, error.column) == (line, column)
    assert reason in error.reason
    assert str(error).startswith(f"{path}:{line}")


@pytest.mark.parametrize(("text", "line", "column", "reason"), MALFORMED)
def test_estimate_command_exits_2_on_a_malformed_file(tmp_path, capsys, text, line, column, reason) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text, encoding="utf-8")
    status = main(["estimate", str(path), "--out", str(tmp_path / "est.csv")])
    err = capsys.readouterr().err.splitlines()
    assert status == 2 and len(err) == 1
    location = f"{path}:{line}" + (f":{column}" if column is not None else "")
    assert err[0].startswith(f"spinaxis: error: {location}: ") and reason in err[0]
    assert not (tmp_path / "est.csv").exists()


def test_in_memory_measurements_are_checked() -> None:
    good = {c: [0.0, 0.0] for c in ("gyro_p", "gyro_q", "gyro_r", "att_psi", "att_phi")}
    with pytest.raises(InputFileError, match="must not decrease"):
        Measurements([1.0, 0.5], good)
    assert Measurements([1.0, 1.0], good).t.tolist() == [1.0, 1.0]  # a repeated time is kept (fused in order)
    with pytest.raises(InputFileError, match="missing column 'att_phi'"):
        Measurements([0.0, 1.0], {k: v for k, v in good.items() if k != "att_phi"})
    with pytest.raises(InputFileError, match="infinite"):
        Measurements([0.0, 1.0], {**good, "gyro_p": [0.0, np.inf]})


# -- the commands, as a user runs them ------------------------------------------


def test_synth_then_estimate_from_the_shell(tmp_path) -> None:
    prior = tmp_path / "prior.toml"
    prior.write_text(
        CONSTANT_MASS_TOML.replace("torque = [18.0, 0.0, 0.0]", "torque = [0.0, 0.0, 0.0]").replace(
            "duration = 60.0 ", "duration = 20.0 "
        )
        + "[estimator]\nlam_sigma = 50.0\n",
        encoding="utf-8",
    )
    truth = tmp_path / "truth.toml"
    truth.write_text(CONSTANT_MASS_TOML.replace("duration = 60.0 ", "duration = 20.0 "), encoding="utf-8")
    result = run_cli("synth", str(truth), "--seed", "5", "--out", "meas.csv", "--truth", "truth.csv", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "1001 rows" in result.stdout and "gyro 1001 at 50 Hz" in result.stdout
    result = run_cli(
        "estimate",
        "meas.csv",
        "--scenario",
        str(prior),
        "--filter",
        "ukf",
        "--smooth",
        "--out",
        "est.csv",
        "--plot",
        "est.png",
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    assert "ukf RTS smoother" in result.stdout and "lam" in result.stdout
    table = read_estimates(tmp_path / "est.csv")
    assert abs(table["M1"][-1] - 18.0) < 0.05 * 18.0
    assert abs(table["lam"][-1]) < 3.0 * table["sd_lam"][-1]
    assert (tmp_path / "est.png").stat().st_size > 10_000
    traj = spinaxis.Trajectory.from_csv(tmp_path / "truth.csv")
    assert len(traj) == 1001


def test_estimate_command_reports_a_bad_file_in_one_line(tmp_path) -> None:
    (tmp_path / "bad.csv").write_text(HEADER + GOOD_ROWS + "0.04,0.01,oops,6.28,,\n", encoding="utf-8")
    result = run_cli("estimate", "bad.csv", cwd=tmp_path)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.strip() == "spinaxis: error: bad.csv:4:3: gyro_q: 'oops' is not a number"


def test_estimate_command_on_a_missing_file_exits_2(tmp_path, capsys) -> None:
    assert main(["estimate", str(tmp_path / "absent.csv")]) == 2
    assert "absent.csv" in capsys.readouterr().err


def test_synth_disperse_prints_the_drawn_truth(tmp_path, capsys) -> None:
    scenario = tmp_path / "s.toml"
    scenario.write_text(CONSTANT_MASS_TOML.replace("duration = 60.0 ", "duration = 1.0 "), encoding="utf-8")
    assert main(["synth", str(scenario), "--seed", "3", "--disperse", "--out", str(tmp_path / "m.csv")]) == 0
    out = capsys.readouterr().out
    assert "truth drawn from the prior: M1 =" in out
    assert len(read_measurements(tmp_path / "m.csv")) == 51


def test_both_commands_accept_quiet(tmp_path, capsys) -> None:
    scenario = tmp_path / "s.toml"
    scenario.write_text(CONSTANT_MASS_TOML.replace("duration = 60.0 ", "duration = 1.0 "), encoding="utf-8")
    meas = tmp_path / "m.csv"
    assert main(["synth", str(scenario), "--seed", "3", "--out", str(meas), "--quiet"]) == 0
    status = main(["estimate", str(meas), "--scenario", str(scenario), "--out", str(tmp_path / "e.csv"), "--quiet"])
    assert status == 0
    captured = capsys.readouterr()
    assert "filter health: mean NIS per measurement" in captured.out and captured.err == ""
    assert len(read_estimates(tmp_path / "e.csv")["t"]) == 51


def test_estimate_reports_progress_of_the_filter_steps() -> None:
    run = synthesize(spinaxis.example_scenario("constant-mass"), seed=2, duration=1.0)
    calls = []
    est = estimate(run.measurements, kind="kf", progress=lambda *call: calls.append(call))
    assert calls == [("steps", 0, 51), ("steps", 51, 51)] and len(est) == 51
