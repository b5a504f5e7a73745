"""Validated parameter types: body, charge, loads, state and load schedules.

These frozen dataclasses are the user-facing boundary of the numerical
kernels. They check their values once, when they are built, and convert to
the plain tuples every kernel takes (``docs/architecture.md``):

* ``Body.as_tuple()``  -> ``(D1, D2, D3, lam, mass)``
* ``Loads.as_tuple()`` -> ``(M1, M2, M3, f1, f2, f3)``
* ``State.as_tuple()`` -> ``(p, q, r, psi, phi, theta, v1, v2, v3, x1, x2, x3)``
* ``Schedule.kernel()`` -> ``[(t_start, t_end, load6), ...]``

:func:`overlay` is the one place where disturbance loads and a control
torque profile are combined into one schedule (the optimiser, the Monte
Carlo and the closed loop all use it), with one time tolerance,
:data:`TIME_RTOL`.

All quantities are SI with angles in radians. Invalid values raise
:class:`~spinaxis.errors.ScenarioError` naming the offending attribute.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

from .errors import ScenarioError

__all__ = [
    "TRIANGLE_RTOL",
    "TIME_RTOL",
    "time_tolerance",
    "Piece",
    "overlay",
    "overlay_pieces",
    "loads_at",
    "run_loads",
    "Charge",
    "Body",
    "Loads",
    "State",
    "Segment",
    "Schedule",
    "constant_schedule",
    "schedule_from_table",
    "check_finite",
    "check_vector3",
    "triangle_violation",
    "duration_violation",
]

#: Relative slack allowed in the triangle inequality ``D1 + D2 >= D3`` so that
#: a body exactly on the boundary (a thin flat disc, ``D3 = D1 + D2``) is not
#: rejected because of round-off in its inputs.
TRIANGLE_RTOL = 1e-12

#: Relative tolerance (times ``max(1, |t|)`` in s) below which two
#: breakpoints of a schedule or a control profile are the same instant.
TIME_RTOL = 1e-9


def time_tolerance(scale: float) -> float:
    """Times closer than this (s) near ``scale`` are the same instant.

    Parameters
    ----------
    scale : float
        Time that sets the size of the tolerance, s (a duration, a schedule's
        end or the time being compared).

    Returns
    -------
    float
        :data:`TIME_RTOL` ``* max(1, |scale|)``, s.

    Examples
    --------
    >>> time_tolerance(60.0) == TIME_RTOL * 60.0, time_tolerance(0.0) == TIME_RTOL
    (True, True)
    """
    return TIME_RTOL * max(1.0, abs(scale))


_INERTIA_NAMES = ("D1", "D2", "D3")


# ---------------------------------------------------------------------------
# Shared checks (also used by the scenario schema, so the messages agree)
# ---------------------------------------------------------------------------


def check_finite(value: object, name: str) -> float:
    """Return ``value`` as a finite float or raise :class:`ScenarioError`.

    Parameters
    ----------
    value : object
        Candidate number. ``bool`` and strings are rejected even though
        Python can convert them.
    name : str
        Field name used in the error.

    Returns
    -------
    float
        The value converted to ``float``.

    Raises
    ------
    ScenarioError
        If ``value`` is not a real number, or is NaN or infinite.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ScenarioError(name, f"must be a number, got {type(value).__name__}")
    number = float(value)
    if not math.isfinite(number):
        raise ScenarioError(name, f"must be finite, got {number!r}")
    return number


def check_vector3(values: object, name: str) -> tuple[float, float, float]:
    """Return a 3-sequence of finite numbers as a tuple of floats.

    Parameters
    ----------
    values : sequence of 3 numbers
        Candidate vector.
    name : str
        Field name used in the error.

    Returns
    -------
    tuple of 3 float

    Raises
    ------
    ScenarioError
        If ``values`` does not hold exactly three finite numbers.
    """
    if isinstance(values, (str, bytes)) or not isinstance(values, Iterable):
        raise ScenarioError(name, "must be a sequence of 3 numbers")
    items = list(values)
    if len(items) != 3:
        raise ScenarioError(name, f"must have exactly 3 elements, got {len(items)}")
    return tuple(check_finite(v, f"{name}[{i}]") for i, v in enumerate(items))  # type: ignore[return-value]


def triangle_violation(inertia: Sequence[float]) -> str | None:
    """Describe the first violated triangle inequality of principal inertias.

    A rigid body's principal moments of inertia satisfy
    ``D1 + D2 >= D3``, ``D2 + D3 >= D1`` and ``D3 + D1 >= D2``
    (up to :data:`TRIANGLE_RTOL`).

    Parameters
    ----------
    inertia : sequence of 3 float
        ``(D1, D2, D3)`` in kg m^2.

    Returns
    -------
    str or None
        A human-readable reason, or ``None`` if all three inequalities hold.
    """
    for k in range(3):
        a, b, c = (k + 1) % 3, (k + 2) % 3, k
        lhs = inertia[a] + inertia[b]
        if lhs < inertia[c] * (1.0 - TRIANGLE_RTOL):
            na, nb, nc = sorted((_INERTIA_NAMES[a], _INERTIA_NAMES[b])) + [_INERTIA_NAMES[c]]
            return f"inertias violate the triangle inequality {na} + {nb} >= {nc} ({lhs!r} < {inertia[c]!r})"
    return None


def duration_violation(duration: float) -> str | None:
    """Describe why the duration of a run is too short to mean anything.

    A run no longer than :func:`time_tolerance` of itself (:data:`TIME_RTOL`
    s, below 1 s) ends at the instant it starts: the kernels take times that
    close as one instant (an interval that short is empty), and the sample
    spacing of a grid over it may not even be a normal float.

    Parameters
    ----------
    duration : float
        Length of the run, s (already known to be finite and > 0).

    Returns
    -------
    str or None
        A human-readable reason, or ``None`` if the duration is long enough.

    Examples
    --------
    >>> duration_violation(60.0) is None, duration_violation(1e-12) is None
    (True, False)
    """
    tolerance = time_tolerance(duration)
    if duration > tolerance:
        return None
    return (
        f"must be longer than {tolerance:g} s, the time resolution of a schedule (spinaxis.model.TIME_RTOL): "
        f"a shorter run ends at the instant it starts, got {duration!r}"
    )


def _set(obj: object, name: str, value: object) -> None:
    """Assign an attribute on a frozen dataclass during ``__post_init__``."""
    object.__setattr__(obj, name, value)


# ---------------------------------------------------------------------------
# Parameter dataclasses
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Charge:
    """Electric charge of the body in a magnetic field.

    The charge enters the closed forms only through the axial coupling
    ``e H l^2 cos(sigma)``, which is subtracted from the rotor momentum
    (docs/theory/seed-model.md, "Symbols").

    Parameters
    ----------
    charge : float, default 0.0
        Net charge ``e``, in C.
    field : float, default 0.0
        Magnetic field strength ``H``, in T. Must be >= 0 (direction is
        carried by ``field_angle``).
    length : float, default 0.0
        Characteristic length ``l``, in m. Must be >= 0.
    field_angle : float, default 0.0
        Angle ``sigma`` between the field and the spin axis, in rad.

    Examples
    --------
    >>> Charge(charge=2.0, field=0.5, length=3.0).coupling
    9.0
    """

    charge: float = 0.0
    field: float = 0.0
    length: float = 0.0
    field_angle: float = 0.0

    def __post_init__(self) -> None:
        for name in ("charge", "field", "length", "field_angle"):
            _set(self, name, check_finite(getattr(self, name), name))
        for name in ("field", "length"):
            if getattr(self, name) < 0.0:
                raise ScenarioError(name, f"must be >= 0, got {getattr(self, name)!r}")

    @property
    def coupling(self) -> float:
        """Axial charge coupling ``e H l^2 cos(sigma)``, in N m s."""
        return self.charge * self.field * self.length**2 * math.cos(self.field_angle)


@dataclass(frozen=True)
class Body:
    """A nearly axisymmetric rigid gyrostat; body axis z is the spin axis.

    Parameters
    ----------
    inertia : tuple of 3 float
        Principal moments of inertia ``(D1, D2, D3)``, in kg m^2. Each must
        be > 0 and together they must satisfy the triangle inequality.
    rotor_momentum : float, default 0.0
        Gyrostatic (internal rotor) angular momentum ``lambda3`` along z,
        in N m s.
    mass : float, default 1.0
        Mass ``m``, in kg; must be > 0.
    charge : Charge or None, default None
        Optional charge terms; ``None`` means an uncharged body.

    Examples
    --------
    >>> body = Body(inertia=(10.0, 10.0, 16.0), rotor_momentum=1.5, mass=100.0)
    >>> body.as_tuple()
    (10.0, 10.0, 16.0, 1.5, 100.0)
    """

    inertia: tuple[float, float, float]
    rotor_momentum: float = 0.0
    mass: float = 1.0
    charge: Charge | None = None

    def __post_init__(self) -> None:
        inertia = check_vector3(self.inertia, "inertia")
        for i, value in enumerate(inertia):
            if value <= 0.0:
                raise ScenarioError("inertia", f"{_INERTIA_NAMES[i]} must be > 0, got {value!r}")
        reason = triangle_violation(inertia)
        if reason is not None:
            raise ScenarioError("inertia", reason)
        _set(self, "inertia", inertia)
        _set(self, "rotor_momentum", check_finite(self.rotor_momentum, "rotor_momentum"))
        mass = check_finite(self.mass, "mass")
        if mass <= 0.0:
            raise ScenarioError("mass", f"must be > 0, got {mass!r}")
        _set(self, "mass", mass)
        if self.charge is not None and not isinstance(self.charge, Charge):
            raise ScenarioError("charge", "must be a Charge or None")

    @property
    def coupling(self) -> float:
        """Charge coupling ``e H l^2 cos(sigma)`` in N m s (0 when uncharged)."""
        return 0.0 if self.charge is None else self.charge.coupling

    @property
    def lam(self) -> float:
        """Effective axial momentum ``lam = lambda3 - e H l^2 cos(sigma)``, N m s."""
        return self.rotor_momentum - self.coupling

    def as_tuple(self) -> tuple[float, float, float, float, float]:
        """Kernel form of the body.

        Returns
        -------
        tuple of 5 float
            ``(D1, D2, D3, lam, mass)`` (kg m^2, N m s, kg).
        """
        d1, d2, d3 = self.inertia
        return (d1, d2, d3, self.lam, self.mass)


@dataclass(frozen=True)
class Loads:
    """Constant body-fixed torque and force.

    Parameters
    ----------
    torque : tuple of 3 float, default (0, 0, 0)
        ``(M1, M2, M3)``, in N m, body axes. The closed-form models need
        ``M3 == 0``.
    force : tuple of 3 float, default (0, 0, 0)
        ``(f1, f2, f3)``, in N, body axes (thrust is ``f3``).

    Examples
    --------
    >>> Loads(torque=(0.02, -0.01, 0.0), force=(0.3, -0.2, 50.0)).as_tuple()
    (0.02, -0.01, 0.0, 0.3, -0.2, 50.0)
    """

    torque: tuple[float, float, float] = (0.0, 0.0, 0.0)
    force: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        _set(self, "torque", check_vector3(self.torque, "torque"))
        _set(self, "force", check_vector3(self.force, "force"))

    def as_tuple(self) -> tuple[float, float, float, float, float, float]:
        """Kernel form of the loads.

        Returns
        -------
        tuple of 6 float
            ``(M1, M2, M3, f1, f2, f3)`` (N m, N).
        """
        return (*self.torque, *self.force)  # type: ignore[return-value]

    @classmethod
    def from_tuple(cls, values: Sequence[float]) -> Loads:
        """Build from the kernel form.

        Parameters
        ----------
        values : sequence of 6 float
            ``(M1, M2, M3, f1, f2, f3)`` (N m, N).

        Returns
        -------
        Loads
        """
        items = list(values)
        if len(items) != 6:
            raise ScenarioError("loads", f"must have exactly 6 elements, got {len(items)}")
        return cls(torque=tuple(items[:3]), force=tuple(items[3:]))  # type: ignore[arg-type]


@dataclass(frozen=True)
class State:
    """Full 12-component state at one instant.

    Parameters
    ----------
    rates : tuple of 3 float, default (0, 0, 0)
        Body angular velocity ``(p, q, r)``, in rad/s.
    angles : tuple of 3 float, default (0, 0, 0)
        3-1-2 Euler angles ``(psi, phi, theta)``, in rad; body-to-inertial
        rotation ``R = R3(theta) R1(psi) R2(phi)``.
    velocity : tuple of 3 float, default (0, 0, 0)
        Inertial velocity ``(v1, v2, v3)``, in m/s.
    position : tuple of 3 float, default (0, 0, 0)
        Inertial position ``(x1, x2, x3)``, in m.

    Examples
    --------
    >>> State(rates=(0.0, 0.0, 2.0)).as_tuple()[:4]
    (0.0, 0.0, 2.0, 0.0)
    """

    rates: tuple[float, float, float] = (0.0, 0.0, 0.0)
    angles: tuple[float, float, float] = (0.0, 0.0, 0.0)
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("rates", "angles", "velocity", "position"):
            _set(self, name, check_vector3(getattr(self, name), name))

    def as_tuple(self) -> tuple[float, ...]:
        """Kernel form of the state.

        Returns
        -------
        tuple of 12 float
            ``(p, q, r, psi, phi, theta, v1, v2, v3, x1, x2, x3)``.
        """
        return (*self.rates, *self.angles, *self.velocity, *self.position)

    @classmethod
    def from_tuple(cls, values: Sequence[float]) -> State:
        """Build from the 12-component kernel form (see :meth:`as_tuple`).

        Parameters
        ----------
        values : sequence of 12 float
            ``(p, q, r, psi, phi, theta, v1, v2, v3, x1, x2, x3)``.

        Returns
        -------
        State

        Raises
        ------
        ScenarioError
            If ``values`` does not have 12 finite entries.
        """
        items = [float(v) if isinstance(v, numbers.Real) and not isinstance(v, bool) else v for v in values]
        if len(items) != 12:
            raise ScenarioError("state", f"must have exactly 12 elements, got {len(items)}")
        return cls(
            rates=tuple(items[0:3]),  # type: ignore[arg-type]
            angles=tuple(items[3:6]),  # type: ignore[arg-type]
            velocity=tuple(items[6:9]),  # type: ignore[arg-type]
            position=tuple(items[9:12]),  # type: ignore[arg-type]
        )


@dataclass(frozen=True)
class Segment:
    """Loads held constant over ``t_start <= t < t_end``.

    Parameters
    ----------
    t_start : float
        Segment start time, in s; must be >= 0.
    t_end : float
        Segment end time, in s; must be > ``t_start``.
    loads : Loads, default Loads()
        Body-fixed torque and force on the segment.
    """

    t_start: float
    t_end: float
    loads: Loads = field(default_factory=Loads)

    def __post_init__(self) -> None:
        t_start = check_finite(self.t_start, "t_start")
        t_end = check_finite(self.t_end, "t_end")
        if t_start < 0.0:
            raise ScenarioError("t_start", f"must be >= 0, got {t_start!r}")
        if t_end <= t_start:
            raise ScenarioError("t_end", f"must be > t_start = {t_start!r}, got {t_end!r}")
        if not isinstance(self.loads, Loads):
            raise ScenarioError("loads", "must be a Loads instance")
        _set(self, "t_start", t_start)
        _set(self, "t_end", t_end)

    @property
    def duration(self) -> float:
        """Segment length ``t_end - t_start``, in s."""
        return self.t_end - self.t_start

    def kernel(self) -> tuple[float, float, tuple[float, ...]]:
        """Kernel form of the segment.

        Returns
        -------
        tuple
            ``(t_start, t_end, (M1, M2, M3, f1, f2, f3))`` (s; N m, N).
        """
        return (self.t_start, self.t_end, self.loads.as_tuple())


class Schedule(tuple):
    """Piecewise-constant loads: a tuple of contiguous :class:`Segment`.

    The segments must start at ``t = 0`` and follow each other without gaps
    or overlaps (``segments[k].t_end == segments[k + 1].t_start`` exactly),
    so they tile ``[0, t_end]``.

    Parameters
    ----------
    segments : iterable of Segment
        At least one segment.

    Raises
    ------
    ScenarioError
        If the segments are empty, not Segments, do not start at 0, or are not
        contiguous. The field is ``segments[k]`` for the offending segment.

    Examples
    --------
    >>> sched = constant_schedule(Loads(torque=(1.0, 0.0, 0.0)), 10.0)
    >>> sched.t_end, len(sched)
    (10.0, 1)
    """

    def __new__(cls, segments: Iterable[Segment] = ()) -> Schedule:
        items = tuple(segments)
        if not items:
            raise ScenarioError("segments", "must contain at least one segment")
        for k, seg in enumerate(items):
            if not isinstance(seg, Segment):
                raise ScenarioError(f"segments[{k}]", "must be a Segment")
        if items[0].t_start != 0.0:
            raise ScenarioError("segments[0].t_start", f"must be 0, got {items[0].t_start!r}")
        for k in range(1, len(items)):
            if items[k].t_start != items[k - 1].t_end:
                raise ScenarioError(
                    f"segments[{k}].t_start",
                    f"must equal the previous segment's t_end = {items[k - 1].t_end!r} "
                    f"(segments must be contiguous and increasing), got {items[k].t_start!r}",
                )
        return super().__new__(cls, items)

    def __repr__(self) -> str:
        return f"Schedule({tuple.__repr__(self)})"

    @property
    def t_end(self) -> float:
        """End time of the last segment, in s."""
        return self[-1].t_end

    def kernel(self) -> list[tuple[float, float, tuple[float, ...]]]:
        """Kernel form of the schedule.

        Returns
        -------
        list of (t_start, t_end, load6)
            One tuple per segment (s; N m, N).
        """
        return [seg.kernel() for seg in self]

    def overlay(self, control: Iterable[Sequence[float]]) -> Schedule:
        """These loads plus a control torque profile (see :func:`overlay`).

        Parameters
        ----------
        control : iterable of (t_start, t_end, M1, M2)
            Control torques (N m) on intervals (s); zero outside them.

        Returns
        -------
        Schedule
            On the union of both sets of breakpoints, over ``[0, t_end]``.
        """
        return Schedule(
            Segment(a, b, Loads.from_tuple(load)) for a, b, load in overlay(self.kernel(), control, end=self.t_end)
        )

    @property
    def has_axial_torque(self) -> bool:
        """True if any segment has ``M3 != 0`` (the spin changes: the closed form is then :mod:`spinaxis.burn`'s)."""
        return any(seg.loads.torque[2] != 0.0 for seg in self)


def constant_schedule(loads: Loads, duration: float) -> Schedule:
    """A single-segment schedule holding ``loads`` over ``[0, duration]``.

    Parameters
    ----------
    loads : Loads
        Constant body-fixed torque and force.
    duration : float
        Length of the schedule, in s; must be > 0.

    Returns
    -------
    Schedule
    """
    duration = check_finite(duration, "duration")
    if duration <= 0.0:
        raise ScenarioError("duration", f"must be > 0, got {duration!r}")
    return Schedule((Segment(0.0, duration, loads),))


def schedule_from_table(rows: Iterable[Sequence[float]]) -> Schedule:
    """Build a schedule from table rows ``(t_start, t_end, M1, M2, M3, f1, f2, f3)``.

    Parameters
    ----------
    rows : iterable of sequences of 8 float
        One row per segment, in time order; times in s, torques in N m,
        forces in N (body axes). A 2-D array of shape (K, 8) works too.

    Returns
    -------
    Schedule

    Raises
    ------
    ScenarioError
        For a row of the wrong length, a non-finite value, ``t_end <= t_start``,
        a first row not starting at 0, or rows that are not contiguous. The
        field is ``rows[k]`` (0-based) followed by the column name.

    Examples
    --------
    >>> sched = schedule_from_table([(0, 5, 1, 0, 0, 0, 0, 10),
    ...                              (5, 8, 0, 0, 0, 0, 0, 10)])
    >>> [seg.t_end for seg in sched]
    [5.0, 8.0]
    """
    columns = ("t_start", "t_end", "M1", "M2", "M3", "f1", "f2", "f3")
    segments = []
    for k, row in enumerate(rows):
        values = list(row)
        if len(values) != len(columns):
            raise ScenarioError(f"rows[{k}]", f"must have {len(columns)} columns {columns}, got {len(values)}")
        numbers_ = [check_finite(v, f"rows[{k}].{c}") for v, c in zip(values, columns)]
        try:
            seg = Segment(numbers_[0], numbers_[1], Loads(tuple(numbers_[2:5]), tuple(numbers_[5:8])))
        except ScenarioError as exc:
            raise ScenarioError(f"rows[{k}].{exc.field}", exc.reason) from None
        segments.append(seg)
    try:
        return Schedule(segments)
    except ScenarioError as exc:
        raise ScenarioError(exc.field.replace("segments", "rows", 1), exc.reason) from None


class Piece(NamedTuple):
    """One constant-load piece of an overlaid schedule.

    Attributes
    ----------
    t_start, t_end : float
        Interval, s.
    load : tuple of 6 float
        The disturbance load on the piece, ``(M1, M2, M3, f1, f2, f3)``
        (N m, N), without the control torque.
    control : int or None
        Index of the control interval active on the piece; None where no
        control interval covers it.
    """

    t_start: float
    t_end: float
    load: tuple
    control: int | None


def overlay_pieces(schedule, control, *, start=None, end=None) -> list[Piece]:
    """Pieces on which both the loads and the control are constant.

    Parameters
    ----------
    schedule : sequence of (t_start, t_end, load6)
        Kernel schedule of the disturbance loads (s; N m, N), contiguous and
        covering ``[start, end]``.
    control : iterable of (t_start, t_end, ...)
        Control intervals (s), sorted and not overlapping; only their times
        are used here.
    start, end : float, optional
        Window of the result, s; default the schedule's own span.

    Returns
    -------
    list of Piece
        Contiguous pieces tiling ``[start, end]``: their breakpoints are the
        schedule's and the control's inside the window, where breakpoints
        closer than :data:`TIME_RTOL` ``* max(1, |end|)`` are merged.  A
        time on a boundary belongs to the later piece.
    """
    schedule = list(schedule)
    rows = [tuple(float(v) for v in row[:2]) for row in control]
    start = float(schedule[0][0]) if start is None else float(start)
    end = float(schedule[-1][1]) if end is None else float(end)
    tol = time_tolerance(end)
    points = sorted([start, end] + [float(t) for seg in schedule for t in seg[:2]] + [t for row in rows for t in row])
    edges = [start]
    for t in points:
        if start + tol < t < end - tol and t - edges[-1] > tol:
            edges.append(t)
    edges.append(end)
    pieces = []
    for a, b in zip(edges[:-1], edges[1:]):
        mid = 0.5 * (a + b)
        load = next((seg[2] for seg in schedule if seg[0] <= mid < seg[1]), schedule[-1][2])
        k = next((i for i, (t0, t1) in enumerate(rows) if t0 <= mid < t1), None)
        pieces.append(Piece(a, b, tuple(float(x) for x in load), k))
    return pieces


def overlay(schedule, control, *, start=None, end=None) -> list[tuple[float, float, tuple]]:
    """Disturbance loads plus control torques, as one kernel schedule.

    Parameters
    ----------
    schedule : sequence of (t_start, t_end, load6)
        Kernel schedule of the disturbance loads (s; N m, N).
    control : iterable of (t_start, t_end, M1, M2)
        Control torques (N m, body axes) on sorted, non-overlapping
        intervals (s); zero outside them.
    start, end : float, optional
        Window of the result, s; default the schedule's own span.

    Returns
    -------
    list of (t_start, t_end, load6)
        The pieces of :func:`overlay_pieces`, each load plus the control
        torque active on it.

    Examples
    --------
    >>> overlay([(0.0, 10.0, (1.0, 0, 0, 0, 0, 5.0))], [(2.0, 4.0, 0.5, -0.5)])
    [(0.0, 2.0, (1.0, 0.0, 0.0, 0.0, 0.0, 5.0)), (2.0, 4.0, (1.5, -0.5, 0.0, 0.0, 0.0, 5.0)), \
(4.0, 10.0, (1.0, 0.0, 0.0, 0.0, 0.0, 5.0))]
    """
    rows = [tuple(float(v) for v in row) for row in control]
    out = []
    for piece in overlay_pieces(schedule, rows, start=start, end=end):
        load = piece.load
        if piece.control is not None:
            m1, m2 = rows[piece.control][2], rows[piece.control][3]
            load = (load[0] + m1, load[1] + m2, *load[2:])
        out.append((piece.t_start, piece.t_end, load))
    return out


def loads_at(schedule, t):
    """The loads of a kernel schedule at sample times.

    Parameters
    ----------
    schedule : sequence of (t_start, t_end, load6)
        Contiguous segments (s; N m, N).
    t : array_like, shape (N,)
        Times, s; a time on a segment boundary takes the later segment (the
        last segment holds its end).

    Returns
    -------
    ndarray, shape (N, 6)
        ``M1, M2, M3, f1, f2, f3`` at each time (N m, N).

    Examples
    --------
    >>> loads_at([(0.0, 1.0, (1, 0, 0, 0, 0, 0)), (1.0, 2.0, (2, 0, 0, 0, 0, 0))], [0.5, 1.0, 2.0])[:, 0]
    array([1., 2., 2.])
    """
    import numpy as np  # this module stays importable without the numerics

    t = np.asarray(t, dtype=float)
    starts = np.array([float(seg[0]) for seg in schedule])
    table = np.array([[float(v) for v in seg[2]] for seg in schedule]).reshape(len(schedule), 6)
    index = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(schedule) - 1)
    return table[index]


def run_loads(t, states, body, schedule, *, burn=None):
    """Body force, inertias and mass of a closed-form run at its samples.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times, s.
    states : sequence of 12
        The closed-form trajectory at ``t`` (its shape sets the broadcast).
    body : sequence of 5
        ``D1, D2, D3, lam, mass`` (at ignition with a burn).
    schedule : sequence of (t_start, t_end, load6)
        The loads flown (disturbances and control), kernel form.
    burn : spinaxis.propulsion.Burn, optional
        The motor: its thrust force, mass and inertias at ``t`` are used.

    Returns
    -------
    force : list of 3
        ``f1, f2, f3``, N: numbers for constant loads without a burn, else
        arrays of shape ``(N, 1, ...)``.
    inertia : sequence of 3
        ``D1, D2, D3``, kg m^2, the same.
    mass : float or ndarray
        kg, the same.
    """
    import numpy as np  # this module stays importable without the numerics

    t = np.asarray(t, dtype=float)
    lead = (-1,) + (1,) * (np.ndim(states[0]) - 1)
    if len(schedule) == 1:  # constant loads: the same force at every sample
        force = [float(v) for v in schedule[0][2][3:6]]
    else:
        loads = loads_at(schedule, t)
        force = [loads[:, 3 + k].reshape(lead) for k in range(3)]
    inertia, mass = body[:3], body[4]
    if burn is not None:
        now = burn.at(t)
        force = [f + np.reshape(g, lead) for f, g in zip(force, now.force)]
        inertia, mass = [np.reshape(d, lead) for d in now.inertia], np.reshape(now.mass, lead)
    return force, inertia, mass
