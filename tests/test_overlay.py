"""Loads plus a control profile: one overlay, one time tolerance, one CSV.

References: a brute-force evaluation of "disturbance load at t plus the
control row active at t" on a dense grid of times, and hypothesis-generated
schedules and profiles.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spinaxis.errors import InputFileError
from spinaxis.model import TIME_RTOL, Loads, Schedule, Segment, overlay, overlay_pieces
from spinaxis.torque_profile import PROFILE_COLUMNS, Profile, read_profile, write_profile


def _load_at(schedule, rows, t):
    """Brute force: the disturbance at t plus the control row covering t."""
    load = next((seg[2] for seg in schedule if seg[0] <= t < seg[1]), schedule[-1][2])
    m = next(((r[2], r[3]) for r in rows if r[0] <= t < r[1]), (0.0, 0.0))
    return (load[0] + m[0], load[1] + m[1], *load[2:])


@st.composite
def cases(draw):
    cuts = sorted(set(draw(st.lists(st.floats(0.5, 59.5), max_size=4))))
    edges = [0.0, *cuts, 60.0]
    schedule = [
        (a, b, (draw(st.floats(-5, 5)), draw(st.floats(-5, 5)), 0.0, 1.0, 2.0, 100.0))
        for a, b in zip(edges[:-1], edges[1:])
    ]
    times = sorted(set(draw(st.lists(st.floats(0.0, 60.0), min_size=2, max_size=10))))
    rows = [
        (a, b, draw(st.floats(-50, 50)), draw(st.floats(-50, 50))) for a, b in zip(times[::2], times[1::2]) if b > a
    ]
    return schedule, rows


# 60 examples: overlay is pure Python on a few rows (well under a millisecond); the brute-force
# comparison at 240 instants is the cost, and 60 schedules cover gaps, overlaps and shared edges.
@settings(max_examples=60, deadline=None, derandomize=True)
@given(cases())
def test_overlay_equals_the_brute_force_sum_everywhere(case) -> None:
    schedule, rows = case
    merged = overlay(schedule, rows)
    assert merged[0][0] == 0.0 and merged[-1][1] == 60.0
    for (_, b, _), (a, _, _) in zip(merged[:-1], merged[1:]):
        assert a == b  # contiguous, exactly
    for t in np.linspace(0.0, 60.0, 241)[:-1]:
        piece = next(p for p in merged if p[0] <= t < p[1])
        expected = _load_at(schedule, rows, t)
        # Away from breakpoints (within the tolerance) the loads agree.
        edges = [x for seg in schedule for x in seg[:2]] + [x for r in rows for x in r[:2]]
        if min(abs(t - e) for e in edges) > 1e-6:
            np.testing.assert_allclose(piece[2], expected, rtol=0, atol=1e-12)


def test_breakpoints_closer_than_the_tolerance_are_one() -> None:
    schedule = [(0.0, 10.0, (1.0, 0, 0, 0, 0, 0))]
    eps = 0.1 * TIME_RTOL * 10.0
    rows = [(0.0, 5.0, 1.0, 0.0), (5.0 + eps, 10.0, 2.0, 0.0)]
    merged = overlay(schedule, rows)
    assert [p[:2] for p in merged] == [(0.0, 5.0), (5.0, 10.0)]
    assert [p[2][0] for p in merged] == [2.0, 3.0]


def test_a_window_cuts_the_result() -> None:
    schedule = [(0.0, 5.0, (1.0, 0, 0, 0, 0, 0)), (5.0, 10.0, (2.0, 0, 0, 0, 0, 0))]
    merged = overlay(schedule, [(3.0, 7.0, 0.5, 0.0)], start=4.0, end=8.0)
    assert merged == [
        (4.0, 5.0, (1.5, 0.0, 0.0, 0.0, 0.0, 0.0)),
        (5.0, 7.0, (2.5, 0.0, 0.0, 0.0, 0.0, 0.0)),
        (7.0, 8.0, (2.0, 0.0, 0.0, 0.0, 0.0, 0.0)),
    ]


def test_indexed_pieces_name_the_control_row() -> None:
    schedule = [(0.0, 6.0, (1.0, 0, 0, 0, 0, 0)), (6.0, 10.0, (2.0, 0, 0, 0, 0, 0))]
    edges = np.linspace(0.0, 10.0, 5)
    pieces = overlay_pieces(schedule, zip(edges[:-1], edges[1:]))
    assert [p.control for p in pieces] == [0, 1, 2, 2, 3]
    assert [p.load[0] for p in pieces] == [1.0, 1.0, 1.0, 2.0, 2.0]


def test_schedule_overlay_is_a_schedule() -> None:
    sched = Schedule([Segment(0.0, 4.0, Loads((1.0, 0.0, 0.0), (0.0, 0.0, 10.0)))])
    out = sched.overlay([(1.0, 2.0, 3.0, -1.0)])
    assert isinstance(out, Schedule)
    assert [s.loads.torque for s in out] == [(1.0, 0.0, 0.0), (4.0, -1.0, 0.0), (1.0, 0.0, 0.0)]


# -- the profile CSV ------------------------------------------------------------


def test_profile_round_trips_at_full_precision(tmp_path) -> None:
    rows = np.array([[0.0, 1.0 / 3.0, np.pi, -np.e], [1.0 / 3.0, 2.0, 1e-300, 7.0]])
    path = write_profile(rows, tmp_path / "p.csv")
    assert path.read_text().splitlines()[0] == ",".join(PROFILE_COLUMNS)
    back = read_profile(path, contiguous=True)
    np.testing.assert_array_equal(back.array(), rows)
    assert back.lines == (2, 3)
    write_profile(back, tmp_path / "q.csv")
    assert (tmp_path / "q.csv").read_text() == path.read_text()


@pytest.mark.parametrize(
    ("text", "line", "column", "fragment"),
    [
        ("t,t_end,M1,M2\n0,1,0,0\n", 1, None, "header"),
        ("t_start,t_end,M1,M2\n0,1,0\n", 2, None, "expected 4 columns"),
        ("t_start,t_end,M1,M2\n0,1,x,0\n", 2, 3, "not a number"),
        ("t_start,t_end,M1,M2\n0,1,nan,0\n", 2, 3, "finite"),
        ("t_start,t_end,M1,M2\n-1,1,0,0\n", 2, 1, ">= 0"),
        ("t_start,t_end,M1,M2\n2,1,0,0\n", 2, 2, "t_end must be > t_start"),
        ("t_start,t_end,M1,M2\n0,2,0,0\n1,3,0,0\n", 3, 1, "must not overlap"),
        ("t_start,t_end,M1,M2\n", None, None, "no data rows"),
    ],
)
def test_a_bad_profile_names_line_and_column(tmp_path, text, line, column, fragment) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(InputFileError) as info:
        read_profile(path)
    assert (info.value.line, info.value.column) == (line, column)
    assert fragment in info.value.reason


def test_a_warm_start_profile_must_be_contiguous(tmp_path) -> None:
    path = tmp_path / "gap.csv"
    path.write_text("t_start,t_end,M1,M2\n0,1,0,0\n2,3,0,0\n")
    assert len(read_profile(path).rows) == 2
    with pytest.raises(InputFileError, match="previous t_end"):
        read_profile(path, contiguous=True)


def test_a_profile_past_the_duration_names_its_row(tmp_path) -> None:
    path = tmp_path / "long.csv"
    path.write_text("t_start,t_end,M1,M2\n0,30,1,0\n30,61,1,0\n")
    profile = read_profile(path)
    profile.check_within(61.0)
    with pytest.raises(InputFileError) as info:
        profile.check_within(60.0)
    assert (info.value.line, info.value.column) == (3, 2)
    assert Profile(((0.0, 1.0, 0.0, 0.0),)).end == 1.0
