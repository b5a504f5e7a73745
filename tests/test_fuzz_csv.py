"""Fuzzed measurement, profile and trajectory CSVs: each runs, or is refused naming its position.

The files are mutations of valid ones (:mod:`fuzzing`): bad, missing,
duplicated and unknown columns, text, NaN and inf in number fields,
unsorted and repeated times, ragged and blank rows, empty and header-only
files, long lines, non-UTF-8 bytes, CRLF and a BOM.  A measurement file is
read and estimated (kf and ukf, filtered and smoothed); a profile is read
and applied to a Monte Carlo or used as the optimiser's warm start; a
trajectory file is read back.  What a run writes must hold no NaN or
infinity.  A smaller sample runs ``spinaxis estimate`` and ``spinaxis
montecarlo --profile`` in a subprocess.
"""

from __future__ import annotations

import functools
import itertools
import os
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest
from fuzzing import (
    FUZZ,
    Case,
    assert_finite_csv,
    assert_finite_json,
    csv_mutations,
    design_and_write,
    run_case,
    run_cli,
    summary,
)
from hypothesis import example, given, settings
from hypothesis import strategies as st

from spinaxis.quantities import CSV_COLUMNS
from spinaxis.scenario import (
    CONSTANT_MASS_TOML,
    DEFAULT_SCENARIO_TOML,
    default_scenario,
    example_scenario,
    loads_scenario,
)
from spinaxis.torque_profile import PROFILE_COLUMNS, write_profile

MEASUREMENT_COLUMNS = ("gyro_p", "gyro_q", "gyro_r", "att_psi", "att_phi", "vel_x", "vel_y")
#: Names an error may start with besides the file position (the scenario's keys it is checked against).
ROOTS = ("time", "estimator", "sensors", "warm_start", "profile", "montecarlo", "control")

#: A prior with a velocity sensor that the kf fuses.
VELOCITY_TOML = "[sensors]\nvelocity_rate = 5.0\n[estimator]\nvelocity = true\n"


@functools.cache
def bases() -> dict[str, dict[str, bytes]]:
    """Valid files of each kind, as the package writes them (computed once, on first use)."""
    from spinaxis.controllers.design.optimise import optimise
    from spinaxis.estimators.io import write_measurements
    from spinaxis.estimators.sensors import synthesize
    from spinaxis.simulate import simulate

    burn = default_scenario()
    with_velocity = loads_scenario(DEFAULT_SCENARIO_TOML + VELOCITY_TOML)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        measurements = {
            name: write_measurements(synthesize(sc, seed=seed, duration=2.0).measurements, folder / f"{name}.csv")
            for name, sc, seed in (("burn", burn, 1), ("velocity", with_velocity, 2))
        }
        profiles = {
            "designed": write_profile(optimise(burn, verify=False).profile, folder / "designed.csv"),
            "gaps": write_profile(np.array([[0.0, 5.0, 3.0, 0.0], [20.0, 30.5, -2.0, 1.5]]), folder / "gaps.csv"),
        }
        traj = folder / "traj.csv"
        simulate(example_scenario("constant-mass"), t=np.linspace(0.0, 60.0, 61)).to_csv(traj)
        return {
            "measurements": {name: path.read_bytes() for name, path in measurements.items()},
            "profiles": {name: path.read_bytes() for name, path in profiles.items()},
            "trajectories": {"constant-mass": traj.read_bytes()},
        }


def mutated(kind: str, times: tuple[str, ...]):
    """Fuzzed files of one kind (the bases are made when hypothesis first draws one)."""
    return st.deferred(lambda: csv_mutations(bases()[kind], times))


measurement_files = mutated("measurements", ("t",))
profile_files = mutated("profiles", ("t_start", "t_end"))
trajectory_files = mutated("trajectories", ("t",))


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("fuzz_csv")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("OPENBLAS_NUM_THREADS", "1")
        yield folder
    print("\n" + summary())


_counter = itertools.count()


def _files(work: Path, case: Case) -> tuple[Path, Path]:
    k = next(_counter)
    out = work / f"out{k}"
    out.mkdir()
    return case.write(work / f"in{k}.csv"), out


def _quietly(call):
    def run() -> str | None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # validity warnings are not failures
            return call()

    return run


# ---------------------------------------------------------------------------
# Measurement files: read, estimate, write
# ---------------------------------------------------------------------------


def estimate_file(path: Path, out: Path, kind: str, smooth: bool) -> None:
    from spinaxis.estimators import estimate
    from spinaxis.estimators.io import read_measurements, write_estimates

    meas = read_measurements(path)
    prior = loads_scenario(DEFAULT_SCENARIO_TOML + VELOCITY_TOML) if "vel_x" in meas.columns else default_scenario()
    result = estimate(meas, prior, kind=kind, smooth=smooth)
    assert_finite_csv(write_estimates(result, out / "est.csv"), optional=("nis",))


#: Small valid files, for the explicit examples.
MEASUREMENTS = b"t,gyro_p,gyro_q,gyro_r,att_psi,att_phi\n0.0,0.01,0.005,6.2832,0.0,0.0\n0.02,0.01,0.005,6.2832,,\n"
PROFILE = b"t_start,t_end,M1,M2\n0.0,5.0,3.0,0.0\n20.0,30.5,-2.0,1.5\n"
TRAJECTORY = (",".join(CSV_COLUMNS) + "\n" + ",".join(["0.0"] * 13) + "\n").encode()
LONG = b"1" * 200_000  # longer than the csv module's field limit (131072)


# 400 examples: about nine in ten are refused by the reader in milliseconds, which is what the
# byte, row and column mutations test; the tenth that reads runs a short filter.
@settings(FUZZ, max_examples=400)
@given(case=measurement_files, kind=st.sampled_from(("kf", "ukf")), smooth=st.booleans())
# Crashes found and fixed in estimators/io.py and spinaxis.csvio.csv_rows:
@example(
    case=Case(MEASUREMENTS + b"0.04,0.01,0.005,6.2832,caf\xe9,\n", "latin-1; was: UnicodeDecodeError"),
    kind="kf",
    smooth=False,
)
@example(
    case=Case(MEASUREMENTS + b"0.04,0,0,6.28,0," + LONG + b"\n", "a field longer than the csv limit"),
    kind="kf",
    smooth=False,
)
@example(case=Case(b"\xef\xbb\xbf" + MEASUREMENTS.replace(b"\n", b"\r\n"), "BOM and CRLF"), kind="ukf", smooth=True)
def test_measurement_files_estimate_or_name_the_position(work, case, kind, smooth) -> None:
    path, out = _files(work, case)
    run_case(
        "measurements: estimate",
        _quietly(lambda: estimate_file(path, out, kind, smooth)),
        case,
        paths=[os.fspath(path)],
        roots=ROOTS,
    )


# ---------------------------------------------------------------------------
# Profiles: Monte Carlo and warm start
# ---------------------------------------------------------------------------


def montecarlo_with(path: Path, out: Path) -> None:
    from spinaxis.montecarlo import io, runner

    result = runner.run(example_scenario("constant-mass"), cases=16, profile=path)
    assert_finite_json(io.write_stats(result, out / "stats.json"), nullable=("profile",))


def warm_started(path: Path, out: Path) -> str | None:
    from spinaxis.controllers.design import io

    return design_and_write(default_scenario(), out, warm_start=io.read_warm_start(path))


# 250 examples: nine in ten refused by the profile reader; the rest run a 16-case Monte Carlo or
# one warm-started design.
@settings(FUZZ, max_examples=250)
@given(case=profile_files, use=st.sampled_from(("montecarlo", "montecarlo", "warm start")))
# Crashes found and fixed in spinaxis.torque_profile and spinaxis.csvio:
@example(case=Case(PROFILE + b"30.5,40,0,0 # caf\xe9\n", "latin-1; was: UnicodeDecodeError"), use="montecarlo")
@example(case=Case(PROFILE + b"30.5,40,0," + LONG + b"\n", "a long field; was: csv.Error"), use="montecarlo")
@example(case=Case(b"\xef\xbb\xbf" + PROFILE, "a BOM; was: refused, header"), use="montecarlo")
@example(case=Case(PROFILE.replace(b"\n", b"\r"), "old Mac line ends"), use="warm start")
def test_profiles_run_or_name_the_position(work, case, use) -> None:
    path, out = _files(work, case)
    call = {"montecarlo": montecarlo_with, "warm start": warm_started}[use]
    run_case(
        f"profiles: {use}",
        _quietly(lambda: call(path, out)),
        case,
        paths=[os.fspath(path)],
        roots=ROOTS,
    )


# ---------------------------------------------------------------------------
# Trajectory files: read back
# ---------------------------------------------------------------------------


def read_trajectory(path: Path, out: Path) -> None:
    from spinaxis.trajectory import Trajectory, terminal_metrics

    traj = Trajectory.from_csv(path)
    assert np.all(np.isfinite(traj.states)) and np.all(np.isfinite(traj.t))
    metrics = terminal_metrics(traj, example_scenario("constant-mass").body)
    assert all(np.isfinite(v) for v in metrics.values())
    traj.to_csv(out / "again.csv")
    assert_finite_csv(out / "again.csv")


# 100 examples: reading a trajectory back is milliseconds; its header has 13 columns.
@settings(FUZZ, max_examples=100)
@given(case=trajectory_files)
# Crashes found and fixed in Trajectory.from_csv:
@example(case=Case(TRAJECTORY + b"1.0" + b",nan" * 12 + b"\n", "NaN; was: read silently"))
@example(case=Case(TRAJECTORY + b"1.0" + b",0" * 11 + b",\xe9\n", "latin-1; was: UnicodeDecodeError"))
@example(case=Case(TRAJECTORY + b"1.0" + b",0" * 11 + b"," + LONG + b"\n", "a long field; was: csv.Error"))
def test_trajectory_files_read_back_or_name_the_position(work, case) -> None:
    path, out = _files(work, case)
    run_case(
        "trajectories: read",
        lambda: read_trajectory(path, out),
        case,
        paths=[os.fspath(path)],
        roots=ROOTS,
    )


# ---------------------------------------------------------------------------
# The command line, end to end
# ---------------------------------------------------------------------------


def _constant_mass(work: Path) -> Path:
    """The constant-mass example as a file (a Monte Carlo of it is cheap per case)."""
    path = work / "constant-mass.toml"
    if not path.exists():
        path.write_text(CONSTANT_MASS_TOML, encoding="utf-8")
    return path


# 12 examples: each starts an interpreter (about a second); the exit code and one-line message
# are one code path, which the in-process suites above already fuzz at the reader.
@settings(FUZZ, max_examples=12)
@given(data=st.data(), command=st.sampled_from(("estimate", "montecarlo")))
def test_command_line_exits_0_or_2_with_one_line(work, data, command) -> None:
    kind = "measurements" if command == "estimate" else "profiles"
    case = data.draw(measurement_files if command == "estimate" else profile_files, label="case")
    path, out = _files(work, case)
    args = {
        "estimate": ["estimate", str(path), "--out", "est.csv", "--quiet"],
        "montecarlo": ["montecarlo", str(_constant_mass(work)), "--profile", str(path), "--cases", "16", "--quiet"],
    }[command]
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    result = run_cli(f"{kind}: command line", args, case, cwd=out, paths=[str(path)], roots=ROOTS, env=env)
    if result.returncode == 0:
        if command == "estimate":
            assert_finite_csv(out / "est.csv", optional=("nis",))
        else:
            assert_finite_json(out / "stats.json", nullable=("profile",))


def test_bases_are_the_package_formats() -> None:
    """The fuzzed files start from what the package writes: the known headers."""
    bases_ = bases()
    assert bases_["profiles"]["designed"].startswith(",".join(PROFILE_COLUMNS).encode())
    assert bases_["trajectories"]["constant-mass"].startswith(",".join(CSV_COLUMNS).encode())
    assert bases_["measurements"]["velocity"].splitlines()[0].decode().split(",")[-2:] == ["vel_x", "vel_y"]
    assert set(MEASUREMENT_COLUMNS) >= set(bases_["measurements"]["burn"].splitlines()[0].decode().split(",")[1:])
