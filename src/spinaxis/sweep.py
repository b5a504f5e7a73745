r"""Parameter sweeps with the closed form: the paper's "varying body parameters".

One call propagates a scenario for several values of one parameter at once:
the closed form (:func:`spinaxis.analytic.propagate_schedule`) broadcasts over
arrays of parameters, so ``K`` values and ``N`` sample times give arrays of
shape ``(N, K)`` in a single vectorised evaluation.  Plotting lives in
:func:`spinaxis.plots.sweep_figure`; this module only computes.

Swept parameters (:data:`PARAMETERS`):

=================== ============================================ =========
name                meaning                                      unit
=================== ============================================ =========
``rotor_momentum``  gyrostatic momentum ``lambda3``              N m s
``charge_coupling`` ``e H l^2 cos(sigma)``                       N m s
``torque``          magnitude of the transverse torque (M1, M2)  N m
``inertia_ratio``   ``D3 / D1`` (``D1``, ``D2`` kept)            1
=================== ============================================ =========

The rotor momentum and the charge coupling enter the closed forms only
through ``lam = lambda3 - e H l^2 cos(sigma)`` (docs/theory/seed-model.md, "Symbols"), so a
coupling ``c`` has exactly the effect of a rotor momentum ``lambda3 - c``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import analytic
from .errors import ScenarioError, UnstableSpinWarning
from .model import triangle_violation
from .quantities import STATE_NAMES
from .scenario import Scenario

__all__ = [
    "PARAMETERS",
    "PARAMETER_LABELS",
    "SweepResult",
    "default_values",
    "default_times",
    "sweep",
]

#: Parameters :func:`sweep` can vary.
PARAMETERS = ("rotor_momentum", "charge_coupling", "torque", "inertia_ratio")

#: Display symbol (matplotlib mathtext) and unit of each parameter.
PARAMETER_LABELS: dict[str, tuple[str, str]] = {
    "rotor_momentum": (r"$\lambda_3$", "N m s"),
    "charge_coupling": (r"$e H l^2 \cos\sigma$", "N m s"),
    "torque": (r"$|M_\perp|$", "N m"),
    "inertia_ratio": (r"$D_3 / D_1$", ""),
}

#: Offsets of the default momentum values, as fractions of the scenario's
#: gyroscopic stiffness ``(D3 - D1) r0 + lam`` (keeps the sign of a1, a2).
_MOMENTUM_FRACTIONS = (-0.5, -0.25, 0.0, 0.5, 1.0)
#: Default torque magnitudes as multiples of the scenario's transverse torque.
_TORQUE_MULTIPLES = (0.0, 0.5, 1.0, 1.5, 2.0)
#: Default inertia ratios as multiples of the scenario's D3 / D1.
_RATIO_MULTIPLES = (0.8, 0.9, 1.0, 1.1, 1.2)


@dataclass(frozen=True, eq=False)
class SweepResult:
    """Closed-form time histories for several values of one parameter.

    Parameters
    ----------
    parameter : str
        Name of the swept parameter (one of :data:`PARAMETERS`).
    values : ndarray, shape (K,)
        Parameter values, in the unit of :data:`PARAMETER_LABELS`.
    t : ndarray, shape (N,)
        Sample times, s.
    states : tuple of 12 ndarray, shape (N, K)
        ``p, q, r, psi, phi, theta, v1, v2, v3, x1, x2, x3`` (rad/s, rad,
        m/s, m) for each time (rows) and value (columns).
    nutation_frequency : ndarray, shape (K,)
        Body-frame nutation frequency ``Omega`` of each case, complex, rad/s
        (:func:`spinaxis.analytic.nutation_frequency`; imaginary when
        unstable).
    unstable : ndarray of bool, shape (K,)
        True where the linearised spin is unstable (``a1 a2 < 0``).
    """

    parameter: str
    values: np.ndarray
    t: np.ndarray
    states: tuple[np.ndarray, ...]
    nutation_frequency: np.ndarray
    unstable: np.ndarray

    def state(self, name: str) -> np.ndarray:
        """One state component by name.

        Parameters
        ----------
        name : str
            One of :data:`spinaxis.quantities.STATE_NAMES`.

        Returns
        -------
        ndarray, shape (N, K)
            The component, in its unit (:data:`spinaxis.quantities.STATE_UNITS`).

        Raises
        ------
        KeyError
            For an unknown name.
        """
        if name not in STATE_NAMES:
            raise KeyError(f"unknown state {name!r}; choose one of {', '.join(STATE_NAMES)}")
        return self.states[STATE_NAMES.index(name)]

    @property
    def gamma(self) -> np.ndarray:
        """Spin-axis deviation ``|Gamma| = sqrt(psi^2 + phi^2)``, rad, shape (N, K)."""
        return np.hypot(self.state("psi"), self.state("phi"))

    @property
    def coning(self) -> np.ndarray:
        """Transverse rate ``sqrt(p^2 + q^2)``, rad/s, shape (N, K)."""
        return np.hypot(self.state("p"), self.state("q"))


def _round_significant(x: float, digits: int = 2) -> float:
    """``x`` rounded to ``digits`` significant figures (0 stays 0)."""
    if x == 0.0 or not math.isfinite(x):
        return x
    return round(x, digits - 1 - int(math.floor(math.log10(abs(x)))))


def _transverse_torque(scenario: Scenario) -> float:
    """Largest transverse torque magnitude over the schedule, N m."""
    return max(math.hypot(seg.loads.torque[0], seg.loads.torque[1]) for seg in scenario.schedule())


def default_values(scenario: Scenario, parameter: str) -> np.ndarray:
    """Five values of ``parameter`` around the scenario's own value.

    The momentum values (rotor momentum, charge coupling) move ``lam`` by
    fractions of the gyroscopic stiffness ``(D3 - D1) r0 + lam`` (rounded
    to two significant figures) that keep the sign of ``a1``, ``a2``, so a
    stable scenario stays stable.  Torques are multiples 0 ... 2 of the
    scenario's transverse torque (1 N m if it has none); inertia ratios are
    0.8 ... 1.2 times its ``D3 / D1``, clipped to the triangle inequality.

    Parameters
    ----------
    scenario : Scenario
        The base case.
    parameter : str
        One of :data:`PARAMETERS`.

    Returns
    -------
    ndarray, shape (5,)
        Values, increasing, in the unit of :data:`PARAMETER_LABELS`.
    """
    _check_parameter(parameter)
    d1, d2, d3 = scenario.body.inertia
    if parameter in ("rotor_momentum", "charge_coupling"):
        r0 = scenario.initial.rates[2]
        stiffness = (d3 - d1) * r0 + scenario.body.lam
        scale = _round_significant(abs(stiffness)) or _round_significant(0.1 * d3 * max(abs(r0), 1.0))
        fractions = np.array(_MOMENTUM_FRACTIONS)
        if parameter == "rotor_momentum":
            # lam = lambda3 - c moves by +fraction * scale.
            base = scenario.body.rotor_momentum
            return base + np.sign(stiffness or 1.0) * scale * fractions
        base = scenario.body.coupling
        return np.sort(base - np.sign(stiffness or 1.0) * scale * fractions)
    if parameter == "torque":
        base = _transverse_torque(scenario) or 1.0
        return base * np.array(_TORQUE_MULTIPLES)
    ratio = d3 / d1
    lowest = abs(d1 - d2) / d1
    highest = (d1 + d2) / d1
    return np.clip(ratio * np.array(_RATIO_MULTIPLES), lowest, highest)


def default_times(scenario: Scenario, periods: float = 6.0, points: int = 1201) -> np.ndarray:
    """A time grid that shows a few nutation periods of the base case.

    Parameters
    ----------
    scenario : Scenario
        The base case.
    periods : float, default 6.0
        Number of body-frame nutation periods ``2 pi / |Omega|`` to cover.
    points : int, default 1201
        Number of samples.

    Returns
    -------
    ndarray, shape (points,)
        ``linspace(0, horizon, points)`` in s, with ``horizon`` the smaller
        of ``periods`` nutation periods and the scenario's duration (the
        whole duration when ``Omega`` is 0).
    """
    if periods <= 0 or points < 2:
        raise ScenarioError("periods", "needs periods > 0 and points >= 2")
    omega = abs(complex(analytic.nutation_frequency(scenario.body.as_tuple(), scenario.initial.rates[2])))
    horizon = scenario.duration if omega == 0.0 else min(scenario.duration, periods * 2.0 * math.pi / omega)
    return np.linspace(0.0, horizon, int(points))


def _check_parameter(parameter: str) -> None:
    if parameter not in PARAMETERS:
        raise ScenarioError(
            "parameter", f"unknown sweep parameter {parameter!r}; choose one of {', '.join(PARAMETERS)}"
        )


def _as_values(values: Any) -> np.ndarray:
    array = np.array(values, dtype=float)
    if array.ndim != 1 or array.size == 0:
        raise ScenarioError("values", f"must be a non-empty 1-D sequence, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ScenarioError("values", "must be finite")
    return array


def _swept_inputs(scenario: Scenario, parameter: str, values: np.ndarray):
    """Kernel body tuple and schedule with the parameter replaced by ``values``."""
    d1, d2, d3, lam, mass = scenario.body.as_tuple()
    schedule = scenario.schedule().kernel()
    if parameter == "rotor_momentum":
        return (d1, d2, d3, values - scenario.body.coupling, mass), schedule
    if parameter == "charge_coupling":
        return (d1, d2, d3, scenario.body.rotor_momentum - values, mass), schedule
    if parameter == "inertia_ratio":
        if np.any(values <= 0.0):
            raise ScenarioError("values", "inertia ratios D3/D1 must be > 0")
        for value in values:
            reason = triangle_violation((d1, d2, value * d1))
            if reason is not None:
                raise ScenarioError("values", f"D3/D1 = {value!r}: {reason}")
        return (d1, d2, values * d1, lam, mass), schedule
    # Transverse torque magnitude: scale every segment's (M1, M2) together.
    if np.any(values < 0.0):
        raise ScenarioError("values", "torque magnitudes must be >= 0")
    reference = _transverse_torque(scenario)
    swept = []
    for t0, t1, load in schedule:
        m1, m2, m3, f1, f2, f3 = load
        if reference > 0.0:
            m1, m2 = m1 * values / reference, m2 * values / reference
        else:
            m1, m2 = values, np.zeros_like(values)
        swept.append((t0, t1, (m1, m2, m3, f1, f2, f3)))
    return (d1, d2, d3, lam, mass), swept


def sweep(
    scenario: Scenario,
    parameter: str,
    values: Any = None,
    t: Any = None,
    *,
    second_order: bool = False,
) -> SweepResult:
    """Propagate a scenario with the closed form for several parameter values.

    Parameters
    ----------
    scenario : Scenario
        Base case; every other parameter keeps its value.
    parameter : str
        One of :data:`PARAMETERS`: ``"rotor_momentum"`` (``lambda3``, N m s),
        ``"charge_coupling"`` (``e H l^2 cos(sigma)``, N m s), ``"torque"``
        (transverse torque magnitude, N m; the direction of each segment's
        ``(M1, M2)`` is kept, ``+x`` if the scenario has none) or
        ``"inertia_ratio"`` (``D3 / D1``, with ``D1``, ``D2`` kept).
    values : array_like, shape (K,), optional
        Parameter values; default :func:`default_values`.
    t : array_like, shape (N,), optional
        Sample times, s; default ``scenario.time_grid()``.
    second_order : bool, default False
        Include the cosine loss in the axial motion
        (:func:`spinaxis.analytic.propagate`).

    Returns
    -------
    SweepResult
        Arrays of shape ``(N, K)``.  An unstable case (``a1 a2 < 0``) is
        flagged in ``unstable`` and reported with one
        :class:`~spinaxis.errors.UnstableSpinWarning`.

    Raises
    ------
    ScenarioError
        For an unknown parameter or invalid values (non-finite, a negative
        torque, an inertia ratio that breaks the triangle inequality).
    ModelError
        From the closed form (``M3 != 0``, or an unstable case that
        overflows over the horizon).

    Examples
    --------
    >>> from spinaxis import default_scenario
    >>> res = sweep(default_scenario(), "inertia_ratio", [1.2, 1.6])
    >>> res.gamma.shape
    (2001, 2)
    >>> bool(res.nutation_frequency.real[1] > res.nutation_frequency.real[0])
    True
    """
    _check_parameter(parameter)
    values = default_values(scenario, parameter) if values is None else _as_values(values)
    grid = scenario.time_grid() if t is None else np.asarray(t, dtype=float)
    body5, schedule = _swept_inputs(scenario, parameter, values)
    state0 = scenario.initial.as_tuple()
    r0 = state0[2]
    states = analytic.propagate_schedule(state0, body5, schedule, grid, second_order=second_order, warn=False)
    shape = grid.shape + values.shape
    states = tuple(np.broadcast_to(s, shape).copy() for s in states)
    omega = np.broadcast_to(analytic.nutation_frequency(body5, r0), values.shape).copy()
    unstable = np.broadcast_to(analytic.is_unstable(body5, r0), values.shape).copy()
    if np.any(unstable):
        warnings.warn(
            UnstableSpinWarning(
                f"sweep of {parameter}: unstable spin (a1 a2 < 0) for value(s) "
                f"{', '.join(f'{v:g}' for v in values[unstable])}; the closed form holds "
                "only while the angles stay small"
            ),
            stacklevel=2,
        )
    return SweepResult(
        parameter=parameter,
        values=values,
        t=grid,
        states=states,
        nutation_frequency=omega,
        unstable=unstable,
    )
