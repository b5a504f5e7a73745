"""Parameter dataclasses: validation names the field; kernel tuples are exact."""

from __future__ import annotations

import math

import numpy as np
import pytest

from spinaxis.errors import ScenarioError
from spinaxis.model import (
    Body,
    Charge,
    Loads,
    Schedule,
    Segment,
    State,
    constant_schedule,
    schedule_from_table,
)


def test_body_kernel_tuple_includes_charge_coupling() -> None:
    charge = Charge(charge=1.5, field=0.2, length=2.0, field_angle=math.pi / 3)
    body = Body((10.0, 11.0, 16.0), rotor_momentum=3.0, mass=100.0, charge=charge)
    coupling = 1.5 * 0.2 * 2.0**2 * 0.5
    assert charge.coupling == pytest.approx(coupling, rel=1e-15)
    assert body.as_tuple() == pytest.approx((10.0, 11.0, 16.0, 3.0 - coupling, 100.0), rel=1e-15)
    assert Body((1.0, 1.0, 1.0)).lam == 0.0


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"inertia": (1.0, 1.0, 3.0)}, "inertia"),
        ({"inertia": (0.0, 1.0, 1.0)}, "inertia"),
        ({"inertia": (1.0, 1.0)}, "inertia"),
        ({"inertia": (1.0, math.nan, 1.0)}, "inertia[1]"),
        ({"inertia": (1.0, 1.0, 1.0), "mass": 0.0}, "mass"),
        ({"inertia": (1.0, 1.0, 1.0), "mass": "1"}, "mass"),
        ({"inertia": (1.0, 1.0, 1.0), "rotor_momentum": math.inf}, "rotor_momentum"),
        ({"inertia": (1.0, 1.0, 1.0), "charge": 3.0}, "charge"),
    ],
)
def test_body_validation(kwargs: dict, field: str) -> None:
    with pytest.raises(ScenarioError) as info:
        Body(**kwargs)
    assert info.value.field == field


def test_charge_rejects_negative_length_and_field() -> None:
    with pytest.raises(ScenarioError, match="length"):
        Charge(length=-1.0)
    with pytest.raises(ScenarioError, match="field"):
        Charge(field=-1.0)


def test_vectors_are_converted_to_float_tuples() -> None:
    loads = Loads(torque=np.array([1, 2, 0]), force=[0, 0, 5])
    assert loads.torque == (1.0, 2.0, 0.0) and all(type(v) is float for v in loads.torque)
    assert loads.as_tuple() == (1.0, 2.0, 0.0, 0.0, 0.0, 5.0)
    assert Loads.from_tuple(loads.as_tuple()) == loads
    with pytest.raises(ScenarioError) as info:
        Loads(torque=(True, 0.0, 0.0))
    assert info.value.field == "torque[0]"


def test_state_tuple_round_trip() -> None:
    values = tuple(float(k) / 7.0 for k in range(12))
    state = State.from_tuple(values)
    assert state.as_tuple() == values
    assert state.rates == values[:3] and state.position == values[9:]
    with pytest.raises(ScenarioError):
        State.from_tuple(values[:11])


def test_segment_validation() -> None:
    with pytest.raises(ScenarioError) as info:
        Segment(2.0, 2.0)
    assert info.value.field == "t_end"
    with pytest.raises(ScenarioError) as info:
        Segment(-1.0, 2.0)
    assert info.value.field == "t_start"


def test_schedule_from_table_and_kernel_form() -> None:
    rows = [(0, 5, 1, 0, 0, 0, 0, 10), (5, 8, 0, -1, 0, 0, 0, 10)]
    sched = schedule_from_table(rows)
    assert isinstance(sched, tuple) and len(sched) == 2
    assert sched.t_end == 8.0
    assert sched.kernel() == [
        (0.0, 5.0, (1.0, 0.0, 0.0, 0.0, 0.0, 10.0)),
        (5.0, 8.0, (0.0, -1.0, 0.0, 0.0, 0.0, 10.0)),
    ]
    assert schedule_from_table(np.array(rows, dtype=float)) == sched
    assert not sched.has_axial_torque


@pytest.mark.parametrize(
    ("rows", "field"),
    [
        ([(0, 5, 1, 0, 0, 0, 0)], "rows[0]"),
        ([(0, 5, 1, 0, 0, 0, 0, math.nan)], "rows[0].f3"),
        ([(0, 5, 0, 0, 0, 0, 0, 0), (6, 8, 0, 0, 0, 0, 0, 0)], "rows[1].t_start"),
        ([(0, 5, 0, 0, 0, 0, 0, 0), (5, 4, 0, 0, 0, 0, 0, 0)], "rows[1].t_end"),
        ([(1, 5, 0, 0, 0, 0, 0, 0)], "rows[0].t_start"),
        ([], "rows"),
    ],
)
def test_schedule_from_table_rejects_bad_rows(rows: list, field: str) -> None:
    with pytest.raises(ScenarioError) as info:
        schedule_from_table(rows)
    assert info.value.field == field


def test_constant_schedule() -> None:
    loads = Loads(torque=(0.0, 0.0, 0.1))
    sched = constant_schedule(loads, 3.0)
    assert sched == Schedule([Segment(0.0, 3.0, loads)])
    assert sched.has_axial_torque
    with pytest.raises(ScenarioError) as info:
        constant_schedule(loads, 0.0)
    assert info.value.field == "duration"


def test_dataclasses_are_frozen() -> None:
    body = Body((1.0, 1.0, 1.0))
    with pytest.raises(AttributeError):
        body.mass = 2.0  # type: ignore[misc]
