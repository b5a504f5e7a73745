"""Scenario files: every bad-input case names its field; defaults round-trip."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spinaxis.errors import ScenarioError
from spinaxis.model import Body, Charge, Loads, Schedule, Segment, State
from spinaxis.scenario import (
    CONSTANT_MASS_TOML,
    DEFAULT_SCENARIO_TOML,
    InitialSection,
    LoadsSection,
    Scenario,
    TimeSection,
    default_scenario,
    example_scenario,
    load_scenario,
    loads_scenario,
    scenario_to_toml,
)

BODY = "[body]\ninertia = [10.0, 10.0, 16.0]\nmass = 100.0\n"

# (TOML text, expected field, a fragment of the expected reason)
BAD_INPUTS = [
    pytest.param(BODY + "colour = 3\n", "body.colour", "unknown key", id="unknown-key"),
    pytest.param(BODY + "[bogus]\nx = 1\n", "bogus", "unknown key", id="unknown-section"),
    pytest.param(BODY + "[time]\nduration = 5.0\nstep = 10\n", "time.step", "unknown key", id="unknown-key-typo"),
    pytest.param("[body]\ninertia = [10.0, 10.0, 16.0]\n", "body.mass", "missing", id="missing-mass"),
    pytest.param("[body]\nmass = 1.0\n", "body.inertia", "missing", id="missing-inertia"),
    pytest.param("[time]\nduration = 5.0\n", "body", "missing", id="missing-body"),
    pytest.param(
        BODY + "[[loads.segments]]\nt_end = 5.0\n",
        "loads.segments[0].t_start",
        "missing",
        id="missing-segment-key",
    ),
    pytest.param(
        '[body]\ninertia = [10.0, 10.0, 16.0]\nmass = "heavy"\n',
        "body.mass",
        "must be a number",
        id="string-for-number",
    ),
    pytest.param("[body]\ninertia = [10.0, 10.0, 16.0]\nmass = true\n", "body.mass", "must be a number", id="bool"),
    pytest.param("[body]\ninertia = 10.0\nmass = 1.0\n", "body.inertia", "must be an array", id="scalar-for-vector"),
    pytest.param("[body]\ninertia = [10.0, 10.0]\nmass = 1.0\n", "body.inertia", "exactly 3", id="short-vector"),
    pytest.param("body = 1.0\n", "body", "must be a table", id="value-for-table"),
    pytest.param(BODY + "[time]\nsteps = 10.5\n", "time.steps", "integer", id="float-steps"),
    pytest.param("[body]\ninertia = [10.0, 10.0, 16.0]\nmass = nan\n", "body.mass", "finite", id="nan"),
    pytest.param("[body]\ninertia = [10.0, 10.0, 16.0]\nmass = inf\n", "body.mass", "finite", id="inf"),
    pytest.param(BODY + "[initial]\nrates = [0.0, -inf, 1.0]\n", "initial.rates", "finite", id="inf-in-vector"),
    pytest.param(BODY + "[loads]\nforce = [0.0, 0.0, nan]\n", "loads.force", "finite", id="nan-in-vector"),
    pytest.param("[body]\ninertia = [10.0, 10.0, 16.0]\nmass = 2e15\n", "body.mass", "exceeds 1e+15", id="huge"),
    pytest.param(BODY + "[loads]\ntorque = [0.0, -1e300, 0.0]\n", "loads.torque", "in magnitude", id="huge-in-vector"),
    pytest.param("[body]\ninertia = [10.0, 0.0, 16.0]\nmass = 1.0\n", "body.inertia", "> 0", id="zero-inertia"),
    pytest.param(
        "[body]\ninertia = [-10.0, 10.0, 16.0]\nmass = 1.0\n",
        "body.inertia",
        "> 0",
        id="negative-inertia",
    ),
    pytest.param("[body]\ninertia = [10.0, 10.0, 16.0]\nmass = 0.0\n", "body.mass", "> 0", id="zero-mass"),
    pytest.param("[body]\ninertia = [10.0, 10.0, 16.0]\nmass = -5\n", "body.mass", "> 0", id="negative-mass"),
    pytest.param(
        "[body]\ninertia = [10.0, 10.0, 20.5]\nmass = 1.0\n",
        "body.inertia",
        "triangle inequality D1 + D2 >= D3",
        id="triangle-D3",
    ),
    pytest.param(
        "[body]\ninertia = [30.0, 10.0, 16.0]\nmass = 1.0\n",
        "body.inertia",
        "triangle inequality D2 + D3 >= D1",
        id="triangle-D1",
    ),
    pytest.param(
        "[body]\ninertia = [10.0, 30.0, 16.0]\nmass = 1.0\n",
        "body.inertia",
        "triangle inequality D1 + D3 >= D2",
        id="triangle-D2",
    ),
    pytest.param(BODY + "[time]\nsteps = 1\n", "time.steps", ">= 2", id="steps-1"),
    pytest.param(BODY + "[time]\nsteps = -3\n", "time.steps", ">= 2", id="steps-negative"),
    pytest.param(BODY + "[time]\nduration = 0.0\n", "time.duration", "> 0", id="duration-0"),
    pytest.param(BODY + "[time]\nduration = -1.0\n", "time.duration", "> 0", id="duration-negative"),
    pytest.param(BODY + "[charge]\nlength = -1.0\n", "charge.length", ">= 0", id="negative-length"),
    pytest.param(
        BODY
        + "[[loads.segments]]\nt_start = 0.0\nt_end = 10.0\n"
        + "[[loads.segments]]\nt_start = 12.0\nt_end = 60.0\n",
        "loads.segments[1].t_start",
        "contiguous",
        id="segment-gap",
    ),
    pytest.param(
        BODY + "[[loads.segments]]\nt_start = 0.0\nt_end = 0.0\n",
        "loads.segments[0].t_end",
        "must be > t_start",
        id="segment-empty",
    ),
    pytest.param(
        BODY + "[[loads.segments]]\nt_start = 1.0\nt_end = 60.0\n",
        "loads.segments[0].t_start",
        "must be 0",
        id="segment-late-start",
    ),
    pytest.param(
        BODY + "[[loads.segments]]\nt_start = 0.0\nt_end = 30.0\n",
        "loads.segments",
        "must cover",
        id="segments-short",
    ),
    pytest.param(
        BODY + "[loads]\ntorque = [1.0, 0.0, 0.0]\n[[loads.segments]]\nt_start = 0.0\nt_end = 60.0\n",
        "loads.torque",
        "cannot be combined",
        id="segments-and-constant",
    ),
]


@pytest.mark.parametrize(("text", "field", "reason"), BAD_INPUTS)
def test_bad_input_names_the_field(text: str, field: str, reason: str) -> None:
    with pytest.raises(ScenarioError) as info:
        loads_scenario(text)
    assert info.value.field == field
    assert reason in info.value.reason
    assert str(info.value) == f"{field}: {info.value.reason}"
    assert "\n" not in str(info.value)


def test_scenario_error_is_a_value_error() -> None:
    with pytest.raises(ValueError):
        loads_scenario("[body]\nmass = 1.0\n")


def test_unknown_key_lists_the_allowed_keys() -> None:
    with pytest.raises(ScenarioError) as info:
        loads_scenario(BODY + "rotor_mommentum = 1.0\n")
    assert "rotor_momentum" in info.value.reason


def test_unknown_key_is_reported_before_the_missing_key_it_explains() -> None:
    with pytest.raises(ScenarioError) as info:
        loads_scenario("[body]\ninertia = [10.0, 10.0, 16.0]\nmas = 100.0\n")
    assert info.value.field == "body.mas"
    assert info.value.reason.startswith("unknown key")


def test_toml_syntax_error_in_file_names_file_and_line(tmp_path) -> None:
    path = tmp_path / "broken.toml"
    path.write_text("[body]\ninertia = [10.0, 10.0, 16.0\nmass = 1.0\n", encoding="utf-8")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert info.value.field == str(path)
    assert "line" in info.value.reason


def test_toml_syntax_error_in_text_names_source() -> None:
    with pytest.raises(ScenarioError) as info:
        loads_scenario("[body\n", source="mine.toml")
    assert info.value.field == "mine.toml"
    assert "line 1" in info.value.reason


def test_non_utf8_file_is_a_scenario_error(tmp_path) -> None:
    path = tmp_path / "latin1.toml"
    path.write_bytes(b"# caf\xe9\n" + BODY.encode())
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert info.value.field == str(path)


def test_missing_file_raises_file_not_found(tmp_path) -> None:
    with pytest.raises(FileNotFoundError):
        load_scenario(tmp_path / "absent.toml")


def test_thin_disc_on_the_triangle_boundary_is_accepted() -> None:
    scenario = loads_scenario("[body]\ninertia = [10.0, 10.0, 20.0]\nmass = 1.0\n")
    assert scenario.body.inertia == (10.0, 10.0, 20.0)


def test_integers_are_accepted_as_reals() -> None:
    scenario = loads_scenario("[body]\ninertia = [10, 10, 16]\nmass = 100\n[time]\nduration = 5\n")
    assert scenario.body.mass == 100.0 and isinstance(scenario.body.mass, float)
    assert scenario.duration == 5.0


# -- the default scenario ------------------------------------------------------


def test_default_scenario_has_the_documented_values() -> None:
    sc = default_scenario()
    assert sc.body == Body((1000.0, 1000.0, 1600.0), 0.0, 1200.0, None)
    assert sc.loads == Loads((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert sc.initial == State((0.01, 0.005, 6.2832), (0.0, 0.0, 0.0))
    assert (sc.duration, sc.steps) == (60.0, 2001)
    motor = sc.propulsion
    assert motor.thrust == ((0.0, 12000.0), (57.0, 12000.0), (60.0, 0.0))
    assert (motor.isp, motor.inertia_burnout, motor.nozzle_distance) == (290.0, (850.0, 850.0, 1400.0), (1.2, 1.1))
    assert (motor.exit_radius2, motor.thrust_offset, motor.thrust_tilt) == (0.05, (0.0, 0.0015), (0.0035, 0.0))


def test_the_constant_mass_example_is_the_seed_case() -> None:
    sc = example_scenario("constant-mass")
    assert sc.propulsion is None
    assert sc.loads == Loads((18.0, 0.0, 0.0), (42.0, 0.0, 12000.0))
    assert scenario_to_toml(sc) == CONSTANT_MASS_TOML
    # The same motor: 18 N m from the thrust-line offset, 42 N of side force from the tilt.
    motor = default_scenario().propulsion
    assert motor.thrust[0][1] * motor.thrust_offset[1] == pytest.approx(18.0)
    assert motor.thrust[0][1] * motor.thrust_tilt[0] == pytest.approx(42.0)
    with pytest.raises(ScenarioError, match="unknown example"):
        example_scenario("seed")


def test_default_scenario_round_trips_through_toml() -> None:
    sc = default_scenario()
    text = scenario_to_toml(sc)
    assert text == DEFAULT_SCENARIO_TOML
    assert loads_scenario(text) == sc


def test_omitted_sections_take_the_default_file_values() -> None:
    body_only = loads_scenario("[body]\ninertia = [1000.0, 1000.0, 1600.0]\nmass = 1200.0\n")
    default = default_scenario()
    # An omitted [propulsion] is no motor; every other section is the default file's.
    assert body_only.propulsion is None
    assert (body_only.body, body_only.loads, body_only.initial) == (default.body, default.loads, default.initial)
    assert (body_only.duration, body_only.steps) == (default.duration, default.steps)


def test_section_defaults_match_the_default_file() -> None:
    data = tomllib.loads(DEFAULT_SCENARIO_TOML)
    assert LoadsSection().model_dump(exclude={"segments"}) == data["loads"]
    assert InitialSection().model_dump() == data["initial"]
    assert TimeSection().model_dump() == data["time"]


def test_time_grid_and_schedule() -> None:
    sc = loads_scenario(BODY + "[time]\nduration = 2.0\nsteps = 5\n")
    np.testing.assert_array_equal(sc.time_grid(), [0.0, 0.5, 1.0, 1.5, 2.0])
    assert sc.schedule().kernel() == [(0.0, 2.0, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0))]


def test_raw_holds_the_core_sections_and_settings_reads_any() -> None:
    from spinaxis.controllers.design.settings import ControlSection

    sc = loads_scenario(BODY)
    assert set(sc.raw) == {"body", "charge", "loads", "initial", "time"}
    assert sc.settings(TimeSection) == TimeSection(duration=60.0, steps=2001)
    # A feature section the file omits reads as its defaults.
    assert sc.settings(ControlSection) == ControlSection()
    given = loads_scenario(BODY + "[control]\nsegments = 12\n")
    assert given.settings(ControlSection).segments == 12
    with pytest.raises(TypeError, match="top-level Section"):
        sc.settings(dict)


# -- segments and charge -------------------------------------------------------

SEGMENTS = (
    BODY
    + "[time]\nduration = 10.0\nsteps = 11\n"
    + "[[loads.segments]]\nt_start = 0.0\nt_end = 4.0\ntorque = [0.5, 0.0, 0.0]\n"
    + "force = [0.0, 0.0, 50.0]\n"
    + "[[loads.segments]]\nt_start = 4.0\nt_end = 10.0\n"
)


def test_segments_become_a_schedule() -> None:
    sc = loads_scenario(SEGMENTS)
    assert isinstance(sc.loads, Schedule)
    assert sc.schedule().kernel() == [
        (0.0, 4.0, (0.5, 0.0, 0.0, 0.0, 0.0, 50.0)),
        (4.0, 10.0, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)),
    ]


def test_segments_round_trip_through_toml() -> None:
    sc = loads_scenario(SEGMENTS)
    assert loads_scenario(scenario_to_toml(sc)) == sc


def test_charge_enters_through_lam() -> None:
    sc = loads_scenario(
        BODY + "rotor_momentum = 2.0\n[charge]\ncharge = 0.5\nfield = 2.0\nlength = 1.5\n" + "field_angle = 0.25\n"
    )
    expected = 2.0 - 0.5 * 2.0 * 1.5**2 * math.cos(0.25)
    assert sc.body.lam == pytest.approx(expected, rel=1e-15)
    assert sc.body.charge == Charge(0.5, 2.0, 1.5, 0.25)
    assert loads_scenario(scenario_to_toml(sc)) == sc


def test_extra_sections_in_raw_are_written_back() -> None:
    base = default_scenario()
    extra = {
        "control": {"gain": 0.25, "name": 'pd "x"', "enabled": True, "limits": [1, 2.5]},
        "dispersions": {"body": {"mass": 0.01}, "cases": [{"seed": 1}, {"seed": 2}]},
    }
    sc = Scenario(base.body, base.loads, base.initial, base.duration, base.steps, raw={**base.raw, **extra})
    parsed = tomllib.loads(scenario_to_toml(sc))
    assert parsed["control"] == extra["control"]
    assert parsed["dispersions"] == extra["dispersions"]


# -- the Scenario dataclass checks its own values ------------------------------


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"duration": 0.0}, "time.duration"),
        ({"duration": math.nan}, "time.duration"),
        ({"steps": 1}, "time.steps"),
        ({"steps": 2.0}, "time.steps"),
    ],
)
def test_scenario_dataclass_validates(kwargs: dict, field: str) -> None:
    base = default_scenario()
    args = {
        "body": base.body,
        "loads": base.loads,
        "initial": base.initial,
        "duration": base.duration,
        "steps": base.steps,
    }
    args.update(kwargs)
    with pytest.raises(ScenarioError) as info:
        Scenario(**args)
    assert info.value.field == field


def test_scenario_dataclass_rejects_short_schedule() -> None:
    base = default_scenario()
    short = Schedule([Segment(0.0, 10.0, Loads())])
    with pytest.raises(ScenarioError) as info:
        Scenario(base.body, short, base.initial, 60.0, 11)
    assert info.value.field == "loads.segments"


# -- property: any valid scenario survives TOML round trip exactly -------------

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)
positive = st.floats(min_value=1e-3, max_value=1e6, allow_nan=False, allow_infinity=False)
vec3 = st.tuples(finite, finite, finite)


@st.composite
def scenarios(draw: st.DrawFn) -> Scenario:
    d1, d2 = draw(positive), draw(positive)
    d3 = draw(st.floats(min_value=abs(d1 - d2) + 1e-3, max_value=d1 + d2, allow_nan=False))
    body = Body((d1, d2, d3), draw(finite), draw(positive))
    return Scenario(
        body=body,
        loads=Loads(draw(vec3), draw(vec3)),
        initial=State(draw(vec3), draw(vec3), draw(vec3), draw(vec3)),
        duration=draw(positive),
        steps=draw(st.integers(min_value=2, max_value=10**6)),
    )


# 60 examples: a TOML round trip takes milliseconds; 60 draws reach every field's extremes.
@settings(max_examples=60, derandomize=True, database=None, deadline=None)
@given(scenarios())
def test_valid_scenarios_round_trip(scenario: Scenario) -> None:
    assert loads_scenario(scenario_to_toml(scenario)) == scenario


def test_docs_document_the_default_scenario() -> None:
    from pathlib import Path

    page = Path(__file__).resolve().parents[1] / "docs" / "guide" / "simulate.md"
    text = page.read_text(encoding="utf-8")
    block = text.split("(default-scenario)=\n```toml\n", 1)[1].split("```", 1)[0]
    assert DEFAULT_SCENARIO_TOML.split("\n", 1)[1] == block
