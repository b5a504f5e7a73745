r"""The solid motor: thrust curve, mass flow, changing mass and inertia, jet damping.

This is the burn physics of ``docs/theory/burn.md``, as plain array
functions that every model shares: the truth model
(:mod:`spinaxis.truth`), the closed-form burn predictor
(:mod:`spinaxis.burn`), the linear model and the tools above them.

Symbols (docs/theory/burn.md, "Symbols"):

=====================================  =============================================
``F(t)``                               thrust, N: piecewise linear, 0 after the table
``mdot = F / (g0 isp)``                mass flow, kg/s
``m(t) = m0 - int mdot``               mass, kg
``c(t) = (m0 - m(t)) / m_p``           fraction of the propellant consumed
``D_i(t) = D_i0 + c (D_i,bo - D_i0)``  principal inertias, kg m^2
``le(t) = le0 + c (le_bo - le0)``      centre of mass to nozzle exit plane, m
``re2``                                mean-square exit-flow radius, m^2
``(dx, dy)``, ``(ax, ay)``             thrust-line offset (m) and tilt (rad)
=====================================  =============================================

The thrust acts at body point ``(dx, dy, -le)`` along ``(ax, ay, 1)``, so

.. math::

    f = F (a_x, a_y, 1), \qquad
    M = F (d_y + l_e a_y,\; -d_x - l_e a_x,\; d_x a_y - d_y a_x),

and the jet-damping torque is ``-mdot (le^2 p, le^2 q, re2 r)``.  A burn-time
dispersion ``e`` stretches the curve at constant total impulse,
``F_e(t) = F(t / (1 + e)) / (1 + e)``.

Between two rows of the thrust table everything is a polynomial in time:
``F`` linear, ``c``, ``m``, ``D`` and ``le`` quadratic.  Every function here
takes arrays and broadcasts, so one call serves one trajectory or a million
dispersed cases.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import numpy as np

from .errors import ScenarioError
from .model import triangle_violation

__all__ = ["G0", "propellant_mass", "constant_mass", "Propulsion", "Burn", "BurnState"]

#: Standard gravity, m/s^2 (mdot = F / (g0 isp)).
G0 = 9.80665


def propellant_mass(thrust, isp):
    """Propellant a thrust table burns: total impulse / (g0 isp), kg.

    Parameters
    ----------
    thrust : sequence of (t, F)
        Rows of the thrust table (s, N), linear in between.
    isp : float
        Specific impulse, s.

    Returns
    -------
    float

    Examples
    --------
    >>> round(propellant_mass([(0.0, 12000.0), (57.0, 12000.0), (60.0, 0.0)], 290.0), 2)
    246.84
    """
    impulse = sum(0.5 * (f0 + f1) * (t1 - t0) for (t0, f0), (t1, f1) in zip(thrust, thrust[1:]))
    return impulse / (G0 * isp)


@dataclass(frozen=True)
class Propulsion:
    """A solid motor on a body, as given in ``[propulsion]``.

    Parameters
    ----------
    thrust : tuple of (t, F)
        Rows of the thrust table: time (s, increasing from >= 0) and thrust
        (N, >= 0), linear in between; zero before the first row is never
        used (the first row is the ignition) and zero after the last.
    isp : float
        Specific impulse, s (> 0).
    inertia_burnout : tuple of 3 float
        ``D1, D2, D3`` at burnout, kg m^2.
    nozzle_distance : tuple of 2 float
        ``le`` at ignition and at burnout, m (> 0): centre of mass aft to the
        nozzle exit plane.
    exit_radius2 : float
        Mean-square radius of the exit flow about the spin axis, m^2 (>= 0).
    thrust_offset : tuple of 2 float
        Lateral offset ``(dx, dy)`` of the thrust line, m, body axes.
    thrust_tilt : tuple of 2 float
        Tilt ``(ax, ay)`` of the thrust direction, rad, body axes.

    Examples
    --------
    >>> motor = Propulsion(((0.0, 1000.0), (10.0, 1000.0)), isp=250.0,
    ...                    inertia_burnout=(9.0, 9.0, 15.0), nozzle_distance=(1.0, 1.0))
    >>> round(motor.propellant_mass(), 3)  # kg: impulse / (g0 isp)
    4.079
    """

    thrust: tuple[tuple[float, float], ...]
    isp: float
    inertia_burnout: tuple[float, float, float]
    nozzle_distance: tuple[float, float]
    exit_radius2: float = 0.0
    thrust_offset: tuple[float, float] = (0.0, 0.0)
    thrust_tilt: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        rows = tuple((float(t), float(f)) for t, f in self.thrust)
        object.__setattr__(self, "thrust", rows)
        if len(rows) < 2:
            raise ScenarioError("thrust", f"needs at least 2 rows (t, F), got {len(rows)}")
        times = [t for t, _ in rows]
        if times[0] < 0.0:
            raise ScenarioError("thrust[0]", f"time must be >= 0 s, got {times[0]!r}")
        for k in range(1, len(rows)):
            if not times[k] > times[k - 1]:
                raise ScenarioError(f"thrust[{k}]", f"times must increase, got {times[k]!r} after {times[k - 1]!r} s")
        for k, (_, force) in enumerate(rows):
            if force < 0.0:
                raise ScenarioError(f"thrust[{k}]", f"thrust must be >= 0 N, got {force!r}")
        if not self.isp > 0.0:
            raise ScenarioError("isp", f"must be > 0 s, got {self.isp!r}")
        if any(le <= 0.0 for le in self.nozzle_distance):
            raise ScenarioError("nozzle_distance", f"must be > 0 m, got {list(self.nozzle_distance)!r}")
        if self.exit_radius2 < 0.0:
            raise ScenarioError("exit_radius2", f"must be >= 0 m^2, got {self.exit_radius2!r}")
        if any(d <= 0.0 for d in self.inertia_burnout):
            raise ScenarioError("inertia_burnout", f"must be > 0 kg m^2, got {list(self.inertia_burnout)!r}")
        reason = triangle_violation(self.inertia_burnout)
        if reason is not None:
            raise ScenarioError("inertia_burnout", reason)

    # -- the thrust table -----------------------------------------------------

    @property
    def times(self) -> np.ndarray:
        """Times of the thrust table, s, shape (K,)."""
        return np.array([t for t, _ in self.thrust])

    @property
    def values(self) -> np.ndarray:
        """Thrust of the table, N, shape (K,)."""
        return np.array([f for _, f in self.thrust])

    @property
    def burnout(self) -> float:
        """Time of the last row of the thrust table, s."""
        return self.thrust[-1][0]

    def total_impulse(self) -> float:
        """The impulse of the burn.

        Returns
        -------
        float
            Integral of the thrust, N s (the trapezoidal rule is exact for
            the piecewise-linear table).
        """
        return float(np.trapezoid(self.values, self.times))

    def propellant_mass(self) -> float:
        """The propellant the motor burns.

        Returns
        -------
        float
            ``m_p = total impulse / (g0 isp)``, kg.
        """
        return propellant_mass(self.thrust, self.isp)

    def with_burn_time(self, e: float) -> Propulsion:
        """The same motor with its burn time stretched by ``1 + e`` (docs/theory/burn.md).

        Parameters
        ----------
        e : float
            Relative change of the burn time (> -1); the total impulse is kept:
            ``F_e(t) = F(t / (1 + e)) / (1 + e)``.

        Returns
        -------
        Propulsion
        """
        if not e > -1.0:
            raise ScenarioError("burn_time", f"a relative burn-time change must be > -1, got {e!r}")
        scale = 1.0 + e
        return replace(self, thrust=tuple((t * scale, f / scale) for t, f in self.thrust))

    def check_body(self, inertia: tuple[float, float, float], mass: float) -> None:
        """Refuse a motor that burns more propellant than the body has mass.

        Parameters
        ----------
        inertia : tuple of 3 float
            ``D1, D2, D3`` at ignition, kg m^2.
        mass : float
            Mass at ignition, kg.

        Raises
        ------
        ScenarioError
            Naming ``thrust`` when the burnout mass is <= 0, and
            ``inertia_burnout`` when a burnout inertia exceeds its value at
            ignition: taking propellant away lowers the inertia about any
            fixed axis, and the shift to the new centre of mass lowers it
            again (parallel-axis theorem), so no inertia can grow in a burn.
        """
        for k, (end, start) in enumerate(zip(self.inertia_burnout, inertia)):
            if end > start:
                raise ScenarioError(
                    "inertia_burnout",
                    f"D{k + 1} = {end!r} kg m^2 at burnout exceeds its {start!r} kg m^2 at ignition (body.inertia); "
                    "burning propellant cannot raise an inertia about the centre of mass",
                )
        burnout = mass - self.propellant_mass()
        if not burnout > 0.0:
            raise ScenarioError(
                "thrust",
                f"burns {self.propellant_mass():.6g} kg of propellant, at or above the body's mass "
                f"{mass!r} kg (burnout mass {burnout:.6g} kg must be > 0)",
            )

    def kernel(self, body: tuple[float, ...]) -> Burn:
        """The array form the kernels take, for a body ``(D1, D2, D3, lam, mass)`` at ignition.

        Parameters
        ----------
        body : sequence of 5
            Kernel body tuple at ignition.

        Returns
        -------
        Burn
        """
        return Burn.from_propulsion(self, body)


def _take(table, index):
    """Rows ``index`` (one per case) of a per-case table of shape (K, cases)."""
    return np.take_along_axis(table, np.asarray(index)[None, ...], axis=0)[0]


class BurnState(NamedTuple):
    """The burn at some instants (floats or arrays, docs/theory/burn.md, "Symbols").

    Attributes
    ----------
    thrust : float or ndarray
        ``F``, N.
    mass_flow : float or ndarray
        ``mdot``, kg/s.
    mass : float or ndarray
        ``m``, kg.
    inertia : tuple of 3
        ``D1, D2, D3``, kg m^2.
    inertia_rate : tuple of 3
        ``D1', D2', D3'``, kg m^2/s.
    nozzle : float or ndarray
        ``le``, m.
    force : tuple of 3
        Thrust force ``F (ax, ay, 1)``, N, body axes.
    torque : tuple of 3
        Misalignment torque, N m, body axes.
    drag : tuple of 3
        ``D1' + mdot le^2, D2' + mdot le^2, D3' + mdot re2``, kg m^2/s: the
        terms of Euler's equations of a burning body.
    """

    thrust: Any
    mass_flow: Any
    mass: Any
    inertia: tuple
    inertia_rate: tuple
    nozzle: Any
    force: tuple
    torque: tuple
    drag: tuple


@dataclass(frozen=True)
class Burn:
    """The burn in the arrays the kernels use; every field broadcasts over cases.

    Parameters
    ----------
    times : ndarray, shape (K,) or (K, ...)
        Thrust table times, s (per case when the burn time is dispersed).
    thrust : ndarray, shape like ``times``
        Thrust at those times, N.
    isp : ndarray or float
        Specific impulse, s.
    mass0 : ndarray or float
        Mass at ignition, kg.
    propellant : ndarray or float
        Propellant of the whole burn, kg.
    inertia0, inertia_bo : tuple of 3
        ``D1, D2, D3`` at ignition and at burnout, kg m^2.
    le0, le_bo : ndarray or float
        Nozzle distance at ignition and burnout, m.
    re2 : ndarray or float
        Exit-flow mean-square radius, m^2.
    offset : tuple of 2
        ``dx, dy``, m.
    tilt : tuple of 2
        ``ax, ay``, rad.
    """

    times: np.ndarray
    thrust: np.ndarray
    isp: object
    mass0: object
    propellant: object
    inertia0: tuple
    inertia_bo: tuple
    le0: object
    le_bo: object
    re2: object
    offset: tuple
    tilt: tuple

    def __post_init__(self) -> None:
        # A Burn built in Python skips Propulsion's checks: its table must still be one the kernels can cut.
        times, thrust = np.asarray(self.times, dtype=float), np.asarray(self.thrust, dtype=float)
        if times.ndim < 1 or times.shape[0] < 2:
            raise ScenarioError("times", f"needs at least 2 rows (K,) or (K, cases...), got shape {times.shape}")
        if thrust.shape != times.shape:
            raise ScenarioError("thrust", f"must have the shape of times {times.shape}, got {thrust.shape}")
        if not (np.all(np.isfinite(times)) and np.all(np.diff(times, axis=0) >= 0.0)):
            raise ScenarioError("times", "must be finite and non-decreasing, s")
        if not (np.all(np.isfinite(thrust)) and np.all(thrust >= 0.0)):
            raise ScenarioError("thrust", "must be finite and >= 0 N")
        from .scenario.types import MAGNITUDE

        for name in ("mass0", "propellant", "inertia0", "inertia_bo"):
            value = getattr(self, name)
            parts = value if isinstance(value, tuple) else (value,)  # a tuple may mix case arrays and floats
            if not all(np.all(np.abs(np.asarray(v, dtype=float)) <= MAGNITUDE) for v in parts):  # NaN fails too
                # Beyond it the rates per kilogram burnt overflow into NaN (a scenario never gets here).
                raise ScenarioError(name, f"must be finite and at most {MAGNITUDE:g} in magnitude (SI units)")
        propellant = np.asarray(self.propellant, dtype=float)
        if not (np.all(np.isfinite(propellant)) and np.all(propellant > 0.0)):
            # Its rates of change (inertia, nozzle distance) are per kilogram burnt: 0/0 without propellant.
            raise ScenarioError(
                "propulsion.thrust",
                f"the burn consumes no propellant (impulse / (g0 isp) = {float(np.min(propellant)):.3g} kg): "
                "a zero or underflowing thrust table is no burn; remove [propulsion]",
            )
        impulse = self.total_impulse
        object.__setattr__(self, "_impulse", float(impulse) if np.ndim(impulse) == 0 else impulse)

    @classmethod
    def from_propulsion(cls, motor: Propulsion, body) -> Burn:
        """Build from a validated :class:`Propulsion` and a kernel body tuple.

        Parameters
        ----------
        motor : Propulsion
            The motor.
        body : sequence of 5
            ``(D1, D2, D3, lam, mass)`` at ignition.

        Returns
        -------
        Burn
        """
        return cls(
            times=motor.times,
            thrust=motor.values,
            isp=float(motor.isp),
            mass0=float(body[4]),
            propellant=motor.propellant_mass(),
            inertia0=tuple(float(d) for d in body[:3]),
            inertia_bo=tuple(float(d) for d in motor.inertia_burnout),
            le0=float(motor.nozzle_distance[0]),
            le_bo=float(motor.nozzle_distance[1]),
            re2=float(motor.exit_radius2),
            offset=tuple(float(v) for v in motor.thrust_offset),
            tilt=tuple(float(v) for v in motor.thrust_tilt),
        )

    def nodal(self) -> Burn:
        """The same burn with a trailing axis on every per-case field.

        For evaluating :meth:`state` on arrays of shape ``cases + (nodes,)``;
        the thrust table keeps its shape (:meth:`piece` takes case arrays).

        Returns
        -------
        Burn
            Built once per burn and kept (the predictor asks for it per
            interval).
        """
        cached = self.__dict__.get("_nodal")
        if cached is not None:
            return cached
        fields = ("isp", "mass0", "propellant", "le0", "le_bo", "re2")
        extra = {name: np.asarray(getattr(self, name), dtype=float)[..., None] for name in fields}
        for name in ("inertia0", "inertia_bo", "offset", "tilt"):
            extra[name] = tuple(np.asarray(v, dtype=float)[..., None] for v in getattr(self, name))
        impulse = np.asarray(self._impulse, dtype=float)[..., None]
        out = replace(self, **extra)
        object.__setattr__(out, "_impulse", impulse)
        object.__setattr__(out, "_nodal", out)
        object.__setattr__(self, "_nodal", out)
        return out

    # -- piecewise-polynomial pieces ------------------------------------------

    def piece(self, t):
        """The thrust-table segment that holds ``t``: its polynomials in time.

        Between two rows the thrust is linear and the impulse quadratic:
        ``F(t) = F_k + s (t - t_k)``, ``I(t) = I_k + F_k (t - t_k) + s (t -
        t_k)^2 / 2`` (zero thrust and a constant impulse outside the table).

        Parameters
        ----------
        t : float or ndarray
            A time inside the segment (e.g. an interval's midpoint), s.

        Returns
        -------
        tuple of ndarray
            ``(t_k, F_k, s, I_k)``: the segment start (s), the thrust there
            (N), the slope (N/s) and the impulse before it (N s).
        """
        k = self.segment_index(t)
        t0, t1, f0, f1 = self._row(k)
        inside = (k >= 0) & (k < np.asarray(self.times).shape[0] - 1)
        width = np.where(t1 > t0, t1 - t0, 1.0)
        slope = np.where(inside, (f1 - f0) / width, 0.0)
        start = np.where(k < 0, np.asarray(self.times)[0], t0)
        thrust = np.where(inside, f0, 0.0)
        return start, thrust, slope, self.impulse_at(start)

    @property
    def total_impulse(self):
        """Impulse of the whole burn, N s."""
        return self.impulse_at(np.asarray(self.times)[-1])

    def state(self, t, piece) -> BurnState:
        """Everything the equations need at times ``t`` inside one segment.

        Only arithmetic is used, so ``t`` and the ``piece`` coefficients may
        be Python floats (the truth model's right-hand side) or arrays (the
        closed-form predictor's nodes).

        Parameters
        ----------
        t : float or ndarray
            Times inside the segment of ``piece``, s.
        piece : tuple
            ``(t_k, F_k, s, I_k)`` from :meth:`piece`, broadcast against ``t``.

        Returns
        -------
        BurnState
        """
        start, thrust0, slope, impulse0 = piece
        tau = t - start
        thrust = thrust0 + slope * tau
        consumed = (impulse0 + thrust0 * tau + 0.5 * slope * tau * tau) / self._impulse
        flow = thrust / (G0 * self.isp)
        rate = flow / self.propellant
        # Written out per axis: the truth model calls this at every step of its
        # right-hand side, where generator expressions cost more than the arithmetic.
        (a1, a2, a3), (b1, b2, b3) = self.inertia0, self.inertia_bo
        inertia = (a1 + consumed * (b1 - a1), a2 + consumed * (b2 - a2), a3 + consumed * (b3 - a3))
        inertia_rate = (rate * (b1 - a1), rate * (b2 - a2), rate * (b3 - a3))
        le = self.le0 + consumed * (self.le_bo - self.le0)
        (dx, dy), (ax, ay) = self.offset, self.tilt
        transverse = flow * le * le
        return BurnState(
            thrust=thrust,
            mass_flow=flow,
            mass=self.mass0 - self.propellant * consumed,
            inertia=inertia,
            inertia_rate=inertia_rate,
            nozzle=le,
            force=(thrust * ax, thrust * ay, thrust),
            torque=(thrust * (dy + le * ay), thrust * (-dx - le * ax), thrust * (dx * ay - dy * ax)),
            drag=(inertia_rate[0] + transverse, inertia_rate[1] + transverse, inertia_rate[2] + flow * self.re2),
        )

    @property
    def burnout(self):
        """Time of the last row of the thrust table, s."""
        return self.times[-1]

    def segment_index(self, t):
        """Row ``k`` of the thrust table with ``times[k] <= t < times[k + 1]``.

        Parameters
        ----------
        t : float or ndarray
            Time, s.

        Returns
        -------
        ndarray of int
            ``-1`` before ignition and ``K - 1`` at or after burnout (both
            thrustless).
        """
        times = np.asarray(self.times, dtype=float)
        t = np.asarray(t, dtype=float)
        if times.ndim == 1:
            return np.searchsorted(times, t, side="right") - 1
        return np.sum(times <= t[None, ...], axis=0) - 1

    def _row(self, k):
        times = np.asarray(self.times, dtype=float)
        values = np.asarray(self.thrust, dtype=float)
        last = times.shape[0] - 1
        k = np.clip(k, 0, last)
        k1 = np.clip(k + 1, 0, last)
        if times.ndim == 1:
            return times[k], times[k1], values[k], values[k1]
        return _take(times, k), _take(times, k1), _take(values, k), _take(values, k1)

    def thrust_at(self, t):
        """Thrust ``F(t)``, N (0 before the first and after the last row).

        Parameters
        ----------
        t : float or ndarray
            Time, s.

        Returns
        -------
        ndarray
        """
        t = np.asarray(t, dtype=float)
        k = self.segment_index(t)
        t0, t1, f0, f1 = self._row(k)
        width = np.where(t1 > t0, t1 - t0, 1.0)
        inside = (k >= 0) & (t < np.asarray(self.times)[-1])
        return np.where(inside, f0 + (f1 - f0) * (t - t0) / width, 0.0)

    def _impulse_before(self):
        """Impulse before each table row, N s (built once per burn)."""
        cached = self.__dict__.get("_before")
        if cached is None:
            times = np.asarray(self.times, dtype=float)
            values = np.asarray(self.thrust, dtype=float)
            pieces = 0.5 * (values[1:] + values[:-1]) * (times[1:] - times[:-1])
            cached = np.concatenate([np.zeros_like(pieces[:1]), np.cumsum(pieces, axis=0)], axis=0)
            object.__setattr__(self, "_before", cached)
        return cached

    def impulse_at(self, t):
        """Impulse ``int_0^t F``, N s.

        Parameters
        ----------
        t : float or ndarray
            Time, s.

        Returns
        -------
        ndarray
        """
        times = np.asarray(self.times, dtype=float)
        t = np.asarray(t, dtype=float)
        before = self._impulse_before()
        k = self.segment_index(t)
        kk = np.clip(k, 0, times.shape[0] - 1)
        done = before[kk] if times.ndim == 1 else np.take_along_axis(before, kk[None, ...], axis=0)[0]
        t0, t1, f0, f1 = self._row(k)
        tau = np.clip(t - t0, 0.0, None)
        width = np.where(t1 > t0, t1 - t0, 1.0)
        slope = np.where(k < times.shape[0] - 1, (f1 - f0) / width, 0.0)
        partial = np.where((k >= 0) & (k < times.shape[0] - 1), f0 * tau + 0.5 * slope * tau * tau, 0.0)
        return np.where(k < 0, 0.0, done + partial)

    def consumed(self, t):
        """Fraction ``c(t)`` of the propellant consumed, in [0, 1].

        Parameters
        ----------
        t : float or ndarray
            Time, s.

        Returns
        -------
        ndarray
        """
        total = self.impulse_at(np.asarray(self.times)[-1])
        return self.impulse_at(t) / total

    def at(self, t) -> BurnState:
        """The burn at times ``t`` (any shape): :meth:`state` on the segment of each.

        Parameters
        ----------
        t : float or ndarray
            Times, s.

        Returns
        -------
        BurnState

        Examples
        --------
        >>> motor = Propulsion(((0.0, 1000.0), (10.0, 1000.0)), 250.0, (9.0, 9.0, 15.0), (1.0, 0.9))
        >>> round(float(motor.kernel((10.0, 10.0, 16.0, 0.0, 100.0)).at(5.0).mass), 4)  # kg
        97.9606
        """
        return self.state(np.asarray(t, dtype=float), self.piece(t))


def constant_mass(scenario, t: float = 0.0):
    """The seed's constant-mass model of a burning scenario.

    What a design that ignores the burn assumes: the body keeps its ignition
    mass and inertias, and the motor's force and misalignment torque at
    ``t`` (docs/theory/burn.md, "The equations of motion of a burning body":
    thrust and its misalignment) act as constant loads, added to
    ``[loads]``, for the whole run.

    Parameters
    ----------
    scenario : spinaxis.Scenario
        A scenario; without ``[propulsion]`` it is returned as it is.
    t : float, optional
        The instant whose thrust is held, s (default ignition).

    Returns
    -------
    spinaxis.Scenario
        The same scenario with ``propulsion=None`` and the held loads.

    Examples
    --------
    >>> import spinaxis
    >>> frozen = constant_mass(spinaxis.default_scenario())
    >>> frozen.propulsion is None, frozen.schedule()[0].loads.force
    (True, (42.0, 0.0, 12000.0))
    """
    from .model import Schedule, Segment

    burn = scenario.burn()
    if burn is None:
        return scenario
    now = burn.at(float(t))
    torque = [float(v) for v in now.torque]
    force = [float(v) for v in now.force]
    segments = Schedule(
        Segment(
            seg.t_start,
            seg.t_end,
            replace(
                seg.loads,
                torque=tuple(a + b for a, b in zip(seg.loads.torque, torque)),
                force=tuple(a + b for a, b in zip(seg.loads.force, force)),
            ),
        )
        for seg in scenario.schedule()
    )
    return replace(scenario, loads=segments, propulsion=None)
