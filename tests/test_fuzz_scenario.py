"""Fuzzed scenario files: each one runs, or is refused naming its field or position.

The files are mutations of valid scenarios (the default burning one and the
constant-mass example, with and without every feature section): wrong
types, huge and tiny numbers, NaN and inf, negative values, missing,
duplicated and unknown keys and sections, arrays of the wrong length,
broken TOML, non-UTF-8 bytes, empty files (:mod:`fuzzing`).  Each is read
and run in this process by what uses the sections it changes (the
closed-form simulation, the Monte Carlo, synth and estimate, the optimiser,
the closed loop); a smaller sample goes through the command line in a
subprocess.  A run's output files must hold no NaN or infinity.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import json
import os
import tomllib
import warnings
from pathlib import Path

import pytest
from fuzzing import (
    EXTREME,
    FUZZ,
    OUTCOMES,
    TABLES,
    Case,
    assert_finite_csv,
    assert_finite_json,
    design_and_write,
    durations,
    run_case,
    run_cli,
    run_direct,
    spins,
    summary,
    thrust_table,
    toml_dumps,
    toml_mutations,
)
from hypothesis import example, given, settings
from hypothesis import strategies as st

from spinaxis.scenario import CONSTANT_MASS_TOML, DEFAULT_SCENARIO_TOML, load_scenario, registered_sections
from spinaxis.scenario.sections import CORE_SECTIONS

CORE = tuple(cls.section for cls in CORE_SECTIONS)
FEATURES = tuple(cls.section for cls in registered_sections())
#: Names an error's field may start with: every section, and the arguments the runs pass.
ROOTS = CORE + FEATURES + ("--cases", "cases")

#: Memory a fuzzed run may plan to use (spinaxis.resources reads it).
MEMORY_LIMIT = "64M"
#: Cases of a fuzzed Monte Carlo (each case of a burn has its validity confirmed one by one).
MONTECARLO_CASES = 16


def _doc(text: str) -> dict:
    return tomllib.loads(text)


def _feature_sections() -> dict:
    """Every registered feature section with its defaults, as a table tree."""
    return {cls.section: cls().model_dump(exclude_none=True) for cls in registered_sections()}


def _short(doc: dict, duration: float, steps: int) -> dict:
    """``doc`` on a shorter grid, so that a closed loop or an estimate takes a fraction of a second."""
    return {**doc, "time": {"duration": duration, "steps": steps}}


BURN = _doc(DEFAULT_SCENARIO_TOML)
CONSTANT = _doc(CONSTANT_MASS_TOML)
SEGMENTS = {
    **CONSTANT,
    "loads": {
        "segments": [
            {"t_start": 0.0, "t_end": 20.0, "torque": [18.0, 0.0, 0.0], "force": [42.0, 0.0, 12000.0]},
            {"t_start": 20.0, "t_end": 60.0, "torque": [0.0, 5.0, 0.0]},
        ]
    },
}
CORE_BASES = {"burn": BURN, "constant-mass": CONSTANT, "segments": SEGMENTS}
#: Every feature section, on a six-second grid.  (No [control.robust]: on six seconds a robust design
#: is infeasible, and with max_torque = 1e9 IPOPT takes 27 s to say so.)
FEATURE_BASES = {
    "burn+features": {**_short(BURN, 6.0, 61), **_feature_sections()},
    "constant-mass+features": {**_short(CONSTANT, 6.0, 61), **_feature_sections()},
}
#: A plant that differs from the model, so that the [truth] keys are fuzzed too.
TRUTH = {"inertia": [1030.0, 985.0, 1580.0], "torque": [21.0, -3.0, 0.0]}
#: The closed loop flies every control period: a two-second flight keeps a case short.
LOOP_BASES = {
    "burn+features": {
        **_short(FEATURE_BASES["burn+features"], 2.0, 21),
        "truth": {**TRUTH, "nozzle_distance": [1.3, 1.2]},
    },
    "constant-mass+features": {**_short(FEATURE_BASES["constant-mass+features"], 2.0, 21), "truth": TRUTH},
}


def edited(base: dict, changes: dict, note: str) -> Case:
    """The file of ``base`` with each dotted key of ``changes`` set to its value (an explicit example)."""
    doc = json.loads(json.dumps(base))
    for where, value in changes.items():
        *parents, key = where.split(".")
        table = doc
        for name in parents:
            table = table[name]
        table[key] = value
    return Case(toml_dumps(doc).encode("utf-8"), f"{changes}: {note}")


BURN_FEATURES, CONSTANT_FEATURES = FEATURE_BASES["burn+features"], FEATURE_BASES["constant-mass+features"]


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    """A folder for the fuzzed files, with the memory limit set and the counts printed at the end."""
    folder = tmp_path_factory.mktemp("fuzz_scenario")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SPINAXIS_MEMORY_LIMIT", MEMORY_LIMIT)
        mp.setenv("OPENBLAS_NUM_THREADS", "1")
        yield folder
    print("\n" + summary())


def _roots(case: Case) -> tuple[str, ...]:
    """ROOTS and the top-level names of the file itself (an unknown section is named by its own name)."""
    with contextlib.suppress(ValueError, RecursionError):  # not UTF-8, not TOML, nested too deeply
        return ROOTS + tuple(tomllib.loads(case.data.decode("utf-8-sig")))
    return ROOTS


_counter = itertools.count()


def _scenario_file(work: Path, case: Case) -> Path:
    return case.write(work / f"s{next(_counter)}.toml")


def _run(suite: str, work: Path, case: Case, use) -> str:
    """Load the case's file and hand the scenario to ``use(scenario, folder)``, in :func:`fuzzing.run_case`."""
    path = _scenario_file(work, case)
    out = work / f"out{next(_counter)}"
    out.mkdir()

    def call() -> str | None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # validity and stability warnings are not failures
            scenario = load_scenario(path)
            for section in registered_sections():
                scenario.settings(section)
            return use(scenario, out)

    return run_case(suite, call, case, paths=[os.fspath(path)], roots=_roots(case))


# ---------------------------------------------------------------------------
# What each kind of section is used by
# ---------------------------------------------------------------------------


def simulate_to_csv(scenario, out: Path) -> None:
    from spinaxis.simulate import simulate

    path = out / "traj.csv"
    simulate(scenario, model="analytic").to_csv(path)
    assert_finite_csv(path)


def montecarlo_stats(scenario, out: Path) -> None:
    from spinaxis.montecarlo import io, make_plan, runner
    from spinaxis.montecarlo.settings import MonteCarloSection

    make_plan(scenario)  # every check of the section as given, with its own number of cases
    cases = min(scenario.settings(MonteCarloSection).cases, MONTECARLO_CASES)
    result = runner.run(scenario, cases=cases, base_dir=out)
    assert_finite_json(io.write_stats(result, out / "stats.json"), nullable=("profile",))


def synth_and_estimate(scenario, out: Path) -> None:
    from spinaxis.estimators import estimate
    from spinaxis.estimators.io import read_measurements, write_estimates, write_measurements
    from spinaxis.estimators.sensors import synthesize

    run = synthesize(scenario, seed=1, duration=min(scenario.duration, 2.0))
    meas_path = write_measurements(run.measurements, out / "meas.csv")
    assert_finite_csv(meas_path, optional=run.measurements.columns)
    result = estimate(read_measurements(meas_path), scenario)
    written = write_estimates(result, out / "est.csv")
    assert_finite_csv(written, optional=("nis",))


#: Segments above which a fuzzed design is validated but not solved: IPOPT takes 28 s on the
#: 10000 segments the section allows (a solver's cost, not an input check).
MAX_SEGMENTS = 400


def optimise_profile(scenario, out: Path) -> str | None:
    from spinaxis.controllers.design.settings import ControlSection

    if scenario.settings(ControlSection).segments > MAX_SEGMENTS:
        return f"validated only (over {MAX_SEGMENTS} segments)"
    return design_and_write(scenario, out)


def closed_loop_run(scenario, out: Path) -> None:
    from spinaxis.controllers.feedback.io import write_run, write_summary
    from spinaxis.controllers.feedback.loop import closed_loop

    result = closed_loop(scenario, seed=0)
    assert_finite_csv(write_run(result, out / "run.csv"))
    assert_finite_json(write_summary(result, out / "summary.json"), nullable=("lqr", "mpc", "open", "reduction"))


# ---------------------------------------------------------------------------
# In-process runs
# ---------------------------------------------------------------------------

core_files = toml_mutations(CORE_BASES, CORE)
CONSTANT_BYTES = CONSTANT_MASS_TOML.encode()


# 300 examples: about four in five are refused by the scenario check in milliseconds and the rest
# simulate 2001 samples in tens of milliseconds, so the whole core (every key replaced, deleted
# or added) is covered several times for a few seconds.
@settings(FUZZ, max_examples=300)
@given(case=core_files)
# Crashes found and fixed in spinaxis.scenario:
@example(case=Case(b"[body]\ninertia = [1", "cut off in an array; was: no line named (end of document)"))
@example(case=Case(b"x = " + b"[" * 5000 + b"]" * 5000 + b"\n", "arrays 5000 deep; was: a RecursionError"))
@example(case=Case(CONSTANT_BYTES + b'[""]\nx = 1.0\n', "a table with an empty name; was: field <scenario>"))
@example(case=Case(b"\xef\xbb\xbf" + DEFAULT_SCENARIO_TOML.encode(), "a BOM; was: refused as invalid TOML"))
@example(case=Case(CONSTANT_BYTES + b"# caf\xe9\n", "latin-1; was: a byte offset, no line"))
# Other malformed files:
@example(case=Case(b"", "empty file"))
@example(case=Case(DEFAULT_SCENARIO_TOML.encode().replace(b"\n", b"\r\n"), "CRLF"))
@example(case=Case(DEFAULT_SCENARIO_TOML.encode("utf-16"), "UTF-16"))
@example(case=Case(CONSTANT_BYTES + b"[body]\nmass = 1.0\n", "duplicated section"))
@example(case=Case(CONSTANT_BYTES.replace(b"mass = 1200.0", b"mass = 1.0\nmass = 2.0"), "duplicated key"))
# Crashes found and fixed in the models: refused now as a burnout inertia above ignition, a
# number beyond the magnitude limit (1e15) or a control period longer than the run.
@example(case=edited(BURN, {"body.inertia": [1000.0, 1000.0, 1e-9]}, "D3 grows; was: NaN nodes"))
@example(case=edited(BURN, {"body.inertia": [1000.0, 1000.0, 1.0]}, "D3 grows; was: unnamed overflow"))
@example(case=edited(CONSTANT, {"body.rotor_momentum": 1e300}, "was: OverflowError"))
# The edges of the closed forms' domain (spinaxis.guard): a burn 1e-300 s or 1e9 s long, a spin of
# 1e-12 and 1e3 rad/s, subnormal rates, and thrust tables with a repeated knot, a zero-length
# segment or one row; each runs or is refused naming its field, none returns a NaN.
@example(case=edited(BURN, {"time.duration": 1e-300}, "a burn of 1e-300 s"))
@example(case=edited(BURN, {"time.duration": 1e9}, "a burn and a coast of 1e9 s"))
@example(case=edited(BURN, {"initial.rates": [0.01, 0.005, 1e-12]}, "no spin: the series diverges"))
@example(case=edited(BURN, {"initial.rates": [0.01, 0.005, 1e3]}, "1e3 rad/s"))
@example(case=edited(BURN, {"initial.rates": [5e-324, 5e-324, 6.2832]}, "subnormal rates"))
@example(case=edited(BURN, {"propulsion.thrust": [[0.0, 12000.0], [57.0, 12000.0], [57.0, 0.0]]}, "repeated knot"))
@example(case=edited(BURN, {"propulsion.thrust": [[0.0, 12000.0], [0.0, 12000.0]]}, "zero-length segment"))
@example(case=edited(BURN, {"propulsion.thrust": [[0.0, 12000.0]]}, "a single row"))
def test_core_sections_simulate_or_name_the_field(work, case) -> None:
    _run("scenario: simulate", work, case, simulate_to_csv)


# 100 examples: about a quarter run a Monte Carlo of a few hundred cases (tens of milliseconds);
# two sections with a dozen keys each.
@settings(FUZZ, max_examples=100)
@given(case=toml_mutations(FEATURE_BASES, ("dispersions", "montecarlo")))
@example(case=edited(CONSTANT_FEATURES, {"montecarlo.profile": "absent.csv"}, "a missing profile: OSError naming it"))
@example(
    case=edited(
        BURN_FEATURES,
        {"dispersions.rotor_momentum": 1e300},
        "was: unnamed NaN",
    )
)
def test_montecarlo_sections_run_or_name_the_field(work, case) -> None:
    _run("scenario: montecarlo", work, case, montecarlo_stats)


# 100 examples: about two in five synthesise 2 s of telemetry and run the kf on it (a tenth of a
# second to a second on the burn): the dearest in-process suite, kept at the size that reaches
# every sensor and estimator key; the crashes it found are pinned below as explicit examples.
@settings(FUZZ, max_examples=100)
@given(case=toml_mutations(FEATURE_BASES, ("sensors", "estimator")))
@example(case=edited(BURN_FEATURES, {"sensors.gyro_noise": 1e296}, "was: OverflowError"))
@example(
    case=edited(
        BURN_FEATURES,
        {"sensors.gyro_rate": 1.7976931348623157e308},
        "was: OverflowError",
    )
)
@example(case=edited(BURN_FEATURES, {"estimator.torque_sigma": 1e300}, "was: OverflowError"))
@example(case=edited(BURN_FEATURES, {"estimator.torque_walk": 1e282}, "was: unnamed divergence"))
@example(
    case=edited(
        CONSTANT_FEATURES,
        {"sensors.gyro_bias": [0.0, -1.8e201, 0.0], "estimator.torque_sigma": 3.6e27, "sensors.velocity_noise": 1e-8},
        "was: infinite NIS",
    )
)
def test_estimator_sections_run_or_name_the_field(work, case) -> None:
    _run("scenario: synth + estimate", work, case, synth_and_estimate)


# 60 examples: about one in four is solved (IPOPT, tenths of a second); the section's keys are
# few and mostly refused by the settings check.
@settings(FUZZ, max_examples=60)
@given(case=toml_mutations(FEATURE_BASES, ("control",)))
def test_control_section_designs_or_names_the_field(work, case) -> None:
    _run("scenario: optimise", work, case, optimise_profile)


# 40 examples: about one in four flies a closed loop (about a second each), the dearest run per case;
# the loop and truth sections have a few keys each, and its crashes are pinned below.
@settings(FUZZ, max_examples=40)
@given(case=toml_mutations(LOOP_BASES, ("loop", "truth")))
@example(
    case=edited(
        LOOP_BASES["constant-mass+features"],
        {"loop.control_rate": 1e-12},
        "was: IndexError",
    )
)
@example(
    case=edited(
        LOOP_BASES["constant-mass+features"],
        {"loop.control_rate": 5e-324},
        "was: unnamed period",
    )
)
@example(
    case=edited(
        LOOP_BASES["constant-mass+features"],
        {"truth.torque": [1.7976931348623157e308, 0.0, 0.0]},
        "was: unnamed plant failure",
    )
)
def test_loop_sections_fly_or_name_the_field(work, case) -> None:
    _run("scenario: closed loop", work, case, closed_loop_run)


# ---------------------------------------------------------------------------
# The closed-form kernels called directly from Python
# ---------------------------------------------------------------------------

#: The default motor's other keys (docs/guide/burn.md's default scenario), for the fuzzed tables.
_MOTOR = {"isp": 290.0, "inertia_burnout": (850.0, 850.0, 1400.0), "nozzle_distance": (1.2, 1.1)}
_ENTRIES = ("analytic.final_state", "burn.affine_map", "constant mass", "axial torque")


def _direct_burn(kind: str, raw: bool, body):
    """The burn of a fuzzed table: validated by Propulsion, or swapped raw into a valid Burn (a Python caller's)."""
    import numpy as np

    from spinaxis.propulsion import Propulsion

    rows = thrust_table(kind)
    if not raw:
        return Propulsion(rows, **_MOTOR, thrust_offset=(0.0, 0.0015), thrust_tilt=(0.0035, 0.0)).kernel(body)
    burn = Propulsion(thrust_table("default"), **_MOTOR, thrust_offset=(0.0, 0.0015)).kernel(body)
    times, thrust = np.array([t for t, _ in rows]), np.array([f for _, f in rows])
    return dataclasses.replace(burn, times=times, thrust=thrust)


# 150 examples: each is one call of a kernel on one case (about 20 ms; a refusal by the motor's
# check in microseconds), about 3 s in all; drawn over 4 entry points, 8 tables, raw or validated
# and 7 magnitudes of the transverse state and of the body, so each pair of entry and table is
# drawn several times.
@settings(FUZZ, max_examples=150)
@given(
    entry=st.sampled_from(_ENTRIES),
    duration=durations,
    spin=spins,
    rate=st.sampled_from((0.0, *EXTREME, 0.01)),
    scale=st.sampled_from((1.0, *EXTREME)),
    table=st.sampled_from(TABLES),
    raw=st.booleans(),
)
@example(entry="analytic.final_state", duration=60.0, spin=1e-3, rate=0.01, scale=1.0, table="default", raw=False)
@example(entry="burn.affine_map", duration=60.0, spin=1e-3, rate=0.01, scale=1.0, table="default", raw=False)
def test_the_kernels_called_directly_return_finite_numbers_or_refuse(
    work, entry, duration, spin, rate, scale, table, raw
) -> None:
    """Subnormal and huge magnitudes, durations of 1e-300 to 1e9 s, spins of 1e-12 to 1e3 rad/s and
    degenerate thrust tables, straight into the kernels: a finite result, or a ModelError or
    ScenarioError in one line; never another exception, a NaN or an infinity returned."""
    from spinaxis import analytic
    from spinaxis import burn as adiabatic

    body = (1000.0 * scale, 1000.0 * scale, 1600.0 * scale, 0.0, 1200.0 * scale)
    state0 = (rate, 0.5 * rate, spin, 0.1 * rate, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    note = f"{entry}, duration {duration!r} s, spin {spin!r} rad/s, rate {rate!r}, scale {scale!r}, {table} table"

    def call():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # validity and stability warnings are not failures
            if entry == "constant mass":
                return list(analytic.final_state(state0, body, [(0.0, duration, (1.0, 0.0, 0.0, 0.0, 0.0, 5.0))]))
            if entry == "axial torque":
                return list(analytic.final_state(state0, body, [(0.0, duration, (0.0, 0.0, 1e-3, 1.0, 0.0, 0.0))]))
            burn = _direct_burn(table, raw, body)
            schedule = [(0.0, duration, (0.5, -0.2, 0.0, 0.0, 0.0, 0.0))]
            if entry == "analytic.final_state":
                return list(analytic.final_state(state0, body, schedule, burn=burn))
            base, jac = adiabatic.affine_map(state0, body, schedule, [("state", 0), ("load", 0, 1)], burn=burn)
            return [base, jac]

    run_direct(f"direct: {entry}", call, note + (" (raw)" if raw else ""))


# ---------------------------------------------------------------------------
# The command line, end to end
# ---------------------------------------------------------------------------


def _env() -> dict[str, str]:
    return {**os.environ, "SPINAXIS_MEMORY_LIMIT": MEMORY_LIMIT, "OPENBLAS_NUM_THREADS": "1"}


# 16 examples: each starts an interpreter (about a second); the property is the command line's
# exit code and one-line message, the same code path for every command, four commands drawn.
@settings(FUZZ, max_examples=16)
@given(
    case=st.one_of(toml_mutations(CORE_BASES, CORE), toml_mutations(FEATURE_BASES, FEATURES)),
    command=st.sampled_from(("simulate", "scenario", "montecarlo", "synth")),
)
def test_command_line_exits_0_or_2_with_one_line(work, case, command) -> None:
    path = _scenario_file(work, case)
    args = {
        "simulate": ["simulate", str(path), "--out", "traj.csv", "--quiet"],
        "scenario": ["scenario", str(path)],
        "montecarlo": ["montecarlo", str(path), "--cases", "16", "--threads", "1", "--quiet", "--out", "stats.json"],
        "synth": ["synth", str(path), "--duration", "1", "--out", "meas.csv", "--quiet"],
    }[command]
    folder = work / f"cli{next(_counter)}"
    folder.mkdir()
    result = run_cli(
        "scenario: command line", args, case, cwd=folder, paths=[str(path)], roots=_roots(case), env=_env()
    )
    if result.returncode == 0:
        for name in ("traj.csv", "meas.csv"):
            if (folder / name).exists():
                assert_finite_csv(folder / name, optional=("gyro_p", "gyro_q", "gyro_r", "att_psi", "att_phi"))
        if (folder / "stats.json").exists():
            assert_finite_json(folder / "stats.json", nullable=("profile",))


def test_the_fuzzed_files_are_valid_before_mutation(work) -> None:
    """The bases themselves run: a refused base would make every mutation a rejection."""
    for name, doc in {**CORE_BASES, **FEATURE_BASES}.items():
        case = Case(toml_dumps(doc).encode(), name)
        assert _run("bases", work, case, simulate_to_csv) == "ran", name
    assert OUTCOMES["bases"]["ran"] == len(CORE_BASES) + len(FEATURE_BASES)


@pytest.mark.parametrize(
    ("error", "status", "text"),
    [
        pytest.param(MemoryError("Unable to allocate 745. GiB"), 2, "out of memory", id="memory"),
        pytest.param(KeyboardInterrupt(), 130, "interrupted", id="ctrl-c"),
    ],
)
def test_memory_running_out_and_ctrl_c_end_in_one_line(monkeypatch, capsys, error, status, text) -> None:
    """The last line of defence of main(): no traceback even when the resource checks miss."""
    from spinaxis import cli

    def run(args):
        raise error

    monkeypatch.setitem(cli.COMMANDS, "scenario", dataclasses.replace(cli.COMMANDS["scenario"], run=run))
    assert cli.main(["scenario", "--default"]) == status
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("spinaxis: error: ") and text in lines[0], lines
