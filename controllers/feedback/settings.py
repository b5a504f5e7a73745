"""Scenario sections of the closed loop: ``[loop]`` and ``[truth]``.

Both sections are optional: a file without them keeps exactly its former
``raw`` dict and TOML output, and ``scenario.settings(LoopSection)`` /
``scenario.settings(TruthSection)`` return the defaults below.

.. code-block:: toml

    [loop]
    controller = "mpc"            # "mpc" | "lqr" | "open" | "none"
    control_rate = 5.0            # Hz
    horizon = 20                  # MPC segments of one control period each
    min_impulse = 0.0             # N m s; > 0 makes the torquers on-off with PWM
    delay = true                  # one control period of computation delay
    rate_scale = 1e-4             # rad/s, Bryson scale of p, q in the MPC/LQR cost
    angle_scale = 1e-3            # rad, Bryson scale of psi, phi
    drift_scale = 1e-3            # m/s, Bryson scale of the transverse drift
    torque_scale = 20.0           # N m, Bryson scale of the control torque
    outside_domain = "refuse"     # "refuse" | "truth": where the burning closed form diverges
    [truth]                       # overrides for the plant only; the model keeps [body], [loads], [propulsion]
    inertia = [1030.0, 985.0, 1580.0]   # D1, D2, D3, kg m^2 (at ignition)
    torque = [21.0, -3.0, 0.0]          # M1, M2, M3, N m, on every segment
    nozzle_distance = [1.32, 1.21]      # any [propulsion] key: the plant's motor

``controller = "none"`` flies the plant with the controller disabled (the
uncontrolled truth trajectory, through the same wiring). The torque bound of
each torquer is ``[control].max_torque`` (:mod:`spinaxis.controllers.design.settings`).
An omitted ``[truth]`` key means the plant equals the model for that key.

Every ``[propulsion]`` key (:data:`PROPULSION_KEYS`) may be given in
``[truth]`` too: the plant's motor is then the model's with those keys
changed (a burn 3 % longer at the same impulse is ``thrust`` with its times
times 1.03 and its thrust over 1.03; docs/theory/burn.md).  Each is validated as in
``[propulsion]`` (a bad one names ``truth.<key>``), and the closed loop
refuses a ``[truth]`` propulsion key in a scenario without ``[propulsion]``
(:func:`spinaxis.controllers.feedback.plant.truth_plant`).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, Strict, model_validator

from spinaxis.errors import ScenarioError
from spinaxis.model import triangle_violation
from spinaxis.propulsion import Propulsion
from spinaxis.scenario import NonNegativeReal, PositiveReal, Real, Section, fail, optional_section, vector

__all__ = ["CONTROLLERS", "PROPULSION_KEYS", "LoopSection", "TruthSection"]

#: Accepted values of ``loop.controller``.
CONTROLLERS = ("mpc", "lqr", "open", "none")

#: The ``[propulsion]`` keys that ``[truth]`` may override, in file order.
PROPULSION_KEYS = (
    "thrust",
    "isp",
    "inertia_burnout",
    "nozzle_distance",
    "exit_radius2",
    "thrust_offset",
    "thrust_tilt",
)

#: A valid motor under the keys ``[truth]`` does not give: each given key is
#: checked by :class:`spinaxis.propulsion.Propulsion` alone, as in ``[propulsion]``.
_NEUTRAL_MOTOR = {
    "thrust": ((0.0, 1.0), (1.0, 1.0)),
    "isp": 1.0,
    "inertia_burnout": (1.0, 1.0, 1.0),
    "nozzle_distance": (1.0, 1.0),
}


class LoopSection(Section):
    """``[loop]``: the closed-loop simulation (see the module notes).

    Attributes
    ----------
    controller : {"mpc", "lqr", "open", "none"}
        Receding-horizon QP, python-control LQR, the optimiser's profile
        replayed, or no control.
    control_rate : float
        Controller rate, Hz (> 0, at most 1000).
    horizon : int
        MPC horizon, in control periods (1 to 500).
    min_impulse : float
        Minimum impulse bit of on-off torquers, N m s (>= 0); 0 means
        proportional torquers.
    delay : bool
        Apply each command one control period after the estimate it is
        computed from (computation delay).
    rate_scale, angle_scale, drift_scale, torque_scale : float
        Bryson scales (rad/s, rad, m/s, N m, > 0) of the quadratic cost of
        the MPC and the LQR: a state or torque of that size costs 1.
    outside_domain : {"refuse", "truth"}
        What the model does on a control period where its burning closed
        form leaves its domain (its adiabatic series diverges or its map is
        not finite, :func:`spinaxis.guard.closed_form`): ``"refuse"`` stops
        the run with a :class:`~spinaxis.errors.ModelError` naming the spin;
        ``"truth"`` takes the truth model's map of that period (central
        differences, :data:`spinaxis.controllers.feedback.horizon.TRUTH_STEPS`;
        slower) and warns once.
    """

    section = "loop"
    order = 40
    comment = "closed-loop simulation (spinaxis closed-loop)"

    controller: Annotated[str, Strict()] = Field("mpc", description='"mpc" | "lqr" | "open" | "none"')
    control_rate: Annotated[float, Strict(), Field(allow_inf_nan=False, gt=0.0, le=1000.0)] = Field(
        5.0, description="Hz"
    )
    horizon: Annotated[int, Strict(), Field(ge=1, le=500)] = Field(20, description="MPC segments of one control period")
    min_impulse: NonNegativeReal = Field(0.0, description="N m s; > 0 makes the torquers on-off with PWM")
    delay: Annotated[bool, Strict()] = Field(True, description="one control period of computation delay")
    rate_scale: PositiveReal = Field(1e-4, description="rad/s, Bryson scale of p, q")
    angle_scale: PositiveReal = Field(1e-3, description="rad, Bryson scale of psi, phi")
    drift_scale: PositiveReal = Field(1e-2, description="m/s, Bryson scale of the transverse drift")
    torque_scale: PositiveReal = Field(20.0, description="N m, Bryson scale of the control torque")
    outside_domain: Literal["refuse", "truth"] = Field(
        "refuse", description='where the model\'s burning closed form diverges: "refuse" | "truth" (its map)'
    )

    @model_validator(mode="after")
    def _choice(self) -> LoopSection:
        if self.controller not in CONTROLLERS:
            raise fail("controller", f"must be one of {', '.join(map(repr, CONTROLLERS))}, got {self.controller!r}")
        return self


class TruthSection(Section):
    """``[truth]``: the plant's own body, disturbance torque and motor.

    Attributes
    ----------
    inertia : list of 3 float or None
        Plant ``D1, D2, D3`` (at ignition with a burn), kg m^2 (> 0, triangle
        inequality); None keeps ``body.inertia``.
    torque : list of 3 float or None
        Plant disturbance torque ``M1, M2, M3``, N m, replacing the torque
        of every load segment (the forces stay); None keeps ``[loads]``.
    thrust : list of [t, F] or None
        Plant thrust table (s, N), as ``propulsion.thrust``.
    isp : float or None
        Plant specific impulse, s (> 0).
    inertia_burnout : list of 3 float or None
        Plant ``D1, D2, D3`` at burnout, kg m^2 (> 0, triangle inequality).
    nozzle_distance : list of 2 float or None
        Plant ``le`` at ignition and at burnout, m (> 0).
    exit_radius2 : float or None
        Plant mean-square exit-flow radius, m^2 (>= 0).
    thrust_offset : list of 2 float or None
        Plant thrust-line offset ``(dx, dy)``, m.
    thrust_tilt : list of 2 float or None
        Plant thrust tilt ``(ax, ay)``, rad.
    """

    section = "truth"
    order = 41
    comment = "overrides for the plant only; the model keeps [body], [loads] and [propulsion]"

    inertia: vector(PositiveReal) | None = optional_section("D1, D2, D3, kg m^2 (at ignition)")
    torque: vector() | None = optional_section("M1, M2, M3, N m, on every segment")
    thrust: list[vector(Real, 2)] | None = optional_section("(t s, F N) rows of the plant's motor")
    isp: PositiveReal | None = optional_section("s, the plant's specific impulse")
    inertia_burnout: vector(PositiveReal) | None = optional_section("kg m^2, the plant's inertias at burnout")
    nozzle_distance: vector(PositiveReal, 2) | None = optional_section("m, the plant's le at ignition and at burnout")
    exit_radius2: NonNegativeReal | None = optional_section("m^2, the plant's exit-flow mean-square radius")
    thrust_offset: vector(Real, 2) | None = optional_section("m, the plant's thrust-line offset (dx, dy)")
    thrust_tilt: vector(Real, 2) | None = optional_section("rad, the plant's thrust tilt (ax, ay)")

    @model_validator(mode="after")
    def _checks(self) -> TruthSection:
        if self.inertia is not None:
            reason = triangle_violation(self.inertia)
            if reason is not None:
                raise fail("inertia", reason)
        given = self.motor_overrides()
        if given:
            try:
                Propulsion(**{**_NEUTRAL_MOTOR, **given})
            except ScenarioError as exc:
                raise fail(exc.field, exc.reason) from None
        return self

    def motor_overrides(self) -> dict:
        """The ``[propulsion]`` keys given here, as :class:`~spinaxis.propulsion.Propulsion` fields.

        Returns
        -------
        dict
            Key of :data:`PROPULSION_KEYS` to its value (tuples for the
            arrays), for the keys the table gives.
        """
        out = {}
        for key in PROPULSION_KEYS:
            value = getattr(self, key)
            if value is not None:
                out[key] = tuple(tuple(row) for row in value) if key == "thrust" else _frozen(value)
        return out


def _frozen(value):
    """A list as a tuple (a number unchanged)."""
    return tuple(value) if isinstance(value, list) else value
