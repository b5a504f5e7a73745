"""The ``[control]`` scenario section: the torque-profile design problem.

The section is optional. When a scenario file has no ``[control]`` table,
:attr:`spinaxis.scenario.Scenario.raw` has no ``"control"`` key (the file and
its TOML output stay exactly as before) and
``scenario.settings(ControlSection)`` returns the defaults below. When the
table is given, it is validated here like every other section: unknown
keys, wrong types, NaN or inf are errors that name the dotted TOML path
(``control.max_torque``, ``control.terminal.coning``).

.. code-block:: toml

    [control]
    segments = 40                 # piecewise-constant segments over [0, duration]
    axes = ["x", "y"]             # body axes with a control torquer
    max_torque = [50.0, 50.0]     # N m, bound on each axis (one per entry of axes)
    cost = "effort"               # "effort" (integral |M|^2) | "fuel" (integral |M1| + |M2|)
    mode = "segments"             # "segments" | "pulses"
    pulses = 2                    # pulses per axis, in pulse mode
    # impulse_budget = 600.0      # optional, N m s: integral of |M1| + |M2|
    solver = "ipopt"              # "ipopt" | "qp" (fixed segments, effort cost)
    margin = 0.01                 # design to (1 - margin) x each tolerance
    [control.terminal]            # tolerances at t = duration; omit a key to leave it free
    coning = 1e-5                 # rad/s
    drift = 1e-3                  # m/s
    pointing = 1e-4               # rad
    # nutation = 1e-4             # rad
    [control.robust]              # optional: relative 1-sigma dispersions, checked at +-level sigma
                                  # (the burn time across the whole interval)
    inertia = 0.03
    rotor_momentum = 0.0
    burn_time = 0.0               # relative, the motor's burn time (needs [propulsion])
    level = 3.0

``[control.terminal]`` given without a key leaves that metric free; when the
whole ``[control.terminal]`` table is omitted, the three tolerances above
apply. The metrics are those of :mod:`spinaxis.trajectory`.
"""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import Field, Strict, model_validator

from spinaxis.quantities import METRIC_UNITS
from spinaxis.scenario import NonNegativeReal, PositiveReal, Section, fail

__all__ = [
    "AXES",
    "COSTS",
    "MODES",
    "SOLVERS",
    "TERMINAL_METRICS",
    "DEFAULT_TOLERANCES",
    "TerminalSection",
    "RobustSection",
    "ControlSection",
]

#: Body axes that can carry a control torquer, in kernel order (M1, M2).
AXES = ("x", "y")
#: Accepted values of ``control.cost``.
COSTS = ("effort", "fuel")
#: Accepted values of ``control.mode``.
MODES = ("segments", "pulses")
#: Accepted values of ``control.solver``.
SOLVERS = ("ipopt", "qp")
#: Metrics that can be constrained at t = duration, with their units
#: (:data:`spinaxis.quantities.METRIC_UNITS`).
TERMINAL_METRICS = {name: METRIC_UNITS[name] for name in ("coning", "drift", "pointing", "nutation")}
#: Tolerances used when ``[control.terminal]`` is omitted.
DEFAULT_TOLERANCES = {"coning": 1e-5, "drift": 1e-3, "pointing": 1e-4}

_HALF_PI = 1.5707963267948966

Integer = Annotated[int, Strict()]
OptionalPositive = PositiveReal | None


class TerminalSection(Section):
    """``[control.terminal]``: tolerances on the terminal metrics.

    Each key is optional; an omitted (``None``) metric is left free.
    ``coning`` in rad/s, ``drift`` in m/s, ``pointing`` and ``nutation`` in
    rad (both < pi/2).
    """

    coning: OptionalPositive = Field(None, description=TERMINAL_METRICS["coning"])
    drift: OptionalPositive = Field(None, description=TERMINAL_METRICS["drift"])
    pointing: OptionalPositive = Field(None, description=TERMINAL_METRICS["pointing"])
    nutation: OptionalPositive = Field(None, description=TERMINAL_METRICS["nutation"])

    @model_validator(mode="after")
    def _angles_below_right_angle(self) -> TerminalSection:
        for key in ("pointing", "nutation"):
            value = getattr(self, key)
            if value is not None and not value < _HALF_PI:
                raise fail(key, f"must be < pi/2 rad, got {value!r}")
        return self

    def tolerances(self) -> dict[str, float]:
        """The constrained metrics only.

        Returns
        -------
        dict
            ``{name: tolerance}`` in the units of :data:`TERMINAL_METRICS`.
        """
        return {k: getattr(self, k) for k in TERMINAL_METRICS if getattr(self, k) is not None}


class RobustSection(Section):
    """``[control.robust]``: relative 1-sigma dispersions for a robust design.

    ``inertia`` disperses each of D1, D2, D3 independently by the factor
    ``1 +- level * inertia`` (with a burn, at ignition and at burnout
    alike); ``rotor_momentum`` disperses ``lambda3`` by ``1 +- level *
    rotor_momentum`` (relative, so it needs a non-zero
    ``body.rotor_momentum``); ``burn_time`` stretches the motor's burn by
    ``1 +- level * burn_time`` at constant total impulse
    (:meth:`spinaxis.propulsion.Propulsion.with_burn_time`, docs/theory/burn.md), so it
    needs a ``[propulsion]`` section.  The design must meet the tolerances
    at every corner of that box and at the nominal body; the burn time is
    not taken at its two ends only but at errors sampled across ``+-level
    * burn_time``, finer than the nutation phase at burnout turns
    (:func:`~spinaxis.controllers.design.problem.burn_time_samples`), each
    checked at its own burnout and at the end of its horizon
    (:func:`~spinaxis.controllers.design.problem.robust_cases`).
    """

    inertia: NonNegativeReal = Field(0.0, description="relative, each of D1, D2, D3")
    rotor_momentum: NonNegativeReal = Field(0.0, description="relative, lambda3")
    burn_time: NonNegativeReal = Field(0.0, description="relative, the motor's burn time")
    level: PositiveReal = Field(3.0, description="corners at +-level sigma")

    @model_validator(mode="after")
    def _inertia_stays_positive(self) -> RobustSection:
        if not self.level * self.inertia < 1.0:
            raise fail(
                "inertia",
                f"level * inertia must be < 1 so that every corner keeps positive inertias, "
                f"got {self.level!r} * {self.inertia!r}",
            )
        if not self.level * self.burn_time < 1.0:
            raise fail(
                "burn_time",
                f"level * burn_time must be < 1 so that every corner keeps a positive burn time, "
                f"got {self.level!r} * {self.burn_time!r}",
            )
        return self


class ControlSection(Section):
    """``[control]``: the torque-profile design problem (see the module notes)."""

    section = "control"
    order = 30
    comment = "torque-profile design (spinaxis optimise)"

    segments: Annotated[int, Strict(), Field(ge=1, le=10000)] = Field(
        40, description="piecewise-constant segments over [0, duration]"
    )
    axes: list[Annotated[str, Strict()]] = Field(["x", "y"], description="body axes with a control torquer")
    max_torque: list[PositiveReal] = Field([50.0, 50.0], description="N m, bound on each axis")
    cost: Annotated[str, Strict()] = Field("effort", description='"effort" | "fuel"')
    mode: Annotated[str, Strict()] = Field("segments", description='"segments" | "pulses"')
    pulses: Annotated[int, Strict(), Field(ge=1, le=100)] = Field(2, description="pulses per axis, in pulse mode")
    impulse_budget: OptionalPositive = Field(None, description="N m s, integral of |M1| + |M2|")
    solver: Annotated[str, Strict()] = Field("ipopt", description='"ipopt" | "qp"')
    margin: Annotated[float, Strict(), Field(allow_inf_nan=False, ge=0.0, lt=1.0)] = Field(
        0.01, description="design to (1 - margin) x each tolerance"
    )
    terminal: TerminalSection = Field(
        TerminalSection(**DEFAULT_TOLERANCES), description="tolerances at t = duration; omit a key to leave it free"
    )
    robust: RobustSection | None = Field(None, description="relative 1-sigma dispersions, checked at +-level sigma")

    @model_validator(mode="before")
    @classmethod
    def _default_torque_per_axis(cls, data: Any) -> Any:
        # An omitted max_torque means 50 N m on every listed axis.
        if isinstance(data, dict) and "max_torque" not in data and isinstance(data.get("axes"), list):
            data = {**data, "max_torque": [50.0] * len(data["axes"])}
        return data

    @model_validator(mode="after")
    def _choices(self) -> ControlSection:
        for key, allowed in (("cost", COSTS), ("mode", MODES), ("solver", SOLVERS)):
            value = getattr(self, key)
            if value not in allowed:
                raise fail(key, f"must be one of {', '.join(map(repr, allowed))}, got {value!r}")
        if not self.axes:
            raise fail("axes", "must list at least one axis ('x', 'y')")
        for k, axis in enumerate(self.axes):
            if axis not in AXES:
                raise fail(f"axes[{k}]", f"must be 'x' or 'y' (body axes with a torquer), got {axis!r}")
        if len(set(self.axes)) != len(self.axes):
            raise fail("axes", f"must not repeat an axis, got {self.axes!r}")
        if len(self.max_torque) != len(self.axes):
            raise fail(
                "max_torque",
                f"must have one value per entry of control.axes ({len(self.axes)}), got {len(self.max_torque)}",
            )
        if self.solver == "qp" and (self.mode != "segments" or self.cost != "effort"):
            raise fail(
                "solver",
                "'qp' needs mode = 'segments' and cost = 'effort' (the problem is then a convex "
                f"quadratic program); got mode = {self.mode!r}, cost = {self.cost!r}",
            )
        return self

    def torque_bound(self, axis: str) -> float:
        """Bound ``max_torque`` of one body axis.

        Parameters
        ----------
        axis : {"x", "y"}

        Returns
        -------
        float
            N m; 0 when the axis has no torquer.
        """
        return self.max_torque[self.axes.index(axis)] if axis in self.axes else 0.0
