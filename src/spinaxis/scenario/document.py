"""The user-level scenario: reading, validating and the embedded default.

A scenario file is TOML with SI units and radians.  It is validated by the
file model of :mod:`spinaxis.scenario.registry` (the core sections and every
registered feature section); a failure becomes one
:class:`~spinaxis.errors.ScenarioError` whose ``field`` is the dotted TOML
path and whose ``reason`` says what is wrong.  A feature reads its own
section with :meth:`Scenario.settings`.
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np
from pydantic import ValidationError

from ..errors import ScenarioError
from ..model import Body, Charge, Loads, Schedule, Segment, State, constant_schedule, duration_violation
from ..propulsion import Burn, Propulsion
from .messages import to_scenario_error
from .registry import file_model
from .types import Section

__all__ = [
    "DEFAULT_SCENARIO_TOML",
    "CONSTANT_MASS_TOML",
    "EXAMPLES",
    "Scenario",
    "validate_scenario_dict",
    "loads_scenario",
    "load_scenario",
    "default_scenario",
    "example_scenario",
]

S = TypeVar("S", bound=Section)

DEFAULT_SCENARIO_TOML = """\
# spinaxis scenario file (TOML, SI units, radians)
[body]
inertia = [1000.0, 1000.0, 1600.0]   # D1, D2, D3, kg m^2; z is the spin axis
rotor_momentum = 0.0                 # lambda3, N m s
mass = 1200.0                        # kg
[charge]                             # optional; coupling e*H*l^2*cos(sigma)
charge = 0.0                         # e, C
field = 0.0                          # H, T
length = 0.0                         # l, m
field_angle = 0.0                    # sigma, rad
[loads]
torque = [0.0, 0.0, 0.0]             # M1, M2, M3, N m, body-fixed
force = [0.0, 0.0, 0.0]              # f1, f2, f3, N, body-fixed
[initial]
rates = [0.01, 0.005, 6.2832]        # p, q, r, rad/s
angles = [0.0, 0.0, 0.0]             # psi, phi, theta, rad (3-1-2)
velocity = [0.0, 0.0, 0.0]           # m/s, inertial
position = [0.0, 0.0, 0.0]           # m, inertial
[time]
duration = 60.0                      # s
steps = 2001                         # samples including t = 0
[propulsion]                         # optional: a solid motor burning on the body
thrust = [[0.0, 12000.0], [57.0, 12000.0], [60.0, 0.0]] # (t s, F N) rows, piecewise linear; F = 0 after the last row
isp = 290.0                          # s; mdot = F / (g0 isp), g0 = 9.80665 m/s^2
inertia_burnout = [850.0, 850.0, 1400.0] # kg m^2; D(t) linear in consumed propellant
nozzle_distance = [1.2, 1.1]         # m, centre of mass to exit plane, at ignition and at burnout
exit_radius2 = 0.05                  # m^2, mean-square radius of the exit flow
thrust_offset = [0.0, 0.0015]        # m, lateral offset (dx, dy) of the thrust line
thrust_tilt = [0.0035, 0.0]          # rad, tilt (ax, ay) of the thrust direction
"""
"""The embedded default scenario: a spin-stabilised solid-motor burn (docs/theory/burn.md):
12 kN for 57 s with a 3 s tail-off, 247 kg of propellant, the inertias
falling to 850 and 1400 kg m^2, jet damping, and a thrust line 1.5 mm off
the centre of mass and tilted 3.5 mrad."""

CONSTANT_MASS_TOML = """\
# spinaxis scenario file (TOML, SI units, radians)
[body]
inertia = [1000.0, 1000.0, 1600.0]   # D1, D2, D3, kg m^2; z is the spin axis
rotor_momentum = 0.0                 # lambda3, N m s
mass = 1200.0                        # kg
[charge]                             # optional; coupling e*H*l^2*cos(sigma)
charge = 0.0                         # e, C
field = 0.0                          # H, T
length = 0.0                         # l, m
field_angle = 0.0                    # sigma, rad
[loads]
torque = [18.0, 0.0, 0.0]            # M1, M2, M3, N m, body-fixed
force = [42.0, 0.0, 12000.0]         # f1, f2, f3, N, body-fixed
[initial]
rates = [0.01, 0.005, 6.2832]        # p, q, r, rad/s
angles = [0.0, 0.0, 0.0]             # psi, phi, theta, rad (3-1-2)
velocity = [0.0, 0.0, 0.0]           # m/s, inertial
position = [0.0, 0.0, 0.0]           # m, inertial
[time]
duration = 60.0                      # s
steps = 2001                         # samples including t = 0
"""
"""The seed's constant-mass case: the same motor as constant loads on a body
that does not burn (example ``constant-mass``)."""

#: Named example scenarios (``spinaxis scenario --example NAME``).
EXAMPLES: dict[str, str] = {"constant-mass": CONSTANT_MASS_TOML}


@dataclass(frozen=True)
class Scenario:
    """A validated simulation scenario.

    Parameters
    ----------
    body : Body
        Rigid gyrostat parameters.
    loads : Loads or Schedule
        Constant loads over ``[0, duration]``, or a piecewise-constant
        schedule that covers it.
    initial : State
        State at ``t = 0``.
    duration : float
        Simulated time span, in s; > 0.
    steps : int
        Number of samples of :meth:`time_grid`, including ``t = 0``; >= 2.
    propulsion : Propulsion or None, optional
        A solid motor burning on the body (``[propulsion]``, docs/theory/burn.md);
        ``body`` then holds the mass and inertias at ignition.  None (the
        default) is the seed's constant-mass body.
    raw : dict, optional
        The validated scenario file as plain Python values, every section
        with its defaults filled in (a feature section only when the file
        gives it).  Features read their sections with :meth:`settings`; for
        ``body`` ... ``propulsion`` the attributes above are authoritative.

    Examples
    --------
    >>> sc = default_scenario()
    >>> sc.time_grid().shape, sc.duration
    ((2001,), 60.0)
    """

    body: Body
    loads: Loads | Schedule
    initial: State
    duration: float
    steps: int
    propulsion: Propulsion | None = None
    raw: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)
    _settings: dict[str, Section] = field(default_factory=dict, init=False, compare=False, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.body, Body):
            raise ScenarioError("body", "must be a Body")
        if not isinstance(self.loads, (Loads, Schedule)):
            raise ScenarioError("loads", "must be a Loads or a Schedule")
        if not isinstance(self.initial, State):
            raise ScenarioError("initial", "must be a State")
        if isinstance(self.duration, bool) or not isinstance(self.duration, (int, float)):
            raise ScenarioError("time.duration", "must be a number")
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ScenarioError("time.duration", f"must be > 0, got {self.duration!r}")
        reason = duration_violation(float(self.duration))
        if reason is not None:
            raise ScenarioError("time.duration", reason)
        object.__setattr__(self, "duration", float(self.duration))
        if isinstance(self.steps, bool) or not isinstance(self.steps, (int, np.integer)):
            raise ScenarioError("time.steps", "must be an integer")
        if self.steps < 2:
            raise ScenarioError("time.steps", f"must be >= 2, got {self.steps!r}")
        object.__setattr__(self, "steps", int(self.steps))
        if isinstance(self.loads, Schedule) and self.loads.t_end < self.duration:
            raise ScenarioError(
                "loads.segments",
                f"must cover [0, time.duration]: last t_end = {self.loads.t_end!r} < duration = {self.duration!r}",
            )
        if self.propulsion is not None:
            if not isinstance(self.propulsion, Propulsion):
                raise ScenarioError("propulsion", "must be a Propulsion or None")
            try:
                self.propulsion.check_body(self.body.inertia, self.body.mass)
            except ScenarioError as exc:
                raise ScenarioError(f"propulsion.{exc.field}", exc.reason) from None

    def burn(self) -> Burn | None:
        """The burn in the kernels' array form, or None without ``[propulsion]``.

        Returns
        -------
        spinaxis.propulsion.Burn or None
        """
        return None if self.propulsion is None else self.propulsion.kernel(self.body.as_tuple())

    def time_grid(self) -> np.ndarray:
        """The sample times of the scenario.

        Returns
        -------
        ndarray, shape (steps,)
            ``linspace(0, duration, steps)``, s.
        """
        return np.linspace(0.0, self.duration, self.steps)

    def schedule(self) -> Schedule:
        """The loads as a schedule.

        Returns
        -------
        Schedule
            One segment over ``[0, duration]`` if the loads are constant.
        """
        if isinstance(self.loads, Schedule):
            return self.loads
        return constant_schedule(self.loads, self.duration)

    def settings(self, section: type[S]) -> S:
        """One section of the scenario as its typed model.

        Parameters
        ----------
        section : type
            The section's :class:`~spinaxis.scenario.types.Section` subclass,
            e.g. ``ControlSection``.

        Returns
        -------
        Section
            The file's table validated by ``section``, or ``section()`` (its
            defaults) when the scenario has no such table.

        Raises
        ------
        ScenarioError
            If the table in :attr:`raw` is invalid (a scenario built in
            Python with a bad ``raw``), naming the key.
        TypeError
            If ``section`` is not a top-level section class.

        Examples
        --------
        >>> from spinaxis.scenario import TimeSection
        >>> default_scenario().settings(TimeSection).steps
        2001
        """
        name = getattr(section, "section", "")
        if not (isinstance(section, type) and issubclass(section, Section) and name):
            raise TypeError(f"settings() takes a top-level Section class, got {section!r}")
        cached = self._settings.get(name)
        if isinstance(cached, section):
            return cached
        values = self.raw.get(name)
        try:
            value = section() if values is None else section.model_validate(values)
        except ValidationError as exc:
            raise to_scenario_error(exc, prefix=name) from None
        self._settings[name] = value
        return value


def _build(validated: Section) -> Scenario:
    """Turn a validated file model into a :class:`Scenario`."""
    b, c, lo, ini, tm = (validated.body, validated.charge, validated.loads, validated.initial, validated.time)
    charge = None
    if (c.charge, c.field, c.length, c.field_angle) != (0.0, 0.0, 0.0, 0.0):
        charge = Charge(c.charge, c.field, c.length, c.field_angle)
    body = Body(tuple(b.inertia), b.rotor_momentum, b.mass, charge)
    loads: Loads | Schedule
    if lo.segments:
        loads = Schedule(Segment(s.t_start, s.t_end, Loads(tuple(s.torque), tuple(s.force))) for s in lo.segments)
    else:
        loads = Loads(tuple(lo.torque), tuple(lo.force))
    initial = State(tuple(ini.rates), tuple(ini.angles), tuple(ini.velocity), tuple(ini.position))
    motor = validated.propulsion
    propulsion = None
    if motor is not None:
        propulsion = Propulsion(
            thrust=tuple(tuple(row) for row in motor.thrust),
            isp=motor.isp,
            inertia_burnout=tuple(motor.inertia_burnout),
            nozzle_distance=tuple(motor.nozzle_distance),
            exit_radius2=motor.exit_radius2,
            thrust_offset=tuple(motor.thrust_offset),
            thrust_tilt=tuple(motor.thrust_tilt),
        )
    return Scenario(
        body=body,
        loads=loads,
        initial=initial,
        duration=tm.duration,
        steps=tm.steps,
        propulsion=propulsion,
        raw=validated.model_dump(),
    )


def validate_scenario_dict(data: Mapping[str, Any]) -> Scenario:
    """Validate a parsed scenario (nested dicts, as from ``tomllib``).

    Parameters
    ----------
    data : mapping
        Parsed TOML document.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        Naming the first offending field by its dotted TOML path.
    """
    try:
        validated = file_model().model_validate(dict(data))
    except ValidationError as exc:
        raise to_scenario_error(exc) from None
    try:
        return _build(validated)
    except ScenarioError as exc:  # defensive: the schema should catch these first
        raise ScenarioError(exc.field, exc.reason) from None


def loads_scenario(text: str, source: str = "<string>") -> Scenario:
    """Parse and validate scenario TOML text.

    Parameters
    ----------
    text : str
        TOML document.
    source : str, default "<string>"
        Name used as the error field for TOML syntax errors.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        For a TOML syntax error (field ``source``, reason with the line and,
        inside the document, the column) or an invalid value (field is the
        dotted TOML path).
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(source, f"invalid TOML: {_at_line(str(exc), text)}") from None
    except RecursionError:  # tomllib reads nested arrays and inline tables recursively
        raise ScenarioError(
            source, f"invalid TOML: arrays or inline tables nested too deeply (at line {_deep_line(text)})"
        ) from None
    return validate_scenario_dict(data)


def _at_line(message: str, text: str) -> str:
    """A tomllib message with a line number also when the problem is at the end of the document."""
    last = text.count("\n") + 1
    return message.replace("(at end of document)", f"(at end of document, line {last})")


#: Nesting of arrays and inline tables beyond which :func:`_deep_line` reports the line.
_MAX_NESTING = 64


def _deep_line(text: str) -> int:
    """1-based line where arrays or inline tables first nest deeper than :data:`_MAX_NESTING` (1 if never)."""
    depth, line, quote = 0, 1, ""
    for char in text:
        if char == "\n":
            line += 1
        elif quote:
            quote = "" if char == quote else quote
        elif char in "\"'":
            quote = char
        elif char in "[{":
            depth += 1
            if depth > _MAX_NESTING:
                return line
        elif char in "]}":
            depth -= 1
    return 1


def load_scenario(path: str | os.PathLike[str]) -> Scenario:
    """Read and validate a scenario TOML file.

    Parameters
    ----------
    path : str or path-like
        Scenario file (UTF-8 TOML, with or without a byte-order mark).

    Returns
    -------
    Scenario

    Raises
    ------
    FileNotFoundError, PermissionError, IsADirectoryError
        If the file cannot be read.
    ScenarioError
        If it is not UTF-8 TOML (the reason gives the line) or a value is
        invalid.  A leading UTF-8 byte-order mark is allowed.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> tmp = pathlib.Path(tempfile.mkdtemp()) / "s.toml"
    >>> _ = tmp.write_text("[body]\\ninertia = [10, 10, 16]\\nmass = 100\\n")
    >>> load_scenario(tmp).body.mass
    100.0
    """
    source = os.fspath(path)
    with open(path, "rb") as handle:
        content = handle.read()
    try:
        text = content.decode("utf-8-sig")  # a byte-order mark (as some editors write) is not content
    except UnicodeDecodeError as exc:
        line = content.count(b"\n", 0, exc.start) + 1
        raise ScenarioError(source, f"not UTF-8 text (at line {line}, byte {exc.start})") from None
    return loads_scenario(text, source=source)


def default_scenario() -> Scenario:
    """The embedded default scenario (:data:`DEFAULT_SCENARIO_TOML`).

    Returns
    -------
    Scenario
    """
    return loads_scenario(DEFAULT_SCENARIO_TOML, source="<default scenario>")


def example_scenario(name: str) -> Scenario:
    """One of the named example scenarios (:data:`EXAMPLES`).

    Parameters
    ----------
    name : str
        ``"constant-mass"``: the seed's constant-mass case (the motor as
        constant loads, no burn), on which the seed's figures are built.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        For an unknown name, listing the known ones.

    Examples
    --------
    >>> example_scenario("constant-mass").propulsion is None
    True
    """
    if name not in EXAMPLES:
        raise ScenarioError("example", f"unknown example {name!r}; choose one of {', '.join(EXAMPLES)}")
    return loads_scenario(EXAMPLES[name], source=f"<example {name}>")
