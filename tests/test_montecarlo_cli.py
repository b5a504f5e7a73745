"""``spinaxis montecarlo``: outputs, progress bar, quiet mode, executor flags and bad input."""

from __future__ import annotations

import io
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from clirun import run_cli

from spinaxis import cli
from spinaxis import montecarlo as mc
from spinaxis.quantities import METRIC_NAMES
from spinaxis.scenario import CONSTANT_MASS_TOML, DEFAULT_SCENARIO_TOML, loads_scenario

BODY = "[body]\ninertia = [1000.0, 1000.0, 1600.0]\nmass = 1200.0\n"


def run_montecarlo(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """``spinaxis montecarlo ARGS`` (:func:`clirun.run_cli`)."""
    return run_cli("montecarlo", *args, cwd=cwd)


def test_outputs_stats_samples_and_figure(tmp_path) -> None:
    result = run_montecarlo(
        "--cases",
        "3000",
        "--seed",
        "4",
        "--out",
        "stats.json",
        "--samples",
        "s.npz",
        "--plot",
        "mc.png",
        "--verify",
        "1",
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    # No progress bar when stderr is not a terminal: stderr holds at most the
    # one line of the validity count's warning.
    assert all(
        line.startswith("spinaxis: warning: ") and "leave the small-angle domain" in line
        for line in result.stderr.splitlines()
    ), result.stderr
    assert len(result.stderr.splitlines()) <= 1
    assert "3000 cases, seed 4" in result.stdout and "truth spot-check on 1 cases" in result.stdout
    stats = json.loads((tmp_path / "stats.json").read_text(encoding="utf-8"))
    assert {"cases", "redrawn", "metrics"} <= set(stats)
    assert stats["cases"] == 3000 and stats["redrawn"] == 0
    assert set(stats["metrics"]) == set(METRIC_NAMES)
    for values in stats["metrics"].values():
        assert list(values) == ["mean", "std", "p50", "p95", "p99", "p9973", "max"]
    assert set(stats["verify"]["max_abs_difference"]) == set(METRIC_NAMES)
    samples = np.load(tmp_path / "s.npz")
    assert samples["case"].shape == (3000,)
    for name in METRIC_NAMES:  # the samples reproduce the statistics
        assert mc.statistics(samples[name]).to_dict() == stats["metrics"][name]
    # The default scenario burns: its motor is dispersed, not the load biases.
    assert {"delta_D1", "delta_p", "delta_isp", "delta_burn_time", "delta_le", "delta_dx", "delta_ay"} <= set(
        samples.files
    )
    assert {"nominal_D1", "nominal_p", "nominal_dx", "nominal_ay"} <= set(samples.files)
    assert "delta_M1" not in samples.files and "delta_f3" not in samples.files
    assert "nominal_isp" not in samples.files and "nominal_le" not in samples.files  # relative; two values
    assert (tmp_path / "mc.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_quiet_prints_nothing_and_a_terminal_gets_a_progress_bar(tmp_path, capsys, monkeypatch) -> None:
    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    out = tmp_path / "s.json"
    # Three chunks of the constant-mass example (the bar is the subject, not the burn).
    seed = tmp_path / "seed.toml"
    seed.write_text(CONSTANT_MASS_TOML, encoding="utf-8")
    terminal = Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    assert cli.main(["montecarlo", str(seed), "--cases", "70000", "--out", str(out), "--quiet"]) == 0
    assert terminal.getvalue() == "" and capsys.readouterr().out == ""
    assert cli.main(["montecarlo", str(seed), "--cases", "70000", "--out", str(out)]) == 0
    bar = terminal.getvalue()
    assert "cases: 100%" in bar and "70000/70000" in bar and bar.endswith("\n")
    assert "wrote" in capsys.readouterr().out


def test_a_terminal_gets_one_bar_per_stage(tmp_path, capsys, monkeypatch) -> None:
    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    terminal = Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    out = tmp_path / "s.json"
    assert cli.main(["montecarlo", "--cases", "40", "--out", str(out), "--verify", "2", "--threads", "1"]) == 0
    text = terminal.getvalue()
    # The cases bar reaches 40/40, then the truth runs get a bar of their own.
    assert "cases: 100%" in text and "40/40" in text
    assert "verify: 100%" in text and "2/2" in text
    assert text.rindex("cases: 100%") < text.index("verify:")
    assert "local" in capsys.readouterr().out


def test_a_relative_profile_is_found_next_to_the_scenario(tmp_path) -> None:
    folder = tmp_path / "study"
    folder.mkdir()
    (folder / "profile.csv").write_text("t_start,t_end,M1,M2\n0.0,60.0,-18.0,0.0\n", encoding="utf-8")
    (folder / "mc.toml").write_text(
        BODY + "[loads]\ntorque = [18.0, 0.0, 0.0]\nforce = [42.0, 0.0, 12000.0]\n"
        "[dispersions]\ntorque = [0.0, 0.0, 0.0]\nrates = [0.0, 0.0, 0.0]\n"
        '[initial]\nrates = [0.0, 0.0, 6.2832]\n[montecarlo]\ncases = 100\nprofile = "profile.csv"\n',
        encoding="utf-8",
    )
    result = run_montecarlo(str(folder / "mc.toml"), "--out", "stats.json", "--quiet", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    stats = json.loads((tmp_path / "stats.json").read_text(encoding="utf-8"))
    assert stats["profile"] == str(folder / "profile.csv")
    assert stats["metrics"]["coning"]["max"] < 1e-15  # the profile cancels the 18 N m torque


#: The default burn with a [dispersions] table to complete.
BURN = DEFAULT_SCENARIO_TOML + "[dispersions]\n"

BAD = [
    pytest.param(BURN + "isp = -0.01\n", [], "dispersions.isp", ">= 0", id="isp-sigma"),
    pytest.param(BURN + 'burn_time = "1 %"\n', [], "dispersions.burn_time", "a number", id="burn-time-string"),
    pytest.param(
        BURN + "burn_time = {uniform = [0.01, 0.02]}\n",
        [],
        "dispersions.burn_time.uniform",
        "bracket 0",
        id="burn-time-offsets",
    ),
    pytest.param(BURN + "nozzle_distance = [0.01, 0.01]\n", [], "dispersions.nozzle_distance", "a number", id="le"),
    pytest.param(BURN + "thrust_offset = [0.001]\n", [], "dispersions.thrust_offset", "2 elements", id="offset"),
    pytest.param(
        BURN + "thrust_tilt = {uniform = [[-1e-3, 1e-3]]}\n", [], "dispersions.thrust_tilt.uniform", "two", id="tilt"
    ),
    pytest.param(BURN + "torque = [1.0, 1.0, 0.0]\n", [], "dispersions.torque", "thrust_offset", id="torque-burn"),
    pytest.param(BURN + "force = [0.0, 0.0, 50.0]\n", [], "dispersions.force", "[propulsion]", id="force-burn"),
    pytest.param(BODY + "[dispersions]\nisp = 0.01\n", [], "dispersions.isp", "needs [propulsion]", id="isp-mass"),
    pytest.param(
        BODY + "[dispersions]\nthrust_offset = [0.001, 0.0]\n",
        [],
        "dispersions.thrust_offset",
        "needs [propulsion]",
        id="offset-mass",
    ),
    pytest.param(BURN + "isp = {uniform = [-1000.0, 0.0]}\n", [], "dispersions.isp", "too wide", id="isp-wide"),
    pytest.param(
        BURN + "nozzle_distance = {uniform = [-1000.0, 0.0]}\n",
        [],
        "dispersions.nozzle_distance",
        "too wide",
        id="le-wide",
    ),
    pytest.param(BODY + "[dispersions]\ninertia = [10.0, -1.0, 16.0]\n", [], "dispersions.inertia", ">= 0", id="sigma"),
    pytest.param(
        BODY + "[dispersions]\nforce = {uniform = [5.0, 10.0]}\n",
        [],
        "dispersions.force.uniform",
        "bracket 0",
        id="uniform-offsets",
    ),
    pytest.param(BODY + "[dispersions]\nrates = [0.0, 0.0]\n", [], "dispersions.rates", "3 elements", id="length"),
    pytest.param(BODY + "[dispersions]\nmass = 1.0\n", [], "dispersions.mass", "unknown key", id="unknown"),
    pytest.param(BODY + "[montecarlo]\ncases = 0\n", [], "montecarlo.cases", ">= 1", id="cases-file"),
    pytest.param(BODY + '[montecarlo]\nseed = "x"\n', [], "montecarlo.seed", "integer", id="seed-file"),
    pytest.param(BODY + "[body]\n", [], "mc.toml", "invalid TOML", id="toml"),
    pytest.param(BODY, ["--cases", "0"], "--cases", ">= 1", id="cases-flag"),
    pytest.param(BODY, ["--cases", "1e6"], "--cases", "integer", id="cases-float"),
    pytest.param(BODY, ["--seed", "-3"], "--seed", ">= 0", id="seed-flag"),
    pytest.param(BODY, ["--workers", "0"], "--workers", ">= 1", id="workers"),
    pytest.param(BODY, ["--verify", "x"], "--verify", "integer", id="verify"),
    pytest.param(BODY, ["--profile", "absent.csv"], "absent.csv", "No such file", id="no-profile"),
    pytest.param(BODY, ["--profile", "BADPROFILE"], "bad.csv:1", "header", id="bad-profile"),
]


@pytest.mark.parametrize(("text", "flags", "field", "reason"), BAD)
def test_bad_input_exits_2_with_one_line_naming_the_field(
    tmp_path, capsys, monkeypatch, text, flags, field, reason
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mc.toml").write_text(text, encoding="utf-8")
    (tmp_path / "bad.csv").write_text("t,t_end,M1,M2\n", encoding="utf-8")
    flags = [str(tmp_path / "bad.csv") if f == "BADPROFILE" else f for f in flags]
    status = cli.main(["montecarlo", "mc.toml", "--out", "s.json", "--quiet", *flags])
    err = capsys.readouterr().err.splitlines()
    assert status == 2
    assert len(err) == 1, err
    assert err[0].startswith("spinaxis: error: ") and field in err[0] and reason in err[0], err[0]
    assert not (tmp_path / "s.json").exists()


def test_bad_input_in_a_real_process_has_no_traceback(tmp_path) -> None:
    (tmp_path / "mc.toml").write_text(BODY + "[dispersions]\nangles = {uniform = [0.1, 0.2]}\n", encoding="utf-8")
    result = run_montecarlo("mc.toml", cwd=tmp_path)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert result.stderr.splitlines() == [
        "spinaxis: error: dispersions.angles.uniform: bounds are offsets from the nominal value and must "
        "bracket 0 (lo <= 0 <= hi), got [0.1, 0.2]"
    ]


def test_scheduler_and_workers_are_mutually_exclusive(tmp_path) -> None:
    result = run_montecarlo("--workers", "2", "--scheduler", "tcp://localhost:8786", cwd=tmp_path)
    assert result.returncode == 2
    assert "not allowed with argument" in result.stderr


def test_help_lists_the_command() -> None:
    result = run_cli("--help", timeout=60)
    assert "montecarlo" in result.stdout
    assert loads_scenario(BODY).raw.keys() == {"body", "charge", "loads", "initial", "time"}
