"""The core sections of a scenario file: ``[body]``, ``[charge]``, ``[loads]``,
``[initial]``, ``[time]`` and ``[propulsion]``.

Every key except ``body.inertia`` and ``body.mass`` may be omitted and then
takes the default shown here (``spinaxis scenario --default``).  Inside
``[[loads.segments]]`` the torque and force default to zero.  The
``[propulsion]`` section is optional: without it the body does not burn
(the seed's constant-mass model); with it, its thrust table, ``isp``,
burnout inertias and nozzle distances are required (docs/theory/burn.md).
"""

from __future__ import annotations

from typing import Annotated

from pydantic import Field, Strict, model_validator

from ..model import duration_violation, triangle_violation
from .types import NonNegativeReal, PositiveReal, Real, Section, fail, vector

__all__ = [
    "BodySection",
    "ChargeSection",
    "SegmentSection",
    "LoadsSection",
    "InitialSection",
    "TimeSection",
    "PropulsionSection",
    "CORE_SECTIONS",
]

_TORQUE = "M1, M2, M3, N m, body-fixed"
_FORCE = "f1, f2, f3, N, body-fixed"


class BodySection(Section):
    """``[body]``: inertia (kg m^2), rotor momentum (N m s), mass (kg)."""

    section = "body"
    order = 0

    inertia: vector(PositiveReal) = Field(description="D1, D2, D3, kg m^2; z is the spin axis")
    rotor_momentum: Real = Field(0.0, description="lambda3, N m s")
    mass: PositiveReal = Field(description="kg")

    @model_validator(mode="after")
    def _triangle(self) -> BodySection:
        reason = triangle_violation(self.inertia)
        if reason is not None:
            raise fail("inertia", reason)
        return self


class ChargeSection(Section):
    """``[charge]``: e (C), H (T, >= 0), l (m, >= 0), sigma (rad)."""

    section = "charge"
    order = 1
    comment = "optional; coupling e*H*l^2*cos(sigma)"

    charge: Real = Field(0.0, description="e, C")
    field: NonNegativeReal = Field(0.0, description="H, T")
    length: NonNegativeReal = Field(0.0, description="l, m")
    field_angle: Real = Field(0.0, description="sigma, rad")


class SegmentSection(Section):
    """One ``[[loads.segments]]`` item: times in s, torque N m, force N."""

    t_start: NonNegativeReal = Field(description="s")
    t_end: Real = Field(description="s")
    torque: vector() = Field([0.0, 0.0, 0.0], description=_TORQUE)
    force: vector() = Field([0.0, 0.0, 0.0], description=_FORCE)

    @model_validator(mode="after")
    def _ordered(self) -> SegmentSection:
        if not self.t_end > self.t_start:
            raise fail("t_end", f"must be > t_start = {self.t_start!r}, got {self.t_end!r}")
        return self


class LoadsSection(Section):
    """``[loads]``: constant torque (N m) and force (N), or ``segments``."""

    section = "loads"
    order = 2

    torque: vector() = Field([0.0, 0.0, 0.0], description=_TORQUE)
    force: vector() = Field([0.0, 0.0, 0.0], description=_FORCE)
    segments: list[SegmentSection] = Field([], description="piecewise-constant loads")

    @model_validator(mode="after")
    def _segments(self) -> LoadsSection:
        if "segments" not in self.model_fields_set:
            return self
        if not self.segments:
            raise fail("segments", "must contain at least one segment")
        for key in ("torque", "force"):
            if key in self.model_fields_set:
                raise fail(key, "cannot be combined with [[loads.segments]]; give the loads per segment")
        if self.segments[0].t_start != 0.0:
            raise fail("segments[0].t_start", f"must be 0, got {self.segments[0].t_start!r}")
        for k in range(1, len(self.segments)):
            previous, current = self.segments[k - 1], self.segments[k]
            if current.t_start != previous.t_end:
                raise fail(
                    f"segments[{k}].t_start",
                    f"must equal the previous segment's t_end = {previous.t_end!r} "
                    f"(segments must be contiguous and increasing), got {current.t_start!r}",
                )
        return self


class InitialSection(Section):
    """``[initial]``: rates (rad/s), 3-1-2 angles (rad), velocity (m/s), position (m)."""

    section = "initial"
    order = 3

    rates: vector() = Field([0.01, 0.005, 6.2832], description="p, q, r, rad/s")
    angles: vector() = Field([0.0, 0.0, 0.0], description="psi, phi, theta, rad (3-1-2)")
    velocity: vector() = Field([0.0, 0.0, 0.0], description="m/s, inertial")
    position: vector() = Field([0.0, 0.0, 0.0], description="m, inertial")


class TimeSection(Section):
    """``[time]``: duration (s, > 1e-9: :func:`~spinaxis.model.duration_violation`) and samples (>= 2, incl. t = 0)."""

    section = "time"
    order = 4

    duration: PositiveReal = Field(60.0, description="s")
    steps: Annotated[int, Strict(), Field(ge=2)] = Field(2001, description="samples including t = 0")

    @model_validator(mode="after")
    def _long_enough(self) -> TimeSection:
        reason = duration_violation(self.duration)
        if reason is not None:
            raise fail("duration", reason)
        return self


class PropulsionSection(Section):
    """``[propulsion]``: a solid motor burning on the body (docs/theory/burn.md).

    ``body.mass`` and ``body.inertia`` are the values at ignition; the
    thrust's force and misalignment torque add to ``[loads]``.  After the
    last row of the thrust table the motor is out (a coast).
    """

    section = "propulsion"
    order = 5
    optional = True
    comment = "optional: a solid motor burning on the body"

    thrust: list[vector(Real, 2)] = Field(description="(t s, F N) rows, piecewise linear; F = 0 after the last row")
    isp: PositiveReal = Field(description="s; mdot = F / (g0 isp), g0 = 9.80665 m/s^2")
    inertia_burnout: vector(PositiveReal) = Field(description="kg m^2; D(t) linear in consumed propellant")
    nozzle_distance: vector(PositiveReal, 2) = Field(
        description="m, centre of mass to exit plane, at ignition and at burnout"
    )
    exit_radius2: NonNegativeReal = Field(0.0, description="m^2, mean-square radius of the exit flow")
    thrust_offset: vector(Real, 2) = Field([0.0, 0.0], description="m, lateral offset (dx, dy) of the thrust line")
    thrust_tilt: vector(Real, 2) = Field([0.0, 0.0], description="rad, tilt (ax, ay) of the thrust direction")

    @model_validator(mode="after")
    def _table(self) -> PropulsionSection:
        if len(self.thrust) < 2:
            raise fail("thrust", f"needs at least 2 rows [t, F], got {len(self.thrust)}")
        if self.thrust[0][0] < 0.0:
            raise fail("thrust[0]", f"time must be >= 0 s, got {self.thrust[0][0]!r}")
        for k in range(1, len(self.thrust)):
            if not self.thrust[k][0] > self.thrust[k - 1][0]:
                raise fail(
                    f"thrust[{k}]",
                    f"time must be > the previous row's {self.thrust[k - 1][0]!r} s (times must increase), "
                    f"got {self.thrust[k][0]!r}",
                )
        for k, (_, force) in enumerate(self.thrust):
            if force < 0.0:
                raise fail(f"thrust[{k}]", f"thrust must be >= 0 N, got {force!r}")
        reason = triangle_violation(self.inertia_burnout)
        if reason is not None:
            raise fail("inertia_burnout", reason)
        return self


#: The core sections, in file order; ``[body]`` is the only required one.
CORE_SECTIONS: tuple[type[Section], ...] = (
    BodySection,
    ChargeSection,
    LoadsSection,
    InitialSection,
    TimeSection,
    PropulsionSection,
)
