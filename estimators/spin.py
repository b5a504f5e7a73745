r"""The spin the filters hold as known: rate ``r(t)`` and angle ``theta(t)``.

The estimators linearise about the spin (seed eq. (2): ``r = r0``); they do not
estimate it.  Without a burn the spin is constant, ``r = r0`` and ``theta =
theta0 + r0 t``.  In a burn (docs/theory/burn.md) the axial inertia falls, the exit flow
damps the spin and the thrust's misalignment adds an axial torque, so the
spin follows ``d(D3 r)/dt = M3 - mdot re2 r``: :class:`SpinHistory` takes it
from the core's burn solution (:func:`spinaxis.burn.coefficients`, built
once per smooth interval of :func:`spinaxis.burn.intervals`: one per thrust
segment and load segment) and evaluates its Chebyshev interpolant
(:mod:`spinaxis.chebyshev`) at any time.

Examples
--------
>>> import spinaxis
>>> spin = SpinHistory.from_scenario(spinaxis.default_scenario())
>>> round(float(spin.rate(57.0)), 4)  # rad/s: the spin rose with the falling D3
7.0949
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np
from numpy.polynomial.chebyshev import chebfit

from spinaxis import burn as adiabatic
from spinaxis.chebyshev import basis

__all__ = ["SpinHistory"]


@dataclass(frozen=True)
class _Interval:
    """One smooth interval: its ends, the spin angle at its start and the
    Chebyshev series of the rate and of the angle turned since the start."""

    a: float
    b: float
    start: float  # theta(a), rad
    rate: np.ndarray  # Chebyshev coefficients of r, rad/s
    turned: np.ndarray  # Chebyshev coefficients of theta - theta(a), rad

    @classmethod
    def of(cls, a: float, b: float, start: float, rate_nodes: np.ndarray, turned_nodes: np.ndarray) -> _Interval:
        """From values at the Chebyshev-Lobatto nodes of ``[a, b]`` (:mod:`spinaxis.chebyshev`)."""
        x = basis(rate_nodes.size).x
        degree = rate_nodes.size - 1
        return cls(a, b, start, chebfit(x, rate_nodes, degree), chebfit(x, turned_nodes, degree))

    def terms(self, t: float) -> np.ndarray:
        """``T_k(x)`` at the reference point of ``t`` (clipped to the interval)."""
        h = 0.5 * (self.b - self.a)
        x = min(max((t - self.a) / h - 1.0, -1.0), 1.0) if h > 0 else -1.0
        return np.cos(np.arange(self.rate.size) * math.acos(x))


@dataclass(frozen=True)
class SpinHistory:
    """Spin rate and angle of the prior along the whole schedule.

    Build it with :meth:`build`.

    Attributes
    ----------
    r0 : float
        Spin rate at t = 0, rad/s.
    theta0 : float
        Spin angle at t = 0, rad.
    intervals : tuple
        The smooth intervals of a burn with the spin at their nodes; empty
        for a constant spin.
    """

    r0: float
    theta0: float
    intervals: tuple = ()

    @classmethod
    def build(cls, r0, theta0, body5, segments, burn) -> SpinHistory:
        """The spin of a schedule and a burn.

        Parameters
        ----------
        r0 : float
            Spin rate at t = 0, rad/s.
        theta0 : float
            Spin angle at t = 0, rad.
        body5 : sequence of 5 float
            ``D1, D2, D3`` (kg m^2), ``lam`` (N m s), ``mass`` (kg) at ignition.
        segments : sequence of (t_start, t_end, load6)
            The load schedule (s; N m, N); its ``M3`` enters the spin.
        burn : spinaxis.propulsion.Burn or None
            The motor; None gives the constant spin ``r0``.

        Returns
        -------
        SpinHistory
        """
        r0, theta0 = float(r0), float(theta0)
        if burn is None:
            return cls(r0, theta0)
        parts = []
        rate, angle = r0, theta0
        for a, b, load in adiabatic.intervals(segments, burn):
            coef = adiabatic.coefficients(rate, body5, load, burn, a, b)
            r_nodes = np.asarray(coef.r, dtype=float)
            turned = np.asarray(coef.precession_phase, dtype=float)
            parts.append(_Interval.of(float(a), float(b), angle, r_nodes, turned))
            rate, angle = float(r_nodes[-1]), angle + float(turned[-1])
        return cls(r0, theta0, tuple(parts))

    @classmethod
    def from_scenario(cls, scenario) -> SpinHistory:
        """The spin of a scenario: its initial ``r`` and ``theta``, body, loads and burn.

        Parameters
        ----------
        scenario : spinaxis.scenario.Scenario

        Returns
        -------
        SpinHistory
        """
        return cls.build(
            scenario.initial.rates[2],
            scenario.initial.angles[2],
            scenario.body.as_tuple(),
            scenario.schedule().kernel(),
            scenario.burn(),
        )

    @property
    def constant(self) -> bool:
        """True when the spin is the constant ``r0``."""
        return not self.intervals

    def _interval(self, t: float) -> _Interval:
        """The interval holding ``t`` (a shared end belongs to the earlier one)."""
        ends = [part.b for part in self.intervals]
        return self.intervals[min(bisect.bisect_left(ends, t), len(ends) - 1)]

    def rate(self, t):
        """Spin rate at times ``t``.

        Parameters
        ----------
        t : float or array_like
            Times, s.

        Returns
        -------
        float or ndarray
            ``r``, rad/s, the shape of ``t``.
        """
        if self.constant:
            return np.full(np.shape(t), self.r0) if np.ndim(t) else self.r0
        return self._evaluate(t, "rate")

    def angle(self, t):
        """Spin angle at times ``t``: ``theta0 + integral of r``.

        Parameters
        ----------
        t : float or array_like
            Times, s.

        Returns
        -------
        float or ndarray
            ``theta``, rad, the shape of ``t``.
        """
        if self.constant:
            return self.theta0 + self.r0 * t
        return self._evaluate(t, "angle")

    def mean_rate(self, t0: float, t1: float) -> float:
        """Mean spin rate over a step: ``(theta(t1) - theta(t0)) / (t1 - t0)``.

        Parameters
        ----------
        t0, t1 : float
            Step start and end, s, ``t1 > t0``, inside one smooth interval.

        Returns
        -------
        float
            rad/s (``r0`` for a constant spin).
        """
        if self.constant:
            return self.r0
        part = self._interval(0.5 * (t0 + t1))
        return float(part.turned @ (part.terms(t1) - part.terms(t0))) / (t1 - t0)

    def _evaluate(self, t, which: str):
        """The interpolant of ``rate`` or ``angle`` at times ``t``."""
        times = np.asarray(t, dtype=float)
        values = []
        for tk in times.reshape(-1).tolist():
            part = self._interval(tk)
            if which == "rate":
                values.append(float(part.rate @ part.terms(tk)))
            else:
                values.append(part.start + float(part.turned @ part.terms(tk)))
        return values[0] if times.ndim == 0 else np.array(values).reshape(times.shape)
