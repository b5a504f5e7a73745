"""The command line, run in a subprocess as a user would."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from clirun import run_cli

from spinaxis.cli import COMMANDS
from spinaxis.quantities import CSV_COLUMNS
from spinaxis.scenario import CONSTANT_MASS_TOML, DEFAULT_SCENARIO_TOML
from spinaxis.trajectory import Trajectory


def assert_one_line_error(result: subprocess.CompletedProcess, *fragments: str) -> None:
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("spinaxis: error: ")
    for fragment in fragments:
        assert fragment in lines[0]


BODY = "[body]\ninertia = [10.0, 10.0, 16.0]\nmass = 100.0\n"

BAD_FILES = [
    pytest.param(BODY + "colour = 1\n", "body.colour", "unknown key", id="unknown-key"),
    pytest.param("[body]\ninertia = [10.0, 10.0, 16.0]\n", "body.mass", "missing", id="missing-key"),
    pytest.param('[body]\ninertia = [10.0, 10.0, 16.0]\nmass = "x"\n', "body.mass", "number", id="wrong-type"),
    pytest.param("[body]\ninertia = [10.0, nan, 16.0]\nmass = 1.0\n", "body.inertia", "finite", id="nan"),
    pytest.param("[body]\ninertia = [10.0, 10.0, 16.0]\nmass = inf\n", "body.mass", "finite", id="inf"),
    pytest.param("[body]\ninertia = [10.0, -1.0, 16.0]\nmass = 1.0\n", "body.inertia", "> 0", id="inertia"),
    pytest.param("[body]\ninertia = [10.0, 10.0, 16.0]\nmass = 0.0\n", "body.mass", "> 0", id="mass"),
    pytest.param("[body]\ninertia = [1.0, 1.0, 3.0]\nmass = 1.0\n", "body.inertia", "triangle", id="triangle"),
    pytest.param(BODY + "[time]\nsteps = 1\n", "time.steps", ">= 2", id="steps"),
    pytest.param(BODY + "[time]\nduration = 0.0\n", "time.duration", "> 0", id="duration"),
    pytest.param(BODY + "[time]\nduration = 61e-320\n", "time.duration", "ends at the instant", id="duration-tiny"),
    pytest.param("[body\n", "line 1", "invalid TOML", id="syntax"),
]


@pytest.mark.parametrize(("text", "field", "reason"), BAD_FILES)
def test_simulate_bad_scenario_exits_2_with_one_line(tmp_path, text, field, reason) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    result = run_cli("simulate", str(path), "--out", str(tmp_path / "t.csv"))
    assert_one_line_error(result, field, reason)
    assert not (tmp_path / "t.csv").exists()


def test_scenario_check_bad_file_exits_2(tmp_path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("[body]\ninertia = [1.0, 1.0, 3.0]\nmass = 1.0\n", encoding="utf-8")
    assert_one_line_error(run_cli("scenario", str(path)), "body.inertia")


def test_missing_scenario_file_exits_2(tmp_path) -> None:
    missing = tmp_path / "absent.toml"
    assert_one_line_error(run_cli("simulate", str(missing)), str(missing))


def test_scenario_default_prints_every_registered_section() -> None:
    from spinaxis.scenario import loads_scenario, registered_sections

    result = run_cli("scenario", "--default")
    assert result.returncode == 0
    assert result.stdout.startswith(DEFAULT_SCENARIO_TOML)
    assert "[propulsion]" in DEFAULT_SCENARIO_TOML  # the main job is a real burn
    headers = {line.split("]")[0].strip("[") for line in result.stdout.splitlines() if line.startswith("[")}
    assert {cls.section for cls in registered_sections()} <= headers
    assert {"dispersions", "control", "loop", "sensors", "estimator", "montecarlo", "truth"} <= headers
    # What it prints reads back, and every section equals its defaults.
    scenario = loads_scenario(result.stdout)
    for cls in registered_sections():
        assert scenario.settings(cls) == cls()


def test_scenario_check_prints_defaults_filled_in(tmp_path) -> None:
    path = tmp_path / "body.toml"
    path.write_text("[body]\ninertia = [1000.0, 1000.0, 1600.0]\nmass = 1200.0\n", encoding="utf-8")
    result = run_cli("scenario", str(path))
    assert result.returncode == 0, result.stderr
    # Omitted keys take the default file's values; an omitted [propulsion] is no motor.
    assert result.stdout == DEFAULT_SCENARIO_TOML.split("[propulsion]")[0]


def test_scenario_example_prints_the_constant_mass_case() -> None:
    result = run_cli("scenario", "--example", "constant-mass")
    assert result.returncode == 0, result.stderr
    assert result.stdout == CONSTANT_MASS_TOML
    assert "[propulsion]" not in result.stdout
    wrong = run_cli("scenario", "--example", "nothing")
    assert wrong.returncode == 2 and "invalid choice" in wrong.stderr and "Traceback" not in wrong.stderr


@pytest.mark.parametrize("command", [None, *COMMANDS])
def test_help_works_on_every_command(command: str | None) -> None:
    args = ["--help"] if command is None else [command, "--help"]
    result = run_cli(*args)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("usage: spinaxis")
    if command is not None:
        assert COMMANDS[command].description.split()[0] in result.stdout


def test_console_script_is_installed() -> None:
    script = Path(sys.executable).with_name("spinaxis")
    assert script.exists()
    result = subprocess.run([str(script), "--version"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0
    assert result.stdout.strip() == "spinaxis 0.1.0"


# -- runs that need the model kernels ------------------------------------------


def test_simulate_default_writes_csv(tmp_path) -> None:
    out = tmp_path / "traj.csv"
    result = run_cli("simulate", "--model", "analytic", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert out.read_text(encoding="utf-8").splitlines()[0] == ",".join(CSV_COLUMNS)
    traj = Trajectory.from_csv(out)
    assert len(traj) == 2001 and traj.t[-1] == 60.0
    # The default is a real burn: the spin rises as the axial inertia falls.
    assert traj.r[0] == pytest.approx(6.2832, rel=1e-12) and traj.r[-1] > 1.1 * traj.r[0]


def test_axial_torque_runs_with_the_analytic_model(tmp_path) -> None:
    """The closed forms handle a spin-up: r rises as M3 t / D3 in the CSV."""
    path = tmp_path / "m3.toml"
    path.write_text(BODY + "[loads]\ntorque = [0.0, 0.0, 0.16]\n", encoding="utf-8")
    result = run_cli("simulate", str(path), "--out", str(tmp_path / "t.csv"))
    assert result.returncode == 0, result.stderr
    data = np.loadtxt(tmp_path / "t.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(data[:, 3], data[0, 3] + 0.16 * data[:, 0] / 16.0, rtol=1e-12)


def test_option_for_the_wrong_model_exits_2(tmp_path) -> None:
    result = run_cli("simulate", "--model", "numeric", "--second-order", "--out", str(tmp_path / "t.csv"))
    assert_one_line_error(result, "--second-order", "numeric")
    result = run_cli("simulate", "--model", "numeric", "--intervals", "4", "--out", str(tmp_path / "t.csv"))
    assert_one_line_error(result, "--intervals", "numeric")
    assert not (tmp_path / "t.csv").exists()


def test_intervals_flag_reaches_the_burn_predictor(tmp_path) -> None:
    result = run_cli("simulate", "--intervals", "3", "--out", str(tmp_path / "t.csv"))
    assert result.returncode == 0, result.stderr
    assert "validity:" in result.stdout
    result = run_cli("simulate", "--intervals", "0", "--out", str(tmp_path / "u.csv"))
    assert result.returncode == 2 and "--intervals" in result.stderr and "Traceback" not in result.stderr


def test_demo_writes_outputs(demo) -> None:
    out, result = demo
    assert result.returncode == 0, result.stderr
    for name in ("traj_analytic.csv", "traj_numeric.csv", "summary.json"):
        assert (out / name).is_file(), name
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert set(summary["models"]) == {"analytic", "numeric"}
    for info in summary["models"].values():
        assert set(info["terminal_metrics"]) == {"coning", "nutation", "pointing", "drift", "vpe"}
        assert info["wall_time_s"] > 0.0
    errors = summary["max_abs_error"]["per_variable"]
    assert set(errors) == set(CSV_COLUMNS[1:])
    assert errors["p"] < 1e-6  # D1 = D2 in the default scenario: rates agree closely
    for path in summary["figures"].values():
        assert Path(path).is_file()
    assert "coning" in result.stdout
    # The last line lists every file the run wrote, the steps' included, and each exists.
    listed = result.stdout.strip().splitlines()[-1].removeprefix("wrote: ").split(", ")
    assert sorted(Path(p).name for p in listed) == sorted(p.name for p in out.iterdir())
    assert all(Path(p).is_file() for p in listed)
