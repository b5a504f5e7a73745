"""Scenario sections of the Monte Carlo analysis: ``[dispersions]`` and ``[montecarlo]``.

Both sections are optional. When a file omits them the defaults below apply;
a file that gives them gets every omitted key filled in, and
:func:`spinaxis.scenario.scenario_to_toml` writes them back. A scenario
without them writes no such section, so the default scenario file is
unchanged. They are registered through the ``spinaxis.sections`` entry
points (``pyproject.toml``).

``[dispersions]`` gives the spread of each uncertain input around its nominal
value in the other sections, in the unit of that input:

===================  ==========================  ===================================
key                  components                  nominal from
===================  ==========================  ===================================
``inertia``          D1, D2, D3 (kg m^2)         ``body.inertia``
``rotor_momentum``   lambda3 (N m s)             ``body.rotor_momentum``
``torque``           M1, M2, M3 (N m)            every load segment (a bias)
``force``            f1, f2, f3 (N)              every load segment (a bias)
``rates``            p, q, r (rad/s)             ``initial.rates``
``angles``           psi, phi, theta (rad)       ``initial.angles``
``isp``              isp (relative, 1)           ``propulsion.isp``
``burn_time``        burn_time (relative, 1)     ``propulsion.thrust``
``nozzle_distance``  le (m)                      ``propulsion.nozzle_distance``
``thrust_offset``    dx, dy (m)                  ``propulsion.thrust_offset``
``thrust_tilt``      ax, ay (rad)                ``propulsion.thrust_tilt``
===================  ==========================  ===================================

Each key is either

* a number per component (a 1-sigma normal deviation, >= 0; 0 means "not
  dispersed"), e.g. ``inertia = [10.0, 10.0, 16.0]``; a single number for
  ``rotor_momentum``, ``isp``, ``burn_time`` and ``nozzle_distance``; or
* a table ``{uniform = [lo, hi]}``: a uniform deviation in ``[lo, hi]`` for
  every component, or ``{uniform = [[lo1, hi1], [lo2, hi2], [lo3, hi3]]}``
  per component. The bounds are offsets from the nominal value, so they
  must bracket zero (``lo <= 0 <= hi``); ``D1`` uniform in 990 to 1010
  around a nominal 1000 is ``[-10.0, 10.0]``.

The torque and force deviations of one case are added to the loads of every
segment (a constant bias).  Any component may be dispersed, ``M3`` too (the
closed form follows the spin it changes).

The motor (docs/theory/burn.md)
-------------------------------
With ``[propulsion]`` the thrust, its misalignment and the changing mass are
modelled, and they are dispersed by the motor's own keys:

* ``isp``: relative deviation ``e`` of the specific impulse,
  ``isp (1 + e)``; the propellant burnt, ``impulse / (g0 isp)``, changes
  with it (the thrust curve does not);
* ``burn_time``: relative change ``e`` of the burn time at constant total
  impulse, ``F_e(t) = F(t / (1 + e)) / (1 + e)``
  (:meth:`spinaxis.propulsion.Propulsion.with_burn_time`);
* ``nozzle_distance``: a shift (m) of the nozzle exit plane that moves
  ``le`` at ignition and at burnout together;
* ``thrust_offset``, ``thrust_tilt``: deviations of ``(dx, dy)`` (m) and
  ``(ax, ay)`` (rad).

They replace the bare torque and force biases, which would count the
misalignment twice and would not follow the thrust curve through tail-off:
with ``[propulsion]`` a non-zero ``torque`` or ``force`` is refused, and
without it a non-zero motor key is refused (it needs a motor to disperse).
The inertia deviation of a case shifts the inertias at ignition and at
burnout alike: it is an uncertainty of the vehicle, while the propellant's
share of the inertia is the motor's.

A key a file leaves out takes the default of its kind of scenario
(:data:`DEFAULTS`): the constant-mass defaults keep their historical torque
and force biases and leave the motor keys at zero; the burning defaults
disperse the motor and not the biases.  The section itself stores an
omitted one of these keys as ``None`` and writes it back as omitted.
"""

from __future__ import annotations

import math
from typing import Annotated, Any

from pydantic import BeforeValidator, Field, Strict

from ..errors import ScenarioError
from ..scenario import Section, fail, moderate

__all__ = [
    "DISPERSION_KEYS",
    "BIAS_KEYS",
    "MOTOR_KEYS",
    "DEFAULTS",
    "DispersionsSection",
    "MonteCarloSection",
    "Spread",
    "spread_components",
]

#: Keys of ``[dispersions]`` and the kernel names of their components.
DISPERSION_KEYS: dict[str, tuple[str, ...]] = {
    "inertia": ("D1", "D2", "D3"),
    "rotor_momentum": ("lambda3",),
    "torque": ("M1", "M2", "M3"),
    "force": ("f1", "f2", "f3"),
    "rates": ("p", "q", "r"),
    "angles": ("psi", "phi", "theta"),
    "isp": ("isp",),
    "burn_time": ("burn_time",),
    "nozzle_distance": ("le",),
    "thrust_offset": ("dx", "dy"),
    "thrust_tilt": ("ax", "ay"),
}

#: Load biases on every segment: refused with ``[propulsion]`` (the motor's
#: keys disperse the thrust and its misalignment).
BIAS_KEYS: tuple[str, ...] = ("torque", "force")

#: The motor's keys: they need ``[propulsion]``.
MOTOR_KEYS: tuple[str, ...] = ("isp", "burn_time", "nozzle_distance", "thrust_offset", "thrust_tilt")

#: Value of an omitted bias or motor key: ``DEFAULTS[burning][key]``, with
#: ``burning`` whether the scenario has ``[propulsion]``.  Motor: isp 0.3 %,
#: burn time 1 % (solid-motor burn times vary by a percent or more), nozzle plane 1 cm, thrust
#: line 0.5 mm and 1 mrad, all 1-sigma.
DEFAULTS: dict[bool, dict[str, Any]] = {
    False: {
        "torque": [2.0, 2.0, 0.0],
        "force": [5.0, 5.0, 50.0],
        "isp": 0.0,
        "burn_time": 0.0,
        "nozzle_distance": 0.0,
        "thrust_offset": [0.0, 0.0],
        "thrust_tilt": [0.0, 0.0],
    },
    True: {
        "torque": [0.0, 0.0, 0.0],
        "force": [0.0, 0.0, 0.0],
        "isp": 0.003,
        "burn_time": 0.01,
        "nozzle_distance": 0.01,
        "thrust_offset": [0.0005, 0.0005],
        "thrust_tilt": [0.001, 0.001],
    },
}


def _number(value: Any, where: str, label: str = "") -> float:
    """A finite real number (bools and strings rejected)."""
    prefix = f"{label} " if label else ""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        kind = "a string" if isinstance(value, str) else f"a {type(value).__name__}"
        raise fail(where, f"{prefix}must be a number, got {kind}")
    number = float(value)
    if not math.isfinite(number):
        raise fail(where, f"{prefix}must be finite, got {number!r}")
    return moderate(number, where)


def _interval(value: Any, where: str) -> list[float]:
    """``[lo, hi]`` offsets bracketing zero."""
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise fail(where, "must be an array [lo, hi] of two numbers")
    lo, hi = (_number(v, where, label) for v, label in zip(value, ("(lo)", "(hi)")))
    if not lo <= 0.0 <= hi:
        raise fail(
            where,
            f"bounds are offsets from the nominal value and must bracket 0 (lo <= 0 <= hi), got [{lo!r}, {hi!r}]",
        )
    return [lo, hi]


def _spread_validator(size: int):
    """Before-validator of one ``[dispersions]`` key with ``size`` components.

    It returns the value in the form it was written (a float, a list of
    floats, or ``{"uniform": ...}``), so the section writes back unchanged.
    """

    def validate(value: Any) -> Any:
        if value is None:  # an omitted scenario-dependent key (DEFAULTS)
            return None
        if isinstance(value, dict):
            unknown = sorted(set(value) - {"uniform"})
            if unknown:
                raise fail(unknown[0], "unknown key (allowed: uniform)")
            if "uniform" not in value:
                raise fail("uniform", "missing (a table gives {uniform = [lo, hi]})")
            bounds = value["uniform"]
            if (
                size > 1
                and isinstance(bounds, (list, tuple))
                and len(bounds) == size
                and all(isinstance(b, (list, tuple)) for b in bounds)
            ):
                return {"uniform": [_interval(b, f"uniform[{k}]") for k, b in enumerate(bounds)]}
            return {"uniform": _interval(bounds, "uniform")}
        if size == 1:
            sigma = _number(value, "")
            if sigma < 0.0:
                raise fail("", f"(1-sigma) must be >= 0, got {sigma!r}")
            return sigma
        if not isinstance(value, (list, tuple)):
            raise fail("", f"must be an array of {size} 1-sigma deviations or a table {{uniform = [lo, hi]}}")
        if len(value) != size:
            raise fail("", f"must have exactly {size} elements, got {len(value)}")
        sigmas = [_number(v, f"[{k}]") for k, v in enumerate(value)]
        for k, sigma in enumerate(sigmas):
            if sigma < 0.0:
                raise fail(f"[{k}]", f"(1-sigma) must be >= 0, got {sigma!r}")
        return sigmas

    return validate


def Spread(size: int) -> Any:
    """Type of a ``[dispersions]`` key with ``size`` components.

    Parameters
    ----------
    size : int
        Number of components (3 or 2 for vectors, 1 for a scalar key).

    Returns
    -------
    type
        An annotated type whose validator accepts the forms of the module notes.
    """
    return Annotated[Any, BeforeValidator(_spread_validator(size))]


def spread_components(value: Any, size: int) -> list[tuple[Any, ...]]:
    """Per-component distributions of one validated ``[dispersions]`` value.

    Parameters
    ----------
    value : float, list of float or dict
        A value as stored by :class:`DispersionsSection`.
    size : int
        Number of components of the key.

    Returns
    -------
    list of tuple
        One ``("normal", sigma)`` or ``("uniform", lo, hi)`` per component,
        deviations from the nominal value in the key's unit.

    Examples
    --------
    >>> spread_components({"uniform": [-1.0, 2.0]}, 2)
    [('uniform', -1.0, 2.0), ('uniform', -1.0, 2.0)]
    """
    if isinstance(value, dict):
        bounds = value["uniform"]
        if isinstance(bounds[0], (list, tuple)):
            return [("uniform", float(lo), float(hi)) for lo, hi in bounds]
        return [("uniform", float(bounds[0]), float(bounds[1]))] * size
    if size == 1:
        return [("normal", float(value))]
    return [("normal", float(sigma)) for sigma in value]


def _omitted(value: Any) -> bool:
    return value is None


def _scenario_default(description: str) -> Any:
    """Field of a key whose default depends on ``[propulsion]`` (:data:`DEFAULTS`):
    ``None`` when omitted, and then left out of the written file."""
    return Field(None, exclude_if=_omitted, description=description)


def _disperses(value: Any, size: int) -> bool:
    """Whether a validated value spreads any component."""
    return any(spread != 0.0 for _kind, *rest in spread_components(value, size) for spread in rest)


class DispersionsSection(Section):
    """``[dispersions]``: spread of each uncertain input around its nominal value.

    Attributes
    ----------
    inertia : list of 3 float or dict
        1-sigma deviations of D1, D2, D3, kg m^2, or ``{"uniform": ...}``;
        with a motor, at ignition and at burnout alike.
    rotor_momentum : float or dict
        1-sigma deviation of lambda3, N m s.
    torque : list of 3 float or dict or None
        1-sigma bias of M1, M2, M3 on every segment, N m (None: the default
        of the scenario, :data:`DEFAULTS`; must not disperse with a motor).
    force : list of 3 float or dict or None
        1-sigma bias of f1, f2, f3 on every segment, N (as ``torque``).
    rates : list of 3 float or dict
        1-sigma deviations of p, q, r at t = 0, rad/s.
    angles : list of 3 float or dict
        1-sigma deviations of psi, phi, theta at t = 0, rad.
    isp : float or dict or None
        Relative 1-sigma of the specific impulse (needs ``[propulsion]``).
    burn_time : float or dict or None
        Relative 1-sigma of the burn time at constant impulse (needs ``[propulsion]``).
    nozzle_distance : float or dict or None
        1-sigma shift of the nozzle exit plane, ``le`` at ignition and
        burnout together, m (needs ``[propulsion]``).
    thrust_offset : list of 2 float or dict or None
        1-sigma deviations of ``dx, dy``, m (needs ``[propulsion]``).
    thrust_tilt : list of 2 float or dict or None
        1-sigma deviations of ``ax, ay``, rad (needs ``[propulsion]``).
    """

    section = "dispersions"
    order = 10
    comment = "1-sigma normal, or {uniform = [lo, hi]} offsets"

    inertia: Spread(3) = Field([10.0, 10.0, 16.0], description="D1, D2, D3, kg m^2")
    rotor_momentum: Spread(1) = Field(0.0, description="lambda3, N m s")
    torque: Spread(3) = _scenario_default("M1, M2, M3, N m, bias on every segment; without [propulsion] only")
    force: Spread(3) = _scenario_default("f1, f2, f3, N, bias on every segment; without [propulsion] only")
    rates: Spread(3) = Field([0.002, 0.002, 0.0], description="p, q, r, rad/s")
    angles: Spread(3) = Field([0.0, 0.0, 0.0], description="psi, phi, theta, rad")
    isp: Spread(1) = _scenario_default("relative (1 = 100 %), specific impulse; needs [propulsion]")
    burn_time: Spread(1) = _scenario_default("relative (1 = 100 %), burn time at constant impulse; needs [propulsion]")
    nozzle_distance: Spread(1) = _scenario_default("m, shift of le at ignition and burnout; needs [propulsion]")
    thrust_offset: Spread(2) = _scenario_default("dx, dy, m; needs [propulsion]")
    thrust_tilt: Spread(2) = _scenario_default("ax, ay, rad; needs [propulsion]")

    def spread(self, key: str, burning: bool) -> Any:
        """The value of one key for a scenario with or without a motor.

        Parameters
        ----------
        key : str
            One of :data:`DISPERSION_KEYS`.
        burning : bool
            Whether the scenario has ``[propulsion]``.

        Returns
        -------
        float, list of float or dict
            The value given, or :data:`DEFAULTS` when it was omitted.

        Raises
        ------
        ScenarioError
            Naming ``dispersions.<key>`` for a bias dispersed on a burning
            scenario or a motor key dispersed without a motor.

        Examples
        --------
        >>> DispersionsSection().spread("torque", burning=False)
        [2.0, 2.0, 0.0]
        >>> DispersionsSection().spread("isp", burning=True)
        0.003
        """
        value = getattr(self, key)
        if value is None:
            return DEFAULTS[burning][key]
        size = len(DISPERSION_KEYS[key])
        if burning and key in BIAS_KEYS and _disperses(value, size):
            raise ScenarioError(
                f"dispersions.{key}",
                "a bias on every segment cannot be dispersed with [propulsion]: the thrust and its "
                "misalignment follow the thrust curve; disperse thrust_offset, thrust_tilt, isp and "
                f"burn_time instead (or give {key} = {[0.0] * size})",
            )
        if not burning and key in MOTOR_KEYS and _disperses(value, size):
            raise ScenarioError(f"dispersions.{key}", "needs [propulsion]: the scenario has no motor to disperse")
        return value


class MonteCarloSection(Section):
    """``[montecarlo]``: number of cases, seed and an optional torque profile.

    Attributes
    ----------
    cases : int
        Number of dispersed cases, >= 1.
    seed : int
        Seed of the random streams, >= 0 (one stream per chunk of cases).
    profile : str
        Path of a ``profile.csv`` (header ``t_start,t_end,M1,M2``, N m)
        whose control torques are added to every case; ``""`` for none. A
        relative path is taken from the scenario file's folder.
    """

    section = "montecarlo"
    order = 11

    cases: Annotated[int, Strict(), Field(ge=1)] = Field(100000, description="number of dispersed cases")
    seed: Annotated[int, Strict(), Field(ge=0)] = Field(1, description="seed of the per-chunk random streams")
    profile: Annotated[str, Strict()] = Field("", description="optional path to a profile.csv, applied to every case")
