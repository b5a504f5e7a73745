"""The dispersed motor of the cases (docs/theory/burn.md) and the body at the end of a run.

A study of a scenario with ``[propulsion]`` disperses the motor with the
keys of :mod:`spinaxis.montecarlo.settings` (isp, burn time, nozzle
distance, thrust offset and tilt).  :func:`case_burn` turns the deviations
of a set of cases into one :class:`spinaxis.propulsion.Burn` whose fields
are arrays over those cases: the thrust table becomes ``(K, cases)`` when
the burn time is dispersed, as
:meth:`spinaxis.propulsion.Propulsion.with_burn_time` stretches it.  The
kernels take it as ``burn=`` and add its thrust and misalignment to the
loads.

:func:`end_body` is the body at ``t = duration``: after a burn its inertias
are the burnout ones, which the terminal nutation angle needs (the angle
between the spin axis and the angular momentum of the body as it is then).
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ..propulsion import Burn, propellant_mass

if TYPE_CHECKING:
    from .plan import Plan

__all__ = ["PREDICTOR", "PREDICTOR_ACCURACY", "SUB_CASES", "case_burn", "end_body"]

#: Cases per call of the burn predictor (:func:`spinaxis.burn.final_state`).
#: Measured on the default burn (one thread, 2-core machine, the allocator
#: reusing freed memory: :func:`spinaxis.resources.reuse_freed_memory`),
#: per case: 8.4 us at 2048, 7.6 us at 3072, 7.4 us at 4096, and 50 to
#: 60 us at 6144 and 8192, where the predictor's Chebyshev products
#: ``(cases, 10) @ (10, 10)`` grow past the size at which OpenBLAS spreads
#: them over threads.
SUB_CASES = 4096

#: Settings of the burn predictor in a dispersion study: 5 Chebyshev nodes
#: per interval and two adiabatic terms after the leading one, without the
#: truncation estimate.  Measured on the default burn and on the short and
#: the long burn of ``tests/test_burn.py``, against 10 nodes and three terms:
#: the final rates within 6e-5, the attitude within 3.1e-5 and the velocity
#: within 3.5e-5 of their motion; the error is the dropped third term's, so
#: 8 nodes gave the same to two digits at a higher cost per case
#: (:func:`spinaxis.burn.final_state`; docs/benchmarks.md, "The Monte Carlo").
PREDICTOR: dict[str, Any] = {"nodes": 5, "order": 2, "estimate": False}

#: That accuracy, as fractions of the motion ``(rates, attitude)``: the part
#: of the truth spot-check's expected error that is not the small-angle one
#: (:meth:`spinaxis.montecarlo.TruthCase.expected_error`).
PREDICTOR_ACCURACY: tuple[float, float] = (1e-4, 7e-4)

_INERTIAS = ("D1", "D2", "D3")


def _table(values: np.ndarray, scale: Any, divide: bool) -> np.ndarray:
    """A thrust-table column times (or over) a per-case factor: shape ``(K,) + shape(scale)``."""
    column = values.reshape((-1,) + (1,) * np.ndim(scale))
    return column / scale if divide else column * scale


def case_burn(plan: Plan, inertia0, deltas: dict[str, Any]) -> Burn | None:
    """The burn of a set of cases, every dispersed field an array over them.

    Parameters
    ----------
    plan : Plan
        The study; ``plan.motor`` is the nominal motor.
    inertia0 : tuple of 3
        ``D1, D2, D3`` of the cases at ignition, kg m^2 (floats or arrays).
    deltas : dict
        Deviation per parameter (arrays of one shape, or floats;
        :data:`spinaxis.montecarlo.PARAMETER_UNITS`); missing parameters
        keep their nominal value.

    Returns
    -------
    Burn or None
        None without a motor.  Otherwise the motor's :class:`Burn` with
        ``inertia0`` at ignition, the inertia deviation added at burnout too,
        ``isp (1 + e_isp)`` and the propellant ``impulse / (g0 isp)`` it burns,
        the table ``(t (1 + e), F / (1 + e))`` of a burn-time deviation ``e``
        (docs/theory/burn.md, "The equations of motion of a burning body":
        burn-time dispersion), ``le`` shifted at ignition and burnout, and the thrust
        offset and tilt deviations added.

    Examples
    --------
    >>> import spinaxis
    >>> from spinaxis.montecarlo import make_plan
    >>> plan = make_plan(spinaxis.default_scenario(), cases=10)
    >>> burn = case_burn(plan, plan.body5[:3], {"burn_time": np.array([0.0, 0.1])})
    >>> burn.times.shape, float(burn.times[-1, 1])  # (rows, cases); s
    ((3, 2), 66.0)
    """
    motor = plan.motor
    if motor is None:
        return None
    changes: dict[str, Any] = {"inertia0": tuple(inertia0)}
    if any(name in deltas for name in _INERTIAS):
        changes["inertia_bo"] = tuple(d + deltas.get(n, 0.0) for d, n in zip(motor.inertia_burnout, _INERTIAS))
    if "isp" in deltas:
        isp = motor.isp * (1.0 + deltas["isp"])
        changes.update(isp=isp, propellant=propellant_mass(motor.thrust, isp))
    if "burn_time" in deltas:
        scale = 1.0 + deltas["burn_time"]
        changes.update(times=_table(motor.times, scale, False), thrust=_table(motor.values, scale, True))
    if "le" in deltas:
        le0, le_bo = motor.nozzle_distance
        changes.update(le0=le0 + deltas["le"], le_bo=le_bo + deltas["le"])
    if "dx" in deltas or "dy" in deltas:
        changes["offset"] = tuple(v + deltas.get(n, 0.0) for v, n in zip(motor.thrust_offset, ("dx", "dy")))
    if "ax" in deltas or "ay" in deltas:
        changes["tilt"] = tuple(v + deltas.get(n, 0.0) for v, n in zip(motor.thrust_tilt, ("ax", "ay")))
    return replace(motor.kernel(plan.body5), **changes)


def end_body(body, burn: Burn | None, duration: float) -> tuple:
    """The body ``(D1, D2, D3, lam, mass)`` at ``t = duration``.

    Parameters
    ----------
    body : tuple of 5
        ``D1, D2, D3, lam, mass`` at ignition (kg m^2, N m s, kg); floats or
        arrays over cases.
    burn : Burn or None
        The cases' burn (:func:`case_burn`); None for a constant body.
    duration : float
        End of the run, s.

    Returns
    -------
    tuple of 5
        ``body`` itself without a burn; else the inertias and mass of the
        burn at ``duration`` (:meth:`spinaxis.propulsion.Burn.at`) with the
        body's ``lam``.
    """
    if burn is None:
        return tuple(body)
    now = burn.at(duration)
    return (*now.inertia, body[3], now.mass)
